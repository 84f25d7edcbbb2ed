"""The planner registry: every planner behind one signature.

- ``scc``: SCC (ref. [9]), one unregulated Eulerian tour, one robot;
- ``g-mscc``: G-mSCC, the SCC tour split into N time-balanced parts.

HCMR and the other baselines register here as they land.
"""

from __future__ import annotations

import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.routing import Planner, PlanningProblem, RoutingResult, allocate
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
    alloc = allocate(problem, scc_tour(problem.graphs.sim))
    return RoutingResult(alloc.split.robots, alloc.split.connection_length,
                         info={"n_tours": 1, "objective_m": alloc.split.objective})


PLANNERS: dict[str, Planner] = {
    "scc": plan_scc,
    "g-mscc": plan_gmscc,
}
