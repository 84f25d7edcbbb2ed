"""Dask's overhead on region planning, timed inside each task.

Usage::

    python benchmarks/bench_dask.py [--k 6] [--robots 6] [--modes jobs dask dask-noprof]
                                    [--planners hcmr lawnmower]

Plans ``gen:uniform:100:0:K`` (K x K paper tiles, ``--regions auto``) with
each planner (HCMR and the lawnmower by default) once per mode: ``jobs`` (a
``ProcessPoolExecutor`` of 2 processes, as ``--jobs 2``), ``dask`` (a
``LocalCluster`` of 2 worker processes, one thread each, Dask's defaults) and
``dask-noprof`` (the same without Dask's statistical profiler,
``distributed.worker.profile.enabled: False``).  Each task measures its own
thread CPU time and its process's CPU time while it ran: their difference is
what the worker's other threads (event loop, profiler) took.  Prints one JSON
row per planner and mode: wall [s], the sums over the regions of thread and
process CPU [s], path [m], task time [s] and the plan's SHA-256 (the same in
every mode of a planner).  The machine's load inflates the wall times; the CPU columns
within one run are the comparison.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time


def timed_region(task):
    """:func:`doublecover.regions.plan_region` with its thread and process CPU [s]."""
    from doublecover.regions import plan_region

    t0, p0 = time.thread_time(), time.process_time()
    result = plan_region(task)
    return result, time.thread_time() - t0, time.process_time() - p0


def one_mode(mode: str, k: int, n: int, planner: str = "hcmr") -> dict:
    from doublecover.bench.runner import load_map
    from doublecover.regions import plan_regions
    from doublecover.scenario import TeamParams

    sc, _ = load_map(f"gen:uniform:100:0:{k}")
    sc = sc.replace(team=TeamParams(n_robots=n, alpha=sc.team.alpha))
    cpu: list[tuple[float, float]] = []

    def runner(tasks):
        if mode == "jobs":
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(2) as pool:
                out = list(pool.map(timed_region, tasks, chunksize=1))
        else:
            import dask
            from distributed import Client, LocalCluster, as_completed

            conf = {"distributed.worker.profile.enabled": mode != "dask-noprof"}
            with (dask.config.set(conf),
                  LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None) as cl,
                  Client(cl) as client):
                out = [f.result() for f in
                       as_completed(client.map(timed_region, list(tasks), pure=False))]
        cpu.extend((a, b) for _, a, b in out)
        return sorted((o[0] for o in out), key=lambda r: r.index)

    t = time.perf_counter()
    plan = plan_regions(sc, planner=planner, seed=0, regions="auto", runner=runner)
    return {"mode": mode, "planner": planner, "k": k, "n_robots": n, "regions": len(cpu),
            "wall_s": round(time.perf_counter() - t, 1),
            "thread_cpu_s": round(sum(a for a, _ in cpu), 1),
            "process_cpu_s": round(sum(b for _, b in cpu), 1),
            "path_m": round(plan.metrics["total_path_length_m"], 1),
            "task_time_s": round(plan.metrics["task_time_s"], 1),
            "plan_sha256": hashlib.sha256(plan.to_json().encode()).hexdigest()[:16]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=6, help="mosaic side in paper tiles")
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--modes", nargs="+", default=["jobs", "dask", "dask-noprof"])
    ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
    args = ap.parse_args()
    for planner in args.planners:
        for mode in args.modes:
            print(json.dumps(one_mode(mode, args.k, args.robots, planner)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
