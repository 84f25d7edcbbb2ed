"""Stage 4: boustrophedon (Morse) cells of A_w and the Reeb graph G_w.

1. Critical abscissae are the x of boundary vertices (runs of equal x count
   as one vertex) that are local x-extrema of their ring.
2. A_w is cut by vertical lines at those x into slab pieces; each piece is
   x-monotone because no critical vertex lies strictly inside its slab.
3. A piece is merged with its right neighbour when the adjacency across the
   cut line is one-to-one: the slice's connectivity does not change there,
   so the union stays monotone.  The merged pieces are the cells.
4. At every cut line the pieces that touch across it (positive-length shared
   side) and were not merged form a group: one Reeb vertex at its critical
   point.  A cell end without neighbours gets its own vertex (the midpoint
   of its end side, or the point where it ends).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from networkx.utils import UnionFind
from shapely.geometry import MultiPolygon, Polygon, box

#: A cell before it has lanes: polygon, left and right Reeb-vertex keys.
RawCell = tuple[Polygon, tuple[float, float], tuple[float, float]]


def _ring_extrema(coords: np.ndarray) -> list[tuple[float, float, float]]:
    """Local x-extrema of a closed ring as ``(x, y_lo, y_hi)``.

    Runs of consecutive vertices with equal x (vertical edges) count as one
    vertex; ``y_lo, y_hi`` is the run's y-range.
    """
    xy = coords[:-1] if len(coords) > 1 and np.array_equal(coords[0], coords[-1]) else coords
    n = len(xy)
    if n < 3:
        return []
    x = xy[:, 0]
    start = np.flatnonzero(x != np.roll(x, 1))
    if len(start) < 2:
        return []
    # Rotate so that a run starts at index 0; then runs are start[k]:start[k+1].
    xy = np.roll(xy, -start[0], axis=0)
    start = start - start[0]
    xr = xy[start, 0]
    prev, nxt = np.roll(xr, 1), np.roll(xr, -1)
    is_ext = ((xr < prev) & (xr < nxt)) | ((xr > prev) & (xr > nxt))
    ends = np.append(start[1:], n)
    out = []
    for k in np.flatnonzero(is_ext):
        ys = xy[start[k] : ends[k], 1]
        out.append((float(xr[k]), float(ys.min()), float(ys.max())))
    return out


def critical_points(free: Polygon | MultiPolygon) -> np.ndarray:
    """(M, 3) array of ``(x, y_lo, y_hi)`` of every local x-extremum of dA_w."""
    pts: list[tuple[float, float, float]] = []
    for poly in shapely.get_parts(free):
        for ring in [poly.exterior, *poly.interiors]:
            pts.extend(_ring_extrema(np.asarray(ring.coords)))
    return np.array(pts, dtype=float).reshape(-1, 3)


@dataclass
class _Piece:
    slab: int
    polygon: Polygon
    coords: np.ndarray  # exterior ring, closed
    xmin: float
    xmax: float

    def side(self, x: float, eps: float) -> tuple[float, float] | None:
        """y-interval of the piece's boundary edges lying on the line ``x`` (None if a point)."""
        c = self.coords
        on = np.abs(c[:, 0] - x) <= eps
        edge_on = on[:-1] & on[1:]
        if not edge_on.any():
            return None
        idx = np.flatnonzero(edge_on)
        ys = np.concatenate([c[idx, 1], c[idx + 1, 1]])
        return float(ys.min()), float(ys.max())

    def end_point(self, left: bool, eps: float) -> tuple[float, float]:
        """Midpoint of the piece's extreme vertices on its left or right end."""
        x = self.xmin if left else self.xmax
        c = self.coords
        ys = c[np.abs(c[:, 0] - x) <= eps, 1]
        return x, float(0.5 * (ys.min() + ys.max()))


