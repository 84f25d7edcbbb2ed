"""HCMR benchmarks: exhaustive optimality study, real maps against G-mSCC, planning time.

Usage::

    python benchmarks/bench_hcmr.py optimality [--seeds 300]   # writes tests/fixtures/hcmr/
    python benchmarks/bench_hcmr.py maps                         # shared real maps, 3 robots
    python benchmarks/bench_hcmr.py timing                       # tiled maps, growth exponent

Setup of ``maps`` and ``timing``: the paper's site (4.7 m x 4.5 m), three
robots with the paper's robot (defaults of RobotParams), canvas scaled
uniformly to fit the workspace (``load_crack_map(path, workspace=...)``).
Planning time is the routing stage only (after loading and preparing G_sim).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from doublecover.bench.data import all_maps, map_label  # noqa: E402
from doublecover.cracks.io import load_crack_map  # noqa: E402
from doublecover.metrics import conflicts, lower_bounds  # noqa: E402
from doublecover.pipeline import prepare  # noqa: E402
from doublecover.routing.hcmr import TourCoster, plan_hcmr  # noqa: E402
from doublecover.routing.planners import plan_gmscc  # noqa: E402
from doublecover.routing.tours import eulerian_circuits  # noqa: E402
from doublecover.scenario import CrackNetwork, Scenario, TeamParams  # noqa: E402
from doublecover.trajectory import Mode  # noqa: E402

FIXTURES = ROOT / "tests" / "fixtures" / "hcmr"
RESULTS = ROOT / "benchmarks" / "results"
REL_TOL = 1e-9


def optimality_instance(prob) -> dict:
    """Exhaustive check of one small instance: HCMR best vs every Eulerian circuit."""
    import dataclasses

    from doublecover.routing import Conditions

    # Tours under a fixed realisation: the polish would reorder their items.
    prob = dataclasses.replace(prob, conditions=Conditions(polish=False))
    sim = prob.graphs.sim
    coster = TourCoster(prob)
    from hcmr_instances import orbit

    circuits = list(eulerian_circuits(sim))
    tours = [t for c in circuits for t in orbit(c)]
    single = coster.evaluate(tours)["single"]
    res = plan_hcmr(prob, np.random.default_rng(0), merge_cells=False,
                    include_scc_tour=False)  # the regulated set only: Theorem 1
    hcmr = float(sum(r.length for r in res.robots))
    k = int(np.argmin(single))
    opt = float(single[k])
    ids = lambda t: [int(sim[u][v][q]["id"]) for u, v, q in t]  # noqa: E731
    from doublecover.routing.morse import morse_report

    return {
        "optimum_morse_bounded": morse_report(prob, tours[k]).bounded,
        "n_edges": sim.number_of_edges(), "n_circuits": len(circuits),
        "hcmr_length_m": hcmr, "optimum_length_m": opt,
        "gap": (hcmr - opt) / opt, "optimal_tour_ids": ids(tours[k]),
        "n_candidates": res.info["n_candidates"], "n_morse_bounded": res.info["n_morse_bounded"],
    }


def cmd_optimality(args) -> None:
    from hcmr_instances import small_problem, small_scenario

    rows, counter = [], []
    t0 = time.perf_counter()
    for dist in ("uniform", "gaussian"):
        for seed in range(args.seeds):
            prob = small_problem(seed, dist)
            if prob is None:
                continue
            r = optimality_instance(prob)
            r.update(distribution=dist, seed=seed)
            rows.append(r)
            if r["gap"] > REL_TOL:
                counter.append({**r, "scenario": small_scenario(seed, dist).to_dict()})
    dt = time.perf_counter() - t0
    gaps = np.array([r["gap"] for r in rows])
    FIXTURES.mkdir(parents=True, exist_ok=True)
    (FIXTURES / "counterexamples.json").write_text(json.dumps(
        {"rel_tol": REL_TOL, "seeds": args.seeds, "counterexamples": counter}, indent=1))
    lines = [
        "# HCMR optimality under a fixed sweep direction (exhaustive)", "",
        f"Instances: {len(rows)} (seeds 0..{args.seeds - 1}, uniform and gaussian, "
        f"G_sim <= 14 edges), {dt:.0f} s.",
        f"Eulerian circuits per instance: median {int(np.median([r['n_circuits'] for r in rows]))}"
        f", max {max(r['n_circuits'] for r in rows)}.", "",
        f"- HCMR optimal (gap <= {REL_TOL:g}): **{(gaps <= REL_TOL).mean():.1%}** "
        f"({int((gaps <= REL_TOL).sum())}/{len(rows)})",
        f"- worst gap: **{gaps.max():.2%}**, mean gap over counterexamples: "
        f"{gaps[gaps > REL_TOL].mean() if (gaps > REL_TOL).any() else 0:.2%}",
    ]
    for dist in ("uniform", "gaussian"):
        g = np.array([r["gap"] for r in rows if r["distribution"] == dist])
        lines.append(f"- {dist}: optimal {(g <= REL_TOL).mean():.1%} of {len(g)}, "
                     f"worst {g.max():.2%}")
    opt_bounded = sum(1 for r in rows if r["n_morse_bounded"] > 0)
    opt_is_b = sum(1 for r in rows if r["optimum_morse_bounded"])
    lines += ["", f"Instances where HCMR produced at least one Morse-bounded tour: {opt_bounded}.",
              f"Instances whose (first) optimal tour is Morse bounded: {opt_is_b} "
              f"({opt_is_b / len(rows):.1%}); among the counterexamples: "
              f"{sum(1 for r in counter if r['optimum_morse_bounded'])}/{len(counter)}.",
              "", "Counterexamples (fixtures in tests/fixtures/hcmr/counterexamples.json):", "",
              "| dist | seed | edges | circuits | HCMR [m] | optimum [m] | gap |",
              "|---|---|---|---|---|---|---|"]
    for r in sorted(counter, key=lambda r: -r["gap"]):
        lines.append(f"| {r['distribution']} | {r['seed']} | {r['n_edges']} | {r['n_circuits']} "
                     f"| {r['hcmr_length_m']:.3f} | {r['optimum_length_m']:.3f} | {r['gap']:.2%} |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "hcmr-optimality.md").write_text(text)
    print(text)


def _metrics(res, prob) -> dict:
    robot = prob.scenario.robot
    L = sum(r.length for r in res.robots)
    t = max(r.duration(robot) for r in res.robots)
    lb_l, lb_t = lower_bounds(service_length=prob.crack_graph.service_length,
                              free_area=float(prob.decomposition.free.area),
                              n_robots=prob.scenario.team.n_robots, r=robot.r,
                              v_e=robot.v_e, v_s=robot.v_s)
    return {"L": L, "t": t, "conn": res.connection_length, "conf": conflicts(res.robots),
            "conf_e": conflicts(res.robots, modes=(Mode.EXPLORE,)), "rl": L / lb_l, "rt": t / lb_t}


def cmd_maps(args) -> None:
    ws = Scenario.rectangle(4.7, 4.5)
    rows = []
    for path in all_maps():
        dist, dens = map_label(path)
        net, w = load_crack_map(path, workspace=ws)
        prob = prepare(Scenario(workspace=w, cracks=net, team=TeamParams(n_robots=3))).problem
        t0 = time.perf_counter()
        h = plan_hcmr(prob, np.random.default_rng(0))
        th = time.perf_counter() - t0
        g = plan_gmscc(prob, np.random.default_rng(0))
        rows.append({"map": path.stem if dist == "uniform" else f"{path.parent.name}/{path.stem}",
                     "dist": dist, "dens": dens, "h": _metrics(h, prob), "g": _metrics(g, prob),
                     "time": th, "bounded": h.info["chosen_morse_bounded"],
                     "nb": h.info["n_morse_bounded"], "nc": h.info["n_candidates"]})
        print(rows[-1]["map"], f"{th:.2f}s", file=sys.stderr)
    lines = ["# HCMR vs G-mSCC on the shared real maps", "",
             "Paper setup: 4.7 m x 4.5 m, 3 robots, paper robot, canvas scaled uniformly to fit "
             "the workspace; seed 0. L = total path length [m], t = task time [s], conn = "
             "connection length [m], conf = crossings between robots (all modes / exploration "
             "only), L/LB and t/LB = ratios to the lower bounds; plan = HCMR routing time [s].", "",
             "| map | HCMR L | G L | HCMR t | G t | HCMR conn | G conn | HCMR conf (expl) | "
             "G conf (expl) | HCMR L/LB | G L/LB | HCMR t/LB | G t/LB | cand / bounded | plan |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        h, g = r["h"], r["g"]
        lines.append(
            f"| {r['map']} | {h['L']:.1f} | {g['L']:.1f} | {h['t']:.0f} | {g['t']:.0f} | "
            f"{h['conn']:.1f} | {g['conn']:.1f} | {h['conf']} ({h['conf_e']}) | "
            f"{g['conf']} ({g['conf_e']}) | {h['rl']:.2f} | {g['rl']:.2f} | {h['rt']:.2f} | "
            f"{g['rt']:.2f} | {r['nc']} / {r['nb']} | {r['time']:.2f} |")

    def summary(sel, label):
        if not sel:
            return
        dl = [100 * (r["g"]["L"] - r["h"]["L"]) / r["g"]["L"] for r in sel]
        dt = [100 * (r["g"]["t"] - r["h"]["t"]) / r["g"]["t"] for r in sel]
        zero = np.mean([r["h"]["conf_e"] == 0 for r in sel])
        zero_g = np.mean([r["g"]["conf_e"] == 0 for r in sel])
        mean = lambda k, p: np.mean([r[p][k] for r in sel])  # noqa: E731
        lines.append(
            f"| {label} ({len(sel)}) | {mean('L', 'h'):.1f} | {mean('L', 'g'):.1f} | "
            f"{np.mean(dl):+.1f} % | {mean('t', 'h'):.0f} | {mean('t', 'g'):.0f} | "
            f"{np.mean(dt):+.1f} % | {mean('conn', 'h'):.1f} | {mean('conn', 'g'):.1f} | "
            f"{mean('conf', 'h'):.1f} | {mean('conf', 'g'):.1f} | {zero:.0%} | {zero_g:.0%} | "
            f"{mean('rl', 'h'):.2f} | {mean('rl', 'g'):.2f} |")

    lines += ["", "Averages (shorter = positive: G-mSCC minus HCMR over G-mSCC):", "",
              "| maps | HCMR L | G L | L shorter | HCMR t | G t | t shorter | HCMR conn | G conn |"
              " HCMR conf | G conf | HCMR zero expl. crossings | G zero | HCMR L/LB | G L/LB |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    summary(rows, "all")
    summary([r for r in rows if r["dist"] == "uniform"], "uniform")
    summary([r for r in rows if r["dist"] == "uniform" and 80 <= r["dens"] <= 100],
            "uniform 80-100 (paper target)")
    summary([r for r in rows if r["dist"] == "gaussian"], "gaussian")
    t100 = [r["time"] for r in rows if r["dens"] == 100]
    lines += ["", f"HCMR planning time on density-100 maps: median {statistics.median(t100):.2f} s,"
              f" max {max(t100):.2f} s ({len(t100)} maps).",
              f"Chosen tour Morse bounded on {np.mean([r['bounded'] for r in rows]):.0%} of maps."]
    text = "\n".join(lines) + "\n"
    (RESULTS / "hcmr-maps.md").write_text(text)
    print(text)


def tiled_scenario(nx_: int, ny_: int) -> Scenario:
    """``nx_ x ny_`` tiles of the density-100 real maps (same density, more area)."""
    maps = [p for p in all_maps() if map_label(p)[1] == 100]
    ws1 = Scenario.rectangle(4.7, 4.5)
    polys = []
    k = 0
    for i in range(nx_):
        for j in range(ny_):
            net, _ = load_crack_map(maps[k % len(maps)], workspace=ws1)
            k += 1
            off = np.array([4.7 * i, 4.5 * j])
            polys.extend(p + off for p in net.polylines)
    return Scenario(workspace=Scenario.rectangle(4.7 * nx_, 4.5 * ny_),
                    cracks=CrackNetwork(tuple(polys)), team=TeamParams(n_robots=3),
                    name=f"tiled-{nx_}x{ny_}")


def cmd_timing(args) -> None:
    sizes = [(1, 1), (2, 1), (2, 2), (3, 2), (5, 2)]
    rows = []
    for nx_, ny_ in sizes:
        prob = prepare(tiled_scenario(nx_, ny_)).problem
        ts = []
        for rep in range(args.repeats if nx_ * ny_ == 1 else 1):
            t0 = time.perf_counter()
            res = plan_hcmr(prob, np.random.default_rng(rep))
            ts.append(time.perf_counter() - t0)
        rows.append((nx_ * ny_, prob.graphs.sim.number_of_edges(),
                     len(prob.crack_graph.branches), statistics.median(ts), res.info))
        print(rows[-1][:4], file=sys.stderr)
    area = np.log([r[0] for r in rows])
    tt = np.log([r[3] for r in rows])
    ee = np.log([r[1] for r in rows])
    slope_a = float(np.polyfit(area, tt, 1)[0])
    slope_e = float(np.polyfit(ee, tt, 1)[0])
    lines = ["# HCMR planning time against map size", "",
             "Tiles of the density-100 real maps (4.7 m x 4.5 m each), 3 robots; routing time "
             "only (after loading and preparing G_sim), 2-core machine.", "",
             "| area x | G_sim edges | branches | HCMR time [s] | candidates | CMS expansions |",
             "|---|---|---|---|---|---|"]
    for a, e, b, t, info in rows:
        lines.append(f"| {a} | {e} | {b} | {t:.2f} | {info['n_candidates']} | "
                     f"{info['cms_expansions']} |")
    lines += ["", f"Growth exponent: time ~ area^{slope_a:.2f}, time ~ edges^{slope_e:.2f} "
              "(least squares on log-log)."]
    text = "\n".join(lines) + "\n"
    (RESULTS / "hcmr-timing.md").write_text(text)
    print(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("optimality")
    o.add_argument("--seeds", type=int, default=300)
    sub.add_parser("maps")
    t = sub.add_parser("timing")
    t.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    {"optimality": cmd_optimality, "maps": cmd_maps, "timing": cmd_timing}[args.cmd](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
