"""Stages 3-5: regions A_c / A_w, boustrophedon (Morse) decomposition, lanes.

A_c is the union of the crack-graph edges dilated by r (sensed while
servicing); A_w = W minus A_c is what is left to explore.  A_w is cut into
cells that are monotone along x (slice lines parallel to y, swept along x)
between critical slices; the Reeb graph G_w has the critical points as
vertices and the cells as edges.  Each cell is covered by boustrophedon
lanes parallel to y.

Algorithm (see :func:`decompose`):

1. A_w is snapped to a 1e-6 m grid so that numerical dust from the buffers'
   polygonal arcs cannot create spurious critical points.
2. Critical abscissae are the x of boundary vertices (runs of equal x count as
   one vertex) that are local x-extrema of their ring.
3. A_w is cut by vertical lines at those x into slab pieces; each piece is
   x-monotone because no critical vertex lies strictly inside its slab.
4. A piece is merged with its right neighbour when the adjacency across the
   cut line is one-to-one: the slice's connectivity does not change there, so
   the union stays monotone.  The merged pieces are the cells.
5. At every cut line the pieces that touch across it (positive-length shared
   side) and were not merged form a group: one Reeb vertex at its critical
   point.  A cell end without neighbours gets its own vertex (the midpoint
   of its end side, or the point where it ends).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

from doublecover.errors import InvalidScenarioError

__all__ = [
    "Cell",
    "Decomposition",
    "cell_lanes",
    "cell_sweep",
    "decompose",
    "sweep_length",
]

#: Grid [m] that A_w is snapped to before critical points are searched.
GRID = 1e-6
#: Default lane half-spacing as a fraction of r (h_max = 0.95 r).
H_MAX_FRACTION = 0.95
#: Relative shrink of r when shortening lanes, so that a polygonal buffer
#: (quad_segs=16 loses at most r * (1 - cos(pi/64)) ~ 1.2e-3 r) still covers.
R_MARGIN = 5e-3
#: Deepest bisection of a lane band that a non-convex cell may force; each
#: level halves the band, so thin needles of A_w down to width / 2**24 get a lane.
MAX_BISECT = 24
#: Segments per quarter circle of every buffer built here.
QUAD_SEGS = 16


@dataclass(frozen=True)
class Cell:
    """One monotone cell of A_w, an edge of the Reeb graph G_w.

    Attributes
    ----------
    id : int
        Index in :attr:`Decomposition.cells`.
    polygon : shapely.Polygon
        The cell, monotone along x (every slice x = const meets it in one
        interval); cells tile A_w.
    left, right : int
        Reeb vertices (indices into :attr:`Decomposition.reeb_pos`) at the
        cell's left (x_min) and right (x_max) ends.
    lanes : tuple of (2, 2) float arrays [m]
        Boustrophedon lanes ordered by x, each ``[[x, y_bottom], [x, y_top]]``;
        every point of the cell lies within r of some lane.
    """

    id: int
    polygon: Polygon
    left: int
    right: int
    lanes: tuple[np.ndarray, ...]

    @property
    def x_min(self) -> float:
        """Left end of the cell [m]."""
        return float(self.polygon.bounds[0])

    @property
    def x_max(self) -> float:
        """Right end of the cell [m]."""
        return float(self.polygon.bounds[2])


@dataclass(frozen=True)
class Decomposition:
    """The explored / sensed regions, the cells and the Reeb graph.

    Attributes
    ----------
    sensed : Polygon or MultiPolygon
        A_c, the crack edges dilated by r, clipped to W.
    free : Polygon or MultiPolygon
        A_w = W minus A_c (may be empty), snapped to a 1e-6 m grid; the cells
        tile exactly this geometry.
    cells : tuple of Cell
    reeb_pos : (n_w, 2) float array [m]
        Position of each Reeb vertex (its critical point).
    r : float
        Sensing radius [m] the decomposition was built for (NaN if unknown).
    """

    sensed: Polygon | MultiPolygon
    free: Polygon | MultiPolygon
    cells: tuple[Cell, ...]
    reeb_pos: np.ndarray
    r: float = field(default=math.nan)

    @property
    def n_reeb_vertices(self) -> int:
        """Number of Reeb vertices n_w."""
        return int(self.reeb_pos.shape[0])

    def reeb_edges(self) -> list[tuple[int, int, int]]:
        """Edges of G_w as ``(left vertex, right vertex, cell id)``, one per cell.

        Examples
        --------
        >>> d = decompose(box(0, 0, 2, 1), [], r=0.25)
        >>> d.reeb_edges()
        [(0, 1, 0)]
        """
        return [(c.left, c.right, c.id) for c in self.cells]

    def cyclomatic_number(self) -> int:
        """First Betti number of G_w: edges - vertices + connected components.

        For a Morse decomposition this equals the number of holes of A_w.
        """
        parent = list(range(self.n_reeb_vertices))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        components = self.n_reeb_vertices
        for a, b, _ in self.reeb_edges():
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
                components -= 1
        return len(self.cells) - self.n_reeb_vertices + components


# ---------------------------------------------------------------------------
# regions


def _polygonal(geom: shapely.Geometry) -> Polygon | MultiPolygon:
    """The polygonal part of ``geom`` (lines and points left by overlays dropped)."""
    parts = [p for p in shapely.get_parts(geom) if isinstance(p, Polygon) and not p.is_empty]
    extra = [
        q
        for p in shapely.get_parts(geom)
        if not isinstance(p, Polygon | LineString | Point) and not p.is_empty
        for q in shapely.get_parts(p)
        if isinstance(q, Polygon)
    ]
    parts += extra
    if not parts:
        return Polygon()
    if len(parts) == 1:
        return parts[0]
    return MultiPolygon(parts)


def _check_inputs(
    workspace: Polygon, service_lines: Sequence[np.ndarray], r: float
) -> list[np.ndarray]:
    if not isinstance(workspace, Polygon) or workspace.is_empty:
        raise InvalidScenarioError("workspace must be a non-empty shapely Polygon")
    if not workspace.is_valid:
        raise InvalidScenarioError(
            f"workspace polygon is invalid: {shapely.is_valid_reason(workspace)}"
        )
    if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
        raise InvalidScenarioError(f"sensing radius r must be a positive number, got {r!r}")
    lines = []
    for i, line in enumerate(service_lines):
        a = np.asarray(line, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
            raise InvalidScenarioError(
                f"service line {i} must be a (K, 2) array with K >= 1, got shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise InvalidScenarioError(f"service line {i} has NaN or infinite coordinates")
        lines.append(a)
    return lines


def _sensed_region(
    workspace: Polygon, lines: Sequence[np.ndarray], r: float
) -> Polygon | MultiPolygon:
    """A_c: every service line dilated by r (round caps), clipped to W."""
    if not lines:
        return Polygon()
    geoms = [LineString(a) if len(np.unique(a, axis=0)) > 1 else Point(a[0]) for a in lines]
    dilated = shapely.buffer(np.array(geoms, dtype=object), r, quad_segs=QUAD_SEGS)
    return _polygonal(shapely.intersection(shapely.union_all(dilated), workspace))


# ---------------------------------------------------------------------------
# critical points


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


def _critical_points(free: Polygon | MultiPolygon) -> np.ndarray:
    """(M, 3) array of ``(x, y_lo, y_hi)`` of every local x-extremum of dA_w."""
    pts: list[tuple[float, float, float]] = []
    for poly in shapely.get_parts(free):
        for ring in [poly.exterior, *poly.interiors]:
            pts.extend(_ring_extrema(np.asarray(ring.coords)))
    return np.array(pts, dtype=float).reshape(-1, 3)


# ---------------------------------------------------------------------------
# slab pieces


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
            shapely.is_valid(parts)
        ):
            g = shapely.intersection(free, box(x0, ymin, x1, ymax))
            parts = shapely.get_parts(g)
        for p in parts:
            if not isinstance(p, Polygon) or p.is_empty or p.area <= 0.0:
                continue
            c = np.asarray(p.exterior.coords)
            pieces.append(_Piece(s, p, c, float(c[:, 0].min()), float(c[:, 0].max())))
    return pieces


class _UnionFind:
    """Disjoint sets over the integers that were added (lazily) to it."""

    def __init__(self) -> None:
        self.parent: dict[int, int] = {}

    def find(self, i: int) -> int:
        p = self.parent
        p.setdefault(i, i)
        while p[i] != i:
            p[i] = p[p[i]]
            i = p[i]
        return i

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


# ---------------------------------------------------------------------------
# decomposition


def decompose(
    workspace: Polygon,
    service_lines: Sequence[np.ndarray],
    *,
    r: float,
    h_max: float | None = None,
    share_lanes: bool = True,
) -> Decomposition:
    """Regions A_c, A_w, boustrophedon cells of A_w, their lanes and the Reeb graph.

    Parameters
    ----------
    workspace : shapely.Polygon
        W, any valid polygon (possibly non-convex, with holes) [m].
    service_lines : sequence of (K, 2) float arrays [m]
        Paths the robot centre drives while servicing (the simplified crack
        edges); each is dilated by ``r`` into A_c.
    r : float
        Sensing radius [m].
    h_max : float, optional
        Largest lane half-spacing [m], default ``0.95 * r``; must be < r.
    share_lanes : bool
        After every cell got lanes covering it, drop (longest first) each
        lane whose footprint adds nothing to the coverage of A_w, so that a
        cell may rely on a neighbour's lane: the thin slivers that close
        critical points cut off a curved crack dilation otherwise cost
        several full-height lanes.  Every point of A_w stays within r of
        some lane; a cell may end with no lane of its own.  False keeps the
        classic per-cell lanes.

    Returns
    -------
    Decomposition
        Cells sorted by (x_min, y), Reeb vertices sorted by (x, y).

    Raises
    ------
    InvalidScenarioError
        Invalid workspace, radius or service lines.

    Examples
    --------
    A square hole in a rectangle splits A_w into four cells around a cycle:

    >>> import numpy as np
    >>> from shapely.geometry import box
    >>> d = decompose(box(0, 0, 4, 3), [np.array([[2.0, 1.5]])], r=0.5)
    >>> len(d.cells), d.n_reeb_vertices, d.cyclomatic_number()
    (4, 4, 1)
    """
    lines = _check_inputs(workspace, service_lines, r)
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    if not (math.isfinite(h_max) and 0 < h_max < r):
        raise InvalidScenarioError(f"lane half-spacing h_max must be in (0, r), got {h_max!r}")

    sensed = _sensed_region(workspace, lines, r)
    raw_free = workspace.difference(sensed) if not sensed.is_empty else workspace
    # Snapping removes the near-coincident vertices and needle slivers that
    # the overlay of many polygonal arcs leaves, which would otherwise each
    # become a critical point.
    # The second call drops the grid from the geometry's precision model, or
    # every later buffer / overlay on A_w or its cells would snap to it.
    with np.errstate(divide="ignore", invalid="ignore"):
        # GEOS's snapping reports harmless divisions (grid size 0 drops the
        # precision model again) through numpy's floating-point flags.
        free = _polygonal(shapely.set_precision(shapely.set_precision(raw_free, GRID), 0.0))
    empty = Decomposition(sensed, free, (), np.zeros((0, 2)), float(r))
    if free.is_empty:
        return empty

    crit = _critical_points(free)
    xmin, _, xmax, _ = free.bounds
    cuts = np.unique(np.concatenate([crit[:, 0], [xmin, xmax]]))
    scale = max(1.0, float(np.abs(free.bounds).max()))
    eps = 1e-9 * scale
    # Coordinates are on the GRID, so distinct critical x differ by >= GRID;
    # merging within eps only removes float noise.
    keep = np.concatenate([[True], np.diff(cuts) > eps])
    cuts = cuts[keep]

    pieces = _slab_pieces(free, cuts)
    n_slab = len(cuts) - 1
    by_slab: list[list[int]] = [[] for _ in range(n_slab)]
    for i, p in enumerate(pieces):
        by_slab[p.slab].append(i)

    uf = _UnionFind()
    # Per piece: the Reeb-vertex key of its left / right end, or None if the
    # piece was merged across that side.
    left_key: list[tuple[float, float] | None] = [None] * len(pieces)
    right_key: list[tuple[float, float] | None] = [None] * len(pieces)

    for j in range(1, n_slab):
        xj = float(cuts[j])
        lp, rp = by_slab[j - 1], by_slab[j]
        lsides = [pieces[i].side(xj, eps) if abs(pieces[i].xmax - xj) <= eps else None for i in lp]
        rsides = [pieces[i].side(xj, eps) if abs(pieces[i].xmin - xj) <= eps else None for i in rp]
        lv = [k for k, s in enumerate(lsides) if s is not None]
        rv = [k for k, s in enumerate(rsides) if s is not None]
        pairs: list[tuple[int, int]] = []
        if lv and rv:
            llo = np.array([lsides[k][0] for k in lv])  # type: ignore[index]
            lhi = np.array([lsides[k][1] for k in lv])  # type: ignore[index]
            rlo = np.array([rsides[k][0] for k in rv])  # type: ignore[index]
            rhi = np.array([rsides[k][1] for k in rv])  # type: ignore[index]
            overlap = np.minimum(lhi[:, None], rhi[None, :]) - np.maximum(
                llo[:, None], rlo[None, :]
            )
            for a, b in zip(*np.nonzero(overlap > eps), strict=True):
                pairs.append((lp[lv[a]], rp[rv[b]]))
        nright: dict[int, int] = {}
        nleft: dict[int, int] = {}
        for a, b in pairs:
            nright[a] = nright.get(a, 0) + 1
            nleft[b] = nleft.get(b, 0) + 1
        # Pieces touching across the cut (not merged) form groups: the
        # connected components of the left/right adjacency at this line.
        group = _UnionFind()
        merged: set[int] = set()
        for a, b in pairs:
            if nright[a] == 1 and nleft[b] == 1:
                # One-to-one: the slice interval passes the cut unchanged, so
                # the union stays monotone and no Reeb vertex is needed.
                uf.union(a, b)
                merged.update((a, b))
                continue
            group.union(a, b)
        members: dict[int, list[int]] = {}
        for i in list(group.parent):
            members.setdefault(group.find(i), []).append(i)
        lset = set(lp)
        for mem in members.values():
            key = _group_vertex(xj, mem, pieces, crit, eps)
            for i in mem:
                if i in lset:
                    right_key[i] = key
                else:
                    left_key[i] = key
        for i in lp:
            if i not in group.parent and i not in merged:
                right_key[i] = pieces[i].end_point(False, eps)
        for i in rp:
            if i not in group.parent and i not in merged:
                left_key[i] = pieces[i].end_point(True, eps)
    for i, p in enumerate(pieces):
        if p.slab == 0:
            left_key[i] = p.end_point(True, eps)
        if p.slab == n_slab - 1:
            right_key[i] = p.end_point(False, eps)

    # Assemble cells: a chain of pieces, one per consecutive slab.
    chains: dict[int, list[int]] = {}
    for i in range(len(pieces)):
        chains.setdefault(uf.find(i), []).append(i)
    raw_cells = []
    for mem in chains.values():
        mem.sort(key=lambda i: pieces[i].slab)
        lk, rk = left_key[mem[0]], right_key[mem[-1]]
        assert lk is not None and rk is not None
        if len(mem) == 1:
            poly = pieces[mem[0]].polygon
        else:
            poly = _as_polygon(shapely.union_all([pieces[i].polygon for i in mem]))
        raw_cells.append((poly, lk, rk))

    # Reeb vertices: identical positions are one vertex (e.g. two cells
    # pinched at a point share it).
    def rounded(k: tuple[float, float]) -> tuple[int, int]:
        return (round(k[0] / eps), round(k[1] / eps))

    exact: dict[tuple[int, int], tuple[float, float]] = {}
    for _, lk, rk in raw_cells:
        exact.setdefault(rounded(lk), lk)
        exact.setdefault(rounded(rk), rk)
    keys = sorted(exact, key=lambda k: exact[k])
    index = {k: n for n, k in enumerate(keys)}
    reeb_pos = np.array([exact[k] for k in keys], dtype=float).reshape(-1, 2)

    raw_cells.sort(key=lambda c: (c[0].bounds[0], c[0].bounds[1], c[0].bounds[3]))
    lane_sets = [_inside(workspace, cell_lanes(poly, r=r, h_max=h_max)) for poly, _, _ in raw_cells]
    if share_lanes:
        lane_sets = _prune_shared(lane_sets, free, r=r)
    cells = tuple(
        Cell(
            id=n,
            polygon=poly,
            left=index[rounded(lk)],
            right=index[rounded(rk)],
            lanes=lane_sets[n],
        )
        for n, (poly, lk, rk) in enumerate(raw_cells)
    )
    return Decomposition(sensed, free, cells, reeb_pos, float(r))


def _prune_shared(lane_sets: list[tuple[np.ndarray, ...]], free: shapely.Geometry, *, r: float
                  ) -> list[tuple[np.ndarray, ...]]:
    """Remove lanes (longest first) whose footprint in A_w others already cover.

    The footprints use ``r_eff`` like the lanes' own construction, so a
    removal never opens a gap that a polygonal r-buffer check would see.
    """
    r_eff = (1.0 - R_MARGIN) * r
    flat = [(c, k, ln) for c, lanes in enumerate(lane_sets) for k, ln in enumerate(lanes)]
    if len(flat) < 2:
        return lane_sets
    geoms = [_lane_geometry(ln).buffer(r_eff, quad_segs=QUAD_SEGS) for _, _, ln in flat]
    tree = shapely.STRtree(geoms)
    alive = np.ones(len(flat), dtype=bool)
    length = np.array([float(ln[1, 1] - ln[0, 1]) for _, _, ln in flat])
    shapely.prepare(free)
    for i in sorted(range(len(flat)), key=lambda i: (-length[i], i)):
        own = geoms[i].intersection(free)
        if own.is_empty:
            alive[i] = False
            continue
        others = [j for j in tree.query(geoms[i]) if j != i and alive[j]]
        if not others:
            continue
        rest = own.difference(shapely.union_all([geoms[j] for j in others]))
        if rest.area <= 1e-9 * own.area:
            alive[i] = False
    out: list[list[np.ndarray]] = [[] for _ in lane_sets]
    for (c, _, ln), keep in zip(flat, alive, strict=True):
        if keep:
            out[c].append(ln)
    return [tuple(ls) for ls in out]


def _lane_geometry(lane: np.ndarray) -> shapely.Geometry:
    return LineString(lane) if lane[1, 1] > lane[0, 1] else Point(lane[0])


def _inside(workspace: Polygon, lanes: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Lanes clipped to W itself.

    Snapping A_w to the grid can move a cell corner up to GRID / 2 outside W;
    a lane there is shortened by that much, which the r_eff margin absorbs.
    """
    geoms = [LineString(ln) if ln[1, 1] > ln[0, 1] else Point(ln[0]) for ln in lanes]
    ok = shapely.covers(workspace, np.array(geoms, dtype=object))
    if bool(np.all(ok)):
        return lanes
    out = []
    for lane, good in zip(lanes, ok, strict=True):
        if good:
            out.append(lane)
            continue
        x, lo, hi = float(lane[0, 0]), float(lane[0, 1]), float(lane[1, 1])
        _, y0, _, y1 = workspace.bounds
        cut = shapely.intersection(workspace, LineString([(x, y0 - 1.0), (x, y1 + 1.0)]))
        spans = [(g.bounds[1], g.bounds[3]) for g in shapely.get_parts(cut) if not g.is_empty]
        if not spans:
            out.append(lane)
            continue
        # The W-slice interval nearest to the lane (they overlap but for noise).
        b0, b1 = min(spans, key=lambda sp: max(sp[0] - hi, lo - sp[1], 0.0))
        a, c = min(max(lo, b0), b1), min(max(hi, b0), b1)
        out.append(np.array([[x, a], [x, c]]))
    return tuple(out)


