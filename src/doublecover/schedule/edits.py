"""Edits of a robot's path that add time only: waits, pull-overs beside the path, and parking."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment


def insert_wait(path: RobotPath, robot: RobotParams, t: float, duration: float) -> RobotPath:
    """``path`` with a wait of ``duration`` [s] at its nominal time ``t`` [s].

    A wait inside an explore or transit segment splits it; inside a wait it
    lengthens it; a service segment is never split (the wait goes before it).

    >>> p = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),))
    >>> q = insert_wait(p, RobotParams(), 2.5, 3.0)
    >>> [s.mode.value for s in q.segments], q.length, q.duration(RobotParams())
    (['explore', 'wait', 'explore'], 1.0, 13.0)
    """
    segs = list(path.segments)
    if duration <= 0 or not segs:
        return path
    bounds = path.timestamps(robot)
    k = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(segs) - 1))
    seg, off = segs[k], t - float(bounds[k])
    if seg.mode is Mode.WAIT:
        segs[k] = replace(seg, wait=seg.wait + duration)
    elif off <= 1e-9 or seg.mode is Mode.SERVICE:
        if k > 0 and segs[k - 1].mode is Mode.WAIT:
            segs[k - 1] = replace(segs[k - 1], wait=segs[k - 1].wait + duration)
        else:
            segs.insert(k, Segment.waiting(seg.xy[0], duration))
    elif off >= seg.duration(robot) - 1e-9:
        segs.insert(k + 1, Segment.waiting(seg.xy[-1], duration))
    else:
        a, b = split_segment(seg, off * seg.speed(robot))
        segs[k:k + 1] = [a, Segment.waiting(a.xy[-1], duration), b]
    return RobotPath(tuple(segs))


def insert_pullover(path: RobotPath, robot: RobotParams, t: float, point: object,
                    duration: float) -> RobotPath:
    """``path`` with a pull-over at its nominal time ``t`` [s]: a transit to ``point``
    beside the path, a wait of ``duration`` [s] there, and a transit back.

    The cut follows :func:`insert_wait` (an explore or transit segment is
    split, a service segment or a wait is never entered: the pull-over goes
    before it), so the path's own geometry, services and ends are unchanged.

    >>> p = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),))
    >>> q = insert_pullover(p, RobotParams(), 5.0, (0.5, 0.3), 2.0)
    >>> [s.mode.value for s in q.segments]
    ['explore', 'transit', 'wait', 'transit', 'explore']
    >>> round(q.length, 6), round(q.duration(RobotParams()) - p.duration(RobotParams()), 6)
    (1.6, 8.0)
    """
    if not path.segments:
        return path
    segs, k, a = _cut(path, robot, t)
    p = np.asarray(point, dtype=float).reshape(2)
    segs[k:k] = [Segment(Mode.TRANSIT, np.vstack([a, p])), Segment.waiting(p, duration),
                 Segment(Mode.TRANSIT, np.vstack([p, a]))]
    return RobotPath(tuple(segs))


def append_park(path: RobotPath, point: object) -> RobotPath:
    """``path`` with a last transit from its end to ``point``, where the robot then stays.

    >>> p = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),))
    >>> q = append_park(p, (1.0, 0.35))
    >>> [s.mode.value for s in q.segments], round(q.length, 6)
    (['explore', 'transit'], 1.35)
    """
    if not path.segments:
        return path
    end = path.segments[-1].xy[-1]
    p = np.asarray(point, dtype=float).reshape(2)
    return RobotPath((*path.segments, Segment(Mode.TRANSIT, np.vstack([end, p]))))


def _cut(path: RobotPath, robot: RobotParams, t: float) -> tuple[list[Segment], int, np.ndarray]:
    """The segments with a cut at nominal time ``t``: (segments, insertion index, point).

    Explore and transit segments are split at ``t``; inside a service pass or
    a wait the cut moves back to its start."""
    segs = list(path.segments)
    bounds = path.timestamps(robot)
    k = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(segs) - 1))
    seg, off = segs[k], t - float(bounds[k])
    if seg.mode in (Mode.WAIT, Mode.SERVICE) or off <= 1e-9:
        return segs, k, seg.xy[0]
    if off >= seg.duration(robot) - 1e-9:
        return segs, k + 1, seg.xy[-1]
    a, b = split_segment(seg, off * seg.speed(robot))
    segs[k:k + 1] = [a, b]
    return segs, k + 1, a.xy[-1]


def split_segment(seg: Segment, s: float) -> tuple[Segment, Segment]:
    """An explore/transit segment cut at arc length ``s`` [m] (0 < s < length)."""
    xy = seg.xy
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(xy) - 2))
    f = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-15)
    p = xy[i] + f * (xy[i + 1] - xy[i])
    return (replace(seg, xy=np.vstack([xy[:i + 1], p])),
            replace(seg, xy=np.vstack([p, xy[i + 1:]])))
