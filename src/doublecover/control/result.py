"""What a closed-loop simulation produced: per-robot traces, failures and metrics.

Kept apart from :mod:`~doublecover.control.simulate` so that the pictures in
:mod:`doublecover.plotting.simulation` read results without importing the
simulator (no import cycle between control and plotting).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from doublecover.control.mpc import MPCSettings
from doublecover.trajectory import Plan

#: Distance within which a crack point counts as filled [m] (paper V).
FILL_TOLERANCE = 0.01

#: Codes of :attr:`RobotTrace.phase`.
PHASES = ("track", "align", "follow", "done", "wait")
TRACK, ALIGN, FOLLOW, DONE, WAIT = range(5)


@dataclass(frozen=True)
class SolveFailure:
    """One failed MPC solve.

    Attributes
    ----------
    time : float
        Simulation time [s].
    robot : int
    controller : str
        ``ALIGNMPC`` or ``FOLLOWMPC``.
    status : str
        The QP solver's return status.
    """

    time: float
    robot: int
    controller: str
    status: str


@dataclass(frozen=True)
class RobotTrace:
    """What one robot did in the simulation; K steps of ``dt``.

    Attributes
    ----------
    pose : (K + 1, 3) float array [m, m, rad]
        Body pose at each step start and at the end.
    nozzle : (K + 1, 2) float array [m]
        Nozzle position.
    u : (K, 3) float array [m/s, m/s, rad/s]
        Applied world-frame twist.
    wheel_speed : (K,) float array [rad/s]
        Largest wheel speed ``max |A_r u|`` of each step.
    phase : (K,) int array
        Index into :data:`PHASES`.
    nozzle_on : (K,) bool array
        Nozzle open during the step (following, not yielding).
    tracking_error : (K,) float array [m]
        Nozzle distance from the crack it traces; NaN with the nozzle off.
    band_residual : (K,) float array [m]
        ``|A_e^T r + c_e|`` of the body after each FOLLOWMPC step; NaN otherwise.
    avoiding : (K,) bool array
        The robot yielded or detoured in this step.
    solve_time : (K,) float array [s]
        MPC step time; NaN for tracker steps.
    finish_time : float
        Time its last task ended [s]; NaN if it did not finish.
    n_components : int
        CLUSTEREDGES components of its path.
    notes : tuple of str
        Events worth reporting (alignment timeouts, aborted passes).
    holding : (K,) bool array
        The robot stood still for the schedule in this step: a wait segment,
        or a progress gate (another robot must pass first).
    """

    pose: np.ndarray
    nozzle: np.ndarray
    u: np.ndarray
    wheel_speed: np.ndarray
    phase: np.ndarray
    nozzle_on: np.ndarray
    tracking_error: np.ndarray
    band_residual: np.ndarray
    avoiding: np.ndarray
    solve_time: np.ndarray
    finish_time: float
    n_components: int
    notes: tuple[str, ...] = ()
    holding: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def nozzle_runs(self) -> list[np.ndarray]:
        """Nozzle polylines while it is open, each (M >= 2, 2) [m]."""
        on = self.nozzle_on
        runs = []
        k = 0
        n = len(on)
        while k < n:
            if not on[k]:
                k += 1
                continue
            j = k
            while j < n and on[j]:
                j += 1
            runs.append(self.nozzle[k:j + 1])
            k = j
        return runs


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of :func:`simulate_plan`.

    Attributes
    ----------
    plan : Plan
        The simulated plan.
    robots : tuple of RobotTrace
    dt : float
        Step [s].
    horizon : int
        MPC horizon [steps].
    safety_distance : float
        Enforced centre-to-centre distance between robots [m].
    min_separation : float
        Smallest centre distance between two robots over the run [m]; inf for one robot.
    failures : tuple of SolveFailure
        Every failed MPC solve, in time order.
    completed : bool
        Every robot finished its path before ``max_time``.
    crack_samples : (S, 2) float array [m]
        Points sampled along the plan's crack intervals.
    crack_weights : (S,) float array [m]
        Crack length each sample stands for.
    filling_error : (S,) float array [m]
        Distance of each sample from the nozzle path with the nozzle open.
    wall_time : float
        Wall-clock time of the simulation [s].
    settings : MPCSettings
    initial_separation : float
        Smallest centre distance at the start [m].  Avoidance guarantees
        ``min_separation >= min(safety_distance, initial_separation)``: robots
        that a plan starts closer than the safety distance never get closer.
    """

    plan: Plan
    robots: tuple[RobotTrace, ...]
    dt: float
    horizon: int
    safety_distance: float
    min_separation: float
    failures: tuple[SolveFailure, ...]
    completed: bool
    crack_samples: np.ndarray
    crack_weights: np.ndarray
    filling_error: np.ndarray
    wall_time: float
    settings: MPCSettings = field(default_factory=MPCSettings)
    initial_separation: float = math.inf

    @property
    def success(self) -> bool:
        """Completed without a failed solve."""
        return self.completed and not self.failures

    @property
    def filling_coverage(self) -> float:
        """Share of crack length within 1 cm of the open nozzle's path."""
        total = float(self.crack_weights.sum())
        if total <= 0:
            return 1.0
        return float(self.crack_weights[self.filling_error <= FILL_TOLERANCE].sum() / total)

    def tracking_errors(self) -> np.ndarray:
        """All per-step nozzle tracking errors with the nozzle open [m]."""
        errs = [r.tracking_error[r.nozzle_on] for r in self.robots]
        return np.concatenate(errs) if errs else np.zeros(0)

    def _robot_metrics(self, i: int, band: float) -> dict[str, Any]:
        """The ``robots[i]`` entry of :meth:`metrics`."""
        r = self.robots[i]
        st = r.solve_time[np.isfinite(r.solve_time)]
        e = r.tracking_error[r.nozzle_on]
        return {
            "robot": i,
            "finish_time_s": None if not math.isfinite(r.finish_time) else r.finish_time,
            "body_path_length_m": float(np.linalg.norm(np.diff(r.pose[:, :2], axis=0),
                                                       axis=1).sum()),
            "nozzle_on_time_s": float(r.nozzle_on.sum() * self.dt),
            "avoidance_time_s": float(r.avoiding.sum() * self.dt),
            "schedule_hold_time_s": float(r.holding.sum() * self.dt),
            "mpc_steps": int(len(st)),
            "mpc_solve_time_mean_s": _stat(st, np.mean),
            "failed_solves": sum(1 for f in self.failures if f.robot == i),
            "tracking_error_mean_m": _stat(e, np.mean),
            "tracking_error_max_m": _stat(e, np.max),
            "max_wheel_speed_rad_s": _stat(r.wheel_speed, np.max),
            "band_residual_max_m": band,
            "components": r.n_components,
            "notes": list(r.notes),
        }

    def metrics(self) -> dict[str, Any]:
        """Flat JSON-ready metrics (SI units, fractions in [0, 1]): sim_metrics.json."""
        err = self.tracking_errors()
        solve = np.concatenate([r.solve_time[np.isfinite(r.solve_time)] for r in self.robots])
        steps = int(sum(len(r.u) for r in self.robots))
        mpc_steps = int(len(solve))
        band = [float(np.nanmax(r.band_residual)) if np.any(np.isfinite(r.band_residual)) else 0.0
                for r in self.robots]
        sim_time = max((len(r.u) for r in self.robots), default=0) * self.dt
        finish = [r.finish_time for r in self.robots]
        per_robot = [self._robot_metrics(i, band[i]) for i in range(len(self.robots))]
        within = self.filling_error <= FILL_TOLERANCE
        return {
            "planner": self.plan.planner,
            "n_robots": len(self.robots),
            "completed": self.completed,
            "filling_coverage": self.filling_coverage,
            "crack_length_m": float(self.crack_weights.sum()),
            "filling_error_mean_m": _stat(self.filling_error[within], np.mean),
            "filling_error_p95_m": _stat(self.filling_error, lambda a: np.percentile(a, 95)),
            "tracking_error_mean_m": _stat(err, np.mean),
            "tracking_error_p95_m": _stat(err, lambda a: np.percentile(a, 95)),
            "tracking_error_max_m": _stat(err, np.max),
            "task_time_s": (float(max(finish)) if finish and all(map(math.isfinite, finish))
                            else sim_time),
            "simulated_time_s": sim_time,
            "avoidance_time_s": float(sum(r.avoiding.sum() for r in self.robots) * self.dt),
            # Standing still for the schedule (waits, progress gates): not avoidance.
            "schedule_hold_time_s": float(sum(r.holding.sum() for r in self.robots) * self.dt),
            "min_separation_m": None if not math.isfinite(self.min_separation)
            else self.min_separation,
            "safety_distance_m": self.safety_distance,
            "initial_separation_m": None if not math.isfinite(self.initial_separation)
            else self.initial_separation,
            "mpc_steps": mpc_steps,
            "mpc_solve_time_mean_s": _stat(solve, np.mean),
            "mpc_solve_time_p95_s": _stat(solve, lambda a: np.percentile(a, 95)),
            "mpc_solve_time_max_s": _stat(solve, np.max),
            "failed_solves": len(self.failures),
            "max_wheel_speed_rad_s": max((v for r in self.robots
                                          if (v := _stat(r.wheel_speed, np.max)) is not None),
                                         default=0.0),
            "wheel_speed_limit_rad_s": self.plan.scenario.robot.max_wheel_speed,
            "band_residual_max_m": max(band, default=0.0),
            "band_epsilon_m": self.settings.epsilon,
            "dt_s": self.dt,
            "horizon": self.horizon,
            "solver": self.settings.solver,
            "steps": steps,
            "wall_time_s": self.wall_time,
            "real_time_factor": sim_time / self.wall_time if self.wall_time > 0 else 0.0,
            "real_time_factor_per_robot": (len(self.robots) * sim_time / self.wall_time
                                           if self.wall_time > 0 else 0.0),
            "robots": per_robot,
        }


def _stat(a: np.ndarray, fn: Any) -> float | None:
    """``fn(a)`` as a float; 0 for an empty array, None (JSON null) where it is undefined.

    JSON has no NaN: a statistic over samples that were never reached (a nozzle
    error of a crack point the run did not fill) is reported as null.

    >>> _stat(np.array([1.0, np.nan]), np.max) is None
    True
    """
    if not len(a):
        return 0.0
    with np.errstate(invalid="ignore"):
        value = float(fn(a))
    return value if math.isfinite(value) else None
