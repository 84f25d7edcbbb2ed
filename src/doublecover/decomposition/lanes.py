"""Stage 5: boustrophedon lanes, parallel to y, that sense every point of A_w.

Two layouts:

- **site** (the default, :func:`site_lanes`): one family of parallel lanes
  over the whole site, ``x = x_0 + j s`` with spacing ``s = 2 h_max``; a
  cell's lanes are the pieces of those lines inside it, so neighbouring
  cells line up and no cell rounds its lane count up on its own.  Pieces
  are then pruned and trimmed by a greedy set cover with exact geometry:
  each piece, longest first, keeps only the part of its footprint that no
  other piece already senses (A_c, sensed while servicing, is not part of
  A_w and needs no lane), and is dropped when that part is empty.  The
  offset ``x_0`` is the one of a few candidates that minimises the kept
  length plus the hops between lanes.
- **cell** (:func:`cell_lanes`, the paper's): every cell laned on its own,
  ``ceil(width / 2 h_max)`` equal bands, bisected where a steep wall leaves
  part of a band unsensed.

Every lane is ``[[x, y_bottom], [x, y_top]]`` inside its cell (hence in W),
and every point of A_w lies within ``r_eff = (1 - R_MARGIN) r`` of a lane.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from doublecover.geometry import QUAD_SEGS, distance_matrix
from doublecover.parallel import map_forked

#: Default lane half-spacing as a fraction of r (h_max = 0.95 r).
H_MAX_FRACTION = 0.95
#: Relative shrink of r when shortening lanes, so that a polygonal buffer
#: (quad_segs=16 loses at most r * (1 - cos(pi/64)) ~ 1.2e-3 r) still covers.
R_MARGIN = 5e-3
#: Radius of the polygonal footprints that coverage is checked with, as a
#: fraction of r: its inscribed circle (x cos(pi/64)) still holds every disc of
#: radius r_eff, and the polygon lies inside the polygonal r-buffer that the
#: metrics use.
R_CHECK = 1.0 - 3e-3
#: Deepest bisection of a lane band that a non-convex cell may force; each
#: level halves the band, so thin needles of A_w down to width / 2**24 get a lane.
MAX_BISECT = 24
#: Offsets of the site lane family tried (evenly spaced over one spacing).
N_OFFSETS = 2
#: Rounds of local repair before a still unsensed cell falls back to its own lanes.
REPAIR_ROUNDS = 3
#: Trim lane ends to what only they sense (False: only drop whole lanes).
TRIM = True
#: Sites of at least this many cells lay out one lane family in a forked child.
FORKED_CELLS = 16

Lanes = tuple[np.ndarray, ...]


def lane_geometry(lane: np.ndarray) -> shapely.Geometry:
    """A lane as a LineString (a Point when it has shrunk to one)."""
    return LineString(lane) if lane[1, 1] > lane[0, 1] else Point(lane[0])


def lane_length(lane: np.ndarray) -> float:
    """Length of a lane [m]."""
    return float(lane[1, 1] - lane[0, 1])


def footprint(lane: np.ndarray, r: float) -> shapely.Geometry:
    """The lane's sensing footprint: the lane dilated by ``r``."""
    return lane_geometry(lane).buffer(r, quad_segs=QUAD_SEGS)


class _Footprints:
    """Footprints at ``R_CHECK r``, each lane's buffered once.

    One layout's coverage checks and set cover see the same lanes again and
    again (every repair round, then both pruning orders).
    """

    def __init__(self, r: float) -> None:
        self.r = R_CHECK * r
        self._memo: dict[bytes, shapely.Geometry] = {}

    def __call__(self, lane: np.ndarray) -> shapely.Geometry:
        key = lane.tobytes()
        geom = self._memo.get(key)
        if geom is None:
            geom = self._memo[key] = footprint(lane, self.r)
        return geom


