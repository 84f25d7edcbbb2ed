"""The practitioner's lawnmower baseline (DESIGN stage 10), built to be beaten honestly.

What a field team would do without HCMR: cut the site into N vertical
strips, one robot a strip, mow each strip with boustrophedon lanes, service
the strip's cracks on the way, and order the work to drive as little as
possible in between.  Every step below is done as well as a careful
practitioner would do it, so that beating it means something.

Algorithm
---------
1. **Crack ownership.**  Every edge of the shared simplified crack graph G_c
   (:attr:`PlanningProblem.crack_graph`) belongs to the strip that holds its
   midpoint (``b_j <= x_mid < b_{j+1}``; the last strip also owns
   ``x_mid = b_N``), so every crack edge is serviced exactly once, by one
   robot, along the same service segment
   ``Segment(SERVICE, nodes[[u, v]], crack=e.crack, edge=<G_sim id>)`` as in
   every other planner.
2. **Lanes** (:func:`strip_lanes`).  A strip S is what its robot must sense
   itself: ``need = S \\ (own service segments dilated by r)``.  Its x-range
   is cut into ``ceil(width / 2 h_max)`` bands of equal width, ``h_max = 0.95
   r`` (:data:`~doublecover.decomposition.H_MAX_FRACTION`, as every planner);
   each connected piece of ``need`` in a band gets one lane piece on the band's
   centre line spanning the piece's y-extent shortened at both ends by
   ``sqrt(r_eff^2 - h^2)`` (as :func:`doublecover.decomposition.cell_lanes`
   does; ``r_eff = (1 - R_MARGIN) r``), which covers the piece's bounding box
   inside the band.  So lanes are dropped where the robot's own service
   already senses the band and shortened or split where it senses part of
   it.  A lane piece that would leave W (non-convex sites) is clipped to W;
   the band is then checked with exact shapely geometry and bisected, at most
   :data:`~doublecover.decomposition.MAX_BISECT` times, while anything is left
   uncovered.  Slivers of ``need`` that the polygonal buffers leave between
   overlapping service footprints are ignored only when a slightly larger
   footprint (still inside the metric's r-buffer) covers them.
3. **Crack trails** (:func:`crack_trails`).  The odd-degree vertices of the
   strip's crack subgraph are paired by a minimum-weight perfect matching
   (``networkx.min_weight_matching`` on straight-line lengths, free-path
   lengths in a non-convex W: the matching G_sim itself uses), the matched
   pairs become transit edges, and each component's Euler circuit is cut at
   those transits: the minimum number of crack trails, each serviced once.
4. **Order** (:func:`order_pieces`).  Lane pieces and crack trails are work
   pieces drivable in either direction (a closed crack circuit may also be
   entered at any of its vertices).  Several starts, the boustrophedon order
   of the lanes followed by the trails and nearest-neighbour chains, are
   improved by 2-opt (reversing a run of pieces flips each one) and or-opt
   (moving a run of up to three pieces, either way round) on the total
   connection length until neither finds a gain (numba kernels); the
   shorter is kept.
   Moves between lane pieces at most one lane spacing apart in x are the
   sweep's hops (explore mode); every other move is a transit connection,
   straight or along a free path.
5. **Time balance** (:func:`plan_lawnmower`).  Strip borders come from
   bisection on nominal time, not area: first on the additive estimate
   ``area(A_w left of x) / (2 h_max v_e) + (service left of x) / v_s``;
   then on the planned times themselves (lanes and hops at v_e, service at
   v_s, connections at v_e): the makespan ``tau`` is bisected, and for each
   ``tau`` a greedy sweep puts every border, left to right, as far right as
   the planned time of the strip it closes allows (regula falsi on planned
   strip times; the exact feasibility test of a linear partition).  Last,
   each border is tried at the nearest places where a strip's planned time
   jumps (its band count changes, a crack edge changes owner) and moved
   where ``sum L + alpha max t_f`` (the objective every planner's split
   minimises) drops, provided the makespan grows by 3 % at most.
6. **Starts.**  Without start poses each robot starts where its strip's
   route starts; with them, robots are matched to strips by
   :func:`~doublecover.routing.split.assign_starts` (as in every planner) and
   drive there first.

Choices
-------
- Strips rather than a clustering: strips are what a practitioner lays out,
  their borders are lane-parallel, and one robot a strip cannot cross
  another's lanes.  Each strip has its own band layout (``ceil(width / 2
  h_max)`` equal bands), so a border needs no coordination between
  neighbours; the last balancing step moves borders to where that rounding
  wastes least.
- Cracks interleave with lanes in the order (the local search decides),
  rather than all lanes first and cracks after: a real operator would not
  drive back across the strip to service a crack the mower passed, and the
  lanes-then-cracks order is one of the starts the search improves on.
- Coverage credit only for the robot's own service segments, not for its
  connections (their order is not known when the lanes are laid out) nor
  for the neighbours' footprints: each strip is covered by its own robot
  alone.

Examples
--------
>>> import numpy as np
>>> from doublecover.pipeline import plan
>>> from doublecover.scenario import CrackNetwork, Scenario, TeamParams
>>> sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0),
...               cracks=CrackNetwork.from_lists([[(0.5, 0.5), (2.5, 1.5)]]),
...               team=TeamParams(n_robots=2))
>>> p = plan(sc, planner="lawnmower")
>>> p.metrics["sensor_coverage"] >= 0.999, p.metrics["filling_coverage"]
(True, 1.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from doublecover.decomposition import GRID, H_MAX_FRACTION, MAX_BISECT, QUAD_SEGS, R_MARGIN
from doublecover.graphs import CRACK, _match_odd_vertices, free_path, polyline_length
from doublecover.routing import PlanningProblem, RoutingResult
from doublecover.routing.baselines import bisect_borders, vertical_strip
from doublecover.routing.ordering import order_ends
from doublecover.routing.split import assign_starts
from doublecover.trajectory import Mode, RobotPath, Segment

__all__ = ["Piece", "StripPlan", "crack_trails", "order_pieces", "plan_lawnmower",
           "service_footprints", "strip_lanes"]

#: Bisection steps on the makespan (each a greedy sweep of the borders).
SWEEP_STEPS = 6
#: ... stopped once the bracket is this fraction of the makespan.
BALANCE_RTOL = 0.01
#: Lower end of that bracket: the team's mean planned time less this fraction.
SWEEP_SLACK = 0.05
#: Fast (secant) steps per border in a sweep before plain bisection, and the
#: border resolution [m].
SWEEP_PROBES = 6
SWEEP_XTOL = 0.01
#: Service footprint the lanes are laid against, as a fraction of r: inside
#: the metric's polygonal r-buffer (which loses ~1.2e-3 r) with a margin.
NEED_FRACTION = 1.0 - 0.5 * R_MARGIN
#: Footprint that may excuse a sliver of ``need`` (still inside the metric's).
SLIVER_FRACTION = 1.0 - 0.3 * R_MARGIN
#: Pieces of ``need`` below this area [m^2] are checked as possible slivers.
SLIVER_AREA = 1e-4
#: Relative area a band may leave uncovered before it is bisected.
COVER_RTOL = 1e-9
#: Sweeps of the border refinement over the places where strip times jump.
REFINE_SWEEPS = 2
#: Steps of each kind tried on either side of a border.
REFINE_STEPS = 1
#: A refinement may lengthen the balanced makespan by this fraction at most:
#: the strips stay time-balanced, the objective decides within that margin.
REFINE_MAKESPAN_SLACK = 0.03


# ----------------------------------------------------------------- pieces

@dataclass(frozen=True)
class Piece:
    """A unit of work a robot can drive in either direction.

    Attributes
    ----------
    segments : tuple of Segment
        Driven forward: a lane (one explore segment) or a crack trail (service
        segments joined end to start).
    lane_x : float
        Abscissa of a lane piece [m]; NaN for a crack trail.
    closed : bool
        A crack circuit: it may be entered (and left) at any of its vertices.
    """

    segments: tuple[Segment, ...]
    lane_x: float = math.nan
    closed: bool = False

    @property
    def start(self) -> np.ndarray:
        return self.segments[0].xy[0]

    @property
    def end(self) -> np.ndarray:
        return self.segments[-1].xy[-1]

    @property
    def is_lane(self) -> bool:
        return not math.isnan(self.lane_x)

    def entry(self, reverse: bool) -> np.ndarray:
        """Where the piece is entered when driven forward or backward."""
        return self.end if reverse else self.start

    def exit(self, reverse: bool) -> np.ndarray:
        return self.start if reverse else self.end

    def driven(self, reverse: bool) -> tuple[Segment, ...]:
        """The segments in driving order."""
        if not reverse:
            return self.segments
        return tuple(s.reversed() for s in self.segments[::-1])

    def rotated(self, k: int) -> Piece:
        """A closed trail entered at the start of its ``k``-th segment."""
        return Piece(self.segments[k:] + self.segments[:k], self.lane_x, self.closed)


def _lane_piece(x: float, lo: float, hi: float) -> Piece:
    return Piece((Segment(Mode.EXPLORE, np.array([[x, lo], [x, hi]])),), lane_x=float(x))


def _footprint(lanes: Sequence[np.ndarray], radius: float) -> shapely.Geometry:
    geoms = [LineString(ln) if ln[1, 1] > ln[0, 1] else Point(ln[0]) for ln in lanes]
    if not geoms:
        return Polygon()
    return shapely.union_all(shapely.buffer(np.array(geoms, dtype=object), radius,
                                            quad_segs=QUAD_SEGS))


# ----------------------------------------------------------------- lanes

def _site_spans(workspace: Polygon, x: float, lo: float, hi: float) -> list[tuple[float, float]]:
    """The parts of the vertical segment ``x, [lo, hi]`` inside W, as y-intervals."""
    if lo == hi:
        if workspace.covers(Point(x, lo)):
            return [(lo, lo)]
        # A point lane off W: the nearest point of W's slice (the band check decides).
        _, y0, _, y1 = workspace.bounds
        cut = workspace.intersection(LineString([(x, y0 - 1.0), (x, y1 + 1.0)]))
        spans = [(g.bounds[1], g.bounds[3]) for g in shapely.get_parts(cut) if not g.is_empty]
        if not spans:
            return []
        b0, b1 = min(spans, key=lambda sp: max(sp[0] - lo, lo - sp[1], 0.0))
        y = min(max(lo, b0), b1)
        return [(y, y)]
    seg = LineString([(x, lo), (x, hi)])
    if workspace.covers(seg):
        return [(lo, hi)]
    inter = workspace.intersection(seg)
    return sorted((g.bounds[1], g.bounds[3]) for g in shapely.get_parts(inter)
                  if not g.is_empty)


def _band_lanes(need: shapely.Geometry, x0: float, x1: float, *, r: float, workspace: Polygon,
                excuse: Callable[[Polygon], bool], depth: int = 0) -> list[np.ndarray]:
    """Lane pieces on the centre line of band [x0, x1] covering ``need`` inside it."""
    _, ylo, _, yhi = need.bounds
    part = shapely.clip_by_rect(need, x0, ylo - 1.0, x1, yhi + 1.0)
    comps = [p for p in shapely.get_parts(part) if isinstance(p, Polygon) and p.area > 0.0]
    comps = [c for c in comps if not (c.area < SLIVER_AREA and excuse(c))]
    if not comps:
        return []
    r_eff = (1.0 - R_MARGIN) * r
    h = 0.5 * (x1 - x0)
    xc = 0.5 * (x0 + x1)
    s = math.sqrt(max(r_eff * r_eff - h * h, 0.0))
    lanes: list[np.ndarray] = []
    clipped = False
    for c in sorted(comps, key=lambda c: c.bounds[1]):
        _, cy0, _, cy1 = c.bounds
        lo, hi = cy0 + s, cy1 - s
        if lo > hi:
            lo = hi = 0.5 * (cy0 + cy1)
        spans = _site_spans(workspace, xc, lo, hi)
        clipped = clipped or spans != [(lo, hi)]
        lanes += [np.array([[xc, a], [xc, b]]) for a, b in spans]
    if clipped and depth < MAX_BISECT:
        target = shapely.union_all(comps)
        rest = target.difference(_footprint(lanes, r_eff))
        if rest.area > COVER_RTOL * max(target.area, 1e-12):
            return [ln for a, b in ((x0, xc), (xc, x1))
                    for ln in _band_lanes(need, a, b, r=r, workspace=workspace, excuse=excuse,
                                          depth=depth + 1)]
    # Pieces of one lane that overlap are one lane.
    merged: list[np.ndarray] = []
    for ln in sorted(lanes, key=lambda ln: (ln[0, 1], ln[1, 1])):
        if merged and ln[0, 1] <= merged[-1][1, 1]:
            merged[-1][1, 1] = max(merged[-1][1, 1], ln[1, 1])
        else:
            merged.append(ln.copy())
    return merged


def service_footprints(service: Sequence[np.ndarray], r: float) -> tuple[np.ndarray, np.ndarray]:
    """Per service segment, what it surely senses and what may excuse a sliver.

    Returns two object arrays of polygons: the segments dilated by
    ``NEED_FRACTION * r`` and by ``SLIVER_FRACTION * r`` (both inside the
    metric's polygonal r-buffer).
    """
    lines = np.array([LineString(s) if np.any(s[0] != s[-1]) else Point(s[0]) for s in service],
                     dtype=object)
    return (shapely.buffer(lines, NEED_FRACTION * r, quad_segs=QUAD_SEGS),
            shapely.buffer(lines, SLIVER_FRACTION * r, quad_segs=QUAD_SEGS))


def strip_lanes(strip: Polygon | MultiPolygon, sensed: shapely.Geometry,
                reach: shapely.Geometry, *, r: float, workspace: Polygon,
                h_max: float | None = None) -> list[np.ndarray]:
    """Boustrophedon lane pieces that, with the robot's service, sense the whole strip.

    Parameters
    ----------
    strip : shapely.Polygon or MultiPolygon
        The strip of W [m].
    sensed : shapely geometry
        What the robot's service segments surely sense (the union of the
        first footprints of :func:`service_footprints`; empty without cracks).
    reach : shapely geometry
        The union of the second footprints: a sliver of the strip left
        between the ``sensed`` polygons needs no lane if ``reach`` covers it.
    r : float
        Sensing radius [m].
    workspace : shapely.Polygon
        W; lanes stay inside it.
    h_max : float, optional
        Largest lane half-spacing [m], default ``0.95 r``.

    Returns
    -------
    list of (2, 2) float arrays
        ``[[x, y_lo], [x, y_hi]]`` (``y_lo == y_hi`` for a point), by x then y.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> site = box(0, 0, 1, 2)
    >>> lanes = strip_lanes(site, Polygon(), Polygon(), r=0.3, workspace=site)
    >>> [np.round(ln[:, 1], 3).tolist() for ln in lanes]
    [[0.163, 1.837], [0.163, 1.837]]
    >>> sensed, reach = map(shapely.union_all,
    ...                     service_footprints([np.array([[0.25, 0.0], [0.25, 2.0]])], 0.3))
    >>> [float(ln[0, 0]) for ln in strip_lanes(site, sensed, reach, r=0.3, workspace=site)]
    [0.75]
    """
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    if strip.is_empty:
        return []
    need = strip.difference(sensed) if not sensed.is_empty else strip
    if need.is_empty or need.area <= 0.0:
        return []
    shapely.prepare(reach)

    def excuse(c: Polygon) -> bool:
        if reach.is_empty:
            return False
        return bool(c.difference(reach).area <= COVER_RTOL * max(c.area, 1e-12))

    x0, _, x1, _ = strip.bounds
    n = max(1, math.ceil((x1 - x0) / (2.0 * h_max) - 1e-12))
    edges = np.linspace(x0, x1, n + 1)
    out: list[np.ndarray] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        out += _band_lanes(need, float(a), float(b), r=r, workspace=workspace, excuse=excuse)
    return out


# ----------------------------------------------------------------- cracks

def crack_trails(problem: PlanningProblem, edges: Sequence[int]) -> list[Piece]:
    """The crack edges ``edges`` (indices into G_c) as the fewest trails.

    Odd-degree vertices are paired by a minimum-weight perfect matching on
    free-path lengths; each component's Euler circuit of the crack edges plus
    the matched pairs is cut at those pairs.  A component without odd
    vertices is one closed trail.  Every edge appears in exactly one trail,
    once, as its service segment (``edge`` = its G_sim id).
    """
    if not edges:
        return []
    cg = problem.crack_graph
    sim_id = _sim_crack_ids(problem)
    g = nx.MultiGraph()
    for k in edges:
        e = cg.edges[k]
        for n in (e.u, e.v):
            g.add_node(n, pos=cg.nodes[n])
        g.add_edge(e.u, e.v, key=k, kind=CRACK)
    for i, (u, v, _) in enumerate(_match_odd_vertices(g, problem.workspace)):
        g.add_edge(u, v, key=-1 - i, kind="transit")
    out: list[Piece] = []
    for comp in sorted((sorted(c) for c in nx.connected_components(g)), key=lambda c: c[0]):
        circuit = list(nx.eulerian_circuit(g.subgraph(comp), source=comp[0], keys=True))
        cuts = [i for i, (_, _, k) in enumerate(circuit) if k < 0]
        if cuts:
            circuit = circuit[cuts[0] + 1:] + circuit[:cuts[0] + 1]
        trail: list[Segment] = []
        for u, v, k in circuit:
            if k < 0:
                if trail:
                    out.append(Piece(tuple(trail)))
                trail = []
                continue
            e = cg.edges[k]
            seg = Segment(Mode.SERVICE, cg.nodes[[e.u, e.v]], crack=e.crack, edge=sim_id[k])
            trail.append(seg if (u, v) == (e.u, e.v) else seg.reversed())
        if trail:
            out.append(Piece(tuple(trail), closed=not cuts))
    return out


def _sim_crack_ids(problem: PlanningProblem) -> dict[int, int]:
    key = "lawnmower:sim_crack_ids"
    if key not in problem.cache:
        problem.cache[key] = {d["crack"]: d["id"] for _, _, d in
                              problem.graphs.sim.edges(data=True) if d["kind"] == CRACK}
    return problem.cache[key]


# ----------------------------------------------------------------- order

def order_pieces(pieces: Sequence[Piece], D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Order and direction of the pieces minimising the total connection length.

    Starts: the given order (each piece turned to the nearer end) and the
    nearest-neighbour chains from up to
    :data:`~doublecover.routing.ordering.NN_STARTS` pieces, either way
    round; each is improved by 2-opt and or-opt, and the shortest is kept.

    Parameters
    ----------
    pieces : sequence of Piece
        In their initial order (boustrophedon lanes, then crack trails).
    D : (2P, 2P) float array [m]
        ``D[p, q]`` is the length of the move from endpoint ``p`` to endpoint
        ``q``; piece ``i`` starts at endpoint ``2 i`` and ends at ``2 i + 1``
        when driven forward.

    Returns
    -------
    order : (P,) int array
    reverse : (P,) int array
        1 where the piece is driven backwards.

    Examples
    --------
    >>> lanes = [_lane_piece(x, 0.0, 1.0) for x in (0.0, 2.0, 1.0)]
    >>> ends = np.array([p for pc in lanes for p in (pc.start, pc.end)])
    >>> D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    >>> order, rev = order_pieces(lanes, D)
    >>> [float(lanes[i].lane_x) for i in order]
    [0.0, 1.0, 2.0]
    """
    return order_ends(D)


