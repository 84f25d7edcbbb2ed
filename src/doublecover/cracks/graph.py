"""The crack graph G_c (paper III-A, DESIGN stage 2).

The crack network is split into branches at junctions and ends (the vertex
set V_m); each branch is replaced by the path with the fewest nodes whose
a-dilation covers it (:func:`doublecover.cracks.simplify.min_node_cover`);
each edge keeps the crack interval b(e) it services.

Construction
------------
1. ``kappa_max * a <= 0.6`` is required (paper IV: the a-offset of the crack
   must stay smooth, singularities appear at ``kappa a >= 1``).
2. Overlaps over positive length (a crack retracing itself, two cracks
   running collinearly) are rejected: the edge/interval correspondence would
   be ambiguous there.  So are near-coincident cracks, two cracks within
   ``COINCIDENT_TOL`` = 1 um of each other along more than
   ``COINCIDENT_RUN`` = 1 mm (the same crack drawn twice with rounding
   noise, as a GeoJSON export can do): planned as two cracks they would be
   serviced twice.  They are refused rather than merged, since which copy
   is right (and where the two part) is the user's call; cracks that merely
   meet or cross, even at a shallow angle, are far below that run length.
3. The network is noded at every crossing and touching point
   (:func:`shapely.unary_union`), nodes of degree != 2 form V_m, and chains
   of degree-2 nodes are merged into branches.  A closed loop without
   junctions becomes a branch that starts and ends at its lexicographically
   smallest vertex, oriented counter-clockwise.
4. Each branch is simplified with tolerance ``a * (1 - SAFETY)``,
   ``SAFETY = 1e-6``: the segment test is exact, so the factor only absorbs
   floating-point error, keeping a later ``shapely`` check "every crack point
   within a of its edge" (``dwithin`` / ``buffer(a)``) true with a margin of
   ~70 nm for the paper's ``a = 6.9 cm``, far below any physical meaning.
   Where the workspace W is given and a simplified segment would leave it
   (a branch running within ``a`` round a reflex corner of a non-convex
   site), the branch is simplified again over the shortcuts inside W only
   (fewest nodes among those), so the service path stays inside W.
5. Curvature is estimated at the scale of ``a``: the branch is resampled by
   arc length and the curvature of the circle through the points at
   ``s - a``, ``s``, ``s + a`` is taken.  At that base a one-pixel wobble of
   a skeleton (1.5 mm) changes the estimate by ~0.3 1/m, so pixel noise does
   not trigger it; genuine bends tighter than ``1 / kappa_max`` do.

Node order: V_m nodes sorted by (x, y), then the interior nodes of each
branch in branch order.  Branches are sorted by (start, end, second vertex);
edges follow branch order and run along each branch from its start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.strtree import STRtree

from doublecover.cracks.simplify import min_node_cover, min_node_covers
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork

__all__ = ["CrackEdge", "CrackGraph", "build_crack_graph", "branch_curvature",
           "KAPPA_A_LIMIT", "SAFETY"]

#: Largest admissible ``kappa_max * a`` (paper IV).
KAPPA_A_LIMIT = 0.6
#: Relative shrink of the simplification tolerance below ``a``.
SAFETY = 1e-6
#: Overlaps shorter than this [m] count as touching points, not overlaps.
_OVERLAP_EPS = 1e-9
#: Two cracks closer than this [m] ...
COINCIDENT_TOL = 1e-6
#: ... along more than this [m] are one crack drawn twice, and refused.
COINCIDENT_RUN = 1e-3


@dataclass(frozen=True)
class CrackEdge:
    """One edge e of G_c.

    Attributes
    ----------
    u, v : int
        End nodes (indices into :attr:`CrackGraph.nodes`).
    crack : (K, 2) float array [m]
        The crack interval b(e), oriented from the ``u`` end to the ``v`` end;
        its first point is ``nodes[u]`` and its last ``nodes[v]``.
    branch : int
        Index of the branch in :attr:`CrackGraph.branches` that holds b(e).
    """

    u: int
    v: int
    crack: np.ndarray
    branch: int

    @property
    def crack_length(self) -> float:
        """Length of the crack interval b(e) [m]."""
        return _polyline_length(self.crack)


@dataclass(frozen=True)
class CrackGraph:
    """G_c = (V_c, E_c) with each edge's crack interval.

    Attributes
    ----------
    nodes : (n, 2) float array [m]
        Node positions; the robot centre services edge (u, v) along the
        straight segment ``nodes[u] -> nodes[v]``.
    edges : tuple of CrackEdge
    endpoints : frozenset of int
        V_m, the branch ends and junctions.
    branches : tuple of (K, 2) float arrays [m]
        The crack branches between nodes of V_m.
    curvature_violations : tuple of int
        Branches whose curvature exceeds ``kappa_max`` somewhere.

    Examples
    --------
    >>> net = CrackNetwork.from_lists([[(0, 0), (2, 0)], [(1, -1), (1, 1)]])
    >>> g = build_crack_graph(net, a=0.069, kappa_max=8.0)
    >>> len(g.branches), len(g.edges), sorted(g.degrees()[list(g.endpoints)].tolist())
    (4, 4, [1, 1, 1, 1, 4])
    """

    nodes: np.ndarray
    edges: tuple[CrackEdge, ...]
    endpoints: frozenset[int]
    branches: tuple[np.ndarray, ...]
    curvature_violations: tuple[int, ...] = ()

    @property
    def service_length(self) -> float:
        """Total length of the simplified service path [m]."""
        return float(sum(np.linalg.norm(self.nodes[e.v] - self.nodes[e.u]) for e in self.edges))

    @property
    def crack_length(self) -> float:
        """Total crack length of all branches [m]."""
        return float(sum(_polyline_length(b) for b in self.branches))

    def degrees(self) -> np.ndarray:
        """Degree of every node in the edge multigraph (a self-loop counts 2), (n,) int."""
        deg = np.zeros(len(self.nodes), dtype=int)
        for e in self.edges:
            deg[e.u] += 1
            deg[e.v] += 1
        return deg

    def junctions(self) -> frozenset[int]:
        """Nodes of V_m with degree >= 3."""
        deg = self.degrees()
        return frozenset(i for i in self.endpoints if deg[i] >= 3)

    def segment(self, edge: CrackEdge) -> LineString:
        """The service segment ``nodes[u] -> nodes[v]`` of ``edge`` as a LineString."""
        return LineString([self.nodes[edge.u], self.nodes[edge.v]])


def _polyline_length(xy: np.ndarray) -> float:
    d = np.diff(xy, axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def build_crack_graph(cracks: CrackNetwork, *, a: float, kappa_max: float,
                      workspace: Polygon | None = None) -> CrackGraph:
    """Split ``cracks`` into branches and simplify each into a-covering edges.

    Parameters
    ----------
    cracks : CrackNetwork
        The crack polylines [m]; they may cross and touch.
    a : float
        Filling radius [m] > 0: every crack point ends up within ``a`` of the
        service segment of the edge whose interval holds it.
    kappa_max : float
        Largest curvature the tool follows [1/m] > 0; ``kappa_max * a`` must
        not exceed 0.6.
    workspace : shapely.Polygon, optional
        The site W: service segments are kept inside it (a branch running
        within ``a`` of W's boundary, round a reflex corner, is simplified
        over the shortcuts inside W only).

    Returns
    -------
    CrackGraph

    Raises
    ------
    InvalidScenarioError
        ``kappa_max * a > 0.6``, non-positive parameters, or cracks that
        overlap themselves or each other over a positive length.
    """
    if not (math.isfinite(a) and a > 0):
        raise InvalidScenarioError(f"filling radius a must be positive, got {a}")
    if not (math.isfinite(kappa_max) and kappa_max > 0):
        raise InvalidScenarioError(f"kappa_max must be positive, got {kappa_max}")
    if kappa_max * a > KAPPA_A_LIMIT * (1 + 1e-12):
        raise InvalidScenarioError(
            f"kappa_max * a = {kappa_max * a:.3f} exceeds {KAPPA_A_LIMIT} (paper IV): the "
            f"a-dilation of a crack with curvature {kappa_max} 1/m is not smooth for a = {a} m")
    if not cracks.polylines:
        raise InvalidScenarioError("the crack map is empty: there is nothing to service")
    _check_overlaps(cracks)
    branches, closed = _branches(cracks)

    tol = a * (1.0 - SAFETY)
    vm_keys = sorted({_key(b[0]) for b in branches} | {_key(b[-1]) for b in branches})
    index = {k: i for i, k in enumerate(vm_keys)}
    nodes: list[np.ndarray] = [np.array(k) for k in vm_keys]
    edges: list[CrackEdge] = []
    inside = _inside_test(workspace, branches, tol)
    covers = min_node_covers(branches, tol)
    for bi, b in enumerate(branches):
        idx = covers[bi]
        test = inside[bi]
        if test is not None and not np.all(test(b[idx[:-1]], b[idx[1:]])):
            # Only then: the W-aware simplification (exact, a little slower).
            idx = min_node_cover(b, tol, admissible=test)
        if len(idx) == 2 and _key(b[0]) == _key(b[-1]):
            # A loop entirely within a of its node: keep two edges through the
            # farthest vertex rather than a zero-length self-loop.
            far = int(np.argmax(np.hypot(*(b - b[0]).T)))
            idx = np.array([0, far, len(b) - 1])
        ids: list[int] = []
        for t, k in enumerate(idx):
            if t == 0 or t == len(idx) - 1:
                ids.append(index[_key(b[k])])
            else:
                nodes.append(b[k].copy())
                ids.append(len(nodes) - 1)
        for t in range(len(idx) - 1):
            piece = b[idx[t]:idx[t + 1] + 1].copy()
            piece.setflags(write=False)
            edges.append(CrackEdge(u=ids[t], v=ids[t + 1], crack=piece, branch=bi))
    violations = tuple(bi for bi, b in enumerate(branches)
                       if branch_curvature(b, a, closed=closed[bi]) > kappa_max)
    node_arr = np.array(nodes, dtype=float).reshape(-1, 2)
    node_arr.setflags(write=False)
    for b in branches:
        b.setflags(write=False)
    return CrackGraph(nodes=node_arr, edges=tuple(edges),
                      endpoints=frozenset(range(len(vm_keys))), branches=tuple(branches),
                      curvature_violations=violations)


def _inside_test(workspace: Polygon | None, branches: list[np.ndarray], tol: float
                 ) -> list[Callable[[np.ndarray, np.ndarray], np.ndarray] | None]:
    """Per branch, a segment-inside-W test, or None where no shortcut can leave W.

    A valid shortcut stays within ``tol`` of its branch (Hausdorff, see
    :mod:`doublecover.cracks.simplify`), so only branches within ``tol`` of
    W's boundary need the test.
    """
    if workspace is None:
        return [None] * len(branches)
    ws = shapely.Polygon(workspace)
    shapely.prepare(ws)
    lines = np.array([LineString(b) for b in branches] + [None], dtype=object)[:-1]
    near = shapely.distance(ws.boundary, lines) <= tol

    def inside(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return np.asarray(shapely.covers(ws, shapely.linestrings(np.stack((p, q), axis=1))))

    return [inside if n else None for n in near.tolist()]


def _key(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _check_overlaps(cracks: CrackNetwork) -> None:
    """Reject positive-length overlaps within one crack or between two."""
    lines = [LineString(p) for p in cracks.polylines]
    for i, (pl, line) in enumerate(zip(cracks.polylines, lines, strict=True)):
        # Quick exit: a crack whose noded self-union keeps its length does not
        # overlap itself.
        if len(pl) > 2 and shapely.unary_union(line).length < line.length - _OVERLAP_EPS:
            raise InvalidScenarioError(
                f"crack {i} overlaps itself near {_fmt(_self_overlap_point(pl))}: a crack must "
                "not retrace its own path")
    tree = STRtree(lines)
    left, right = tree.query(lines, predicate="intersects")
    for i, j in zip(left.tolist(), right.tolist(), strict=True):
        if i >= j:
            continue
        inter = lines[i].intersection(lines[j])
        overlap = shapely.get_parts(inter)
        linear = [g for g in overlap if g.geom_type in ("LineString", "MultiLineString")
                  and g.length > _OVERLAP_EPS]
        if linear:
            p = shapely.get_coordinates(linear[0])[0]
            raise InvalidScenarioError(
                f"cracks {i} and {j} overlap collinearly near {_fmt(p)}: each stretch of crack "
                "must belong to one crack only")
    _check_coincident(lines, tree)


def _check_coincident(lines: list[LineString], tree: STRtree) -> None:
    """Reject two cracks running within ``COINCIDENT_TOL`` along more than ``COINCIDENT_RUN``."""
    left, right = tree.query(lines, predicate="dwithin", distance=COINCIDENT_TOL)
    keep = left < right
    left, right = left[keep], right[keep]
    if not len(left):
        return
    geoms = np.array(lines, dtype=object)
    halo = shapely.buffer(geoms[np.unique(right)], COINCIDENT_TOL, quad_segs=2)
    where = {int(k): t for t, k in enumerate(np.unique(right).tolist())}
    runs = shapely.length(shapely.intersection(
        geoms[left], halo[[where[int(k)] for k in right.tolist()]]))
    bad = np.flatnonzero(runs > COINCIDENT_RUN)
    if len(bad):
        b = int(bad[0])
        i, j = int(left[b]), int(right[b])
        p = shapely.get_coordinates(shapely.intersection(lines[i], halo[where[j]]))[0]
        raise InvalidScenarioError(
            f"cracks {i} and {j} run within {COINCIDENT_TOL:g} m of each other for "
            f"{100 * float(runs[b]):.1f} cm near {_fmt(p)}: the same crack drawn twice? Each "
            "stretch of crack must belong to one crack only (delete or merge one of them)")


def _self_overlap_point(pl: np.ndarray) -> np.ndarray:
    segs = [LineString(pl[k:k + 2]) for k in range(len(pl) - 1)]
    tree = STRtree(segs)
    left, right = tree.query(segs, predicate="intersects")
    for s, t in zip(left.tolist(), right.tolist(), strict=True):
        if t <= s:
            continue
        inter = segs[s].intersection(segs[t])
        if inter.length > _OVERLAP_EPS:
            return np.asarray(shapely.get_coordinates(inter)[0])
    return np.asarray(pl[0])


def _fmt(p: np.ndarray) -> str:
    return f"({float(p[0]):.3f}, {float(p[1]):.3f})"


def _branches(cracks: CrackNetwork) -> tuple[list[np.ndarray], list[bool]]:
    """Noded branches between V_m nodes, canonically oriented and sorted.

    Returns the branches and, per branch, whether it is an isolated closed
    loop (no junction on it).
    """
    noded = shapely.unary_union(MultiLineString([LineString(p) for p in cracks.polylines]))
    pieces = [np.asarray(g.coords, dtype=float)[:, :2] for g in shapely.get_parts(noded)
              if g.length > 0]
    incident: dict[tuple[float, float], list[int]] = {}
    for k, p in enumerate(pieces):
        incident.setdefault(_key(p[0]), []).append(k)
        incident.setdefault(_key(p[-1]), []).append(k)
    used = [False] * len(pieces)

    def oriented(k: int, start: tuple[float, float]) -> np.ndarray:
        p = pieces[k]
        return p if _key(p[0]) == start else p[::-1]

    def walk(start: tuple[float, float], k: int) -> np.ndarray:
        parts = [oriented(k, start)]
        used[k] = True
        end = _key(parts[-1][-1])
        while len(incident[end]) == 2 and end != start:
            nxt = [m for m in incident[end] if not used[m]]
            if not nxt:
                break
            used[nxt[0]] = True
            parts.append(oriented(nxt[0], end)[1:])
            end = _key(parts[-1][-1])
        return np.concatenate(parts)

    out: list[np.ndarray] = []
    closed: list[bool] = []
    for node in sorted(incident):
        if len(incident[node]) == 2:
            continue
        for k in incident[node]:
            if not used[k]:
                out.append(walk(node, k))
                closed.append(False)
    # What is left are isolated loops through degree-2 nodes only.
    for k in range(len(pieces)):
        if used[k]:
            continue
        loop = walk(_key(pieces[k][0]), k)
        out.append(_canonical_loop(loop))
        closed.append(True)
    canon = [_canonical_open(b) if not c else b for b, c in zip(out, closed, strict=True)]
    order = sorted(range(len(canon)), key=lambda i: (
        _key(canon[i][0]), _key(canon[i][-1]), _key(canon[i][1]), len(canon[i])))
    return [np.ascontiguousarray(canon[i]) for i in order], [closed[i] for i in order]


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))


def _canonical_open(b: np.ndarray) -> np.ndarray:
    """Start at the lexicographically smaller end; a loop at a junction runs CCW."""
    s, e = _key(b[0]), _key(b[-1])
    if s == e:
        return b if _signed_area(b) >= 0 else b[::-1]
    if e < s:
        return b[::-1]
    return b


def _canonical_loop(loop: np.ndarray) -> np.ndarray:
    """Re-root a closed loop at its smallest vertex (by x, then y), counter-clockwise."""
    ring = loop[:-1]
    start = min(range(len(ring)), key=lambda i: _key(ring[i]))
    ring = np.roll(ring, -start, axis=0)
    out = np.vstack((ring, ring[:1]))
    return out if _signed_area(out) >= 0 else out[::-1]


def branch_curvature(xy: np.ndarray, a: float, *, closed: bool = False) -> float:
    """Largest curvature of a branch estimated at the scale ``a`` [1/m].

    The branch is resampled at spacing ``a / 4`` by arc length; at every
    sample ``s`` the curvature of the circle through the points at
    ``s - a``, ``s`` and ``s + a`` is taken (``4 * area / product of sides``).
    A closed loop wraps around; an open branch shorter than ``2 a`` is judged
    by its two ends and its arc-length midpoint, and one shorter than ``a``
    (a stub between two nearby junctions, wholly inside one tool footprint)
    has no curvature at that scale and gives 0.

    Parameters
    ----------
    xy : (K, 2) float array [m]
    a : float
        Base length [m] (the filling radius).
    closed : bool
        Whether ``xy`` is a loop (``xy[0] == xy[-1]``) to wrap around.

    Examples
    --------
    >>> t = np.linspace(0, np.pi, 200)
    >>> round(branch_curvature(np.c_[0.5 * np.cos(t), 0.5 * np.sin(t)], 0.069), 1)
    2.0
    """
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    total = float(s[-1])
    if total <= 0 or (not closed and total < a):
        return 0.0
    h = a / 4.0
    if closed:
        n = max(8, int(math.ceil(total / h)))
        grid = np.linspace(0.0, total, n, endpoint=False)
        shift = max(1, int(round(a / (total / n))))
        pts = _interp(xy, s, grid)
        p0, p1, p2 = np.roll(pts, shift, axis=0), pts, np.roll(pts, -shift, axis=0)
    elif total < 2 * a:
        p = _interp(xy, s, np.array([0.0, total / 2, total]))
        p0, p1, p2 = p[:1], p[1:2], p[2:]
    else:
        n = max(3, int(math.ceil(total / h)) + 1)
        grid = np.linspace(0.0, total, n)
        shift = max(1, int(round(a / (total / (n - 1)))))
        pts = _interp(xy, s, grid)
        p0, p1, p2 = pts[:-2 * shift], pts[shift:-shift], pts[2 * shift:]
    return float(np.max(_circum_curvature(p0, p1, p2), initial=0.0))


def _interp(xy: np.ndarray, s: np.ndarray, grid: np.ndarray) -> np.ndarray:
    return np.column_stack((np.interp(grid, s, xy[:, 0]), np.interp(grid, s, xy[:, 1])))


def _circum_curvature(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    a_ = np.hypot(*(p1 - p0).T)
    b_ = np.hypot(*(p2 - p1).T)
    c_ = np.hypot(*(p2 - p0).T)
    cross = (p1 - p0)[:, 0] * (p2 - p0)[:, 1] - (p1 - p0)[:, 1] * (p2 - p0)[:, 0]
    den = a_ * b_ * c_
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(den > 0, 2.0 * np.abs(cross) / den, np.inf)
    return np.asarray(k)