def clip_lanes(workspace: Polygon, lanes: Lanes) -> Lanes:
    """Lanes clipped to W itself.

    Snapping A_w to the grid can move a cell corner up to GRID / 2 outside W;
    a lane there is shortened by that much, which the r_eff margin absorbs.
    """
    geoms = [lane_geometry(ln) for ln in lanes]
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


def slice_of(poly: Polygon, x: float) -> tuple[float, float] | None:
    """y-interval of a monotone polygon on the vertical line ``x``."""
    _, ymin, _, ymax = poly.bounds
    g = shapely.intersection(poly, LineString([(x, ymin - 1.0), (x, ymax + 1.0)]))
    if g.is_empty:
        return None
    b = g.bounds
    return float(b[1]), float(b[3])


def _band_lane(poly: Polygon, x0: float, x1: float, r: float, *, xc: float | None = None
               ) -> tuple[np.ndarray | None, bool]:
    """The lane at abscissa ``xc`` (default: the centre) of band [x0, x1], and if it was clamped.

    The lane spans the band's y-extent shortened at both ends by
    ``sqrt(r_eff^2 - h^2)`` (h: the farthest the band reaches from ``xc``),
    never shorter than a point at mid-height, and clamped to the cell's slice
    at its abscissa.  Unclamped, it is within ``r_eff`` of every point of the
    band's bounding rectangle; clamped, the caller checks the band's
    coverage.  None when the band holds no area.
    """
    if xc is None:
        xc = 0.5 * (x0 + x1)
    h = max(xc - x0, x1 - xc)
    band = shapely.clip_by_rect(poly, x0, poly.bounds[1] - 1.0, x1, poly.bounds[3] + 1.0)
    if band.is_empty or band.area <= 0:
        return None, False
    _, ymin, _, ymax = band.bounds
    sl = slice_of(poly, xc)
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


