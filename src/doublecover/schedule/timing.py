"""Nominal timing of a plan and close approaches in time (the conflicts to remove)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath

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
        Longest single wait tried [s]; None: all robots' times added up plus
        60 s (enough to let every other robot finish first).
    lookahead : bool
        Judge each choice of yielder by completing the deconfliction greedily
        with it (both orders tried to the end); else by its own wait only.
    leads : tuple of float
        How long before a conflict a yielding robot may stop [s] (candidates;
        a later departure, a wait at t = 0, is always tried too).
    """

    dt: float = 0.1
    safety_distance: float | None = None
    margin: float = 0.03
    max_rounds: int = 100
    max_wait: float | None = None
    leads: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
    lookahead: bool = True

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
    pullovers : int
        Waits beside the path (a robot drove off its path to let others pass).
    pullover_length_m : float
        Path length the pull-overs added, there and back [m].
    parks : int
        Robots that, once finished, drive to a point beside their end (their
        end lay in another robot's way, where no wait helps); their trips
        count in ``pullover_length_m``.
    """

    waiting_s: float
    makespan_before_s: float
    makespan_after_s: float
    rounds: int
    fallback_rounds: int
    unresolved: int
    distance: float
    pullovers: int = 0
    pullover_length_m: float = 0.0
    parks: int = 0

    def to_dict(self) -> dict[str, float | int]:
        return {"waiting_s": self.waiting_s, "makespan_before_s": self.makespan_before_s,
                "makespan_after_s": self.makespan_after_s, "rounds": self.rounds,
                "fallback_rounds": self.fallback_rounds, "unresolved": self.unresolved,
                "distance_m": self.distance, "pullovers": self.pullovers,
                "pullover_length_m": self.pullover_length_m, "parks": self.parks}


def schedule_safety_distance(robot: RobotParams) -> float:
    """The simulator's default safety distance for ``robot`` [m].

    >>> round(schedule_safety_distance(RobotParams()), 3)
    0.467
    """
    # Imported here: the control package's __init__ loads the simulator, which
    # loads these gates; a module-level import would close that loop at run time.
    from doublecover.control.avoidance import default_safety_distance
    from doublecover.control.model import OmniRobotModel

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
        segs = path.segments
        if not segs:
            return cls(np.zeros(1), np.zeros((1, 2)), 0.0, 0.0)
        xy = np.vstack([seg.xy for seg in segs])
        counts = np.array([len(seg.xy) for seg in segs], dtype=np.int64)
        waits = np.array([seg.wait if seg.mode is Mode.WAIT else -1.0 for seg in segs])
        speeds = np.array([seg.speed(robot) for seg in segs])
        t, dep, arr = _knot_times(xy, counts, waits, speeds)
        return cls(t, xy, dep, arr)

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


@numba.njit(cache=True)
def _knot_times(xy: np.ndarray, counts: np.ndarray, waits: np.ndarray, speeds: np.ndarray
                ) -> tuple[np.ndarray, float, float]:  # pragma: no cover - compiled
    """Knot times of segments laid end to end (``waits`` < 0: a driven segment), and the
    first and last moving instants.

    Each driven segment's times are its running arc length over its speed from the
    segment's start (the sums in order, as ``np.cumsum`` adds them), a wait's are 0 and
    its duration; a segment starts when the one before ends.
    """
    t = np.empty(len(xy))
    t0 = 0.0
    dep = arr = -1.0
    at = 0
    for k in range(len(counts)):
        n = counts[k]
        if waits[k] >= 0.0:
            t[at] = t0 + 0.0
            t[at + 1] = t0 + waits[k]
            t0 += waits[k]
        else:
            acc = 0.0
            t[at] = t0 + 0.0 / speeds[k]
            for i in range(1, n):
                dx = xy[at + i, 0] - xy[at + i - 1, 0]
                dy = xy[at + i, 1] - xy[at + i - 1, 1]
                acc += np.sqrt(dx * dx + dy * dy)
                t[at + i] = t0 + acc / speeds[k]
            end = acc / speeds[k]
            if acc > 0.0:
                if dep < 0.0:
                    dep = t0
                arr = t0 + end
            t0 += end
        at += n
    if dep < 0.0:
        dep = arr = t0
    return t, dep, arr


def timelines(plan_robots: tuple[RobotPath, ...], robot: RobotParams) -> list[Timeline]:
    return [Timeline.of(p, robot) for p in plan_robots]


def makespan(robots: tuple[RobotPath, ...], robot: RobotParams) -> float:
    """Slowest robot's nominal finishing time, waits included [s]."""
    return max((p.duration(robot) for p in robots), default=0.0)


def depot_points(robots: tuple[RobotPath, ...], d: float) -> np.ndarray:
    """Shared start points and shared end points (two or more closer than ``d``), (M, 2).

    The starts that have another start closer than ``d``, in robot order, then the
    ends likewise.  Candidate pairs come from a k-d tree (200 robots: 80,000
    distances in Python before), each confirmed by the exact ``hypot < d``.
    """
    from scipy.spatial import cKDTree

    out = []
    for pts in ([p.segments[0].xy[0] for p in robots if p.segments],
                [p.segments[-1].xy[-1] for p in robots if p.segments]):
        if len(pts) < 2:
            continue
        xy = np.asarray(pts, dtype=float)
        pairs = cKDTree(xy).query_pairs(d * (1.0 + 1e-9) + 1e-12, output_type="ndarray")
        gap = xy[pairs[:, 0]] - xy[pairs[:, 1]]
        pairs = pairs[np.hypot(gap[:, 0], gap[:, 1]) < d]
        shared = np.zeros(len(xy), dtype=bool)
        shared[pairs.ravel()] = True
        out += [pts[i] for i in np.flatnonzero(shared)]
    return np.array(out).reshape(-1, 2)


class Exempt:
    """Which samples of a robot are parked at a depot (and so conflict with no one)."""

    def __init__(self, depots: np.ndarray) -> None:
        self.depots = depots

    def mask(self, line: Timeline, times: np.ndarray, pos: np.ndarray) -> np.ndarray:
        out = np.zeros(len(times), dtype=bool)
        if len(self.depots) == 0:
            return out
        parked = np.flatnonzero(line.parked(times))
        if len(parked):
            # A parked robot stands at its start or its end: measure each run of equal
            # points once (200 robots on a small site: 145 of 219 s went here).
            pts = pos[parked]
            new = np.concatenate([[True], np.any(pts[1:] != pts[:-1], axis=1)])
            gap = pts[new][:, None, :] - self.depots[None]
            at = np.min(np.hypot(gap[..., 0], gap[..., 1]), axis=1) <= _AT_DEPOT
            out[parked] = at[np.cumsum(new) - 1]
        return out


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
                    distance: float, dt: float = 0.1, shared: float | None = None,
                    memo: ConflictMemo | None = None) -> list[Conflict]:
    """Every close approach (a run of samples closer than ``distance``), by start time.

    A robot parked at a shared start or end (:func:`depot_points`: two or more
    closer than ``shared``, default ``distance``) conflicts with no one.  A
    deconfliction that keeps a margin above the safety distance passes the safety
    distance itself as ``shared``, so that it exempts exactly the points the
    plan's ``conflicts_timed`` metric exempts.

    ``memo`` (one per sequence of calls, e.g. a deconfliction's search) keeps each
    robot's samples and each pair's approaches for the paths it has seen: a call
    that changed one robot's path measures only that robot's pairs again.  The
    result is the same with or without it.

    Examples
    --------
    >>> from doublecover.trajectory import Segment
    >>> a = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),))
    >>> b = RobotPath((Segment(Mode.EXPLORE, [(1, 0), (0, 0)]),))
    >>> [(c.robots, round(c.t_start, 1)) for c in timed_conflicts((a, b), RobotParams(),
    ...                                                           distance=0.45)]
    [((0, 1), 2.8)]
    """
    grid = _grid(robots, robot, dt)
    depots = depot_points(robots, distance if shared is None else shared)
    memo = ConflictMemo() if memo is None else memo
    memo.settle((len(grid), dt, distance, robot, depots.tobytes()))
    exempt = Exempt(depots)
    samples = [memo.samples(p, robot, grid, exempt) for p in robots]
    memo.keep(robots)
    # A window where the two robots' boxes are farther apart than ``distance`` (with
    # a margin above rounding) holds no close sample: only the others are measured.
    far = distance * (1.0 + 1e-9) + 1e-12
    out = []
    for i in range(len(robots)):
        for j in range(i + 1, len(robots)):
            if not robots[i].segments or not robots[j].segments:
                continue
            key = (i, j, id(robots[i]), id(robots[j]))
            found = memo.pairs.get(key)
            if found is None:
                found = memo.pairs[key] = _pair_conflicts(i, j, samples[i], samples[j], grid,
                                                          distance, far)
            out += found
    return sorted(out, key=lambda c: (c.t_start, c.robots))


