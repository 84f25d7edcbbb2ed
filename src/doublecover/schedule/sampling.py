"""schedule.csv: every robot's nominal trajectory sampled in time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from doublecover.scenario import RobotParams
from doublecover.schedule.timing import ScheduleSettings, Timeline
from doublecover.trajectory import Mode, Plan, RobotPath

#: Columns of ``schedule.csv``.
SCHEDULE_COLUMNS = ("robot", "t", "x", "y", "heading", "mode", "nozzle", "speed")
_COLUMNS = SCHEDULE_COLUMNS[1:]  # one robot's sampled columns
_CSV_HEADER = ",".join(SCHEDULE_COLUMNS) + "\n"
_CSV_ROW = "%d,%.3f,%.6f,%.6f,%.6f,%s,%s,%.4f\n"


@dataclass(frozen=True)
class Schedule:
    """Every robot's nominal trajectory sampled in time (the rows of schedule.csv).

    Each row is the state at time ``t`` and the segment driven from ``t`` on;
    a robot's last row is its end point (speed 0, nozzle off).

    Attributes
    ----------
    robot : (R,) int array
        Robot index, 0-based as in plan.json.
    t : (R,) float array [s]
        Nominal time, increasing within a robot.
    x, y : (R,) float arrays [m]
        Robot centre.
    heading : (R,) float array [rad]
        Direction of travel (kept while standing).
    mode : (R,) str array
        Segment mode (explore, service, transit, wait).
    nozzle : (R,) bool array
        Open while servicing.
    speed : (R,) float array [m/s]
        Nominal speed (0 while waiting).
    """

    robot: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    mode: np.ndarray
    nozzle: np.ndarray
    speed: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def to_csv(self) -> str:
        """CSV text with the header :data:`SCHEDULE_COLUMNS`."""
        return _CSV_HEADER + self._csv_rows()

    def _csv_rows(self) -> str:
        """The rows of :meth:`to_csv`, each ending in a newline."""
        # One %-format per row over plain Python values: a site a hundred times the
        # paper's has a million rows, which took 4 s formatted value by value.
        rows = zip(self.robot.tolist(), self.t.tolist(), self.x.tolist(), self.y.tolist(),
                   self.heading.tolist(), self.mode.tolist(),
                   np.where(self.nozzle, "on", "off").tolist(), self.speed.tolist(),
                   strict=True)
        return "".join(map(_CSV_ROW.__mod__, rows))



def _robot_rows(path: RobotPath, robot: RobotParams, dt: float) -> dict[str, np.ndarray]:
    line = Timeline.of(path, robot)
    bounds = path.timestamps(robot)
    end = float(bounds[-1])
    times = np.unique(np.round(np.concatenate([np.arange(0.0, end, dt), bounds]), 9))
    # Rounded alike, so that a boundary row belongs to the segment it starts.
    k = np.clip(np.searchsorted(np.round(bounds, 9), times, side="right") - 1, 0,
                len(path.segments) - 1)
    segs = path.segments
    mode = np.array([s.mode.value for s in segs])[k]
    speed = np.array([s.speed(robot) for s in segs])[k]
    last = times >= end - 1e-9
    speed[last] = 0.0
    nozzle = (mode == Mode.SERVICE.value) & ~last
    j = np.clip(np.searchsorted(line.t, times, side="right") - 1, 0, len(line.t) - 2)
    d = line.xy[np.minimum(j + 1, len(line.xy) - 1)] - line.xy[j]
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
    heading = np.where(moving, np.arctan2(d[:, 1], d[:, 0]), np.nan)
    # Standing still keeps the last direction of travel (the first one before any).
    idx = np.where(moving, np.arange(len(times)), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(moving)) if moving.any() else 0
    heading = np.where(idx >= 0, heading[np.maximum(idx, 0)], heading[first])
    heading = np.nan_to_num(heading)
    pos = line.at(times)
    return {"t": times, "x": pos[:, 0], "y": pos[:, 1], "heading": heading, "mode": mode,
            "nozzle": nozzle, "speed": speed}


def sample_schedule(plan: Plan, *, settings: ScheduleSettings | None = None) -> Schedule:
    """Sample every robot's nominal trajectory every ``settings.dt`` and at every segment
    boundary.

    Examples
    --------
    >>> from doublecover.scenario import CrackNetwork, Scenario
    >>> from doublecover.trajectory import Segment
    >>> sc = Scenario(workspace=Scenario.rectangle(2.0, 1.0),
    ...               cracks=CrackNetwork.from_lists([[(0.5, 0.5), (1.5, 0.5)]]))
    >>> path = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (0.02, 0)]),
    ...                   Segment.waiting((0.02, 0), 0.15)))
    >>> sch = sample_schedule(Plan("x", sc, (path,)))
    >>> sch.t.tolist()
    [0.0, 0.1, 0.2, 0.3, 0.35]
    >>> sch.mode.tolist(), sch.speed.tolist()
    (['explore', 'explore', 'wait', 'wait', 'wait'], [0.1, 0.1, 0.0, 0.0, 0.0])
    """
    s = settings or ScheduleSettings()
    robot = plan.scenario.robot
    parts = [(i, _robot_rows(p, robot, s.dt)) for i, p in enumerate(plan.robots) if p.segments]
    if not parts:
        empty = np.zeros(0)
        return Schedule(empty.astype(int), empty, empty, empty, empty, empty.astype(str),
                        empty.astype(bool), empty)
    cols = {c: np.concatenate([rows[c] for _, rows in parts]) for c in _COLUMNS}
    rid = np.concatenate([np.full(len(rows["t"]), i) for i, rows in parts])
    return Schedule(rid, **cols)



def write_schedule_csv(plan: Plan, path: str | Path, *,
                       settings: ScheduleSettings | None = None) -> None:
    """Write ``sample_schedule(plan, settings=settings).to_csv()`` to ``path``, one
    robot's rows at a time.

    The text is the same; memory holds one robot's samples, not the team's (a
    site a thousand times the paper's has about ten million rows).
    """
    s = settings or ScheduleSettings()
    robot = plan.scenario.robot
    with open(path, "w", encoding="utf-8") as f:
        f.write(_CSV_HEADER)
        for i, p in enumerate(plan.robots):
            if p.segments:
                rows = _robot_rows(p, robot, s.dt)
                f.write(Schedule(np.full(len(rows["t"]), i), **{c: rows[c] for c in _COLUMNS})
                        ._csv_rows())
