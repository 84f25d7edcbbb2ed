"""Deconfliction: waits that keep every two robots apart in nominal time."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from doublecover.scenario import RobotParams
from doublecover.schedule.edits import append_park, insert_pullover, insert_wait
from doublecover.schedule.timing import (
    Conflict,
    ConflictMemo,
    DeconflictionReport,
    Exempt,
    ScheduleSettings,
    Timeline,
    depot_points,
    makespan,
    timed_conflicts,
    timelines,
)
from doublecover.trajectory import Mode, RobotPath

#: Rounds of each greedy completion that judges a choice (bounds the pilot search).
ROLLOUT_ROUNDS = 25

#: How far beside its path a robot may pull over to let others pass [m], and in how
#: many directions (the nearer points first).
PULL_RADII = (0.35, 0.6, 1.0)
PULL_DIRECTIONS = 12
_ANGLES = 2 * np.pi * np.arange(PULL_DIRECTIONS) / PULL_DIRECTIONS
PULL_OFFSET_RADII = np.repeat(np.asarray(PULL_RADII), PULL_DIRECTIONS)
PULL_OFFSETS = PULL_OFFSET_RADII[:, None] * np.tile(
    np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)]), (len(PULL_RADII), 1))

#: Shifts [steps] searched in the first window of :meth:`_Search.shift` (then doubled).
SHIFT_WINDOW = 256


@dataclass(frozen=True)
class _Fix:
    """Robot ``robot`` waits ``wait`` [s] from nominal time ``at`` [s]: on its path, or at
    ``point`` beside it (a pull-over, ``delay`` then counts the trip there and back)."""

    robot: int
    at: float
    wait: float
    point: tuple[float, float] | None = None
    delay: float = 0.0

    @property
    def added(self) -> float:
        """Time the fix adds to the robot's path [s]."""
        return self.delay if self.point is not None else self.wait


