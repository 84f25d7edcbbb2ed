"""Every planner on generated sites with obstacles (issue 9, part 1).

Plans ``--sites`` seeded holey sites (:func:`doublecover.cracks.holey.generate_holey_site`:
rectangles, L- and U-shaped sites with 1 to 10 obstacles, some on the
boundary, some with a thin obstacle between two close cracks) with every
planner, the ``lawnmower`` included, checks every plan with the shared
invariant checker (tests/checkers.py: coverage of S, filling, crack edges
serviced once, segments inside the centre space), prints per-planner means
and writes ``benchmarks/results/obstacles-2026-12-15.md``.

    PYTHONPATH=src python3 benchmarks/bench_obstacles.py [--sites 20] [--robots 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from checkers import check_plan  # noqa: E402
from doublecover.bench.suites import machine_line  # noqa: E402
from doublecover.cracks.holey import SITE_KINDS, generate_holey_site  # noqa: E402
from doublecover.pipeline import plan, prepare  # noqa: E402
from doublecover.routing import planner_names  # noqa: E402
from doublecover.scenario import Scenario, TeamParams  # noqa: E402


def site(seed: int, n_robots: int) -> Scenario:
    """Holey site ``seed``: shape, obstacle count and close cracks cycle with the seed."""
    return generate_holey_site(SITE_KINDS[seed % 3], n_obstacles=1 + (seed // 3) % 10, rng=seed,
                               density=50.0, touching=0.3, close_cracks=seed % 4 == 0,
                               team=TeamParams(n_robots=n_robots))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sites", type=int, default=20)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--out", default=str(HERE / "results" / "obstacles-2026-12-15.md"))
    args = ap.parse_args()
    names = [p for p in planner_names() if args.robots == 1 or p != "scc"]
    rows: dict[str, list[dict[str, float]]] = {p: [] for p in names}
    broken: list[str] = []
    prep_times = []
    for seed in range(args.first_seed, args.first_seed + args.sites):
        sc = site(seed, args.robots)
        t0 = time.perf_counter()
        prep = prepare(sc)
        prep_times.append(time.perf_counter() - t0)
        for name in names:
            t1 = time.perf_counter()
            p = plan(sc, planner=name, seed=0, prepared=prep)
            took = time.perf_counter() - t1 + prep_times[-1]
            reasons = check_plan(p)
            broken += [f"site {seed} {name}: {r}" for r in reasons]
            m = p.metrics
            rows[name].append({"coverage": m["sensor_coverage"], "filling": m["filling_coverage"],
                               "path": m["total_path_length_m"], "task": m["task_time_s"],
                               "time": took, "ok": float(not reasons)})
            print(f"site {seed} ({len(sc.obstacles)} obstacles) {name}: coverage "
                  f"{m['sensor_coverage']:.4f}, filling {m['filling_coverage']:.4f}, path "
                  f"{m['total_path_length_m']:.2f} m, task {m['task_time_s']:.0f} s, "
                  f"{took:.2f} s{'' if not reasons else ', BROKEN'}", flush=True)
    lines = report(args, names, rows, broken, prep_times)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines[6:]))
    print(f"wrote {args.out}")


def report(args: argparse.Namespace, names: list[str], rows: dict[str, list[dict[str, float]]],
           broken: list[str], prep_times: list[float]) -> list[str]:
    """The Markdown report: per-planner means, the worst coverage, plans broken."""
    lawn = {k: statistics.mean(r[k] for r in rows["lawnmower"]) for k in ("path", "task")}
    lines = [f"# Planners on sites with obstacles ({args.sites} sites, N = {args.robots})", "",
             machine_line(), "",
             "Command: `PYTHONPATH=src python3 benchmarks/bench_obstacles.py "
             f"--sites {args.sites} --robots {args.robots} --first-seed {args.first_seed}`", "",
             "Sites: seeded `generate_holey_site` (rect / L / U in turn, 1-10 obstacles, 30 % on "
             "the boundary, every 4th with a thin obstacle between two close cracks, density "
             "50). Coverage is of S = W minus the obstacles; the robot centre stays in F = W "
             "minus the obstacles inflated by the clearance (D/2 + 2 cm = 0.113 m). "
             "Time: preparation (crack graph, decomposition, graphs: "
             f"mean {statistics.mean(prep_times):.2f} s) plus the planner's routing, per plan.",
             "", "| planner | plans ok | coverage mean | coverage min | filling min | "
             "path mean [m] | path / lawnmower | task mean [s] | task / lawnmower | "
             "time mean [s] | time max [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        r = rows[name]
        path = statistics.mean(x["path"] for x in r)
        task = statistics.mean(x["task"] for x in r)
        lines.append(
            f"| {name} | {int(sum(x['ok'] for x in r))}/{len(r)} | "
            f"{statistics.mean(x['coverage'] for x in r):.4f} | "
            f"{min(x['coverage'] for x in r):.4f} | {min(x['filling'] for x in r):.4f} | "
            f"{path:.2f} | {path / lawn['path']:.3f} | {task:.0f} | {task / lawn['task']:.3f} | "
            f"{statistics.mean(x['time'] for x in r):.2f} | {max(x['time'] for x in r):.2f} |")
    lines += ["", f"Invariant failures (tests/checkers.py): {len(broken)}"]
    lines += [f"- {b}" for b in broken[:20]]
    return lines


if __name__ == "__main__":
    main()