def _as_polygon(geom: shapely.Geometry) -> Polygon:
    """The single polygon of a union of edge-adjacent pieces."""
    if isinstance(geom, Polygon):
        return geom
    # Float noise on the shared cut edge can leave a hairline gap; closing by
    # a sub-grid buffer restores one polygon without moving the outline.
    parts = [p for p in shapely.get_parts(geom) if isinstance(p, Polygon)]
    return max(parts, key=lambda p: p.area)


def _group_vertex(
    x: float,
    members: list[int],
    pieces: list[_Piece],
    crit: np.ndarray,
    eps: float,
) -> tuple[float, float]:
    """Reeb vertex of a group of pieces meeting at the cut line ``x``."""
    spans = []
    for i in members:
        p = pieces[i]
        s = p.side(x, eps)
        if s is not None:
            spans.append(s)
    lo = min(s[0] for s in spans)
    hi = max(s[1] for s in spans)
    on = crit[(np.abs(crit[:, 0] - x) <= eps) & (crit[:, 2] >= lo - eps) & (crit[:, 1] <= hi + eps)]
    mid = 0.5 * (lo + hi)
    if len(on) == 0:
        return x, mid
    yc = 0.5 * (on[:, 1] + on[:, 2])
    return x, float(yc[np.argmin(np.abs(yc - mid))])


