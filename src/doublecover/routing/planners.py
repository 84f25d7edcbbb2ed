"""The planner registry: every planner behind one signature.

- ``scc``: SCC (ref. [9]), one unregulated Eulerian tour, one robot;
- ``g-mscc``: G-mSCC, the SCC tour split into N time-balanced parts.

- ``hcmr``: HCMR (the default), Morse-bounded tours by hierarchical cyclic
  merging, each split, the best (tour, split) kept;
- ``s-mscc``: S-mSCC, equal-area strips, SCC in each, one robot a strip;
- ``mgreedy``: mGreedy, the least-busy robot takes the nearest unswept lane or
  unserved crack edge;
- ``lawnmower``: the practitioner's baseline, N time-balanced vertical
  strips, each mowed by boustrophedon lanes with its cracks serviced on the
  way, ordered by 2-opt / or-opt, or one such strip over the whole site cut
  into N time-balanced shares, whichever costs less
  (:mod:`doublecover.routing.lawnmower`).
"""

from __future__ import annotations

import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.routing import Planner, PlanningProblem, RoutingResult, allocate, refine
from doublecover.routing.tours import scc_tour


def plan_scc(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """SCC: single robot, one Hierholzer tour of G_sim, realised."""
    if problem.scenario.team.n_robots != 1:
        raise InvalidScenarioError(
            f"scc is a single-robot planner (got N = {problem.scenario.team.n_robots}); "
            "use g-mscc or hcmr for a team")
    return plan_gmscc(problem, rng)


def plan_gmscc(problem: PlanningProblem, rng: np.random.Generator) -> RoutingResult:
    """G-mSCC: the SCC tour, realised and split into N balanced sub-paths."""
    alloc = refine(problem, allocate(problem, scc_tour(problem.graphs.sim)))
    return RoutingResult(alloc.split.robots, alloc.split.connection_length,
                         info={"n_tours": 1, "objective_m": alloc.split.objective})


def _registry() -> dict[str, Planner]:
    from doublecover.routing.baselines import plan_mgreedy, plan_smscc
    from doublecover.routing.hcmr import plan_hcmr
    from doublecover.routing.lawnmower import plan_lawnmower

    return {
        "hcmr": plan_hcmr,
        "scc": plan_scc,
        "g-mscc": plan_gmscc,
        "s-mscc": plan_smscc,
        "mgreedy": plan_mgreedy,
        "lawnmower": plan_lawnmower,
    }


PLANNERS: dict[str, Planner] = _registry()
