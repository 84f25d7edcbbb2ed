"""Benchmark of the nozzle MPC and the closed-loop simulation (issue 5).

Measures, per robot, MPC steps per second and the real-time factor
(simulated time / wall time) at dt = 0.01 s, H = 20, on a plan.json given on
the command line or, without one, on the built-in three-robot hand-made plan
(``example_plan("team")`` of ``tests/control_fixtures.py``).  Writes
``benchmarks/results/control-<date>.md`` with the machine description.

Usage::

    python benchmarks/bench_control.py [PLAN.json] [--solver qpoases] [--jit]
        [--out benchmarks/results/control-YYYY-MM-DD.md] [--sim-dir DIR]
        [--prediction path|straight]

``--prediction`` selects the avoidance's yield prediction
(:class:`~doublecover.control.avoidance.AvoidanceSettings`); the report lists
the avoidance events (contiguous runs of avoiding steps of one robot), longest
first, with the nearest other robot at their start.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.bench import machine_info
from doublecover.control.avoidance import PREDICTIONS
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import AlignMPC, FollowMPC, MPCSettings, band_line
from doublecover.control.result import PHASES, SimulationResult
from doublecover.control.simulate import (
    SimulationSettings,
    simulate_plan,
    write_simulation_outputs,
)
from doublecover.trajectory import Plan

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

#: Avoidance events listed in the report (the longest ones).
EVENTS_LISTED = 15
#: Avoiding runs of one robot less than this apart are one event (a yield chatters) [s].
EVENT_GAP = 0.5
#: An avoidance event whose robot moved farther than this was (partly) a detour [m].
DETOUR_MOVE = 0.01


def machine() -> dict[str, str]:
    """The shared machine description, plus the solver stack and the commit."""
    import casadi

    base = machine_info()
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=False).stdout.strip()
    except OSError:
        rev = "?"
    return {"cpu": str(base["cpu"]), "nproc": str(base["cores"]), "python": str(base["python"]),
            "casadi": str(getattr(casadi, "__version__", "?")), "numpy": np.__version__,
            "platform": platform.platform(), "commit": rev or "?"}


def micro(settings: MPCSettings, n: int = 3000) -> dict[str, float]:
    """Isolated MPC steps: ALIGNMPC from a far pose, FOLLOWMPC on a straight crack."""
    model = OmniRobotModel()
    out: dict[str, float] = {}
    align = AlignMPC(model, settings)
    q = np.array([0.0, 0.0, 0.0])
    times = []
    for k in range(n):
        if k % 300 == 0:
            q = np.array([0.5 * np.cos(k), 0.5 * np.sin(k), float(k % 7) - 3.0])
        r = align.step(q, np.array([0.0, 0.0]), 0.3)
        times.append(r.solve_time)
        q = model.step(q, r.u, settings.dt)
    out["align_mean_s"] = float(np.mean(times))
    out["align_p95_s"] = float(np.percentile(times, 95))
    follow = FollowMPC(model, settings)
    H = settings.horizon
    q = np.array([0.3, 0.0, np.pi - model.phi])
    times = []
    lines = np.tile(band_line(np.zeros(2), np.array([1.0, 0.0])), (H, 1))
    tangents = np.tile([1.0, 0.0], (H, 1))
    for k in range(n):
        x = model.nozzle(q)[0] + 0.0003 * np.arange(1, H + 1)
        refs = np.column_stack([x, 0.02 * np.sin(8 * x)])
        r = follow.step(q, refs, lines, tangents)
        times.append(r.solve_time)
        q = model.step(q, r.u, settings.dt)
        if k % 1000 == 999:
            q = np.array([0.3, 0.0, np.pi - model.phi])
            follow.reset()
    out["follow_mean_s"] = float(np.mean(times))
    out["follow_p95_s"] = float(np.percentile(times, 95))
    return out


def avoidance_events(res: SimulationResult) -> list[dict[str, Any]]:
    """Every run of avoiding steps of one robot (gaps below ``EVENT_GAP`` bridged), longest first.

    Each event: robot, start time, span and avoiding time (duration) [s], the
    robot's position at the start and how far it moved in its avoiding steps [m],
    and the nearest other robot at the start (index, distance [m], phase).
    """
    events = []
    gap = int(round(EVENT_GAP / res.dt))
    for i, tr in enumerate(res.robots):
        av = np.concatenate([[False], tr.avoiding, [False]]).astype(int)
        runs: list[list[int]] = []
        for a, b in zip(np.flatnonzero(np.diff(av) == 1).tolist(),
                        np.flatnonzero(np.diff(av) == -1).tolist(), strict=True):
            if runs and a - runs[-1][1] <= gap:
                runs[-1][1] = b
            else:
                runs.append([a, b])
        step = np.diff(tr.pose[:, :2], axis=0)
        for k0, k1 in runs:
            p = tr.pose[k0, :2]
            others = [(float(np.hypot(*(o.pose[min(k0, len(o.pose) - 1), :2] - p))), j)
                      for j, o in enumerate(res.robots) if j != i]
            dist, j = min(others) if others else (float("nan"), -1)
            other = res.robots[j] if j >= 0 else None
            phase = (PHASES[other.phase[k0]] if other is not None and k0 < len(other.phase)
                     else "done")
            events.append({"robot": i, "start": k0 * res.dt, "span": (k1 - k0) * res.dt,
                           "duration": float(tr.avoiding[k0:k1].sum()) * res.dt,
                           "x": float(p[0]), "y": float(p[1]),
                           "moved": float(np.sum(np.hypot(*step[k0:k1][tr.avoiding[k0:k1]].T))),
                           "other": j, "distance": dist, "other_phase": phase})
    return sorted(events, key=lambda e: -e["duration"])


def events_table(events: list[dict[str, Any]]) -> list[str]:
    """The report's lines of the longest avoidance events."""
    if not events:
        return ["No avoidance events."]
    lines = [f"{len(events)} avoidance events, the longest {min(len(events), EVENTS_LISTED)}:",
             "", "| robot | start [s] | span [s] | avoiding [s] | at (x, y) [m] | moved [m] "
             "| kind | nearest robot | its distance [m] | its phase |", "|---" * 10 + "|"]
    for e in events[:EVENTS_LISTED]:
        kind = "detour" if e["moved"] > DETOUR_MOVE else "yield/hold"
        lines.append(f"| {e['robot']} | {e['start']:.2f} | {e['span']:.2f} | {e['duration']:.2f} | "
                     f"({e['x']:.3f}, {e['y']:.3f}) | {e['moved']:.3f} | {kind} | {e['other']} | "
                     f"{e['distance']:.3f} | {e['other_phase']} |")
    return lines


