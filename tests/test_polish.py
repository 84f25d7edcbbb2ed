"""The polish's kernels make the moves the numpy matrices price; the ordering's
neighbour-list search keeps its invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import doublecover.routing.polish as polish


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(0, 420), lattice=st.booleans())
def test_two_opt_move_is_the_numpy_matrix_argmin(seed, m, lattice) -> None:
    """The 2-opt kernel returns the numpy delta matrix's first least pair and its
    value bit for bit (the moves the polish made before the kernel)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, 10, (m, 2))
    e = s + rng.normal(0, 0.4, (m, 2))
    if lattice:  # ties between moves
        s, e = np.round(s), np.round(e)
    got = polish._best_reversal(s, e)
    if m < 3:
        assert got == (np.inf, -1, -1)
        return
    s_next = np.roll(s, -1, axis=0)
    old = np.linalg.norm(e - s_next, axis=1)
    delta = (np.linalg.norm(e[:, None] - e[None], axis=2)
             + np.linalg.norm(s_next[:, None] - s_next[None], axis=2)
             - old[:, None] - old[None, :])
    i, j = np.indices(delta.shape)
    delta[(j <= i) | (j >= m - 1)] = np.inf
    bi, bj = np.unravel_index(int(np.argmin(delta)), delta.shape)
    assert got == (delta[bi, bj], bi, bj)


@settings(max_examples=200, deadline=None)
@given(g=st.integers(1, 60), v=st.integers(1, 5), seed=st.integers(0, 2**32 - 1),
       scale=st.floats(1e-4, 10.0), ties=st.booleans())
def test_best_insertion_is_the_numpy_matrix_argmin(g, v, seed, scale, ties):
    """The fused or-opt kernel returns the numpy (G, V) cost matrix's first argmin and
    its value bit for bit (so the polish makes the same moves as before the kernel)."""
    from doublecover.routing.polish import best_insertion

    rng = np.random.default_rng(seed)
    a_end = rng.uniform(0, 5, (g, 2))
    b_start = a_end + rng.normal(0, scale, (g, 2))
    if ties:  # repeated gaps and variants: the first least (g, v) wins
        a_end[::2], b_start[::2] = a_end[0], b_start[0]
    starts = rng.uniform(0, 5, (v, 2))
    ends = starts + rng.normal(0, scale, (v, 2))
    inner = rng.uniform(0, 1, v)
    if ties:
        starts[1::2], ends[1::2], inner[1::2] = starts[0], ends[0], inner[0]
    cost = (np.linalg.norm(a_end[:, None, :] - starts[None, :, :], axis=2) + inner[None, :]
            + np.linalg.norm(ends[None, :, :] - b_start[:, None, :], axis=2)
            - np.linalg.norm(a_end - b_start, axis=1)[:, None])
    gi, vi = np.unravel_index(int(np.argmin(cost)), cost.shape)
    assert best_insertion(a_end, b_start, starts, ends, inner) == (gi, vi, cost[gi, vi])


def _insert_cheapest_numpy(order, flip, s, e, rest):
    """The sweep start's cheapest insertion as first written, on numpy rows."""
    order = list(order)
    for k in rest:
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
    return order


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_lanes=st.integers(1, 40), n_rest=st.integers(0, 60),
       lattice=st.booleans())
def test_cheapest_insertion_is_the_numpy_statement(seed, n_lanes, n_rest, lattice) -> None:
    """The sweep start's insertion kernel makes the numpy statement's choices bit for bit:
    the same order and the same directions, ties (a lattice) included."""
    rng = np.random.default_rng(seed)
    n = n_lanes + n_rest
    s = rng.uniform(0, 10, (n, 2))
    e = s + rng.normal(0, 0.5, (n, 2))
    if lattice:
        s, e = np.round(s), np.round(e)
    flip = rng.random(n) < 0.5
    order = list(rng.permutation(n_lanes))
    rest = list(n_lanes + rng.permutation(n_rest))
    want_flip = flip.copy()
    want = _insert_cheapest_numpy(order, want_flip, s, e, rest)
    got = polish._insert_cheapest(np.array(order, dtype=np.int64), flip, s, e,
                                  np.array(rest, dtype=np.int64))
    assert got.tolist() == want
    assert np.array_equal(flip, want_flip)


# ------------------------------------------------- neighbour-list ordering