def cell_lanes(polygon: Polygon, *, r: float, h_max: float | None = None) -> Lanes:
    """Boustrophedon lanes parallel to y covering one monotone cell on its own within r.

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
    n = max(1, math.ceil((x1 - x0) / (2.0 * h_max) - 1e-12))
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
        return Polygon() if lane is None else footprint(lane, r)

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


def prune_shared(lane_sets: Sequence[Lanes], free: shapely.Geometry, *, r: float,
                 trim: bool = False, longest_first: bool = True) -> list[Lanes]:
    """Greedy set cover of A_w by the lanes: drop what others already sense.

    Each lane in turn (longest first, or shortest first) keeps only what it
    alone senses of A_w given every lane still kept: it is dropped when that
    is nothing, and with ``trim`` it is shortened to the shortest piece that
    still senses all of it.  Coverage
    of A_w is an invariant of every step.  The footprints use ``r_eff`` like
    the lanes' own construction, so a removal never opens a gap that a
    polygonal r-buffer check would see.
    """
    flat = [(c, ln) for c, lanes in enumerate(lane_sets) for ln in lanes]
    if len(flat) < 2 and not trim:
        return list(lane_sets)
    return _Cover(lane_sets, free, _Footprints(r)).prune(trim=trim, longest_first=longest_first)


class _Cover:
    """The lanes of a layout, their footprints and what each senses of A_w.

    A lane is only trimmed at its own turn of :meth:`prune`, so what its
    untrimmed footprint senses of A_w is the same for every order: computed
    once here, it serves both orders that :func:`site_lanes` tries.
    """

    def __init__(self, lane_sets: Sequence[Lanes], free: shapely.Geometry,
                 fp: _Footprints) -> None:
        self.lane_sets = lane_sets
        self.fp = fp
        # The polygonal footprint is inscribed in its disc: trim to its inner radius.
        self.r_in = fp.r * math.cos(math.pi / (4 * QUAD_SEGS))
        self.cells = [c for c, lanes in enumerate(lane_sets) for _ in lanes]
        self.lanes = [ln for lanes in lane_sets for ln in lanes]
        self.geoms = [fp(ln) for ln in self.lanes]
        shapely.prepare(free)
        # Clipping A_w to the footprint's box first keeps the overlay small.
        self.owns = [g.intersection(shapely.clip_by_rect(free, *g.bounds)) for g in self.geoms]

    def prune(self, *, trim: bool, longest_first: bool) -> list[Lanes]:
        """The greedy set cover in one order (see :func:`prune_shared`)."""
        lanes, geoms = list(self.lanes), list(self.geoms)
        tree = shapely.STRtree(geoms)
        alive = np.ones(len(lanes), dtype=bool)
        sign = -1.0 if longest_first else 1.0
        for i in sorted(range(len(lanes)), key=lambda i: (sign * lane_length(lanes[i]), i)):
            own = self.owns[i]
            if own.area <= 0.0:
                alive[i] = False
                continue
            need = own
            for j in tree.query(geoms[i]):
                if j != i and alive[j]:
                    need = need.difference(geoms[j])
                    if need.area <= 1e-9 * own.area:
                        break
            if need.area <= 1e-9 * own.area:
                alive[i] = False
            elif trim:
                lanes[i] = _trimmed(lanes[i], need, self.r_in)
                geoms[i] = self.fp(lanes[i])
        out: list[list[np.ndarray]] = [[] for _ in self.lane_sets]
        for c, ln, keep in zip(self.cells, lanes, alive, strict=True):
            if keep:
                out[c].append(ln)
        return [tuple(ls) for ls in out]


def _trimmed(lane: np.ndarray, need: shapely.Geometry, r: float) -> np.ndarray:
    """The shortest sub-lane of ``lane`` within ``r`` of every point of ``need``.

    A vertical segment [y0, y1] at x is within r of q iff y0 <= q_y + w and
    y1 >= q_y - w with w = sqrt(r^2 - (q_x - x)^2).  The first bound is concave
    in q and the second convex, so their extremes over the polygon ``need``
    are at its vertices: the trim is exact.
    """
    x, o0, o1 = float(lane[0, 0]), float(lane[0, 1]), float(lane[1, 1])
    q = shapely.get_coordinates(need)
    if len(q) == 0:
        return lane
    w = np.sqrt(np.maximum(r * r - (q[:, 0] - x) ** 2, 0.0))
    top_of_start = float(np.min(q[:, 1] + w))  # y0 may be at most this
    bottom_of_end = float(np.max(q[:, 1] - w))  # y1 must be at least this
    if top_of_start <= bottom_of_end:
        y0, y1 = max(o0, top_of_start), min(o1, bottom_of_end)
    else:
        y0 = y1 = min(max(0.5 * (top_of_start + bottom_of_end), o0), o1)
    if y0 > y1:  # numerical: keep the lane as it was
        return lane
    return np.array([[x, y0], [x, y1]])


# ---------------------------------------------------------------------------
# the site layout


def _candidates(cells: Sequence[Polygon], lines: np.ndarray, r: float, h: float
                ) -> list[list[np.ndarray]]:
    """Per cell: the pieces of the site lines inside it (a lane at its centre if none)."""
    out: list[list[np.ndarray]] = []
    for poly in cells:
        x0, _, x1, _ = poly.bounds
        inner = lines[(lines > x0 + 1e-9) & (lines < x1 - 1e-9)]
        lanes: list[np.ndarray] = []
        for x in inner:
            lane, _ = _band_lane(poly, max(x0, x - h), min(x1, x + h), r, xc=float(x))
            if lane is not None:
                lanes.append(lane)
        if not lanes:
            lane, _ = _band_lane(poly, x0, x1, r)
            if lane is not None:
                lanes.append(lane)
        out.append(lanes)
    return out


def _unsensed(cells: Sequence[Polygon], lane_sets: Sequence[Sequence[np.ndarray]],
              fp: _Footprints, only: Sequence[int] | None = None) -> list[shapely.Geometry]:
    """Per cell: the part of it that no lane of any cell senses (checked at ``R_CHECK r``).

    ``only``: the cells to check (the others count as sensed: lanes are only
    ever added, so a cell found sensed stays sensed).
    """
    geoms = [fp(ln) for lanes in lane_sets for ln in lanes]
    tree = shapely.STRtree(geoms)
    check = set(range(len(cells)) if only is None else only)
    out = []
    for k, poly in enumerate(cells):
        if k not in check:
            out.append(Polygon())
            continue
        rest = poly
        for j in tree.query(poly):
            rest = rest.difference(geoms[j])
            if rest.area <= 1e-9 * poly.area:
                break
        out.append(rest if rest.area > 1e-9 * poly.area else Polygon())
    return out


def _repair_lanes(poly: Polygon, rest: shapely.Geometry, r: float, h: float
                  ) -> list[np.ndarray]:
    """Lanes in cell ``poly`` aimed at the parts ``rest`` of it left unsensed."""
    r_in = R_CHECK * r * math.cos(math.pi / (4 * QUAD_SEGS))
    out = []
    for part in shapely.get_parts(rest):
        if part.area <= 0.0:
            continue
        px0, _, px1, _ = part.bounds
        n = max(1, math.ceil((px1 - px0) / (2.0 * h) - 1e-12))
        for x in px0 + (np.arange(n) + 0.5) * (px1 - px0) / n:
            sl = slice_of(poly, float(x))
            if sl is None:
                continue
            lane = _trimmed(np.array([[x, sl[0]], [x, sl[1]]]), part, r_in)
            out.append(lane)
    return out


def _cover(cells: Sequence[Polygon], lane_sets: list[list[np.ndarray]], r: float, h: float,
           h_max: float, fp: _Footprints) -> list[list[np.ndarray]]:
    """Add lanes until every cell is sensed: local repairs, then the cell's own lanes."""
    todo: list[int] | None = None  # the first round checks every cell, later ones the repaired
    for _ in range(REPAIR_ROUNDS):
        rests = _unsensed(cells, lane_sets, fp, todo)
        todo = [k for k, g in enumerate(rests) if not g.is_empty]
        if not todo:
            return lane_sets
        for k in todo:
            lane_sets[k] = lane_sets[k] + _repair_lanes(cells[k], rests[k], r, h)
    rests = _unsensed(cells, lane_sets, fp, todo)
    for k, g in enumerate(rests):
        if not g.is_empty:
            lane_sets[k] = lane_sets[k] + list(cell_lanes(cells[k], r=r, h_max=h_max))
    return lane_sets


