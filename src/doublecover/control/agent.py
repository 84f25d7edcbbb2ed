"""One simulated robot: its task list, its controllers and its control state.

Per robot, the plan's segments become tasks (paper Algorithm 3):

* **explore / transit** segments are driven by a saturated look-ahead
  :class:`PathTracker` at ``v_e`` (no crack MPC needed there); it already
  turns the body toward the entry heading of the next filling component;
* each **CLUSTEREDGES** component is entered with ALIGNMPC (nozzle off) and
  then serviced with FOLLOWMPC (nozzle on), the nozzle reference advancing
  along the crack at ``v_s``; an edge is complete at ``s >= 1 - delta``;
* a **wait** segment holds the robot where it is until the wait's nominal
  end time (a robot that is late already goes straight on).

:meth:`Agent.progress` maps the control state back to the plan's nominal
time, for the simulator's progress gates (:mod:`doublecover.schedule.gates`);
:meth:`Agent.predicted_positions` uses it to tell the team where the robot
will be along its own reference path (the avoidance's yield prediction).

:meth:`Agent.propose` computes the controller's twist for the next step
without moving the robot; the simulator's avoidance may change it, then
:meth:`Agent.apply` moves the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from doublecover.control.cluster import EdgeCluster, Polyline, cluster_edges, entry_pose
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import AlignMPC, FollowMPC, MPCSettings, MPCStepResult, band_line
from doublecover.control.prediction import ReferenceTimeline
from doublecover.control.result import ALIGN, DONE, FOLLOW, TRACK, WAIT, SolveFailure
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment


def _check_positive(owner: str, values: dict[str, float]) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise InvalidScenarioError(f"{owner}.{name} must be a positive number, got {value}")


@dataclass(frozen=True)
class TrackerSettings:
    """Tuning of the explore/transit :class:`PathTracker`.

    Attributes
    ----------
    lookahead : float
        Distance of the carrot point ahead of the projection [m].
    stop_tolerance : float
        The path is done when the body is this close to its end [m].
    stop_gain : float
        Proportional gain toward the end point on the last stretch [1/s].
    heading_gain : float
        Proportional yaw gain toward the upcoming entry heading [1/s].
    max_turn_rate : float
        Yaw-rate cap of that turn [rad/s].
    window_back, window_ahead : float
        Arc-length window of the local projection around the last one [m].
    """

    lookahead: float = 0.04
    stop_tolerance: float = 0.003
    stop_gain: float = 4.0
    heading_gain: float = 2.0
    max_turn_rate: float = 1.0
    window_back: float = 0.02
    window_ahead: float = 0.25

    def __post_init__(self) -> None:
        _check_positive("TrackerSettings", {
            "lookahead": self.lookahead, "stop_tolerance": self.stop_tolerance,
            "stop_gain": self.stop_gain, "heading_gain": self.heading_gain,
            "max_turn_rate": self.max_turn_rate, "window_back": self.window_back,
            "window_ahead": self.window_ahead})


@dataclass(frozen=True)
class AgentSettings:
    """Task sequencing of one robot: when alignment is done, when to give up.

    Attributes
    ----------
    tracker : TrackerSettings
    align_nozzle_tolerance : float
        ALIGNMPC is done when the nozzle is this close to the entry point [m] ...
    align_body_share : float
        ... and the body within this share of the band half width ``epsilon``
        of the entry pose.
    align_timeout : float
        A component whose alignment takes longer is skipped (and noted) [s].
    crack_window_back, crack_window_ahead : float
        Window of the nozzle's projection on the crack around the last one [m].
    body_window_back, body_window_ahead : float
        Window of the body's projection on the skeleton [m].
    follow_failure_limit : int
        After this many failed FOLLOWMPC solves in a row the robot re-aligns.
    """

    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    align_nozzle_tolerance: float = 0.002
    align_body_share: float = 0.5
    align_timeout: float = 60.0
    crack_window_back: float = 0.01
    crack_window_ahead: float = 0.03
    body_window_back: float = 0.02
    body_window_ahead: float = 0.05
    follow_failure_limit: int = 100

    def __post_init__(self) -> None:
        _check_positive("AgentSettings", {
            "align_nozzle_tolerance": self.align_nozzle_tolerance,
            "align_body_share": self.align_body_share, "align_timeout": self.align_timeout,
            "crack_window_back": self.crack_window_back,
            "crack_window_ahead": self.crack_window_ahead,
            "body_window_back": self.body_window_back,
            "body_window_ahead": self.body_window_ahead})
        if (isinstance(self.follow_failure_limit, bool)
                or not isinstance(self.follow_failure_limit, int)
                or self.follow_failure_limit < 1):
            raise InvalidScenarioError("AgentSettings.follow_failure_limit must be a positive "
                                       f"integer, got {self.follow_failure_limit!r}")


@dataclass
class Proposal:
    """A controller's output for one step, before avoidance.

    Attributes
    ----------
    u : (3,) float array [m/s, m/s, rad/s]
        Proposed world-frame twist.
    nozzle_on : bool
        FOLLOWMPC step: the nozzle would be open.
    tracking_error : float
        Nozzle distance from the crack [m]; NaN unless following.
    line : (3,) float array or None
        Band line of the current skeleton piece (following only).
    solve_time : float
        MPC step time [s]; NaN for tracker steps.
    failure : SolveFailure or None
        The MPC solve of this step failed.
    """

    u: np.ndarray = field(default_factory=lambda: np.zeros(3))
    nozzle_on: bool = False
    tracking_error: float = math.nan
    line: np.ndarray | None = None
    solve_time: float = math.nan
    failure: SolveFailure | None = None


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PathTracker:
    """Saturated look-ahead tracker for explore/transit polylines at a fixed speed."""

    def __init__(self, poly: Polyline, speed: float, model: OmniRobotModel,
                 settings: TrackerSettings) -> None:
        self.poly = poly
        self.speed = speed
        self.model = model
        self.settings = settings
        self.sigma = 0.0

    def step(self, pose: np.ndarray, theta_ref: float | None) -> tuple[np.ndarray, bool]:
        """The twist toward the carrot point, and whether the path is done."""
        s = self.settings
        p = pose[:2]
        sig, _ = self.poly.project(p, self.sigma - s.window_back, self.sigma + s.window_ahead)
        self.sigma = max(self.sigma, sig)
        end = self.poly.xy[-1]
        to_end = end - p
        dist_end = float(np.hypot(*to_end))
        if self.poly.length - self.sigma <= s.lookahead:
            if dist_end <= s.stop_tolerance:
                return np.zeros(3), True
            v = min(self.speed, s.stop_gain * dist_end) * to_end / dist_end
        else:
            tgt = self.poly.point(self.sigma + s.lookahead)
            d = tgt - p
            v = self.speed * d / max(float(np.hypot(*d)), 1e-12)
        w = 0.0
        if theta_ref is not None:
            w = float(np.clip(s.heading_gain * _wrap(theta_ref - pose[2]),
                              -s.max_turn_rate, s.max_turn_rate))
        return self.model.saturate(pose, np.array([v[0], v[1], w])), False


@dataclass(frozen=True)
class _Task:
    """A tracked polyline, a filling component, or a wait (``until`` set).

    ``t0`` is the nominal time the task starts [s]; a wait ends at ``until``.
    """

    poly: Polyline | None = None
    speed: float = 0.0
    cluster: EdgeCluster | None = None
    t0: float = 0.0
    until: float | None = None


class Agent:
    """One robot: task list, controllers and control state (no recording).

    Parameters
    ----------
    index : int
        Robot number (priority: lower goes first).
    segments : tuple of Segment
        The robot's path in the plan.
    robot : RobotParams
    model : OmniRobotModel
    settings : MPCSettings
    agent_settings : AgentSettings
    start_theta : float
        Initial yaw [rad].
    """

    def __init__(self, index: int, segments: tuple[Segment, ...], robot: RobotParams,
                 model: OmniRobotModel, settings: MPCSettings, agent_settings: AgentSettings,
                 start_theta: float) -> None:
        self.index = index
        self.model = model
        self.settings = settings
        self.agent_settings = agent_settings
        self.v_s = robot.v_s
        clusters = cluster_edges(RobotPath(segments))
        self.n_components = len(clusters)
        self.tasks = _tasks(segments, clusters, robot)
        self.timeline = ReferenceTimeline.from_segments(segments, robot)
        start = segments[0].xy[0] if segments else np.zeros(2)
        self.pose = np.array([start[0], start[1], start_theta], dtype=float)
        self.align = AlignMPC(model, settings) if clusters else None
        self.follow = FollowMPC(model, settings) if clusters else None
        self.lines_cache: dict[int, np.ndarray] = {}
        # Task state.
        self.task_i = -1
        self.phase = DONE
        self.phase_time = 0.0
        self.finish_time = math.nan
        self.notes: list[str] = []
        self.tracker: PathTracker | None = None
        # Filling state: the component, the nozzle's and the body's arc length on it.
        self.cluster: EdgeCluster | None = None
        self.sigma = 0.0
        self.sigma_body = 0.0
        self.entry = np.zeros(3)
        self.entry_nozzle = np.zeros(2)
        self.fail_streak = 0
        self.follow_prev: MPCStepResult | None = None
        self.nominal = 0.0
        self.avoided = False  # the avoidance held or moved it aside in the last step
        self._next_task(0.0)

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
        if task.until is not None:
            self.phase = WAIT
        elif task.cluster is None:
            assert task.poly is not None
            self.tracker = PathTracker(task.poly, task.speed, self.model,
                                       self.agent_settings.tracker)
            self.phase = TRACK
        else:
            self.sigma_body = 0.0
            self._start_align(task.cluster, 0.0)

    def progress(self) -> float:
        """Where the robot is along its plan, as the plan's nominal time [s]; inf when done.

        Never decreases.  A waiting robot stays at the wait's start (it is
        still standing there), an aligning one at the point it resumes from.
        """
        if self.phase == DONE:
            return math.inf
        task = self.tasks[self.task_i]
        tau = task.t0
        if self.phase == TRACK and self.tracker is not None:
            tau += self.tracker.sigma / self.tracker.speed
        elif self.phase in (ALIGN, FOLLOW) and self.cluster is not None:
            tau += min(max(self.sigma_body, 0.0), self.cluster.body.length) / self.v_s
        self.nominal = max(self.nominal, tau)
        return self.nominal

    def predicted_positions(self, t: float, times: np.ndarray, *,
                            off_path: float) -> np.ndarray | None:
        """Where the robot will be at time ``t + times`` along its reference path [m].

        From its progress at time ``t`` (the pose it has now), at nominal
        speed, standing still through its waits.  A following robot goes on
        along its component's skeleton and beyond its end, by up to the
        nozzle offset ``D`` (the body leads the trailing nozzle to the end of
        the crack), and stands there (it re-aligns before it goes anywhere).

        Parameters
        ----------
        t : float
            Time of the current pose [s].
        times : (M,) float array
            Prediction times after ``t`` [s].
        off_path : float
            Largest distance from the reference path at which the robot
            counts as on it [m].

        Returns
        -------
        (M, 2) float array, or None
            None when the robot is done or off its path (farther than
            ``off_path`` from its reference position): then only its
            velocity tells where it goes.
        """
        if self.phase == DONE or self.timeline is None:
            return None
        if self.phase == FOLLOW and self.cluster is not None:
            body = self.cluster.body
            if float(np.hypot(*(self.pose[:2] - body.point(self.sigma_body)))) > off_path:
                return None
            ahead = self.sigma_body + self.v_s * np.asarray(times, dtype=float)
            return body.point(np.minimum(ahead, max(body.length + self.model.D,
                                                    self.sigma_body)))
        tau = self.progress()
        if float(np.hypot(*(self.pose[:2] - self.timeline.position(tau)))) > off_path:
            return None
        return self.timeline.predict(tau, t, times)

    def _start_align(self, cluster: EdgeCluster, sigma: float) -> None:
        self.cluster = cluster
        self.sigma = sigma
        self.entry = entry_pose(cluster, sigma, self.model.D, self.model.phi, self.pose[2])
        self.entry_nozzle = cluster.crack.point(sigma)
        self.phase = ALIGN
        self.phase_time = 0.0
        assert self.align is not None
        self.align.reset()

    def _start_follow(self) -> None:
        assert self.cluster is not None and self.follow is not None
        self.phase = FOLLOW
        self.phase_time = 0.0
        self.sigma_body, _ = self.cluster.body.project(self.pose[:2], extend=True)
        self.fail_streak = 0
        self.follow_prev = None
        self.follow.reset()

    def upcoming_heading(self) -> float | None:
        """Entry heading of the next filling component, for the tracker."""
        for task in self.tasks[self.task_i + 1:self.task_i + 2]:
            if task.cluster is not None:
                return float(entry_pose(task.cluster, 0.0, self.model.D, self.model.phi,
                                        self.pose[2])[2])
        return None

    def abort_follow(self) -> None:
        """A detour breaks the filling pass: resume it later where it stopped."""
        if self.phase == FOLLOW:
            assert self.cluster is not None
            self._start_align(self.cluster, self.sigma)

    # -- one control step -----------------------------------------------------
    def propose(self, t: float) -> Proposal:
        """Controller output for this step at time ``t`` [s]; does not move the robot."""
        out = Proposal()
        if self.phase == WAIT:
            until = self.tasks[self.task_i].until
            if until is not None and t >= until - 1e-9:
                self._next_task(t)
                return self.propose(t) if self.phase != DONE else out
            return out
        if self.phase == TRACK:
            assert self.tracker is not None
            u, done = self.tracker.step(self.pose, self.upcoming_heading())
            if done:
                self._next_task(t)
                return self.propose(t) if self.phase != DONE else out
            out.u = u
            return out
        if self.phase == ALIGN:
            return self._align_step(t, out)
        if self.phase == FOLLOW:
            return self._follow_step(t, out)
        return out

    def _align_step(self, t: float, out: Proposal) -> Proposal:
        s = self.agent_settings
        noz = self.model.nozzle(self.pose)
        if (np.hypot(*(noz - self.entry_nozzle)) <= s.align_nozzle_tolerance
                and np.hypot(*(self.pose[:2] - self.entry[:2]))
                <= s.align_body_share * self.settings.epsilon):
            self._start_follow()
            return self.propose(t)
        if self.phase_time > s.align_timeout:
            self.notes.append(f"t={t:.2f}s: alignment did not converge in "
                              f"{s.align_timeout:g} s; component skipped")
            self._next_task(t)
            return self.propose(t) if self.phase != DONE else out
        assert self.align is not None
        res = self.align.step(self.pose, self.entry_nozzle, float(self.entry[2]))
        self._book(res, "ALIGNMPC", t, out)
        return out

    def _follow_step(self, t: float, out: Proposal) -> Proposal:
        s = self.agent_settings
        c = self.cluster
        assert c is not None and self.follow is not None
        noz = self.model.nozzle(self.pose)
        sig, err = c.crack.project(noz, self.sigma - s.crack_window_back,
                                   self.sigma + s.crack_window_ahead)
        self.sigma = max(self.sigma, sig)
        if c.progress(self.sigma, c.n_edges - 1) >= 1.0 - self.settings.delta:
            self._next_task(t)
            return self.propose(t)
        H, dt = self.settings.horizon, self.settings.dt
        ks = np.arange(1, H + 1)
        step = self.v_s * dt
        refs = c.crack.point(self.sigma + step * ks)
        tangents = c.crack.tangent(self.sigma + step * (ks - 1))
        lines = self._predicted_lines(c, step * ks)
        res = self.follow.step(self.pose, refs, lines, tangents)
        self._book(res, "FOLLOWMPC", t, out)
        self.follow_prev = res
        if res.success:
            self.fail_streak = 0
        else:
            self.fail_streak += 1
            if self.fail_streak >= s.follow_failure_limit:
                self.notes.append(f"t={t:.2f}s: FOLLOWMPC failed {s.follow_failure_limit} "
                                  "steps running; re-aligning")
                self._start_align(c, self.sigma)
        out.nozzle_on = True
        out.tracking_error = err
        out.line = lines[0]
        return out

    def _predicted_lines(self, c: EdgeCluster, nominal: np.ndarray) -> np.ndarray:
        """Band line of each predicted body position: its piece of the skeleton, (H, 3)."""
        s = self.agent_settings
        body = c.body
        sb, _ = body.project(self.pose[:2], self.sigma_body - s.body_window_back,
                             self.sigma_body + s.body_window_ahead, extend=True)
        self.sigma_body = max(self.sigma_body, sb)
        tan_b = body.tangent(self.sigma_body)
        if self.follow_prev is None:
            along = self.sigma_body + nominal
        else:
            p = self.follow_prev.predicted
            pred = np.vstack([p[2:], p[-1:]])  # the last solution, shifted by one step
            along = self.sigma_body + (pred[:, :2] - self.pose[:2]) @ tan_b
        pieces = np.clip(np.searchsorted(body.s, along, side="right") - 1, 0, len(body.s) - 2)
        return self._lines(c)[pieces]

    def _lines(self, cluster: EdgeCluster) -> np.ndarray:
        key = id(cluster)
        if key not in self.lines_cache:
            b = cluster.body.xy
            self.lines_cache[key] = np.array([band_line(b[j], b[j + 1])
                                              for j in range(len(b) - 1)])
        return self.lines_cache[key]

    def _book(self, res: MPCStepResult, name: str, t: float, out: Proposal) -> None:
        out.u = res.u
        out.solve_time = res.solve_time
        if not res.success:
            out.failure = SolveFailure(t, self.index, name, res.status)

    # -- moving -----------------------------------------------------------------
    def apply(self, u: np.ndarray, dt: float) -> None:
        """Move by the twist ``u`` for ``dt`` [s] (the discrete model)."""
        self.pose = self.model.step(self.pose, u, dt)
        self.phase_time += dt


def _tasks(segments: tuple[Segment, ...], clusters: tuple[EdgeCluster, ...],
           robot: RobotParams) -> tuple[_Task, ...]:
    """The robot's task list: a component at its first segment, waits, other segments tracked."""
    by_first = {c.segments[0]: c for c in clusters}
    in_cluster = {i for c in clusters for i in c.segments}
    t = RobotPath(segments).timestamps(robot)
    tasks = []
    for i, seg in enumerate(segments):
        if i in by_first:
            tasks.append(_Task(cluster=by_first[i], t0=float(t[i])))
        elif seg.mode is Mode.WAIT:
            if seg.wait > 0:
                tasks.append(_Task(t0=float(t[i]), until=float(t[i + 1])))
        elif i not in in_cluster and seg.length > 0:
            tasks.append(_Task(Polyline.from_points(seg.xy), seg.speed(robot), t0=float(t[i])))
    return tuple(tasks)
