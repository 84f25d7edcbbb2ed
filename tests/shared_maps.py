"""The shared real crack maps, for tests: found as the benchmarks find them, or absent.

Test modules import helpers by their bare module name (``from shared_maps
import crackmap_paths``): ``tests/`` is on pytest's ``pythonpath``, so this
works under ``pytest`` and ``python3 -m pytest`` alike.
"""

from __future__ import annotations

from pathlib import Path

from doublecover.bench.data import all_maps, shared_dir

SKIP_REASON = ("real crack maps not found: set DOUBLECOVER_SHARED or put shared/ beside "
               "the repo")


def crackmap_paths() -> list[Path]:
    """Every shared real crack map, uniform then gaussian; empty without the data."""
    return all_maps() if shared_dir() is not None else []


__all__ = ["SKIP_REASON", "crackmap_paths", "shared_dir"]