def reach_lanes(region: Polygon, part: shapely.Geometry, *, r: float, h: float
                ) -> list[np.ndarray]:
    """Lanes in ``region`` sensing ``part``, a piece of what must be sensed outside it.

    The clearance ring around an inflated obstacle must be sensed, but no
    lane may enter it: each band of ``part`` (at most ``2 h`` wide) gets a
    lane at the abscissa of the point of ``region`` nearest to it, on the
    region's slice there, trimmed to what the band needs.  When the ring is
    narrower than r this senses it.
    """
    r_in = R_CHECK * r * math.cos(math.pi / (4 * QUAD_SEGS))
    out: list[np.ndarray] = []
    rx0, ry0, rx1, ry1 = region.bounds
    # Cells are snapped to a 1e-6 m grid: a lane on a cell's end abscissa may
    # be outside the centre space itself, and clipping it to W would move it.
    eps = min(2e-6, 0.25 * (rx1 - rx0))
    for piece in shapely.get_parts(part):
        if piece.area <= 0.0:
            continue
        px0, py0, px1, py1 = piece.bounds
        n = max(1, math.ceil((px1 - px0) / (2.0 * h) - 1e-12))
        edges = np.linspace(px0, px1, n + 1)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            band = shapely.clip_by_rect(piece, float(a), py0 - 1.0, float(b), py1 + 1.0)
            if band.is_empty or band.area <= 0.0:
                continue
            q = np.asarray(shapely.shortest_line(region, band).coords[0])
            x = min(max(float(q[0]), rx0 + eps), rx1 - eps)
            cut = shapely.intersection(region, LineString([(x, ry0 - 1.0), (x, ry1 + 1.0)]))
            spans = [(g.bounds[1], g.bounds[3]) for g in shapely.get_parts(cut)
                     if not g.is_empty]
            if not spans:
                continue
            lo, hi = min(spans, key=lambda sp: max(sp[0] - q[1], q[1] - sp[1], 0.0))
            out.append(_trimmed(np.array([[x, lo], [x, hi]]), band, r_in))
    return out


