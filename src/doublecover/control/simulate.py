"""Closed-loop simulation of a whole plan: N robots, MPC nozzle control, avoidance.

Model / controller / simulator, as in do-mpc: :class:`OmniRobotModel` is the
plant, each robot owns one :class:`AlignMPC`, one :class:`FollowMPC` (each
built once and warm-started every step) and a path tracker, and
:func:`simulate_plan` steps all robots together at ``dt``.

Per robot, the plan's segments become tasks (paper Algorithm 3):

* **explore / transit** segments are driven by a saturated look-ahead
  tracker at ``v_e`` (no crack MPC needed there); it already turns the body
  toward the entry heading of the next filling component;
* each **CLUSTEREDGES** component is entered with ALIGNMPC (nozzle off) and
  then serviced with FOLLOWMPC (nozzle on), the nozzle reference advancing
  along the crack at ``v_s``; an edge is complete at ``s >= 1 - delta``.

**Collision avoidance** is priority based: a robot that is still working and
has the lower index has right of way (finished robots rank last).  Robots
are moved one by one in priority order, and a move is accepted only if the
new position keeps the safety distance from every other robot's already
decided (or current) position, so the distance can never fall below it.
A lower-priority robot also *yields* (waits) when its next position comes
within the safety distance of a higher-priority robot's positions predicted
over the next four seconds, and *detours* (steps sideways, nozzle off; a broken
filling pass is re-aligned and resumed where it stopped) when it blocks a
higher-priority robot.  Time spent yielding or detouring is avoidance time.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.control.cluster import EdgeCluster, Polyline, cluster_edges, entry_pose
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import (
    AlignMPC,
    FollowMPC,
    MPCSettings,
    MPCSolveWarning,
    MPCStepResult,
    band_line,
)
from doublecover.trajectory import Mode, Plan, Segment

#: Distance within which a crack point counts as filled [m] (paper V).
FILL_TOLERANCE = 0.01

#: Codes of :attr:`RobotTrace.phase`.
PHASES = ("track", "align", "follow", "done")
TRACK, ALIGN, FOLLOW, DONE = range(4)


class SimulationWarning(UserWarning):
    """Something in a closed-loop simulation did not go to plan (failed solves, timeouts)."""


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

    def metrics(self) -> dict[str, Any]:
        """Flat JSON-ready metrics (SI units, fractions in [0, 1]): sim_metrics.json."""
        err = self.tracking_errors()
        solve = np.concatenate([r.solve_time[np.isfinite(r.solve_time)] for r in self.robots])
        steps = int(sum(len(r.u) for r in self.robots))
        mpc_steps = int(len(solve))
        band = [float(np.nanmax(r.band_residual)) if np.any(np.isfinite(r.band_residual)) else 0.0
                for r in self.robots]
        sim_time = max((len(r.u) for r in self.robots), default=0) * self.dt

        def stat(a: np.ndarray, fn: Any) -> float:
            return float(fn(a)) if len(a) else 0.0

        finish = [r.finish_time for r in self.robots]
        per_robot = []
        for i, r in enumerate(self.robots):
            st = r.solve_time[np.isfinite(r.solve_time)]
            e = r.tracking_error[r.nozzle_on]
            per_robot.append({
                "robot": i,
                "finish_time_s": None if not math.isfinite(r.finish_time) else r.finish_time,
                "body_path_length_m": float(np.linalg.norm(np.diff(r.pose[:, :2], axis=0),
                                                           axis=1).sum()),
                "nozzle_on_time_s": float(r.nozzle_on.sum() * self.dt),
                "avoidance_time_s": float(r.avoiding.sum() * self.dt),
                "mpc_steps": int(len(st)),
                "mpc_solve_time_mean_s": stat(st, np.mean),
                "failed_solves": sum(1 for f in self.failures if f.robot == i),
                "tracking_error_mean_m": stat(e, np.mean),
                "tracking_error_max_m": stat(e, np.max),
                "max_wheel_speed_rad_s": stat(r.wheel_speed, np.max),
                "band_residual_max_m": band[i],
                "components": r.n_components,
                "notes": list(r.notes),
            })
        within = self.filling_error <= FILL_TOLERANCE
        return {
            "planner": self.plan.planner,
            "n_robots": len(self.robots),
            "completed": self.completed,
            "filling_coverage": self.filling_coverage,
            "crack_length_m": float(self.crack_weights.sum()),
            "filling_error_mean_m": stat(self.filling_error[within], np.mean),
            "filling_error_p95_m": stat(self.filling_error, lambda a: np.percentile(a, 95)),
            "tracking_error_mean_m": stat(err, np.mean),
            "tracking_error_p95_m": stat(err, lambda a: np.percentile(a, 95)),
            "tracking_error_max_m": stat(err, np.max),
            "task_time_s": (float(max(finish)) if finish and all(map(math.isfinite, finish))
                            else sim_time),
            "simulated_time_s": sim_time,
            "avoidance_time_s": float(sum(r.avoiding.sum() for r in self.robots) * self.dt),
            "min_separation_m": None if not math.isfinite(self.min_separation)
            else self.min_separation,
            "safety_distance_m": self.safety_distance,
            "initial_separation_m": None if not math.isfinite(self.initial_separation)
            else self.initial_separation,
            "mpc_steps": mpc_steps,
            "mpc_solve_time_mean_s": stat(solve, np.mean),
            "mpc_solve_time_p95_s": stat(solve, lambda a: np.percentile(a, 95)),
            "mpc_solve_time_max_s": stat(solve, np.max),
            "failed_solves": len(self.failures),
            "max_wheel_speed_rad_s": max((stat(r.wheel_speed, np.max) for r in self.robots),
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


# --------------------------------------------------------------------------
# Controllers of one robot
# --------------------------------------------------------------------------

class _PathTracker:
    """Saturated look-ahead tracker for explore/transit polylines at a fixed speed."""

    def __init__(self, poly: Polyline, speed: float, model: OmniRobotModel,
                 lookahead: float = 0.04, tol: float = 0.003, gain: float = 4.0) -> None:
        self.poly = poly
        self.speed = speed
        self.model = model
        self.lookahead = lookahead
        self.tol = tol
        self.gain = gain
        self.sigma = 0.0

    def step(self, pose: np.ndarray, theta_ref: float | None) -> tuple[np.ndarray, bool]:
        p = pose[:2]
        sig, _ = self.poly.project(p, self.sigma - 0.02, self.sigma + 0.25)
        self.sigma = max(self.sigma, sig)
        end = self.poly.xy[-1]
        to_end = end - p
        dist_end = float(np.hypot(*to_end))
        if self.poly.length - self.sigma <= self.lookahead:
            if dist_end <= self.tol:
                return np.zeros(3), True
            v = min(self.speed, self.gain * dist_end) * to_end / dist_end
        else:
            tgt = self.poly.point(self.sigma + self.lookahead)
            d = tgt - p
            v = self.speed * d / max(float(np.hypot(*d)), 1e-12)
        w = 0.0
        if theta_ref is not None:
            w = float(np.clip(2.0 * _wrap(theta_ref - pose[2]), -1.0, 1.0))
        return self.model.saturate(pose, np.array([v[0], v[1], w])), False


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class _Task:
    kind: str  # "track" or "service"
    poly: Polyline | None = None
    speed: float = 0.0
    cluster: EdgeCluster | None = None


class _Agent:
    """One robot: task list, controllers, state and the trace being recorded."""

    def __init__(self, index: int, segments: tuple[Segment, ...], plan: Plan,
                 model: OmniRobotModel, settings: MPCSettings, start_theta: float) -> None:
        self.index = index
        self.model = model
        self.settings = settings
        robot = plan.scenario.robot
        self.v_s = robot.v_s
        clusters = cluster_edges_from(segments)
        self.n_components = len(clusters)
        by_first = {c.segments[0]: c for c in clusters}
        in_cluster = {i for c in clusters for i in c.segments}
        self.tasks: list[_Task] = []
        for i, seg in enumerate(segments):
            if i in by_first:
                self.tasks.append(_Task("service", cluster=by_first[i]))
            elif i not in in_cluster and seg.length > 0:
                self.tasks.append(_Task("track", Polyline.from_points(seg.xy), seg.speed(robot)))
        start = segments[0].xy[0] if segments else np.zeros(2)
        self.pose = np.array([start[0], start[1], start_theta], dtype=float)
        self.align = AlignMPC(model, settings) if clusters else None
        self.follow = FollowMPC(model, settings) if clusters else None
        self.lines_cache: dict[int, np.ndarray] = {}
        self.task_i = -1
        self.phase = DONE
        self.finish_time = math.nan
        self.notes: list[str] = []
        self.fail_streak = 0
        self.phase_time = 0.0
        self.detour_from: int | None = None
        self.detour_steps = 0
        self._next_task(0.0)
        # Recording
        self.rec_pose = [self.pose.copy()]
        self.rec_u: list[np.ndarray] = []
        self.rec_phase: list[int] = []
        self.rec_on: list[bool] = []
        self.rec_err: list[float] = []
        self.rec_band: list[float] = []
        self.rec_avoid: list[bool] = []
        self.rec_solve: list[float] = []

    # -- task sequencing ----------------------------------------------------
    def _next_task(self, t: float) -> None:
        self.task_i += 1
        self.phase_time = 0.0
        if self.task_i >= len(self.tasks):
            if self.phase != DONE or math.isnan(self.finish_time):
                self.finish_time = t
            self.phase = DONE
            return
        task = self.tasks[self.task_i]
        if task.kind == "track":
            assert task.poly is not None
            self.tracker = _PathTracker(task.poly, task.speed, self.model)
            self.phase = TRACK
        else:
            self._start_align(task.cluster, 0.0)  # type: ignore[arg-type]

    def _start_align(self, cluster: EdgeCluster, sigma: float) -> None:
        self.cluster = cluster
        self.sigma = sigma
        self.entry = entry_pose(cluster, sigma, self.model.D, self.model.phi, self.pose[2])
        self.entry_nozzle = cluster.crack.point(sigma)
        self.phase = ALIGN
        self.phase_time = 0.0
        assert self.align is not None
        self.align.reset()

    def upcoming_heading(self) -> float | None:
        """Entry heading of the next filling component, for the tracker."""
        for task in self.tasks[self.task_i + 1:self.task_i + 2]:
            if task.kind == "service" and task.cluster is not None:
                return float(entry_pose(task.cluster, 0.0, self.model.D, self.model.phi,
                                        self.pose[2])[2])
        return None

    def _lines(self, cluster: EdgeCluster) -> np.ndarray:
        key = id(cluster)
        if key not in self.lines_cache:
            b = cluster.body.xy
            self.lines_cache[key] = np.array([band_line(b[j], b[j + 1])
                                              for j in range(len(b) - 1)])
        return self.lines_cache[key]

    # -- one control step (proposal) ------------------------------------------
    def propose(self, t: float, failures: list[SolveFailure]) -> dict[str, Any]:
        """Controller output for this step; does not move the robot."""
        out: dict[str, Any] = {"u": np.zeros(3), "on": False, "err": math.nan,
                               "line": None, "solve": math.nan, "pred": None}
        if self.phase == TRACK:
            u, done = self.tracker.step(self.pose, self.upcoming_heading())
            if done:
                self._next_task(t)
                return self.propose(t, failures) if self.phase != DONE else out
            out["u"] = u
            return out
        if self.phase == ALIGN:
            noz = self.model.nozzle(self.pose)
            if (np.hypot(*(noz - self.entry_nozzle)) <= 0.002
                    and np.hypot(*(self.pose[:2] - self.entry[:2])) <= 0.5 * self.settings.epsilon):
                self._start_follow()
                return self.propose(t, failures)
            if self.phase_time > 60.0:
                self.notes.append(f"t={t:.2f}s: alignment did not converge in 60 s; "
                                  "component skipped")
                self._finish_service(t)
                return self.propose(t, failures) if self.phase != DONE else out
            assert self.align is not None
            res = self.align.step(self.pose, self.entry_nozzle, float(self.entry[2]))
            self._book(res, "ALIGNMPC", t, failures, out)
            return out
        if self.phase == FOLLOW:
            return self._follow_step(t, failures, out)
        return out

    def _start_follow(self) -> None:
        self.phase = FOLLOW
        self.phase_time = 0.0
        self.sigma_body, _ = self.cluster.body.project(self.pose[:2], extend=True)
        self.fail_streak = 0
        self.follow_prev = None
        assert self.follow is not None
        self.follow.reset()

    def _finish_service(self, t: float) -> None:
        self._next_task(t)

    def _follow_step(self, t: float, failures: list[SolveFailure],
                     out: dict[str, Any]) -> dict[str, Any]:
        c = self.cluster
        crack = c.crack
        noz = self.model.nozzle(self.pose)
        sig, err = crack.project(noz, self.sigma - 0.01, self.sigma + 0.03)
        self.sigma = max(self.sigma, sig)
        last = c.n_edges - 1
        if c.progress(self.sigma, last) >= 1.0 - self.settings.delta:
            self._finish_service(t)
            return self.propose(t, failures)
        H, dt = self.settings.horizon, self.settings.dt
        ks = np.arange(1, H + 1)
        step = self.v_s * dt
        refs = crack.point(self.sigma + step * ks)
        tangents = crack.tangent(self.sigma + step * (ks - 1))
        body = c.body
        sb, _ = body.project(self.pose[:2], self.sigma_body - 0.02, self.sigma_body + 0.05,
                             extend=True)
        self.sigma_body = max(self.sigma_body, sb)
        # Band line of each predicted body position: its piece of the skeleton.
        pred = self.follow_pred() if self.follow_prev is not None else None
        tan_b = body.tangent(self.sigma_body)
        if pred is None:
            along = self.sigma_body + step * ks
        else:
            along = self.sigma_body + (pred[:, :2] - self.pose[:2]) @ tan_b
        pieces = np.clip(np.searchsorted(body.s, along, side="right") - 1, 0, len(body.s) - 2)
        lines = self._lines(c)[pieces]
        assert self.follow is not None
        res = self.follow.step(self.pose, refs, lines, tangents)
        self._book(res, "FOLLOWMPC", t, failures, out)
        self.follow_prev = res
        if res.success:
            self.fail_streak = 0
        else:
            self.fail_streak += 1
            if self.fail_streak >= 100:
                self.notes.append(f"t={t:.2f}s: FOLLOWMPC failed 100 steps running; re-aligning")
                self._start_align(c, self.sigma)
        out["on"] = True
        out["err"] = err
        out["line"] = lines[0]
        return out

    follow_prev: MPCStepResult | None = None

    def follow_pred(self) -> np.ndarray:
        assert self.follow_prev is not None
        p = self.follow_prev.predicted
        return np.vstack([p[2:], p[-1:]])

    def _book(self, res: MPCStepResult, name: str, t: float, failures: list[SolveFailure],
              out: dict[str, Any]) -> None:
        out["u"] = res.u
        out["solve"] = res.solve_time
        out["pred"] = res.predicted
        if not res.success:
            failures.append(SolveFailure(t, self.index, name, res.status))

    def abort_follow(self) -> None:
        """A detour breaks the filling pass: resume it later where it stopped."""
        if self.phase == FOLLOW:
            self._start_align(self.cluster, self.sigma)

    # -- recording --------------------------------------------------------------
    def apply(self, u: np.ndarray, out: dict[str, Any], avoiding: bool, dt: float) -> None:
        on = bool(out["on"]) and not avoiding
        self.rec_u.append(u)
        self.rec_phase.append(self.phase)
        self.rec_on.append(on)
        self.rec_err.append(float(out["err"]) if on else math.nan)
        self.rec_avoid.append(avoiding)
        self.rec_solve.append(float(out["solve"]))
        self.pose = self.model.step(self.pose, u, dt)
        line = out["line"]
        self.rec_band.append(abs(float(line[:2] @ self.pose[:2] + line[2]))
                             if line is not None and self.phase == FOLLOW else math.nan)
        self.rec_pose.append(self.pose.copy())
        self.phase_time += dt

    def trace(self) -> RobotTrace:
        pose = np.asarray(self.rec_pose)
        u = np.asarray(self.rec_u).reshape(-1, 3)
        wheel = np.array([np.max(np.abs(self.model.wheel_speeds(q, v)))
                          for q, v in zip(pose[:-1], u, strict=True)]) if len(u) else np.zeros(0)
        return RobotTrace(
            pose=pose, nozzle=self.model.nozzle(pose), u=u, wheel_speed=wheel,
            phase=np.asarray(self.rec_phase, dtype=int), nozzle_on=np.asarray(self.rec_on, bool),
            tracking_error=np.asarray(self.rec_err, float),
            band_residual=np.asarray(self.rec_band, float),
            avoiding=np.asarray(self.rec_avoid, bool), solve_time=np.asarray(self.rec_solve, float),
            finish_time=self.finish_time, n_components=self.n_components,
            notes=tuple(self.notes))


def cluster_edges_from(segments: tuple[Segment, ...]) -> tuple[EdgeCluster, ...]:
    """CLUSTEREDGES of a bare segment tuple."""
    from doublecover.trajectory import RobotPath

    return cluster_edges(RobotPath(segments))


# --------------------------------------------------------------------------
# The simulator
# --------------------------------------------------------------------------

def default_safety_distance(model: OmniRobotModel) -> float:
    """Twice the footprint radius (the wheel rims, ``sqrt(L^2 + r_w^2)``) plus 2 cm [m]."""
    return 2.0 * math.hypot(model.wheel_base, model.wheel_radius) + 0.02


def simulate_plan(plan: Plan, *, dt: float = 0.01, horizon: int = 20,
                  safety_distance: float | None = None, max_time: float | None = None,
                  settings: MPCSettings | None = None) -> SimulationResult:
    """Execute a plan in closed loop: all robots, MPC nozzle control, avoidance.

    Parameters
    ----------
    plan : Plan
        Any planner's plan (e.g. ``Plan.from_file("plan.json")``).
    dt : float
        Control and integration step [s] (paper: 0.01 s).
    horizon : int
        MPC horizon H [steps] (paper: 20).
    safety_distance : float, optional
        Smallest allowed centre distance between robots [m]; default
        :func:`default_safety_distance`.
    max_time : float, optional
        Simulated-time cap [s]; default three times the plan's slowest nominal
        robot time plus 120 s.  Robots not done by then are reported.
    settings : MPCSettings, optional
        MPC tuning; its ``dt`` and ``horizon`` are replaced by the arguments.

    Returns
    -------
    SimulationResult
        Traces, failures (also announced by a :class:`SimulationWarning`) and
        the data behind :meth:`SimulationResult.metrics`.
    """
    import dataclasses

    base = settings or MPCSettings()
    settings = dataclasses.replace(base, dt=float(dt), horizon=int(horizon))
    robot = plan.scenario.robot
    model = OmniRobotModel.from_params(robot)
    d_safe = default_safety_distance(model) if safety_distance is None else float(safety_distance)
    nominal = max((p.duration(robot) for p in plan.robots), default=0.0)
    t_max = 3.0 * nominal + 120.0 if max_time is None else float(max_time)
    starts = plan.scenario.start_poses
    agents = [_Agent(i, p.segments, plan, model, settings,
                     float(starts[i, 2]) if starts is not None and i < len(starts) else 0.0)
              for i, p in enumerate(plan.robots)]
    failures: list[SolveFailure] = []
    n = len(agents)
    min_sep = math.inf
    wall0 = time.perf_counter()
    t = 0.0
    bounds = plan.scenario.workspace.bounds
    initial_sep = min((float(np.hypot(*(agents[i].pose[:2] - agents[j].pose[:2])))
                       for i in range(n) for j in range(i + 1, n)), default=math.inf)
    yield_horizon = np.linspace(0.0, 4.0, 21)  # [s]: a yielding robot stays off this stretch
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MPCSolveWarning)
        while any(a.phase != DONE for a in agents) and t < t_max - 1e-9:
            outs = [a.propose(t, failures) for a in agents]
            for a in agents:
                if a.detour_from is not None:
                    a.abort_follow()
            order = sorted(range(n), key=lambda i: (agents[i].phase == DONE, i))
            rank = {i: r for r, i in enumerate(order)}
            nxt = [a.pose[:2].copy() for a in agents]
            vel = [o["u"][:2] for o in outs]
            blocked_by: list[int | None] = [None] * n
            for i in order:
                a = agents[i]
                u = outs[i]["u"]
                avoiding = False
                if a.detour_from is not None:
                    src = a.detour_from
                    u = _detour_twist(a, agents[src], vel[src], model, robot.v_e, bounds)
                    avoiding = True
                    a.detour_steps -= 1
                    if a.detour_steps <= 0:
                        a.detour_from = None
                p_new = a.pose[:2] + dt * u[:2]
                if not avoiding:
                    for j in order[:rank[i]]:
                        if agents[j].phase == DONE:
                            continue
                        pred = agents[j].pose[:2] + np.outer(yield_horizon, vel[j])
                        dmin_new = float(np.min(np.linalg.norm(pred - p_new, axis=1)))
                        dmin_old = float(np.min(np.linalg.norm(pred - a.pose[:2], axis=1)))
                        if dmin_new < d_safe + 0.02 and dmin_new < dmin_old:
                            avoiding = True
                            break
                    if avoiding:
                        u = np.array([0.0, 0.0, u[2]]) if a.phase != FOLLOW else np.zeros(3)
                        u = model.saturate(a.pose, u)
                        p_new = a.pose[:2] + dt * u[:2]
                for j in range(n):
                    if j == i:
                        continue
                    qj = nxt[j]
                    d_new = float(np.hypot(*(p_new - qj)))
                    if d_new < min(d_safe, float(np.hypot(*(a.pose[:2] - qj)))):
                        blocked_by[i] = j
                        avoiding = True
                        u = np.zeros(3)
                        p_new = a.pose[:2].copy()
                        break
                nxt[i] = p_new
                if avoiding and a.phase == FOLLOW:
                    outs[i]["on"] = False
                a.apply(u, outs[i], avoiding, dt)
            for i, blocker in enumerate(blocked_by):
                if (blocker is not None and rank[blocker] > rank[i]
                        and agents[blocker].detour_from is None):
                    agents[blocker].detour_from = i
                    agents[blocker].detour_steps = int(round(1.0 / dt))
            for i in range(n):
                for j in range(i + 1, n):
                    min_sep = min(min_sep, float(np.hypot(*(agents[i].pose[:2]
                                                            - agents[j].pose[:2]))))
            t += dt
    wall = time.perf_counter() - wall0
    traces = tuple(a.trace() for a in agents)
    completed = all(a.phase == DONE for a in agents)
    samples, weights = _crack_samples(plan)
    ferr = _filling_error(samples, traces)
    result = SimulationResult(plan=plan, robots=traces, dt=float(dt), horizon=int(horizon),
                              safety_distance=d_safe, min_separation=min_sep,
                              failures=tuple(failures), completed=completed,
                              crack_samples=samples, crack_weights=weights, filling_error=ferr,
                              wall_time=wall, settings=settings,
                              initial_separation=initial_sep)
    if failures:
        warnings.warn(f"{len(failures)} MPC solve(s) failed in the simulation "
                      f"(first at t = {failures[0].time:.2f} s, robot {failures[0].robot}, "
                      f"{failures[0].controller}: {failures[0].status})",
                      SimulationWarning, stacklevel=2)
    if not completed:
        late = [i for i, a in enumerate(agents) if a.phase != DONE]
        warnings.warn(f"robot(s) {late} did not finish within max_time = {t_max:.1f} s",
                      SimulationWarning, stacklevel=2)
    return result


def _detour_twist(a: _Agent, other: _Agent, other_vel: np.ndarray, model: OmniRobotModel,
                  speed: float, bounds: tuple[float, float, float, float]) -> np.ndarray:
    """Step sideways out of the way of a higher-priority robot, inside ``bounds`` if possible."""
    away = a.pose[:2] - other.pose[:2]
    away = away / max(float(np.hypot(*away)), 1e-9)
    v = np.asarray(other_vel, dtype=float)
    if float(np.hypot(*v)) > 1e-6:
        n = np.array([-v[1], v[0]]) / float(np.hypot(*v))
        if float(n @ away) < 0:
            n = -n
        direction = 0.8 * n + 0.6 * away
    else:
        direction = away
    direction = direction / max(float(np.hypot(*direction)), 1e-9)
    # Never step out of the workspace's bounding box: drop the outward component.
    # In a corner nothing is left after clipping: then leaving the box beats a deadlock.
    x0, y0, x1, y1 = bounds
    p = a.pose[:2]
    clipped = direction.copy()
    if (p[0] <= x0 and clipped[0] < 0) or (p[0] >= x1 and clipped[0] > 0):
        clipped[0] = 0.0
    if (p[1] <= y0 and clipped[1] < 0) or (p[1] >= y1 and clipped[1] > 0):
        clipped[1] = 0.0
    if float(np.hypot(*clipped)) >= 0.3:
        direction = clipped / float(np.hypot(*clipped))
    return model.saturate(a.pose, np.array([*(speed * direction), 0.0]))


def _crack_samples(plan: Plan, spacing: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` along the crack intervals of all service segments."""
    pts: list[np.ndarray] = []
    wts: list[np.ndarray] = []
    for path in plan.robots:
        for seg in path.segments:
            if seg.mode is not Mode.SERVICE or seg.crack is None or len(seg.crack) < 2:
                continue
            try:
                poly = Polyline.from_points(seg.crack)
            except ValueError:
                continue
            m = max(1, int(math.ceil(poly.length / spacing)))
            s = (np.arange(m) + 0.5) * (poly.length / m)
            pts.append(poly.point(s))
            wts.append(np.full(m, poly.length / m))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0)
    return np.vstack(pts), np.concatenate(wts)


