"""Balanced N-way split of a realised tour (DESIGN stage 9).

The closed :class:`~doublecover.routing.realise.Chain` is cut at N joints
into N contiguous sub-paths, one per robot; the cut joints are dropped, so a
cut may fall between two lanes of one cell, between two crack edges, or on a
connection.  Times are nominal: explore and transit at v_e, service at v_s.
The cuts minimise ``sum L + alpha * max t_f``.

The search is Frederickson-Hecht-Kim style: starting points put the cuts at
equal fractions of the tour's time, for many offsets around the cycle, and
then each cut is moved to its best position between its neighbours (an exact
1-D minimisation, vectorised) until no move improves the objective.

Depots (``start_positions``, optionally ``returns``): every robot drives from
its depot to its first work and, with ``returns``, back from its last.  The
search prices these legs at every cut position (straight lines, exact in a
convex site; from the nearest depot when each robot has its own, exact for
a shared one), and the best few cut sets are then evaluated exactly: robots
matched to sub-paths (either way round) by :func:`depot_assignment`, which
minimises ``sum L + alpha max t_f`` with the legs included.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from scipy.optimize import linear_sum_assignment
from shapely.geometry import Polygon

from doublecover.geometry import distance_matrix
from doublecover.graphs import free_path
from doublecover.routing.chain import join_pieces
from doublecover.routing.realise import CONNECTION, Chain
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment


@dataclass(frozen=True)
class Split:
    """Cut positions on a chain and the resulting robot paths.

    Attributes
    ----------
    cuts : tuple of int
        Indices of the dropped joints, in cyclic order; robot ``j`` drives
        ``works[cuts[j] + 1]`` to ``works[cuts[j + 1]]``.
    robots : tuple of RobotPath
    objective : float
        ``sum L + alpha * max t_f`` [m].
    connection_length : float
        Length of the connections kept in the robot paths [m].
    """

    cuts: tuple[int, ...]
    robots: tuple[RobotPath, ...]
    objective: float
    connection_length: float


def split_chain(chain: Chain, *, n_robots: int, robot: RobotParams, alpha: float,
                polish: bool = False,
                start_positions: np.ndarray | None = None,
                workspace: Polygon | None = None, returns: bool = False) -> Split:
    """Cut ``chain`` into ``n_robots`` time-balanced paths.

    Parameters
    ----------
    chain : Chain
        A realised closed tour with n >= 1 work segments.
    n_robots : int
        N >= 1.  With fewer work segments than robots, the extra robots idle.
    robot : RobotParams
        Speeds.
    alpha : float
        Weight of the makespan [m/s].
    polish : bool
        Reorder each robot's open sub-path by 2-opt after the cut where that
        shortens it (not when start positions are given).
    start_positions : (N, 2) float array [m], optional
        The robots' depots; sub-paths are then assigned by
        :func:`depot_assignment` and each robot gets an approach segment.
    workspace : shapely.Polygon, optional
        For free approach (and return) paths.
    returns : bool
        With ``start_positions``: every robot ends back at its depot.

    Returns
    -------
    Split

    Examples
    --------
    Six 1 m boustrophedon lanes 0.4 m apart, closed into a cycle by a 2 m
    hop back to the start.  Two robots get three lanes each, and the two
    joints cut are the long way back and the hop in the middle:

    >>> from doublecover.routing.realise import Chain, HOP
    >>> def lane(i):
    ...     xy = np.array([[0.4 * i, 0.0], [0.4 * i, 1.0]])
    ...     return Segment(Mode.EXPLORE, xy if i % 2 == 0 else xy[::-1])
    >>> works = tuple(lane(i) for i in range(6))
    >>> joints = tuple(Segment(Mode.TRANSIT, np.vstack([a.xy[-1], b.xy[0]]))
    ...                for a, b in zip(works, works[1:] + works[:1]))
    >>> chain = Chain(works, joints, (HOP,) * 6)
    >>> s = split_chain(chain, n_robots=2, robot=RobotParams(), alpha=0.1)
    >>> [sum(g.mode is Mode.EXPLORE for g in p.segments) for p in s.robots]
    [3, 3]
    >>> s.cuts
    (2, 5)
    """
    n = len(chain)
    if n == 0:
        raise ValueError("cannot split an empty chain")
    wt, jt = chain.durations(robot)
    jl = np.array([j.length for j in chain.joints])
    wl = np.array([w.length for w in chain.works])
    inner = chain.piece_joints()
    k = min(n_robots, n - int(inner.sum()))  # pieces of a lane give no robot more work
    depots = None if start_positions is None else np.asarray(start_positions, float)[:, :2]
    reorder = polish and start_positions is None  # legs are priced on the path's order
    if depots is not None:
        cuts = _depot_cuts(chain, depots, k=k, n_robots=n_robots, robot=robot, alpha=alpha,
                           returns=returns)
        return _split_at(chain, cuts, n_robots=n_robots, robot=robot, alpha=alpha,
                         polish=reorder, workspace=workspace, depots=depots, returns=returns)
    whole = _whole_lane_cuts(inner, wt, jt, wl, jl, k=k, alpha=alpha)
    cuts = _best_cuts(wt, jt, wl, jl, k=k, alpha=alpha, seed=whole)
    out = _split_at(chain, cuts, n_robots=n_robots, robot=robot, alpha=alpha, polish=reorder,
                    workspace=workspace)
    if whole is not None and sorted(cuts) != whole.tolist():  # the polish may favour them
        alt = _split_at(chain, whole.tolist(), n_robots=n_robots, robot=robot, alpha=alpha,
                        polish=reorder, workspace=workspace)
        if alt.objective < out.objective - 1e-12:
            out = alt
    return out


def _split_at(chain: Chain, cuts: Sequence[int], *, n_robots: int, robot: RobotParams,
              alpha: float, polish: bool, workspace: Polygon | None,
              depots: np.ndarray | None = None, returns: bool = False) -> Split:
    """The robot paths of ``chain`` cut at ``cuts`` (depots: assigned by :func:`assign_starts`)."""
    n, k = len(chain), len(cuts)
    paths = [_path(chain, cuts[j], cuts[(j + 1) % k] if k > 1 else cuts[0] + n, n,
                   polish=polish, workspace=workspace)
             for j in range(k)]
    paths += [[] for _ in range(n_robots - k)]
    if depots is not None:
        paths = assign_starts(paths, depots, workspace, returns=returns, robot=robot,
                              alpha=alpha)
    robots = tuple(RobotPath(tuple(p)) for p in paths)
    total = sum(r.length for r in robots)
    makespan = max(r.duration(robot) for r in robots)
    conn = chain.connection_lengths()
    kept = float(conn.sum() - conn[list(cuts)].sum())
    return Split(tuple(int(c) for c in cuts), robots, float(total + alpha * makespan), kept)


#: Cut sets of the search evaluated exactly with the depot assignment.
EXACT_CANDIDATES = 8


def _depot_cuts(chain: Chain, depots: np.ndarray, *, k: int, n_robots: int,
                robot: RobotParams, alpha: float, returns: bool) -> list[int]:
    """The cuts with the depot legs priced in the search, chosen by the exact
    assignment among the best few and the depot-blind optimum (so never worse
    than ignoring the legs)."""
    wt, jt = chain.durations(robot)
    jl = np.array([j.length for j in chain.joints])
    wl = np.array([w.length for w in chain.works])
    legs = _cut_legs(chain, depots, returns=returns)
    found = _cut_candidates(wt, jt, wl, jl, k=k, alpha=alpha, legs=legs,
                            v_e=robot.v_e)[:EXACT_CANDIDATES]
    blind = _best_cuts(wt, jt, wl, jl, k=k, alpha=alpha)
    if blind not in found:
        found.append(blind)
    return _exact_best(chain, found, depots, k=k, n_robots=n_robots, robot=robot, alpha=alpha,
                       returns=returns)


def _cut_legs(chain: Chain, depots: np.ndarray, *, returns: bool) -> tuple[np.ndarray, np.ndarray]:
    """(approach, back) [m] per cut position c: from the nearest depot to the start
    of work c + 1, and (with ``returns``) from the end of work c to the nearest depot."""
    n = len(chain)
    firsts = np.array([w.xy[0] for w in chain.works])
    lasts = np.array([w.xy[-1] for w in chain.works])
    to_first = np.linalg.norm(firsts[None, :, :] - depots[:, None, :], axis=2).min(axis=0)
    approach = to_first[(np.arange(n) + 1) % n]
    back = (np.linalg.norm(lasts[None, :, :] - depots[:, None, :], axis=2).min(axis=0)
            if returns else np.zeros(n))
    return approach, back


class _ExactObjective:
    """``sum L + alpha max t_f`` of a cut set with its depot legs, robots matched
    by :func:`depot_assignment` (segment sums from prefix sums)."""

    def __init__(self, chain: Chain, depots: np.ndarray, *, k: int, n_robots: int,
                 robot: RobotParams, alpha: float, returns: bool) -> None:
        wt, jt = chain.durations(robot)
        jl = np.array([j.length for j in chain.joints])
        wl = np.array([w.length for w in chain.works])
        self.n, self.k, self.pad = len(chain), k, n_robots - k
        # Unrolled twice: cum[i] = total of units 0..i-1 (a work and the joint after it).
        self.cum_l = np.concatenate([[0.0], np.cumsum(np.tile(wl + jl, 2))])
        self.cum_t = np.concatenate([[0.0], np.cumsum(np.tile(wt + jt, 2))])
        self.jl, self.jt = jl, jt
        self.firsts = [w.xy[0] for w in chain.works]
        self.lasts = [w.xy[-1] for w in chain.works]
        self.depots, self.robot, self.alpha, self.returns = depots, robot, alpha, returns

    def __call__(self, cuts: Sequence[int]) -> float:
        n, k = self.n, self.k
        firsts, lasts, lengths, times = [], [], [], []
        for j in range(k):
            a = cuts[j]
            b = cuts[j + 1] if j + 1 < k else cuts[0] + n
            # Works a+1..b and the joints between them: units a+1..b less joint b.
            lengths.append(float(self.cum_l[b + 1] - self.cum_l[a + 1] - self.jl[b % n]))
            times.append(float(self.cum_t[b + 1] - self.cum_t[a + 1] - self.jt[b % n]))
            firsts.append(self.firsts[(a + 1) % n])
            lasts.append(self.lasts[b % n])
        pad = self.pad
        return depot_assignment(self.depots, firsts + [None] * pad, lasts + [None] * pad,
                                np.array(lengths + [0.0] * pad), np.array(times + [0.0] * pad),
                                returns=self.returns, v_e=self.robot.v_e,
                                alpha=self.alpha).objective


#: Positions each cut is tried on either side in the exact polish of :func:`_exact_best`.
EXACT_WINDOW = 12
#: Sweeps of that polish at most.
EXACT_SWEEPS = 8


def _exact_best(chain: Chain, found: list[list[int]], depots: np.ndarray, *, k: int,
                n_robots: int, robot: RobotParams, alpha: float, returns: bool) -> list[int]:
    """The cut set of ``found`` (best first) whose exact objective with the depot
    assignment (:class:`_ExactObjective`) is least, then each cut moved within
    :data:`EXACT_WINDOW` joints (between its neighbours) while that objective drops."""
    n = len(chain)
    exact = _ExactObjective(chain, depots, k=k, n_robots=n_robots, robot=robot, alpha=alpha,
                            returns=returns)
    scored = [(exact(c), i) for i, c in enumerate(found)]
    best_obj, i = min(scored)
    best = list(found[i])
    if k == 1:
        return best
    for _ in range(EXACT_SWEEPS):
        moved = False
        for j in range(k):
            lo = best[j - 1] + 1 if j > 0 else best[-1] - n + 1
            hi = best[j + 1] - 1 if j + 1 < k else best[0] + n - 1
            for c in range(max(lo, best[j] - EXACT_WINDOW), min(hi, best[j] + EXACT_WINDOW) + 1):
                trial = sorted(((c % n) if t == j else best[t]) for t in range(k))
                obj = exact(trial)
                if obj < best_obj - 1e-12:
                    best_obj, best, moved = obj, trial, True
                    break
        if not moved:
            break
    return best


def _path(chain: Chain, cut_a: int, cut_b: int, n: int, *, polish: bool = False,
          workspace: Polygon | None = None) -> list[Segment]:
    """Works a+1 .. b and the joints between them (indices modulo n, b > a).

    ``polish``: the open path reordered by 2-opt where that shortens it
    (:func:`doublecover.routing.polish.polish_open`).
    """
    if cut_b <= cut_a:
        cut_b += n
    idx = [i % n for i in range(cut_a + 1, cut_b + 1)]
    # The pieces of a lane (Chain.subdivided) are one work again before the polish.
    works, joints, kinds = join_pieces([chain.works[i] for i in idx],
                                       [chain.joints[i] for i in idx[:-1]],
                                       [chain.joint_kinds[i] for i in idx[:-1]])
    if polish:
        from doublecover.routing.polish import polish_open

        works, joints, _ = polish_open(works, joints, kinds, workspace)
    out: list[Segment] = []
    for w, j in zip(works, [*joints, None], strict=True):
        out.append(w)
        if j is not None and j.length > 0:
            out.append(j)
    return out


def _best_cuts(wt: np.ndarray, jt: np.ndarray, wl: np.ndarray, jl: np.ndarray, *, k: int,
               alpha: float, legs: tuple[np.ndarray, np.ndarray] | None = None,
               v_e: float = 1.0, seed: np.ndarray | None = None) -> list[int]:
    """The best cut set of :func:`_cut_candidates`."""
    return _cut_candidates(wt, jt, wl, jl, k=k, alpha=alpha, legs=legs, v_e=v_e, seed=seed)[0]


def _whole_lane_cuts(inner: np.ndarray, wt: np.ndarray, jt: np.ndarray, wl: np.ndarray,
                     jl: np.ndarray, *, k: int, alpha: float) -> np.ndarray | None:
    """The best cuts between whole lanes of a chain with lanes in pieces (``inner``: its
    :meth:`Chain.piece_joints`), as its joint indices: the search starts there too.
    None without pieces, with the last joint inside a lane or too few whole works."""
    kept = np.flatnonzero(~inner)
    if not inner.any() or inner[-1] or len(kept) < k or k < 2:
        return None
    # Whole work c: after kept joint c - 1 up to kept joint c (piece joints have no length).
    first = np.concatenate([[0], kept[:-1] + 1])
    unit = np.concatenate([[0.0], np.cumsum(wt + jt * inner)])
    lengths = np.concatenate([[0.0], np.cumsum(wl)])
    cuts = _best_cuts(unit[kept + 1] - unit[first], jt[kept], lengths[kept + 1] - lengths[first],
                      jl[kept], k=k, alpha=alpha)
    return np.sort(kept[np.asarray(cuts, dtype=np.int64)])


def _cut_candidates(wt: np.ndarray, jt: np.ndarray, wl: np.ndarray, jl: np.ndarray, *, k: int,
                    alpha: float, legs: tuple[np.ndarray, np.ndarray] | None = None,
                    v_e: float = 1.0, seed: np.ndarray | None = None) -> list[list[int]]:
    """Locally optimal cut sets, one per starting offset, best first.

    ``legs``: (approach, back) lengths [m] added at every cut position
    (:func:`_cut_legs`), driven at ``v_e``; ``seed``: a first start (sorted, in [0, n)).
    """
    n = len(wt)
    total_len = float(wl.sum() + jl.sum())
    approach, back = (np.zeros(n), np.zeros(n)) if legs is None else legs
    # Cutting at joint c saves its length and adds an approach to work c + 1
    # and a way back from work c.
    gain = jl - approach - back
    if k == 1:
        # One robot: drop the joint that saves the most.
        score = gain + alpha * (jt - (approach + back) / v_e)
        return [[int(c)] for c in np.argsort(-score, kind="stable")[:EXACT_CANDIDATES]]
    unit = wt + jt
    # The cycle unrolled four times so that cut positions in [-n, 3n) index
    # directly (offset n): S[i + n] = time of the units before unrolled unit i.
    unit3 = np.tile(unit, 4)
    S = np.concatenate([[0.0], np.cumsum(unit3)])
    jt3 = np.tile(jt, 4)
    app_t3 = np.tile(approach / v_e, 4)
    back_t3 = np.tile(back / v_e, 4)
    gain3 = np.tile(gain, 4)
    T = float(unit.sum())

    def seg_time(a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        # Robot from cut a to cut b (a < b <= a + n): works a+1..b, joints a+1..b-1,
        # and its depot legs.
        a_, b_ = np.asarray(a) + n, np.asarray(b) + n
        return S[b_ + 1] - S[a_ + 1] - jt3[b_] + app_t3[a_] + back_t3[b_]

    def objective(cuts: np.ndarray) -> float:
        nxt = np.append(cuts[1:], cuts[0] + n)
        times = seg_time(cuts, nxt)
        return total_len - float(gain[cuts % n].sum()) + alpha * float(times.max())

    n_starts = min(n, 48)
    offsets = np.unique(np.concatenate([
        np.searchsorted(S[n: 2 * n + 1] - S[n], np.linspace(0, T, n_starts, endpoint=False),
                        side="right") - 1,
        np.argsort(-(gain + alpha * jt), kind="stable")[: min(n, 8)],
    ]))
    found: dict[tuple[int, ...], float] = {}
    if seed is not None:
        done = _descend(np.asarray(seed, dtype=np.int64), S, jt3, app_t3, back_t3, gain3, alpha, n)
        found[tuple(sorted(int(c) % n for c in done))] = objective(done)
    for c0 in offsets:
        c0 = int(c0) % n
        targets = S[c0 + n + 1] + T * np.arange(1, k) / k
        cuts = np.concatenate([[c0], np.searchsorted(S, targets, side="right") - 2 - n])
        start = _make_increasing(cuts, n)
        if start is None:
            continue
        done = _descend(start, S, jt3, app_t3, back_t3, gain3, alpha, n)
        key = tuple(sorted(int(c) % n for c in done))
        found.setdefault(key, objective(done))
    if not found:  # pragma: no cover - k <= n always admits one start
        return [list(range(k))]
    # Best first (the first found among near-equals, in the order of the offsets).
    best = None
    for c, obj in found.items():
        if best is None or obj < found[best] - 1e-12:
            best = c
    assert best is not None
    rest = sorted((c for c in found if c != best), key=lambda c: found[c])
    return [list(best)] + [list(c) for c in rest]


def _make_increasing(cuts: np.ndarray, n: int) -> np.ndarray | None:
    """Strictly increasing cuts within [c0, c0 + n), or None."""
    out = cuts.astype(int).copy()
    for j in range(1, len(out)):
        out[j] = max(out[j], out[j - 1] + 1)
    if out[-1] >= out[0] + n:
        return None
    return out


@numba.njit(cache=True)
def _seg_time(S: np.ndarray, jt3: np.ndarray, app3: np.ndarray, back3: np.ndarray, n: int,
              a: int, b: int) -> float:
    """``seg_time(a, b)`` of :func:`_cut_candidates`, one pair (the same arithmetic)."""
    return S[b + n + 1] - S[a + n + 1] - jt3[b + n] + app3[a + n] + back3[b + n]


@numba.njit(cache=True)
def _descend(cuts: np.ndarray, S: np.ndarray, jt3: np.ndarray, app3: np.ndarray,
             back3: np.ndarray, gain3: np.ndarray, alpha: float, n: int) -> np.ndarray:
    """Move each cut to its best place between its neighbours until nothing improves.

    Cut j's place costs ``-gain + alpha * max(t_prev, t_next, fixed)`` (its two
    robots, the longest of the others or 0); the first least place wins when it
    beats the current one by more than 1e-12, as ``np.argmin`` would."""
    k = cuts.shape[0]
    cuts = cuts.copy()
    for _ in range(50):
        improved = False
        for j in range(k):
            prev = cuts[j - 1] - (n if j == 0 else 0)
            nxt = cuts[j + 1] if j + 1 < k else cuts[0] + n
            if nxt - prev - 1 <= 1:
                continue
            fixed = 0.0
            first = True
            for i in range(k):
                if i == j or i == (j - 1) % k:
                    continue
                t = _seg_time(S, jt3, app3, back3, n, cuts[i],
                              cuts[i + 1] if i + 1 < k else cuts[0] + n)
                if first or t > fixed:
                    fixed, first = t, False
            cur_obj = 0.0
            best, best_obj = prev + 1, np.inf
            for c in range(prev + 1, nxt):
                t_prev = _seg_time(S, jt3, app3, back3, n, prev, c)
                t_next = _seg_time(S, jt3, app3, back3, n, c, nxt)
                t = t_prev if t_prev >= t_next else t_next
                t = t if t >= fixed else fixed
                obj = -gain3[c % n] + alpha * t
                if c == cuts[j]:
                    cur_obj = obj
                if c == prev + 1 or obj < best_obj:
                    best, best_obj = c, obj
            if best_obj < cur_obj - 1e-12:
                cuts[j] = best
                improved = True
                # Keep the first cut in [0, n) so that every index stays in [-n, 3n).
                cuts -= (cuts[0] // n) * n
        if not improved:
            break
    return cuts


@dataclass(frozen=True)
class Assignment:
    """Robots (depots) matched to paths.

    Attributes
    ----------
    cols : (N,) int array
        ``cols[r]`` is the path robot ``r`` drives.
    reverse : (N,) bool array
        Whether robot ``r`` drives its path backwards (it starts at the path's end).
    legs : (N,) float array [m]
        Straight-line depot legs of each robot (approach, plus return).
    objective : float
        ``sum L + alpha max t_f`` with the legs [m].
    """

    cols: np.ndarray
    reverse: np.ndarray
    legs: np.ndarray
    objective: float


#: Most re-solves of :func:`depot_assignment`'s makespan descent.
MAX_ASSIGNMENT_ROUNDS = 64


def depot_assignment(depots: np.ndarray, firsts: list[np.ndarray | None],
                     lasts: list[np.ndarray | None], lengths: np.ndarray, times: np.ndarray, *,
                     returns: bool, v_e: float, alpha: float) -> Assignment:
    """Match N depots to N paths minimising ``sum L + alpha max t_f``, legs included.

    A path may be driven either way round (the cheaper leg decides; with
    ``returns`` both cost the same).  Legs are straight lines at ``v_e``.  The
    minimum-sum assignment (Hungarian method) is solved again with every
    pair at or above the last makespan forbidden, which walks the Pareto
    front of (sum of legs, makespan) from its cheap end; the best point on
    it is the optimum of the objective (all of it when there are at most
    :data:`MAX_ASSIGNMENT_ROUNDS` makespan levels).

    Parameters
    ----------
    depots : (N, 2) float array [m]
    firsts, lasts : lists of N (2,) arrays or None
        Start and end of each path; None for an empty path (an idle robot).
    lengths, times : (N,) float arrays [m], [s]
        Each path's own length and nominal duration.

    Examples
    --------
    Two depots at the ends of a line, two paths: each robot takes the near one.

    >>> a = depot_assignment(np.array([[0.0, 0.0], [10.0, 0.0]]),
    ...                      [np.array([9.0, 0.0]), np.array([1.0, 0.0])],
    ...                      [np.array([8.0, 0.0]), np.array([2.0, 0.0])],
    ...                      np.array([1.0, 1.0]), np.array([10.0, 10.0]),
    ...                      returns=False, v_e=0.1, alpha=0.1)
    >>> a.cols.tolist(), a.reverse.tolist(), a.legs.tolist()
    ([1, 0], [False, False], [1.0, 1.0])
    """
    depots = np.asarray(depots, float).reshape(-1, 2)
    n = len(depots)
    busy = np.array([f is not None for f in firsts])
    F = np.array([f if f is not None else np.zeros(2) for f in firsts], float).reshape(-1, 2)
    L = np.array([q if q is not None else np.zeros(2) for q in lasts], float).reshape(-1, 2)
    d_first = distance_matrix(depots, F)
    d_last = distance_matrix(depots, L)
    forward = d_first + (d_last if returns else 0.0)
    backward = d_last + (d_first if returns else 0.0)
    reverse = backward < forward - 1e-12
    cost = np.where(reverse, backward, forward) * busy[None, :]
    finish = np.asarray(times, float)[None, :] + cost / v_e
    base = float(np.sum(lengths))

    def solve(allowed: np.ndarray) -> tuple[np.ndarray, float] | None:
        try:
            rows, cols = linear_sum_assignment(np.where(allowed, cost, np.inf))
        except ValueError:  # no assignment within the allowed pairs
            return None
        order = cols[np.argsort(rows)]
        return order, float(cost[np.arange(n), order].sum())

    allowed = np.ones_like(cost, dtype=bool)
    best: tuple[float, np.ndarray] | None = None
    # No assignment finishes before every path is done by its quickest robot.
    floor = float(finish.min(axis=0).max()) if n else 0.0
    for _ in range(MAX_ASSIGNMENT_ROUNDS):
        got = solve(allowed)
        if got is None:
            break
        cols, legs = got
        makespan = float(finish[np.arange(n), cols].max())
        obj = base + legs + alpha * makespan
        if best is None or obj < best[0] - 1e-12:
            best = (obj, cols)
        # Later rounds cost at least these legs and finish no earlier than the floor.
        if alpha == 0.0 or base + legs + alpha * floor >= best[0] - 1e-12:
            break
        allowed &= finish < makespan - 1e-12
    assert best is not None
    cols = best[1]
    rows = np.arange(n)
    return Assignment(cols, reverse[rows, cols] & busy[cols], cost[rows, cols], best[0])


def assign_starts(paths: list[list[Segment]], starts: np.ndarray, workspace: Polygon | None, *,
                  returns: bool = False, robot: RobotParams | None = None, alpha: float = 0.0
                  ) -> list[list[Segment]]:
    """Give each robot (depot) the path cheapest to drive from it, plus its depot legs.

    The matching is :func:`depot_assignment` (``robot`` for the speeds; the
    paper's robot when None); a robot may drive its path backwards.  The
    approach, and with ``returns`` the way back, are transit segments along
    free paths (:func:`doublecover.graphs.free_path`).  An idle robot (empty
    path) stays at its depot.
    """
    robot = RobotParams() if robot is None else robot
    starts = np.asarray(starts, float)
    assert len(starts) == len(paths), "one depot per path"
    firsts = [p[0].xy[0] if p else None for p in paths]
    lasts = [p[-1].xy[-1] if p else None for p in paths]
    lengths = np.array([sum(s.length for s in p) for p in paths])
    times = np.array([sum(s.duration(robot) for s in p) for p in paths])
    match = depot_assignment(starts[:, :2], firsts, lasts, lengths, times, returns=returns,
                             v_e=robot.v_e, alpha=alpha)
    out: list[list[Segment]] = []
    for r, (c, back) in enumerate(zip(match.cols, match.reverse, strict=True)):
        path = list(paths[c])
        if back:
            path = [s.reversed() for s in reversed(path)]
        if path:
            depot = starts[r][:2]
            approach = _leg(depot, path[0].xy[0], workspace)
            ret = _leg(path[-1].xy[-1], depot, workspace) if returns else None
            path = [*([approach] if approach else []), *path, *([ret] if ret else [])]
        out.append(path)
    return out


def _leg(p: np.ndarray, q: np.ndarray, workspace: Polygon | None) -> Segment | None:
    """A transit from ``p`` to ``q`` along a free path; None when they coincide."""
    if float(np.linalg.norm(np.asarray(p) - np.asarray(q))) == 0.0:
        return None
    xy = np.vstack([p, q]) if workspace is None else free_path(p, q, workspace)
    return Segment(Mode.TRANSIT, xy)


__all__ = ["CONNECTION", "Assignment", "Split", "assign_starts", "depot_assignment", "split_chain"]
