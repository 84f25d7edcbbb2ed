"""Timed schedules: nominal timing, close approaches in time, and deconfliction.

A pipeline stage after the split (DESIGN, issue 9 part 3).  Every robot
starts at t = 0 and drives its segments back to back at their nominal speeds
(explore and transit at v_e, service at v_s, a ``wait`` segment stands still
for its duration), so a plan fixes where each robot is at every time.  Two
robots *conflict* when, at the same nominal time, their centres are closer
than the safety distance (by default the simulator's,
:func:`doublecover.control.avoidance.default_safety_distance`, so that plan
and simulation agree).

:func:`deconflict` removes every conflict by inserting waits: for the
earliest remaining conflict it tries both robots as the one that yields (a
wait before the conflicting stretch, at the latest of a few candidate
points, never inside a service pass), keeps the choice with the least
makespan, and repeats.  A round cap bounds the loop; after it a fallback in
priority order (robot 0 never waits for a later robot) runs, and anything
still unresolved is reported, never hidden.

Robots parked at a shared start (a depot: start points closer than the
safety distance) before they depart, or back at it after they arrive, do not
conflict: the depot is assumed to have room for the fleet.

:func:`sample_schedule` samples the trajectories for ``schedule.csv``;
:func:`progress_gates` derives, for the simulator, the order in which robots
must pass the places they share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from doublecover.control.avoidance import default_safety_distance
from doublecover.control.model import OmniRobotModel
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, Plan, RobotPath, Segment

#: Columns of ``schedule.csv``.
SCHEDULE_COLUMNS = ("robot", "t", "x", "y", "heading", "mode", "nozzle", "speed")

#: Tolerance of "standing at the depot point" [m].
_AT_DEPOT = 1e-6


@dataclass(frozen=True)
class ScheduleSettings:
    """How schedules are sampled and deconflicted.

    Attributes
    ----------
    dt : float
        Sampling step of schedule.csv and of the conflict search [s].
    safety_distance : float or None
        Smallest allowed centre distance [m]; None: the simulator's default
        for the robot (:func:`schedule_safety_distance`).
    margin : float
        Extra distance the deconfliction keeps on top of it [m] (room for
        tracking errors in closed loop); conflicts are counted without it.
    max_rounds : int
        Rounds of the both-orders search before the priority fallback.
    max_wait : float or None
        Longest single wait tried [s]; None: the plan's makespan plus 60 s.
    leads : tuple of float
        How long before a conflict a yielding robot may stop [s] (candidates).
    """

    dt: float = 0.1
    safety_distance: float | None = None
    margin: float = 0.03
    max_rounds: int = 400
    max_wait: float | None = None
    leads: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InvalidScenarioError(f"schedule dt must be a positive number, got {self.dt}")
        if self.safety_distance is not None and not (
                math.isfinite(self.safety_distance) and self.safety_distance > 0):
            raise InvalidScenarioError(
                f"safety distance must be a positive number of metres, got {self.safety_distance}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise InvalidScenarioError(f"schedule margin must be >= 0, got {self.margin}")
        if self.max_rounds < 0:
            raise InvalidScenarioError(f"max_rounds must be >= 0, got {self.max_rounds}")

    def distance(self, robot: RobotParams) -> float:
        """The safety distance for ``robot`` [m]."""
        if self.safety_distance is not None:
            return float(self.safety_distance)
        return schedule_safety_distance(robot)


def schedule_safety_distance(robot: RobotParams) -> float:
    """The simulator's default safety distance for ``robot`` [m].

    >>> round(schedule_safety_distance(RobotParams()), 3)
    0.467
    """
    return default_safety_distance(OmniRobotModel.from_params(robot))


# ------------------------------------------------------------------ timing

@dataclass(frozen=True)
class Timeline:
    """One robot's nominal trajectory as time-stamped knots.

    Attributes
    ----------
    t : (K,) float array [s]
        Non-decreasing knot times, from 0.
    xy : (K, 2) float array [m]
        Robot centre at each knot; linear in between, held after the end.
    departure, arrival : float
        When the robot first moves and when it stops for good [s].
    """

    t: np.ndarray
    xy: np.ndarray
    departure: float
    arrival: float

    @classmethod
    def of(cls, path: RobotPath, robot: RobotParams) -> Timeline:
        ts, pts = [], []
        t0 = 0.0
        moving: list[tuple[float, float]] = []
        for seg in path.segments:
            if seg.mode is Mode.WAIT:
                t_seg = np.array([0.0, seg.wait])
            else:
                step = np.linalg.norm(np.diff(seg.xy, axis=0), axis=1)
                t_seg = np.concatenate([[0.0], np.cumsum(step)]) / seg.speed(robot)
                if seg.length > 0:
                    moving.append((t0, t0 + float(t_seg[-1])))
            ts.append(t0 + t_seg)
            pts.append(seg.xy)
            t0 += float(t_seg[-1])
        if not ts:
            return cls(np.zeros(1), np.zeros((1, 2)), 0.0, 0.0)
        dep = moving[0][0] if moving else t0
        arr = moving[-1][1] if moving else t0
        return cls(np.concatenate(ts), np.vstack(pts), dep, arr)

    @property
    def end(self) -> float:
        """Finishing time [s]."""
        return float(self.t[-1])

    def at(self, times: np.ndarray) -> np.ndarray:
        """Positions at ``times`` (T,), (T, 2) [m]."""
        times = np.asarray(times, dtype=float)
        return np.column_stack([np.interp(times, self.t, self.xy[:, 0]),
                                np.interp(times, self.t, self.xy[:, 1])])

    def parked(self, times: np.ndarray) -> np.ndarray:
        """Before departure or after arrival, (T,) bool."""
        times = np.asarray(times, dtype=float)
        return (times < self.departure) | (times >= self.arrival)


def timelines(plan_robots: tuple[RobotPath, ...], robot: RobotParams) -> list[Timeline]:
    return [Timeline.of(p, robot) for p in plan_robots]


def makespan(robots: tuple[RobotPath, ...], robot: RobotParams) -> float:
    """Slowest robot's nominal finishing time, waits included [s]."""
    return max((p.duration(robot) for p in robots), default=0.0)