def _filling_error(samples: np.ndarray, traces: tuple[RobotTrace, ...]) -> np.ndarray:
    """Distance of each crack sample to the open nozzle's path (inf if it never opened)."""
    import shapely
    from shapely import STRtree

    if len(samples) == 0:
        return np.zeros(0)
    pieces = []
    for tr in traces:
        for run in tr.nozzle_runs():
            line = shapely.simplify(shapely.linestrings(run), 2e-4)
            c = shapely.get_coordinates(line)
            if len(c) < 2:
                c = np.vstack([run[0], run[-1]])
            pieces.append(shapely.linestrings(np.stack([c[:-1], c[1:]], axis=1)))
    if not pieces:
        return np.full(len(samples), np.inf)
    geoms = np.concatenate(pieces)
    tree = STRtree(geoms)
    points = shapely.points(samples)
    idx, dist = tree.query_nearest(points, return_distance=True, all_matches=False)
    out = np.full(len(samples), np.inf)
    out[idx[0]] = dist
    return out


# --------------------------------------------------------------------------
# Hand-made plans (tests, benchmark, demos)
# --------------------------------------------------------------------------

def _wiggle(a: Any, b: Any, amp: float, n: int = 80) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    nrm = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    return a + t * d + amp * np.sin(np.pi * t) * nrm