class ConflictMemo:
    """What :func:`timed_conflicts` measured, by path identity, for one setting.

    A setting is the sample grid, the distance, the robot and the exempt depot
    points: when a call's setting differs from the last one, everything is
    measured afresh.  Each entry holds its path, so the path's ``id`` is not
    reused while the entry lives.
    """

    def __init__(self) -> None:
        self.setting: tuple[object, ...] | None = None
        self.robots: dict[int, tuple[RobotPath, tuple[np.ndarray, ...]]] = {}
        self.pairs: dict[tuple[int, int, int, int], list[Conflict]] = {}

    def settle(self, setting: tuple[object, ...]) -> None:
        if setting != self.setting:
            self.setting, self.robots, self.pairs = setting, {}, {}

    def samples(self, path: RobotPath, robot: RobotParams, grid: np.ndarray,
                exempt: Exempt) -> tuple[np.ndarray, ...]:
        """Positions, exempt mask and window boxes of ``path`` on ``grid``."""
        hit = self.robots.get(id(path))
        if hit is None:
            line = Timeline.of(path, robot)
            pos = line.at(grid)
            hit = self.robots[id(path)] = (path, (pos, exempt.mask(line, grid, pos),
                                                  *_window_boxes(pos)))
        return hit[1]

    def keep(self, robots: tuple[RobotPath, ...]) -> None:
        """Forget paths not in ``robots`` once they outnumber the team (bounded memory)."""
        if len(self.robots) > 2 * len(robots):
            ids = {id(p) for p in robots}
            self.robots = {k: v for k, v in self.robots.items() if k in ids}
            self.pairs = {k: v for k, v in self.pairs.items() if k[2] in ids and k[3] in ids}