def _reach_outside(cells: Sequence[Polygon], lane_sets: list[list[np.ndarray]],
                   free: shapely.Geometry, r: float, h: float, fp: _Footprints
                   ) -> list[list[np.ndarray]]:
    """Lanes for what must be sensed outside every cell (obstacles' clearance rings)."""
    geoms = [fp(ln) for lanes in lane_sets for ln in lanes]
    rest = free.difference(shapely.union_all(geoms)) if geoms else free
    if rest.area <= 1e-9 * free.area:
        return lane_sets
    tree = shapely.STRtree(list(cells))
    out = [list(ls) for ls in lane_sets]
    for piece in shapely.get_parts(rest):
        if not isinstance(piece, Polygon) or piece.area <= 1e-12 * free.area:
            continue
        k = int(tree.nearest(piece))
        out[k] += reach_lanes(cells[k], piece, r=r, h=h)
    return out


def _sorted(lanes: Sequence[np.ndarray]) -> Lanes:
    return tuple(sorted(lanes, key=lambda ln: (float(ln[0, 0]), float(ln[0, 1]))))


#: Most lanes whose layout score orders them as the polish would (an O(n^2) matrix, as
#: the polish's own MAX_WORKS bound);
#: beyond, the moves are those of the left-to-right boustrophedon order.
SCORE_ORDER_MAX = 1500


def _sweep_moves(lanes: Sequence[np.ndarray]) -> float:
    """Moves of the open path driving the lanes left to right, alternately up and down."""
    ls = sorted(lanes, key=lambda ln: (float(ln[0, 0]), float(ln[0, 1])))
    st = np.array([ln[0] if k % 2 == 0 else ln[1] for k, ln in enumerate(ls)])
    en = np.array([ln[1] if k % 2 == 0 else ln[0] for k, ln in enumerate(ls)])
    return float(np.linalg.norm(en[:-1] - st[1:], axis=1).sum())


def _layout_score(lane_sets: Sequence[Lanes]) -> float:
    """Lane length plus the moves of the shortest open path through all lanes.

    The path is found as the planners' polish orders pieces
    (:func:`doublecover.routing.ordering.order_ends`): a layout whose lanes
    can be driven in a short order wins, not only one with short lanes.
    Beyond :data:`SCORE_ORDER_MAX` lanes (large sites) the moves are those of
    the boustrophedon order (:func:`_sweep_moves`), O(n log n).
    """
    from doublecover.routing.ordering import order_ends

    lanes = [ln for ls in lane_sets for ln in ls]
    if not lanes:
        return 0.0
    if len(lanes) > SCORE_ORDER_MAX:
        return _sweep_moves(lanes) + sum(lane_length(ln) for ln in lanes)
    ends = np.array([p for ln in lanes for p in (ln[0], ln[1])])
    D = distance_matrix(ends)
    order, rev = order_ends(D)
    st = np.where(rev[:, None] == 1, ends[2 * order + 1], ends[2 * order])
    en = np.where(rev[:, None] == 1, ends[2 * order], ends[2 * order + 1])
    moves = float(np.linalg.norm(en[:-1] - st[1:], axis=1).sum())
    return moves + sum(lane_length(ln) for ln in lanes)


