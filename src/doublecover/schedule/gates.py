"""Progress gates: the order in which robots pass the places they share.

In closed loop robots fall behind their nominal timing by different amounts
(alignment, tracking), so waits alone no longer keep them apart.  The
schedule still fixes an order: where robot ``i`` comes within the gate
distance of robot ``j``'s position at nominal time ``tau``, and did so
nominally earlier (at ``b <= tau - lookahead``), ``j`` must not reach
``tau`` before ``i`` is past ``b``.  Every requirement points to a strictly
earlier nominal time, so the robot with the least progress is never held
and gates cannot deadlock (the argument of action-dependency graphs,
Hoenig et al., RA-L 2019).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from doublecover.params import RobotParams
from doublecover.schedule.timing import Exempt, Timeline, depot_points, schedule_safety_distance
from doublecover.trajectory import Mode, Plan, RobotPath

#: Progress within this of a needed nominal time counts as past it [s] (grid times
#: such as ``46 * 0.1 - 0.5`` land a hair above the progress they were built from).
_PAST_TOL = 1e-6


@dataclass(frozen=True)
class ProgressGates:
    """Per robot, the progress every other robot needs before it may go on.

    Attributes
    ----------
    dt : float
        Step of the nominal-time grid [s].
    lookahead : float
        A robot at progress ``tau`` checks the gate of ``tau + lookahead`` [s].
    required : tuple of (N, K_j) float arrays [s]
        ``required[j][i, k]``: robot ``i`` must be past this nominal time
        before robot ``j`` reaches ``k dt`` (-inf: no requirement);
        non-decreasing in ``k``.
    """

    dt: float
    lookahead: float
    required: tuple[np.ndarray, ...]

    def needs(self, j: int, progress: float) -> np.ndarray:
        """What robot ``j`` at nominal progress ``progress`` [s] needs, (N,) [s].

        The gate of the last grid time at or before ``progress + lookahead``, so
        every need is at most ``progress`` itself (a later grid time could ask
        for up to ``dt`` more: two robots side by side then each waited for the
        other, a deadlock seen on the lawnmower's U80 plan).
        """
        req = self.required[j]
        if req.shape[1] == 0:
            return np.full(req.shape[0], -math.inf)
        k = min(int(math.floor((progress + self.lookahead) / self.dt + 1e-9)), req.shape[1] - 1)
        return req[:, max(k, 0)]

    def allows(self, j: int, progress: np.ndarray, own: float | None = None) -> bool:
        """Robot ``j`` may advance, given every robot's progress (N,) [s] (inf: done).

        ``own`` replaces ``progress[j]`` as robot ``j``'s own progress.  A robot
        that has reached the nominal time it is needed past counts as past it.
        """
        need = self.needs(j, float(progress[j] if own is None else own))
        others = np.arange(len(need)) != j
        return bool(np.all(progress[others] >= need[others] - _PAST_TOL))


def progress_gates(plan: Plan, *, distance: float | None = None, margin: float = 0.05,
                   dt: float = 0.1, lookahead: float = 0.6,
                   overshoot: float | None = None) -> ProgressGates:
    """The gates of a (deconflicted) plan.

    Parameters
    ----------
    plan : Plan
    distance : float, optional
        Safety distance [m]; default the simulator's for the plan's robot.
    margin : float
        Added to it for the gates [m] (room for tracking errors).
    dt : float
        Nominal-time grid [s].
    lookahead : float
        Gate look-ahead [s]; also the least nominal time between two robots'
        visits that is ordered.
    overshoot : float, optional
        How far a robot's body may be from its nozzle on a service pass [m]
        (the nozzle offset D, the default): the plan's service path is the
        nozzle's, so a service sample is near another when closer than the
        distance plus this, and the places the body reaches driving on past a
        pass's end count as visited at the pass's end.  0: none.

    Examples
    --------
    >>> from doublecover.scenario import CrackNetwork, Scenario
    >>> from doublecover.trajectory import Mode, RobotPath, Segment
    >>> sc = Scenario(workspace=Scenario.rectangle(3.0, 1.0),
    ...               cracks=CrackNetwork.from_lists([[(0.5, 0.5), (1.5, 0.5)]]))
    >>> a = RobotPath((Segment(Mode.EXPLORE, [(0, 0.5), (1, 0.5)]),))
    >>> b = RobotPath((Segment.waiting((2, 0.5), 15.0),
    ...                Segment(Mode.EXPLORE, [(2, 0.5), (1, 0.5)])))
    >>> g = progress_gates(Plan("x", sc, (a, b)))
    >>> bool(g.allows(1, np.array([3.0, 20.0]))), bool(g.allows(1, np.array([np.inf, 20.0])))
    (False, True)
    """
    robot = plan.scenario.robot
    d = (schedule_safety_distance(robot) if distance is None else distance) + margin
    lines = [Timeline.of(p, robot) for p in plan.robots]
    exempt = Exempt(depot_points(plan.robots, d))
    reach = robot.D if overshoot is None else overshoot
    grids, pos, active, body = [], [], [], []
    for ln, path in zip(lines, plan.robots, strict=True):
        t = np.arange(int(math.ceil(ln.end / dt)) + 1) * dt
        p = ln.at(t)
        a = ~exempt.mask(ln, t, p)
        te, pe = _overshoots(path, robot, reach)
        # Overshoot samples go after the grid: robot j's requirement rows stay its grid.
        grids.append(np.concatenate([t, te]))
        pos.append(np.vstack([p, pe]))
        active.append(np.concatenate([a, np.ones(len(te), dtype=bool)]))
        body.append(np.concatenate([_servicing(path, robot, t) * reach, np.zeros(len(te))]))
    n = len(lines)
    required = []
    for j in range(n):
        k_grid = int(math.ceil(lines[j].end / dt)) + 1
        req = np.full((n, k_grid), -math.inf)
        for i in range(n):
            if i != j and active[i].any() and active[j].any():
                r = _requirement((grids[j], pos[j], active[j], body[j]),
                                 (grids[i], pos[i], active[i], body[i]), d, lookahead)
                req[i] = r[:k_grid]
                # An overshoot sample of j at a pass's end gates j's grid point of that time.
                k_end = np.minimum(np.round(grids[j][k_grid:] / dt).astype(int), k_grid - 1)
                np.maximum.at(req[i], k_end, r[k_grid:])
        required.append(np.maximum.accumulate(req, axis=1))
    return ProgressGates(dt, lookahead, tuple(required))


def _overshoots(path: RobotPath, robot: RobotParams, reach: float,
                step: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Points a robot's body may reach past the end of each service pass, straight on
    along the pass's last direction up to ``reach`` [m] every ``step``, with the
    pass's nominal end time: (times (M,), points (M, 2))."""
    times: list[float] = []
    points: list[np.ndarray] = []
    if reach <= 0:
        return np.zeros(0), np.zeros((0, 2))
    bounds = path.timestamps(robot)
    offsets = np.arange(1, int(math.ceil(reach / step)) + 1) * reach / math.ceil(reach / step)
    for k, seg in enumerate(path.segments):
        if seg.mode is not Mode.SERVICE or len(seg.xy) < 2:
            continue
        tangent = seg.xy[-1] - seg.xy[-2]
        norm = float(np.hypot(*tangent))
        if norm <= 1e-12:
            continue
        end = float(bounds[k]) + seg.duration(robot)
        points.append(seg.xy[-1] + np.outer(offsets, tangent / norm))
        times.extend([end] * len(offsets))
    if not points:
        return np.zeros(0), np.zeros((0, 2))
    return np.asarray(times), np.vstack(points)


def _servicing(path: RobotPath, robot: RobotParams, t: np.ndarray) -> np.ndarray:
    """1.0 where the robot is on a service pass at nominal time ``t``, else 0.0."""
    if not path.segments:
        return np.zeros(len(t))
    bounds = path.timestamps(robot)
    k = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(path.segments) - 1)
    service = np.array([s.mode is Mode.SERVICE for s in path.segments])
    return service[k].astype(float)