class _Search:
    """The wait search of one deconfliction: timelines, exemptions and settings."""

    def __init__(self, paths: list[RobotPath], robot: RobotParams, settings: ScheduleSettings,
                 distance: float, space: BaseGeometry | None = None) -> None:
        self.paths = paths
        self.space = space
        self.pulls = 0
        self.robot = robot
        self.s = settings
        self.d = distance
        # Shared starts and ends at the safety distance itself, not with the margin: the
        # plan's conflicts_timed exempts those (a margin would exempt more).
        self.shared = settings.distance(robot)
        self.exempt = Exempt(depot_points(tuple(paths), self.shared))
        # Long enough to serialise the whole team (the fallback's last resort).
        total = float(sum(p.duration(robot) for p in paths))
        self.max_wait = settings.max_wait if settings.max_wait is not None else total + 60.0
        self.lines = timelines(tuple(paths), robot)
        self.memo = ConflictMemo()  # shared by copies: it is keyed by path identity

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

    def shift(self, y: int, others: list[int], t_s: float, t_end: float,
              cap: int | None = None) -> int | None:
        """Smallest number of steps robot ``y`` waits at ``t_s`` to pass ``t_end`` clear
        (at most ``cap`` steps, when given).

        Shifts are searched in growing windows (most waits are short), and in
        each window only the other robots' samples within the safety distance
        of the box around ``y``'s stretch are compared (:meth:`first_clear`).
        """
        dt = self.s.dt
        line = self.lines[y]
        n_rows = int(math.ceil(max(t_end - t_s, 0.0) / dt)) + 2
        n_k = int(math.ceil(self.max_wait / dt))
        if cap is not None:
            n_k = min(n_k, cap)
        taus = t_s + dt * np.arange(n_rows)
        py = line.at(taus)
        rows = np.flatnonzero(~self.exempt.mask(line, taus, py))
        # A wait before departure keeps the robot parked (at a depot: conflict-free).
        wait_free = bool(self.exempt.mask(line, np.array([min(t_s, line.departure - 1.0)]),
                                          py[:1])[0]) if t_s <= line.departure \
            else len(rows) == 0 or rows[0] != 0
        lo_box = py[rows].min(axis=0) - self.d if len(rows) else py[0]
        hi_box = py[rows].max(axis=0) + self.d if len(rows) else py[0]
        pts_y = np.ascontiguousarray(py[rows]) if len(rows) else None
        if not wait_free:
            # Standing at the wait point: no wait lasts until another robot comes by.
            n_k = min(n_k, self._standing_limit(others, t_s, py[0], n_k))
        return self.first_clear(others, t_s, n_rows, rows, pts_y, 1, n_k, (lo_box, hi_box))

    def _standing_limit(self, others: list[int], t_s: float, p0: np.ndarray, n_k: int) -> int:
        """Longest wait [steps] at ``p0`` from ``t_s`` before another robot comes too close."""
        m = np.arange(1, n_k + 1)
        cols = t_s + self.s.dt * m
        limit = n_k
        for o in others:
            lo = self.lines[o]
            po = lo.at(cols)
            hit = ~self.exempt.mask(lo, cols, po) & (
                np.hypot(po[:, 0] - p0[0], po[:, 1] - p0[1]) < self.d)
            first = np.flatnonzero(hit)
            if len(first):
                limit = min(limit, int(m[first[0]]) - 1)
        return limit

    def first_clear(self, others: list[int], t_s: float, n_rows: int, rows: np.ndarray,
                    pts_y: np.ndarray | None, lo: int, hi: int,
                    box: tuple[np.ndarray, np.ndarray]) -> int | None:
        """The smallest shift k in ``[lo, hi]`` (steps) that keeps robot ``y``'s stretch
        clear of ``others``, or None.

        ``pts_y`` are ``y``'s samples at ``rows`` (None: nothing to check, ``lo``
        is clear).  Row r meets another robot's sample at ``t_s + (r + k) dt``
        after a shift of k steps.  Shifts are searched in windows of growing
        width (most waits are short); in each, the others' samples are taken
        once, those outside the ``box`` around the stretch or exempt are
        skipped, and :func:`_first_clear_shift` finds, robot by robot, the
        first shift clear of that robot, until one is clear of all.
        """
        if lo > hi:
            return None
        if pts_y is None:
            return lo
        k0, width = lo, SHIFT_WINDOW
        while k0 <= hi:
            k1 = min(hi, k0 + width - 1)
            cols = t_s + self.s.dt * np.arange(k0, n_rows + k1)
            samples = []
            for o in others:
                po = self.lines[o].at(cols)
                valid = ~self.exempt.mask(self.lines[o], cols, po) & np.all(
                    (po >= box[0]) & (po <= box[1]), axis=1)
                if valid.any():
                    samples.append((np.ascontiguousarray(po), valid))
            k, settled = k0, False
            while not settled and k <= k1:
                settled = True
                for po, valid in samples:
                    first = _first_clear_shift(pts_y, rows, po, valid, k, k0, k1,
                                               self.d - 1e-12)
                    if first != k:
                        k, settled = first, False
                        if k > k1:
                            break
            if k <= k1:
                return k
            k0, width = k1 + 1, 2 * width
        return None

    def best_fix(self, y: int, others: list[int], c: Conflict) -> _Fix | None:
        best: _Fix | None = None
        for t_s in self.starts(y, c.t_start):
            cap = None if best is None else int(round(best.wait / self.s.dt)) - 1
            k = self.shift(y, others, t_s, c.t_end, cap)
            if k is not None and (best is None or k * self.s.dt < best.wait - 1e-9):
                best = _Fix(y, t_s, k * self.s.dt)
        return best

    def apply(self, fix: _Fix) -> None:
        path = self.paths[fix.robot]
        if fix.point is None:
            self.update(fix.robot, insert_wait(path, self.robot, fix.at, fix.wait))
        else:
            self.update(fix.robot, insert_pullover(path, self.robot, fix.at, fix.point, fix.wait))
            self.pulls += 1

    def clear(self, line: Timeline, others: list[int], t0: float, t1: float) -> bool:
        """No other robot within the distance of ``line`` on [t0, t1], sampled every dt."""
        ts = t0 + self.s.dt * np.arange(int(math.ceil(max(t1 - t0, 0.0) / self.s.dt)) + 1)
        py = line.at(ts)
        free_y = self.exempt.mask(line, ts, py)
        for o in others:
            po = self.lines[o].at(ts)
            close = np.hypot(*(po - py).T) < self.d
            if np.any(close & ~free_y & ~self.exempt.mask(self.lines[o], ts, po)):
                return False
        return True

    def pull_over(self, y: int, others: list[int], c: Conflict) -> _Fix | None:
        """The quickest pull-over of robot ``y`` out of conflict ``c``, or None.

        For when no wait on the path helps (the path itself lies in the way of
        ``others`` for as long as they need): ``y`` drives, at a candidate wait
        start, straight to a point beside its path (:data:`PULL_RADII` away, the
        segment inside the free space), waits there until ``others`` are past
        and drives back.  Candidates are ranked by the shifts the wait search
        allows, and the best is checked on its real timeline.
        """
        if self.space is None or not self.paths[y].segments:
            return None
        dt, v = self.s.dt, self.robot.v_e
        n_k = int(math.ceil(self.max_wait / dt))
        bounds = self.paths[y].timestamps(self.robot)
        best: _Fix | None = None
        for t_s in self.starts(y, c.t_start):
            k_seg = int(np.clip(np.searchsorted(bounds, t_s, side="right") - 1, 0,
                                len(self.paths[y].segments) - 1))
            if self.paths[y].segments[k_seg].mode is Mode.WAIT:
                t_s = float(bounds[k_seg])  # a pull-over goes before a wait, never into it
            a = self.lines[y].at(np.array([t_s]))[0]
            pts, inside = self.beside(a)
            trips = np.ceil(2.0 * PULL_OFFSET_RADII / v / dt).astype(int)
            limits = self._standing_limits(others, t_s, pts, n_k)
            shifts = _Shifts(self, y, others, t_s, c.t_end)
            for i in np.flatnonzero(inside & (limits >= trips)):
                cap = n_k if best is None else min(n_k, int(best.delay / dt - 1e-9))
                k = shifts.first_free(int(trips[i]), min(int(limits[i]), cap))
                if k is None:
                    continue
                rho = float(PULL_OFFSET_RADII[i])
                fix = _Fix(y, t_s, k * dt - 2.0 * rho / v, (float(pts[i, 0]), float(pts[i, 1])),
                           k * dt)
                trial = Timeline.of(insert_pullover(self.paths[y], self.robot, t_s, pts[i],
                                                    fix.wait), self.robot)
                if self.clear(trial, others, t_s, c.t_end + k * dt + dt):
                    best = fix
        return best

    def beside(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The points :data:`PULL_OFFSETS` from ``a``, and which of them the robot can
        reach in a straight line inside the free space."""
        pts = a + PULL_OFFSETS
        inside = shapely.covers(self.space, shapely.linestrings(
            np.stack([np.broadcast_to(a, pts.shape), pts], axis=1)))
        return pts, inside

    def _standing_limits(self, others: list[int], t_s: float, pts: np.ndarray,
                         n_k: int) -> np.ndarray:
        """Per point, the steps from ``t_s`` before another robot comes within the distance."""
        m = np.arange(n_k + 1)
        cols = t_s + self.s.dt * m
        limits = np.full(len(pts), n_k)
        for o in others:
            lo = self.lines[o]
            po = lo.at(cols)
            ok = ~self.exempt.mask(lo, cols, po)
            if not ok.any():  # parked at a shared start or end all along: in no one's way
                continue
            gap = po[None, ok, :] - pts[:, None, :]
            hit = np.hypot(gap[..., 0], gap[..., 1]) < self.d
            first = np.where(hit.any(axis=1), m[ok][np.argmax(hit, axis=1)] - 1, n_k)
            limits = np.minimum(limits, first)
        return limits

    def conflicts(self) -> list[Conflict]:
        return timed_conflicts(tuple(self.paths), self.robot, distance=self.d, dt=self.s.dt,
                               shared=self.shared, memo=self.memo)


@numba.njit(cache=True)
def _first_clear_shift(pts_y: np.ndarray, rows: np.ndarray, po: np.ndarray, valid: np.ndarray,
                       k_from: int, k0: int, k1: int, d: float) -> int:  # pragma: no cover
    """The first shift k in ``k_from..k1`` at which no row ``rows[i]`` (at ``pts_y[i]``)
    comes within ``d`` (inclusive) of the other robot's sample ``po[rows[i] + k - k0]``
    where that sample is ``valid``; ``k1 + 1`` when there is none.  A shift is
    dropped at its first close pair, and the next shift is tried from the row
    that blocked this one (a team-mate close at one shift is mostly close at
    the next), so a long stretch beside a team-mate costs a few rows per
    blocked shift."""
    n = len(rows)
    start = 0
    for k in range(k_from, k1 + 1):
        clear = True
        for step in range(n):
            i = start + step
            if i >= n:
                i -= n
            j = rows[i] + k - k0
            if valid[j]:
                dx = pts_y[i, 0] - po[j, 0]
                dy = pts_y[i, 1] - po[j, 1]
                if math.sqrt(dx * dx + dy * dy) <= d:
                    clear = False
                    start = i
                    break
        if clear:
            return k
    return k1 + 1


class _Shifts:
    """Clear shifts of one robot's stretch ``[t_s, t_end]`` past ``others``, searched
    as the pull-over search asks for them (answers kept per lower bound)."""

    def __init__(self, search: _Search, y: int, others: list[int], t_s: float,
                 t_end: float) -> None:
        dt = search.s.dt
        line = search.lines[y]
        self.search, self.others, self.t_s = search, others, t_s
        self.n_rows = int(math.ceil(max(t_end - t_s, 0.0) / dt)) + 2
        py = line.at(t_s + dt * np.arange(self.n_rows))
        self.rows = np.flatnonzero(~search.exempt.mask(line, t_s + dt * np.arange(self.n_rows),
                                                       py))
        self.pts = np.ascontiguousarray(py[self.rows]) if len(self.rows) else None
        d = search.d
        self.box = ((py[self.rows].min(axis=0) - d, py[self.rows].max(axis=0) + d)
                    if len(self.rows) else (py[0], py[0]))
        self.known: dict[int, tuple[int, int | None]] = {}  # lo -> (hi searched, answer)

    def first_free(self, lo: int, hi: int) -> int | None:
        """The smallest clear shift in ``[lo, hi]`` [steps], or None."""
        searched, k = self.known.get(lo, (lo - 1, None))
        if k is not None:
            return k if k <= hi else None
        if searched < hi:
            k = self.search.first_clear(self.others, self.t_s, self.n_rows, self.rows,
                                        self.pts, searched + 1, hi, self.box)
            self.known[lo] = (hi, k)
        return k


def deconflict(robots: tuple[RobotPath, ...], robot: RobotParams, *,
               settings: ScheduleSettings | None = None, space: BaseGeometry | None = None
               ) -> tuple[tuple[RobotPath, ...], DeconflictionReport]:
    """The robots' paths with waits inserted so that no two come too close in nominal time.

    Parameters
    ----------
    robots : tuple of RobotPath
    robot : RobotParams
        Speeds (nominal timing) and body (default safety distance).
    settings : ScheduleSettings, optional
    space : shapely geometry, optional
        Where robot centres may go (:attr:`Scenario.centre_space`).  Given, a
        robot that no wait on its path can keep clear may pull over beside it
        (:func:`insert_pullover`); without it, only waits are inserted.

    Returns
    -------
    robots : tuple of RobotPath
        The same geometry, with ``wait`` segments (and explore/transit
        segments split where a wait falls inside them), and, with ``space``,
        pull-overs (a transit out, a wait, the same transit back) and, for a
        robot whose end lies in a team-mate's way, a last transit to a point
        beside its end (:func:`_park`).
    report : DeconflictionReport

    Examples
    --------
    >>> from doublecover.trajectory import Segment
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
    search = _Search(list(robots), robot, s, d, space)
    rounds = _greedy(search, len(robots), s.max_rounds, lookahead=s.lookahead)
    fallback = _priority_fallback(search, len(robots)) if search.conflicts() else 0
    parks = _park(search, len(robots)) if search.conflicts() else 0
    if not any(p.waiting > 0 for p in robots):
        _compact(search)
    out = tuple(search.paths)
    report = DeconflictionReport(
        waiting_s=float(sum(p.waiting for p in out) - sum(p.waiting for p in robots)),
        makespan_before_s=before, makespan_after_s=makespan(out, robot), rounds=rounds,
        fallback_rounds=fallback, unresolved=len(search.conflicts()), distance=d,
        pullovers=search.pulls,
        pullover_length_m=float(sum(p.length for p in out) - sum(p.length for p in robots)),
        parks=parks)
    return out, report


def _options(search: _Search, c: Conflict, *, pull: bool
             ) -> list[tuple[float, float, _Fix]]:
    """Both ways out of conflict ``c``: (makespan after, added time, fix), each yielder
    once, waiting on its path; pull-overs too with ``pull`` or when no wait helps."""
    out = []
    for y in sorted(c.robots, reverse=True):
        partner = c.robots[0] if y == c.robots[1] else c.robots[1]
        fix = search.best_fix(y, [partner], c)
        if fix is not None:
            out.append((_grown(search, fix), fix.added, fix))
    if not out or pull:
        # No wait on the path keeps the two apart: one pulls over beside it.
        for y in sorted(c.robots, reverse=True):
            partner = c.robots[0] if y == c.robots[1] else c.robots[1]
            fix = search.pull_over(y, [partner], c)
            if fix is not None:
                out.append((_grown(search, fix), fix.added, fix))
    return out


def _grown(search: _Search, fix: _Fix) -> float:
    """The makespan after ``fix`` [s]."""
    return max([search.lines[fix.robot].end + fix.added]
               + [ln.end for o, ln in enumerate(search.lines) if o != fix.robot])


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
        options = _options(search, c, pull=lookahead)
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
            fix = search.best_fix(k, list(range(k)), c) or search.pull_over(k, list(range(k)), c)
            if fix is None:
                skip_until = c.t_end
                continue
            search.apply(fix)
            done += 1
    return done


def _park(search: _Search, n: int) -> int:
    """Finished robots driven out of the way; returns how many were parked.

    A path may end where another robot still has to pass: no wait helps, for
    the finished robot never leaves.  For the earliest conflict left, each of
    its robots in turn gets a last transit from its end to a point beside it
    (:data:`PULL_OFFSETS`, the segment inside the free space), and the greedy
    search completes the rest; the trial with the fewest conflicts left, then
    the least makespan, then the shortest trip, is kept when it leaves fewer
    conflicts than before.  At most ``n`` robots are parked.
    """
    parks = 0
    while parks < n and search.space is not None:
        left = search.conflicts()
        if not left:
            break
        best: tuple[tuple[int, float, float], _Search] | None = None
        for y in left[0].robots:
            path = search.paths[y]
            if not path.segments:
                continue
            pts, inside = search.beside(path.segments[-1].xy[-1])
            for i in np.flatnonzero(inside):
                trial = search.copy()
                trial.update(y, append_park(path, pts[i]))
                _greedy(trial, n, ROLLOUT_ROUNDS, lookahead=False)
                key = (len(trial.conflicts()), makespan(tuple(trial.paths), search.robot),
                       float(PULL_OFFSET_RADII[i]))
                if best is None or key < best[0]:
                    best = (key, trial)
        if best is None or best[0][0] >= len(left):
            break
        search.paths, search.lines, search.pulls = best[1].paths, best[1].lines, best[1].pulls
        parks += 1
    return parks


def _compact(search: _Search, sweeps: int = 2) -> None:
    """Shorten the inserted waits as far as they stay needed.

    A wait chosen for an early conflict may be longer than the plan needs
    once later conflicts have been resolved (another robot waited too, or
    pulled over).  Robot by robot, the latest-finishing first, each wait is
    cut to the shortest duration (a step grid of dt, found by bisection and
    checked on the whole team) that leaves no more close approaches than
    before.  Only waits shrink: the geometry is unchanged and time only
    drops back towards the input's.
    """
    dt = search.s.dt
    base = len(search.conflicts())
    for _ in range(sweeps):
        changed = False
        for i in sorted(range(len(search.paths)), key=lambda r: -search.lines[r].end):
            j = 0
            while j < len(search.paths[i].segments):
                seg = search.paths[i].segments[j]
                if seg.mode is Mode.WAIT and seg.wait > 1e-9:
                    changed |= _shorten(search, i, j, base, dt)
                j += 1
        if not changed:
            break
    for i, path in enumerate(search.paths):
        kept = tuple(g for g in path.segments if g.mode is not Mode.WAIT or g.wait > 1e-9)
        if len(kept) < len(path.segments):
            search.update(i, RobotPath(kept))


def _shorten(search: _Search, i: int, j: int, base: int, dt: float) -> bool:
    """Cut wait ``j`` of robot ``i`` to the shortest duration that keeps ``base`` close
    approaches at most; True when it got shorter."""
    path = search.paths[i]
    full = path.segments[j].wait

    def trial(w: float) -> RobotPath:
        segs = list(path.segments)
        segs[j] = replace(segs[j], wait=w)
        return RobotPath(tuple(segs))

    def ok(w: float) -> bool:
        search.update(i, trial(w))
        good = len(search.conflicts()) <= base
        search.update(i, path)
        return good

    n = int(math.floor(full / dt + 1e-9))  # whole steps that could go
    if n == 0:
        return False
    if ok(max(full - n * dt, 0.0)):
        cut = n
    else:
        lo, hi = 0, n - 1  # cutting lo steps is fine (0: no change)
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if ok(full - mid * dt):
                lo = mid
            else:
                hi = mid - 1
        cut = lo
    if cut == 0:
        return False
    search.update(i, trial(max(full - cut * dt, 0.0)))
    return True
