"""The whole-site metrics of a region-joined plan, metric by metric.

Usage::

    python benchmarks/bench_metrics.py [--k 20] [--robots 20] [--planner lawnmower]
                                       [--plan PICKLE]

Plans ``gen:uniform:100:0:K`` (K x K paper tiles) in regions with ``--jobs 2``
(or loads ``--plan``, a pickled :class:`~doublecover.trajectory.Plan`; with
``--plan`` missing the plan is pickled there for the next run), then times
each part of :func:`doublecover.metrics.evaluate` on it: sensor coverage,
filling coverage, both crossing counts, the timed conflicts (of them, the
robots' timelines) and the whole ``evaluate``.  These run serially in the
main process after the regions are planned (about 35 s of the 1,000x run on
2026-12-21 before the filling, sensor, timeline and conflict-filter changes).
Prints one JSON row: the plan's size and seconds per part.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time


def _plan(k: int, n: int, planner: str, path: str | None):
    if path and os.path.exists(path):
        with open(path, "rb") as fh:
            return pickle.load(fh)
    from doublecover.bench.runner import load_map
    from doublecover.regions import plan_regions
    from doublecover.scenario import TeamParams

    sc, _ = load_map(f"gen:uniform:100:0:{k}")
    sc = sc.replace(team=TeamParams(n_robots=n, alpha=sc.team.alpha))
    plan = plan_regions(sc, planner=planner, seed=0, regions="auto", jobs=2)
    if path:
        with open(path, "wb") as fh:
            pickle.dump(plan, fh)
    return plan


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=20, help="mosaic side in paper tiles")
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--planner", default="lawnmower")
    ap.add_argument("--plan", default=None, help="pickled plan to load (or to write)")
    args = ap.parse_args()

    from doublecover import metrics
    from doublecover.schedule import schedule_safety_distance, timed_conflicts
    from doublecover.schedule.timing import timelines
    from doublecover.trajectory import Mode

    plan = _plan(args.k, args.robots, args.planner, args.plan)
    sc, robots, robot = plan.scenario, plan.robots, plan.scenario.robot
    parts = {
        "sensor_coverage": lambda: metrics.sensor_coverage(robots, sc.sensing_region, robot.r),
        "filling_coverage": lambda: metrics.filling_coverage(robots, sc.cracks.geometry(),
                                                             robot.a),
        "conflicts": lambda: metrics.conflicts(robots),
        "conflicts_exploration": lambda: metrics.conflicts(robots, modes=(Mode.EXPLORE,)),
        "timelines": lambda: timelines(robots, robot),
        "timed_conflicts": lambda: len(timed_conflicts(
            robots, robot, distance=schedule_safety_distance(robot))),
        "evaluate": lambda: metrics.evaluate(
            plan, service_length=plan.metrics["service_length_m"],
            free_area=plan.metrics["free_area_m2"]),
    }
    row: dict = {"k": args.k, "robots": len(robots), "planner": plan.planner,
                 "vertices": sum(len(p.xy()) for p in robots if p.segments),
                 "segments": sum(len(p.segments) for p in robots),
                 "cracks": len(sc.cracks.polylines)}
    for name, run in parts.items():
        t = time.perf_counter()
        run()
        row[f"{name}_s"] = round(time.perf_counter() - t, 3)
    print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
