"""Priority-based collision avoidance of a robot team, one step at a time.

A robot that is still working and has the lower index has right of way
(finished robots rank last).  Robots are moved one by one in priority order,
and a move is accepted only if the new position keeps the safety distance
from every other robot's already decided (or current) position, so the
distance can never fall below it.  A lower-priority robot also *yields*
(waits) when its next position comes within the safety distance of a
higher-priority robot's positions predicted over the next
``yield_lookahead`` seconds (along that robot's own reference path, or in a
straight line, :attr:`AvoidanceSettings.prediction`), and *detours* (steps sideways, nozzle off; a
broken filling pass is re-aligned and resumed where it stopped) when it
blocks a higher-priority robot.  Time spent yielding or detouring is
avoidance time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from doublecover.control.model import OmniRobotModel
from doublecover.control.result import DONE, FOLLOW
from doublecover.errors import InvalidScenarioError

#: The yield predictions of :class:`AvoidanceSettings`: along the reference path, straight line.
PREDICTIONS = ("path", "straight")


@dataclass(frozen=True)
class AvoidanceSettings:
    """Tuning of the priority-based avoidance.

    Attributes
    ----------
    safety_distance : float or None
        Smallest allowed centre distance between robots [m]; None means
        :func:`default_safety_distance` of the robot model.
    footprint_margin : float
        Clearance added to two footprints in the default safety distance [m].
    prediction : {"path", "straight"}
        How a higher-priority robot's motion is predicted for yielding:
        ``"path"`` along its own remaining reference path at nominal speed,
        standing still where its schedule waits (every robot's plan is known
        to the team), falling back to ``"straight"`` for a robot that is
        detouring or off its path; ``"straight"`` extrapolates its proposed
        velocity in a straight line.
    path_tolerance : float
        A robot farther than this from its reference path is off it: its
        motion is predicted in a straight line [m].
    yield_lookahead : float
        How far ahead a higher-priority robot's motion is predicted for
        yielding [s].
    yield_samples : int
        Points of that prediction (including the present).
    yield_margin : float
        A robot yields when its next position comes closer than the safety
        distance plus this margin to the prediction [m].
    detour_time : float
        How long a blocking robot steps aside [s].
    detour_sideways, detour_away : float
        Weights of the detour direction: perpendicular to the other robot's
        motion, and straight away from it.
    detour_min_share : float
        If clipping the detour at the workspace's bounding box leaves less
        than this share of it, the robot leaves the box instead (a corner:
        leaving beats a deadlock).

    Examples
    --------
    >>> AvoidanceSettings(safety_distance=0.6).yield_times()[[0, -1]]
    array([0., 4.])
    """

    safety_distance: float | None = None
    footprint_margin: float = 0.02
    prediction: str = "path"
    path_tolerance: float = 0.05
    yield_lookahead: float = 4.0
    yield_samples: int = 21
    yield_margin: float = 0.02
    detour_time: float = 1.0
    detour_sideways: float = 0.8
    detour_away: float = 0.6
    detour_min_share: float = 0.3

    def __post_init__(self) -> None:
        if self.safety_distance is not None and not (
                math.isfinite(self.safety_distance) and self.safety_distance > 0):
            raise InvalidScenarioError(
                f"safety distance must be a positive number of metres, got {self.safety_distance}")
        if self.prediction not in PREDICTIONS:
            raise InvalidScenarioError(
                f"AvoidanceSettings.prediction must be one of {', '.join(PREDICTIONS)}, "
                f"got {self.prediction!r}")
        for name in ("footprint_margin", "path_tolerance", "yield_lookahead", "yield_margin",
                     "detour_time", "detour_sideways", "detour_away", "detour_min_share"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InvalidScenarioError(
                    f"AvoidanceSettings.{name} must be a non-negative number, got {value}")
        if isinstance(self.yield_samples, bool) or not (
                isinstance(self.yield_samples, int) and self.yield_samples >= 2):
            raise InvalidScenarioError("AvoidanceSettings.yield_samples must be an integer >= 2, "
                                       f"got {self.yield_samples!r}")

    def yield_times(self) -> np.ndarray:
        """Prediction times of the yield check, (yield_samples,) [s]."""
        return np.linspace(0.0, self.yield_lookahead, self.yield_samples)

    def resolved_safety_distance(self, model: OmniRobotModel) -> float:
        """``safety_distance``, or the default one of ``model`` [m]."""
        if self.safety_distance is None:
            return default_safety_distance(model, self.footprint_margin)
        return float(self.safety_distance)


def default_safety_distance(model: OmniRobotModel, margin: float = 0.02) -> float:
    """Twice the footprint radius (the wheel rims, ``sqrt(L^2 + r_w^2)``) plus ``margin`` [m]."""
    return 2.0 * math.hypot(model.wheel_base, model.wheel_radius) + margin


def min_separation(positions: Sequence[np.ndarray]) -> float:
    """Smallest centre distance between two of ``positions`` [m]; inf for fewer than two."""
    n = len(positions)
    return min((float(np.hypot(*(positions[i][:2] - positions[j][:2])))
                for i in range(n) for j in range(i + 1, n)), default=math.inf)


@dataclass(frozen=True)
class Move:
    """The avoidance's decision for one robot and step.

    Attributes
    ----------
    u : (3,) float array [m/s, m/s, rad/s]
        Twist to apply.
    avoiding : bool
        The robot yields, detours or is held back (nozzle closed).
    """

    u: np.ndarray
    avoiding: bool


class PriorityAvoidance:
    """The team's avoidance; it keeps who is detouring for whom, and for how long.

    Parameters
    ----------
    n_robots : int
    model : OmniRobotModel
    settings : AvoidanceSettings
    dt : float
        Step [s].
    detour_speed : float
        Speed of a detour [m/s] (the exploration speed ``v_e``).
    bounds : (xmin, ymin, xmax, ymax)
        The workspace's bounding box [m]; detours stay inside it if they can.
    """

    def __init__(self, n_robots: int, model: OmniRobotModel, settings: AvoidanceSettings, *,
                 dt: float, detour_speed: float,
                 bounds: tuple[float, float, float, float]) -> None:
        self.model = model
        self.settings = settings
        self.dt = dt
        self.detour_speed = detour_speed
        self.bounds = bounds
        self.safety_distance = settings.resolved_safety_distance(model)
        self.yield_times = settings.yield_times()
        self.detour_from: list[int | None] = [None] * n_robots
        self.detour_steps = [0] * n_robots

    def detouring(self, i: int) -> bool:
        """Robot ``i`` is stepping aside for another one."""
        return self.detour_from[i] is not None

    def resolve(self, poses: Sequence[np.ndarray], twists: Sequence[np.ndarray],
                phases: Sequence[int],
                predicted: Sequence[np.ndarray | None] | None = None) -> list[Move]:
        """Decide every robot's twist for this step, in priority order.

        Parameters
        ----------
        poses : sequence of (3,) float arrays [m, m, rad]
            Poses at the step start.
        twists : sequence of (3,) float arrays
            The controllers' proposals.
        phases : sequence of int
            Phase codes (finished robots rank last; following robots stop
            rather than turn while yielding).
        predicted : sequence of (yield_samples, 2) float arrays or None, optional
            Each robot's positions ``yield_times`` after the end of this step
            along its reference path, for the yield decision only (it is
            anchored at the robot's decided position).  A robot without one
            (None), or detouring, is predicted in a straight line along its
            proposed velocity, as are all robots without ``predicted``.

        Returns
        -------
        list of Move, indexed like ``poses``
        """
        n = len(poses)
        order = sorted(range(n), key=lambda i: (phases[i] == DONE, i))
        rank = {i: r for r, i in enumerate(order)}
        # Every robot's position: decided for those already moved, current for the others.
        nxt = [np.asarray(p[:2], dtype=float).copy() for p in poses]
        vel = [np.asarray(u)[:2] for u in twists]
        blocked_by: list[int | None] = [None] * n
        moves: list[Move | None] = [None] * n
        for i in order:
            pose = poses[i]
            u, avoiding = self._detour_or_yield(i, pose, twists[i], phases, order[:rank[i]],
                                                nxt, vel, predicted)
            p_new = pose[:2] + self.dt * u[:2]
            for j in range(n):
                if j == i:
                    continue
                qj = nxt[j]
                d_new = float(np.hypot(*(p_new - qj)))
                if d_new < min(self.safety_distance, float(np.hypot(*(pose[:2] - qj)))):
                    blocked_by[i] = j
                    avoiding = True
                    u = np.zeros(3)
                    p_new = pose[:2].copy()
                    break
            nxt[i] = p_new
            moves[i] = Move(u, avoiding)
        self._start_detours(blocked_by, rank)
        return [m for m in moves if m is not None]

    def _prediction(self, j: int, nxt: list[np.ndarray], vel: list[np.ndarray],
                    predicted: Sequence[np.ndarray | None] | None) -> np.ndarray:
        """Robot ``j``'s predicted positions at ``yield_times`` from its decided one, (M, 2)."""
        path = None if predicted is None or self.detouring(j) else predicted[j]
        if path is None:
            return nxt[j] + np.outer(self.yield_times, vel[j])
        return nxt[j] + (path - path[0])

    def _detour_or_yield(self, i: int, pose: np.ndarray, u: np.ndarray, phases: Sequence[int],
                         ahead: list[int], nxt: list[np.ndarray], vel: list[np.ndarray],
                         predicted: Sequence[np.ndarray | None] | None
                         ) -> tuple[np.ndarray, bool]:
        """Robot ``i``'s twist after detouring or yielding to the robots ``ahead`` of it."""
        src = self.detour_from[i]
        if src is not None:
            u = self._detour_twist(pose, nxt[src], vel[src])
            self.detour_steps[i] -= 1
            if self.detour_steps[i] <= 0:
                self.detour_from[i] = None
            return u, True
        p_new = pose[:2] + self.dt * u[:2]
        limit = self.safety_distance + self.settings.yield_margin
        for j in ahead:
            if phases[j] == DONE:
                continue
            pred = self._prediction(j, nxt, vel, predicted)
            dmin_new = float(np.min(np.linalg.norm(pred - p_new, axis=1)))
            dmin_old = float(np.min(np.linalg.norm(pred - pose[:2], axis=1)))
            if dmin_new < limit and dmin_new < dmin_old:
                u = np.array([0.0, 0.0, u[2]]) if phases[i] != FOLLOW else np.zeros(3)
                return self.model.saturate(pose, u), True
        return u, False

    def _start_detours(self, blocked_by: list[int | None], rank: dict[int, int]) -> None:
        """A lower-priority robot that blocked a higher-priority one steps aside."""
        for i, blocker in enumerate(blocked_by):
            if (blocker is not None and rank[blocker] > rank[i]
                    and self.detour_from[blocker] is None):
                self.detour_from[blocker] = i
                self.detour_steps[blocker] = int(round(self.settings.detour_time / self.dt))

    def _detour_twist(self, pose: np.ndarray, other: np.ndarray,
                      other_vel: np.ndarray) -> np.ndarray:
        """Step sideways out of the way of a robot at ``other``, inside the bounds if possible."""
        s = self.settings
        away = pose[:2] - other[:2]
        away = away / max(float(np.hypot(*away)), 1e-9)
        v = np.asarray(other_vel, dtype=float)
        if float(np.hypot(*v)) > 1e-6:
            n = np.array([-v[1], v[0]]) / float(np.hypot(*v))
            if float(n @ away) < 0:
                n = -n
            direction = s.detour_sideways * n + s.detour_away * away
        else:
            direction = away
        direction = direction / max(float(np.hypot(*direction)), 1e-9)
        # Never step out of the workspace's bounding box: drop the outward component.
        # In a corner nothing is left after clipping: then leaving the box beats a deadlock.
        x0, y0, x1, y1 = self.bounds
        p = pose[:2]
        clipped = direction.copy()
        if (p[0] <= x0 and clipped[0] < 0) or (p[0] >= x1 and clipped[0] > 0):
            clipped[0] = 0.0
        if (p[1] <= y0 and clipped[1] < 0) or (p[1] >= y1 and clipped[1] > 0):
            clipped[1] = 0.0
        if float(np.hypot(*clipped)) >= s.detour_min_share:
            direction = clipped / float(np.hypot(*clipped))
        return self.model.saturate(pose, np.array([*(self.detour_speed * direction), 0.0]))
