"""Regions for large sites (issue 10, part 2): scaling to 100x and 1,000x, cost of cutting.

Maps: k x k mosaics of generated uniform density-100 paper-sized tiles (the
``gen:uniform:100:0:k`` maps of ``doublecover bench scaling``).  Each run is a
fresh subprocess under ``prlimit --as`` (8 GB) so its peak RSS is its own:
``rss_main`` is the planning process, ``rss_worker`` the largest worker
process (ru_maxrss of the reaped children), ``rss_total`` = main + jobs x
worker, an upper bound of the whole run's resident memory.

Modes: ``whole`` (:func:`doublecover.pipeline.plan`, one piece),
``regions`` (:func:`doublecover.regions.plan_regions`, ``--jobs``),
``dask`` (the same on a Dask ``LocalCluster`` of 2 worker processes; the
plan's SHA-256 is compared with the ``regions`` run's).

Usage::

    python benchmarks/bench_regions.py --runs 1:3:whole,1:3:regions ... --out results.jsonl
    python benchmarks/bench_regions.py --report results.jsonl --md OUT.md
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

MEMORY_CAP = 8_000_000_000


def one_run(k: int, n: int, mode: str, planner: str, jobs: int, regions: str) -> dict:
    from doublecover.bench.runner import load_map
    from doublecover.pipeline import plan
    from doublecover.regions import plan_regions
    from doublecover.scenario import TeamParams

    sc, _ = load_map(f"gen:uniform:100:0:{k}")
    sc = sc.replace(team=TeamParams(n_robots=n, alpha=sc.team.alpha))
    t0 = time.perf_counter()
    if mode == "whole":
        p = plan(sc, planner=planner, seed=0)
    elif mode == "regions":
        p = plan_regions(sc, planner=planner, seed=0, regions=regions, jobs=jobs)
    else:
        from distributed import LocalCluster

        with LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            p = plan_regions(sc, planner=planner, seed=0, regions=regions,
                             scheduler=cluster.scheduler_address)
    wall = time.perf_counter() - t0
    m = p.metrics
    me, kids = (resource.getrusage(resource.RUSAGE_SELF),
                resource.getrusage(resource.RUSAGE_CHILDREN))
    main, child = me.ru_maxrss / 2**10, kids.ru_maxrss / 2**10
    cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
    workers = jobs if len(p.info.get("regions", [])) > 1 else 0
    return {"k": k, "area_factor": k * k, "n_robots": n, "mode": mode, "planner": planner,
            "regions": len(p.info.get("regions", [])) or 1, "jobs": workers,
            "wall_s": wall, "cpu_s": cpu, "planning_time_s": m["planning_time_s"],
            "path_m": m["total_path_length_m"], "task_time_s": m["task_time_s"],
            "sensor_coverage": m["sensor_coverage"], "filling_coverage": m["filling_coverage"],
            "conflicts": m["conflicts"], "lb_path_m": m["lower_bound_path_m"],
            "lb_time_s": m["lower_bound_time_s"], "crack_length_m": m["crack_length_m"],
            "rss_main_mb": main, "rss_worker_mb": child,
            "rss_total_mb": main + workers * child,
            "plan_sha256": hashlib.sha256(p.to_json().encode()).hexdigest()}


def run_all(specs: list[str], out: Path, planner_default: str, jobs: int) -> None:
    for spec in specs:
        parts = spec.split(":")
        k, n, mode = int(parts[0]), int(parts[1]), parts[2]
        planner = parts[3] if len(parts) > 3 else planner_default
        regions = parts[4] if len(parts) > 4 else "auto"
        cmd = ["prlimit", f"--as={MEMORY_CAP}", "--", sys.executable, __file__, "--one",
               f"{k}:{n}:{mode}:{planner}:{regions}", "--jobs", str(jobs)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode == 0:
            row = json.loads(proc.stdout.strip().splitlines()[-1])
        else:
            tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
            row = {"k": k, "area_factor": k * k, "n_robots": n, "mode": mode,
                   "planner": planner, "error": tail[:200],
                   "wall_s": time.perf_counter() - t0}
        print(json.dumps(row), flush=True)
        with out.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(row) + "\n")


def fit(rows: list[dict], key: str) -> float:
    pts = [(r["area_factor"], r[key]) for r in rows if r.get(key, 0) > 0]
    if len(pts) < len(rows):
        return math.nan
    if len({a for a, _ in pts}) < 2:
        return math.nan
    return float(np.polyfit(np.log([a for a, _ in pts]), np.log([v for _, v in pts]), 1)[0])


def report(rows: list[dict]) -> str:
    from doublecover.bench.suites import machine_line

    lines = [machine_line(), "",
             "| planner | mode | area factor | N | regions | jobs | planning time [s] | "
             "wall [s] | CPU [s] | RSS main / worker / total [MiB] | path [m] | task time [s] | "
             "sensor cov. | filling cov. | conflicts |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: (r["planner"], r["area_factor"], r["mode"])):
        if "error" in r:
            lines.append(f"| {r['planner']} | {r['mode']} | {r['area_factor']} | "
                         f"{r['n_robots']} | failed after {r['wall_s']:.0f} s: {r['error']} |")
            continue
        lines.append(
            f"| {r['planner']} | {r['mode']} | {r['area_factor']} | {r['n_robots']} | "
            f"{r['regions']} | {r['jobs']} | {r['planning_time_s']:.1f} | {r['wall_s']:.1f} | "
            f"{r.get('cpu_s', math.nan):.1f} | "
            f"{r['rss_main_mb']:.0f} / {r['rss_worker_mb']:.0f} / {r['rss_total_mb']:.0f} | "
            f"{r['path_m']:.1f} | {r['task_time_s']:.0f} | {r['sensor_coverage']:.4f} | "
            f"{r['filling_coverage']:.4f} | {r['conflicts']} |")
    lines += ["", "Fitted exponents (value ~ area^b, least squares over the `--regions auto` "
              "runs with area factor <= 100; at 1x auto plans whole, so the 1x point is the "
              "whole run):", "",
              "| planner | planning time b | wall b | CPU b | RSS total b | points |",
              "|---|---:|---:|---:|---:|---:|"]
    for pl in sorted({r["planner"] for r in rows}):
        rs = [r for r in rows if r["planner"] == pl and "error" not in r
              and r["area_factor"] <= 100
              and (r["mode"] == "regions" or (r["mode"] == "whole" and r["area_factor"] == 1))]
        lines.append(f"| {pl} | {fit(rs, 'planning_time_s'):.2f} | {fit(rs, 'wall_s'):.2f} | "
                     f"{fit(rs, 'cpu_s'):.2f} | {fit(rs, 'rss_total_mb'):.2f} | {len(rs)} |")
    lines += ["", "Cost of cutting (regions against whole, same planner, N and map):", "",
              "| planner | area factor | N | regions | path whole [m] | path regions [m] | "
              "path + | time whole [s] | time regions [s] | time + |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    ok = [r for r in rows if "error" not in r]
    for w in sorted((r for r in ok if r["mode"] == "whole"),
                    key=lambda r: (r["planner"], r["area_factor"], r["n_robots"])):
        for g in ok:
            if (g["mode"] == "regions" and g["planner"] == w["planner"]
                    and g["k"] == w["k"] and g["n_robots"] == w["n_robots"]):
                lines.append(
                    f"| {w['planner']} | {w['area_factor']} | {w['n_robots']} | {g['regions']} | "
                    f"{w['path_m']:.1f} | {g['path_m']:.1f} | "
                    f"{100 * (g['path_m'] / w['path_m'] - 1):+.1f} % | {w['task_time_s']:.0f} | "
                    f"{g['task_time_s']:.0f} | "
                    f"{100 * (g['task_time_s'] / w['task_time_s'] - 1):+.1f} % |")
    dask = [r for r in ok if r["mode"] == "dask"]
    if dask:
        lines += ["", "Dask LocalCluster against --jobs on the same map (plan SHA-256):", ""]
        for d in dask:
            same = [g for g in ok if g["mode"] == "regions" and g["k"] == d["k"]
                    and g["n_robots"] == d["n_robots"] and g["planner"] == d["planner"]]
            verdict = ("identical" if same and same[0]["plan_sha256"] == d["plan_sha256"]
                       else "DIFFERENT" if same else "no --jobs run to compare")
            lines.append(f"- {d['planner']} {d['area_factor']}x N = {d['n_robots']}: "
                         f"{d['plan_sha256'][:16]} ... {verdict}")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", help="k:N:mode:planner:regions (internal: one run, JSON on stdout)")
    ap.add_argument("--runs", help="comma-separated k:N:mode[:planner[:regions]]")
    ap.add_argument("--planner", default="hcmr")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("bench_regions.jsonl"))
    ap.add_argument("--report", type=Path, help="a results .jsonl to summarise")
    args = ap.parse_args()
    if args.one:
        k, n, mode, planner, regions = args.one.split(":")
        print(json.dumps(one_run(int(k), int(n), mode, planner, args.jobs, regions)))
        return 0
    if args.report:
        rows = [json.loads(x) for x in args.report.read_text().splitlines() if x.strip()]
        print(report(rows), end="")
        return 0
    run_all(args.runs.split(","), args.out, args.planner, args.jobs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
