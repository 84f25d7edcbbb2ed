"""The paper's two other baselines (Sec. V): S-mSCC and mGreedy.

Both have the :data:`~doublecover.routing.Planner` signature and use the same
lanes, service segments, free paths and metrics as HCMR and G-mSCC, so the
benchmark compares routing and nothing else.

S-mSCC (paper ref. [4] partition + ref. [9] SCC)
------------------------------------------------
The workspace W is cut into N **equal-area vertical strips** (slices
parallel to the lanes; strip borders found by bisection on x, so the areas
are equal for any polygon, not only rectangles).  Robot i owns strip i, left
to right.  Each crack polyline is clipped at the strip borders and each
piece goes to the strip that holds it.  Inside each strip the same stages
as :func:`doublecover.pipeline.prepare` are run on the strip alone (crack
graph of its pieces, boustrophedon decomposition of the strip minus its own
A_c, G_aug / G_sim), and SCC's unregulated Hierholzer tour of that G_sim is
realised and opened at its most expensive joint: one closed region, one
robot, no travel outside it.

Why strips rather than an area clustering of Reeb cells: Reeb cells are
indivisible and of very unequal area, so no clustering of them gives N
*equal* areas, which is what ref. [4] asks for; strips give exactly equal
areas, are disjoint by construction, and their borders are slice lines, so
each strip is itself a boustrophedon-decomposable region whose lanes are the
lanes a single-robot SCC would drive there.  Why re-prepare each region
instead of partitioning the global problem's cells and crack edges: global
cells straddle the strip borders and would have to be cut and re-laned
anyway, and the region's own A_c (sensed by its own crack service) is what
the robot working alone there actually sees.

mGreedy (paper ref. [9]'s Greedy, extended to N robots)
-------------------------------------------------------
Work units are every boustrophedon lane of every cell of the global
decomposition and every crack edge of G_c; each can be driven in either
direction.  Robots start at N spread-out unit ends: the end nearest W's
lower-left corner, then repeatedly the end farthest from the starts chosen
so far (or at the scenario's start poses when given).  Then, until no unit
is left, the robot whose clock is lowest (ties: lowest index) takes the
remaining unit with the nearest end (Euclidean distance from its position;
exact ties broken by the seeded ``rng``), drives there in transit mode along
a free path, performs the unit (lane at v_e, crack edge at v_s) and ends at
the unit's other end.  There is no look-ahead; with depots and
``team.return`` each robot drives back to its depot after its last unit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from doublecover.cracks.graph import CrackGraph, build_crack_graph
from doublecover.decomposition import GRID, Decomposition, decompose
from doublecover.decomposition.regions import polygonal_part
from doublecover.graphs import CELL, CRACK, GlobalGraphs, build_global_graphs, free_path
from doublecover.routing import PlanningProblem, RoutingResult
from doublecover.routing.realise import realise_tour
from doublecover.routing.split import assign_starts, split_chain
from doublecover.routing.tours import scc_tour
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment

__all__ = ["Region", "bisect_borders", "equal_area_strips", "plan_mgreedy", "plan_smscc",
           "region_problem", "vertical_strip"]

#: Relative area tolerance of the strip bisection.
AREA_RTOL = 1e-9
#: Crack pieces shorter than this after clipping are dropped [m]; the
#: neighbouring strip's piece ends at the same point, so nothing is lost.
MIN_PIECE = 1e-7


# --------------------------------------------------------------------- S-mSCC

def equal_area_strips(workspace: Polygon, n: int) -> tuple[Polygon | MultiPolygon, ...]:
    """Cut ``workspace`` into ``n`` vertical strips of equal area.

    Parameters
    ----------
    workspace : shapely.Polygon
        W [m].
    n : int
        Number of strips, >= 1.

    Returns
    -------
    tuple of shapely geometry
        Left to right; pairwise disjoint interiors, union W, each of area
        ``area(W) / n`` up to the 1e-6 m snapping of the borders.  A strip of a non-convex W
        may be a MultiPolygon.

    Examples
    --------
    >>> strips = equal_area_strips(box(0, 0, 4.7, 4.5), 3)
    >>> [round(s.area, 3) for s in strips]  # equal up to the border snapping
    [7.05, 7.05, 7.05]
    >>> [round(s.bounds[2], 6) for s in strips]
    [1.566667, 3.133333, 4.7]
    """
    if n < 1:
        raise ValueError(f"need at least one strip, got {n}")
    x0, y0, x1, y1 = workspace.bounds
    total = workspace.area
    pad = 1.0 + (y1 - y0)

    def left_area(x: float) -> float:
        return float(workspace.intersection(box(x0 - 1.0, y0 - pad, x, y1 + pad)).area)

    cuts = bisect_borders(left_area, x0, x1, n, total=total, tol=AREA_RTOL * total)
    return tuple(vertical_strip(workspace, a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True))


def vertical_strip(workspace: Polygon, a: float, b: float) -> Polygon | MultiPolygon:
    """The part of ``workspace`` with ``a <= x <= b`` (a MultiPolygon where W is non-convex).

    >>> vertical_strip(box(0, 0, 4, 2), 1.0, 2.5).bounds
    (1.0, 0.0, 2.5, 2.0)
    """
    _, y0, _, y1 = workspace.bounds
    pad = 1.0 + (y1 - y0)
    part = workspace.intersection(box(a, y0 - pad, b, y1 + pad))
    polys = [p for p in shapely.get_parts(part) if isinstance(p, Polygon) and p.area > 0]
    return polys[0] if len(polys) == 1 else MultiPolygon(polys)


def bisect_borders(left: Callable[[float], float], lo: float, hi: float, n: int, *,
                   total: float, tol: float, xtol: float = 0.0) -> list[float]:
    """Borders ``lo = c_0 <= c_1 <= ... <= c_n = hi`` with ``left(c_k) = total * k / n``.

    Parameters
    ----------
    left : callable
        Non-decreasing measure of everything left of an abscissa (area [m^2],
        nominal time [s], ...), ``left(hi) = total``.
    lo, hi : float
        The range to cut [m].
    n : int
        Number of strips, >= 1.
    total : float
        ``left(hi)``.
    tol : float
        Stop a bisection once ``left`` is within ``tol`` of its target.
    xtol : float
        ... or once the bracket is at most ``xtol`` wide [m] (``left`` may jump).

    Returns
    -------
    list of float
        The ``n + 1`` borders [m], the inner ones snapped to the decomposition's
        1e-6 m grid (A_w of a region is snapped to it, and a border off the
        grid leaves critical points a fraction of a micrometre outside their
        own region).

    Examples
    --------
    >>> bisect_borders(lambda x: 2.0 * x, 0.0, 3.0, 3, total=6.0, tol=1e-9)
    [0.0, 1.0, 2.0, 3.0]
    """
    cuts = [lo]
    for k in range(1, n):
        target = total * k / n
        a, b = cuts[-1], hi
        # Bisection: left is monotone; 60 halvings reach float resolution.
        for _ in range(60):
            mid = 0.5 * (a + b)
            if left(mid) < target:
                a = mid
            else:
                b = mid
            if b - a <= xtol or abs(left(b) - target) <= tol:
                break
        cuts.append(min(max(round(b / GRID) * GRID, cuts[-1]), hi))
    cuts.append(hi)
    return cuts


@dataclass(frozen=True)
class Region:
    """One connected piece of an S-mSCC strip, prepared like a whole problem.

    Attributes
    ----------
    polygon : shapely.Polygon
        The piece [m].
    crack_graph : CrackGraph
        G_c of the crack pieces inside it (possibly empty).
    decomposition : Decomposition
    graphs : GlobalGraphs
    """

    polygon: Polygon
    crack_graph: CrackGraph
    decomposition: Decomposition
    graphs: GlobalGraphs


def _empty_crack_graph() -> CrackGraph:
    return CrackGraph(nodes=np.zeros((0, 2)), edges=(), endpoints=frozenset(), branches=())


def clip_cracks(polylines: Sequence[np.ndarray], region: Polygon) -> list[np.ndarray]:
    """The parts of ``polylines`` inside ``region`` as (K, 2) arrays [m]."""
    out: list[np.ndarray] = []
    for pl in polylines:
        inter = LineString(pl).intersection(region)
        for part in shapely.get_parts(shapely.line_merge(inter) if inter.geom_type
                                      == "MultiLineString" else inter):
            if isinstance(part, LineString) and part.length > MIN_PIECE:
                out.append(np.asarray(part.coords, dtype=float))
    return out


def region_problem(polygon: Polygon, polylines: Sequence[np.ndarray], *,
                   robot: RobotParams, paper_conditions: bool = False,
                   sensing: Polygon | MultiPolygon | None = None) -> Region:
    """Stages 2-6 of :func:`doublecover.pipeline.prepare` on one region alone.

    ``paper_conditions``: the paper's per-cell lanes, r sqrt(2) apart.
    ``sensing``: what the region must sense when it is more than the region
    (on a site with obstacles, the clearance rings beside it).
    """
    from doublecover.pipeline import PAPER_H_FRACTION
    from doublecover.scenario import CrackNetwork

    pieces = clip_cracks(polylines, polygon)
    cg = (build_crack_graph(CrackNetwork(tuple(pieces)), a=robot.a, kappa_max=robot.kappa_max,
                            workspace=polygon)
          if pieces else _empty_crack_graph())
    lines = [cg.nodes[[e.u, e.v]] for e in cg.edges]
    dec = (decompose(polygon, lines, r=robot.r, h_max=PAPER_H_FRACTION * robot.r, layout="cell",
                     sensing=sensing)
           if paper_conditions else decompose(polygon, lines, r=robot.r, sensing=sensing))
    graphs = build_global_graphs(dec, cg, workspace=polygon, r=robot.r)
    return Region(polygon, cg, dec, graphs)


def _region_path(region: Region, *, robot: RobotParams, alpha: float, paper: bool = False
                 ) -> tuple[list[Segment], float]:
    """SCC in one region: the Hierholzer tour, realised, opened at its best joint.

    ``paper``: realised as traversed, no merged cells, no polish (the paper's
    setting); otherwise realised like every tour of the shared back end.
    """
    sim = region.graphs.sim
    chain = realise_tour(scc_tour(sim), sim, decomposition=region.decomposition,
                         crack_graph=region.crack_graph, workspace=region.polygon,
                         merge_cells=not paper, as_traversed=paper, polish=not paper)
    split = split_chain(chain, n_robots=1, robot=robot, alpha=alpha, polish=not paper,
                        workspace=region.polygon)
    return list(split.robots[0].segments), split.connection_length


def _region_sensing(problem: PlanningProblem, part: Polygon) -> Polygon | MultiPolygon | None:
    """What a piece of a strip must sense on a site with obstacles: itself and its rings.

    The clearance rings of the obstacles beside the piece (S within the
    inflation width of it, inside the piece's x-range) are sensed by its SCC.
    """
    if problem.sensing is None:
        return None
    from doublecover.sites import inflation_width

    x0, _, x1, _ = part.bounds
    width = inflation_width(problem.scenario.robot.centre_clearance)
    near = part.buffer(width * 1.01 + 1e-6)
    got = vertical_strip(problem.sensing, x0, x1).intersection(near).union(part)
    return polygonal_part(got)


def plan_smscc(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """S-mSCC: N equal-area strips, SCC inside each (see the module docstring).

    Parameters
    ----------
    problem : PlanningProblem
        Only its scenario (workspace, raw cracks, robot, team, start poses)
        is used: every region is prepared afresh.
    rng : numpy.random.Generator
        Unused (SCC is deterministic); kept for the planner signature.

    Returns
    -------
    RoutingResult
        Robot i sweeps strip i (left to right unless start poses reassign
        them); ``info`` lists the strip bounds and areas.
    """
    sc = problem.scenario
    n = sc.team.n_robots
    strips = equal_area_strips(sc.workspace, n)
    paths: list[list[Segment]] = []
    conn = 0.0
    for strip in strips:
        segs: list[Segment] = []
        parts = sorted(shapely.get_parts(strip), key=lambda p: p.bounds[0])
        for part in parts:
            paper = problem.conditions.paper
            region = region_problem(part, sc.cracks.polylines, robot=sc.robot,
                                    paper_conditions=paper,
                                    sensing=_region_sensing(problem, part))
            if region.graphs.sim.number_of_edges() == 0:
                continue
            piece, c = _region_path(region, robot=sc.robot, alpha=sc.team.alpha, paper=paper)
            conn += c
            if segs and piece:
                # Pieces of one strip of a non-convex W: travel between them.
                hop = free_path(segs[-1].xy[-1], piece[0].xy[0], sc.workspace)
                if len(hop) >= 2 and np.linalg.norm(hop[-1] - hop[0]) > 0:
                    segs.append(Segment(Mode.TRANSIT, hop))
                    conn += segs[-1].length
            segs += piece
        paths.append(segs)
    starts = problem.start_positions()
    if starts is not None:
        paths = assign_starts(paths, starts, sc.workspace, returns=problem.returns,
                              robot=sc.robot, alpha=sc.team.alpha)
    return RoutingResult(
        tuple(RobotPath(tuple(p)) for p in paths), float(conn),
        info={"regions": "equal-area vertical strips",
              "region_bounds": [[float(v) for v in s.bounds] for s in strips],
              "region_areas_m2": [float(s.area) for s in strips]})


# -------------------------------------------------------------------- mGreedy

@dataclass(frozen=True)
class _Units:
    """Work units of mGreedy: lanes and crack edges, each drivable both ways."""

    a: np.ndarray          # (U, 2) one end [m]
    b: np.ndarray          # (U, 2) the other end [m]
    segments: tuple[Segment, ...]  # driven from a to b
    cell: np.ndarray       # (U,) cell id for lanes, -1 for crack edges
    lane: np.ndarray       # (U,) lane index within its cell, -1 for crack edges


def _units(problem: PlanningProblem) -> _Units:
    sim = problem.graphs.sim
    cell_edge = {d["cell"]: d["id"] for _, _, d in sim.edges(data=True) if d["kind"] == CELL}
    crack_edge = {d["crack"]: d["id"] for _, _, d in sim.edges(data=True) if d["kind"] == CRACK}
    segs: list[Segment] = []
    cell: list[int] = []
    lane: list[int] = []
    for c in problem.decomposition.cells:
        for i, ln in enumerate(c.lanes):
            segs.append(Segment(Mode.EXPLORE, np.asarray(ln, float), edge=cell_edge.get(c.id)))
            cell.append(c.id)
            lane.append(i)
    cg = problem.crack_graph
    for k, e in enumerate(cg.edges):
        segs.append(Segment(Mode.SERVICE, cg.nodes[[e.u, e.v]], crack=e.crack,
                            edge=crack_edge.get(k)))
        cell.append(-1)
        lane.append(-1)
    a = np.array([s.xy[0] for s in segs], dtype=float).reshape(-1, 2)
    b = np.array([s.xy[-1] for s in segs], dtype=float).reshape(-1, 2)
    return _Units(a, b, tuple(segs), np.array(cell, int), np.array(lane, int))


def _spread_starts(units: _Units, n: int, corner: np.ndarray) -> np.ndarray:
    """N unit ends: nearest to ``corner``, then farthest-point sampling."""
    ends = np.vstack([units.a, units.b])
    chosen = [ends[int(np.argmin(np.linalg.norm(ends - corner, axis=1)))]]
    dmin = np.linalg.norm(ends - chosen[0], axis=1)
    for _ in range(1, n):
        nxt = ends[int(np.argmax(dmin))]
        chosen.append(nxt)
        dmin = np.minimum(dmin, np.linalg.norm(ends - nxt, axis=1))
    return np.array(chosen)


def plan_mgreedy(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """mGreedy: the least-busy robot takes the nearest unserved unit (module docstring).

    Parameters
    ----------
    problem : PlanningProblem
    rng : numpy.random.Generator
        Breaks exact distance ties; same seed, same plan.

    Returns
    -------
    RoutingResult
        ``connection_length`` is the transit between units that are not
        consecutive lanes of one cell (those moves are the sweep's own hops).
    """
    sc = problem.scenario
    robot, n = sc.robot, sc.team.n_robots
    units = _units(problem)
    u_count = len(units.segments)
    starts = problem.start_positions()
    given_starts = starts is not None
    if starts is None:
        corner = np.array(sc.workspace.bounds[:2], dtype=float)
        starts = _spread_starts(units, n, corner)
    pos = np.array(starts, dtype=float)[:, :2].copy()
    clock = np.zeros(n)
    last = [-1] * n  # unit each robot did last
    paths: list[list[Segment]] = [[] for _ in range(n)]
    alive = np.ones(u_count, dtype=bool)
    convex = sc.workspace.equals(sc.workspace.convex_hull)
    conn = 0.0
    for _ in range(u_count):
        i = int(np.argmin(clock))
        idx = np.flatnonzero(alive)
        da = np.linalg.norm(units.a[idx] - pos[i], axis=1)
        db = np.linalg.norm(units.b[idx] - pos[i], axis=1)
        d = np.minimum(da, db)
        best = float(d.min())
        ties = idx[d <= best + 1e-12 * max(1.0, best)]
        j = int(ties[0] if len(ties) == 1 else rng.choice(ties))
        k = int(np.flatnonzero(idx == j)[0])
        work = units.segments[j] if da[k] <= db[k] else units.segments[j].reversed()
        entry = work.xy[0]
        if np.linalg.norm(entry - pos[i]) > 0 and (paths[i] or given_starts):
            xy = np.vstack([pos[i], entry]) if convex else free_path(pos[i], entry, sc.workspace)
            move = Segment(Mode.TRANSIT, xy)
            paths[i].append(move)
            clock[i] += move.duration(robot)
            p = last[i]
            hop = (p >= 0 and units.cell[p] >= 0 and units.cell[p] == units.cell[j]
                   and abs(int(units.lane[p]) - int(units.lane[j])) == 1)
            if not hop:
                conn += move.length
        paths[i].append(work)
        clock[i] += work.duration(robot)
        pos[i] = work.xy[-1]
        last[i] = j
        alive[j] = False
    if given_starts and problem.returns:
        _drive_back(paths, starts[:, :2], sc.workspace, convex=convex)
    return RoutingResult(tuple(RobotPath(tuple(p)) for p in paths), float(conn),
                         info={"n_units": u_count,
                               "n_lanes": int((units.cell >= 0).sum()),
                               "n_crack_edges": int((units.cell < 0).sum()),
                               "starts": np.round(np.asarray(starts)[:, :2], 9).tolist()})


def _drive_back(paths: list[list[Segment]], depots: np.ndarray, workspace: Polygon, *,
                convex: bool) -> None:
    """Append to every busy robot's path the transit back to its depot (in place)."""
    for path, depot in zip(paths, depots, strict=True):
        if path and np.linalg.norm(path[-1].xy[-1] - depot) > 0:
            end = path[-1].xy[-1]
            xy = np.vstack([end, depot]) if convex else free_path(end, depot, workspace)
            path.append(Segment(Mode.TRANSIT, xy))
