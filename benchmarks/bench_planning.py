"""Planning time per stage: the real 100-density maps, and stage-by-stage scaling.

Three modes::

    python benchmarks/bench_planning.py [--planner g-mscc] [--repeats 5]
    python benchmarks/bench_planning.py stages [--factors 1 2 3 4 5] [--planners hcmr lawnmower]
                                               [--extra] [--tag NAME] [--report]
    python benchmarks/bench_planning.py ab --src OLD/src NEW/src [--planners hcmr lawnmower]
                                           [--rounds 4] [--repeats 7] [--map M] [--report]

The first (issue 2 acceptance) prints the median per-stage times on the four
real 100-density maps and writes ``benchmarks/results/planning-<planner>-<date>.md``.
Targets on this 2-core machine: planning after the map is loaded <= 1 s
median, image -> crack network <= 3 s.

``stages`` (issue 10 part 1) plans k x k mosaics of generated uniform
density-100 paper-sized tiles (``bench scaling``'s maps, N = 3) with each
planner, one child process per run, and prints for every stage
(crack_graph, decomposition, graphs, routing, and the metrics that follow)
its time and its own peak RSS (the child resets the kernel's high-water mark
through ``/proc/self/clear_refs`` before each stage and reads ``VmHWM`` after
it), then the exponents b of time ~ area^b and peak RSS ~ area^b fitted by
least squares on log-log, for the whole plan and per stage.  ``--extra`` adds
issue 11's stress maps (1,500 two-point cracks and a 33 x 33 grid of lines on
the paper's site, ``bench_hcmr_stress.py``'s generators) and U100 (shared
``uniform/myCrack8_100_1.png``, extraction timed apart, median of 3 plans in
one process after a warm-up).  ``--report`` writes the JSON rows to
``benchmarks/results/scaling-stages-<tag>-<date>.json``.  Run big sweeps under
a memory cap: ``prlimit --as=6000000000 -- python benchmarks/bench_planning.py stages``.

``ab`` (issue 10's U100 <= 0.6 s "in total including extraction"): U100 (or
``--map``) with 3 robots, each ``--src`` checkout in a fresh process per
round, the checkouts taking turns within a round, so that the host's drift
(10-15 % over minutes here) falls on all of them alike.  Each process reads
the map and plans it ``--repeats`` times after one warm-up (numba caches
loaded) and reports its medians: total (read + extract + plan), extraction,
plan and the stages; the table gives the median over rounds per checkout
and planner, with the ratio to the first checkout.  ``--report`` writes it
to ``benchmarks/results/planning-ab-<date>.md``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
MAPS = ["uniform/myCrack8_100_1.png", "uniform/myCrack8_100_2.png",
        "gaussian/Gaussian1/myCrackGauss_s10_100.mat",
        "gaussian/Gaussian2/myCrackGauss_s20_100.mat"]
#: Stages of :func:`doublecover.pipeline.plan` timed by the ``stages`` mode, in order.
STAGES = ("crack_graph", "decomposition", "graphs", "routing", "metrics")
EXTRA_CASES = ("two-point-1500", "grid-33x33", "U100")


# ---------------------------------------------------------------- real maps

def run_real_maps(planner: str, repeats: int, out_dir: str) -> None:
    from doublecover.bench import bench_planning, machine_info
    from doublecover.bench.data import crackmaps_dir

    root = crackmaps_dir()
    rows = []
    for name in MAPS:
        res = bench_planning(root / name, n_robots=3, planner=planner, repeats=repeats)
        med, cold = res["median_s"], res["cold_s"]
        rows.append((name, med, cold))
        print(f"{name}: extract {med['extract']:.3f} s (cold {cold['extract']:.3f}), "
              f"after load {med['after_load']:.3f} s (cold {cold['after_load']:.3f}); stages "
              + ", ".join(f"{k} {v:.3f}" for k, v in med.items()
                          if k not in ("extract", "after_load")))
    m = machine_info()
    today = dt.date.today().isoformat()
    lines = [f"# Planning time, {planner}, 3 robots ({today})", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']} (host {m['host']}).",
             f"Median of {repeats} runs in one process; 'cold' is the first run (numba/skan "
             "kernels loaded from cache, imports warm).  Maps fitted uniformly into 4.7 m x 4.5 m.",
             "Targets: after load <= 1 s median; image -> crack network <= 3 s.", "",
             "| map | extract [s] | crack graph | decomposition | graphs | routing | "
             "after load (median) | after load (cold) |", "|---|---|---|---|---|---|---|---|"]
    for name, med, cold in rows:
        lines.append(f"| {name} | {med['extract']:.3f} | {med['crack_graph']:.3f} | "
                     f"{med['decomposition']:.3f} | {med['graphs']:.3f} | {med['routing']:.3f} | "
                     f"{med['after_load']:.3f} | {cold['after_load']:.3f} |")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"planning-{planner}-{today}.md"
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


# ---------------------------------------------------------------- ab: old and new in turn

_AB_CHILD = r"""
import dataclasses, json, statistics, sys, time
from doublecover.bench.runner import load_map_file
from doublecover.bench.data import crackmaps_dir
from doublecover.pipeline import plan
path, planner, repeats = crackmaps_dir() / sys.argv[1], sys.argv[2], int(sys.argv[3])
rows = []
for k in range(repeats + 1):
    t0 = time.perf_counter()
    sc, extra = load_map_file(path)
    t1 = time.perf_counter()
    sc = sc.replace(team=dataclasses.replace(sc.team, n_robots=3))
    res = plan(sc, planner=planner, seed=0, extra_timings=extra)
    t2 = time.perf_counter()
    if k:  # the first run loads the numba caches
        rows.append({"total": t2 - t0, "extract": t1 - t0, "plan": t2 - t1,
                     **{s: res.timings[s] for s in ("crack_graph", "decomposition", "graphs",
                                                    "routing")}})
