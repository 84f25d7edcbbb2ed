"""The parallel maps give the serial results, in order, and fail as the serial call would."""

from __future__ import annotations

import os
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from doublecover import parallel


@settings(max_examples=30, deadline=None)
@given(items=st.lists(st.integers(-50, 50), max_size=12), threaded=st.booleans())
def test_threads_give_the_serial_results_in_order(items: list[int], threaded: bool) -> None:
    sizes = [abs(x) for x in items]
    got = parallel.map_largest_first(lambda x: x * x - 3 * x, items, sizes, threaded=threaded)
    assert got == [x * x - 3 * x for x in items]


def needs_fork(test):
    """Run ``test`` only where :func:`parallel.can_fork` holds when it runs (another
    test may have left a thread alive)."""
    import functools

    @functools.wraps(test)
    def run(*args, **kwargs):
        if not parallel.can_fork():
            pytest.skip("no safe fork here (one core, another thread alive, or no fork)")
        return test(*args, **kwargs)

    return run


@needs_fork
@pytest.mark.parametrize("n", [2, 3, 7])
def test_forked_child_s_share_comes_back_in_order(n: int) -> None:
    items = [np.arange(k, k + 5, dtype=float) for k in range(n)]
    pids: list[int] = []

    def fn(a: np.ndarray) -> tuple[int, np.ndarray]:
        return os.getpid(), a * 2.0

    got = parallel.map_forked(fn, items, [float(k) for k in range(n)])
    for (pid, value), a in zip(got, items, strict=True):
        np.testing.assert_array_equal(value, a * 2.0)
        pids.append(pid)
    # Two processes shared the work: this one and a child, now reaped.
    assert os.getpid() in pids and len(set(pids)) == 2
    child = next(p for p in pids if p != os.getpid())
    with pytest.raises(ChildProcessError):
        os.waitpid(child, os.WNOHANG)


@needs_fork
def test_forked_failing_child_share_is_computed_here_and_fails_as_serial() -> None:
    # The child's share raises there; recomputed here, it raises the same error here.
    def fn(x: int) -> int:
        if x == 1:
            raise ValueError("one is refused")
        return x

    with pytest.raises(ValueError, match="one is refused"):
        parallel.map_forked(fn, [0, 1], [1.0, 0.0])  # item 1 is the child's


@needs_fork
def test_forked_failure_here_still_reaps_the_child() -> None:
    me = os.getpid()
    seen: list[int] = []

    def fn(x: int) -> int:
        seen.append(os.getpid())
        if os.getpid() == me:
            raise KeyError(x)
        return x

    with pytest.raises(KeyError):
        parallel.map_forked(fn, [0, 1, 2, 3], [1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)  # no child left behind


def test_no_fork_where_it_is_not_safe() -> None:
    with mock.patch.dict(os.environ, {"DOUBLECOVER_FORK": "0"}):
        assert not parallel.can_fork()
        got = parallel.map_forked(lambda x: (x, os.getpid()), [1, 2], [1.0, 1.0])
        assert got == [(1, os.getpid()), (2, os.getpid())]
    with mock.patch.object(parallel, "cores", return_value=1):
        assert not parallel.can_fork()
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1) as pool:  # a pool's worker leaves the cores to the pool
        assert pool.submit(parallel.can_fork).result() is False


def test_the_fork_tests_run_in_a_fresh_process_when_they_cannot_here() -> None:
    """In a long test session another test may leave a thread alive, so the fork tests
    above skip: then they run in a process of their own, where nothing else runs."""
    import subprocess
    import sys

    if parallel.can_fork():
        return  # they ran above
    if not hasattr(os, "fork") or parallel.cores() < 2:
        pytest.skip("no fork or one core: map_forked is serial here")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-k", "forked",
         __file__], capture_output=True, text=True, timeout=300,
        env={k: v for k, v in os.environ.items() if k != "DOUBLECOVER_FORK"})
    summary = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr
    assert proc.returncode == 0, summary
    assert "5 passed" in summary and "skipped" not in summary, summary

