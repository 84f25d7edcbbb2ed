"""Polish of a realised tour: local search on the order of its pieces.

The realisation of an Eulerian tour keeps the tour's order of cells and crack
edges.  Two local searches then shorten the closed chain without giving up
anything it covers:

- :func:`or_opt_items`, on whole items (a cell's sweep, a crack edge):
  or-opt moves of one item and 2-opt reversals of stretches, the variants of
  the items chosen again exactly afterwards by the realiser's Viterbi;
- :func:`polish_works`, on single works (one lane, one crack edge), each
  drivable either way: the 2-opt / or-opt kernels of
  :mod:`doublecover.routing.ordering` (the lawnmower orders its pieces with
  them), started from the tour's order and from a left-to-right sweep, and
  kept only when the chain gets shorter;
- :func:`polish_open`, the same on one robot's open path after the split.

Both are deterministic.  Beyond :data:`MAX_WORKS` pieces the work-level
search is skipped (its moves are priced on n x n matrices), beyond
:data:`MAX_ITEMS` items the item-level one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from shapely.geometry import Polygon

from doublecover.geometry import distance_matrix, is_convex
from doublecover.graphs import free_path
from doublecover.routing.chain import CONNECTION, HOP, Chain, Variant
from doublecover.routing.ordering import improve_order, order_ends
from doublecover.trajectory import Mode, Segment

#: Most works (lanes and crack edges) the work-level polish takes on.
MAX_WORKS = 1500
#: Most items (cells and crack edges) the item-level or-opt takes on: its passes are O(m^2)
#: (1,675 items of 1,500 separate cracks: 40 s of a 62 s plan; skipped, 22 s and 0.45 % longer).
MAX_ITEMS = 1500

#: Passes of the or-opt polish over the items of a realised tour.
OR_OPT_PASSES = 6


def or_opt_items(items: list[list[Variant]], choice: list[int]) -> list[int]:
    """A cyclic order of the items that shortens the chain: or-opt moves of one item.

    Each move takes one item out (joining its neighbours directly) and puts
    it between two others in its best variant there, when that shortens the
    closed chain; passes repeat until no move helps.  The variants are then
    chosen again exactly for the new order by the caller.  Each move is
    priced against every gap at once (:func:`_or_opt_pass`, O(m) work per
    move and O(m) memory on the variants flattened into arrays).
    """
    m = len(items)
    order = np.arange(m, dtype=np.int64)
    var = np.array(choice, dtype=np.int64)
    off = np.zeros(m + 1, dtype=np.int64)
    off[1:] = np.cumsum([len(it) for it in items])
    flat = [v for it in items for v in it]
    S = np.array([v.start for v in flat], dtype=float).reshape(-1, 2)
    E = np.array([v.end for v in flat], dtype=float).reshape(-1, 2)
    inner = np.array([v.inner for v in flat], dtype=float)
    rev = _reverse_table(S, E, off)
    for _ in range(OR_OPT_PASSES):
        improved = _or_opt_pass(order, var, S, E, inner, off)
        flipped = _two_opt(order, var, S, E, off, rev)
        if not (improved or flipped):
            break
    # Rotate so that the first item stays first: the chain's start is unchanged.
    out = order.tolist()
    i0 = out.index(0)
    return out[i0:] + out[:i0]


@numba.njit(cache=True)
def _dist(a: np.ndarray, b: np.ndarray) -> float:
    dx, dy = a[0] - b[0], a[1] - b[1]
    return float(np.sqrt(dx * dx + dy * dy))


@numba.njit(cache=True)
def _or_opt_pass(order: np.ndarray, var: np.ndarray, S: np.ndarray, E: np.ndarray,
                 inner: np.ndarray, off: np.ndarray) -> bool:
    """One or-opt pass of :func:`or_opt_items`, in place on ``order`` and ``var``.

    Items are taken in their order at the start of the pass; item k's
    variants are rows ``off[k]:off[k + 1]`` of ``S`` (starts), ``E`` (ends)
    and ``inner``.  An item moves when its best insertion
    (:func:`best_insertion`) costs more than 1e-9 m less than it saves where
    it is.  Returns whether any item moved.
    """
    m = order.shape[0]
    cur_s, cur_e = np.empty((m, 2)), np.empty((m, 2))
    for i in range(m):
        cur_s[i], cur_e[i] = S[off[i] + var[i]], E[off[i] + var[i]]
    pos_of = np.empty(m, dtype=np.int64)
    for p in range(m):
        pos_of[order[p]] = p
    n = max(m - 1, 0)
    rest = np.empty(n, dtype=np.int64)
    a_end, b_start = np.empty((n, 2)), np.empty((n, 2))
    improved = False
    for k in order.copy():
        pos = pos_of[k]
        prev, nxt = order[pos - 1 if pos > 0 else m - 1], order[(pos + 1) % m]
        gain = (_dist(cur_e[prev], cur_s[k]) + inner[off[k] + var[k]]
                + _dist(cur_e[k], cur_s[nxt]) - _dist(cur_e[prev], cur_s[nxt]))
        q = 0
        for p in range(m):
            if p != pos:
                rest[q] = order[p]
                q += 1
        for g in range(n):
            a_end[g], b_start[g] = cur_e[rest[g]], cur_s[rest[(g + 1) % n]]
        lo, hi = off[k], off[k + 1]
        g, v, cost = best_insertion(a_end, b_start, S[lo:hi], E[lo:hi], inner[lo:hi])
        if cost < gain - 1e-9:
            order[:g + 1] = rest[:g + 1]
            order[g + 1] = k
            order[g + 2:] = rest[g + 1:]
            for p in range(m):
                pos_of[order[p]] = p
            var[k] = v
            cur_s[k], cur_e[k] = S[lo + v], E[lo + v]
            improved = True
    return improved


@numba.njit(cache=True)
def best_insertion(a_end: np.ndarray, b_start: np.ndarray, starts: np.ndarray,
                   ends: np.ndarray, inner: np.ndarray) -> tuple[int, int, float]:
    """The least insertion cost (g, v, cost) of an item into the gaps of a chain.

    ``cost[g, v] = |a_g - s_v| + inner_v + |e_v - b_g| - |a_g - b_g|``: the
    item in variant v (start s_v, end e_v, inner length inner_v) between the
    end ``a_end[g]`` and the start ``b_start[g]`` of gap g; the first least
    (g, v) in row-major order.  One fused pass, rounding as numpy's
    ``norm(..., axis=-1)`` (``sqrt(x0 * x0 + x1 * x1)``), so the same answer as
    pricing the (G, V) matrix with numpy, without its temporaries.
    """
    best, bg, bv = np.inf, 0, 0
    for g in range(a_end.shape[0]):
        ax, ay, bx, by = a_end[g, 0], a_end[g, 1], b_start[g, 0], b_start[g, 1]
        dx, dy = ax - bx, ay - by
        joint = np.sqrt(dx * dx + dy * dy)
        for v in range(starts.shape[0]):
            dx, dy = ax - starts[v, 0], ay - starts[v, 1]
            into = np.sqrt(dx * dx + dy * dy)
            dx, dy = ends[v, 0] - bx, ends[v, 1] - by
            out = np.sqrt(dx * dx + dy * dy)
            c = into + inner[v] + out - joint
            if c < best:
                best, bg, bv = c, g, v
    return bg, bv, best


@numba.njit(cache=True)
def _reverse_table(S: np.ndarray, E: np.ndarray, off: np.ndarray) -> np.ndarray:
    """Per flattened variant of :func:`or_opt_items`: its item's variant driving it backwards.

    The first variant of the same item whose start is this one's end and whose
    end is this one's start (exactly), or the variant itself if none.
    """
    rev = np.empty(S.shape[0], dtype=np.int64)
    for k in range(off.shape[0] - 1):
        for v in range(off[k], off[k + 1]):
            rev[v] = v - off[k]
            for j in range(off[k], off[k + 1]):
                if (S[j, 0] == E[v, 0] and S[j, 1] == E[v, 1]
                        and E[j, 0] == S[v, 0] and E[j, 1] == S[v, 1]):
                    rev[v] = j - off[k]
                    break
    return rev


def _best_reversal(s: np.ndarray, e: np.ndarray) -> tuple[float, int, int]:
    """The 2-opt move (delta, i, j) of least delta: reverse positions i+1 .. j, i < j < m - 1.

    ``delta[i, j] = |e_i - e_j| + |s_{i+1} - s_{j+1}| - old_i - old_j`` with
    ``old_i = |e_i - s_{i+1}|``; ties go to the least (i, j).  Every pair is
    priced by :func:`_reversal_kernel` (O(m^2) time, O(m) memory).
    Returns ``(inf, -1, -1)`` when there is no pair (m < 3).
    """
    return _reversal_move(np.ascontiguousarray(s, dtype=float).reshape(-1, 2),
                          np.ascontiguousarray(e, dtype=float).reshape(-1, 2))


@numba.njit(cache=True)
def _reversal_move(s: np.ndarray, e: np.ndarray) -> tuple[float, int, int]:
    """:func:`_best_reversal` on contiguous (m, 2) arrays (``old_i`` rounded as numpy's
    ``norm(..., axis=1)``, ``sqrt(dx * dx + dy * dy)``)."""
    m = s.shape[0]
    s_next, old = np.empty((m, 2)), np.empty(m)
    for p in range(m):
        s_next[p] = s[(p + 1) % m]
        dx, dy = e[p, 0] - s_next[p, 0], e[p, 1] - s_next[p, 1]
        old[p] = np.sqrt(dx * dx + dy * dy)
    return _reversal_kernel(s_next, e, old)


@numba.njit(cache=True)
def _reversal_kernel(s_next: np.ndarray, e: np.ndarray, old: np.ndarray
                     ) -> tuple[float, int, int]:
    """:func:`_best_reversal` over every pair i < j < m - 1, row-major, the first least.

    Rounds as the numpy matrix ``norm(e_i - e_j) + norm(s_i - s_j) - old_i -
    old_j`` (``sqrt(dx * dx + dy * dy)``, then left to right), so the same move.
    """
    m = e.shape[0]
    best, bi, bj = np.inf, -1, -1
    for i in range(m - 2):
        ex, ey, sx, sy, oi = e[i, 0], e[i, 1], s_next[i, 0], s_next[i, 1], old[i]
        for j in range(i + 1, m - 1):
            dx, dy = ex - e[j, 0], ey - e[j, 1]
            a = np.sqrt(dx * dx + dy * dy)
            dx, dy = sx - s_next[j, 0], sy - s_next[j, 1]
            b = np.sqrt(dx * dx + dy * dy)
            d = a + b - oi - old[j]
            if d < best:
                best, bi, bj = d, i, j
    return best, bi, bj


@numba.njit(cache=True)
def _two_opt(order: np.ndarray, var: np.ndarray, S: np.ndarray, E: np.ndarray,
             off: np.ndarray, rev: np.ndarray, max_moves: int = 200) -> bool:
    """2-opt on the cyclic item order, in place: reverse a stretch (each item driven backwards).

    The best reversal (:func:`_reversal_move`) is made while it shortens the
    chain by more than 1e-9 m, at most ``max_moves`` times; ``rev`` is
    :func:`_reverse_table`.  Returns whether any stretch was reversed.
    """
    m = order.shape[0]
    s, e = np.empty((m, 2)), np.empty((m, 2))
    moved = False
    for _ in range(max_moves):
        for p in range(m):
            k = order[p]
            s[p], e[p] = S[off[k] + var[k]], E[off[k] + var[k]]
        delta, i, j = _reversal_move(s, e)
        if not delta < -1e-9:
            break
        stretch = order[i + 1:j + 1][::-1].copy()
        for k in stretch:
            var[k] = rev[off[k] + var[k]]
        order[i + 1:j + 1] = stretch
        moved = True
    return moved


def _closed_length(s: np.ndarray, e: np.ndarray, order: list[int], flip: np.ndarray) -> float:
    st = np.where(flip[order, None], e[order], s[order])
    en = np.where(flip[order, None], s[order], e[order])
    return float(np.linalg.norm(en - np.roll(st, -1, axis=0), axis=1).sum())


def _tour_start(n: int) -> tuple[list[int], np.ndarray]:
    return list(range(n)), np.zeros(n, dtype=bool)


def _sweep_start(chain: Chain, s: np.ndarray, e: np.ndarray) -> tuple[list[int], np.ndarray]:
    """A practitioner's start: lanes left to right, alternating, crack edges inserted cheapest."""
    n = len(chain.works)
    lanes = [k for k, w in enumerate(chain.works) if w.mode == Mode.EXPLORE]
    others = [k for k in range(n) if chain.works[k].mode != Mode.EXPLORE]
    lanes.sort(key=lambda k: (round(float(s[k, 0] + e[k, 0]) / 2, 6), float(s[k, 1] + e[k, 1])))
    flip = np.zeros(n, dtype=bool)
    for i, k in enumerate(lanes):
        up = s[k, 1] <= e[k, 1]
        flip[k] = up != (i % 2 == 0)
    order = lanes[:] if lanes else others[:1]
    rest = np.array([k for k in others if k not in order], dtype=np.int64)
    full = _insert_cheapest(np.array(order, dtype=np.int64), flip, s, e, rest)
    return [int(k) for k in full], flip