print(json.dumps({"median": {key: statistics.median(r[key] for r in rows) for key in rows[0]},
                  "path_m": res.metrics["total_path_length_m"],
                  "task_time_s": res.metrics["task_time_s"]}))
"""
AB_KEYS = ("total", "extract", "plan", "crack_graph", "decomposition", "graphs", "routing")


def run_ab(srcs: list[Path], planners: list[str], rounds: int, repeats: int, map_name: str,
           report: bool) -> None:
    from doublecover.bench.data import shared_dir
    from doublecover.bench.suites import machine_line

    machine = machine_line()
    print(machine, flush=True)
    shared = shared_dir()
    if shared is None:
        raise SystemExit("the shared crack maps were not found (set DOUBLECOVER_SHARED)")
    env = {**os.environ, "DOUBLECOVER_SHARED": str(shared)}
    got: dict[tuple[str, int], list[dict]] = {}
    start = dt.datetime.now(dt.UTC)
    for r in range(rounds):
        for planner in planners:
            for i, src in enumerate(srcs):
                proc = subprocess.run(
                    [sys.executable, "-c", _AB_CHILD, map_name, planner, str(repeats)],
                    env={**env, "PYTHONPATH": str(src)}, capture_output=True, text=True)
                if proc.returncode != 0:
                    last = (proc.stderr.strip().splitlines() or ["?"])[-1]
                    raise SystemExit(f"{src} / {planner}: {last}")
                row = json.loads(proc.stdout.strip().splitlines()[-1])
                got.setdefault((planner, i), []).append(row)
                med = row["median"]
                print(f"round {r + 1} {planner:>10} {src}: total {med['total']:.3f} s "
                      f"(extract {med['extract']:.3f}, plan {med['plan']:.3f})", flush=True)
    end = dt.datetime.now(dt.UTC)
    lines = [f"# U100 in total, checkouts in turn ({end.date().isoformat()})", "",
             machine,
             f"`python benchmarks/bench_planning.py ab --src {' '.join(map(str, srcs))} "
             f"--planners {' '.join(planners)} --rounds {rounds} --repeats {repeats} "
             f"--map {map_name}`, {start:%H:%M}-{end:%H:%M} UTC.  Per round every checkout "
             f"runs once per planner in a fresh process (a warm-up, then the median of "
             f"{repeats} reads and plans); below, the median over the {rounds} rounds [s], "
             "and the ratio of the total to the first checkout's.  Total = reading the map "
             "(extraction included) + planning, 3 robots.", "",
             "| planner | checkout | total | ratio | extract | plan | crack graph | "
             "decomposition | graphs | routing | path [m] | task time [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for planner in planners:
        base = None
        for i, src in enumerate(srcs):
            rows = got[(planner, i)]
            med = {k: statistics.median(r["median"][k] for r in rows) for k in AB_KEYS}
            base = med["total"] if base is None else base
            lines.append(f"| {planner} | `{src}` | **{med['total']:.3f}** | "
                         f"{med['total'] / base:.3f} | "
                         + " | ".join(f"{med[k]:.3f}" for k in AB_KEYS[1:])
                         + f" | {rows[-1]['path_m']:.3f} | {rows[-1]['task_time_s']:.1f} |")
    lines += ["", "Spread over rounds (total, min-max): " + "; ".join(
        f"{planner} `{src}` {min(r['median']['total'] for r in got[(planner, i)]):.3f}-"
        f"{max(r['median']['total'] for r in got[(planner, i)]):.3f}"
        for planner in planners for i, src in enumerate(srcs)) + "."]
    text = "\n".join(lines) + "\n"
    print(text)
    if report:
        RESULTS.mkdir(parents=True, exist_ok=True)
        path = RESULTS / f"planning-ab-{end.date().isoformat()}.md"
        path.write_text(text)
        print(f"wrote {path}")


# ---------------------------------------------------------------- stages: child

def _vm_hwm() -> int:
    """This process's peak RSS since the last reset [bytes] (Linux ``VmHWM``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return 0


