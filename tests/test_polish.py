"""The polish's neighbour-restricted 2-opt picks the same move as the dense matrix."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import doublecover.routing.polish as polish


def _dense(s: np.ndarray, e: np.ndarray, monkeypatch: pytest.MonkeyPatch):
    with monkeypatch.context() as mp:
        mp.setattr(polish, "TWO_OPT_DENSE_MAX", 10**9)
        return polish._best_reversal(s, e)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(polish.TWO_OPT_DENSE_MAX + 1, 420),
       lattice=st.booleans())
def test_neighbour_two_opt_move_equals_the_dense_one(seed, m, lattice) -> None:
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, 10, (m, 2))
    e = s + rng.normal(0, 0.4, (m, 2))
    if lattice:  # ties between moves
        s, e = np.round(s), np.round(e)
    with pytest.MonkeyPatch.context() as mp:
        dense = _dense(s, e, mp)
    sparse = polish._best_reversal(s, e)
    if dense[0] < -1e-9:  # an improving move: the same one
        assert sparse[1:] == dense[1:]
        assert sparse[0] == pytest.approx(dense[0], abs=1e-12)
    else:
        assert not sparse[0] < -1e-9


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
