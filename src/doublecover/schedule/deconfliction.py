"""Deconfliction: waits that keep every two robots apart in nominal time."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry.base import BaseGeometry

from doublecover.scenario import RobotParams
from doublecover.schedule.edits import insert_pullover, insert_wait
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
                 distance: float, depots: np.ndarray, space: BaseGeometry | None = None) -> None:
        self.paths = paths
        self.space = space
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
        """Smallest number of steps robot ``y`` waits at ``t_s`` to pass ``t_end`` clear.

        Shifts are searched in growing windows (most waits are short), and in
        each window only the other robots' samples within the safety distance
        of the box around ``y``'s stretch are compared, with a k-d tree.
        """
        dt = self.s.dt
        line = self.lines[y]
        n_rows = int(math.ceil(max(t_end - t_s, 0.0) / dt)) + 2
        n_k = int(math.ceil(self.max_wait / dt))
        taus = t_s + dt * np.arange(n_rows)
        py = line.at(taus)
        rows = np.flatnonzero(~self.exempt.mask(line, taus, py))
        # A wait before departure keeps the robot parked (at a depot: conflict-free).
        wait_free = bool(self.exempt.mask(line, np.array([min(t_s, line.departure - 1.0)]),
                                          py[:1])[0]) if t_s <= line.departure \
            else len(rows) == 0 or rows[0] != 0
        lo_box = py[rows].min(axis=0) - self.d if len(rows) else py[0]
        hi_box = py[rows].max(axis=0) + self.d if len(rows) else py[0]
        tree_y = cKDTree(py[rows]) if len(rows) else None
        if not wait_free:
            # Standing at the wait point: no wait lasts until another robot comes by.
            n_k = min(n_k, self._standing_limit(others, t_s, py[0], n_k))
        k0, width = 1, SHIFT_WINDOW
        while k0 <= n_k:
            k1 = min(n_k, k0 + width - 1)
            bad = self._window_bad(others, t_s, n_rows, rows, tree_y, k0, k1, (lo_box, hi_box))
            ok = np.flatnonzero(~bad)
            if len(ok):
                return k0 + int(ok[0])
            k0, width = k1 + 1, 2 * width
        return None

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

    def _window_bad(self, others: list[int], t_s: float, n_rows: int, rows: np.ndarray,
                    tree_y: cKDTree | None, k0: int, k1: int,
                    box: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Which shifts k0..k1 (steps) bring robot ``y``'s stretch too close to ``others``."""
        bad = np.zeros(k1 - k0 + 1, dtype=bool)
        if tree_y is None:
            return bad
        # Columns m: another robot at t_s + m dt; row r meets column m after a shift m - r.
        m = np.arange(k0, n_rows + k1)
        cols = t_s + self.s.dt * m
        for o in others:
            lo = self.lines[o]
            po = lo.at(cols)
            inside = ~self.exempt.mask(lo, cols, po) & np.all((po >= box[0]) & (po <= box[1]),
                                                              axis=1)
            cand = np.flatnonzero(inside)
            if len(cand):
                near = tree_y.sparse_distance_matrix(cKDTree(po[cand]), self.d - 1e-12,
                                                     output_type="ndarray")
                k = m[cand[near["j"]]] - rows[near["i"]]
                bad[k[(k >= k0) & (k <= k1)] - k0] = True
        return bad

    def best_fix(self, y: int, others: list[int], c: Conflict) -> _Fix | None:
        best: _Fix | None = None
        for t_s in self.starts(y, c.t_start):
            k = self.shift(y, others, t_s, c.t_end)
            if k is not None and (best is None or k * self.s.dt < best.wait - 1e-9):
                best = _Fix(y, t_s, k * self.s.dt)
        return best

    def apply(self, fix: _Fix) -> None:
        path = self.paths[fix.robot]
        if fix.point is None:
            self.update(fix.robot, insert_wait(path, self.robot, fix.at, fix.wait))
        else:
            self.update(fix.robot, insert_pullover(path, self.robot, fix.at, fix.point, fix.wait))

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
        best: _Fix | None = None
        bounds = self.paths[y].timestamps(self.robot)
        for t_s in self.starts(y, c.t_start):
            k_seg = int(np.clip(np.searchsorted(bounds, t_s, side="right") - 1, 0,
                                len(self.paths[y].segments) - 1))
            if self.paths[y].segments[k_seg].mode is Mode.WAIT:
                t_s = float(bounds[k_seg])  # a pull-over goes before a wait, never into it
            a = self.lines[y].at(np.array([t_s]))[0]
            pts = a + PULL_OFFSETS
            ok = shapely.covers(self.space, shapely.linestrings(
                np.stack([np.broadcast_to(a, pts.shape), pts], axis=1)))
            for p, rho in zip(pts[ok], PULL_OFFSET_RADII[ok], strict=True):
                trip = int(math.ceil(2.0 * rho / v / dt))  # steps there and back
                k = self._pull_shift(y, others, t_s, c.t_end, p, trip)
                if k is None or (best is not None and k * dt >= best.delay - 1e-9):
                    continue
                fix = _Fix(y, t_s, k * dt - 2.0 * rho / v, (float(p[0]), float(p[1])), k * dt)
                trial = Timeline.of(insert_pullover(self.paths[y], self.robot, t_s, p, fix.wait),
                                    self.robot)
                if self.clear(trial, others, t_s, c.t_end + k * dt + dt):
                    best = fix
        return best

    def _pull_shift(self, y: int, others: list[int], t_s: float, t_end: float, p: np.ndarray,
                    trip: int) -> int | None:
        """Smallest shift [steps] of ``y``'s stretch from ``t_s`` that is clear, with ``y``
        standing at ``p`` meanwhile (at least ``trip`` steps, for the drive)."""
        dt = self.s.dt
        line = self.lines[y]
        if not self.clear(Timeline(np.array([t_s, t_s + 1.0]), np.vstack([p, p]), t_s, t_s),
                          others, t_s, t_s + trip * dt):
            return None
        n_k = min(int(math.ceil(self.max_wait / dt)),
                  trip + self._standing_limit(others, t_s + trip * dt, p,
                                              int(math.ceil(self.max_wait / dt))))
        n_rows = int(math.ceil(max(t_end - t_s, 0.0) / dt)) + 2
        taus = t_s + dt * np.arange(n_rows)
        py = line.at(taus)
        rows = np.flatnonzero(~self.exempt.mask(line, taus, py))
        if len(rows) == 0:
            return trip if trip <= n_k else None
        box = (py[rows].min(axis=0) - self.d, py[rows].max(axis=0) + self.d)
        k0, width = trip, SHIFT_WINDOW
        tree = cKDTree(py[rows])
        while k0 <= n_k:
            k1 = min(n_k, k0 + width - 1)
            ok = np.flatnonzero(~self._window_bad(others, t_s, n_rows, rows, tree, k0, k1, box))
            if len(ok):
                return k0 + int(ok[0])
            k0, width = k1 + 1, 2 * width
        return None

    def conflicts(self) -> list[Conflict]:
        return timed_conflicts(tuple(self.paths), self.robot, distance=self.d, dt=self.s.dt)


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
        pull-overs (a transit out, a wait, the same transit back).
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
    search = _Search(list(robots), robot, s, d, depot_points(robots, d), space)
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
            out.append((_grown(search, fix), fix.added, fix))
    if not out:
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
            fix = search.best_fix(k, list(range(k)), c) or search.pull_over(k, list(range(k)), c)
            if fix is None:
                skip_until = c.t_end
                continue
            search.apply(fix)
            done += 1
    return done
