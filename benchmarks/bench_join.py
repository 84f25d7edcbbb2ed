"""The region join's whole-site free area (:func:`doublecover.regions.true_free_area`) at scale.

Usage::

    python benchmarks/bench_join.py [--sides 10 20 32]

Builds a synthetic region-planned site without planning it: k x k paper-sized
regions (4.7 m x 4.5 m), each with 15 random crack segments, its A_w the
region less the segments' r-buffers.  Times ``true_free_area`` (the part of
the join that once intersected every region with the whole border band, so
grew with the square of the regions) and prints one JSON row per k: regions,
seconds, the free area [m^2].
"""

from __future__ import annotations

import argparse
import json
import time
from types import SimpleNamespace

import numpy as np
import shapely
from shapely.geometry import box

from doublecover.regions import true_free_area

R = 0.236  # the paper robot's sensing radius [m]


def synthetic_site(k: int, seed: int = 0) -> tuple[list, list]:
    rng = np.random.default_rng(seed)
    regions, results = [], []
    for i in range(k):
        for j in range(k):
            lo = np.array([i * 4.7, j * 4.5])
            hi = lo + [4.7, 4.5]
            p = rng.uniform(lo, hi, (15, 2))
            q = np.clip(p + rng.normal(0, 0.5, (15, 2)), lo, hi)
            lines = np.stack([p, q], axis=1)
            cell = box(*lo, *hi)
            free = cell.difference(shapely.union_all(shapely.buffer(shapely.linestrings(lines),
                                                                    R)))
            regions.append(SimpleNamespace(polygon=cell))
            results.append(SimpleNamespace(free=free, service_lines=lines))
    return regions, results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[10, 20, 32])
    args = ap.parse_args()
    for k in args.sides:
        regions, results = synthetic_site(k)
        t = time.perf_counter()
        area = true_free_area(results, regions, R)
        print(json.dumps({"regions": k * k, "seconds": round(time.perf_counter() - t, 3),
                          "free_area_m2": area}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
