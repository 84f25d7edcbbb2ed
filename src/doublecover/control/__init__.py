"""Stage 11, nozzle control and closed-loop simulation (paper IV, Algorithm 3).

* :mod:`~doublecover.control.model`: the omni-wheel robot with offset nozzle;
* :mod:`~doublecover.control.cluster`: CLUSTEREDGES and the entry pose;
* :mod:`~doublecover.control.mpc`: ALIGNMPC and FOLLOWMPC (CasADi, RTI QPs);
* :mod:`~doublecover.control.simulate`: all robots of a plan in closed loop.
"""

from doublecover.control.cluster import EdgeCluster, Polyline, cluster_edges, entry_pose
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import AlignMPC, FollowMPC, MPCSettings, MPCSolveWarning, MPCStepResult
from doublecover.control.simulate import (
    SimulationResult,
    SimulationWarning,
    simulate_plan,
    write_simulation_outputs,
)

__all__ = [
    "AlignMPC",
    "EdgeCluster",
    "FollowMPC",
    "MPCSettings",
    "MPCSolveWarning",
    "MPCStepResult",
    "OmniRobotModel",
    "Polyline",
    "SimulationResult",
    "SimulationWarning",
    "cluster_edges",
    "entry_pose",
    "simulate_plan",
    "write_simulation_outputs",
]