def _pair_conflicts(i: int, j: int, a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...],
                    grid: np.ndarray, distance: float, far: float) -> list[Conflict]:
    """Close approaches of robots i and j from their :meth:`ConflictMemo.samples`."""
    (pos_i, free_i, lo_i, hi_i), (pos_j, free_j, lo_j, hi_j) = a, b
    gap = np.maximum(lo_j - hi_i, lo_i - hi_j).max(axis=1)
    near = np.flatnonzero(gap <= far)
    if not len(near):
        return []
    at = (near[:, None] * _WINDOW + np.arange(_WINDOW)).ravel()
    at = at[at < len(grid)]
    dist = np.full(len(grid), np.inf)
    dist[at] = np.linalg.norm(pos_i[at] - pos_j[at], axis=1)
    close = (dist < distance) & ~free_i & ~free_j
    return [Conflict((i, j), float(grid[s]), float(grid[e - 1]), float(dist[s:e].min()))
            for s, e in _runs(close)]


#: Samples per window of :func:`timed_conflicts`' pair filter.
_WINDOW = 256


def _window_boxes(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes (lower, upper corners) of ``pos`` in windows of :data:`_WINDOW` samples."""
    n = max(1, -(-len(pos) // _WINDOW))
    pad = np.concatenate([pos, np.repeat(pos[-1:], n * _WINDOW - len(pos), axis=0)])
    win = pad.reshape(n, _WINDOW, 2)
    return win.min(axis=1), win.max(axis=1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges of the True runs of ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))