# ---------------------------------------------------------------------------
# lanes


def _slice(poly: Polygon, x: float) -> tuple[float, float] | None:
    """y-interval of a monotone polygon on the vertical line ``x``."""
    _, ymin, _, ymax = poly.bounds
    g = shapely.intersection(poly, LineString([(x, ymin - 1.0), (x, ymax + 1.0)]))
    if g.is_empty:
        return None
    b = g.bounds
    return float(b[1]), float(b[3])


def _band_lane(poly: Polygon, x0: float, x1: float, r: float
               ) -> tuple[np.ndarray | None, bool]:
    """The lane at the centre of band [x0, x1] and whether it was clamped.

    The lane spans the band's y-extent shortened at both ends by
    ``sqrt(r_eff^2 - h^2)``, never shorter than a point at mid-height, and
    clamped to the cell's slice at its abscissa.  Unclamped, it is within
    ``r_eff`` of every point of the band's bounding rectangle; clamped, the
    caller checks the band's coverage.  None when the band holds no area.
    """
    h = 0.5 * (x1 - x0)
    xc = 0.5 * (x0 + x1)
    band = shapely.clip_by_rect(poly, x0, poly.bounds[1] - 1.0, x1, poly.bounds[3] + 1.0)
    if band.is_empty or band.area <= 0:
        return None, False
    _, ymin, _, ymax = band.bounds
    sl = _slice(poly, xc)
    if sl is None:
        return None, True
    a, b = sl
    s = math.sqrt(max((r * (1.0 - R_MARGIN)) ** 2 - h * h, 0.0))
    lo_t, hi_t = ymin + s, ymax - s
    if lo_t > hi_t:
        lo_t = hi_t = 0.5 * (ymin + ymax)
    # Clamping to the slice keeps the lane inside the cell (and so in W).
    lo, hi = min(max(lo_t, a), b), min(max(hi_t, a), b)
    return np.array([[xc, lo], [xc, hi]]), not (lo == lo_t and hi == hi_t)


