"""Independent pieces of one stage on all cores, with threads.

For kernels that release the GIL (the simplification's numba kernels,
scikit-image's skeletonisation): threads run them side by side without the
start-up and copying of processes, and inside a Dask worker or a region's
worker process as well as in the main one.  Results come back in input order,
each the value the serial call gives.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["cores", "map_largest_first"]


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def map_largest_first(fn: Callable[[T], R], items: Sequence[T],
                      sizes: Sequence[float] | None = None, *, threaded: bool = True) -> list[R]:
    """``[fn(x) for x in items]``, on a thread per core.

    The items are started largest first (``sizes``: a measure of each one's
    work; default: in order), so that the threads finish together.  With
    ``threaded`` False (too little work to be worth a pool), or on one
    core, the loop runs here.

    Examples
    --------
    >>> map_largest_first(len, ["a", "abc", "ab"], [1, 3, 2])
    [1, 3, 2]
    """
    workers = min(len(items), cores())
    if workers < 2 or not threaded:
        return [fn(x) for x in items]
    order = sorted(range(len(items)), key=lambda i: (-(sizes[i] if sizes else 0), i))
    with ThreadPoolExecutor(workers) as pool:
        done = dict(zip(order, pool.map(lambda i: fn(items[i]), order), strict=True))
    return [done[i] for i in range(len(items))]
