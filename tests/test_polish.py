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