def cell_lanes(polygon: Polygon, *, r: float, h_max: float | None = None) -> tuple[np.ndarray, ...]:
    """Boustrophedon lanes parallel to y covering a monotone cell within r.

    The cell's x-range is split into ``n = ceil(width / (2 h_max))`` bands of
    equal width; lane i runs along its band's centre over the band's y-extent
    shortened at both ends by ``sqrt(r_eff^2 - h^2)`` (h = band half-width,
    r_eff slightly below r) but never shorter than a point at mid-height, and
    clamped to the cell's own slice.  A clamped lane may miss part of its
    band (a steep or curved boundary); the band is then checked against the
    footprints of its own lane *and its neighbours'* (a steep wall falling
    away from one lane is swept by the next one), and bisected only if
    something is still uncovered.

    Parameters
    ----------
    polygon : shapely.Polygon
        An x-monotone cell [m].
    r : float
        Sensing radius [m].
    h_max : float, optional
        Largest half-spacing [m], default ``0.95 * r``.

    Returns
    -------
    tuple of (2, 2) float arrays [m]
        ``[[x, y_bottom], [x, y_top]]`` ordered by x.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> lanes = cell_lanes(box(0, 0, 1, 2), r=0.3)
    >>> len(lanes), [round(float(l[0, 0]), 3) for l in lanes]
    (2, [0.25, 0.75])
    """
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    x0, y0, x1, y1 = polygon.bounds
    width = x1 - x0
    n = max(1, math.ceil(width / (2.0 * h_max) - 1e-12))
    edges = np.linspace(x0, x1, n + 1)
    bands: list[tuple[float, float, int]] = [(float(edges[k]), float(edges[k + 1]), 0)
                                             for k in range(n)]
    memo: dict[tuple[float, float], tuple[np.ndarray | None, bool]] = {}

    def lane_of(band: tuple[float, float, int]) -> tuple[np.ndarray | None, bool]:
        key = (band[0], band[1])
        if key not in memo:
            memo[key] = _band_lane(polygon, band[0], band[1], r)
        return memo[key]

    def reach(lane: np.ndarray | None) -> shapely.Geometry:
        if lane is None:
            return Polygon()
        return _lane_geometry(lane).buffer(r, quad_segs=QUAD_SEGS)

    for _ in range(MAX_BISECT):
        results = [lane_of(b) for b in bands]
        split: list[int] = []
        for k, (band, (_, clamped)) in enumerate(zip(bands, results, strict=True)):
            if not clamped or band[2] >= MAX_BISECT:
                continue
            part = shapely.clip_by_rect(polygon, band[0], y0 - 1.0, band[1], y1 + 1.0)
            near = [results[i][0] for i in (k - 1, k, k + 1) if 0 <= i < len(bands)]
            rest = part.difference(shapely.union_all([reach(ln) for ln in near]))
            if rest.area > 1e-9 * max(part.area, 1e-12):
                split.append(k)
        if not split:
            break
        new: list[tuple[float, float, int]] = []
        for k, band in enumerate(bands):
            if k in split:
                xm = 0.5 * (band[0] + band[1])
                new += [(band[0], xm, band[2] + 1), (xm, band[1], band[2] + 1)]
            else:
                new.append(band)
        bands = new
    return tuple(lane for lane, _ in (lane_of(b) for b in bands) if lane is not None)


