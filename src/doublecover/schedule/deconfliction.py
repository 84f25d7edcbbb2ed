"""Deconfliction: waits that keep every two robots apart in nominal time."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from doublecover.scenario import RobotParams
from doublecover.schedule.timing import (
    Conflict,
    Exempt,
    ScheduleSettings,
    Timeline,
    depot_points,
    makespan,
    timed_conflicts,
    timelines,
)
from doublecover.trajectory import Mode, RobotPath, Segment

#: Rounds of each greedy completion that judges a choice (bounds the pilot search).
ROLLOUT_ROUNDS = 25


@dataclass(frozen=True)
class DeconflictionReport:
    """What :func:`deconflict` did.

    Attributes
    ----------
    waiting_s : float
        Total inserted waiting, all robots [s].
    makespan_before_s, makespan_after_s : float
        Slowest robot's nominal finishing time before and after [s].
    rounds : int
        Conflicts resolved by the both-orders search.
    fallback_rounds : int
        Conflicts resolved by the priority fallback.
    unresolved : int
        Close approaches (with the margin) left; 0 unless waits cannot help.
    distance : float
        Distance kept: the safety distance plus the margin [m].
    """

    waiting_s: float
    makespan_before_s: float
    makespan_after_s: float
    rounds: int
    fallback_rounds: int
    unresolved: int
    distance: float

    def to_dict(self) -> dict[str, float | int]:
        return {"waiting_s": self.waiting_s, "makespan_before_s": self.makespan_before_s,
                "makespan_after_s": self.makespan_after_s, "rounds": self.rounds,
                "fallback_rounds": self.fallback_rounds, "unresolved": self.unresolved,
                "distance_m": self.distance}


@dataclass(frozen=True)
class _Fix:
    robot: int
    at: float
    wait: float


class _Search:
    """The wait search of one deconfliction: timelines, exemptions and settings."""

    def __init__(self, paths: list[RobotPath], robot: RobotParams, settings: ScheduleSettings,
                 distance: float, depots: np.ndarray) -> None:
        self.paths = paths
        self.robot = robot
        self.s = settings
        self.d = distance
        self.exempt = Exempt(depots)
        # Long enough to serialise the whole team (the fallback's last resort).
        total = float(sum(p.duration(robot) for p in paths))
        self.max_wait = settings.max_wait if settings.max_wait is not None else total + 60.0
        self.lines = timelines(tuple(paths), robot)

    def copy(self) -> _Search:
        twin = object.__new__(_Search)
        twin.__dict__.update(self.__dict__)
        twin.paths = list(self.paths)
        twin.lines = list(self.lines)
        return twin

    def update(self, i: int, path: RobotPath) -> None:
        self.paths[i] = path
        self.lines[i] = Timeline.of(path, self.robot)

    def starts(self, y: int, t_conflict: float) -> list[float]:
        """Candidate wait starts of robot ``y`` (latest first), never inside a service pass."""
        path, line = self.paths[y], self.lines[y]
        bounds = path.timestamps(self.robot)
        out: set[float] = set()
        for lead in self.s.leads:
            t = max(0.0, min(t_conflict, line.end) - lead)
            k = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0,
                            max(len(path.segments) - 1, 0)))
            if path.segments and path.segments[k].mode is Mode.SERVICE:
                t = float(bounds[k])
            out.add(round(t, 9))
        out.add(0.0)  # a later departure
        return sorted(out, reverse=True)

    def shift(self, y: int, others: list[int], t_s: float, t_end: float) -> int | None:
        """Smallest number of steps robot ``y`` waits at ``t_s`` to pass ``t_end`` clear."""
        dt = self.s.dt
        line = self.lines[y]
        n_rows = int(math.ceil(max(t_end - t_s, 0.0) / dt)) + 2
        n_k = int(math.ceil(self.max_wait / dt))
        taus = t_s + dt * np.arange(n_rows)
        cols = t_s + dt * np.arange(n_rows + n_k + 1)
        py = line.at(taus)
        y_free = self.exempt.mask(line, taus, py)
        p0 = py[0]
        # A wait before departure keeps the robot parked (at a depot: conflict-free).
        wait_free = bool(self.exempt.mask(line, np.array([min(t_s, line.departure - 1.0)]),
                                          py[:1])[0]) if t_s <= line.departure else bool(y_free[0])
        bad = np.zeros(n_k + 1, dtype=bool)
        rows_free = np.flatnonzero(~y_free)
        for o in others:
            lo = self.lines[o]
            po = lo.at(cols)
            o_ok = ~self.exempt.mask(lo, cols, po)
            cand = np.flatnonzero(o_ok)
            if len(cand) == 0 or len(rows_free) == 0:
                continue
            tree = cKDTree(po[cand])
            # Row r (y at t_s + r dt) meets column m (o at t_s + m dt) after a shift m - r.
            hits = tree.query_ball_point(py[rows_free], self.d - 1e-12)
            r_idx = np.repeat(rows_free, [len(h) for h in hits])
            m_idx = cand[np.concatenate([np.asarray(h, dtype=int) for h in hits])] \
                if len(r_idx) else np.zeros(0, dtype=int)
            k = m_idx - r_idx
            k = k[(k >= 0) & (k <= n_k)]
            bad[k] = True
            if not wait_free:
                # Standing at p0 during the wait: every sample before the shift counts.
                hit = (np.linalg.norm(po - p0, axis=1) < self.d) & o_ok
                bad |= np.concatenate([[False], np.cumsum(hit[:n_k]) > 0])
        ok = np.flatnonzero(~bad[1:])
        return int(ok[0]) + 1 if len(ok) else None

    def best_fix(self, y: int, others: list[int], c: Conflict) -> _Fix | None:
        best: _Fix | None = None
        for t_s in self.starts(y, c.t_start):
            k = self.shift(y, others, t_s, c.t_end)
            if k is not None and (best is None or k * self.s.dt < best.wait - 1e-9):
                best = _Fix(y, t_s, k * self.s.dt)
        return best

    def apply(self, fix: _Fix) -> None:
        self.update(fix.robot, insert_wait(self.paths[fix.robot], self.robot, fix.at, fix.wait))

    def conflicts(self) -> list[Conflict]:
        return timed_conflicts(tuple(self.paths), self.robot, distance=self.d, dt=self.s.dt)


def deconflict(robots: tuple[RobotPath, ...], robot: RobotParams, *,
               settings: ScheduleSettings | None = None
               ) -> tuple[tuple[RobotPath, ...], DeconflictionReport]:
    """The robots' paths with waits inserted so that no two come too close in nominal time.

    Parameters
    ----------
    robots : tuple of RobotPath
    robot : RobotParams
        Speeds (nominal timing) and body (default safety distance).
    settings : ScheduleSettings, optional

    Returns
    -------
    robots : tuple of RobotPath
        The same geometry, with ``wait`` segments (and explore/transit
        segments split where a wait falls inside them).
    report : DeconflictionReport

    Examples
    --------
    >>> a = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (2, 0)]),))
    >>> b = RobotPath((Segment(Mode.EXPLORE, [(1, -1), (1, 1)]),))
    >>> out, rep = deconflict((a, b), RobotParams())
    >>> rep.unresolved, rep.waiting_s > 0
    (0, True)
    >>> timed_conflicts(out, RobotParams(), distance=rep.distance)
    []
    """
    s = settings or ScheduleSettings()
    d = s.distance(robot) + s.margin
    before = makespan(robots, robot)
    search = _Search(list(robots), robot, s, d, depot_points(robots, d))
    rounds = _greedy(search, len(robots), s.max_rounds, lookahead=s.lookahead)
    fallback = _priority_fallback(search, len(robots)) if search.conflicts() else 0
    out = tuple(search.paths)
    report = DeconflictionReport(
        waiting_s=float(sum(p.waiting for p in out) - sum(p.waiting for p in robots)),
        makespan_before_s=before, makespan_after_s=makespan(out, robot), rounds=rounds,
        fallback_rounds=fallback, unresolved=len(search.conflicts()), distance=d)
    return out, report


def _options(search: _Search, c: Conflict) -> list[tuple[float, float, _Fix]]:
    """Both ways out of conflict ``c``: (makespan after, wait, fix), each yielder once."""
    out = []
    for y in sorted(c.robots, reverse=True):
        partner = c.robots[0] if y == c.robots[1] else c.robots[1]
        fix = search.best_fix(y, [partner], c)
        if fix is not None:
            grown = max([search.lines[y].end + fix.wait]
                        + [ln.end for o, ln in enumerate(search.lines) if o != y])
            out.append((grown, fix.wait, fix))
    return out


def _greedy(search: _Search, n: int, max_rounds: int, *, lookahead: bool) -> int:
    """Resolve the earliest conflict again and again; returns the rounds done.

    Without ``lookahead`` the yielder is the one whose wait grows the makespan
    least; with it, each choice is judged by completing the rest greedily
    (a pilot search: both orders tried to the end, the better kept).
    """
    rounds = 0
    stuck: set[tuple[tuple[int, int], float]] = set()
    while rounds < max_rounds:
        found = [c for c in search.conflicts() if (c.robots, round(c.t_start, 6)) not in stuck]
        if not found:
            break
        c = found[0]
        options = _options(search, c)
        if not options:
            stuck.add((c.robots, round(c.t_start, 6)))
            continue
        if lookahead and len(options) > 1:
            scored = []
            for grown, wait, fix in options:
                trial = search.copy()
                trial.apply(fix)
                _greedy(trial, n, min(max_rounds - rounds - 1, ROLLOUT_ROUNDS), lookahead=False)
                left = len(trial.conflicts())
                scored.append((left, makespan(tuple(trial.paths), search.robot), grown, wait,
                               fix))
            choice = min(scored, key=lambda o: o[:4])[4]
        else:
            choice = min(options, key=lambda o: (o[0], o[1]))[2]
        search.apply(choice)
        rounds += 1
    return rounds


def _priority_fallback(search: _Search, n: int) -> int:
    """Robot k waits only for robots before it: a bounded loop per robot."""
    done = 0
    for k in range(1, n):
        skip_until = -math.inf
        for _ in range(search.s.max_rounds):
            mine = [c for c in search.conflicts() if k in c.robots and max(c.robots) == k
                    and c.t_start > skip_until]
            if not mine:
                break
            c = mine[0]
            fix = search.best_fix(k, list(range(k)), c)
            if fix is None:
                skip_until = c.t_end
                continue
            search.apply(fix)
            done += 1
    return done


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


def split_segment(seg: Segment, s: float) -> tuple[Segment, Segment]:
    """An explore/transit segment cut at arc length ``s`` [m] (0 < s < length)."""
    xy = seg.xy
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(xy) - 2))
    f = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-15)
    p = xy[i] + f * (xy[i + 1] - xy[i])
    return (replace(seg, xy=np.vstack([xy[:i + 1], p])),
            replace(seg, xy=np.vstack([p, xy[i + 1:]])))
