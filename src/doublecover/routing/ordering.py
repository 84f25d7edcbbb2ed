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

from doublecover.parallel import map_largest_first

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
#: From this many pieces the starts of :func:`order_ends` are improved on all cores
#: (the kernels release the GIL).  Below it the threads' hand-overs of the GIL cost
#: more than they save (random pieces on two cores: 70 pieces 4.2 -> 4.0 ms,
#: 90 pieces 6.2 -> 4.8 ms, 300 pieces 102 -> 60 ms).
THREADED_PIECES = 90


def _tour_cost(D: np.ndarray, order: np.ndarray, orient: np.ndarray) -> float:
    S, E = 2 * order + orient, 2 * order + 1 - orient
    return float(D[E[:-1], S[1:]].sum())


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def _refresh(D: np.ndarray, order: np.ndarray, orient: np.ndarray, S: np.ndarray, E: np.ndarray,
             link: np.ndarray, lo: int, hi: int, with_links: bool) -> None:
    """Entry ``S`` and exit ``E`` end of the pieces at positions lo .. hi and, with
    ``with_links``, the links ``link[t] = D[E[t], S[t + 1]]`` that touch them."""
    n = len(order)
    lo, hi = max(lo, 0), min(hi, n - 1)
    for t in range(lo, hi + 1):
        S[t] = 2 * order[t] + orient[t]
        E[t] = 2 * order[t] + 1 - orient[t]
    if with_links:
        for t in range(max(lo - 1, 0), min(hi, n - 2) + 1):
            link[t] = D[E[t], S[t + 1]]


@numba.njit(cache=True, nogil=True)
def _run_gain(D: np.ndarray, S: np.ndarray, E: np.ndarray, i: int, last: int) -> float:
    """Length saved by taking the run at positions i .. last out (its neighbours joined)."""
    n = len(S)
    gain = 0.0
    if i > 0:
        gain += D[E[i - 1], S[i]]
    if last < n - 1:
        gain += D[E[last], S[last + 1]]
    if i > 0 and last < n - 1:
        gain -= D[E[i - 1], S[last + 1]]
    return gain


@numba.njit(cache=True, nogil=True)
def _price_slot(D: np.ndarray, S: np.ndarray, E: np.ndarray, p: int, s_first: int, e_last: int,
                gain: float, best: float, best_p: int, best_rev: bool
                ) -> tuple[float, int, bool]:
    """The better of (best, best_p, best_rev) and the run put after position p, either way."""
    n = len(S)
    pe = E[p] if p >= 0 else -1
    ns = S[p + 1] if p + 1 < n else -1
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


@numba.njit(cache=True, nogil=True)
def _scan_slots(D: np.ndarray, DT: np.ndarray, S: np.ndarray, E: np.ndarray, link: np.ndarray,
                lo: int, hi: int, s_first: int, e_last: int, gain: float, best: float,
                best_p: int, best_rev: bool) -> tuple[float, int, bool]:
    """:func:`_price_slot` over the slots after positions lo .. hi (all with a successor),
    in order: the same prices, from four rows of ``D`` and of its transpose ``DT`` (C
    order) and the current links, so that the scan reads rows, not columns."""
    fwd_in, fwd_out = DT[s_first], D[e_last]  # driven forward: pe -> s_first, e_last -> ns
    rev_in, rev_out = DT[e_last], D[s_first]  # reversed: pe -> e_last, s_first -> ns
    for p in range(lo, hi + 1):
        pe, ns = E[p], S[p + 1]
        base = link[p]
        add = -base
        add += fwd_in[pe]
        add += fwd_out[ns]
        if add - gain < best:
            best, best_p, best_rev = add - gain, p, False
        add = -base
        add += rev_in[pe]
        add += rev_out[ns]
        if add - gain < best:
            best, best_p, best_rev = add - gain, p, True
    return best, best_p, best_rev