# ---------------------------------------------------------------------------
# sweeps


def _hop(cell: Cell, p: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
    """Intermediate points of a hop from ``p`` to ``q`` that keep it inside the cell.

    Between consecutive vertex abscissae a monotone cell is a trapezoid
    (convex), so clamping the straight hop to the cell's slice at every vertex
    x in between yields a polyline inside the cell; it is the straight hop
    whenever that already lies inside.
    """
    lo_x, hi_x = sorted((float(p[0]), float(q[0])))
    xs = np.unique(np.asarray(cell.polygon.exterior.coords)[:, 0])
    xs = xs[(xs > lo_x) & (xs < hi_x)]
    out = []
    for x in xs if p[0] < q[0] else xs[::-1]:
        t = (x - p[0]) / (q[0] - p[0])
        y = p[1] + t * (q[1] - p[1])
        sl = _slice(cell.polygon, float(x))
        if sl is None:
            continue
        yc = min(max(y, sl[0]), sl[1])
        if yc != y:
            out.append(np.array([x, yc]))
    return out


def cell_hop(cell: Cell, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The hop from lane end ``p`` to the next lane's start ``q``, inside the cell, (K, 2) [m]."""
    return np.vstack([p, *_hop(cell, p, q), q])


def cell_sweep(cell: Cell, *, reverse: bool = False, start_top: bool = True) -> np.ndarray:
    """The boustrophedon path through all lanes of a cell.

    Parameters
    ----------
    cell : Cell
    reverse : bool
        Sweep right to left instead of left to right.
    start_top : bool
        Drive the first lane downward (start at its top) instead of upward.

    Returns
    -------
    (K, 2) float array [m]
        Lanes alternate direction; consecutive lanes are joined by hops that
        are straight unless the cell boundary forces a bend.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> d = decompose(box(0, 0, 1, 2), [], r=0.3)
    >>> cell_sweep(d.cells[0], reverse=False, start_top=True).round(3).tolist()[:3]
    [[0.25, 1.837], [0.25, 0.163], [0.75, 0.163]]
    """
    lanes = cell.lanes[::-1] if reverse else cell.lanes
    pts: list[np.ndarray] = []
    down = start_top
    for lane in lanes:
        a, b = (lane[1], lane[0]) if down else (lane[0], lane[1])
        if pts:
            pts.extend(_hop(cell, pts[-1], a))
        pts.extend([a, b])
        down = not down
    if not pts:
        return np.zeros((0, 2))
    path = np.array(pts, dtype=float)
    keep = np.concatenate([[True], np.any(np.diff(path, axis=0) != 0.0, axis=1)])
    return path[keep]


def sweep_length(cell: Cell, *, reverse: bool = False, start_top: bool = True) -> float:
    """Length [m] of :func:`cell_sweep` for the same variant.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> d = decompose(box(0, 0, 1, 2), [], r=0.3)
    >>> round(sweep_length(d.cells[0]), 3)
    3.848
    """
    path = cell_sweep(cell, reverse=reverse, start_top=start_top)
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
