"""Ordering of pieces of work (lanes, crack trails): open-path 2-opt and or-opt.

Every piece can be driven either way; ``D`` prices the move between two piece
ends.  The kernels are numba-compiled: :func:`order_ends` tries the given
order and several nearest-neighbour chains, improves each by 2-opt and or-opt
of runs of up to :data:`OR_OPT_MAX` pieces, and keeps the shortest.  Beyond
:data:`FULL_SEARCH_MAX` pieces both moves search neighbour lists (each end's
:data:`NEIGHBOURS` nearest piece ends) instead of every position.  Used by
the lawnmower (:mod:`doublecover.routing.lawnmower`) to order a strip's
pieces and by the polish (:mod:`doublecover.routing.polish`) to reorder each
robot's path after the split.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["improve_order", "order_ends"]

#: Passes of the local search (each pass runs 2-opt and or-opt to the end).
MAX_PASSES = 200
#: Longest run of pieces or-opt moves.
OR_OPT_MAX = 3
#: Pieces the nearest-neighbour starts of the order search begin from.
NN_STARTS = 6
#: Up to this many pieces 2-opt and or-opt try every move; beyond it only the
#: moves that create a link to one of an end's :data:`NEIGHBOURS` nearest
#: piece ends (neighbour lists: O(n K) per pass instead of O(n^2)).
FULL_SEARCH_MAX = 300
#: Nearest piece ends each end's neighbour list holds.
NEIGHBOURS = 10


def _tour_cost(D: np.ndarray, order: np.ndarray, orient: np.ndarray) -> float:
    S, E = 2 * order + orient, 2 * order + 1 - orient
    return float(D[E[:-1], S[1:]].sum())


@numba.njit(cache=True)
def _reverse(order: np.ndarray, orient: np.ndarray, i: int, j: int) -> None:
    """Reverse positions i .. j in place, each piece then driven the other way."""
    a, b = i, j
    while a < b:
        order[a], order[b] = order[b], order[a]
        orient[a], orient[b] = orient[b], orient[a]
        a += 1
        b -= 1
    for k in range(i, j + 1):
        orient[k] = 1 - orient[k]


@numba.njit(cache=True)
def _run_gain(D: np.ndarray, order: np.ndarray, orient: np.ndarray, i: int, last: int) -> float:
    """Length saved by taking the run at positions i .. last out (its neighbours joined)."""
    n = len(order)
    s_first = 2 * order[i] + orient[i]
    e_last = 2 * order[last] + 1 - orient[last]
    gain = 0.0
    if i > 0:
        gain += D[2 * order[i - 1] + 1 - orient[i - 1], s_first]
    if last < n - 1:
        gain += D[e_last, 2 * order[last + 1] + orient[last + 1]]
    if i > 0 and last < n - 1:
        gain -= D[2 * order[i - 1] + 1 - orient[i - 1], 2 * order[last + 1] + orient[last + 1]]
    return gain


@numba.njit(cache=True)
def _price_slot(D: np.ndarray, order: np.ndarray, orient: np.ndarray, p: int, s_first: int,
                e_last: int, gain: float, best: float, best_p: int, best_rev: bool
                ) -> tuple[float, int, bool]:
    """The better of (best, best_p, best_rev) and the run put after position p, either way."""
    n = len(order)
    pe = 2 * order[p] + 1 - orient[p] if p >= 0 else -1
    ns = 2 * order[p + 1] + orient[p + 1] if p + 1 < n else -1
    base = D[pe, ns] if (pe >= 0 and ns >= 0) else 0.0
    for rev in (False, True):
        first, final = (e_last, s_first) if rev else (s_first, e_last)
        add = -base
        if pe >= 0:
            add += D[pe, first]
        if ns >= 0:
            add += D[final, ns]
        if add - gain < best:
            best, best_p, best_rev = add - gain, p, rev
    return best, best_p, best_rev


@numba.njit(cache=True)
def _move_run(order: np.ndarray, orient: np.ndarray, i: int, last: int, p: int, rev: bool,
              new_order: np.ndarray, new_orient: np.ndarray) -> None:
    """Move the run at positions i .. last after position p (reversed if ``rev``), in place."""
    t = 0
    for q in range(-1, len(order)):
        if i <= q <= last:
            continue
        if q >= 0:
            new_order[t] = order[q]
            new_orient[t] = orient[q]
            t += 1
        if q == p:
            for m in range(last - i + 1):
                src = last - m if rev else i + m
                new_order[t] = order[src]
                new_orient[t] = 1 - orient[src] if rev else orient[src]
                t += 1
    order[:] = new_order
    orient[:] = new_orient


@numba.njit(cache=True)
def _two_opt(D: np.ndarray, order: np.ndarray, orient: np.ndarray) -> bool:
    """For each i the best reversal of a run [i, j], applied in place; True if any."""
    n = len(order)
    improved = False
    for i in range(n):
        si = 2 * order[i] + orient[i]
        le = 2 * order[i - 1] + 1 - orient[i - 1] if i > 0 else -1
        best, best_j = -1e-9, -1
        for j in range(i, n):
            ej = 2 * order[j] + 1 - orient[j]
            d = 0.0
            if i > 0:
                d += D[le, ej] - D[le, si]
            if j < n - 1:
                sn = 2 * order[j + 1] + orient[j + 1]
                d += D[si, sn] - D[ej, sn]
            if d < best:
                best, best_j = d, j
        if best_j >= 0:
            _reverse(order, orient, i, best_j)
            improved = True
    return improved


@numba.njit(cache=True)
def _or_opt(D: np.ndarray, order: np.ndarray, orient: np.ndarray, max_run: int) -> bool:
    """Move runs of 1..max_run pieces to their best slot, either way round, in place.

    A slot is named by the original index ``p`` of the piece it follows (-1:
    the front).  True when some run was moved.
    """
    n = len(order)
    improved = False
    new_order = np.empty_like(order)
    new_orient = np.empty_like(orient)
    for length in range(1, min(max_run, n - 1) + 1):
        for i in range(n - length + 1):
            last = i + length - 1
            s_first = 2 * order[i] + orient[i]
            e_last = 2 * order[last] + 1 - orient[last]
            gain = _run_gain(D, order, orient, i, last)
            best, best_p, best_rev = -1e-9, -2, False
            for p in range(-1, n):
                if i - 1 <= p <= last:
                    continue
                best, best_p, best_rev = _price_slot(D, order, orient, p, s_first, e_last,
                                                     gain, best, best_p, best_rev)
            if best_p == -2:
                continue
            _move_run(order, orient, i, last, best_p, best_rev, new_order, new_orient)
            improved = True
    return improved


@numba.njit(cache=True)
def _two_opt_near(D: np.ndarray, order: np.ndarray, orient: np.ndarray,
                  near: np.ndarray) -> bool:
    """:func:`_two_opt` over the runs [i, j] whose reversal links an end to a listed neighbour.

    ``near[e]`` lists the nearest piece ends of end ``e``; the candidate j
    for each i are those that put a neighbour of the end before position i
    (or of the entry of piece i) next to it.
    """
    n = len(order)
    pos = np.empty(n, dtype=np.int64)
    for t in range(n):
        pos[order[t]] = t
    improved = False
    for i in range(n):
        si = 2 * order[i] + orient[i]
        le = 2 * order[i - 1] + 1 - orient[i - 1] if i > 0 else -1
        best, best_j = -1e-9, -1
        for side in range(2):
            if side == 0 and i == 0:
                continue
            src = le if side == 0 else si
            for c in range(near.shape[1]):
                e = near[src, c]
                t = pos[e // 2]
                is_exit = (e % 2) != orient[t]
                if side == 0:
                    if not is_exit or t < i:
                        continue
                    j = t
                else:
                    if is_exit or t - 1 < i:
                        continue
                    j = t - 1
                ej = 2 * order[j] + 1 - orient[j]
                d = 0.0
                if i > 0:
                    d += D[le, ej] - D[le, si]
                if j < n - 1:
                    sn = 2 * order[j + 1] + orient[j + 1]
                    d += D[si, sn] - D[ej, sn]
                if d < best:
                    best, best_j = d, j
        if best_j >= 0:
            _reverse(order, orient, i, best_j)
            for k in range(i, best_j + 1):
                pos[order[k]] = k
            improved = True
    return improved


@numba.njit(cache=True)
def _or_opt_near(D: np.ndarray, order: np.ndarray, orient: np.ndarray, max_run: int,
                 near: np.ndarray) -> bool:
    """:func:`_or_opt` over the slots next to a listed neighbour of the run's ends."""
    n = len(order)
    pos = np.empty(n, dtype=np.int64)
    for t in range(n):
        pos[order[t]] = t
    improved = False
    new_order = np.empty_like(order)
    new_orient = np.empty_like(orient)
    for length in range(1, min(max_run, n - 1) + 1):
        for i in range(n - length + 1):
            last = i + length - 1
            s_first = 2 * order[i] + orient[i]
            e_last = 2 * order[last] + 1 - orient[last]
            gain = _run_gain(D, order, orient, i, last)
            best, best_p, best_rev = -1e-9, -2, False
            for src_k in range(2):
                src = s_first if src_k == 0 else e_last
                for c in range(near.shape[1]):
                    e = near[src, c]
                    t = pos[e // 2]
                    p = t if (e % 2) != orient[t] else t - 1
                    if i - 1 <= p <= last:
                        continue
                    best, best_p, best_rev = _price_slot(D, order, orient, p, s_first, e_last,
                                                         gain, best, best_p, best_rev)
            if best_p == -2:
                continue
            _move_run(order, orient, i, last, best_p, best_rev, new_order, new_orient)
            for k in range(n):
                pos[order[k]] = k
            improved = True
    return improved


def _neighbours(D: np.ndarray) -> np.ndarray:
    """(2P, K) the K nearest ends of other pieces for each piece end, nearest first."""
    m = D.shape[0]
    k = min(NEIGHBOURS, m - 2)
    W = D.astype(float, copy=True)
    ends = np.arange(m)
    W[ends, ends] = np.inf
    W[ends, ends ^ 1] = np.inf
    idx = np.argpartition(W, k - 1, axis=1)[:, :k]
    rows = np.take_along_axis(W, idx, axis=1)
    return np.take_along_axis(idx, np.argsort(rows, axis=1, kind="stable"), axis=1).astype(
        np.int64)


def _improve(D: np.ndarray, order: np.ndarray, orient: np.ndarray,
             near: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """2-opt and or-opt to a local optimum; with ``near``, over neighbour lists only."""
    order, orient = order.astype(np.int64), orient.astype(np.int64)
    for _ in range(MAX_PASSES):
        if near is None:
            moved = _two_opt(D, order, orient)
            moved = _or_opt(D, order, orient, OR_OPT_MAX) or moved
        else:
            moved = _two_opt_near(D, order, orient, near)
            moved = _or_opt_near(D, order, orient, OR_OPT_MAX, near) or moved
        if not moved:
            break
    return order, orient


def _orient_greedily(D: np.ndarray, order: np.ndarray) -> np.ndarray:
    orient = np.zeros(len(order), dtype=np.int64)
    for t in range(1, len(order)):
        prev_end = 2 * order[t - 1] + 1 - orient[t - 1]
        p = order[t]
        orient[t] = int(D[prev_end, 2 * p + 1] < D[prev_end, 2 * p])
    return orient


@numba.njit(cache=True)
def _nearest_neighbour(D: np.ndarray, first: int, flip: int) -> tuple[np.ndarray, np.ndarray]:
    """The chain that always drives to the nearest free piece end, from ``first``."""
    n = D.shape[0] // 2
    order = np.empty(n, dtype=np.int64)
    orient = np.empty(n, dtype=np.int64)
    free = np.ones(n, dtype=np.bool_)
    order[0], orient[0] = first, flip
    free[first] = False
    for t in range(1, n):
        here = 2 * order[t - 1] + 1 - orient[t - 1]
        best, bp, bo = np.inf, -1, 0
        for p in range(n):
            if not free[p]:
                continue
            for o in range(2):
                d = D[here, 2 * p + o]
                if d < best:
                    best, bp, bo = d, p, o
        order[t], orient[t] = bp, bo
        free[bp] = False
    return order, orient


def improve_order(D: np.ndarray, order: np.ndarray, reverse: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """2-opt and or-opt from a given open path (order, reverse) until neither helps.

    Beyond :data:`FULL_SEARCH_MAX` pieces over neighbour lists (:data:`NEIGHBOURS`).
    """
    near = _neighbours(D) if D.shape[0] // 2 > FULL_SEARCH_MAX else None
    return _improve(D, np.asarray(order), np.asarray(reverse), near)


def order_ends(D: np.ndarray, *, keep_first: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Order and direction of P pieces minimising the total move length of an open path.

    Parameters
    ----------
    D : (2P, 2P) float array [m]
        ``D[p, q]`` is the length of the move from endpoint ``p`` to endpoint
        ``q``; piece ``i`` starts at endpoint ``2 i`` and ends at ``2 i + 1``
        when driven forward.
    keep_first : bool
        Only start from the given order (no nearest-neighbour chains).

    Returns
    -------
    order : (P,) int array
    reverse : (P,) int array
        1 where the piece is driven backwards.

    Examples
    --------
    >>> ends = np.array([[0, 0], [0, 1], [2, 0], [2, 1], [1, 0], [1, 1]], float)
    >>> D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    >>> order, rev = order_ends(D)
    >>> sorted([order.tolist(), order[::-1].tolist()])[0]
    [0, 2, 1]
    """
    n = D.shape[0] // 2
    if n <= 1:
        return np.arange(n), np.zeros(n, dtype=np.int64)
    base = np.arange(n, dtype=np.int64)
    starts = [(base, _orient_greedily(D, base))]
    if not keep_first:
        firsts = np.unique(np.linspace(0, n - 1, min(n, NN_STARTS)).round().astype(np.int64))
        starts += [_nearest_neighbour(D, int(f), o) for f in firsts for o in (0, 1)]
    near = _neighbours(D) if n > FULL_SEARCH_MAX else None
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for order, orient in starts:
        order, orient = _improve(D, order, orient, near)
        cost = _tour_cost(D, order, orient)
        if best is None or cost < best[0] - 1e-12:
            best = (cost, order, orient)
    assert best is not None
    return best[1], best[2]