@numba.njit(cache=True, nogil=True)
def _move_run(D: np.ndarray, order: np.ndarray, orient: np.ndarray, S: np.ndarray,
              E: np.ndarray, link: np.ndarray, i: int, last: int, p: int, rev: bool,
              work: np.ndarray, work_link: np.ndarray, with_links: bool) -> None:
    """Move the run at positions i .. last after position p (reversed if ``rev``), in place,
    with ``S``, ``E`` and (``with_links``) ``link``: a link between two pieces that were
    neighbours the same way round before is copied, only the new ones are read from ``D``.

    ``work``: (3, n) int scratch, ``work_link``: (n,) float scratch.
    """
    n = len(order)
    new_order, new_orient, src = work[0], work[1], work[2]  # src: old position, -1 if flipped
    t = 0
    for q in range(-1, n):
        if i <= q <= last:
            continue
        if q >= 0:
            new_order[t] = order[q]
            new_orient[t] = orient[q]
            src[t] = q
            t += 1
        if q == p:
            for m in range(last - i + 1):
                q2 = last - m if rev else i + m
                new_order[t] = order[q2]
                new_orient[t] = 1 - orient[q2] if rev else orient[q2]
                src[t] = -1 if rev else q2
                t += 1
    if with_links:
        for t in range(n - 1):
            a, b = src[t], src[t + 1]
            if a >= 0 and b == a + 1:
                work_link[t] = link[a]
            else:
                work_link[t] = D[2 * new_order[t] + 1 - new_orient[t],
                                 2 * new_order[t + 1] + new_orient[t + 1]]
        link[:] = work_link[: n - 1]
    order[:] = new_order
    orient[:] = new_orient
    _refresh(D, order, orient, S, E, link, 0, n - 1, False)


@numba.njit(cache=True, nogil=True)
def _two_opt(D: np.ndarray, order: np.ndarray, orient: np.ndarray, S: np.ndarray,
             E: np.ndarray, link: np.ndarray) -> bool:
    """For each i the best reversal of a run [i, j], applied in place; True if any."""
    n = len(order)
    improved = False
    for i in range(n):
        si = S[i]
        le = E[i - 1] if i > 0 else -1
        best, best_j = -1e-9, -1
        for j in range(i, n):
            ej = E[j]
            d = 0.0
            if i > 0:
                d += D[le, ej] - D[le, si]
            if j < n - 1:
                d += D[si, S[j + 1]] - link[j]
            if d < best:
                best, best_j = d, j
        if best_j >= 0:
            _reverse(order, orient, i, best_j)
            _refresh(D, order, orient, S, E, link, i, best_j, True)
            improved = True
    return improved


@numba.njit(cache=True, nogil=True)
def _or_opt(D: np.ndarray, DT: np.ndarray, order: np.ndarray, orient: np.ndarray,
            S: np.ndarray, E: np.ndarray, link: np.ndarray, max_run: int) -> bool:
    """Move runs of 1..max_run pieces to their best slot, either way round, in place.

    A slot is named by the original index ``p`` of the piece it follows (-1:
    the front).  True when some run was moved.
    """
    n = len(order)
    improved = False
    work = np.empty((3, n), dtype=np.int64)
    work_link = np.empty(n)
    for length in range(1, min(max_run, n - 1) + 1):
        for i in range(n - length + 1):
            last = i + length - 1
            s_first, e_last = S[i], E[last]
            gain = _run_gain(D, S, E, i, last)
            best, best_p, best_rev = -1e-9, -2, False
            # The slots in order: the front, then after 0 .. i - 2 and last + 1 .. n - 1.
            if i >= 1:
                best, best_p, best_rev = _price_slot(D, S, E, -1, s_first, e_last, gain, best,
                                                     best_p, best_rev)
            best, best_p, best_rev = _scan_slots(D, DT, S, E, link, 0, min(i - 2, n - 2),
                                                 s_first, e_last, gain, best, best_p, best_rev)
            best, best_p, best_rev = _scan_slots(D, DT, S, E, link, last + 1, n - 2, s_first,
                                                 e_last, gain, best, best_p, best_rev)
            if last + 1 <= n - 1:
                best, best_p, best_rev = _price_slot(D, S, E, n - 1, s_first, e_last, gain,
                                                     best, best_p, best_rev)
            if best_p == -2:
                continue
            _move_run(D, order, orient, S, E, link, i, last, best_p, best_rev, work, work_link,
                      True)
            improved = True
    return improved