def site_lanes(cells: Sequence[Polygon], free: Polygon | MultiPolygon, *, r: float,
               h_max: float | None = None, n_offsets: int = N_OFFSETS,
               beyond_cells: bool = False) -> tuple[list[Lanes], float, float]:
    """Lanes of every cell from one family of lines over the site, its spacing and first line.

    Parameters
    ----------
    cells : sequence of shapely.Polygon
        Monotone cells tiling ``free`` [m].
    free : Polygon or MultiPolygon
        A_w, the region to sense [m].
    r : float
        Sensing radius [m].
    h_max : float, optional
        Half the lane spacing [m], default ``0.95 r``.
    n_offsets : int
        Offsets of the widest family tried, evenly spaced over one spacing;
        the site's width split evenly is tried too, and each family pruned
        longest first and shortest first.  The layout with the least lane
        length plus moves of the lanes' ordered open path is kept.
    beyond_cells : bool
        ``free`` reaches outside the cells (the clearance rings of
        obstacles, which must be sensed but not entered): lanes are added
        for it (:func:`reach_lanes`).

    Returns
    -------
    lanes : list of tuple of (2, 2) float arrays [m]
        Per cell, its lanes ordered by x; together they sense all of A_w.
    spacing : float
        Distance between the family's lines [m], at most ``2 h_max``.
    first : float
        Abscissa of one of its lines [m].

    Examples
    --------
    A 2 m wide site with lanes 0.5 m apart: four full-height lanes.

    >>> from shapely.geometry import box
    >>> lanes, spacing, x0 = site_lanes([box(0, 0, 2, 1)], box(0, 0, 2, 1), r=0.25 / 0.95)
    >>> len(lanes[0]), [round(float(ln[0, 0]), 2) for ln in lanes[0]]
    (4, [0.25, 0.75, 1.25, 1.75])
    """
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    xmin, _, xmax, _ = free.bounds
    s = 2.0 * h_max
    # Families (spacing, first line): the widest spacing at a few offsets, and
    # the site's width split evenly (the best family for a plain rectangle).
    n_even = max(1, math.ceil((xmax - xmin) / s - 1e-12))
    families = [((xmax - xmin) / n_even, xmin + 0.5 * (xmax - xmin) / n_even)]
    for k in range(max(1, n_offsets)):
        off = h_max + k * s / max(1, n_offsets)  # k = 0: a line h_max from the left wall
        families.append((s, xmin + off - s * math.floor(off / s)))

    def layouts(family: tuple[float, float]) -> list[tuple[float, list[Lanes]]]:
        spacing, first = family
        h = 0.5 * spacing
        lines = first + spacing * np.arange(-1, math.ceil((xmax - first) / spacing) + 2)
        fp = _Footprints(r)
        covered = _cover(cells, _candidates(cells, lines, r, h), r, h, h_max, fp)
        if beyond_cells:
            covered = _reach_outside(cells, covered, free, r, h, fp)
        cover = _Cover([_sorted(ls) for ls in covered], free, fp)
        out = []
        for longest in (True, False):
            pruned = [_sorted(ls) for ls in cover.prune(trim=TRIM, longest_first=longest)]
            out.append((_layout_score(pruned), pruned))
        return out

    # The families are independent: on a large enough site, one of them in a forked child.
    tried = map_forked(layouts, families, forked=len(cells) >= FORKED_CELLS)
    best: tuple[float, list[Lanes], float, float] | None = None
    for (spacing, first), options in zip(families, tried, strict=True):
        for score, pruned in options:
            if best is None or score < best[0] - 1e-9:
                best = (score, pruned, spacing, first)
    assert best is not None
    return best[1], best[2], best[3]
