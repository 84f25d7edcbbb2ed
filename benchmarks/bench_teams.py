"""HCMR against the lawnmower by team size on the Table I maps, in one run.

    python benchmarks/bench_teams.py [--robots 1 2 3 5 8 10] [--planners hcmr lawnmower]
        [--report benchmarks/results/teams-table1-<date>.md]

For each Table I map (paper robot and site) and each team size N, plans with
every planner on one prepared problem (no deconfliction) and prints path
length [m] and task time [s], the lawnmower's layout (N strips or one strip
shared by the team) and HCMR's margins over the lawnmower (positive: HCMR
better).  ``--report`` writes the Markdown table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from doublecover.bench.data import crackmaps_dir
from doublecover.bench.suites import TABLE1_MAPS, machine_line
from doublecover.cracks.io import load_crack_map
from doublecover.pipeline import plan, prepare
from doublecover.scenario import Scenario, TeamParams


def run(robots: list[int], planners: list[str]) -> list[str]:
    head = " | ".join(f"{p} path [m] | {p} time [s]" for p in planners)
    lines = [f"| map | N | {head} | lawnmower layout | HCMR path margin | HCMR time margin |",
             "|---|---:|" + "---:|" * (2 * len(planners)) + "---|---:|---:|"]
    for label, name in TABLE1_MAPS.items():
        cracks, ws = load_crack_map(crackmaps_dir() / name, workspace=Scenario.rectangle(4.7, 4.5))
        for n in robots:
            sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n), name=label)
            prep = prepare(sc)
            got = {p: plan(sc, planner=p, seed=0, prepared=prep) for p in planners}
            m = {p: (g.metrics["total_path_length_m"], g.metrics["task_time_s"])
                 for p, g in got.items()}
            cells = " | ".join(f"{m[p][0]:.2f} | {m[p][1]:.1f}" for p in planners)
            layout = margin_l = margin_t = "-"
            if "lawnmower" in got:
                layout = ("shared strip" if got["lawnmower"].info["strips"].startswith("one")
                          else f"{n} strip" + "s" * (n > 1))
            if "hcmr" in m and "lawnmower" in m:
                margin_l = f"{1 - m['hcmr'][0] / m['lawnmower'][0]:+.1%}"
                margin_t = f"{1 - m['hcmr'][1] / m['lawnmower'][1]:+.1%}"
            lines.append(f"| {label} | {n} | {cells} | {layout} | {margin_l} | {margin_t} |")
            print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 2, 3, 5, 8, 10])
    ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
    ap.add_argument("--report", type=Path, default=None)
    args = ap.parse_args()
    lines = run(args.robots, args.planners)
    if args.report is not None:
        text = ["# HCMR and the lawnmower by team size, Table I maps", "",
                machine_line(), "",
                "`python benchmarks/bench_teams.py --robots "
                + " ".join(map(str, args.robots)) + "`: the paper's robot and site, seed 0, "
                "no deconfliction, every planner on one prepared problem per map and N.  "
                "Margins are 1 - HCMR / lawnmower (positive: HCMR better).", "", *lines]
        args.report.write_text("\n".join(text) + "\n")
        print(f"wrote {args.report}")


if __name__ == "__main__":
    main()