def _depot_points(robots: tuple[RobotPath, ...], d: float) -> np.ndarray:
    """Start points shared by two or more robots (closer than ``d``), (M, 2)."""
    starts = [p.segments[0].xy[0] for p in robots if p.segments]
    shared = [s for i, s in enumerate(starts)
              if any(j != i and np.hypot(*(s - o)) < d for j, o in enumerate(starts))]
    return np.array(shared).reshape(-1, 2)


class _Exempt:
    """Which samples of a robot are parked at a depot (and so conflict with no one)."""

    def __init__(self, depots: np.ndarray) -> None:
        self.depots = depots

    def mask(self, line: Timeline, times: np.ndarray, pos: np.ndarray) -> np.ndarray:
        if len(self.depots) == 0:
            return np.zeros(len(times), dtype=bool)
        near = np.min(np.linalg.norm(pos[:, None, :] - self.depots[None], axis=2), axis=1)
        return line.parked(times) & (near <= _AT_DEPOT)


# --------------------------------------------------------------- conflicts

@dataclass(frozen=True)
class Conflict:
    """One close approach in nominal time.

    Attributes
    ----------
    robots : (int, int)
        The two robots, lower index first.
    t_start, t_end : float
        First and last sample of the approach [s].
    min_distance : float
        Closest centre distance during it [m].
    """

    robots: tuple[int, int]
    t_start: float
    t_end: float
    min_distance: float


def _grid(robots: tuple[RobotPath, ...], robot: RobotParams, dt: float) -> np.ndarray:
    span = makespan(robots, robot)
    return np.arange(int(math.ceil(span / dt)) + 1) * dt


def timed_conflicts(robots: tuple[RobotPath, ...], robot: RobotParams, *,
                    distance: float, dt: float = 0.1) -> list[Conflict]:
    """Every close approach (a run of samples closer than ``distance``), by start time.

    Examples
    --------
    >>> a = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),))
    >>> b = RobotPath((Segment(Mode.EXPLORE, [(1, 0), (0, 0)]),))
    >>> [(c.robots, round(c.t_start, 1)) for c in timed_conflicts((a, b), RobotParams(),
    ...                                                           distance=0.45)]
    [((0, 1), 2.8)]
    """
    lines = timelines(robots, robot)
    grid = _grid(robots, robot, dt)
    exempt = _Exempt(_depot_points(robots, distance))
    pos = [ln.at(grid) for ln in lines]
    free = [exempt.mask(ln, grid, p) for ln, p in zip(lines, pos, strict=True)]
    out = []
    for i in range(len(robots)):
        for j in range(i + 1, len(robots)):
            if not robots[i].segments or not robots[j].segments:
                continue
            dist = np.linalg.norm(pos[i] - pos[j], axis=1)
            close = (dist < distance) & ~free[i] & ~free[j]
            for a, b in _runs(close):
                out.append(Conflict((i, j), float(grid[a]), float(grid[b - 1]),
                                    float(dist[a:b].min())))
    return sorted(out, key=lambda c: (c.t_start, c.robots))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges of the True runs of ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


