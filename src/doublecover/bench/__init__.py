"""Benchmarks behind ``doublecover bench``.

- ``bench planning``: per-stage planning time on one map (median of repeats);
- ``bench table1``: the paper's Table I (four real maps, N = 3, all planners),
  CSV, Markdown with the paper's figures as reference rows, Fig. 8 panels;
- ``bench density``: the paper's Fig. 9 (every shared map, N = 3 and 1);
- ``bench scaling``: planning time and memory against map area, with fitted
  growth exponents.

The sweeps run through :mod:`doublecover.bench.runner` (local processes
with ``--jobs``, a Dask cluster with ``--scheduler``, ``--resume``); the
suites are in :mod:`doublecover.bench.suites`.  A sweep in which any run
errored still writes its reports, then exits with :data:`EXIT_RUNS_FAILED`
and a one-line summary on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

#: Exit code of ``doublecover bench`` when any run of the sweep errored.
EXIT_RUNS_FAILED = 1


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
    """Median per-stage planning times on one crack map; image extraction included."""
    from doublecover.bench.runner import load_map_file
    from doublecover.errors import InvalidScenarioError
    from doublecover.pipeline import plan

    if repeats < 1:
        raise InvalidScenarioError(f"--repeats must be at least 1, got {repeats}")
    runs: list[dict[str, float]] = []
    metrics: dict[str, Any] = {}
    for _ in range(repeats):
        sc, extra = load_map_file(map_path, workspace=workspace)
        sc = sc.replace(team=dataclasses.replace(sc.team, n_robots=n_robots))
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


def _sweep_flags(sp: Any) -> None:
    sp.add_argument("--out", required=True, help="output folder")
    sp.add_argument("--planners", nargs="+", default=None, metavar="NAME",
                    help="planners to run (default: the paper's four that are available, "
                         "hcmr, g-mscc, s-mscc, mgreedy, and the practitioner's lawnmower)")
    sp.add_argument("--seed", type=int, default=0, help="planner seed (default: 0)")
    sp.add_argument("--jobs", "-j", type=int, default=None,
                    help="local worker processes (default: all cores; 1 = in this process)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on the Dask distributed scheduler at ADDRESS instead")
    sp.add_argument("--resume", action="store_true",
                    help="keep the finished runs of an earlier (interrupted) sweep in --out")
    sp.add_argument("--force", action="store_true", help="discard earlier results in --out")
    sp.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_bench_parser(sub: Any) -> None:
    sp = sub.add_parser("bench", help="benchmarks: planning time, Table I, Fig. 9, scaling")
    bsub = sp.add_subparsers(dest="bench", required=True, parser_class=type(sp))
    bp = bsub.add_parser("planning", help="per-stage planning time on one map")
    bp.add_argument("map", nargs="?", help="crack map (default: the shared U100 map 1)")
    bp.add_argument("--robots", type=int, default=3)
    bp.add_argument("--planner", default="g-mscc")
    bp.add_argument("--repeats", type=int, default=5)

    from doublecover.bench.paper import TABLE1_LABELS

    tp = bsub.add_parser("table1", help="the paper's Table I and Fig. 8 on four real maps")
    _sweep_flags(tp)
    tp.add_argument("--maps", nargs="+", choices=TABLE1_LABELS, default=list(TABLE1_LABELS),
                    help="Table I maps to run (default: all four)")
    tp.add_argument("--robots", type=int, default=3, help="team size (default: 3)")
    tp.add_argument("--paper-conditions", action="store_true",
                    help="the paper's published setting: per-cell lanes r sqrt(2) apart, "
                         "baselines realised as traversed, no merging or polish; the report "
                         "says whether the paper's margins reproduce")

    dp = bsub.add_parser("density", help="the paper's Fig. 9 on every shared map")
    _sweep_flags(dp)
    # dest "teams": the CLI's own check of args.robots expects a single number.
    dp.add_argument("--robots", dest="teams", type=int, nargs="+", default=[3, 1],
                    help="team sizes (default: 3 1)")
    dp.add_argument("--distributions", nargs="+", choices=("uniform", "gaussian"),
                    default=["uniform", "gaussian"])
    dp.add_argument("--densities", type=int, nargs="+", default=None,
                    help="density labels (default: all)")
    dp.add_argument("--max-per-category", type=int, default=None, metavar="K",
                    help="at most K maps per distribution and density (default: all)")

    sc = bsub.add_parser("scaling", help="planning time and memory against map size")
    _sweep_flags(sc)
    sc.add_argument("--factors", type=int, nargs="+", default=[1, 2, 3, 4, 5], metavar="K",
                    help="mosaics of K x K paper-sized tiles (default: 1 2 3 4 5, "
                         "i.e. 1x to 25x the paper's area)")
    sc.add_argument("--robots", type=int, default=3)
    sp.set_defaults(func=run_bench)


def _prepare_out(args: argparse.Namespace, csv_name: str) -> Path:
    from doublecover.bench.runner import bench_planners
    from doublecover.errors import InvalidScenarioError

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidScenarioError(f"--out {out} exists and is not a folder")
    if args.resume and args.force:
        raise InvalidScenarioError("--resume and --force contradict each other; choose one")
    known = bench_planners()
    for p in args.planners or []:
        if p not in known:
            raise InvalidScenarioError(
                f"unknown planner {p!r} (choose from {', '.join(sorted(known))})")
    if args.jobs is not None and args.jobs < 1:
        raise InvalidScenarioError(f"--jobs must be at least 1, got {args.jobs}")
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / csv_name
    if args.force and csv_path.exists():
        csv_path.unlink()
    return out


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
    from doublecover.bench import suites
    from doublecover.bench.runner import failure_summary, read_rows

    opts = suites.SweepOptions(jobs=args.jobs, scheduler=args.scheduler, resume=args.resume,
                               progress=not args.no_progress)
    if args.bench == "table1":
        out = _prepare_out(args, "table1.csv")
        files = suites.run_table1(out, labels=args.maps, planners=args.planners,
                                  n_robots=args.robots, seed=args.seed, opts=opts,
                                  paper_conditions=args.paper_conditions)
    elif args.bench == "density":
        out = _prepare_out(args, "density.csv")
        files = suites.run_density(out, planners=args.planners, robots=args.teams,
                                   distributions=args.distributions, densities=args.densities,
                                   max_per_category=args.max_per_category, seed=args.seed,
                                   opts=opts)
    elif args.bench == "scaling":
        out = _prepare_out(args, "scaling.csv")
        files = suites.run_scaling(out, planners=args.planners, factors=args.factors,
                                   n_robots=args.robots, seed=args.seed, opts=opts)
    else:
        raise ValueError(f"unknown bench {args.bench!r}")
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    # The reports are written either way; a sweep with a failed run is not a pass.
    failed = failure_summary(read_rows(files["csv"]))
    if failed is not None:
        print(f"doublecover bench: error: {failed}; see {files['csv']}", file=sys.stderr)
        return EXIT_RUNS_FAILED
    return 0
