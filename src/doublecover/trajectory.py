"""Trajectories: what a plan is made of, and plan.json.

A robot's trajectory is a sequence of :class:`Segment` objects, each a
polyline with one task mode: ``explore`` (boustrophedon lanes, at v_e),
``service`` (robot centre on the simplified crack path, nozzle on the crack,
at v_s) or ``transit`` (travel and connections, at v_e).  Consecutive
segments of one robot join end to start.

Tour realisation (DESIGN stage 7) lives in :mod:`doublecover.routing.realise`;
this module only holds the value types and their JSON form.
"""

from __future__ import annotations

import enum
import functools
import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.geometry import polyline_length
from doublecover.scenario import RobotParams, Scenario

PLAN_FORMAT = "doublecover-plan/1"


class Mode(enum.StrEnum):
    """Task mode of a trajectory segment."""

    EXPLORE = "explore"
    SERVICE = "service"
    TRANSIT = "transit"
    WAIT = "wait"


@dataclass(frozen=True)
class Segment:
    """A piece of one robot's trajectory in one mode.

    Attributes
    ----------
    mode : Mode
    xy : (K, 2) float array [m]
        Robot-centre polyline, K >= 2.
    crack : (M, 2) float array [m] or None
        For service segments, the crack interval b(e) the nozzle traces,
        oriented like ``xy``; None otherwise.
    edge : int or None
        Id of the G_sim edge the segment realises (None for connections).
    wait : float
        Duration of a ``wait`` segment [s] (its ``xy`` is one point repeated);
        0 for every other mode.

    Examples
    --------
    >>> w = Segment.waiting((1.0, 2.0), 4.5)
    >>> w.mode.value, w.length, w.duration(RobotParams())
    ('wait', 0.0, 4.5)
    """

    mode: Mode
    xy: np.ndarray
    crack: np.ndarray | None = None
    edge: int | None = None
    wait: float = 0.0

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
            raise ValueError(f"segment xy must be (K>=2, 2), got {xy.shape}")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "mode", Mode(self.mode))
        if self.crack is not None:
            object.__setattr__(self, "crack", np.asarray(self.crack, dtype=float))
        wait = float(self.wait)
        if self.mode is Mode.WAIT:
            if not (math.isfinite(wait) and wait >= 0):
                raise ValueError(f"a wait lasts a non-negative number of seconds, got {wait}")
            if np.ptp(xy, axis=0).max() > 0:
                raise ValueError("a wait segment stands at one point (its xy repeats it)")
        elif wait != 0.0:
            raise ValueError(f"only a wait segment has a wait duration, not {self.mode.value}")
        object.__setattr__(self, "wait", wait)

    @classmethod
    def waiting(cls, point: Any, duration: float) -> Segment:
        """A wait of ``duration`` [s] at ``point`` (2,) [m]."""
        p = np.asarray(point, dtype=float).reshape(2)
        return cls(Mode.WAIT, np.vstack([p, p]), wait=duration)

    @functools.cached_property
    def length(self) -> float:
        """Arc length of the robot-centre path [m] (computed once: the polish and the
        split ask for it tens of thousands of times)."""
        return polyline_length(self.xy)

    def speed(self, robot: RobotParams) -> float:
        """Nominal speed of this segment [m/s] (0 for a wait)."""
        if self.mode is Mode.WAIT:
            return 0.0
        return robot.v_s if self.mode is Mode.SERVICE else robot.v_e

    def duration(self, robot: RobotParams) -> float:
        """Nominal time to drive the segment, or the wait's duration [s]."""
        if self.mode is Mode.WAIT:
            return self.wait
        return self.length / self.speed(robot)

    def reversed(self) -> Segment:
        """The same segment driven the other way."""
        return Segment(self.mode, self.xy[::-1], None if self.crack is None else self.crack[::-1],
                       self.edge, self.wait)

    def to_dict(self, robot: RobotParams, t0: float = 0.0) -> dict[str, Any]:
        """The plan.json form; ``t0`` is the nominal start time [s] (``t1`` follows)."""
        return {
            "mode": self.mode.value,
            "speed": self.speed(robot),
            "edge": self.edge,
            "xy": np.round(self.xy, 9).tolist(),
            "crack": None if self.crack is None else np.round(self.crack, 9).tolist(),
            "t0": float(t0),
            "t1": float(t0 + self.duration(robot)),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Segment:
        """Read :meth:`to_dict`'s form; a wait needs ``t0`` and ``t1`` (its duration)."""
        mode = Mode(data["mode"])
        wait = 0.0
        if mode is Mode.WAIT:
            wait = float(data["t1"]) - float(data["t0"])
        return cls(mode, np.asarray(data["xy"], float),
                   None if data.get("crack") is None else np.asarray(data["crack"], float),
                   data.get("edge"), wait)


@dataclass(frozen=True)
class RobotPath:
    """One robot's whole trajectory.

    Attributes
    ----------
    segments : tuple of Segment
        Joined end to start; may be empty for an idle robot.
    """

    segments: tuple[Segment, ...]

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return float(sum(s.length for s in self.segments))

    def duration(self, robot: RobotParams) -> float:
        """Finishing time at nominal speeds, waits included [s]."""
        return float(sum(s.duration(robot) for s in self.segments))

    def timestamps(self, robot: RobotParams) -> np.ndarray:
        """Nominal time at each segment boundary, (S + 1,) [s], starting at 0."""
        return np.concatenate([[0.0], np.cumsum([s.duration(robot) for s in self.segments])])

    @property
    def waiting(self) -> float:
        """Total time spent in wait segments [s]."""
        return float(sum(s.wait for s in self.segments))

    def xy(self) -> np.ndarray:
        """The whole robot-centre polyline, (K, 2) [m]."""
        if not self.segments:
            return np.zeros((0, 2))
        parts = [self.segments[0].xy] + [s.xy[1:] for s in self.segments[1:]]
        return np.vstack(parts)

    def length_by_mode(self) -> dict[str, float]:
        out = {m.value: 0.0 for m in Mode}
        for s in self.segments:
            out[s.mode.value] += s.length
        return out


@dataclass(frozen=True)
class Plan:
    """The result of every planner: one trajectory per robot, plus bookkeeping.

    Attributes
    ----------
    planner : str
        Planner name (``hcmr``, ``scc``, ``g-mscc``, ...).
    scenario : Scenario
        The problem that was planned.
    robots : tuple of RobotPath
        One per robot, ``len(robots) == scenario.team.n_robots``.
    connection_length : float
        Length of the connections the realiser had to insert [m].
    timings : dict of str to float
        Planning time per stage [s].
    metrics : dict
        Filled by :func:`doublecover.metrics.evaluate`; the ``metrics.json`` body.
    info : dict
        Planner-specific facts (number of candidate tours, Morse boundedness, ...).
    seed : int
    """

    planner: str
    scenario: Scenario
    robots: tuple[RobotPath, ...]
    connection_length: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    seed: int = 0

    def with_metrics(self, metrics: Mapping[str, Any]) -> Plan:
        from dataclasses import replace

        return replace(self, metrics=dict(metrics))

    def to_dict(self) -> dict[str, Any]:
        return {**self._head(), "robots": list(self._robot_dicts())}

    def _head(self) -> dict[str, Any]:
        """:meth:`to_dict` without its ``robots``."""
        return {
            "format": PLAN_FORMAT,
            "planner": self.planner,
            "seed": self.seed,
            "scenario": self.scenario.to_dict(),
            "connection_length_m": self.connection_length,
            "info": self.info,
        }

    def _robot_dicts(self) -> Iterator[dict[str, Any]]:
        robot = self.scenario.robot
        for i, p in enumerate(self.robots):
            yield {
                "robot": i,
                "path_length_m": p.length,
                "time_s": p.duration(robot),
                "segments": [s.to_dict(robot, t0)
                             for s, t0 in zip(p.segments, p.timestamps(robot), strict=False)],
            }

    def to_json(self) -> str:
        """Deterministic JSON text (no timings: same seed, same bytes)."""
        return json_text(self.to_dict())

    def write_json(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path``, encoding one robot at a time.

        The same bytes; memory holds one robot's dictionaries, not the team's
        (a site a thousand times the paper's: 234 MB of text, which took
        1.5 GiB to build in one piece).
        """
        write_json_text(path, self._head(), "robots", self._robot_dicts())

    def to_geojson(self) -> dict[str, Any]:
        """A GeoJSON FeatureCollection, one LineString feature per robot segment.

        Properties: ``robot`` (0-based), ``order`` (index along the robot's
        path), ``mode``, ``speed`` [m/s], ``edge`` (G_sim edge id or null)
        and ``length_m``.  Coordinates are the planner's metres (no CRS).
        """
        return {**self._geojson_head(), "features": list(self._features())}

    def write_geojson(self, path: str | Path) -> None:
        """Write ``json_text(self.to_geojson())`` to ``path``, one feature at a time."""
        write_json_text(path, self._geojson_head(), "features", self._features())

    def _geojson_head(self) -> dict[str, Any]:
        return {"type": "FeatureCollection",
                "properties": {"planner": self.planner, "units": "m"}}

    def _features(self) -> Iterator[dict[str, Any]]:
        robot = self.scenario.robot
        for i, path in enumerate(self.robots):
            for k, seg in enumerate(path.segments):
                yield {
                    "type": "Feature",
                    "geometry": {"type": "LineString",
                                 "coordinates": np.round(seg.xy, 9).tolist()},
                    "properties": {"robot": i, "order": k, "mode": seg.mode.value,
                                   "speed": seg.speed(robot), "edge": seg.edge,
                                   "length_m": seg.length},
                }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Plan:
        if data.get("format") != PLAN_FORMAT:
            raise InvalidScenarioError(
                f"not a doublecover plan (format {data.get('format')!r}, expected {PLAN_FORMAT!r})")
        try:
            scenario = Scenario.from_dict(data["scenario"])
            robots = tuple(
                RobotPath(tuple(Segment.from_dict(s) for s in r["segments"]))
                for r in data["robots"])
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, InvalidScenarioError):
                raise
            raise InvalidScenarioError(f"malformed plan: {exc}") from None
        check_finite(robots)
        return cls(planner=str(data.get("planner", "?")), scenario=scenario, robots=robots,
                   connection_length=float(data.get("connection_length_m", 0.0)),
                   info=dict(data.get("info", {})), seed=int(data.get("seed", 0)))

    @classmethod
    def from_file(cls, path: str | Path) -> Plan:
        return cls.from_dict(read_plan_json(path))


def json_text(data: Any) -> str:
    """The JSON text of every file doublecover writes: sorted keys, indent 1, a final newline."""
    return json.dumps(data, indent=1, sort_keys=True) + "\n"


def write_json_text(path: str | Path, head: Mapping[str, Any], key: str,
                    items: Iterable[Any]) -> None:
    """Write ``json_text({**head, key: list(items)})`` to ``path``, one item at a time.

    An item is encoded on its own and indented two levels deeper, which is what
    :func:`json.dumps` does inside the list (JSON text has no raw newline
    inside a string, so every newline is a line break).

    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = os.path.join(d, "x.json")
    ...     write_json_text(f, {"b": 1, "z": [2]}, "a", iter([{"k": [1, 2]}, 3]))
    ...     open(f).read() == json_text({"b": 1, "z": [2], "a": [{"k": [1, 2]}, 3]})
    True
    """
    if key in head:
        raise ValueError(f"{key!r} is both in head and streamed")
    n = 0
    while True:  # a placeholder that no string of head contains
        marker = json.dumps(f"\x00{key}\x00{n}")
        parts = json_text({**head, key: json.loads(marker)}).split(marker)
        if len(parts) == 2:
            break
        n += 1
    before, after = parts
    with open(path, "w", encoding="utf-8") as f:
        f.write(before)
        sep = "[\n  "
        for item in items:
            f.write(sep)
            f.write(json.dumps(item, indent=1, sort_keys=True).replace("\n", "\n  "))
            sep = ",\n  "
        f.write("[]" if sep == "[\n  " else "\n ]")
        f.write(after)


def team_objective(robots: Sequence[RobotPath], robot: RobotParams, alpha: float) -> float:
    """``sum L + alpha * max t_f`` [m] of robot paths: the objective every planner minimises."""
    return float(sum(r.length for r in robots)
                 + alpha * max((r.duration(robot) for r in robots), default=0.0))


def check_finite(robots: Sequence[RobotPath]) -> None:
    """Raise :class:`InvalidScenarioError` at the first non-finite path or crack point.

    A plan file with NaN coordinates would otherwise plot, simulate and report
    as if nothing were wrong.
    """
    n = len(robots)
    for i, path in enumerate(robots):
        for k, seg in enumerate(path.segments):
            for what, xy in (("path", seg.xy), ("crack interval", seg.crack)):
                if xy is None:
                    continue
                bad = ~np.isfinite(np.asarray(xy, dtype=float))
                if bad.any():
                    row = int(np.flatnonzero(bad.any(axis=-1))[0])
                    raise InvalidScenarioError(
                        f"robot {i + 1} of {n}, segment {k + 1}: {what} point {row + 1} is not "
                        f"finite ({', '.join(f'{v:g}' for v in np.ravel(xy[row]))})")


def read_plan_json(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a plan.json, with one-line errors for unreadable input."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read {p}: no such file") from None
    except IsADirectoryError:
        raise InvalidScenarioError(f"{p} is a folder, not a plan.json") from None
    except UnicodeDecodeError:
        raise InvalidScenarioError(f"{p} is not a UTF-8 text file") from None
    except OSError as exc:
        raise InvalidScenarioError(f"cannot read {p}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise InvalidScenarioError(
            f"{p} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict):
        raise InvalidScenarioError(f"{p} is not a doublecover plan")
    return data