def _reset_hwm() -> None:
    # "5" resets the peak RSS to the current RSS (proc(5), Linux >= 4.0).
    Path("/proc/self/clear_refs").write_text("5")


class _StageMeter:
    """Wraps the stage functions that :func:`doublecover.pipeline.plan` calls."""

    def __init__(self) -> None:
        self.time: dict[str, float] = {}
        self.cpu: dict[str, float] = {}  # process CPU time: the figure a loaded machine keeps
        self.rss: dict[str, int] = {}

    def wrap(self, stage: str, fn):
        def timed(*args, **kwargs):
            _reset_hwm()
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.time[stage] = self.time.get(stage, 0.0) + time.perf_counter() - t0
                self.cpu[stage] = self.cpu.get(stage, 0.0) + time.process_time() - c0
                self.rss[stage] = max(self.rss.get(stage, 0), _vm_hwm())
        return timed

    def install(self, planner: str) -> None:
        import doublecover.pipeline as pl

        pl.build_crack_graph = self.wrap("crack_graph", pl.build_crack_graph)
        pl.decompose = self.wrap("decomposition", pl.decompose)
        pl.build_global_graphs = self.wrap("graphs", pl.build_global_graphs)
        pl.evaluate = self.wrap("metrics", pl.evaluate)
        run = pl.get_planner(planner)
        pl.get_planner = lambda name: self.wrap("routing", run)  # type: ignore[assignment]


def _case_scenario(case: str):
    """(scenario, extraction time [s] or None, area factor) of a case name."""
    from doublecover.bench.runner import load_map, load_map_file
    from doublecover.scenario import PAPER_WORKSPACE

    if case.startswith("x"):
        k = int(round(np.sqrt(int(case[1:]))))
        sc, _ = load_map(f"gen:uniform:100:0:{k}")
        return sc, None, k * k
    if case == "U100":
        from doublecover.bench.data import crackmaps_dir

        sc, extra = load_map_file(crackmaps_dir() / "uniform/myCrack8_100_1.png",
                                  workspace=PAPER_WORKSPACE)
        return sc, extra["extract"], 1
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_hcmr_stress as stress

    return stress._scenario(stress.STRESS_MAPS[case](), 3, case), None, 1