@numba.njit(cache=True, nogil=True)
def _two_opt_near(D: np.ndarray, order: np.ndarray, orient: np.ndarray, S: np.ndarray,
                  E: np.ndarray, near: np.ndarray) -> bool:
    """:func:`_two_opt` over the runs [i, j] whose reversal links an end to a listed neighbour.

    ``near[e]`` lists the nearest piece ends of end ``e``; the candidate j
    for each i are those that put a neighbour of the end before position i
    (or of the entry of piece i) next to it.
    """
    n = len(order)
    pos = np.empty(n, dtype=np.int64)
    for t in range(n):
        pos[order[t]] = t
    no_links = np.empty(0)
    improved = False
    for i in range(n):
        si = S[i]
        le = E[i - 1] if i > 0 else -1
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
                ej = E[j]
                d = 0.0
                if i > 0:
                    d += D[le, ej] - D[le, si]
                if j < n - 1:
                    sn = S[j + 1]
                    d += D[si, sn] - D[ej, sn]
                if d < best:
                    best, best_j = d, j
        if best_j >= 0:
            _reverse(order, orient, i, best_j)
            _refresh(D, order, orient, S, E, no_links, i, best_j, False)
            for k in range(i, best_j + 1):
                pos[order[k]] = k
            improved = True
    return improved


@numba.njit(cache=True, nogil=True)
def _or_opt_near(D: np.ndarray, order: np.ndarray, orient: np.ndarray, S: np.ndarray,
                 E: np.ndarray, max_run: int, near: np.ndarray) -> bool:
    """:func:`_or_opt` over the slots next to a listed neighbour of the run's ends."""
    n = len(order)
    pos = np.empty(n, dtype=np.int64)
    for t in range(n):
        pos[order[t]] = t
    improved = False
    work = np.empty((3, n), dtype=np.int64)
    work_link = np.empty(n)
    for length in range(1, min(max_run, n - 1) + 1):
        for i in range(n - length + 1):
            last = i + length - 1
            s_first, e_last = S[i], E[last]
            gain = _run_gain(D, S, E, i, last)
            best, best_p, best_rev = -1e-9, -2, False
            for src_k in range(2):
                src = s_first if src_k == 0 else e_last
                for c in range(near.shape[1]):
                    e = near[src, c]
                    t = pos[e // 2]
                    p = t if (e % 2) != orient[t] else t - 1
                    if i - 1 <= p <= last:
                        continue
                    best, best_p, best_rev = _price_slot(D, S, E, p, s_first, e_last, gain,
                                                         best, best_p, best_rev)
            if best_p == -2:
                continue
            _move_run(D, order, orient, S, E, work_link, i, last, best_p, best_rev, work,
                      work_link, False)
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
             near: np.ndarray | None = None, DT: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """2-opt and or-opt to a local optimum; with ``near``, over neighbour lists only.

    ``DT``: ``D`` transposed in C order (made here when not given).
    """
    order, orient = order.astype(np.int64), orient.astype(np.int64)
    D = np.ascontiguousarray(D, dtype=float)
    DT = np.ascontiguousarray(D.T) if DT is None else DT
    n = len(order)
    S, E, link = (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
                  np.zeros(max(n - 1, 0)))
    _refresh(D, order, orient, S, E, link, 0, n - 1, near is None)
    for _ in range(MAX_PASSES):
        if near is None:
            moved = _two_opt(D, order, orient, S, E, link)
            moved = _or_opt(D, DT, order, orient, S, E, link, OR_OPT_MAX) or moved
        else:
            moved = _two_opt_near(D, order, orient, S, E, near)
            moved = _or_opt_near(D, order, orient, S, E, OR_OPT_MAX, near) or moved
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


@numba.njit(cache=True, nogil=True)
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
    base_orient = _orient_greedily(D, base)
    # (-1, 0): the given order; (f, o): the nearest-neighbour chain from piece f's end o.
    starts = [(-1, 0)]
    if not keep_first:
        firsts = np.unique(np.linspace(0, n - 1, min(n, NN_STARTS)).round().astype(np.int64))
        starts += [(int(f), o) for f in firsts for o in (0, 1)]
    near = _neighbours(D) if n > FULL_SEARCH_MAX else None
    D = np.ascontiguousarray(D, dtype=float)
    DT = np.ascontiguousarray(D.T)

    def improved(start: tuple[int, int]) -> tuple[float, np.ndarray, np.ndarray]:
        first, flip = start
        order, orient = ((base, base_orient) if first < 0
                         else _nearest_neighbour(D, first, flip))
        order, orient = _improve(D, order, orient, near, DT)
        return _tour_cost(D, order, orient), order, orient

    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for cost, order, orient in map_largest_first(improved, starts,
                                                  threaded=n >= THREADED_PIECES):
        if best is None or cost < best[0] - 1e-12:
            best = (cost, order, orient)
    assert best is not None
    return best[1], best[2]