def _slab_pieces(free: Polygon | MultiPolygon, cuts: np.ndarray) -> list[_Piece]:
    """Components of A_w between consecutive cut abscissae."""
    ymin, ymax = free.bounds[1] - 1.0, free.bounds[3] + 1.0
    pieces: list[_Piece] = []
    for s in range(len(cuts) - 1):
        x0, x1 = float(cuts[s]), float(cuts[s + 1])
        # clip_by_rect is ~10x faster than a general intersection but may
        # return a polygon whose hole touches its shell twice (invalid); the
        # overlay then splits it properly.
        g = shapely.clip_by_rect(free, x0, ymin, x1, ymax)
        parts = shapely.get_parts(g)
        if not all(isinstance(p, Polygon) and not p.interiors for p in parts) or not all(
                shapely.is_valid(parts)):
            g = shapely.intersection(free, box(x0, ymin, x1, ymax))
            parts = shapely.get_parts(g)
        for p in parts:
            if not isinstance(p, Polygon) or p.is_empty or p.area <= 0.0:
                continue
            c = np.asarray(p.exterior.coords)
            pieces.append(_Piece(s, p, c, float(c[:, 0].min()), float(c[:, 0].max())))
    return pieces


def _group_vertex(x: float, members: list[int], pieces: list[_Piece], crit: np.ndarray,
                  eps: float) -> tuple[float, float]:
    """Reeb vertex of a group of pieces meeting at the cut line ``x``."""
    spans = [s for s in (pieces[i].side(x, eps) for i in members) if s is not None]
    lo = min(s[0] for s in spans)
    hi = max(s[1] for s in spans)
    on = crit[(np.abs(crit[:, 0] - x) <= eps) & (crit[:, 2] >= lo - eps) & (crit[:, 1] <= hi + eps)]
    mid = 0.5 * (lo + hi)
    if len(on) == 0:
        return x, mid
    yc = 0.5 * (on[:, 1] + on[:, 2])
    return x, float(yc[np.argmin(np.abs(yc - mid))])


def _touching_pairs(xj: float, lp: list[int], rp: list[int], pieces: list[_Piece], eps: float
                    ) -> list[tuple[int, int]]:
    """Pairs (left piece, right piece) sharing a positive length of the cut line ``xj``."""
    lsides = {i: pieces[i].side(xj, eps) for i in lp if abs(pieces[i].xmax - xj) <= eps}
    rsides = {i: pieces[i].side(xj, eps) for i in rp if abs(pieces[i].xmin - xj) <= eps}
    lv = [(i, s) for i, s in lsides.items() if s is not None]
    rv = [(i, s) for i, s in rsides.items() if s is not None]
    if not lv or not rv:
        return []
    llo, lhi = np.array([s[0] for _, s in lv]), np.array([s[1] for _, s in lv])
    rlo, rhi = np.array([s[0] for _, s in rv]), np.array([s[1] for _, s in rv])
    overlap = np.minimum(lhi[:, None], rhi[None, :]) - np.maximum(llo[:, None], rlo[None, :])
    return [(lv[a][0], rv[b][0]) for a, b in zip(*np.nonzero(overlap > eps), strict=True)]


@dataclass
class _Keys:
    """Per piece: the Reeb-vertex key of its left / right end (None: merged across)."""

    left: list[tuple[float, float] | None]
    right: list[tuple[float, float] | None]


def _link_across_cut(xj: float, lp: list[int], rp: list[int], pieces: list[_Piece],
                     crit: np.ndarray, eps: float, chains: UnionFind, keys: _Keys) -> None:
    """Merge the one-to-one pairs at cut ``xj`` into ``chains``; key the other ends."""
    pairs = _touching_pairs(xj, lp, rp, pieces, eps)
    n_right = {a: sum(1 for p in pairs if p[0] == a) for a, _ in pairs}
    n_left = {b: sum(1 for p in pairs if p[1] == b) for _, b in pairs}
    group = UnionFind()
    merged: set[int] = set()
    for a, b in pairs:
        if n_right[a] == 1 and n_left[b] == 1:
            # One-to-one: the slice interval passes the cut unchanged, so
            # the union stays monotone and no Reeb vertex is needed.
            chains.union(a, b)
            merged.update((a, b))
        else:
            group.union(a, b)
    lset = set(lp)
    for members in group.to_sets():
        mem = sorted(members)
        key = _group_vertex(xj, mem, pieces, crit, eps)
        for i in mem:
            if i in lset:
                keys.right[i] = key
            else:
                keys.left[i] = key
    grouped = set(group.parents)
    for i in lp:
        if i not in grouped and i not in merged:
            keys.right[i] = pieces[i].end_point(False, eps)
    for i in rp:
        if i not in grouped and i not in merged:
            keys.left[i] = pieces[i].end_point(True, eps)


