"""Where a robot will be in the next seconds, along its own plan (for yielding).

Every robot's reference path is part of the one plan, so the whole team
knows it.  :class:`ReferenceTimeline` is that path as a function of the
plan's nominal time (the schedule's :class:`~doublecover.schedule.timing.Timeline`:
the segments driven at their nominal speeds, standing still through the
waits) together with the waits.  :meth:`ReferenceTimeline.predict` maps the next
seconds of a robot that has reached nominal time ``tau`` onto it the way the
simulator runs the schedule: it drives on at nominal speed and holds at a
wait until the wait's nominal end (a robot that is late goes straight on).

Examples
--------
>>> import numpy as np
>>> from doublecover.scenario import RobotParams
>>> from doublecover.trajectory import Mode, Segment
>>> corner = Segment(Mode.EXPLORE, np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.5]]))
>>> line = ReferenceTimeline.from_segments((corner,), RobotParams(v_e=0.1))
>>> line.predict(1.0, 1.0, np.array([0.0, 1.0, 2.0])).round(3).tolist()
[[0.1, 0.0], [0.2, 0.0], [0.2, 0.1]]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doublecover.scenario import RobotParams
from doublecover.schedule.timing import Timeline
from doublecover.trajectory import Mode, RobotPath, Segment

#: Shortest standstill of a wait in the time map, so that its knots stay ordered [s].
_MIN_HOLD = 1e-9


@dataclass(frozen=True)
class ReferenceTimeline:
    """A robot's reference path as a function of the plan's nominal time, and its waits.

    Attributes
    ----------
    path : Timeline
        The nominal trajectory's time-stamped knots (the one the progress
        gates are built on).
    waits : (W, 2) float array [s]
        Nominal start and end of every wait of positive length, in order.
    """

    path: Timeline
    waits: np.ndarray

    @classmethod
    def from_segments(cls, segments: tuple[Segment, ...],
                      robot: RobotParams) -> ReferenceTimeline | None:
        """The timeline of a robot's segments at ``robot``'s speeds; None without segments."""
        if not segments:
            return None
        t = RobotPath(segments).timestamps(robot)
        waits = [(t[i], t[i + 1]) for i, seg in enumerate(segments)
                 if seg.mode is Mode.WAIT and seg.wait > 0]
        return cls(Timeline.of(RobotPath(segments), robot),
                   np.asarray(waits, dtype=float).reshape(-1, 2))

    def position(self, tau: float) -> np.ndarray:
        """Reference position at nominal time ``tau``, (2,) [m]; held beyond the ends."""
        return self.path.at(np.array([tau]))[0]

    def nominal(self, tau: float, t: float, times: np.ndarray) -> np.ndarray:
        """Nominal time reached at time ``t + times`` by a robot at nominal time ``tau`` at ``t``.

        It advances one nominal second per second and stands at a wait
        ``[a, b]`` until time ``b`` (not at all when it arrives later).
        """
        abs_knots, nom_knots = [t], [tau]
        for a, b in self.waits:
            if b <= nom_knots[-1]:
                continue
            start = max(float(a), nom_knots[-1])
            arrive = abs_knots[-1] + start - nom_knots[-1]
            abs_knots += [arrive, max(float(b), arrive + _MIN_HOLD)]
            nom_knots += [start, float(b)]
        horizon = t + float(np.max(times, initial=0.0))
        if horizon > abs_knots[-1]:
            nom_knots.append(nom_knots[-1] + horizon - abs_knots[-1])
            abs_knots.append(horizon)
        return np.interp(t + np.asarray(times, dtype=float), abs_knots, nom_knots)

    def predict(self, tau: float, t: float, times: np.ndarray) -> np.ndarray:
        """Reference positions at time ``t + times`` of a robot at nominal time ``tau`` at ``t``.

        Returns
        -------
        (len(times), 2) float array [m]
        """
        return self.path.at(self.nominal(tau, t, times))
