"""Benchmarks behind ``doublecover bench``.

``bench planning`` times every planning stage on one map (median of
repeats).  The paper's Table I, Fig. 9 and scaling sweeps are added by the
benchmark-suite work.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path
from typing import Any


def machine_info() -> dict[str, Any]:
    """What the figures were measured on."""
    import os

    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"host": platform.node(), "cpu": cpu or platform.processor(),
            "cores": os.cpu_count(), "python": platform.python_version()}


def bench_planning(map_path: str | Path, *, n_robots: int = 3, planner: str = "g-mscc",
                   repeats: int = 5, workspace: tuple[float, float] | None = None
                   ) -> dict[str, Any]:
    """Median per-stage planning times on one map; image extraction included."""
    from doublecover.cli import load_scenario
    from doublecover.pipeline import plan

    runs: list[dict[str, float]] = []
    metrics: dict[str, Any] = {}
    for _ in range(repeats):
        sc, extra = load_scenario(map_path, n_robots=n_robots, workspace=workspace, scale=None,
                                  config=None, sweep_angle=None)
        t0 = time.perf_counter()
        result = plan(sc, planner=planner, seed=0, extra_timings=extra)
        wall = time.perf_counter() - t0
        stages = dict(result.timings)
        stages["after_load"] = wall
        runs.append(stages)
        metrics = result.metrics
    keys = list(runs[0])
    return {"map": str(map_path), "planner": planner, "n_robots": n_robots, "repeats": repeats,
            "median_s": {k: statistics.median(r[k] for r in runs) for k in keys},
            "cold_s": runs[0], "metrics": metrics, "machine": machine_info()}


def add_bench_parser(sub: Any) -> None:
    sp = sub.add_parser("bench", help="benchmarks (planning time; more with the benchmark suite)")
    bsub = sp.add_subparsers(dest="bench", required=True, parser_class=type(sp))
    bp = bsub.add_parser("planning", help="per-stage planning time on one map")
    bp.add_argument("map", nargs="?", help="crack map (default: the shared U100 map 1)")
    bp.add_argument("--robots", type=int, default=3)
    bp.add_argument("--planner", default="g-mscc")
    bp.add_argument("--repeats", type=int, default=5)
    from doublecover.cli import cmd_bench

    sp.set_defaults(func=cmd_bench)


def run_bench(args: argparse.Namespace) -> int:
    if args.bench == "planning":
        from doublecover.bench.data import crackmaps_dir

        path = args.map or crackmaps_dir() / "uniform" / "myCrack8_100_1.png"
        res = bench_planning(path, n_robots=args.robots, planner=args.planner,
                             repeats=args.repeats)
        print(f"{res['map']} ({res['planner']}, N = {res['n_robots']}, "
              f"median of {res['repeats']}):")
        for k, v in res["median_s"].items():
            print(f"  {k:>14s}: {v:8.3f} s   (cold {res['cold_s'][k]:.3f} s)")
        return 0
    raise ValueError(f"unknown bench {args.bench!r}")
