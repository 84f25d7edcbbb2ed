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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from shapely.geometry import Polygon

from doublecover.graphs import free_path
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
                workspace: Polygon | None = None) -> Split:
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
        Where the robots start; sub-paths are then assigned by a minimum-cost
        matching and each robot gets an approach segment.
    workspace : shapely.Polygon, optional
        For free approach paths.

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
    k = min(n_robots, n)
    cuts = _best_cuts(wt, jt, wl, jl, k=k, alpha=alpha)
    # A robot placed at a start pose keeps its path's order (the approach is priced on it).
    reorder = polish and start_positions is None
    paths = [_path(chain, cuts[j], cuts[(j + 1) % k] if k > 1 else cuts[0] + n, n,
                   polish=reorder, workspace=workspace)
             for j in range(k)]
    paths += [[] for _ in range(n_robots - k)]
    if start_positions is not None:
        paths = assign_starts(paths, np.asarray(start_positions, float), workspace)
    robots = tuple(RobotPath(tuple(p)) for p in paths)
    total = sum(r.length for r in robots)
    makespan = max(r.duration(robot) for r in robots)
    conn = chain.connection_lengths()
    kept = float(conn.sum() - conn[list(cuts)].sum())
    return Split(tuple(int(c) for c in cuts), robots, float(total + alpha * makespan), kept)


def _path(chain: Chain, cut_a: int, cut_b: int, n: int, *, polish: bool = False,
          workspace: Polygon | None = None) -> list[Segment]:
    """Works a+1 .. b and the joints between them (indices modulo n, b > a).

    ``polish``: the open path reordered by 2-opt where that shortens it
    (:func:`doublecover.routing.polish.polish_open`).
    """
    if cut_b <= cut_a:
        cut_b += n
    idx = [i % n for i in range(cut_a + 1, cut_b + 1)]
    works = [chain.works[i] for i in idx]
    joints = [chain.joints[i] for i in idx[:-1]]
    if polish:
        from doublecover.routing.polish import polish_open

        kinds = [chain.joint_kinds[i] for i in idx[:-1]]
        works, joints, _ = polish_open(works, joints, kinds, workspace)
    out: list[Segment] = []
    for w, j in zip(works, [*joints, None], strict=True):
        out.append(w)
        if j is not None and j.length > 0:
            out.append(j)
    return out


def _best_cuts(wt: np.ndarray, jt: np.ndarray, wl: np.ndarray, jl: np.ndarray, *, k: int,
               alpha: float) -> list[int]:
    n = len(wt)
    total_len = float(wl.sum() + jl.sum())
    if k == 1:
        # One robot: drop the joint that saves the most.
        j = int(np.argmax(jl + alpha * jt))
        return [j]
    unit = wt + jt
    # The cycle unrolled four times so that cut positions in [-n, 3n) index
    # directly (offset n): S[i + n] = time of the units before unrolled unit i.
    unit3 = np.tile(unit, 4)
    S = np.concatenate([[0.0], np.cumsum(unit3)])
    jt3 = np.tile(jt, 4)
    jl3 = np.tile(jl, 4)
    T = float(unit.sum())

    def seg_time(a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        # Robot from cut a to cut b (a < b <= a + n): works a+1..b, joints a+1..b-1.
        a_, b_ = np.asarray(a) + n, np.asarray(b) + n
        return S[b_ + 1] - S[a_ + 1] - jt3[b_]

    def objective(cuts: np.ndarray) -> float:
        nxt = np.append(cuts[1:], cuts[0] + n)
        times = seg_time(cuts, nxt)
        return total_len - float(jl[cuts % n].sum()) + alpha * float(times.max())

    n_starts = min(n, 48)
    offsets = np.unique(np.concatenate([
        np.searchsorted(S[n: 2 * n + 1] - S[n], np.linspace(0, T, n_starts, endpoint=False),
                        side="right") - 1,
        np.argsort(-(jl + alpha * jt), kind="stable")[: min(n, 8)],
    ]))
    best_obj, best = np.inf, None
    for c0 in offsets:
        c0 = int(c0) % n
        targets = S[c0 + n + 1] + T * np.arange(1, k) / k
        cuts = np.concatenate([[c0], np.searchsorted(S, targets, side="right") - 2 - n])
        start = _make_increasing(cuts, n)
        if start is None:
            continue
        found = _descend(start, seg_time, jl3, alpha, n)
        obj = objective(found)
        if obj < best_obj - 1e-12:
            best_obj, best = obj, found
    if best is None:  # pragma: no cover - k <= n always admits one start
        return list(range(k))
    return sorted(int(c) % n for c in best)


def _make_increasing(cuts: np.ndarray, n: int) -> np.ndarray | None:
    """Strictly increasing cuts within [c0, c0 + n), or None."""
    out = cuts.astype(int).copy()
    for j in range(1, len(out)):
        out[j] = max(out[j], out[j - 1] + 1)
    if out[-1] >= out[0] + n:
        return None
    return out


def _descend(cuts: np.ndarray, seg_time, jl3: np.ndarray, alpha: float, n: int) -> np.ndarray:
    """Move each cut to its best place between its neighbours until nothing improves."""
    k = len(cuts)
    cuts = cuts.copy()
    for _ in range(50):
        improved = False
        for j in range(k):
            prev = cuts[j - 1] - (n if j == 0 else 0)
            nxt = cuts[j + 1] if j + 1 < k else cuts[0] + n
            cand = np.arange(prev + 1, nxt)
            if len(cand) <= 1:
                continue
            others = [i for i in range(k) if i not in (j, (j - 1) % k)]
            fixed = 0.0
            if others:
                nx_ = np.append(cuts[1:], cuts[0] + n)
                fixed = float(seg_time(cuts[others], nx_[others]).max())
            t_prev = seg_time(np.full(len(cand), prev), cand)
            t_next = seg_time(cand, np.full(len(cand), nxt))
            gain = jl3[cand % n]
            obj = -gain + alpha * np.maximum(np.maximum(t_prev, t_next), fixed)
            cur = int(np.flatnonzero(cand == cuts[j])[0])
            best = int(np.argmin(obj))
            if obj[best] < obj[cur] - 1e-12:
                cuts[j] = cand[best]
                improved = True
                # Keep the first cut in [0, n) so that every index stays in [-n, 3n).
                cuts = cuts - (cuts[0] // n) * n
        if not improved:
            break
    return cuts


def assign_starts(paths: list[list[Segment]], starts: np.ndarray, workspace: Polygon | None
                   ) -> list[list[Segment]]:
    """Give each robot (start pose) the sub-path cheapest to reach, plus the approach.

    A minimum-cost assignment of start positions to sub-path starts (Hungarian
    method); the approach is a transit segment along a free path.
    """
    firsts = [p[0].xy[0] if p else None for p in paths]
    cost = np.array([[0.0 if f is None else float(np.linalg.norm(s[:2] - f)) for f in firsts]
                     for s in starts])
    rows, cols = linear_sum_assignment(cost)
    out: list[list[Segment]] = [[] for _ in range(len(starts))]
    for r, c in zip(rows, cols, strict=True):
        path = list(paths[c])
        if path and cost[r, c] > 0:
            approach = (np.vstack([starts[r][:2], firsts[c]]) if workspace is None
                        else free_path(starts[r][:2], firsts[c], workspace))
            path.insert(0, Segment(Mode.TRANSIT, approach))
        out[r] = path
    return out


__all__ = ["CONNECTION", "Split", "assign_starts", "split_chain"]