def _child(case: str, planner: str) -> None:
    """Plan one case with one planner; print its figures as one JSON line."""
    from doublecover.pipeline import plan

    # Warm-up on a tiny map: numba kernels compile (or load from their cache) outside the timing.
    from doublecover.scenario import CrackNetwork, Scenario, TeamParams

    tiny = Scenario(workspace=Scenario.rectangle(2.0, 1.5),
                    cracks=CrackNetwork((np.array([[0.8, 0.7], [1.2, 0.8]]),)))
    plan(tiny, planner=planner, seed=0)
    sc, extract_s, area = _case_scenario(case)
    sc = sc.replace(team=TeamParams(n_robots=3, alpha=sc.team.alpha))
    base_rss = _vm_hwm()
    meters = []
    repeats = 4 if case == "U100" else 1  # U100: a warm-up, then the median of 3
    result = None
    for _ in range(repeats):
        meter = _StageMeter()
        import doublecover.pipeline as pl
        saved = {n: getattr(pl, n) for n in ("build_crack_graph", "decompose",
                                              "build_global_graphs", "evaluate", "get_planner")}
        meter.install(planner)
        try:
            result = plan(sc, planner=planner, seed=0)
        finally:
            for n, f in saved.items():
                setattr(pl, n, f)
        meters.append(meter)
    if repeats > 1:
        meters = meters[1:]
    times = {s: statistics.median(m.time.get(s, 0.0) for m in meters) for s in STAGES}
    cpu = {s: statistics.median(m.cpu.get(s, 0.0) for m in meters) for s in STAGES}
    rss = {s: max(m.rss.get(s, 0) for m in meters) for s in STAGES}
    m = result.metrics
    print(json.dumps({
        "case": case, "planner": planner, "area_factor": area,
        "n_cracks": len(sc.cracks.polylines), "extract_s": extract_s,
        "plan_s": sum(times[s] for s in STAGES if s != "metrics"),
        "stage_s": times, "stage_cpu_s": cpu,
        "plan_cpu_s": sum(cpu[s] for s in STAGES if s != "metrics"),
        "stage_peak_rss_b": rss, "base_rss_b": base_rss,
        "peak_rss_b": max([base_rss, *rss.values()]),
        "total_path_length_m": m["total_path_length_m"], "task_time_s": m["task_time_s"],
        "sensor_coverage": m["sensor_coverage"], "filling_coverage": m["filling_coverage"],
        "connection_length_m": m["connection_length_m"],
    }))


# ---------------------------------------------------------------- stages: parent

def _run_child(case: str, planner: str, src: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, __file__, "_child", case, planner], env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"case": case, "planner": planner, "error": last, "wall_s": wall}
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = wall
    return row


def fit(rows: list[dict], planner: str) -> dict[str, float]:
    """Exponents of time and peak RSS against area, whole plan and per stage."""
    rs = [r for r in rows if r["planner"] == planner and "error" not in r
          and r["case"].startswith("x")]
    out: dict[str, float] = {}
    if len({r["area_factor"] for r in rs}) < 2:
        return out
    x = np.log([r["area_factor"] for r in rs])

    def slope(vals: list[float]) -> float:
        v = np.maximum(np.asarray(vals, dtype=float), 1e-6)
        return float(np.polyfit(x, np.log(v), 1)[0])

    out["time"] = slope([r["plan_s"] for r in rs])
    out["rss"] = slope([r["peak_rss_b"] for r in rs])
    out["rss_above_base"] = slope([max(r["peak_rss_b"] - r["base_rss_b"], 1 << 20) for r in rs])
    for s in STAGES:
        out[f"time_{s}"] = slope([r["stage_s"][s] for r in rs])
    return out