@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(301, 700))
def test_neighbour_list_ordering_is_a_permutation_no_longer_than_its_starts(
        seed: int, n: int) -> None:
    """Beyond FULL_SEARCH_MAX pieces: a valid order, never longer than the
    given order or a nearest-neighbour chain it started from, and a local
    optimum of the listed moves (a second search changes nothing)."""
    from doublecover.routing import ordering

    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 10, (n, 2))
    ends = np.empty((2 * n, 2))
    ends[0::2], ends[1::2] = a, a + rng.normal(0, 0.3, (n, 2))
    D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    assert n > ordering.FULL_SEARCH_MAX
    order, rev = ordering.order_ends(D)
    assert sorted(order.tolist()) == list(range(n))
    cost = ordering._tour_cost(D, order, rev)
    base = np.arange(n)
    assert cost <= ordering._tour_cost(D, base, ordering._orient_greedily(D, base)) + 1e-9
    assert cost <= ordering._tour_cost(D, *ordering._nearest_neighbour(D, 0, 0)) + 1e-9
    again = ordering.improve_order(D, order, rev)
    assert ordering._tour_cost(D, *again) == pytest.approx(cost, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 80), lattice=st.booleans(),
       keep_first=st.booleans())
def test_threaded_order_search_is_the_serial_one(seed: int, n: int, lattice: bool,
                                                 keep_first: bool) -> None:
    """The starts improved on a thread pool give the serial search's order bit for bit."""
    from unittest import mock

    from doublecover.routing import ordering

    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 10, (n, 2))
    ends = np.empty((2 * n, 2))
    ends[0::2], ends[1::2] = a, a + rng.normal(0, 0.5, (n, 2))
    if lattice:  # ties between orders
        ends = np.round(ends)
    D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    with mock.patch.object(ordering, "THREADED_PIECES", 10**9):
        serial = ordering.order_ends(D, keep_first=keep_first)
    with mock.patch.object(ordering, "THREADED_PIECES", 0):
        threaded = ordering.order_ends(D, keep_first=keep_first)
    assert np.array_equal(serial[0], threaded[0]) and np.array_equal(serial[1], threaded[1])


def _variant(start: np.ndarray, end: np.ndarray, inner: float):
    from doublecover.routing.chain import Variant

    v = Variant(start=start, end=end, works=(), hops=())
    v.__dict__["inner"] = inner  # the cached length of hops the test does not build
    return v


def _or_opt_reference(items, choice):
    """The item-level or-opt as plain Python (the statement the kernels replaced)."""
    m, order, var = len(items), list(range(len(items))), list(choice)
    starts = [np.array([v.start for v in it]) for it in items]
    ends = [np.array([v.end for v in it]) for it in items]
    inner = [np.array([v.inner for v in it]) for it in items]

    def dist(a, b):
        d = a - b
        return float(np.sqrt(d[0] * d[0] + d[1] * d[1]))

    def rev(it, v):
        return next((j for j, c in enumerate(it) if np.array_equal(c.start, it[v].end)
                     and np.array_equal(c.end, it[v].start)), v)

    for _ in range(polish.OR_OPT_PASSES):
        improved = False
        for k in list(order):
            cs = [starts[i][var[i]] for i in range(m)]
            ce = [ends[i][var[i]] for i in range(m)]
            pos = order.index(k)
            prev, nxt = order[pos - 1], order[(pos + 1) % m]
            gain = (dist(ce[prev], cs[k]) + inner[k][var[k]] + dist(ce[k], cs[nxt])
                    - dist(ce[prev], cs[nxt]))
            rest = order[:pos] + order[pos + 1:]
            best = (np.inf, 0, 0)
            for g in range(len(rest)):
                a, b = ce[rest[g]], cs[rest[(g + 1) % len(rest)]]
                for v in range(len(items[k])):
                    c = dist(a, starts[k][v]) + inner[k][v] + dist(ends[k][v], b) - dist(a, b)
                    if c < best[0]:
                        best = (c, g, v)
            if best[0] < gain - 1e-9:
                order = rest[:best[1] + 1] + [k] + rest[best[1] + 1:]
                var[k] = best[2]
                improved = True
        for _ in range(200):  # 2-opt on the item order
            s = np.array([starts[k][var[k]] for k in order])
            e = np.array([ends[k][var[k]] for k in order])
            delta, i, j = polish._best_reversal(s, e)
            if not delta < -1e-9:
                break
            stretch = order[i + 1:j + 1][::-1]
            for k in stretch:
                var[k] = rev(items[k], var[k])
            order = order[:i + 1] + stretch + order[j + 1:]
            improved = True
        if not improved:
            break
    i0 = order.index(0)
    return order[i0:] + order[:i0]