def _requirement(j: tuple[np.ndarray, ...], i: tuple[np.ndarray, ...], d: float,
                 lookahead: float) -> np.ndarray:
    """Latest time of robot i near robot j's sample k, at least ``lookahead`` before it.

    Each robot is given as (times, positions, active, body): ``body`` is how far the
    robot's centre may be from the sample (the nozzle offset on a service pass,
    where the sample is the nozzle's point), so two samples are near when closer
    than ``d`` plus both bodies.
    """
    tj, pj, aj, bj = j
    ti, pi, ai, bi = i
    out = np.full(len(tj), -math.inf)
    cand = np.flatnonzero(ai)
    rows = np.flatnonzero(aj)
    tree = cKDTree(pi[cand])
    hits = tree.query_ball_point(pj[rows], d + bj[rows] + float(bi[cand].max()))
    counts = np.fromiter((len(h) for h in hits), dtype=int, count=len(hits))
    if counts.sum() == 0:
        return out
    k = np.repeat(rows, counts)
    m = cand[np.concatenate([np.asarray(h, dtype=int) for h in hits if len(h)])]
    near = np.hypot(*(pj[k] - pi[m]).T) < d + bj[k] + bi[m]
    k, m = k[near], m[near]
    b = ti[m]
    keep = b <= tj[k] - lookahead
    np.maximum.at(out, k[keep], b[keep])
    return out
