"""Vehicle-routing order of pieces of work: OR-Tools guided local search.

The pieces (a lane, a crack edge or trail) are moved as wholes; each can be
driven either way.  A piece ``i`` is two routing nodes, one per orientation,
in a mandatory disjunction (exactly one is visited), so a route is a
sequence of whole pieces, each entered at one end and left at the other.

Arc costs are the lengths of the moves from one piece's exit to the next
one's entry (``D``: straight in a convex workspace, free paths otherwise,
:class:`FreeMoves`).  With several vehicles the objective every planner's
split minimises, ``sum L + alpha max t_f``, is the arc cost plus a global
span cost on a time dimension (moves at v_e, each piece its own duration),
in units chosen so that the span coefficient is exactly 1.  Vehicles start
at a free depot, or at given start positions, and end anywhere (open paths).

The search (guided local search) is seeded with given routes
(``ReadAssignmentFromRoutes``) and stopped by a solution limit, not by wall
time: the same input gives the same routes on any machine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry import Polygon

from doublecover.geometry import distance_matrix
from doublecover.graphs import free_path, polyline_length
from doublecover.routing.chain import CONNECTION, Chain
from doublecover.routing.ordering import order_ends
from doublecover.routing.polish import new_joint
from doublecover.routing.split import Split
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment, team_objective

__all__ = ["LENGTH_UNITS", "SOLUTION_LIMIT", "FreeMoves", "Route", "reorder_split", "solve_routes"]

#: Integer units of the routing model per metre (0.1 mm).
LENGTH_UNITS = 1e4
#: Solutions the guided local search goes through before it stops (deterministic).
SOLUTION_LIMIT = 50

#: How :func:`reorder_split` routes: all robots at once with the makespan priced
#: by a span cost (``team``) or capped at the split's (``team-cap``), or each
#: robot's own works alone (``robot``).
SCOPES = ("team", "team-cap", "robot")

#: One vehicle's route: (piece, reversed) in driving order.
Route = list[tuple[int, bool]]


class FreeMoves:
    """Move lengths and geometries between points: straight, or free paths in a non-convex W."""

    def __init__(self, workspace: Polygon | None) -> None:
        self.workspace = workspace
        self.convex = workspace is None or bool(workspace.equals(workspace.convex_hull))
        self.grown = None if workspace is None else workspace.buffer(1e-9)
        if self.grown is not None:
            shapely.prepare(self.grown)
        self.paths: dict[tuple[float, float, float, float], np.ndarray] = {}

    def path(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(K, 2) polyline of the shortest move from ``p`` to ``q`` inside W [m]."""
        if self.convex or self.workspace is None:
            return np.vstack([p, q])
        key = (float(p[0]), float(p[1]), float(q[0]), float(q[1]))
        if key not in self.paths:
            self.paths[key] = free_path(p, q, self.workspace)
        return self.paths[key]

    def matrix(self, pts: np.ndarray, dst: np.ndarray | None = None) -> np.ndarray:
        """Move lengths from every point of ``pts`` to every point of ``dst`` (default pts) [m]."""
        dst = pts if dst is None else dst
        D = distance_matrix(pts, dst)
        if self.convex or len(pts) == 0 or len(dst) == 0:
            return D
        i, j = np.nonzero(D > 0)
        segs = shapely.linestrings(np.stack([pts[i], dst[j]], axis=1))
        blocked = ~shapely.covers(self.grown, segs)
        for a, b in zip(i[blocked], j[blocked], strict=True):
            D[a, b] = polyline_length(self.path(pts[a], dst[b]))
        return D


@dataclass(frozen=True)
class _Model:
    """Integer arc and time matrices of the routing model (node 0: the depot).

    Node ``1 + 2 i`` drives piece ``i`` forward, node ``2 + 2 i`` backwards;
    start nodes (one per vehicle, when given) follow.
    """

    cost: np.ndarray
    time: np.ndarray | None
    starts: list[int] | None


