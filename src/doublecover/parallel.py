"""Independent pieces of one stage on all cores.

Two ways, for two kinds of work:

- :func:`map_largest_first`, threads: for kernels that release the GIL (the
  simplification's and the ordering's numba kernels, scikit-image's
  skeletonisation).  Threads run them side by side without the start-up and
  copying of processes, inside a Dask worker or a region's worker process
  as well as in the main one.  Python code does not gain from them: two
  threads hand the GIL to each other at every GEOS call (the site lane
  layout's three families on two threads: 0.135 -> 0.152 s).
- :func:`map_forked`, one forked child: for Python work that holds the GIL
  (the lane layout's set cover, thousands of small GEOS overlays: 0.134 ->
  0.100 s).  Only where a fork is safe (:func:`can_fork`); the child's
  results come back pickled.  Where the work touches most of the Python
  heap, copy-on-write costs more than the second core gives (HCMR's
  candidate allocations on U100: no faster), so it is not used there.

Results come back in input order, each the value the serial call gives.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["can_fork", "cores", "map_forked", "map_largest_first"]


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


def can_fork() -> bool:
    """Whether :func:`map_forked` may fork here: a POSIX fork, more than one core, no
    other Python thread alive (a fork copies only the calling thread), this process
    not itself a worker of a pool (a region's, a sweep's, Dask's: those already keep
    every core busy), and not switched off with ``DOUBLECOVER_FORK=0``."""
    import multiprocessing
    import threading

    return (hasattr(os, "fork") and cores() > 1 and threading.active_count() == 1
            and multiprocessing.parent_process() is None
            and os.environ.get("DOUBLECOVER_FORK", "1") != "0")


def map_forked(fn: Callable[[T], R], items: Sequence[T],
               sizes: Sequence[float] | None = None, *, forked: bool = True) -> list[R]:
    """``[fn(x) for x in items]``, a share of the items in one forked child process.

    For pure Python work that threads cannot share (the GIL): the items go,
    largest first (``sizes``), to the less loaded of this process and one
    child forked from it; the child sends its results back pickled.  Each
    result is the value ``fn`` gives here (``fn`` must not depend on side
    effects of the other items, and what ``fn`` changes in the child is
    lost).  Serial when ``forked`` is False, on one core, or where forking
    is not safe (:func:`can_fork`); also, should the child fail, its share is
    computed here.
    """
    import gc
    import pickle
    import warnings

    n = len(items)
    if not forked or n < 2 or not can_fork():
        return [fn(x) for x in items]
    order = sorted(range(n), key=lambda i: (-(sizes[i] if sizes else 1.0), i))
    load: list[float] = [0.0, 0.0]
    share: tuple[list[int], list[int]] = ([], [])
    for i in order:
        k = 0 if load[0] <= load[1] else 1
        share[k].append(i)
        load[k] += sizes[i] if sizes else 1.0
    read, write = os.pipe()
    with warnings.catch_warnings():
        # Python 3.12+ warns when the process has other OS threads; the Python threads
        # were checked (can_fork), and the native pools (OpenBLAS) reset themselves in a
        # fork (pthread_atfork).
        warnings.filterwarnings("ignore", message=r".*fork\(\) may lead to deadlocks",
                                category=DeprecationWarning)
        pid = os.fork()
    if pid == 0:  # the child: its share, pickled into the pipe, then out without clean-up
        try:
            # A collection would walk (and copy, page by page) the whole inherited heap.
            gc.disable()
            os.close(read)
            payload = pickle.dumps([fn(items[i]) for i in share[1]],
                                   protocol=pickle.HIGHEST_PROTOCOL)
            with os.fdopen(write, "wb") as pipe:
                pipe.write(payload)
        finally:
            os._exit(0)
    os.close(write)
    out: dict[int, R] = {}
    try:
        for i in share[0]:
            out[i] = fn(items[i])
    finally:
        with os.fdopen(read, "rb") as pipe:
            payload = pipe.read()
        os.waitpid(pid, 0)
    try:
        theirs = pickle.loads(payload)
    except Exception:  # the child failed (its error is raised again here)
        theirs = [fn(items[i]) for i in share[1]]
    out.update(zip(share[1], theirs, strict=True))
    return [out[i] for i in range(n)]
