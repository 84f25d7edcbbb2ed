"""doublecover: multi-robot double coverage planning (HCMR).

N robots sense a whole workspace with a wide footprint (radius ``r``) and, in
the same mission, service every crack in it with a narrow tool (radius ``a``).

>>> import doublecover as dc
>>> scenario = dc.demo_scenario(seed=1)
>>> plan = dc.plan(scenario, planner="hcmr")
>>> plan.metrics["sensor_coverage"] >= 0.99
True
"""

from __future__ import annotations

from doublecover.cracks.generator import demo_scenario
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
    "demo_scenario",
    "SolverError",
    "TeamParams",
    "plan",
]

__version__ = "0.1.0"


def plan(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0) -> Plan:
    """Plan a double-coverage mission; see :func:`doublecover.pipeline.plan`."""
    from doublecover.pipeline import plan as _plan

    return _plan(scenario, planner=planner, seed=seed)
