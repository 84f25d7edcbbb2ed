"""The simulator's recorder (do-mpc's ``Data``): one row per robot and step.

:class:`SimulationRecorder` is owned by :func:`~doublecover.control.simulate.simulate_plan`;
each step it takes one :class:`StepRecord` per robot, every failed MPC solve
and the team's smallest centre distance, and at the end turns them into the
:class:`~doublecover.control.result.RobotTrace` arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from doublecover.control.model import OmniRobotModel
from doublecover.control.result import RobotTrace, SolveFailure


@dataclass(frozen=True)
class StepRecord:
    """What one robot did in one step of ``dt``.

    Attributes
    ----------
    u : (3,) float array [m/s, m/s, rad/s]
        Applied world-frame twist.
    phase : int
        Index into :data:`~doublecover.control.result.PHASES` during the step.
    nozzle_on : bool
    tracking_error : float
        Nozzle distance from its crack [m]; NaN with the nozzle off.
    band_residual : float
        ``|A_e^T r + c_e|`` after a FOLLOWMPC step [m]; NaN otherwise.
    avoiding : bool
    solve_time : float
        MPC step time [s]; NaN for tracker steps.
    pose : (3,) float array [m, m, rad]
        Body pose at the end of the step.
    holding : bool
        Standing still for the schedule (a wait, a progress gate).
    """

    u: np.ndarray
    phase: int
    nozzle_on: bool
    tracking_error: float
    band_residual: float
    avoiding: bool
    solve_time: float
    pose: np.ndarray
    holding: bool = False


class SimulationRecorder:
    """Every robot's steps, every failed solve and the smallest separation of a run.

    Parameters
    ----------
    start_poses : sequence of (3,) float arrays [m, m, rad]
        Each robot's pose before the first step.
    """

    def __init__(self, start_poses: list[np.ndarray]) -> None:
        self.start_poses: list[np.ndarray] = [np.array(p, dtype=float) for p in start_poses]
        self.steps: list[list[StepRecord]] = [[] for _ in start_poses]
        self.failures: list[SolveFailure] = []
        self.min_separation: float = math.inf

    def record_step(self, robot: int, step: StepRecord) -> None:
        """Append robot ``robot``'s step."""
        self.steps[robot].append(step)

    def record_failure(self, failure: SolveFailure) -> None:
        """Keep a failed MPC solve (time order is the caller's)."""
        self.failures.append(failure)

    def record_separation(self, distance: float) -> None:
        """Track the smallest centre distance between two robots [m]."""
        self.min_separation = min(self.min_separation, distance)

    def trace(self, robot: int, model: OmniRobotModel, *, finish_time: float,
              n_components: int, notes: tuple[str, ...]) -> RobotTrace:
        """The recorded steps of ``robot`` as a :class:`RobotTrace`."""
        steps = self.steps[robot]
        pose = np.asarray([self.start_poses[robot]] + [s.pose for s in steps])
        u = np.asarray([s.u for s in steps]).reshape(-1, 3)
        wheel = np.array([np.max(np.abs(model.wheel_speeds(q, v)))
                          for q, v in zip(pose[:-1], u, strict=True)]) if len(u) else np.zeros(0)
        return RobotTrace(
            pose=pose, nozzle=model.nozzle(pose), u=u, wheel_speed=wheel,
            phase=np.asarray([s.phase for s in steps], dtype=int),
            nozzle_on=np.asarray([s.nozzle_on for s in steps], bool),
            tracking_error=np.asarray([s.tracking_error for s in steps], float),
            band_residual=np.asarray([s.band_residual for s in steps], float),
            avoiding=np.asarray([s.avoiding for s in steps], bool),
            solve_time=np.asarray([s.solve_time for s in steps], float),
            finish_time=finish_time, n_components=n_components, notes=notes,
            holding=np.asarray([s.holding for s in steps], bool))
