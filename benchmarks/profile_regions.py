"""Profile a region-planned mosaic in one process (cProfile, ``jobs=1``) and time each region.

Usage::

    prlimit --as=6000000000 -- python3 benchmarks/profile_regions.py K N PLANNER OUT

plans ``gen:uniform:100:0:K`` (K x K paper tiles) with N robots in regions
(``--regions auto``), prints the CPU time, peak RSS, the plan's stage timings and
the cProfile listings (cumulative and internal time), and writes ``OUT.prof``
(the profile) and ``OUT.per.json`` (per region: index, CPU seconds, stage
timings, path [m], task time [s], time lower bound [s]).
"""

from __future__ import annotations

import cProfile
import json
import pstats
import resource
import sys
import time

import doublecover.regions as regions
from doublecover.bench.runner import load_map
from doublecover.scenario import TeamParams


def main() -> int:
    k, n, planner, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
    sc, _ = load_map(f"gen:uniform:100:0:{k}")
    sc = sc.replace(team=TeamParams(n_robots=n, alpha=sc.team.alpha))
    plain = regions.plan_region
    per: list = []

    def timed(task):
        t = time.process_time()
        r = plain(task)
        m = r.plan.metrics
        per.append((task.index, time.process_time() - t, r.plan.timings,
                    m["total_path_length_m"], m["task_time_s"], m["lower_bound_time_s"]))
        return r

    regions.plan_region = timed  # run_tasks(jobs=1) calls it in this process
    prof = cProfile.Profile()
    t0 = time.process_time()
    prof.enable()
    p = regions.plan_regions(sc, planner=planner, seed=0, regions="auto", jobs=1)
    prof.disable()
    print("cpu", time.process_time() - t0,
          "rss_mib", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    print("timings", json.dumps({k: round(v, 2) for k, v in p.timings.items()}))
    print("path", p.metrics["total_path_length_m"], "task", p.metrics["task_time_s"])
    prof.dump_stats(out + ".prof")
    with open(out + ".per.json", "w", encoding="utf-8") as fh:
        json.dump(per, fh)
    stats = pstats.Stats(prof)
    stats.sort_stats("cumulative").print_stats(60)
    stats.sort_stats("tottime").print_stats(40)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
