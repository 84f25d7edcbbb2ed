"""HCMR stress benchmark: dense maps (time, memory, coverage) and HCMR against the baselines.

Usage::

    python benchmarks/bench_hcmr_stress.py stress              # the dense maps, one child each
    python benchmarks/bench_hcmr_stress.py baselines [--maps 200] [--jobs 2]
    python benchmarks/bench_hcmr_stress.py all --report        # both; writes benchmarks/results/

``stress`` plans, with HCMR and three robots on the paper's 4.7 m x 4.5 m
site, each of: 1,500 random two-point cracks (5 cm), a 33 x 33 grid of crack
lines, and 2,000 isolated 2 cm cracks.  Every map runs in its own child
process; the parent reads the child's peak RSS from ``os.wait4`` (its
``ru_maxrss``) and checks the coverage invariants of ``plan.metrics``
(``sensor_coverage >= 0.99``, ``filling_coverage == 1.0``).  Targets:
60 s and 2 GiB per map.

``baselines`` compares ``sum L + alpha * max t_f`` (computed alike for every
planner from its robot paths) of HCMR and of G-mSCC, S-mSCC and mGreedy on
generated maps: seed s in 0..M-1, density ``20 + 10 (s mod 9)``, N
``1 + (s div 9) mod 4``, uniform for even s and Gaussian for odd.  HCMR
keeps G-mSCC's tour and mGreedy's plan among its candidates (``plan_hcmr``'s
``BASELINE_CANDIDATES``), priced by its own objective; the benchmark counts
how often it still loses to a baseline and how often a baseline's plan was
HCMR's choice.  ``--maps 40`` is the quick version.
HCMR also runs with its regulated tours alone (``include_scc_tour=False``)
for comparison.  ``--json PATH`` writes the summary and every map's row.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
W, H = 4.7, 4.5
TIME_LIMIT_S = 60.0
RSS_LIMIT_B = 2 * 1024**3
REL_TOL = 1e-9
BASELINES = ("g-mscc", "s-mscc", "mgreedy")


# ---------------------------------------------------------------------------
# maps


def two_point_cracks(n: int = 1500, *, length: float = 0.05, seed: int = 0) -> list[np.ndarray]:
    """``n`` straight cracks of ``length`` [m] at uniform positions and headings."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = rng.uniform([0.05, 0.05], [W - 0.05, H - 0.05])
        a = rng.uniform(0.0, np.pi)
        q = np.clip(p + length * np.array([np.cos(a), np.sin(a)]), 0.03, [W - 0.03, H - 0.03])
        out.append(np.array([p, q]))
    return out


def crack_grid(k: int = 33) -> list[np.ndarray]:
    """``k`` horizontal and ``k`` vertical crack lines crossing each other."""
    xs, ys = np.linspace(0.2, W - 0.2, k), np.linspace(0.2, H - 0.2, k)
    return ([np.array([[0.15, y], [W - 0.15, y]]) for y in ys]
            + [np.array([[x, 0.15], [x, H - 0.15]]) for x in xs])


def isolated_cracks(n: int = 2000, *, length: float = 0.02) -> list[np.ndarray]:
    """``n`` short cracks on a regular lattice (each its own hole in the cell graph)."""
    k = int(np.ceil(np.sqrt(n)))
    xs, ys = np.linspace(0.1, W - 0.1, k), np.linspace(0.1, H - 0.1, k)
    pts = [(x, y) for y in ys for x in xs][:n]
    return [np.array([[x - length / 2, y], [x + length / 2, y + 0.003]]) for x, y in pts]


STRESS_MAPS = {
    "two-point-1500": two_point_cracks,
    "grid-33x33": crack_grid,
    "isolated-2000": isolated_cracks,
}


def _scenario(polylines: list[np.ndarray], n_robots: int, name: str):
    from doublecover.scenario import CrackNetwork, Scenario, TeamParams

    return Scenario(workspace=Scenario.rectangle(W, H), cracks=CrackNetwork(tuple(polylines)),
                    team=TeamParams(n_robots=n_robots), name=name)


# ---------------------------------------------------------------------------
# stress: one child process per map


def _child(name: str) -> None:
    """Plan one stress map and print its figures as JSON (runs in a child process)."""
    from doublecover.pipeline import plan

    sc = _scenario(STRESS_MAPS[name](), 3, name)
    t0 = time.perf_counter()
    p = plan(sc, planner="hcmr", seed=0)
    wall = time.perf_counter() - t0
    m = p.metrics
    by_stage = m["planning_time_by_stage"]
    print(json.dumps({
        "map": name, "n_cracks": len(sc.cracks.polylines), "plan_s": wall,
        "routing_s": by_stage.get("routing"), "stages_s": by_stage,
        "sensor_coverage": m["sensor_coverage"], "filling_coverage": m["filling_coverage"],
        "objective_m": p.info["objective_m"], "n_candidates": p.info["n_candidates"],
        "cms_relaxed_components": p.info["cms_relaxed_components"],
    }))


