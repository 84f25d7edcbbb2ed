"""Step 5 of the lawnmower: time-balanced strip borders.

:class:`_StripRoutes` plans (and memoises) the route of any strip [a, b];
:func:`_balanced_borders` bisects the borders on the additive time estimate
(:func:`_time_estimate`), then on the planned times (:func:`_least_makespan`),
and refines them where a strip's planned time jumps (:func:`_refined`).
With depots the objective that picks among the borders tried includes the
depot legs, with the robots matched to the strips as they will be.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import shapely

from doublecover.decomposition import GRID, H_MAX_FRACTION, MAX_BISECT
from doublecover.routing import PlanningProblem
from doublecover.routing.baselines import bisect_borders
from doublecover.routing.lawnmower.lanes import service_footprints
from doublecover.routing.lawnmower.pieces import Piece
from doublecover.routing.lawnmower.route import StripPlan, _Moves, _plan_strip
from doublecover.routing.lawnmower.trails import crack_trails
from doublecover.routing.split import depot_assignment

__all__: list[str] = []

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
#: Sweeps of the border refinement over the places where strip times jump.
REFINE_SWEEPS = 2
#: Steps of each kind tried on either side of a border.
REFINE_STEPS = 1
#: A refinement may lengthen the balanced makespan by this fraction at most:
#: the strips stay time-balanced, the objective decides within that margin.
REFINE_MAKESPAN_SLACK = 0.03


class _StripRoutes:
    """The routes of the strips [a, b] of one problem, memoised.

    A strip services the crack edges whose midpoint it holds; what depends
    only on those edges (their trails and service footprints) is shared by
    every strip that owns the same edges.

    Attributes
    ----------
    mids : (E,) float array [m]
        Abscissa of the midpoint of every edge of G_c.
    memo : dict
        The strip plans made so far, by borders and owned edges.
    """

    def __init__(self, problem: PlanningProblem) -> None:
        sc = problem.scenario
        cg = problem.crack_graph
        self.problem = problem
        self.alpha = sc.team.alpha
        self.x_hi = sc.workspace.bounds[2]
        self.mids = np.array([0.5 * (cg.nodes[e.u, 0] + cg.nodes[e.v, 0]) for e in cg.edges],
                             dtype=float)
        self.moves = _Moves(sc.workspace)
        self.sensed, self.reach = service_footprints([cg.nodes[[e.u, e.v]] for e in cg.edges],
                                                     sc.robot.r)
        self.depots = problem.start_positions()
        self.memo: dict[tuple[float, float, tuple[int, ...]], StripPlan] = {}
        # What depends only on the strip's crack edges: trails and service footprints.
        self.by_edges: dict[tuple[int, ...],
                            tuple[list[Piece], shapely.Geometry, shapely.Geometry]] = {}

    def plan_one(self, a: float, b: float) -> StripPlan:
        """The strip [a, b] with the crack edges whose midpoint it holds."""
        mids = self.mids
        owned = (mids >= a) & ((mids < b) | (b >= self.x_hi))
        edges = tuple(int(k) for k in np.flatnonzero(owned))
        key = (a, b, edges)
        if key not in self.memo:
            if edges not in self.by_edges:
                idx = list(edges)
                self.by_edges[edges] = (crack_trails(self.problem, edges),
                                        shapely.union_all(self.sensed[idx]),
                                        shapely.union_all(self.reach[idx]))
            trails, near, far = self.by_edges[edges]
            self.memo[key] = _plan_strip(self.problem, a, b, trails, (near, far), self.moves)
        return self.memo[key]

    def plan_strips(self, borders: Sequence[float]) -> list[StripPlan]:
        return [self.plan_one(a, b) for a, b in zip(borders[:-1], borders[1:], strict=True)]

    def reordered(self, strips: list[StripPlan]) -> list[StripPlan]:
        """The final strips with their pieces also ordered by OR-Tools routing, where shorter."""
        out = []
        for s in strips:
            edges = next(k[2] for k, v in self.memo.items() if v is s)
            trails, near, far = self.by_edges[edges]
            new = _plan_strip(self.problem, s.x0, s.x1, trails, (near, far), self.moves,
                              vrp=True)
            out.append(new if new.length < s.length - 1e-9 else s)
        return out

    def objective(self, strips: list[StripPlan]) -> float:
        """``sum L + alpha max t_f`` of the strips' routes [m]; with depots, the
        legs included and the robots matched to the strips as they will be
        (:func:`~doublecover.routing.split.depot_assignment`)."""
        if self.depots is None:
            return (sum(s.length for s in strips)
                    + self.alpha * max(s.duration for s in strips))
        return depot_assignment(
            self.depots, [s.segments[0].xy[0] if s.segments else None for s in strips],
            [s.segments[-1].xy[-1] if s.segments else None for s in strips],
            np.array([s.length for s in strips]), np.array([s.duration for s in strips]),
            returns=self.problem.returns, v_e=self.problem.scenario.robot.v_e,
            alpha=self.alpha).objective


def _time_estimate(problem: PlanningProblem, mids: np.ndarray) -> Callable[[float], float]:
    """The additive nominal time [s] of everything left of x, as a function of x [m]."""
    sc = problem.scenario
    robot = sc.robot
    cg = problem.crack_graph
    ws = sc.workspace
    x_lo = ws.bounds[0]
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

    return estimate


def _balanced_borders(problem: PlanningProblem, routes: _StripRoutes) -> tuple[list[float], int]:
    """The strip borders, left to right, and the number of makespan sweeps.

    Bisection on the additive estimate first; with more than one robot, then
    the least planned makespan (:func:`_least_makespan`) and the refinement
    where strip times jump (:func:`_refined`).
    """
    sc = problem.scenario
    n = sc.team.n_robots
    x_lo, _, x_hi, _ = sc.workspace.bounds
    h_max = H_MAX_FRACTION * sc.robot.r
    estimate = _time_estimate(problem, routes.mids)
    total_est = estimate(x_hi + 1.0)
    borders = bisect_borders(estimate, x_lo, x_hi, n, total=total_est,
                             tol=1e-6 * max(total_est, 1e-9), xtol=GRID)
    sweeps = 0
    if n > 1:
        borders, sweeps = _least_makespan(borders, routes.plan_one, routes.plan_strips,
                                          routes.objective, estimate, lane_width=2.0 * h_max)
        borders = _refined(borders, routes.plan_strips, routes.objective, mids=routes.mids,
                           lane_width=2.0 * h_max)
    return borders, sweeps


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
