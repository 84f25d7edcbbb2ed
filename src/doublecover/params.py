"""Robot and team parameters (part of stage 1, the scenario).

Frozen dataclasses validated in ``__post_init__``, with the paper's values as
defaults; :mod:`doublecover.scenario` builds scenarios from them and re-exports
them.  All units are SI: metres, seconds, radians.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from doublecover.depots import Pose, depot_rows, parse_depots
from doublecover.errors import InvalidScenarioError
from doublecover.sites import default_clearance

#: Largest team size N.  (1,000 robots plan in ~15 s on a small map.)
MAX_ROBOTS = 1000

@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one robot; defaults are the paper's robot (Sec. V).

    Attributes
    ----------
    r : float
        Sensing (exploration) footprint radius [m].
    a : float
        Filling (service) footprint radius [m], ``a < r``.
    v_e : float
        Exploration and transit speed [m/s].
    v_s : float
        Service (filling) speed [m/s].
    D : float
        Nozzle offset from the body centre [m].
    phi : float
        Nozzle mounting angle in the body frame [rad].
    wheel_radius : float
        Omni-wheel radius [m].
    wheel_base : float
        Distance from the body centre to each wheel [m].
    max_wheel_speed : float
        Per-wheel angular speed limit [rad/s].  Not given in the paper; the
        default 2 rad/s is 1.5x the wheel speed needed for ``v_e``.
    kappa_max : float
        Largest crack curvature the tool can follow [1/m].
    clearance : float or None
        Distance the robot centre keeps from obstacles [m]; None (the
        default) takes half the body size D plus 2 cm
        (:func:`doublecover.sites.default_clearance`), read through
        :attr:`centre_clearance`.  Walls of the site are not inflated.
    """

    r: float = 0.236
    a: float = 0.069
    v_e: float = 0.1
    v_s: float = 0.03
    D: float = 0.186
    phi: float = math.radians(-60.0)
    wheel_radius: float = 0.076
    wheel_base: float = 0.21
    max_wheel_speed: float = 2.0
    kappa_max: float = 8.0
    clearance: float | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "clearance" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvalidScenarioError(f"robot.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise InvalidScenarioError(f"robot.{f.name} must be finite, got {value}")
        for name in ("r", "a", "v_e", "v_s", "wheel_radius", "wheel_base", "max_wheel_speed",
                     "kappa_max"):
            if getattr(self, name) <= 0:
                raise InvalidScenarioError(
                    f"robot.{name} must be positive, got {getattr(self, name)}")
        if self.D < 0:
            raise InvalidScenarioError(f"robot.D must be non-negative, got {self.D}")
        if self.clearance is not None and self.clearance < 0:
            raise InvalidScenarioError(
                f"robot.clearance must be non-negative, got {self.clearance}")
        if self.a >= self.r:
            raise InvalidScenarioError(
                f"filling radius a = {self.a} m must be smaller than sensing radius r = {self.r} m")

    @property
    def centre_clearance(self) -> float:
        """The clearance in use [m]: :attr:`clearance`, or the default from D."""
        return default_clearance(self.D) if self.clearance is None else float(self.clearance)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobotParams:
        """Build from a mapping; omitted keys keep the defaults, unknown keys are an error."""
        return cls(**checked_keys(data, cls, "robot"))


@dataclass(frozen=True)
class TeamParams:
    """The robot team.

    Attributes
    ----------
    n_robots : int
        Number of robots N >= 1.
    alpha : float
        Weight of the slowest robot's finishing time in the objective
        ``sum L + alpha * max t_f`` [m/s].  The paper leaves it open; the
        default 0.1 m/s (= v_e) prices a second of makespan like a
        decimetre of path.
    depots : tuple of (x, y, heading) poses [m, m, rad], or None
        Where the robots leave from: one pose per robot, or one pose shared
        by the whole team.  Plans start there (a transit along a free path
        to the first work).  None: each robot starts where its work starts.
    return_to_depot : bool
        Drive back to the depot after the last work (YAML/JSON key
        ``return``); needs ``depots`` (or the scenario's ``start_poses``).

    Examples
    --------
    >>> t = TeamParams.from_dict({"n_robots": 2, "depots": [0.5, 0.5, 0.0], "return": True})
    >>> t.depot_poses().tolist(), t.to_dict()["return"]
    ([[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]], True)
    """

    n_robots: int = 3
    alpha: float = 0.1
    depots: tuple[Pose, ...] | None = None
    return_to_depot: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, (int, np.integer)):
            raise InvalidScenarioError(f"team.n_robots must be an integer, got {self.n_robots!r}")
        if self.n_robots < 1:
            raise InvalidScenarioError(
                f"the team needs at least one robot, got N = {self.n_robots}")
        if self.n_robots > MAX_ROBOTS:
            raise InvalidScenarioError(
                f"a team of N = {self.n_robots} robots exceeds the limit of {MAX_ROBOTS} robots")
        if (isinstance(self.alpha, bool) or not isinstance(self.alpha, (int, float))
                or not math.isfinite(self.alpha) or self.alpha < 0):
            raise InvalidScenarioError(
                f"team.alpha must be a finite number >= 0, got {self.alpha!r}")
        if not isinstance(self.return_to_depot, (bool, np.bool_)):
            raise InvalidScenarioError(
                f"team.return must be true or false, got {self.return_to_depot!r}")
        if self.depots is not None:
            poses = depot_rows(self.depots)
            if len(poses) not in (1, self.n_robots):
                raise InvalidScenarioError(
                    f"team.depots has {len(poses)} poses for a team of {self.n_robots} robots: "
                    "give one [x, y, heading] per robot or one shared pose")
            object.__setattr__(self, "depots", tuple(tuple(map(float, p)) for p in poses))
        object.__setattr__(self, "return_to_depot", bool(self.return_to_depot))

    def depot_poses(self) -> np.ndarray | None:
        """The depots as an (N, 3) float array [m, m, rad] (a shared one repeated), or None."""
        if self.depots is None:
            return None
        poses = np.array(self.depots, dtype=float).reshape(-1, 3)
        return np.repeat(poses, self.n_robots, axis=0) if len(poses) == 1 else poses

    def to_dict(self) -> dict[str, Any]:
        """The ``team`` section; ``depots`` and ``return`` only when set."""
        out: dict[str, Any] = {"n_robots": int(self.n_robots), "alpha": self.alpha}
        if self.depots is not None:
            out["depots"] = [list(p) for p in self.depots]
        if self.return_to_depot:
            out["return"] = True
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TeamParams:
        """Build from a mapping; omitted keys keep the defaults, unknown keys are an error.

        ``depots`` is one ``[x, y, heading]`` (shared) or a list of them (one
        per robot); ``return`` is a boolean.
        """
        if not isinstance(data, Mapping):
            raise InvalidScenarioError("config section 'team' must be a mapping")
        names = {"n_robots", "alpha", "depots", "return"}
        unknown = set(data) - names
        if unknown:
            raise InvalidScenarioError(
                f"unknown key(s) in 'team': {', '.join(sorted(unknown))} "
                f"(allowed: {', '.join(sorted(names))})")
        kwargs = {k: data[k] for k in ("n_robots", "alpha") if k in data}
        if data.get("depots") is not None:
            kwargs["depots"] = parse_depots(data["depots"])
        if "return" in data:
            kwargs["return_to_depot"] = data["return"]
        return cls(**kwargs)


def checked_keys(data: Mapping[str, Any], klass: type, section: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise InvalidScenarioError(f"config section '{section}' must be a mapping")
    names = {f.name for f in dataclasses.fields(klass)}
    unknown = set(data) - names
    if unknown:
        raise InvalidScenarioError(
            f"unknown key(s) in '{section}': {', '.join(sorted(unknown))} "
            f"(allowed: {', '.join(sorted(names))})")
    return dict(data)