def _run_child(name: str) -> tuple[int, str, str, int]:
    """Run ``_child name``; its exit code, stdout, stderr and own peak RSS [bytes]."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, __file__, "_child", name], env=env,
                                stdout=out, stderr=err, text=True)
        # wait4 reaps this child alone and returns its rusage (ru_maxrss: KiB on Linux).
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        scale = 1 if sys.platform == "darwin" else 1024
        return proc.returncode, out.read(), err.read(), int(usage.ru_maxrss) * scale


def run_stress() -> list[dict]:
    rows = []
    for name in STRESS_MAPS:
        t0 = time.perf_counter()
        code, out, err, rss = _run_child(name)
        wall = time.perf_counter() - t0
        if code != 0:
            last = (err.strip().splitlines() or ["?"])[-1]
            rows.append({"map": name, "error": last, "wall_s": wall, "peak_rss_b": rss})
            print(f"{name}: FAILED after {wall:.0f} s: {last}", flush=True)
            continue
        row = json.loads(out.strip().splitlines()[-1])
        row.update(wall_s=wall, peak_rss_b=rss)
        row["ok"] = bool(row["sensor_coverage"] >= 0.99 and row["filling_coverage"] == 1.0
                         and row["plan_s"] <= TIME_LIMIT_S and rss <= RSS_LIMIT_B)
        rows.append(row)
        print(f"{name}: {row['n_cracks']} cracks, plan {row['plan_s']:.1f} s "
              f"(routing {row['routing_s']:.1f} s), peak RSS {rss / 2**20:.0f} MiB, "
              f"sensor {row['sensor_coverage']:.4f}, filling {row['filling_coverage']:.4f}"
              f" -> {'ok' if row['ok'] else 'NOT OK'}", flush=True)
    return rows


# ---------------------------------------------------------------------------
# baselines


def baseline_case(seed: int) -> dict:
    """One generated map: every planner's ``sum L + alpha max t_f``."""
    from doublecover.cracks.generator import generate_crack_network
    from doublecover.errors import DoubleCoverError
    from doublecover.pipeline import prepare
    from doublecover.routing import get_planner
    from doublecover.routing.hcmr import plan_hcmr

    density = 20 + 10 * (seed % 9)
    n_robots = 1 + (seed // 9) % 4
    dist = "uniform" if seed % 2 == 0 else "gaussian"
    ws = _scenario([np.array([[1.0, 1.0], [1.1, 1.0]])], n_robots, "x").workspace
    net = generate_crack_network(ws, density=density, distribution=dist, rng=seed)
    sc = _scenario(list(net.polylines), n_robots, f"{dist}-{density}-{seed}")
    row: dict = {"seed": seed, "density": density, "n_robots": n_robots, "distribution": dist}
    try:
        prep = prepare(sc)
    except DoubleCoverError as exc:
        row["error"] = str(exc)
        return row
    robot, alpha = sc.robot, sc.team.alpha
    planners = {name: get_planner(name) for name in ("hcmr", *BASELINES)}
    # HCMR before G-mSCC's tour joined its candidates: the regulated tours alone.
    planners["hcmr-regulated"] = functools.partial(plan_hcmr, include_scc_tour=False)
    for name, run in planners.items():
        t0 = time.perf_counter()
        res = run(prep.problem, np.random.default_rng(0))
        lengths = [r.length for r in res.robots]
        times = [r.duration(robot) for r in res.robots]
        row[name] = float(sum(lengths) + alpha * max(times))
        row[f"{name}_s"] = time.perf_counter() - t0
        if name == "hcmr":
            row["hcmr_info_objective_m"] = float(res.info["objective_m"])
            row["hcmr_chose_scc"] = bool(res.info.get("chosen_scc_tour", False))
            row["hcmr_chose_baseline"] = res.info.get("chosen_baseline")
    return row


def run_baselines(n_maps: int, jobs: int) -> list[dict]:
    seeds = list(range(n_maps))
    if jobs > 1:
        with Pool(jobs) as pool:
            rows = pool.map(baseline_case, seeds, chunksize=1)
    else:
        rows = [baseline_case(s) for s in seeds]
    return rows


def summarise_baselines(rows: list[dict]) -> dict:
    ok = [r for r in rows if "error" not in r]
    out: dict = {"n_maps": len(rows), "n_planned": len(ok)}
    for h in ("hcmr", "hcmr-regulated"):
        for b in BASELINES:
            gaps = [(r[h] - r[b]) / r[b] for r in ok]
            out[f"{h}_loses_to_{b}"] = sum(g > REL_TOL for g in gaps)
            out[f"{h}_worst_gap_{b}"] = max(gaps, default=0.0)
        best = [(r[h] - min(r[b] for b in BASELINES)) / min(r[b] for b in BASELINES)
                for r in ok]
        out[f"{h}_loses_to_best_baseline"] = sum(g > REL_TOL for g in best)
        out[f"{h}_worst_gap_best_baseline"] = max(best, default=0.0)
    out["scc_tour_chosen"] = sum(r["hcmr_chose_scc"] for r in ok)
    for b in BASELINES[1:]:
        out[f"{b}_plan_chosen"] = sum(r.get("hcmr_chose_baseline") == b for r in ok)
    out["hcmr_s_mean"] = float(np.mean([r["hcmr_s"] for r in ok])) if ok else 0.0
    return out


# ---------------------------------------------------------------------------
# report


def machine() -> str:
    from doublecover.bench import machine_info

    cpu = machine_info()["cpu"]
    try:
        mem_kb = int(next(line.split()[1] for line in Path("/proc/meminfo").read_text()
                          .splitlines() if line.startswith("MemTotal")))
        mem = f"{mem_kb / 2**20:.0f} GiB"
    except (OSError, StopIteration):
        mem = "?"
    return (f"{platform.node()}: {cpu}, {os.cpu_count()} cores, {mem}, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")


def write_report(stress: list[dict] | None, base: list[dict] | None) -> Path:
    day = datetime.date.today().isoformat()
    path = RESULTS / f"hcmr-stress-{day}.md"
    lines = [f"# HCMR stress benchmark ({day})", "",
             "`python benchmarks/bench_hcmr_stress.py all --report`.  Machine: " + machine()
             + " (shared with other jobs).", ""]
    if stress is not None:
        lines += ["## Dense maps (HCMR, N = 3, 4.7 m x 4.5 m; targets 60 s, 2 GiB)", "",
                  "| map | cracks | plan [s] | routing [s] | peak RSS [MiB] | sensor cov. "
                  "| filling cov. | ok |", "|---|---|---|---|---|---|---|---|"]
        for r in stress:
            if "error" in r:
                lines.append(f"| {r['map']} | | failed: {r['error']} | | | | | no |")
                continue
            lines.append(f"| {r['map']} | {r['n_cracks']} | {r['plan_s']:.1f} | "
                         f"{r['routing_s']:.1f} | {r['peak_rss_b'] / 2**20:.0f} | "
                         f"{r['sensor_coverage']:.4f} | {r['filling_coverage']:.4f} | "
                         f"{'yes' if r['ok'] else 'no'} |")
        lines += ["", "Stage times [s]:", ""]
        lines += [f"- {r['map']}: " + ", ".join(f"{k} {v:.1f}" for k, v in r["stages_s"].items())
                  for r in stress if "stages_s" in r]
        lines.append("")
    if base is not None:
        s = summarise_baselines(base)
        lines += [f"## HCMR against the baselines ({s['n_planned']} of {s['n_maps']} generated "
                  "maps planned)", "",
                  "Objective `sum L + alpha max t_f`, from each planner's robot paths; "
                  f"a loss is a relative gap above {REL_TOL:g}.", "",
                  "| baseline | HCMR loses on | worst gap | regulated tours only: loses on "
                  "| worst gap |", "|---|---|---|---|---|"]
        for b in (*BASELINES, "best_baseline"):
            lines.append(f"| {b.replace('_', ' ')} | {s[f'hcmr_loses_to_{b}']} | "
                         f"{100 * s[f'hcmr_worst_gap_{b}']:+.2f} % | "
                         f"{s[f'hcmr-regulated_loses_to_{b}']} | "
                         f"{100 * s[f'hcmr-regulated_worst_gap_{b}']:+.2f} % |")
        lines += ["", "Regulated tours only: `plan_hcmr(..., include_scc_tour=False)`, HCMR "
                  "before G-mSCC's tour joined its candidates."]
        lines += ["", f"G-mSCC's tour was HCMR's choice on {s['scc_tour_chosen']} maps; "
                  f"HCMR planning {s['hcmr_s_mean']:.2f} s per map on average.", ""]
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=["stress", "baselines", "all", "_child"])
    ap.add_argument("name", nargs="?", help=argparse.SUPPRESS)
    ap.add_argument("--maps", type=int, default=200, help="generated maps (baselines)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (baselines)")
    ap.add_argument("--report", action="store_true", help="write benchmarks/results/...md")
    ap.add_argument("--json", type=Path, help="write the baselines summary and rows here")
    args = ap.parse_args(argv)
    if args.mode == "_child":
        _child(args.name)
        return 0
    stress = base = None
    if args.mode in ("stress", "all"):
        stress = run_stress()
    if args.mode in ("baselines", "all"):
        base = run_baselines(args.maps, args.jobs)
        summary = summarise_baselines(base)
        print(json.dumps(summary, indent=1))
        if args.json:
            args.json.write_text(json.dumps({"command": "python benchmarks/bench_hcmr_stress.py "
                                             + " ".join(argv or sys.argv[1:]),
                                             "machine": machine(), **summary, "rows": base},
                                            indent=1) + "\n")
    if args.report:
        print("wrote", write_report(stress, base))
    ok = stress is None or all(r.get("ok", False) for r in stress)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
