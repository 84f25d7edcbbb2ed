"""Plan-level deconfliction on the shared crack maps (issue 9, timed schedules).

For every shared map (80: 32 uniform PNGs, 48 gaussian .mat files), fitted
to the paper's 4.7 m x 4.5 m site, N = 3: plan with ``hcmr`` and with
``lawnmower`` (the same prepared problem), without deconfliction and with it
(the pipeline's: :func:`doublecover.schedule.deconflict` on the planner's
plan and, up to ``pipeline.DECONFLICT_CANDIDATES``, on its alternatives, the
cheapest after its waits kept), and report close approaches in nominal time
before and after (``conflicts_timed``, at the simulator's safety distance),
the makespan growth against the plan without deconfliction and the inserted
waiting.
Maps are keyed by their path under the crack-map folder (the two gaussian
sets reuse file names).  Deconfliction may pull a robot over beside its path
inside the site's free space (``space=scenario.centre_space``, as the
pipeline does).  Prints one line per map and planner and the summary;
``--report`` writes the Markdown report.

    python benchmarks/bench_schedule.py [--limit K] [--planners hcmr lawnmower]
        [--report benchmarks/results/schedule-2026-12-15.md]

``--team N`` instead deconflicts one plan of a large team: N robots on the
paper's site with one crack (the CLI's many-robot test), planned by the first
of ``--planners``; it prints the planning and deconfliction times [s], the
report and a SHA-256 of the schedule (run it under two checkouts, with
``PYTHONPATH=<checkout>/src``, to compare their speed on the same plan).
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
from pathlib import Path

from doublecover.bench.data import all_maps, crackmaps_dir
from doublecover.bench.suites import machine_line
from doublecover.cracks.io import load_crack_map
from doublecover.pipeline import plan, prepare
from doublecover.scenario import RobotParams, Scenario, TeamParams
from doublecover.schedule import (
    ScheduleSettings,
    makespan,
    schedule_safety_distance,
    timed_conflicts,
)
from doublecover.trajectory import team_objective


def map_key(path: Path) -> str:
    """The map's path under the crack-map folder without suffix, e.g.
    ``gaussian/Gaussian2/myCrackGauss_s20_50``: unique, where the file name is not
    (the gaussian sets Gaussian1 and Gaussian2 reuse file names)."""
    return path.relative_to(crackmaps_dir()).with_suffix("").as_posix()


def run_map(path: Path, planners: list[str], settings: ScheduleSettings) -> list[dict]:
    ws = Scenario.rectangle(4.7, 4.5)
    cracks, ws = load_crack_map(path, workspace=ws, min_spur=0.069)
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=3), name=path.stem)
    prep = prepare(sc)
    robot = sc.robot
    d = settings.distance(robot)
    rows = []
    for name in planners:
        p = plan(sc, planner=name, prepared=prep, deconflict=False)
        before = timed_conflicts(p.robots, robot, distance=d, dt=settings.dt)
        # The pipeline's deconfliction: the planner's plan or one of its alternatives,
        # whichever is cheapest after its waits (pipeline._deconflict_best).
        q = plan(sc, planner=name, prepared=prep, deconflict=True, schedule=settings)
        rep = q.info["deconfliction"]
        after = timed_conflicts(q.robots, robot, distance=d, dt=settings.dt)
        m0, m1 = makespan(p.robots, robot), makespan(q.robots, robot)
        o0, o1 = team_objective(p.robots, robot, sc.team.alpha), rep["objective_m"]
        rows.append({"map": map_key(path), "planner": name, "before": len(before),
                     "after": len(after), "makespan_s": m0, "makespan_after_s": m1,
                     "growth": (m1 - m0) / m0 if m0 > 0 else 0.0,
                     "objective_m": o0, "objective_after_m": o1,
                     "objective_growth": (o1 - o0) / o0 if o0 > 0 else 0.0,
                     "own_makespan_after_s": rep["makespan_after_s"] if rep["chosen"] == "planner"
                     else None,
                     "waiting_s": rep["waiting_s"], "rounds": rep["rounds"],
                     "fallback": rep["fallback_rounds"], "unresolved": rep["unresolved"],
                     "pullovers": rep["pullovers"], "added_length_m": rep["pullover_length_m"],
                     "plans_scheduled": rep["plans_scheduled"], "chosen": rep["chosen"],
                     "time_s": q.timings["schedule"]})
    return rows


def summary(rows: list[dict], planner: str) -> dict[str, float]:
    r = [x for x in rows if x["planner"] == planner]
    if not r:
        return {}
    g = [x["growth"] for x in r]
    return {"maps": len(r), "before_total": sum(x["before"] for x in r),
            "maps_with_conflicts_before": sum(x["before"] > 0 for x in r),
            "after_total": sum(x["after"] for x in r),
            "maps_with_conflicts_after": sum(x["after"] > 0 for x in r),
            "growth_mean": statistics.fmean(g), "growth_max": max(g),
            "waiting_mean_s": statistics.fmean(x["waiting_s"] for x in r),
            "waiting_max_s": max(x["waiting_s"] for x in r),
            "fallback_maps": sum(x["fallback"] > 0 for x in r),
            "pullover_maps": sum(x.get("pullovers", 0) > 0 for x in r),
            "growth_median": statistics.median(g),
            "objective_growth_mean": statistics.fmean(x.get("objective_growth", 0.0) for x in r),
            "alternative_maps": sum(x.get("chosen", "planner") != "planner" for x in r),
            "plans_mean": statistics.fmean(x.get("plans_scheduled", 1) for x in r),
            "time_mean_s": statistics.fmean(x["time_s"] for x in r),
            "time_max_s": max(x["time_s"] for x in r)}


def report(rows: list[dict], planners: list[str], command: str, total: int,
           settings: ScheduleSettings, distance: float) -> str:
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
    lines = [f"# Plan-level deconfliction on the shared maps ({date})", "",
             machine_line(), "", f"Command: `{command}`", "",
             f"{len({r['map'] for r in rows if r['planner'] == planners[0]})} of {total} shared "
             "maps (keyed by folder and name: Gaussian1 and Gaussian2 reuse file names), N = 3, "
             "the paper's "
             "4.7 m x 4.5 m site and robot.  Close approaches counted in nominal time every "
             f"{settings.dt} s at the simulator's safety distance {distance:.3f} m; the "
             f"deconfliction keeps {distance + settings.margin:.3f} m (margin "
             f"{settings.margin} m).  Makespan = slowest robot's nominal finishing time.", "",
             "Growth is measured against the plan the planner makes without deconfliction.  "
             "The deconfliction may schedule the planner's alternatives too (HCMR's other "
             "splits, the SCC tour, mGreedy's plan) and keep, of those no dearer in "
             "sum L + alpha max t_f than the planner's own plan after its waits, the quickest "
             "after waits (`plans` scheduled per map, mean; `alternative`: maps where one "
             "won).", "",
             "| planner | maps | conflicts_timed before (maps) | after (maps) | makespan growth "
             "mean | median | max | objective growth mean | waiting mean [s] | max [s] | "
             "fallback maps | pull-over maps | plans | alternative | "
             "deconflict time mean [s] | max [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in planners:
        s = summary(rows, name)
        if s:
            lines.append(
                f"| {name} | {s['maps']} | {s['before_total']} ({s['maps_with_conflicts_before']})"
                f" | {s['after_total']} ({s['maps_with_conflicts_after']}) | "
                f"{100 * s['growth_mean']:.2f} % | {100 * s['growth_median']:.2f} % | "
                f"{100 * s['growth_max']:.2f} % | {100 * s['objective_growth_mean']:.2f} % | "
                f"{s['waiting_mean_s']:.1f} | {s['waiting_max_s']:.1f} | {s['fallback_maps']} | "
                f"{s['pullover_maps']} | {s['plans_mean']:.2f} | {s['alternative_maps']} | "
                f"{s['time_mean_s']:.2f} | {s['time_max_s']:.2f} |")
    lines += _versus(rows, planners)
    lines += ["", "## Per map", "",
              "| map | planner | before | after | makespan [s] | after [s] | growth | "
              "waiting [s] | rounds | fallback | pull-overs | plans | chosen | time [s] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['map']} | {r['planner']} | {r['before']} | {r['after']} | "
                     f"{r['makespan_s']:.1f} | {r['makespan_after_s']:.1f} | "
                     f"{100 * r['growth']:.2f} % | {r['waiting_s']:.1f} | {r['rounds']} | "
                     f"{r['fallback']} | {r.get('pullovers', 0)} | {r.get('plans_scheduled', 1)} | "
                     f"{r.get('chosen', 'planner')} | {r['time_s']:.2f} |")
    return "\n".join(lines) + "\n"


def _versus(rows: list[dict], planners: list[str]) -> list[str]:
    """Mean per-map ratio of the first planner's makespan to each other's, before and
    after deconfliction (the maps both planned)."""
    out: list[str] = []
    first = {r["map"]: r for r in rows if r["planner"] == planners[0]}
    for other in planners[1:]:
        pairs = [(first[r["map"]], r) for r in rows if r["planner"] == other and r["map"] in first]
        if not pairs:
            continue
        before = statistics.fmean(a["makespan_s"] / b["makespan_s"] for a, b in pairs)
        after = statistics.fmean(a["makespan_after_s"] / b["makespan_after_s"] for a, b in pairs)
        faster = sum(a["makespan_after_s"] < b["makespan_after_s"] for a, b in pairs)
        out += ["", f"{planners[0]} / {other} makespan, mean per-map ratio over {len(pairs)} "
                f"maps: {before:.3f} nominal, {after:.3f} deconflicted ({planners[0]} faster "
                f"after deconfliction on {faster} maps)."]
    return out


def run_team(n_robots: int, planner: str) -> dict:
    """Plan and deconflict ``n_robots`` on the paper's site with one crack (see ``--team``)."""
    import hashlib
    import time

    import numpy as np

    from doublecover.scenario import CrackNetwork
    from doublecover.schedule import deconflict

    sc = Scenario(workspace=Scenario.rectangle(4.7, 4.5),
                  cracks=CrackNetwork((np.array([[0.5, 0.5], [2.0, 2.0]]),)),
                  team=TeamParams(n_robots=n_robots), name=f"one-crack-{n_robots}")
    t0 = time.perf_counter()
    p = plan(sc, planner=planner, seed=0)
    t1 = time.perf_counter()
    out, rep = deconflict(p.robots, sc.robot, space=sc.centre_space)
    t2 = time.perf_counter()
    digest = hashlib.sha256()
    for path in out:
        for seg in path.segments:
            digest.update(f"{seg.mode.value}|{seg.wait!r}|".encode() + seg.xy.tobytes())
    return {"robots": n_robots, "planner": planner, "plan_s": t1 - t0, "deconflict_s": t2 - t1,
            "rounds": rep.rounds, "waiting_s": rep.waiting_s, "pullovers": rep.pullovers,
            "unresolved": rep.unresolved, "sha256": digest.hexdigest()[:16]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="first K maps only")
    ap.add_argument("--every", type=int, default=1, help="every K-th map (spread a subset)")
    ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
    ap.add_argument("--start", type=int, default=0, help="first map index (with --every)")
    ap.add_argument("--rows", default=None, help="append each measured row to this JSONL file")
    ap.add_argument("--summarise", nargs="+", default=None, metavar="JSONL",
                    help="no planning: report the rows of these files")
    ap.add_argument("--report", default=None, help="write the Markdown report here")
    ap.add_argument("--team", type=int, default=None, metavar="N",
                    help="deconflict one plan of N robots on a small site instead")
    args = ap.parse_args(argv)
    if args.team is not None:
        print(machine_line())
        print(json.dumps(run_team(args.team, args.planners[0])))
        return 0
    crackmaps_dir()
    settings = ScheduleSettings()
    distance = schedule_safety_distance(RobotParams())
    rows: list[dict] = []
    if args.summarise:
        for f in args.summarise:
            rows += [json.loads(line) for line in Path(f).read_text().splitlines() if line]
        maps = []
    else:
        maps = all_maps()[args.start::args.every]
        if args.limit is not None:
            maps = maps[:args.limit]
    for k, path in enumerate(maps):
        for r in run_map(path, args.planners, settings):
            rows.append(r)
            if args.rows:
                with open(args.rows, "a", encoding="utf-8") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"[{k + 1}/{len(maps)}] {r['map']} {r['planner']}: conflicts_timed "
                  f"{r['before']} -> {r['after']}, makespan {r['makespan_s']:.1f} -> "
                  f"{r['makespan_after_s']:.1f} s ({100 * r['growth']:+.2f} %), waiting "
                  f"{r['waiting_s']:.1f} s, rounds {r['rounds']}, fallback {r['fallback']}, "
                  f"{r['time_s']:.2f} s", flush=True)
    for name in args.planners:
        print(name, summary(rows, name))
    if args.report:
        cmd = "python3 benchmarks/bench_schedule.py " + " ".join(sys.argv[1:] if argv is None
                                                                  else argv)
        text = report(rows, args.planners, cmd.strip(), len(all_maps()), settings, distance)
        Path(args.report).write_text(text, encoding="utf-8")
        print(f"wrote {args.report}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