# ------------------------------------------------------------ deconfliction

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
        self.exempt = _Exempt(depots)
        span = makespan(tuple(paths), robot)
        self.max_wait = settings.max_wait if settings.max_wait is not None else span + 60.0
        self.lines = timelines(tuple(paths), robot)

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
        bad = np.zeros(n_k + 1, dtype=bool)
        for o in others:
            lo = self.lines[o]
            po = lo.at(cols)
            o_free = self.exempt.mask(lo, cols, po)
            dist = np.linalg.norm(py[:, None, :] - po[None, :, :], axis=2)
            close = (dist < self.d) & ~y_free[:, None] & ~o_free[None, :]
            for r in np.flatnonzero(close.any(axis=1)):
                bad |= close[r, r:r + n_k + 1]
            if not y_free[0]:
                # Standing at p0 during the wait: every sample before the shift counts.
                hit = (np.linalg.norm(po - p0, axis=1) < self.d) & ~o_free
                seen = np.concatenate([[False], np.cumsum(hit[:n_k]) > 0])
                bad |= seen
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
    search = _Search(list(robots), robot, s, d, _depot_points(robots, s.distance(robot)))
    rounds = 0
    while rounds < s.max_rounds:
        found = search.conflicts()
        if not found:
            break
        c = found[0]
        options = []
        for y in sorted(c.robots, reverse=True):
            others = [o for o in range(len(robots)) if o != y]
            fix = search.best_fix(y, others, c)
            if fix is not None:
                grown = max([search.lines[y].end + fix.wait]
                            + [ln.end for o, ln in enumerate(search.lines) if o != y])
                options.append((grown, fix.wait, fix))
        if not options:
            break
        search.apply(min(options, key=lambda o: (o[0], o[1]))[2])
        rounds += 1
    fallback = _priority_fallback(search, len(robots)) if search.conflicts() else 0
    out = tuple(search.paths)
    report = DeconflictionReport(
        waiting_s=float(sum(p.waiting for p in out) - sum(p.waiting for p in robots)),
        makespan_before_s=before, makespan_after_s=makespan(out, robot), rounds=rounds,
        fallback_rounds=fallback, unresolved=len(search.conflicts()), distance=d)
    return out, report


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


# ----------------------------------------------------------------- sampling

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
        lines = [",".join(SCHEDULE_COLUMNS)]
        for r, t, x, y, h, m, n, v in zip(self.robot, self.t, self.x, self.y, self.heading,
                                          self.mode, self.nozzle, self.speed, strict=True):
            lines.append(f"{r},{t:.3f},{x:.6f},{y:.6f},{h:.6f},{m},{'on' if n else 'off'},"
                         f"{v:.4f}")
        return "\n".join(lines) + "\n"


def _robot_rows(path: RobotPath, robot: RobotParams, dt: float) -> dict[str, np.ndarray]:
    line = Timeline.of(path, robot)
    bounds = path.timestamps(robot)
    end = float(bounds[-1])
    times = np.unique(np.round(np.concatenate([np.arange(0.0, end, dt), bounds]), 9))
    k = np.clip(np.searchsorted(bounds, times, side="right") - 1, 0, len(path.segments) - 1)
    segs = path.segments
    mode = np.array([segs[i].mode.value for i in k])
    speed = np.array([segs[i].speed(robot) for i in k])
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
    cols = {c: np.concatenate([rows[c] for _, rows in parts])
            for c in ("t", "x", "y", "heading", "mode", "nozzle", "speed")}
    rid = np.concatenate([np.full(len(rows["t"]), i) for i, rows in parts])
    return Schedule(rid, **cols)