@settings(max_examples=80, deadline=None)
@given(m=st.integers(1, 40), seed=st.integers(0, 2**32 - 1), lattice=st.booleans())
def test_or_opt_kernels_make_the_moves_of_the_plain_statement(m, seed, lattice) -> None:
    """The numba or-opt pass and 2-opt give the order of the plain-Python statement
    (random items of one to three variants, reversible ones among them, ties on a
    lattice), a permutation that keeps item 0 first."""
    rng = np.random.default_rng(seed)
    items = []
    for _ in range(m):
        s = rng.uniform(0, 10, 2)
        e = s + rng.normal(0, 1.0, 2)
        if lattice:
            s, e = np.round(s), np.round(e)
        inner = float(rng.uniform(0, 2))
        it = [_variant(s, e, inner)]
        if rng.random() < 0.6:
            it.append(_variant(e.copy(), s.copy(), inner))  # the same item driven backwards
        if rng.random() < 0.3:
            s2 = np.round(s + 1.0) if lattice else s + rng.normal(0, 0.5, 2)
            it.append(_variant(s2, e.copy(), inner + 0.5))
        items.append(it)
    choice = [int(rng.integers(len(it))) for it in items]
    got = polish.or_opt_items(items, choice)
    assert sorted(got) == list(range(m)) and got[0] == 0
    assert got == _or_opt_reference(items, choice)


def _viterbi_reference(items) -> list[int]:
    """The realiser's cyclic Viterbi as numpy matrices (the code before the kernel)."""
    m = len(items)
    starts = [np.array([v.start for v in it]) for it in items]
    ends = [np.array([v.end for v in it]) for it in items]
    inner = [np.array([v.inner for v in it]) for it in items]
    best_total, best_choice = np.inf, []
    for s0 in range(len(items[0])):
        cost = np.full(len(items[0]), np.inf)
        cost[s0] = inner[0][s0]
        back = []
        for k in range(1, m):
            d = np.linalg.norm(ends[k - 1][:, None] - starts[k][None], axis=2)
            tot = cost[:, None] + d + inner[k][None, :]
            back.append(np.argmin(tot, axis=0))
            cost = tot[back[-1], np.arange(tot.shape[1])]
        close = cost + np.linalg.norm(ends[m - 1] - starts[0][s0], axis=1)
        last = int(np.argmin(close))
        if close[last] < best_total - 1e-12:
            best_total = float(close[last])
            choice = [last]
            for bp in reversed(back):
                choice.append(int(bp[choice[-1]]))
            best_choice = choice[::-1]
    return best_choice


@settings(max_examples=80, deadline=None)
@given(m=st.integers(1, 40), seed=st.integers(0, 2**32 - 1), lattice=st.booleans())
def test_viterbi_kernel_chooses_the_variants_of_the_numpy_statement(m, seed, lattice) -> None:
    """The realiser's numba Viterbi picks the variants of the numpy matrices (ties on a
    lattice included), and no other choice closes the chain shorter."""
    from doublecover.routing.realise import _best_variants

    rng = np.random.default_rng(seed)
    items = []
    for _ in range(m):
        it = []
        for _ in range(int(rng.integers(1, 9))):
            s, e = rng.uniform(0, 10, 2), rng.uniform(0, 10, 2)
            if lattice:
                s, e = np.round(s), np.round(e)
            it.append(_variant(s, e, float(np.round(rng.uniform(0, 2), 1 if lattice else 9))))
        items.append(it)
    got = _best_variants(items)
    assert got == _viterbi_reference(items)

    def closed(choice):
        vs = [it[c] for it, c in zip(items, choice, strict=True)]
        return sum(v.inner + float(np.linalg.norm(v.end - vs[(k + 1) % m].start))
                   for k, v in enumerate(vs))

    for _ in range(20):
        other = [int(rng.integers(len(it))) for it in items]
        assert closed(got) <= closed(other) + 1e-9