def _print_row(r: dict) -> None:
    if "error" in r:
        print(f"{r['case']:>15} {r['planner']:>10}: FAILED: {r['error']}", flush=True)
        return
    st = "  ".join(f"{s} {r['stage_s'][s]:.2f}s/{r['stage_peak_rss_b'][s] / 2**20:.0f}M"
                   for s in STAGES)
    ext = "" if r["extract_s"] is None else f" (+ extract {r['extract_s']:.2f}s)"
    cpu = f" (CPU {r['plan_cpu_s']:.2f}s)" if "plan_cpu_s" in r else ""
    print(f"{r['case']:>15} {r['planner']:>10}: plan {r['plan_s']:.2f}s{cpu}{ext}, "
          f"peak RSS {r['peak_rss_b'] / 2**20:.0f} MiB (base {r['base_rss_b'] / 2**20:.0f}); "
          f"path {r['total_path_length_m']:.2f} m, sensor {r['sensor_coverage']:.4f}, "
          f"filling {r['filling_coverage']:.4f}\n{'':>28}{st}", flush=True)


def run_stages(factors: list[int], planners: list[str], extra: bool, tag: str,
               report: bool, src: Path) -> None:
    from doublecover.bench.suites import machine_line

    print(machine_line(), flush=True)
    cases = [f"x{k * k}" for k in factors] + (list(EXTRA_CASES) if extra else [])
    path = RESULTS / f"scaling-stages-{tag}-{dt.date.today().isoformat()}.json"
    rows: list[dict] = []
    for case in cases:
        for planner in planners:
            row = _run_child(case, planner, src)
            rows.append(row)
            _print_row(row)
            if report:  # after every run: an interrupted sweep keeps its rows
                _write_json(path, rows, planners, src)
    fits = {pl: fit(rows, pl) for pl in planners}
    for pl, f in fits.items():
        if f:
            print(f"{pl}: time ~ area^{f['time']:.2f}, peak RSS ~ area^{f['rss']:.2f} "
                  f"(above base ~ area^{f['rss_above_base']:.2f}); stages: "
                  + ", ".join(f"{s} {f[f'time_{s}']:.2f}" for s in STAGES))
    if report:
        print(f"wrote {path}")


def _write_json(path: Path, rows: list[dict], planners: list[str], src: Path) -> None:
    from doublecover.bench.suites import machine_line

    RESULTS.mkdir(parents=True, exist_ok=True)
    fits = {pl: fit(rows, pl) for pl in planners}
    path.write_text(json.dumps({"machine": machine_line(), "src": str(src),
                                "command": " ".join(sys.argv), "rows": rows, "fits": fits},
                               indent=1) + "\n")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["_child"]:
        _child(argv[1], argv[2])
        return
    if argv[:1] == ["stages"]:
        ap = argparse.ArgumentParser(description="stage-by-stage scaling (issue 10)")
        ap.add_argument("--factors", type=int, nargs="*", default=[1, 2, 3, 4, 5],
                        help="mosaic sides k (area factor k^2)")
        ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
        ap.add_argument("--extra", action="store_true",
                        help="also the 1,500-piece, 33 x 33 grid and U100 cases")
        ap.add_argument("--tag", default="run", help="name of the JSON written by --report")
        ap.add_argument("--report", action="store_true")
        ap.add_argument("--src", type=Path, default=ROOT / "src",
                        help="package source the children import (e.g. an older commit's src)")
        args = ap.parse_args(argv[1:])
        run_stages(args.factors, args.planners, args.extra, args.tag, args.report, args.src)
        return
    if argv[:1] == ["ab"]:
        ap = argparse.ArgumentParser(description="U100 in total, checkouts in turn (issue 10)")
        ap.add_argument("--src", type=Path, nargs="+", default=[ROOT / "src"],
                        help="package src directories to compare (the first is the base)")
        ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
        ap.add_argument("--rounds", type=int, default=4)
        ap.add_argument("--repeats", type=int, default=7)
        ap.add_argument("--map", default=MAPS[0], help="shared map (default: U100 map 1)")
        ap.add_argument("--report", action="store_true")
        args = ap.parse_args(argv[1:])
        run_ab(args.src, args.planners, args.rounds, args.repeats, args.map, args.report)
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planner", default="g-mscc")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    run_real_maps(args.planner, args.repeats, args.out)


if __name__ == "__main__":
    main()