def _seg(mode: Mode, pts: Any, crack: Any = None, edge: int | None = None) -> Segment:
    return Segment(mode, np.asarray(pts, dtype=float), crack, edge)


def _service_run(crack: np.ndarray, n_edges: int, first_edge: int = 0) -> list[Segment]:
    idx = np.linspace(0, len(crack) - 1, n_edges + 1).round().astype(int)
    return [Segment(Mode.SERVICE, crack[[idx[e], idx[e + 1]]], crack=crack[idx[e]:idx[e + 1] + 1],
                    edge=first_edge + e) for e in range(n_edges)]


def example_plan(kind: str = "team") -> Plan:
    """Small hand-made plans with known geometry.

    Parameters
    ----------
    kind : {"straight", "arc", "branch", "crossing", "team"}
        ``straight``: one 1 m crack 3 cm off its straight edge; ``arc``: a
        half circle of curvature ``kappa_max`` (8 1/m) on four 45-degree
        edges; ``branch``: a Y junction (two components, the first of two
        edges); ``crossing``: two robots exploring across each other's
        lane; ``team``: three robots, one of each crack, on a 3 m x 2 m
        site, with transits that cross.

    Returns
    -------
    Plan

    Examples
    --------
    >>> [len(p.segments) for p in example_plan("team").robots]
    [3, 6, 6]
    """
    from doublecover.scenario import CrackNetwork, Scenario, TeamParams

    def plan(w: float, h: float, cracks: list[np.ndarray], paths: list[list[Segment]]) -> Plan:
        sc = Scenario(Scenario.rectangle(w, h), CrackNetwork(tuple(cracks)),
                      team=TeamParams(n_robots=len(paths)), name=f"example-{kind}")
        return Plan("hand", sc, tuple(RobotPath(tuple(p)) for p in paths))

    from doublecover.trajectory import RobotPath

    def straight(o: np.ndarray) -> tuple[list[np.ndarray], list[Segment]]:
        x = np.linspace(0.0, 1.0, 101)
        crack = o + np.column_stack([x, 0.03 * np.sin(2 * np.pi * x)])
        segs = [_seg(Mode.TRANSIT, [o + (-0.3, -0.3), o]),
                _seg(Mode.SERVICE, [o, o + (1.0, 0.0)], crack=crack, edge=0),
                _seg(Mode.TRANSIT, [o + (1.0, 0.0), o + (1.3, 0.3)])]
        return [crack], segs

    def arc(o: np.ndarray, radius: float = 0.125) -> tuple[list[np.ndarray], list[Segment]]:
        ang = np.linspace(np.pi, 0.0, 201)
        crack = o + radius * np.column_stack([np.cos(ang), np.sin(ang)])
        segs = [_seg(Mode.TRANSIT, [o + (-0.7, -0.3), crack[0]]), *_service_run(crack, 4),
                _seg(Mode.TRANSIT, [crack[-1], o + (0.6, -0.3)])]
        return [crack], segs

    def branch(o: np.ndarray) -> tuple[list[np.ndarray], list[Segment]]:
        main = _wiggle(o, o + (0.5, 0.0), 0.02)
        b1 = _wiggle(o + (0.5, 0.0), o + (0.9, 0.3), -0.025)
        b2 = _wiggle(o + (0.5, 0.0), o + (0.9, -0.3), 0.03)
        segs = [_seg(Mode.TRANSIT, [o + (-0.3, -0.3), o]),
                _seg(Mode.SERVICE, [o, o + (0.5, 0.0)], crack=main, edge=0),
                _seg(Mode.SERVICE, [o + (0.5, 0.0), o + (0.9, 0.3)], crack=b1, edge=1),
                _seg(Mode.TRANSIT, [o + (0.9, 0.3), o + (1.2, 0.0), o + (0.9, -0.3)]),
                _seg(Mode.SERVICE, [o + (0.9, -0.3), o + (0.5, 0.0)], crack=b2[::-1], edge=2),
                _seg(Mode.TRANSIT, [o + (0.5, 0.0), o + (0.0, -0.3)])]
        return [main, b1, b2], segs

    if kind == "straight":
        c, s = straight(np.array([0.5, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "arc":
        c, s = arc(np.array([1.0, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "branch":
        c, s = branch(np.array([0.5, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "crossing":
        crack = np.array([[0.2, 0.2], [0.4, 0.2]])
        return plan(2.0, 2.0, [crack], [[_seg(Mode.EXPLORE, [(0.2, 1.0), (1.8, 1.0)])],
                                        [_seg(Mode.EXPLORE, [(1.0, 0.2), (1.0, 1.8)])]])
    if kind == "team":
        c0, s0 = straight(np.array([0.6, 1.6]))
        c1, s1 = branch(np.array([1.6, 0.8]))
        c2, s2 = arc(np.array([0.9, 0.6]))
        return plan(3.0, 2.0, c0 + c1 + c2, [s0, s1, s2])
    raise ValueError(f"unknown example plan {kind!r} "
                     "(straight, arc, branch, crossing, team)")


# --------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------

def write_simulation_outputs(result: SimulationResult, out_dir: Path, *,
                             animation: bool = True) -> list[Path]:
    """Write ``sim_metrics.json``, ``simulation.png`` and (optionally) ``simulation.gif``.

    The directory is created if needed; files are written as given (the
    caller decides about overwriting).
    """
    from doublecover.plotting.simulation import animate_simulation, save_simulation_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    mpath = out / "sim_metrics.json"
    mpath.write_text(json.dumps(result.metrics(), indent=1, sort_keys=True) + "\n",
                     encoding="utf-8")
    written.append(mpath)
    png = out / "simulation.png"
    save_simulation_figure(result, png)
    written.append(png)
    if animation:
        gif = out / "simulation.gif"
        animate_simulation(result, gif)
        written.append(gif)
    return written


def run_simulate(plan_path: str | Path, out_dir: str | Path, *, dt: float = 0.01,
                 horizon: int = 20, animation: bool = True,
                 safety_distance: float | None = None,
                 max_time: float | None = None) -> dict[str, Any]:
    """Load ``plan.json``, simulate it, write the outputs; returns the metrics."""
    plan = Plan.from_file(plan_path)
    result = simulate_plan(plan, dt=dt, horizon=horizon, safety_distance=safety_distance,
                           max_time=max_time)
    write_simulation_outputs(result, Path(out_dir), animation=animation)
    return result.metrics()