def _model(D: np.ndarray, durations: np.ndarray, *, alpha: float, v_e: float,
           start_moves: np.ndarray | None, timed: bool) -> _Model:
    P = len(durations)
    entry = np.ravel(np.column_stack([2 * np.arange(P), 2 * np.arange(P) + 1]))
    exit_ = entry ^ 1
    n_start = 0 if start_moves is None else len(start_moves)
    n = 1 + 2 * P + n_start
    cost = np.zeros((n, n))
    cost[1:2 * P + 1, 1:2 * P + 1] = D[np.ix_(exit_, entry)]
    if start_moves is not None:
        cost[2 * P + 1:, 1:2 * P + 1] = start_moves[:, entry]
    time = None
    if timed:
        # Leaving a piece's node costs the piece's own duration, then the move.
        t = cost / v_e
        t[1:2 * P + 1, :] += np.repeat(durations, 2)[:, None]
        time = np.rint(t * alpha * LENGTH_UNITS).astype(np.int64)
    starts = None if start_moves is None else list(range(2 * P + 1, n))
    return _Model(np.rint(cost * LENGTH_UNITS).astype(np.int64), time, starts)


def _route_time(time: np.ndarray, routes: Sequence[Route], starts: list[int] | None) -> int:
    """Longest route of ``routes`` in the model's time units."""
    longest = 0
    for v, r in enumerate(routes):
        path = [0 if starts is None else starts[v], *_nodes(r), 0]
        longest = max(longest, int(sum(time[a, b] for a, b in zip(path[:-1], path[1:],
                                                                   strict=True))))
    return longest


def _nodes(route: Route) -> list[int]:
    return [1 + 2 * i + int(rev) for i, rev in route]


