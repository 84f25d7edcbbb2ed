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

from doublecover.geometry import distance_matrix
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
    priced against every gap at once (O(m) numpy work on arrays kept per
    item, O(m) memory).
    """
    m = len(items)
    order = list(range(m))
    var = list(choice)
    starts = [np.array([v.start for v in it]) for it in items]
    ends = [np.array([v.end for v in it]) for it in items]
    inner = [np.array([v.inner for v in it]) for it in items]
    # The chosen variant's start and end of every item (rows: item ids).
    cur_s = np.array([starts[i][var[i]] for i in range(m)])
    cur_e = np.array([ends[i][var[i]] for i in range(m)])
    for _ in range(OR_OPT_PASSES):
        improved = False
        for k in list(order):
            pos = order.index(k)
            prev, nxt = order[pos - 1], order[(pos + 1) % m]
            pe, ns = cur_e[prev], cur_s[nxt]
            gain = (_norm(pe - cur_s[k]) + inner[k][var[k]]
                    + _norm(cur_e[k] - ns) - _norm(pe - ns))
            rest = np.array(order[:pos] + order[pos + 1:])
            g, v, cost = best_insertion(cur_e[rest], cur_s[np.roll(rest, -1)], starts[k],
                                        ends[k], inner[k])
            if cost < gain - 1e-9:
                rl = rest.tolist()
                order = rl[:g + 1] + [k] + rl[g + 1:]
                var[k] = int(v)
                cur_s[k], cur_e[k] = starts[k][var[k]], ends[k][var[k]]
                improved = True
        order, var, flipped = _two_opt(order, var, items, starts, ends)
        if flipped:
            cur_s = np.array([starts[i][var[i]] for i in range(m)])
            cur_e = np.array([ends[i][var[i]] for i in range(m)])
        improved = improved or flipped
        if not improved:
            break
    # Rotate so that the first item stays first: the chain's start is unchanged.
    i0 = order.index(0)
    return order[i0:] + order[:i0]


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


def _norm(d: np.ndarray) -> float:
    """``np.linalg.norm(d)`` of a vector, the same arithmetic without its checks (hot loop)."""
    return float(np.sqrt(d.dot(d)))


def _reverse_variant(cands: list[Variant], v: int) -> int:
    """The variant driving variant ``v``'s geometry backwards (``v`` itself if none)."""
    for j, c in enumerate(cands):
        if np.array_equal(c.start, cands[v].end) and np.array_equal(c.end, cands[v].start):
            return j
    return v


def _best_reversal(s: np.ndarray, e: np.ndarray) -> tuple[float, int, int]:
    """The 2-opt move (delta, i, j) of least delta: reverse positions i+1 .. j, i < j < m - 1.

    ``delta[i, j] = |e_i - e_j| + |s_{i+1} - s_{j+1}| - old_i - old_j`` with
    ``old_i = |e_i - s_{i+1}|``; ties go to the least (i, j).  Every pair is
    priced by :func:`_reversal_kernel` (O(m^2) time, O(m) memory).
    Returns ``(inf, -1, -1)`` when there is no pair (m < 3).
    """
    s_next = np.roll(s, -1, axis=0)
    old = np.linalg.norm(e - s_next, axis=1)
    return _reversal_kernel(np.ascontiguousarray(s_next, dtype=float),
                            np.ascontiguousarray(e, dtype=float), old)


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


def _two_opt(order: list[int], var: list[int], items: list[list[Variant]],
             starts: list[np.ndarray], ends: list[np.ndarray], max_moves: int = 200
             ) -> tuple[list[int], list[int], bool]:
    """2-opt on the cyclic item order: reverse a stretch (each item driven backwards)."""
    moved = False
    for _ in range(max_moves):
        s = np.array([starts[k][var[k]] for k in order])
        e = np.array([ends[k][var[k]] for k in order])
        delta, i, j = _best_reversal(s, e)
        if not delta < -1e-9:
            break
        stretch = order[i + 1:j + 1][::-1]
        for k in stretch:
            var[k] = _reverse_variant(items[k], var[k])
        order = order[:i + 1] + stretch + order[j + 1:]
        moved = True
    return order, var, moved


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
    for k in others:
        if k in order:
            continue
        r = np.array(order)
        ends = np.where(flip[r, None], s[r], e[r])
        nexts = np.roll(np.where(flip[r, None], e[r], s[r]), -1, axis=0)
        base = np.linalg.norm(ends - nexts, axis=1)
        fwd = np.linalg.norm(ends - s[k], axis=1) + np.linalg.norm(e[k] - nexts, axis=1) - base
        bwd = np.linalg.norm(ends - e[k], axis=1) + np.linalg.norm(s[k] - nexts, axis=1) - base
        g_f, g_b = int(np.argmin(fwd)), int(np.argmin(bwd))
        rev = bool(bwd[g_b] < fwd[g_f])
        g = g_b if rev else g_f
        flip[k] = rev
        order.insert(g + 1, k)
    return order, flip


def _end_distances(works: Sequence[Segment]) -> np.ndarray:
    """(2n, 2n) straight distances between work ends: work i starts at 2 i, ends at 2 i + 1."""
    ends = np.array([p for w in works for p in (w.xy[0], w.xy[-1])])
    return distance_matrix(ends)


def new_joint(a: Segment, b: Segment, workspace: Polygon | None) -> tuple[Segment, str]:
    """A new joint from ``a``'s end to ``b``'s start and its kind.

    Straight in a convex workspace, a free path otherwise; a hop (explore
    mode) when it joins two lanes of one cell, a connection otherwise.
    """
    convex = workspace is None or workspace.equals(workspace.convex_hull)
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
