"""Stage 11, nozzle control and closed-loop simulation (paper IV, Algorithm 3).

* :mod:`~doublecover.control.model`: the omni-wheel robot with offset nozzle;
* :mod:`~doublecover.control.cluster`: CLUSTEREDGES and the entry pose;
* :mod:`~doublecover.control.mpc`: ALIGNMPC and FOLLOWMPC (CasADi, RTI QPs);
* :mod:`~doublecover.control.agent`: one robot's tasks, tracker and MPC state;
* :mod:`~doublecover.control.avoidance`: priority-based collision avoidance;
* :mod:`~doublecover.control.prediction`: where a robot will be along its plan;
* :mod:`~doublecover.control.recorder`: the simulator's per-step record;
* :mod:`~doublecover.control.result`: traces, failures and metrics of a run;
* :mod:`~doublecover.control.simulate`: all robots of a plan in closed loop.
"""

from doublecover.control.agent import AgentSettings, TrackerSettings
from doublecover.control.avoidance import AvoidanceSettings
from doublecover.control.cluster import EdgeCluster, Polyline, cluster_edges, entry_pose
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import (
    MAX_DT,
    AlignMPC,
    FollowMPC,
    MPCSettings,
    MPCSolveWarning,
    MPCStepResult,
)
from doublecover.control.result import RobotTrace, SimulationResult, SolveFailure
from doublecover.control.simulate import (
    SimulationSettings,
    SimulationWarning,
    simulate_plan,
    write_simulation_outputs,
)

__all__ = [
    "MAX_DT",
    "AgentSettings",
    "AlignMPC",
    "AvoidanceSettings",
    "EdgeCluster",
    "FollowMPC",
    "MPCSettings",
    "MPCSolveWarning",
    "MPCStepResult",
    "OmniRobotModel",
    "Polyline",
    "RobotTrace",
    "SimulationResult",
    "SimulationSettings",
    "SimulationWarning",
    "SolveFailure",
    "TrackerSettings",
    "cluster_edges",
    "entry_pose",
    "simulate_plan",
    "write_simulation_outputs",
]