# ----------------------------------------------------------------- strips

class _Moves:
    """Move lengths and geometries between points: straight, or free paths in a non-convex W."""

    def __init__(self, workspace: Polygon) -> None:
        self.workspace = workspace
        self.convex = bool(workspace.equals(workspace.convex_hull))
        self.grown = workspace.buffer(1e-9)
        shapely.prepare(self.grown)
        self.paths: dict[tuple[float, float, float, float], np.ndarray] = {}

    def path(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        if self.convex:
            return np.vstack([p, q])
        key = (float(p[0]), float(p[1]), float(q[0]), float(q[1]))
        if key not in self.paths:
            self.paths[key] = free_path(p, q, self.workspace)
        return self.paths[key]

    def matrix(self, pts: np.ndarray) -> np.ndarray:
        D = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        if self.convex or len(pts) < 2:
            return D
        i, j = np.triu_indices(len(pts), 1)
        segs = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
        blocked = ~shapely.covers(self.grown, segs) & (D[i, j] > 0)
        for a, b in zip(i[blocked], j[blocked], strict=True):
            D[a, b] = D[b, a] = polyline_length(self.path(pts[a], pts[b]))
        return D


@dataclass(frozen=True)
class StripPlan:
    """One strip's route.

    Attributes
    ----------
    x0, x1 : float
        Strip borders [m].
    segments : tuple of Segment
        The robot's path, joined end to start (no approach from a start pose).
    n_lanes : int
        Lane pieces driven.
    n_trails : int
        Crack trails serviced.
    duration : float
        Nominal time [s].
    connection_length : float
        Length of the transit connections [m] (hops between lanes excluded).
    length : float
        Path length [m].
    """

    x0: float
    x1: float
    segments: tuple[Segment, ...]
    n_lanes: int
    n_trails: int
    duration: float
    connection_length: float
    length: float


def _rotate_closed(pieces: list[Piece], reverse: list[bool], D_point: Callable[
        [np.ndarray, np.ndarray], float]) -> list[Piece]:
    """Enter every closed trail at the vertex nearest its neighbours in the route."""
    out = list(pieces)
    for t, pc in enumerate(out):
        if not pc.closed or len(pc.segments) < 2:
            continue
        prev = out[t - 1].exit(reverse[t - 1]) if t > 0 else None
        nxt = out[t + 1].entry(reverse[t + 1]) if t + 1 < len(out) else None
        if prev is None and nxt is None:
            continue
        best_k, best_c = 0, math.inf
        for k, seg in enumerate(pc.segments):
            v = seg.xy[0]
            c = ((D_point(prev, v) if prev is not None else 0.0)
                 + (D_point(v, nxt) if nxt is not None else 0.0))
            if c < best_c - 1e-12:
                best_k, best_c = k, c
        out[t] = pc.rotated(best_k)
    return out


def _plan_strip(problem: PlanningProblem, x0: float, x1: float, trails: list[Piece],
                footprints: tuple[shapely.Geometry, shapely.Geometry], moves: _Moves
                ) -> StripPlan:
    sc = problem.scenario
    robot = sc.robot
    strip = vertical_strip(sc.workspace, x0, x1)
    lanes = strip_lanes(strip, *footprints, r=robot.r, workspace=sc.workspace)
    lane_pieces = _boustrophedon([_lane_piece(ln[0, 0], ln[0, 1], ln[1, 1]) for ln in lanes])
    pieces = lane_pieces + trails
    if not pieces:
        return StripPlan(x0, x1, (), 0, 0, 0.0, 0.0, 0.0)
    pts = np.array([p for pc in pieces for p in (pc.start, pc.end)])
    order, rev = order_pieces(pieces, moves.matrix(pts))
    route = [pieces[i] for i in order]
    back = [bool(v) for v in rev]

    def d(p: np.ndarray, q: np.ndarray) -> float:
        return polyline_length(moves.path(p, q))

    route = _rotate_closed(route, back, d)
    spacing = 2.0 * H_MAX_FRACTION * robot.r * (1.0 + 1e-9)
    segs: list[Segment] = []
    conn = 0.0
    for t, pc in enumerate(route):
        if t > 0:
            p, q = segs[-1].xy[-1], pc.entry(back[t])
            if np.linalg.norm(q - p) > 0.0:
                prev = route[t - 1]
                hop = prev.is_lane and pc.is_lane and abs(prev.lane_x - pc.lane_x) <= spacing
                move = Segment(Mode.EXPLORE if hop else Mode.TRANSIT, moves.path(p, q))
                segs.append(move)
                if not hop:
                    conn += move.length
        segs += pc.driven(back[t])
    lengths = np.array([s.length for s in segs])
    slow = np.array([s.mode is Mode.SERVICE for s in segs])
    duration = lengths[~slow].sum() / robot.v_e + lengths[slow].sum() / robot.v_s
    return StripPlan(x0, x1, tuple(segs), len(lane_pieces), len(trails), float(duration),
                     float(conn), float(lengths.sum()))


def _boustrophedon(lanes: list[Piece]) -> list[Piece]:
    """Lanes by x, alternately up and down (pieces of one lane in driving order)."""
    out: list[Piece] = []
    xs = sorted({pc.lane_x for pc in lanes})
    for i, x in enumerate(xs):
        col = sorted((pc for pc in lanes if pc.lane_x == x), key=lambda pc: pc.start[1])
        if i % 2:
            col = [Piece(pc.driven(True), pc.lane_x) for pc in col[::-1]]
        out += col
    return out


# ----------------------------------------------------------------- planner

def _edge_owner(mid_x: np.ndarray, borders: Sequence[float]) -> np.ndarray:
    """Strip index of every crack edge: the strip holding its midpoint."""
    inner = np.asarray(borders[1:-1], dtype=float)
    return np.searchsorted(inner, mid_x, side="right")


def plan_lawnmower(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """The lawnmower: N time-balanced strips, each mowed and its cracks serviced.

    Parameters
    ----------
    problem : PlanningProblem
        Uses the workspace, the shared crack graph G_c, A_w (for the first
        time estimate), the robot, the team and the start poses.
    rng : numpy.random.Generator
        Unused (the planner is deterministic); kept for the planner signature.

    Returns
    -------
    RoutingResult
        Robot i owns strip i, left to right (unless start poses reassign
        them).  ``connection_length`` is the transit between work pieces
        (lane hops and approaches from start poses excluded); ``info`` holds
        the strip borders, their nominal times and ratio, and piece counts.
    """
    sc = problem.scenario
    robot, n = sc.robot, sc.team.n_robots
    cg = problem.crack_graph
    ws = sc.workspace
    x_lo, _, x_hi, _ = ws.bounds
    mids = np.array([0.5 * (cg.nodes[e.u, 0] + cg.nodes[e.v, 0]) for e in cg.edges], dtype=float)
    svc = np.array([np.linalg.norm(cg.nodes[e.v] - cg.nodes[e.u]) for e in cg.edges], dtype=float)
    by_mid = np.argsort(mids, kind="stable")
    svc_cum = np.concatenate([[0.0], np.cumsum(svc[by_mid])])
    free = problem.decomposition.free
    h_max = H_MAX_FRACTION * robot.r
    pad = 1.0 + ws.bounds[3] - ws.bounds[1]

    def estimate(x: float) -> float:
        """Additive nominal time [s] of everything left of x."""
        area = 0.0 if free.is_empty else float(shapely.clip_by_rect(
            free, x_lo - 1.0, ws.bounds[1] - pad, x, ws.bounds[3] + pad).area)
        served = svc_cum[int(np.searchsorted(mids[by_mid], x, side="left"))]
        return area / (2.0 * h_max * robot.v_e) + float(served) / robot.v_s

    moves = _Moves(ws)
    sensed, reach = service_footprints([cg.nodes[[e.u, e.v]] for e in cg.edges], robot.r)
    memo: dict[tuple[float, float, tuple[int, ...]], StripPlan] = {}
    # What depends only on the strip's crack edges: trails and service footprints.
    by_edges: dict[tuple[int, ...], tuple[list[Piece], shapely.Geometry, shapely.Geometry]] = {}

    def plan_one(a: float, b: float) -> StripPlan:
        """The strip [a, b] with the crack edges whose midpoint it holds."""
        owned = (mids >= a) & ((mids < b) | (b >= x_hi))
        edges = tuple(int(k) for k in np.flatnonzero(owned))
        key = (a, b, edges)
        if key not in memo:
            if edges not in by_edges:
                idx = list(edges)
                by_edges[edges] = (crack_trails(problem, edges), shapely.union_all(sensed[idx]),
                                   shapely.union_all(reach[idx]))
            trails, near, far = by_edges[edges]
            memo[key] = _plan_strip(problem, a, b, trails, (near, far), moves)
        return memo[key]

    def plan_strips(borders: Sequence[float]) -> list[StripPlan]:
        return [plan_one(a, b) for a, b in zip(borders[:-1], borders[1:], strict=True)]

    def objective(strips: list[StripPlan]) -> float:
        return (sum(s.length for s in strips)
                + sc.team.alpha * max(s.duration for s in strips))

    total_est = estimate(x_hi + 1.0)
    borders = bisect_borders(estimate, x_lo, x_hi, n, total=total_est,
                             tol=1e-6 * max(total_est, 1e-9), xtol=GRID)
    sweeps = 0
    if n > 1:
        borders, sweeps = _least_makespan(borders, plan_one, plan_strips, objective, estimate,
                                          lane_width=2.0 * h_max)
        borders = _refined(borders, plan_strips, objective, mids=mids, lane_width=2.0 * h_max)
    strips = plan_strips(borders)
    paths = [list(s.segments) for s in strips]
    uncovered = [_uncovered(vertical_strip(ws, s.x0, s.x1), s.segments, robot.r) for s in strips]
    starts = problem.start_positions()
    if starts is not None:
        paths = assign_starts(paths, starts, ws)
    times = [s.duration for s in strips]
    busy = [t for t in times if t > 0]
    return RoutingResult(
        tuple(RobotPath(tuple(p)) for p in paths),
        float(sum(s.connection_length for s in strips)),
        info={"strips": "time-balanced vertical strips",
              "strip_borders_m": [float(b) for b in borders],
              "strip_times_s": [float(t) for t in times],
              "strip_time_ratio": float(max(busy) / min(busy)) if busy else 1.0,
              "strip_uncovered_m2": uncovered,
              "balance_sweeps": sweeps,
              "strip_plans": len(memo),
              "objective_m": float(objective(strips)),
              "n_lanes": int(sum(s.n_lanes for s in strips)),
              "n_crack_trails": int(sum(s.n_trails for s in strips)),
              "n_crack_edges": len(cg.edges)})


def _uncovered(strip: shapely.Geometry, segments: Sequence[Segment], r: float) -> float:
    """Area of the strip its own robot's r-footprint misses [m^2] (the exact check)."""
    if strip.is_empty:
        return 0.0
    if not segments:
        return float(strip.area)
    xy = np.vstack([segments[0].xy] + [s.xy[1:] for s in segments[1:]])
    path = LineString(xy) if len(np.unique(xy, axis=0)) > 1 else Point(xy[0])
    return float(strip.difference(path.buffer(r, quad_segs=QUAD_SEGS)).area)


def _least_makespan(borders: list[float], plan_one: Callable[[float, float], StripPlan],
                    plan_strips: Callable[[Sequence[float]], list[StripPlan]],
                    objective: Callable[[list[StripPlan]], float],
                    estimate: Callable[[float], float], *, lane_width: float
                    ) -> tuple[list[float], int]:
    """Borders of the least makespan: bisection on it, each tried by a greedy sweep.

    For a makespan ``tau`` the sweep puts every border, left to right, as far
    right as the planned time of the strip it closes allows (the exact
    feasibility test of a linear partition when a strip's time grows with its
    width); ``tau`` is bisected between the team's mean time and the
    makespan of ``borders``.  Each border is found by secant steps on the
    planned time (slope from ``estimate``), then bisection.  Returns the
    borders with the least ``sum L + alpha max t_f`` seen and the number of
    sweeps.
    """
    x_lo, x_hi = borders[0], borders[-1]
    n = len(borders) - 1
    strips = plan_strips(borders)
    times = [s.duration for s in strips]
    best = (objective(strips), list(borders))
    span = estimate(x_hi + 1.0) - estimate(x_lo)
    rate = sum(times) / span if span > 0 else 1.0  # planned seconds per estimated second

    def reach(a: float, tau: float) -> float:
        """The largest x with the strip [a, x] planned within tau (to SWEEP_XTOL)."""
        ea = estimate(a)
        x = bisect_borders(lambda y: rate * (estimate(y) - ea), a, x_hi, 2,
                           total=2.0 * tau, tol=1e-3, xtol=GRID)[1]
        # Bracket T(a, ok) <= tau < T(a, bad), with the planned times at its ends.
        ok, t_ok, bad, t_bad = a, 0.0, x_hi + SWEEP_XTOL, math.inf
        sides: list[bool] = []
        for probe in range(SWEEP_PROBES + MAX_BISECT):
            x = math.floor(min(max(x, ok), x_hi) / GRID) * GRID
            t = plan_one(a, x).duration
            sides.append(t <= tau)
            if t <= tau:
                ok, t_ok = x, t
            else:
                bad, t_bad = x, t
            if bad - ok <= SWEEP_XTOL or ok >= x_hi:
                break
            if probe >= SWEEP_PROBES or sides[-2:] in ([True, True], [False, False]) and (
                    math.isfinite(t_bad) and len(sides) > 2):
                # Plain bisection once the fast steps stall on one side.
                nxt = 0.5 * (ok + bad)
            elif math.isfinite(t_bad):
                # Regula falsi between the planned times at the bracket's ends.
                nxt = ok + (tau - t_ok) * (bad - ok) / (t_bad - t_ok)
            else:
                # Newton step with the estimate's slope over a lane spacing
                # (a narrower window sees the jump of a single crack edge).
                h = lane_width
                e0, e1 = estimate(max(x - h, a)), estimate(min(x + h, x_hi))
                slope = rate * (e1 - e0) / (min(x + h, x_hi) - max(x - h, a))
                nxt = x + (tau - t) / slope if slope > 0 else 0.5 * (ok + bad)
            x = min(max(nxt, ok + 0.5 * SWEEP_XTOL), bad - 0.5 * SWEEP_XTOL)
        return min(ok, x_hi)

    lo, hi = sum(times) / n * (1.0 - SWEEP_SLACK), max(times)
    sweeps = 0
    while sweeps < SWEEP_STEPS and hi - lo > BALANCE_RTOL * hi:
        sweeps += 1
        tau = 0.5 * (lo + hi)
        trial = [x_lo]
        for _ in range(n - 1):
            trial.append(reach(trial[-1], tau))
        trial.append(x_hi)
        strips = plan_strips(trial)
        worst = max(s.duration for s in strips)
        if worst <= tau:
            hi = worst
            obj = objective(strips)
            if obj < best[0] - 1e-9:
                best = (obj, trial)
        else:
            lo = tau
    return best[1], sweeps


def _refined(borders: list[float], plan_strips: Callable[[Sequence[float]], list[StripPlan]],
             objective: Callable[[list[StripPlan]], float], *, mids: np.ndarray,
             lane_width: float) -> list[float]:
    """Coordinate descent of each border over the places where a strip's time jumps.

    The planned time is a step function of a border: a strip gains a band
    when its width passes a multiple of the lane spacing, and a crack edge
    changes hands when the border passes its midpoint.  The bisection lands
    anywhere on a step; each border is tried at the nearest steps on either
    side (both neighbouring strips' band counts, the nearest crack midpoints)
    and moved where ``sum L + alpha max t_f`` is least, as long as the
    makespan stays within :data:`REFINE_MAKESPAN_SLACK` of the balanced one.
    """
    borders = list(borders)
    n = len(borders) - 1
    strips = plan_strips(borders)
    current = objective(strips)
    cap = (1.0 + REFINE_MAKESPAN_SLACK) * max(s.duration for s in strips)
    for _ in range(REFINE_SWEEPS):
        moved = False
        for k in range(1, n):
            a, x, c = borders[k - 1], borders[k], borders[k + 1]
            cands = set()
            m = (x - a) / lane_width
            for q in range(math.floor(m) - REFINE_STEPS + 1, math.ceil(m) + REFINE_STEPS):
                cands.add(math.floor((a + q * lane_width * (1.0 - 1e-9)) / GRID) * GRID)
            m = (c - x) / lane_width
            for q in range(math.floor(m) - REFINE_STEPS + 1, math.ceil(m) + REFINE_STEPS):
                cands.add(math.ceil((c - q * lane_width * (1.0 - 1e-9)) / GRID) * GRID)
            # Just right of a midpoint the edge goes left, on it the edge goes right.
            left, right = np.sort(mids[mids < x])[::-1], np.sort(mids[mids >= x])
            cands.update(math.floor(float(v) / GRID) * GRID for v in left[:REFINE_STEPS])
            cands.update(math.floor(float(v) / GRID) * GRID + GRID for v in right[:REFINE_STEPS])
            for y in sorted(cands):
                if not a < y < c or y == x:
                    continue
                trial = borders[:k] + [y] + borders[k + 1:]
                strips = plan_strips(trial)
                obj = objective(strips)
                if obj < current - 1e-9 and max(s.duration for s in strips) <= cap:
                    borders, current, moved = trial, obj, True
        if not moved:
            break
    return borders
