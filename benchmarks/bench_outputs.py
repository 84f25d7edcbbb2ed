"""What `doublecover plan` costs besides planning: the five output files, on large sites.

    python benchmarks/bench_outputs.py [--map gen:uniform:100:0:10] [--robots 10]
        [--planners hcmr lawnmower] [--src DIR ...] [--work DIR]
        [--report benchmarks/results/outputs-<date>.md]

Plans ``--map`` (a ``bench scaling`` map reference; default the 100x mosaic
of issue 10) once per planner with the command line, ``doublecover plan
SCENARIO.json --robots N --planner P`` (regions, deconfliction and all, as a
user runs it), and reports its wall time, its ``planned in`` figure and its
peak RSS.  Then, for every
``--src`` (a ``src`` folder of a checkout, e.g. a ``git worktree`` of an
earlier commit; default this checkout's), it writes each output file of that
plan the way that checkout's command line does, in a child process of its
own, and prints the seconds and the peak RSS above the loaded plan.  One run
of old and new side by side is the only comparison this shared machine
allows.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WRITERS = ("plan.json", "schedule.csv", "metrics.json", "plan.geojson", "plan.png")


def _vm(key: str) -> int:
    """``VmHWM`` / ``VmRSS`` of this process [bytes] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    return 0


def child(writer: str, plan_path: Path, out_dir: Path) -> None:
    """Write one output file of ``plan_path`` as this checkout's CLI does; print JSON."""
    from doublecover import cli
    from doublecover.trajectory import Plan

    plan = Plan.from_file(plan_path)
    plan = plan.with_metrics(json.loads((plan_path.parent / "metrics.json").read_text()))
    out = out_dir / writer
    Path("/proc/self/clear_refs").write_text("5")  # peak RSS := current RSS
    base = _vm("VmRSS")
    t0 = time.perf_counter()
    # Each as that checkout's write_plan_outputs does it (before 2026-12-22: every
    # file's whole text in memory first).
    if writer == "plan.json":
        if hasattr(plan, "write_json"):
            plan.write_json(out)
        else:
            out.write_text(plan.to_json(), encoding="utf-8")
    elif writer == "metrics.json":
        out.write_text(cli._json_text(plan.metrics), encoding="utf-8")
    elif writer == "plan.geojson":
        if hasattr(plan, "write_geojson"):
            plan.write_geojson(out)
        else:
            out.write_text(cli._json_text(plan.to_geojson()), encoding="utf-8")
    elif writer == "plan.png":
        from doublecover.plotting.plan import save_plan_figure

        save_plan_figure(plan, out)
    else:
        from doublecover import schedule

        if hasattr(schedule, "write_schedule_csv"):
            schedule.write_schedule_csv(plan, out)
        else:
            out.write_text(schedule.sample_schedule(plan).to_csv(), encoding="utf-8")
    seconds = time.perf_counter() - t0
    print(json.dumps({"writer": writer, "s": seconds, "rss_above_load": _vm("VmHWM") - base,
                      "bytes": out.stat().st_size}))


def _run_child(src: Path, writer: str, plan_path: Path, out_dir: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    got = subprocess.run([sys.executable, __file__, "--child", writer, str(plan_path),
                          str(out_dir)], env=env, capture_output=True, text=True, check=True)
    return json.loads(got.stdout.strip().splitlines()[-1])


def plan_once(map_ref: str, robots: int, planner: str, work: Path) -> dict:
    """Plan ``map_ref`` with the command line; its wall time, planning time and peak RSS."""
    from doublecover.bench.runner import load_map

    scenario, _ = load_map(map_ref)
    sc_path = work / "scenario.json"
    sc_path.write_text(json.dumps(scenario.to_dict()))
    out = work / f"plan-{planner}"
    # Through a fresh measuring process: RUSAGE_CHILDREN is the largest child so far.
    got = subprocess.run([sys.executable, __file__, "--measure", sys.executable, "-m",
                          "doublecover", "plan", str(sc_path), "--robots", str(robots),
                          "--planner", planner, "--out", str(out), "--force"],
                         capture_output=True, text=True, check=True)
    measured = json.loads(got.stdout.strip().splitlines()[-1])
    metrics = json.loads((out / "metrics.json").read_text())
    return {"wall_s": measured["wall_s"], "planning_time_s": metrics["planning_time_s"],
            "peak_rss": measured["peak_rss"], "plan": out / "plan.json"}


def measure(argv: list[str]) -> None:
    """Run ``argv``; print its wall time and the peak RSS of its largest process."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    print(json.dumps({"wall_s": wall, "peak_rss": peak}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", nargs=3, metavar=("WRITER", "PLAN", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--measure", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    ap.add_argument("--map", default="gen:uniform:100:0:10")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
    ap.add_argument("--src", type=Path, nargs="+", default=[ROOT / "src"])
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_outputs"))
    ap.add_argument("--report", type=Path, default=None)
    args = ap.parse_args()
    if args.measure:
        measure(args.measure)
        return
    if args.child:
        writer, plan_path, out = args.child
        child(writer, Path(plan_path), Path(out))
        return

    from doublecover.bench.suites import machine_line

    args.work.mkdir(parents=True, exist_ok=True)
    lines = [f"# Output files of `doublecover plan`, {args.map}, N = {args.robots}", "",
             machine_line(), "",
             f"`python benchmarks/bench_outputs.py --map {args.map} --robots {args.robots} "
             f"--planners {' '.join(args.planners)}`.", ""]
    rows = ["| planner | src | file | seconds | peak RSS above the loaded plan | size |",
            "|---|---|---|---:|---:|---:|"]
    print("\n".join(lines), flush=True)
    for planner in args.planners:
        run = plan_once(args.map, args.robots, planner, args.work)
        rss = f"{run['peak_rss'] / 2**20:.0f} MiB"
        lines.append(f"The command line with `--planner {planner}` (this checkout): "
                     f"{run['wall_s']:.1f} s wall, planned in {run['planning_time_s']:.1f} s, "
                     f"peak RSS {rss}.")
        print(lines[-1], flush=True)
        for k, src in enumerate(args.src):
            total = 0.0
            for writer in WRITERS:
                out = args.work / f"out-{planner}-{k}"
                out.mkdir(exist_ok=True)
                r = _run_child(src.resolve(), writer, run["plan"], out)
                total += r["s"]
                rows.append(f"| {planner} | {src} | {writer} | {r['s']:.2f} | "
                            f"{r['rss_above_load'] / 2**20:.0f} MiB | "
                            f"{r['bytes'] / 1e6:.1f} MB |")
                print(rows[-1], flush=True)
            rows.append(f"| {planner} | {src} | all five | {total:.2f} | | |")
            print(rows[-1], flush=True)
    lines += ["", *rows]
    if args.report is not None:
        args.report.write_text("\n".join(lines) + "\n")
        print(f"wrote {args.report}")


if __name__ == "__main__":
    main()