def _as_polygon(geom: shapely.Geometry, eps: float) -> Polygon:
    """The single polygon of a union of edge-adjacent pieces.

    Float noise on a shared cut edge can leave a hairline gap that splits
    the union; closing it by a sub-grid buffer restores one polygon without
    moving the outline (by more than ``eps``).
    """
    if isinstance(geom, Polygon):
        return geom
    closed = geom.buffer(eps, join_style="mitre").buffer(-eps, join_style="mitre")
    if isinstance(closed, Polygon) and abs(closed.area - geom.area) <= 1e-6 * geom.area:
        return closed
    parts = sorted((p for p in shapely.get_parts(geom) if isinstance(p, Polygon)),
                   key=lambda p: -p.area)
    # Only dust may be dropped: anything larger would leave part of A_w untiled.
    if parts and geom.area - parts[0].area <= 1e-9 * max(geom.area, 1e-12):
        return parts[0]
    raise AssertionError(  # an internal invariant: adjacent slab pieces form one polygon
        f"cell pieces do not form one polygon ({geom.geom_type}, area {geom.area:.3g})")


def boustrophedon_cells(free: Polygon | MultiPolygon) -> list[RawCell]:
    """Monotone cells of A_w with the keys (positions) of their end Reeb vertices.

    Cells are sorted by ``(x_min, y_min, y_max)`` of their polygons.
    """
    crit = critical_points(free)
    xmin, _, xmax, _ = free.bounds
    cuts = np.unique(np.concatenate([crit[:, 0], [xmin, xmax]]))
    eps = 1e-9 * max(1.0, float(np.abs(free.bounds).max()))
    # Coordinates are on the grid, so distinct critical x differ by >= the
    # grid; merging within eps only removes float noise.
    cuts = cuts[np.concatenate([[True], np.diff(cuts) > eps])]
    pieces = _slab_pieces(free, cuts)
    n_slab = len(cuts) - 1
    by_slab: list[list[int]] = [[] for _ in range(n_slab)]
    for i, p in enumerate(pieces):
        by_slab[p.slab].append(i)
    chains = UnionFind(range(len(pieces)))
    keys = _Keys([None] * len(pieces), [None] * len(pieces))
    for j in range(1, n_slab):
        _link_across_cut(float(cuts[j]), by_slab[j - 1], by_slab[j], pieces, crit, eps,
                         chains, keys)
    for i, p in enumerate(pieces):
        if p.slab == 0:
            keys.left[i] = p.end_point(True, eps)
        if p.slab == n_slab - 1:
            keys.right[i] = p.end_point(False, eps)
    raw: list[RawCell] = []
    for members in chains.to_sets():
        mem = sorted(members, key=lambda i: pieces[i].slab)
        lk, rk = keys.left[mem[0]], keys.right[mem[-1]]
        assert lk is not None and rk is not None
        poly = (pieces[mem[0]].polygon if len(mem) == 1 else
                _as_polygon(shapely.union_all([pieces[i].polygon for i in mem]), eps))
        raw.append((poly, lk, rk))
    raw.sort(key=lambda c: (c[0].bounds[0], c[0].bounds[1], c[0].bounds[3]))
    return raw


def reeb_vertices(raw: list[RawCell], eps: float
                  ) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Reeb vertex positions sorted by (x, y) and each cell's (left, right) vertex.

    Keys within ``eps`` are one vertex (two cells pinched at a point share it).
    """
    def rounded(k: tuple[float, float]) -> tuple[int, int]:
        return (round(k[0] / eps), round(k[1] / eps))

    exact: dict[tuple[int, int], tuple[float, float]] = {}
    for _, lk, rk in raw:
        exact.setdefault(rounded(lk), lk)
        exact.setdefault(rounded(rk), rk)
    order = sorted(exact, key=lambda k: exact[k])
    index = {k: n for n, k in enumerate(order)}
    pos = np.array([exact[k] for k in order], dtype=float).reshape(-1, 2)
    return pos, [(index[rounded(lk)], index[rounded(rk)]) for _, lk, rk in raw]
