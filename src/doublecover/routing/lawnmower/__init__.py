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
6. **Depots.**  Without depots each robot starts where its strip's
   route starts; with them, robots are matched to strips by
   :func:`~doublecover.routing.split.assign_starts` (as in every planner;
   a route may be driven backwards), drive there first and, with
   ``team.return``, back at the end.
7. **One shared strip** (:func:`_shared_strip`).  With N > 1 the whole site
   is also planned as one strip (steps 2-4), its route closed into a chain
   and cut into N time-balanced shares by the split every tour-based
   planner uses (:func:`~doublecover.routing.split.split_chain`: at its
   moves, inside lanes in pieces of
   :attr:`~doublecover.routing.Conditions.lane_piece`, never inside a
   service segment; depots as there).  The robots then drive one route
   one after another, as a field team does when strips would be narrower
   than the lanes they need.  It replaces the N strips when its
   ``sum L + alpha max t_f`` is lower.  N strips round each strip's bands
   up on their own and cannot move a robot's share by less than a band;
   with N = 12 on the paper's 4.7 m site each strip is narrower than one
   band and drives a whole lane.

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

Layout
------
One module a step: :mod:`.pieces` (the work pieces), :mod:`.lanes` (step 2
and the coverage check), :mod:`.trails` (step 3), :mod:`.route` (step 4, one
strip's route) and :mod:`.strips` (step 5, the borders); this package runs
them (:func:`plan_lawnmower`).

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

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from doublecover.routing import Alternative, PlanningProblem, RoutingResult
from doublecover.routing.baselines import vertical_strip
from doublecover.routing.lawnmower.lanes import COVER_RTOL as COVER_RTOL
from doublecover.routing.lawnmower.lanes import NEED_FRACTION as NEED_FRACTION
from doublecover.routing.lawnmower.lanes import SLIVER_AREA as SLIVER_AREA
from doublecover.routing.lawnmower.lanes import SLIVER_FRACTION as SLIVER_FRACTION
from doublecover.routing.lawnmower.lanes import _uncovered, service_footprints, strip_lanes
from doublecover.routing.lawnmower.pieces import Piece
from doublecover.routing.lawnmower.route import StripPlan, order_pieces
from doublecover.routing.lawnmower.strips import BALANCE_RTOL as BALANCE_RTOL
from doublecover.routing.lawnmower.strips import REFINE_MAKESPAN_SLACK as REFINE_MAKESPAN_SLACK
from doublecover.routing.lawnmower.strips import REFINE_STEPS as REFINE_STEPS
from doublecover.routing.lawnmower.strips import REFINE_SWEEPS as REFINE_SWEEPS
from doublecover.routing.lawnmower.strips import SWEEP_PROBES as SWEEP_PROBES
from doublecover.routing.lawnmower.strips import SWEEP_SLACK as SWEEP_SLACK
from doublecover.routing.lawnmower.strips import SWEEP_STEPS as SWEEP_STEPS
from doublecover.routing.lawnmower.strips import SWEEP_XTOL as SWEEP_XTOL
from doublecover.routing.lawnmower.strips import _balanced_borders, _StripRoutes
from doublecover.routing.lawnmower.trails import crack_trails
from doublecover.routing.split import Split, assign_starts, split_chain
from doublecover.trajectory import RobotPath

#: The shared strip replaces the N strips only when its objective is lower by this fraction.
SHARED_RTOL = 1e-9

__all__ = ["Piece", "StripPlan", "crack_trails", "order_pieces", "plan_lawnmower",
           "service_footprints", "strip_lanes"]


def plan_lawnmower(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """The lawnmower: N time-balanced strips (or one, shared), mowed and their cracks serviced.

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
        them), or share i of the one shared strip (``info["strips"]``).
        ``connection_length`` is the transit between work pieces (lane hops
        and approaches from start poses excluded); ``info`` holds the strip
        borders, their nominal times and ratio, and piece counts.
    """
    routes = _StripRoutes(problem)
    borders, sweeps = _balanced_borders(problem, routes)
    strips = routes.plan_strips(borders)
    if problem.conditions.vrp is not None and not problem.conditions.paper:
        strips = routes.reordered(strips)
    objective = routes.objective(strips)
    shared = _shared_strip(problem, routes)
    n_plans = len(routes.memo)
    in_strips = functools.partial(_routing_result, problem, borders, strips, sweeps=sweeps,
                                  n_plans=n_plans, objective=objective)
    if shared is None:
        return in_strips()
    whole, split = shared
    in_one = functools.partial(_shared_result, problem, whole, split, n_plans=n_plans,
                               strips_objective=objective)
    # The other layout is an alternative the pipeline's deconfliction may prefer.
    if split.objective < objective - SHARED_RTOL * abs(objective):
        return dataclasses.replace(in_one(), alternatives=(
            Alternative("strips", objective, in_strips),))
    res = in_strips()
    res.info["shared_strip_objective_m"] = float(split.objective)
    return dataclasses.replace(res, alternatives=(
        Alternative("shared strip", float(split.objective), in_one),))


def _shared_strip(problem: PlanningProblem, routes: _StripRoutes
                  ) -> tuple[StripPlan, Split] | None:
    """The whole site as one strip, its route cut into N time-balanced shares.

    What a field team does when strips one robot wide would be narrower than
    the lanes they need, or round up badly: one lawnmower route over the
    site, driven by the robots one after another along it.  The route is
    closed into a chain and cut by the split every tour-based planner uses
    (:func:`~doublecover.routing.split.split_chain`: cuts at its moves or,
    with :attr:`~doublecover.routing.Conditions.lane_piece`, inside lanes;
    never inside a service segment).  None with one robot or no work.
    """
    sc = problem.scenario
    if sc.team.n_robots < 2:
        return None
    x_lo, _, x_hi, _ = sc.workspace.bounds
    whole = routes.plan_one(x_lo, x_hi)
    if problem.conditions.vrp is not None and not problem.conditions.paper:
        whole = routes.reordered([whole])[0]
    chain = whole.chain(routes.moves)
    if chain is None:
        return None
    cond = problem.conditions
    if cond.lane_piece is not None and not cond.paper and problem.start_positions() is None:
        chain = chain.subdivided(cond.lane_piece)
    split = split_chain(chain, n_robots=sc.team.n_robots, robot=sc.robot, alpha=sc.team.alpha,
                        polish=cond.polish and not cond.paper,
                        start_positions=problem.start_positions(), workspace=sc.workspace,
                        returns=problem.returns)
    return whole, split


def _shared_result(problem: PlanningProblem, whole: StripPlan, split: Split, *, n_plans: int,
                   strips_objective: float) -> RoutingResult:
    """The plan of :func:`_shared_strip` and the planner's ``info``."""
    sc = problem.scenario
    info = _info(problem, "one strip shared by the team", [whole.x0, whole.x1],
                 [p.duration(sc.robot) for p in split.robots], [whole], sweeps=0,
                 n_plans=n_plans, objective=split.objective)
    return RoutingResult(split.robots, float(split.connection_length),
                         info={**info, "strips_objective_m": float(strips_objective)})


def _routing_result(problem: PlanningProblem, borders: Sequence[float],
                    strips: list[StripPlan], *, sweeps: int, n_plans: int,
                    objective: float) -> RoutingResult:
    """The robots' paths (approaches from start poses added) and the planner's ``info``."""
    sc = problem.scenario
    ws = sc.workspace
    paths = [list(s.segments) for s in strips]
    starts = problem.start_positions()
    if starts is not None:
        paths = assign_starts(paths, starts, ws, returns=problem.returns, robot=sc.robot,
                              alpha=sc.team.alpha)
    return RoutingResult(
        tuple(RobotPath(tuple(p)) for p in paths),
        float(sum(s.connection_length for s in strips)),
        info=_info(problem, "time-balanced vertical strips", borders,
                   [s.duration for s in strips], strips, sweeps=sweeps, n_plans=n_plans,
                   objective=objective))


def _info(problem: PlanningProblem, layout: str, borders: Sequence[float],
          times: Sequence[float], strips: Sequence[StripPlan], *, sweeps: int, n_plans: int,
          objective: float) -> dict:
    """The planner's ``info``: the layout, its strips' borders and robots' times."""
    sc = problem.scenario
    busy = [t for t in times if t > 0]
    return {"strips": layout,
            "strip_borders_m": [float(b) for b in borders],
            "strip_times_s": [float(t) for t in times],
            "strip_time_ratio": float(max(busy) / min(busy)) if busy else 1.0,
            "strip_uncovered_m2": [_uncovered(vertical_strip(sc.workspace, s.x0, s.x1),
                                              s.segments, sc.robot.r) for s in strips],
            "balance_sweeps": sweeps,
            "strip_plans": n_plans,
            "objective_m": float(objective),
            "n_lanes": int(sum(s.n_lanes for s in strips)),
            "n_crack_trails": int(sum(s.n_trails for s in strips)),
            "n_crack_edges": len(problem.crack_graph.edges)}