@numba.njit(cache=True)
def _insert_cheapest(order: np.ndarray, flip: np.ndarray, s: np.ndarray, e: np.ndarray,
                     rest: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Insert each work of ``rest`` in turn, driven either way, where it lengthens the
    closed path through ``order`` least (ties: the first gap, forward); sets ``flip``.

    Gap ``g`` runs from the end of ``order[g]`` to the start of ``order[g + 1]``
    (cyclically); the costs are the ``sqrt(dx * dx + dy * dy)`` of
    :func:`numpy.linalg.norm` over rows, added in the order of the numpy
    statement this kernel replaced (held to it bit for bit in the tests).
    """
    m = order.shape[0]
    out = np.empty(m + rest.shape[0], dtype=np.int64)
    out[:m] = order
    for k in rest:
        best_f = np.inf
        best_b = np.inf
        g_f = 0
        g_b = 0
        for g in range(m):
            a = out[g]
            b = out[(g + 1) % m]
            ex, ey = (s[a, 0], s[a, 1]) if flip[a] else (e[a, 0], e[a, 1])
            nx, ny = (e[b, 0], e[b, 1]) if flip[b] else (s[b, 0], s[b, 1])
            dx, dy = ex - nx, ey - ny
            base = np.sqrt(dx * dx + dy * dy)
            dx, dy = ex - s[k, 0], ey - s[k, 1]
            d1 = np.sqrt(dx * dx + dy * dy)
            dx, dy = e[k, 0] - nx, e[k, 1] - ny
            fwd = d1 + np.sqrt(dx * dx + dy * dy) - base
            dx, dy = ex - e[k, 0], ey - e[k, 1]
            d1 = np.sqrt(dx * dx + dy * dy)
            dx, dy = s[k, 0] - nx, s[k, 1] - ny
            bwd = d1 + np.sqrt(dx * dx + dy * dy) - base
            if fwd < best_f:
                best_f, g_f = fwd, g
            if bwd < best_b:
                best_b, g_b = bwd, g
        rev = best_b < best_f
        g = g_b if rev else g_f
        flip[k] = rev
        out[g + 2:m + 1] = out[g + 1:m].copy()
        out[g + 1] = k
        m += 1
    return out


def _end_distances(works: Sequence[Segment]) -> np.ndarray:
    """(2n, 2n) straight distances between work ends: work i starts at 2 i, ends at 2 i + 1."""
    ends = np.array([p for w in works for p in (w.xy[0], w.xy[-1])])
    return distance_matrix(ends)


def new_joint(a: Segment, b: Segment, workspace: Polygon | None) -> tuple[Segment, str]:
    """A new joint from ``a``'s end to ``b``'s start and its kind.

    Straight in a convex workspace, a free path otherwise; a hop (explore
    mode) when it joins two lanes of one cell, a connection otherwise.
    """
    convex = workspace is None or is_convex(workspace)
    path = (np.vstack([a.xy[-1], b.xy[0]]) if convex
            else free_path(a.xy[-1], b.xy[0], workspace))
    same_cell = a.mode == b.mode == Mode.EXPLORE and a.edge is not None and a.edge == b.edge
    return Segment(Mode.EXPLORE if same_cell else Mode.TRANSIT, path), (
        HOP if same_cell else CONNECTION)


def polish_works(chain: Chain, workspace: Polygon | None = None) -> Chain:
    """The chain with its works reordered (and reversed) where that shortens it.

    Joints between works that stay neighbours in the same direction keep their
    geometry and kind; a new joint is a straight move (a free path in a
    non-convex workspace): a hop when it joins two lanes of one cell, a
    connection otherwise.  The first work stays first.

    Examples
    --------
    >>> lanes = [Segment(Mode.EXPLORE, np.array([[x, 0.0], [x, 1.0]])) for x in (0, 2, 1, 3)]
    >>> joints = [Segment(Mode.TRANSIT, np.vstack([a.xy[-1], b.xy[0]]))
    ...           for a, b in zip(lanes, lanes[1:] + lanes[:1])]
    >>> chain = Chain(tuple(lanes), tuple(joints), (CONNECTION,) * 4)
    >>> round(chain.length, 3), round(polish_works(chain).length, 3)
    (13.049, 10.0)
    """
    n = len(chain.works)
    if n < 4 or n > MAX_WORKS:
        return chain
    s = np.array([w.xy[0] for w in chain.works])
    e = np.array([w.xy[-1] for w in chain.works])
    D = _end_distances(chain.works)
    best: tuple[float, list[int], np.ndarray] | None = None
    for order, flip in (_tour_start(n), _sweep_start(chain, s, e)):
        # The kernels improve an open path; the chain closes it again.
        idx, rev = improve_order(D, np.array(order), flip.astype(np.int64))
        order = [int(k) for k in idx]
        flip = np.zeros(n, dtype=bool)
        flip[idx] = rev.astype(bool)
        length = _closed_length(s, e, order, flip)
        if best is None or length < best[0] - 1e-9:
            best = (length, order, flip)
    assert best is not None
    _, order, flip = best
    i0 = order.index(0)  # the first work stays first
    order = order[i0:] + order[:i0]
    if order == list(range(n)) and not flip.any():
        return chain
    works = [chain.works[k].reversed() if flip[k] else chain.works[k] for k in order]
    joints: list[Segment] = []
    kinds: list[str] = []
    for i, k in enumerate(order):
        nk = order[(i + 1) % n]
        if nk == (k + 1) % n and not flip[k] and not flip[nk]:
            joints.append(chain.joints[k])
            kinds.append(chain.joint_kinds[k])
        else:
            joint, kind = new_joint(works[i], works[(i + 1) % n], workspace)
            joints.append(joint)
            kinds.append(kind)
    out = Chain(tuple(works), tuple(joints), tuple(kinds))
    return out if out.length < chain.length - 1e-9 else chain


def polish_open(works: list[Segment], joints: list[Segment], kinds: list[str],
                workspace: Polygon | None = None
                ) -> tuple[list[Segment], list[Segment], list[str]]:
    """One robot's open path of works, reordered where that shortens it.

    The order comes from :func:`doublecover.routing.ordering.order_ends` (the
    given order and nearest-neighbour chains, each improved by 2-opt and
    or-opt), on straight moves.

    ``joints[i]`` joins ``works[i]`` to ``works[i + 1]``; either end of the path
    may move.  Same joint rules as :func:`polish_works`.
    """
    n = len(works)
    if n < 3 or n > MAX_WORKS:
        return works, joints, kinds
    idx, rev = order_ends(_end_distances(works))
    order = [int(k) for k in idx]
    flip = np.zeros(n, dtype=bool)
    flip[idx] = rev.astype(bool)
    if order == list(range(n)) and not flip.any():
        return works, joints, kinds
    new = [works[k].reversed() if flip[k] else works[k] for k in order]
    out_j: list[Segment] = []
    out_k: list[str] = []
    for i in range(n - 1):
        k, nk = order[i], order[i + 1]
        if nk == k + 1 and not flip[k] and not flip[nk]:
            out_j.append(joints[k])
            out_k.append(kinds[k])
        else:
            joint, kind = new_joint(new[i], new[i + 1], workspace)
            out_j.append(joint)
            out_k.append(kind)
    before = sum(w.length for w in joints)
    if sum(j.length for j in out_j) < before - 1e-9:
        return new, out_j, out_k
    return works, joints, kinds
