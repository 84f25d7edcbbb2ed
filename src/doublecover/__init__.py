"""doublecover: multi-robot double coverage planning (HCMR).

N robots sense a whole workspace with a wide footprint (radius ``r``) and, in
the same mission, service every crack in it with a narrow tool (radius ``a``).

>>> import doublecover as dc
>>> scenario = dc.Scenario.default_demo(seed=1)
>>> plan = dc.plan(scenario, planner="hcmr")
>>> plan.metrics["sensor_coverage"] >= 0.99
True
"""

from __future__ import annotations

from doublecover.errors import (
    DoubleCoverError,
    InfeasiblePlanError,
    InvalidScenarioError,
    SolverError,
)
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.trajectory import Plan

__all__ = [
    "CrackNetwork",
    "DoubleCoverError",
    "InfeasiblePlanError",
    "InvalidScenarioError",
    "Plan",
    "RobotParams",
    "Scenario",
    "SolverError",
    "TeamParams",
    "plan",
]

__version__ = "0.1.0"


def plan(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0) -> Plan:
    """Plan a double-coverage mission; see :func:`doublecover.pipeline.plan`."""
    from doublecover.pipeline import plan as _plan

    return _plan(scenario, planner=planner, seed=seed)