def load_plan(path: str | None) -> tuple[Plan, str]:
    """The plan to simulate and its label: ``path``, or the hand-made three-robot plan."""
    if path:
        return Plan.from_file(path), path
    from control_fixtures import example_plan

    return example_plan("team"), "built-in example_plan('team') (3 robots: straight, Y branch, arc)"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan", nargs="?", help="plan.json (default: built-in 3-robot plan)")
    ap.add_argument("--solver", default="qpoases")
    ap.add_argument("--jit", action="store_true", help="JIT-compile the QP assembly")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--sim-dir", type=Path, default=None,
                    help="also write sim_metrics.json / simulation.png / .gif here")
    ap.add_argument("--prediction", choices=PREDICTIONS, default=PREDICTIONS[0],
                    help="the avoidance's yield prediction (default: %(default)s)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    settings = MPCSettings(solver=args.solver, jit=args.jit, dt=args.dt, horizon=args.horizon)
    info = machine()
    t0 = time.perf_counter()
    mic = micro(settings)
    plan, label = load_plan(args.plan)
    cpu0 = time.process_time()
    sim = SimulationSettings()
    sim = dataclasses.replace(sim, avoidance=dataclasses.replace(sim.avoidance,
                                                                 prediction=args.prediction))
    res = simulate_plan(plan, dt=args.dt, horizon=args.horizon, settings=settings,
                        simulation=sim)
    cpu = time.process_time() - cpu0
    m = res.metrics()
    if args.sim_dir:
        write_simulation_outputs(res, args.sim_dir)
    # Per robot: its own MPC time plus an equal share of the rest of the loop.
    mpc_total = sum(float(np.nansum(tr.solve_time)) for tr in res.robots)
    rows = []
    for i, tr in enumerate(res.robots):
        mpc = tr.solve_time[np.isfinite(tr.solve_time)]
        sim_t = len(tr.u) * res.dt
        own = float(mpc.sum()) + (res.wall_time - mpc_total) / len(res.robots)
        rows.append((i, len(tr.u), len(mpc), float(mpc.mean()) if len(mpc) else 0.0,
                     len(mpc) / float(mpc.sum()) if len(mpc) else float("nan"),
                     sim_t / own if own > 0 else float("nan")))
    date = _dt.date.today().isoformat()
    out = args.out or Path(__file__).parent / "results" / f"control-{date}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        f"# Control benchmark ({date})", "",
        "Nozzle MPC (ALIGNMPC / FOLLOWMPC as real-time-iteration QPs) and closed-loop "
        "simulation, `python benchmarks/bench_control.py"
        + (f" {args.plan}" if args.plan else "") + f" --prediction {args.prediction}`.", "",
        "## Machine", "",
        *[f"- {k}: {v}" for k, v in info.items()], "",
        f"## Settings\n\nsolver `{args.solver}`, jit {args.jit}, dt = {args.dt} s, "
        f"H = {args.horizon}, epsilon = {settings.epsilon} m, delta = {settings.delta}, "
        f"yield prediction `{args.prediction}`", "",
        "## Isolated MPC steps (QP assembly + solve, warm-started)", "",
        "| problem | mean [ms] | p95 [ms] | steps/s |", "|---|---|---|---|",
        f"| ALIGNMPC | {1e3 * mic['align_mean_s']:.3f} | {1e3 * mic['align_p95_s']:.3f} | "
        f"{1 / mic['align_mean_s']:.0f} |",
        f"| FOLLOWMPC | {1e3 * mic['follow_mean_s']:.3f} | {1e3 * mic['follow_p95_s']:.3f} | "
        f"{1 / mic['follow_mean_s']:.0f} |", "",
        f"## Closed-loop simulation: {label}", "",
        "| robot | steps | MPC steps | MPC mean [ms] | MPC steps/s | real-time factor |",
        "|---|---|---|---|---|---|",
        *[f"| {i} | {n} | {k} | {1e3 * mean:.3f} | {sps:.0f} | {rtf:.1f}x |"
          for i, n, k, mean, sps, rtf in rows], "",
        f"- whole team: simulated {m['simulated_time_s']:.1f} s in {m['wall_time_s']:.1f} s wall "
        f"(team real-time factor {m['real_time_factor']:.1f}x, "
        f"per robot {m['real_time_factor_per_robot']:.1f}x)",
        f"- CPU time of the simulation {cpu:.1f} s (wall {res.wall_time:.1f} s; a wall time well "
        f"above the CPU time means the machine was shared): per-robot real-time factor on CPU "
        f"time {len(res.robots) * m['simulated_time_s'] / cpu:.1f}x",
        f"- load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs",
        f"- MPC solve time mean / p95 / max: {1e3 * m['mpc_solve_time_mean_s']:.3f} / "
        f"{1e3 * m['mpc_solve_time_p95_s']:.3f} / {1e3 * m['mpc_solve_time_max_s']:.3f} ms, "
        f"failed solves {m['failed_solves']}",
        f"- filling coverage (1 cm) {100 * m['filling_coverage']:.2f} %, tracking error mean / "
        f"p95 / max {1e3 * m['tracking_error_mean_m']:.2f} / "
        f"{1e3 * m['tracking_error_p95_m']:.2f} / {1e3 * m['tracking_error_max_m']:.2f} mm",
        f"- task time {m['task_time_s']:.1f} s, avoidance time {m['avoidance_time_s']:.1f} s, "
        f"min separation {m['min_separation_m']} m (safety {m['safety_distance_m']:.3f} m)",
        f"- target >= 10x real time per robot: "
        f"{'met' if all(r[5] >= 10 for r in rows) else 'NOT met'}",
        "", "## Avoidance events", "", *events_table(avoidance_events(res)),
        "", f"Benchmark wall time {time.perf_counter() - t0:.1f} s.", "",
    ]
    out.write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