def _route(nodes: Sequence[int]) -> Route:
    return [((x - 1) // 2, (x - 1) % 2 == 1) for x in nodes]


def solve_routes(D: np.ndarray, durations: np.ndarray, initial: Sequence[Route], *,
                 alpha: float = 0.0, v_e: float = 1.0, start_moves: np.ndarray | None = None,
                 solution_limit: int = SOLUTION_LIMIT, makespan: str = "span"
                 ) -> list[Route] | None:
    """Routes of whole pieces for ``len(initial)`` vehicles, improved from ``initial``.

    Parameters
    ----------
    D : (2P, 2P) float array [m]
        ``D[p, q]`` is the length of the move from piece end ``p`` to piece end
        ``q``; piece ``i`` starts at end ``2 i`` and ends at ``2 i + 1`` when
        driven forward.
    durations : (P,) float array [s]
        Time to drive each piece.
    initial : sequence of Route
        One route per vehicle (possibly empty), every piece exactly once.
    alpha : float
        Weight of the makespan [m/s]; the makespan is priced only with
        several vehicles (one vehicle's time grows with its length alone).
    v_e : float
        Speed of the moves between pieces [m/s].
    start_moves : (N, 2P) float array [m], optional
        Move lengths from each vehicle's start position to every piece end;
        without it each vehicle starts at its first piece.
    solution_limit : int
        Solutions of the guided local search before it stops.

    Returns
    -------
    list of Route, or None
        The best routes found (never more costly on the model than
        ``initial``), or None when OR-Tools finds no solution.

    Examples
    --------
    Four unit lanes, seeded in a bad order, one vehicle:

    >>> ends = np.array([[x, y] for x in (0.0, 2.0, 1.0, 3.0) for y in (0.0, 1.0)])
    >>> D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    >>> routes = solve_routes(D, np.ones(4), [[(0, False), (1, False), (2, False), (3, False)]])
    >>> [i for i, _ in routes[0]] in ([0, 2, 1, 3], [3, 1, 2, 0])
    True
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n_veh = len(initial)
    timed = n_veh > 1 and alpha > 0
    m = _model(np.asarray(D, float), np.asarray(durations, float), alpha=alpha, v_e=v_e,
               start_moves=start_moves, timed=timed)
    n = len(m.cost)
    if m.starts is None:
        manager = pywrapcp.RoutingIndexManager(n, n_veh, 0)
    else:
        manager = pywrapcp.RoutingIndexManager(n, n_veh, m.starts, [0] * n_veh)
    routing = pywrapcp.RoutingModel(manager)
    arc = routing.RegisterTransitMatrix(m.cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(arc)
    for i in range(len(durations)):
        # Exactly one orientation of every piece (no penalty: the pair is mandatory).
        routing.AddDisjunction([manager.NodeToIndex(1 + 2 * i), manager.NodeToIndex(2 + 2 * i)])
    if m.time is not None:
        t = routing.RegisterTransitMatrix(m.time.tolist())
        if makespan == "span":
            routing.AddDimension(t, 0, int(m.time.max(axis=1).sum() + 1), True, "time")
            routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(1)
        else:
            # The seed's makespan as a hard cap: the search shortens the paths only.
            routing.AddDimension(t, 0, _route_time(m.time, initial, m.starts), True, "time")
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.solution_limit = solution_limit
    routing.CloseModelWithParameters(params)
    seed = routing.ReadAssignmentFromRoutes([_nodes(r) for r in initial], True)
    if seed is None:
        return None
    sol = routing.SolveFromAssignmentWithParameters(seed, params)
    if sol is None:
        return None
    return [_route(_solved_nodes(routing, manager, sol, v)) for v in range(n_veh)]


def _solved_nodes(routing: Any, manager: Any, sol: Any, vehicle: int) -> list[int]:
    """The model nodes vehicle ``vehicle`` visits in the solution ``sol``, in order."""
    nodes: list[int] = []
    k = sol.Value(routing.NextVar(routing.Start(vehicle)))
    while not routing.IsEnd(k):
        nodes.append(manager.IndexToNode(k))
        k = sol.Value(routing.NextVar(k))
    return nodes


def _seed_routes(chain: Chain, split: Split, D: np.ndarray, reorder: bool) -> list[Route]:
    """The split's robot paths as routes: chain order, each improved as the split's polish does."""
    n = len(chain)
    cuts = list(split.cuts)
    k = len(cuts)
    routes: list[Route] = []
    for j in range(k):
        a, b = cuts[j], cuts[(j + 1) % k] if k > 1 else cuts[0] + n
        if b <= a:
            b += n
        idx = np.array([i % n for i in range(a + 1, b + 1)])
        route = [(int(i), False) for i in idx]
        if reorder and len(idx) >= 3:
            ends = np.ravel(np.column_stack([2 * idx, 2 * idx + 1]))
            sub = D[np.ix_(ends, ends)]
            order, rev = order_ends(sub)
            cand = [(int(idx[o]), bool(r)) for o, r in zip(order, rev, strict=True)]
            if _moves(D, cand) < _moves(D, route) - 1e-9:
                route = cand
        routes.append(route)
    return routes + [[] for _ in range(len(split.robots) - k)]


def _moves(D: np.ndarray, route: Route) -> float:
    ends = [(2 * i + 1, 2 * i) if r else (2 * i, 2 * i + 1) for i, r in route]
    return float(sum(D[e[1], s[0]] for e, s in zip(ends[:-1], ends[1:], strict=True)))


def _robot_path(chain: Chain, route: Route, start: np.ndarray | None, moves: FreeMoves
                ) -> tuple[list[Segment], float]:
    """Segments of one route (approach first) and the length of its connections [m]."""
    n = len(chain)
    works = [chain.works[i].reversed() if r else chain.works[i] for i, r in route]
    out: list[Segment] = []
    conn = 0.0
    if start is not None and works and np.linalg.norm(works[0].xy[0] - start) > 0:
        out.append(Segment(Mode.TRANSIT, moves.path(start, works[0].xy[0])))
    for t, w in enumerate(works):
        out.append(w)
        if t + 1 == len(works):
            break
        (i, ri), (j, rj) = route[t], route[t + 1]
        if not ri and not rj and j == (i + 1) % n:
            joint, kind = chain.joints[i], chain.joint_kinds[i]
        elif ri and rj and i == (j + 1) % n:
            joint, kind = chain.joints[j].reversed(), chain.joint_kinds[j]
        else:
            joint, kind = new_joint(w, works[t + 1], moves.workspace)
        if kind == CONNECTION:
            conn += joint.length
        if joint.length > 0:
            out.append(joint)
    return out, conn


def reorder_split(chain: Chain, split: Split, *, robot: RobotParams, alpha: float,
                  start_positions: np.ndarray | None = None, workspace: Polygon | None = None,
                  scope: str = "team", solution_limit: int = SOLUTION_LIMIT) -> Split:
    """The split with its works reordered among the robots by OR-Tools, where that pays.

    The works of ``chain`` (lanes, sweep runs' lanes, crack edges) are the
    pieces of :func:`solve_routes`, seeded with ``split``'s robot paths.
    ``scope="team"`` routes all robots at once (works may change robot; the
    makespan is priced by a span cost); ``"team-cap"`` likewise with the
    split's makespan as a hard cap instead (cheaper; only lengths drop);
    ``"robot"`` reorders each robot's own works as one open path.  Joints
    between works that stay neighbours keep their geometry; new joints
    follow :func:`doublecover.routing.polish.new_joint`.

    Returns
    -------
    Split
        ``split`` itself unless the new plan's ``sum L + alpha max t_f`` is
        lower; a reordered split has no ``cuts`` (its paths are no longer
        stretches of the chain).
    """
    n = len(chain)
    if n < 3 or scope not in SCOPES:
        return split
    moves = FreeMoves(workspace)
    pts = np.array([p for w in chain.works for p in (w.xy[0], w.xy[-1])])
    D = moves.matrix(pts)
    durations, _ = chain.durations(robot)
    routes = _seed_routes(chain, split, D, reorder=start_positions is None)
    starts = None if start_positions is None else np.asarray(start_positions, float)[:, :2]
    if starts is not None:
        routes = _assign(routes, starts, pts)
    start_moves = None if starts is None else moves.matrix(starts, pts)
    if scope != "robot":
        found = solve_routes(D, durations, routes, alpha=alpha, v_e=robot.v_e,
                             start_moves=start_moves, solution_limit=solution_limit,
                             makespan="cap" if scope == "team-cap" else "span")
    else:
        found = [_reorder_one(D, durations, r, None if start_moves is None else start_moves[v],
                              solution_limit) for v, r in enumerate(routes)]
    if found is None or sorted(i for r in found for i, _ in r) != list(range(n)):
        return split
    paths, conn = [], 0.0
    for v, route in enumerate(found):
        segs, c = _robot_path(chain, route, None if starts is None else starts[v], moves)
        paths.append(RobotPath(tuple(segs)))
        conn += c
    objective = team_objective(paths, robot, alpha)
    if objective < split.objective - 1e-9:
        return Split((), tuple(paths), float(objective), float(conn))
    return split


def _reorder_one(D: np.ndarray, durations: np.ndarray, route: Route,
                 start_moves: np.ndarray | None, solution_limit: int) -> Route:
    """One robot's route as an open path, reordered on its own works."""
    if len(route) < 2:
        return route
    idx = np.array([i for i, _ in route])
    ends = np.ravel(np.column_stack([2 * idx, 2 * idx + 1]))
    local = {int(i): t for t, i in enumerate(idx)}
    seed = [[(local[i], r) for i, r in route]]
    sm = None if start_moves is None else start_moves[None, ends]
    found = solve_routes(D[np.ix_(ends, ends)], durations[idx], seed, start_moves=sm,
                         solution_limit=solution_limit)
    return route if found is None else [(int(idx[t]), r) for t, r in found[0]]


def _assign(routes: list[Route], starts: np.ndarray, pts: np.ndarray) -> list[Route]:
    """Routes matched to start positions as :func:`.split.assign_starts` matches paths."""
    firsts = [pts[2 * r[0][0] + int(r[0][1])] if r else None for r in routes]
    cost = np.array([[0.0 if f is None else float(np.linalg.norm(s - f)) for f in firsts]
                     for s in starts])
    rows, cols = linear_sum_assignment(cost)
    out: list[Route] = [[] for _ in range(len(starts))]
    for r, c in zip(rows, cols, strict=True):
        out[r] = routes[c]
    return out


def improve_open(D: np.ndarray, order: np.ndarray, reverse: np.ndarray, *,
                 solution_limit: int = SOLUTION_LIMIT) -> tuple[np.ndarray, np.ndarray]:
    """An open path of pieces (as :func:`~doublecover.routing.ordering.order_ends` returns it)
    reordered by :func:`solve_routes` where its total move length drops.

    Examples
    --------
    >>> ends = np.array([[x, y] for x in (0.0, 2.0, 1.0, 3.0) for y in (0.0, 1.0)])
    >>> D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    >>> order, rev = improve_open(D, np.arange(4), np.zeros(4, dtype=int))
    >>> order.tolist() in ([0, 2, 1, 3], [3, 1, 2, 0])
    True
    """
    route = [(int(i), bool(r)) for i, r in zip(order, reverse, strict=True)]
    if len(route) < 3:
        return order, reverse
    found = solve_routes(D, np.zeros(len(route)), [route], solution_limit=solution_limit)
    if found is None or _moves(D, found[0]) >= _moves(D, route) - 1e-9:
        return order, reverse
    return (np.array([i for i, _ in found[0]], dtype=np.int64),
            np.array([int(r) for _, r in found[0]], dtype=np.int64))
