"""Depots: what leaving from (and returning to) a depot costs each planner, and
what pricing the legs inside the split buys over cutting blind.

    python benchmarks/bench_depots.py [--maps U80 U100 G80 G100] [--robots 3]

Part 1, every planner (the lawnmower included, as every planning figure) on the
Table I maps with: no depots; one depot per robot at three corners of the site;
the same with return; one shared depot at a corner with return.  Printed:
path [m], task time [s] and ``sum L + alpha max t_f`` against the lawnmower's.

Part 2, the split alone: the G-mSCC tour of each map, realised once, split
with the depot legs priced at every cut and the robots matched exactly
(``split_chain(start_positions=...)``), against the same tour split without
depots and matched to them afterwards (``assign_starts``).  Printed: the
objective of each and the gain.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from doublecover.bench.data import crackmaps_dir
from doublecover.bench.suites import TABLE1_MAPS, machine_line
from doublecover.cracks.io import load_crack_map
from doublecover.pipeline import plan, prepare
from doublecover.routing import allocate
from doublecover.routing.split import assign_starts, split_chain
from doublecover.routing.tours import scc_tour
from doublecover.scenario import Scenario, TeamParams

PLANNERS = ("hcmr", "g-mscc", "s-mscc", "mgreedy", "lawnmower")
CORNERS = ((0.2, 0.2, 0.0), (4.5, 0.2, 0.0), (2.35, 4.3, 0.0))
CASES = {
    "no depots": (None, False),
    "own depots": (CORNERS, False),
    "own depots + return": (CORNERS, True),
    "shared depot + return": (((0.2, 0.2, 0.0),), True),
}


def _scenario(label: str, n: int, depots, returns: bool) -> Scenario:
    cracks, ws = load_crack_map(crackmaps_dir() / TABLE1_MAPS[label],
                                workspace=Scenario.rectangle(4.7, 4.5))
    depots = None if depots is None else tuple(depots[:n]) if len(depots) > 1 else depots
    return Scenario(workspace=ws, cracks=cracks, name=label,
                    team=TeamParams(n_robots=n, depots=depots, return_to_depot=returns))


def _objective(p) -> float:
    m = p.metrics
    return float(m["total_path_length_m"]) + p.scenario.team.alpha * float(m["task_time_s"])


def planners_table(labels: list[str], n: int) -> None:
    print("| map | case | planner | path [m] | time [s] | objective / lawnmower's | plan [s] |")
    print("|---|---|---|---:|---:|---:|---:|")
    for label in labels:
        for case, (depots, returns) in CASES.items():
            sc = _scenario(label, n, depots, returns)
            prep = prepare(sc)
            rows = []
            for name in PLANNERS:
                t0 = time.perf_counter()
                p = plan(sc, planner=name, prepared=prep)
                rows.append((name, p, time.perf_counter() - t0))
            lawn = _objective(next(p for name, p, _ in rows if name == "lawnmower"))
            for name, p, dt in rows:
                m = p.metrics
                print(f"| {label} | {case} | {name} | {m['total_path_length_m']:.2f} | "
                      f"{m['task_time_s']:.1f} | {_objective(p) / lawn:.3f} | {dt:.1f} |")


def split_table(labels: list[str], n: int) -> None:
    print("\n| map | case | blind cut, matched after [m] | legs priced in the split [m] | gain |")
    print("|---|---|---:|---:|---:|")
    gains = []
    for label in labels:
        for case, (depots, returns) in CASES.items():
            if depots is None:
                continue
            sc = _scenario(label, n, depots, returns)
            problem = prepare(sc).problem
            chain = allocate(problem, scc_tour(problem.graphs.sim)).chain
            robot, alpha = sc.robot, sc.team.alpha
            starts = problem.start_positions()
            ours = split_chain(chain, n_robots=n, robot=robot, alpha=alpha,
                               start_positions=starts, workspace=problem.workspace,
                               returns=returns)
            blind = split_chain(chain, n_robots=n, robot=robot, alpha=alpha,
                                workspace=problem.workspace)
            paths = assign_starts([list(p.segments) for p in blind.robots], starts,
                                  problem.workspace, returns=returns, robot=robot, alpha=alpha)
            lengths = [sum(s.length for s in p) for p in paths]
            times = [sum(s.duration(robot) for s in p) for p in paths]
            blind_obj = sum(lengths) + alpha * max(times)
            gain = 1.0 - ours.objective / blind_obj
            gains.append(gain)
            print(f"| {label} | {case} | {blind_obj:.2f} | {ours.objective:.2f} | "
                  f"{100 * gain:.1f} % |")
    print(f"\nsplit gain: mean {100 * np.mean(gains):.1f} %, min {100 * min(gains):.1f} %, "
          f"max {100 * max(gains):.1f} % over {len(gains)} cases")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--maps", nargs="+", default=list(TABLE1_MAPS))
    ap.add_argument("--robots", type=int, default=3)
    args = ap.parse_args()
    print(machine_line())
    planners_table(args.maps, args.robots)
    split_table(args.maps, args.robots)


if __name__ == "__main__":
    main()
