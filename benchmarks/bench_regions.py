"""Regions for large sites (issue 10, part 2): scaling to 100x and 1,000x, cost of cutting.

Maps: k x k mosaics of generated uniform density-100 paper-sized tiles (the
``gen:uniform:100:0:k`` maps of ``doublecover bench scaling``).  Each run is a
fresh subprocess under ``prlimit --as`` (6 GB) so its peak RSS is its own:
``rss_main`` is the planning process, ``rss_worker`` the largest worker
process (ru_maxrss of the reaped children), ``rss_total`` = main + jobs x
worker, an upper bound of the whole run's resident memory.

Modes: ``whole`` (:func:`doublecover.pipeline.plan`, one piece),
``regions`` (:func:`doublecover.regions.plan_regions`, ``--jobs``),
``dask`` (the same on a Dask ``LocalCluster`` of 2 worker processes; the
plan's SHA-256 is compared with the ``regions`` run's).

Each ``--runs`` item is ``k:N:mode[:planner[:regions[:region_work]]]``.
``--src DIR`` runs another copy of the package (a ``git archive`` of an
earlier commit: before / after in one sweep), ``--tag`` labels the rows.
Region runs also record every region's own path, task time and ratios to
its lower bounds (``per_region``), so ``--compare`` can put two tags side
by side region by region.

Usage::

    python benchmarks/bench_regions.py --runs 1:3:whole,1:3:regions ... --out results.jsonl
    python benchmarks/bench_regions.py --report results.jsonl
    python benchmarks/bench_regions.py --compare before after --report results.jsonl
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

MEMORY_CAP = 6_000_000_000


def one_run(k: int, n: int, mode: str, planner: str, jobs: int, regions: str,
            region_work: float | None = None) -> dict:
    from doublecover.bench.runner import load_map
    from doublecover.pipeline import plan
    from doublecover.regions import plan_regions, run_tasks
    from doublecover.scenario import TeamParams

    sc, _ = load_map(f"gen:uniform:100:0:{k}")
    sc = sc.replace(team=TeamParams(n_robots=n, alpha=sc.team.alpha))
    per_region: list = []

    def runner(tasks):
        results = run_tasks(tasks, jobs=jobs)
        per_region.extend(
            [r.plan.metrics["total_path_length_m"], r.plan.metrics["task_time_s"],
             r.plan.metrics["path_to_lower_bound"], r.plan.metrics["time_to_lower_bound"]]
            for r in results)
        return results

    work = {} if region_work is None else {"region_work": region_work}
    t0 = time.perf_counter()
    if mode == "whole":
        p = plan(sc, planner=planner, seed=0)
    elif mode == "regions":
        p = plan_regions(sc, planner=planner, seed=0, regions=regions, runner=runner, **work)
    else:
        import dask
        from distributed import LocalCluster

        # Dask's statistical profiler samples every worker thread's stack each
        # 10 ms: 15-25 % of the workers' CPU on region planning (README).
        with dask.config.set({"distributed.worker.profile.enabled": False}), \
                LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                             dashboard_address=None) as cluster:
            p = plan_regions(sc, planner=planner, seed=0, regions=regions,
                             scheduler=cluster.scheduler_address, **work)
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
            "region_work": region_work, "per_region": per_region,
            "timings": {k: round(float(v), 3) for k, v in p.timings.items()},
            "plan_sha256": hashlib.sha256(p.to_json().encode()).hexdigest()}


def run_all(specs: list[str], out: Path, planner_default: str, jobs: int,
            src: Path | None = None, tag: str = "") -> None:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src.resolve())
    for spec in specs:
        parts = spec.split(":")
        k, n, mode = int(parts[0]), int(parts[1]), parts[2]
        planner = parts[3] if len(parts) > 3 else planner_default
        regions = parts[4] if len(parts) > 4 else "auto"
        work = parts[5] if len(parts) > 5 else ""
        cmd = ["prlimit", f"--as={MEMORY_CAP}", "--", sys.executable, __file__, "--one",
               f"{k}:{n}:{mode}:{planner}:{regions}:{work}", "--jobs", str(jobs)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode == 0:
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            row["tag"] = tag
        else:
            tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
            row = {"k": k, "area_factor": k * k, "n_robots": n, "mode": mode,
                   "planner": planner, "error": tail[:200], "tag": tag,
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


def _key(r: dict) -> tuple:
    return (r["planner"], r["k"], r["n_robots"], r["mode"], r.get("jobs", 0),
            r.get("region_work"))


def compare(rows: list[dict], before: str, after: str) -> str:
    """Rows of tag ``after`` against the same runs of tag ``before``, region by region."""
    from doublecover.bench.suites import machine_line

    old = {_key(r): r for r in rows if r.get("tag") == before and "error" not in r}
    lines = [machine_line(), "",
             f"| planner | area factor | N | mode | jobs | region work [s] | regions | "
             f"CPU {before} / {after} [s] | wall {before} / {after} [s] | "
             f"RSS total {before} / {after} [MiB] | path {before} / {after} [m] | "
             f"task time {before} / {after} [s] | per region: path ratio mean / max | "
             "time ratio mean / max | time / LB mean " + f"{before} / {after} |",
             "|---|---:|---:|---|---:|---:|---:|---|---|---|---|---|---|---|---|"]
    for r in sorted((r for r in rows if r.get("tag") == after and "error" not in r), key=_key):
        b = old.get(_key(r))
        if b is None:
            continue
        pr, pb = np.array(r.get("per_region") or []), np.array(b.get("per_region") or [])
        if len(pr) and pr.shape == pb.shape:
            lp, lt = pr[:, 0] / pb[:, 0], pr[:, 1] / pb[:, 1]
            reg = (f"{lp.mean():.4f} / {lp.max():.4f} | {lt.mean():.4f} / {lt.max():.4f} | "
                   f"{pb[:, 3].mean():.3f} / {pr[:, 3].mean():.3f}")
        else:
            reg = "- | - | -"
        lines.append(
            f"| {r['planner']} | {r['area_factor']} | {r['n_robots']} | {r['mode']} | "
            f"{r['jobs']} | {r.get('region_work') or 800:.0f} | {r['regions']} | "
            f"{b['cpu_s']:.1f} / {r['cpu_s']:.1f} | {b['wall_s']:.1f} / {r['wall_s']:.1f} | "
            f"{b['rss_total_mb']:.0f} / {r['rss_total_mb']:.0f} | "
            f"{b['path_m']:.1f} / {r['path_m']:.1f} | "
            f"{b['task_time_s']:.0f} / {r['task_time_s']:.0f} | {reg} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", help="k:N:mode:planner:regions:work (internal: one run, JSON out)")
    ap.add_argument("--runs", help="comma-separated k:N:mode[:planner[:regions[:work]]]")
    ap.add_argument("--src", type=Path, help="the package's src directory to run (default: own)")
    ap.add_argument("--tag", default="", help="label of this sweep's rows")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"),
                    help="with --report: the rows of two tags side by side")
    ap.add_argument("--planner", default="hcmr")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("bench_regions.jsonl"))
    ap.add_argument("--report", type=Path, help="a results .jsonl to summarise")
    args = ap.parse_args()
    if args.one:
        k, n, mode, planner, regions, work = (args.one.split(":") + [""])[:6]
        print(json.dumps(one_run(int(k), int(n), mode, planner, args.jobs, regions,
                                 float(work) if work else None)))
        return 0
    if args.report:
        rows = [json.loads(x) for x in args.report.read_text().splitlines() if x.strip()]
        print(compare(rows, *args.compare) if args.compare else report(rows), end="")
        return 0
    run_all(args.runs.split(","), args.out, args.planner, args.jobs, args.src, args.tag)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
