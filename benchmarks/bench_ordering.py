"""HCMR and the lawnmower with and without the OR-Tools ordering of works (issue 8).

For each map (an evenly spaced subset of the 80 shared maps, or the four
Table I maps), every planner runs twice on the same prepared problem: with
the current polish (numba 2-opt / or-opt kernels) and with the vehicle-routing
reordering of :mod:`doublecover.routing.vrp` on top
(``Conditions(vrp=SCOPE)``).  Prints per-map rows, the mean per-map ratios
HCMR / lawnmower (path, task time) for each combination, the mean gain of
the VRP per planner and the routing times, and writes a CSV.

    python benchmarks/bench_ordering.py --maps 30 --robots 3 --scope team
    python benchmarks/bench_ordering.py --table1 --robots 1 --scope team
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import numpy as np

from doublecover.bench.data import all_maps, crackmaps_dir
from doublecover.bench.runner import _prepared
from doublecover.bench.suites import TABLE1_MAPS, machine_line
from doublecover.pipeline import Prepared, plan
from doublecover.routing import Conditions
from doublecover.scenario import TeamParams

PLANNERS = ("hcmr", "lawnmower")


def _maps(args: argparse.Namespace) -> list[tuple[str, str]]:
    if args.table1:
        return [(lab, f"shared:{ref}") for lab, ref in TABLE1_MAPS.items()]
    root = crackmaps_dir()
    paths = all_maps()
    pick = np.unique(np.linspace(0, len(paths) - 1, min(args.maps, len(paths))).round())
    return [(paths[int(i)].stem, f"shared:{paths[int(i)].relative_to(root)}") for i in pick]


def _run(ref: str, n_robots: int, planner: str, vrp: str | None) -> dict[str, float]:
    sc, prep, extra = _prepared(ref)
    team = TeamParams(n_robots=n_robots, alpha=sc.team.alpha)
    sc = sc.replace(team=team)
    # A fresh memo: both runs pay for their own realisations.
    problem = dataclasses.replace(prep.problem, scenario=prep.problem.scenario.replace(team=team),
                                  conditions=Conditions(vrp=vrp), cache={})
    t0 = time.perf_counter()
    p = plan(sc, planner=planner, prepared=Prepared(problem, prep.timings), extra_timings=extra)
    wall = time.perf_counter() - t0
    m = p.metrics
    return {"path": float(m["total_path_length_m"]), "time": float(m["task_time_s"]),
            "objective": float(m["total_path_length_m"]) + team.alpha * float(m["task_time_s"]),
            "routing_s": float(m["planning_time_by_stage"]["routing"]), "wall_s": wall,
            "coverage": float(m["sensor_coverage"]), "filling": float(m["filling_coverage"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--maps", type=int, default=80, help="maps of the 80 shared ones")
    ap.add_argument("--table1", action="store_true", help="the four Table I maps instead")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--scope", default="team", help="vrp scope (doublecover.routing.vrp.SCOPES)")
    ap.add_argument("--csv", default=None)
    args = ap.parse_args()
    print(machine_line())
    rows = []
    for label, ref in _maps(args):
        row: dict[str, object] = {"map": label}
        for pl in PLANNERS:
            for tag, vrp in (("base", None), ("vrp", args.scope)):
                r = _run(ref, args.robots, pl, vrp)
                row.update({f"{pl}_{tag}_{k}": v for k, v in r.items()})
        rows.append(row)
        print(label, " ".join(f"{pl}:{row[f'{pl}_base_path']:.2f}->{row[f'{pl}_vrp_path']:.2f}m "
                              f"{row[f'{pl}_base_time']:.1f}->{row[f'{pl}_vrp_time']:.1f}s "
                              f"routing {row[f'{pl}_base_routing_s']:.2f}->"
                              f"{row[f'{pl}_vrp_routing_s']:.2f}s" for pl in PLANNERS),
              flush=True)

    def mean(key: str) -> float:
        return float(np.mean([float(r[key]) for r in rows]))  # type: ignore[arg-type]

    def ratio(a: str, b: str, what: str) -> float:
        return float(np.mean([float(r[f"hcmr_{a}_{what}"]) / float(r[f"lawnmower_{b}_{what}"])  # type: ignore[arg-type]
                              for r in rows]))

    print(f"\n{len(rows)} maps, N = {args.robots}, scope {args.scope}")
    for a, b in (("base", "base"), ("vrp", "base"), ("vrp", "vrp")):
        print(f"hcmr {a} / lawnmower {b}: path {ratio(a, b, 'path'):.4f}, "
              f"time {ratio(a, b, 'time'):.4f}")
    for pl in PLANNERS:
        gain = np.mean([1 - float(r[f"{pl}_vrp_objective"]) / float(r[f"{pl}_base_objective"])  # type: ignore[arg-type]
                        for r in rows])
        better = sum(float(r[f"{pl}_vrp_objective"]) < float(r[f"{pl}_base_objective"]) - 1e-9  # type: ignore[arg-type]
                     for r in rows)
        worse = sum(float(r[f"{pl}_vrp_objective"]) > float(r[f"{pl}_base_objective"]) + 1e-9  # type: ignore[arg-type]
                    for r in rows)
        print(f"{pl}: objective gain {100 * gain:.3f} % mean, better on {better}, worse on "
              f"{worse}; mean path {mean(f'{pl}_base_path'):.3f} -> {mean(f'{pl}_vrp_path'):.3f} m,"
              f" time {mean(f'{pl}_base_time'):.2f} -> {mean(f'{pl}_vrp_time'):.2f} s, routing "
              f"{mean(f'{pl}_base_routing_s'):.3f} -> {mean(f'{pl}_vrp_routing_s'):.3f} s; "
              f"min coverage {min(float(r[f'{pl}_vrp_coverage']) for r in rows):.4f}, "  # type: ignore[arg-type]
              f"min filling {min(float(r[f'{pl}_vrp_filling']) for r in rows):.4f}")  # type: ignore[arg-type]
    if args.csv:
        Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
