"""The three paper sweeps: Table I, Fig. 9 (density) and planning-time scaling.

Each suite builds its :class:`~doublecover.bench.runner.RunSpec` list, runs
it through :func:`~doublecover.bench.runner.run_sweep` (so every suite gets
--jobs, --scheduler, --resume and progress alike) and turns the CSV into
its reports.  The report writers read only the CSV rows, so ``--resume``
after an interruption regenerates the same reports.
"""

from __future__ import annotations

import datetime as _dt
import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.bench.paper import PAPER_TABLE1, PLANNER_NAMES, TABLE1_LABELS
from doublecover.bench.runner import RunSpec, SweepReport, run_sweep

#: The four Table I maps: one map per label from the shared set (sample 1 of
#: the uniform labels, Gaussian set 1 with sigma 10 for the gaussian ones).
TABLE1_MAPS = {
    "U80": "uniform/myCrack5_80_1.png",
    "U100": "uniform/myCrack8_100_1.png",
    "G80": "gaussian/Gaussian1/myCrackGauss_s10_80.mat",
    "G100": "gaussian/Gaussian1/myCrackGauss_s10_100.mat",
}

SETUP_NOTE = (
    "Setup: the paper's site, a 4.7 m x 4.5 m rectangle; the paper's robot (r = 23.6 cm, "
    "a = 6.9 cm, v_e = 0.1 m/s, v_s = 0.03 m/s, kappa_max = 8 1/m); alpha = 0.1 m/s. Each "
    "shared 3048 x 2896 px map (6.10 m x 5.79 m at the dataset's 2 mm/px) is scaled uniformly "
    "to fit the site, about 1.54 mm per pixel (`load_crack_map(path, workspace="
    "Scenario.rectangle(4.7, 4.5))`). Times are nominal (explore and transit at v_e, service "
    "at v_s); filling coverage is planner-level (crack within a of the service path); "
    "conflicts are crossings between different robots' paths.")


def machine_line() -> str:
    from doublecover.bench import machine_info

    m = machine_info()
    return (f"Measured {_dt.datetime.now().strftime('%Y-%m-%d %H:%M')} on {m['cpu']} "
            f"({m['cores']} cores), Python {m['python']}.")


@dataclass(frozen=True)
class SweepOptions:
    """Execution settings shared by every suite (the CLI flags)."""

    jobs: int | None = None
    scheduler: str | None = None
    resume: bool = False
    progress: bool = True


def _run(specs: list[RunSpec], csv_path: Path, opts: SweepOptions, desc: str) -> SweepReport:
    return run_sweep(specs, csv_path, jobs=opts.jobs, scheduler=opts.scheduler,
                     resume=opts.resume, progress=opts.progress, desc=desc)


def _f(row: Mapping[str, Any], key: str) -> float:
    v = row.get(key, "")
    return float(v) if v not in ("", None) else math.nan


# ================================================================= Table I

def table1_specs(labels: Sequence[str], planners: Sequence[str], *, n_robots: int = 3,
                 seed: int = 0, plan_dir: str | None = None,
                 paper_conditions: bool = False) -> list[RunSpec]:
    """Runs of Table I: every planner on every chosen map."""
    return [RunSpec(f"shared:{TABLE1_MAPS[lab]}", lab, pl, n_robots, seed, plan_dir=plan_dir,
                    paper_conditions=paper_conditions)
            for lab in labels for pl in planners]


#: The paper's headline margins of HCMR over the best baseline (abstract).
PAPER_MARGINS = {"path": 0.100, "time": 0.169}


def margins_markdown(rows: Sequence[Mapping[str, Any]], labels: Sequence[str],
                     planners: Sequence[str], *, against: Sequence[str],
                     extra: Sequence[str] = ()) -> list[str]:
    """HCMR's margins over the best of ``against``, over each, and over each of ``extra``."""
    by = {(r["planner"], r["label"]): r for r in rows if r.get("status") == "ok"}
    if "hcmr" not in planners:
        return []
    lines = ["## HCMR's margins (1 - HCMR / other; positive: HCMR better)", "",
             "Best baseline: the best of the paper's baselines (G-mSCC, S-mSCC, mGreedy) "
             "per map; the paper's column is its headline claim over them.", "",
             "| against | metric | " + " | ".join(labels) + " | mean | paper |",
             "|---|---|" + "---:|" * (len(labels) + 2)]
    others = [p for p in against if p in planners and p != "hcmr"]
    for who in ["best baseline", *others, *[p for p in extra if p in planners]]:
        for metric, key in (("path", "total_path_length_m"), ("time", "task_time_s")):
            vals = []
            for lab in labels:
                h = by.get(("hcmr", lab))
                pool = others if who == "best baseline" else [who]
                ref = [_f(by[(p, lab)], key) for p in pool if (p, lab) in by]
                vals.append(1.0 - _f(h, key) / min(ref) if h is not None and ref else math.nan)
            mean = float(np.nanmean(vals)) if not all(math.isnan(v) for v in vals) else math.nan
            paper = f"{PAPER_MARGINS[metric]:.1%}" if who == "best baseline" else ""
            lines.append(f"| {who} | {metric} | " + " | ".join(
                "-" if math.isnan(v) else f"{v:.1%}" for v in vals)
                + f" | {'-' if math.isnan(mean) else f'{mean:.1%}'} | {paper} |")
    return [*lines, ""]


def _fmt(v: float, digits: int) -> str:
    return "-" if math.isnan(v) else f"{v:.{digits}f}"


def table1_markdown(rows: Sequence[Mapping[str, Any]], labels: Sequence[str],
                    planners: Sequence[str], *, paper_conditions: bool = False) -> str:
    """Table I as Markdown: our rows and the paper's reference rows, per metric block."""
    by = {(r["planner"], r["label"]): r for r in rows if r.get("status") == "ok"}
    blocks = [
        ("Total path length [m]", "total_path_length_m", 1, 1.0, "path_m"),
        ("Task time [s]", "task_time_s", 0, 1.0, "time_s"),
        ("Sensor coverage [%]", "sensor_coverage", 2, 100.0, "sensor_pct"),
        ("Filling coverage [%] (ours: planner level, within a)", "filling_coverage", 2, 100.0,
         "filling_pct"),
        ("Conflicts [crossings] (paper: avoidance time [s] in experiments)", "conflicts", 0, 1.0,
         "avoidance_s"),
        ("Planning time [s] (extraction included)", "planning_time_s", 2, 1.0, None),
        ("Path / lower bound", "path_to_lower_bound", 2, 1.0, None),
        ("Task time / lower bound", "time_to_lower_bound", 2, 1.0, None),
        ("Connection length [m]", "connection_length_m", 2, 1.0, None),
    ]
    n_robots = next((int(r["n_robots"]) for r in rows if r.get("status") == "ok"), 3)
    conditions = (PAPER_CONDITIONS_NOTE if paper_conditions else
                  "This project's conditions: one lane family over the site, lanes at most "
                  "1.9 r apart, optimal sweep corners, merged cell runs, polish.")
    lines = [f"# Table I: double coverage on four crack maps, N = {n_robots}", "",
             SETUP_NOTE, "", conditions, "",
             "Maps: " + ", ".join(f"{lab} = `{TABLE1_MAPS[lab]}`" for lab in labels) + ".", "",
             machine_line(), ""]
    for title, key, digits, scale, paper_key in blocks:
        lines += [f"## {title}", "", "| planner | " + " | ".join(labels) + " |",
                  "|---|" + "---:|" * len(labels)]
        for pl in planners:
            name = PLANNER_NAMES.get(pl, pl)
            vals = [_f(by[(pl, lab)], key) * scale if (pl, lab) in by else math.nan
                    for lab in labels]
            lines.append(f"| {name} (ours) | " + " | ".join(_fmt(v, digits) for v in vals) + " |")
            if paper_key is not None and pl in PAPER_TABLE1:
                ref = PAPER_TABLE1[pl][paper_key]
                pv = [ref[TABLE1_LABELS.index(lab)] for lab in labels]
                lines.append(f"| {name} (paper) | " + " | ".join(f"{v:g}" for v in pv) + " |")
        lines.append("")
    lb = [(lab, by.get((planners[0], lab))) for lab in labels]
    lines += ["## Lower bounds", "", "| | " + " | ".join(labels) + " |",
              "|---|" + "---:|" * len(labels),
              "| path [m] | " + " | ".join(_fmt(_f(r, "lower_bound_path_m"), 1) if r else "-"
                                          for _, r in lb) + " |",
              "| task time [s] | " + " | ".join(_fmt(_f(r, "lower_bound_time_s"), 0) if r else "-"
                                               for _, r in lb) + " |",
              "| crack length [m] | " + " | ".join(_fmt(_f(r, "crack_length_m"), 2) if r else "-"
                                                  for _, r in lb) + " |", ""]
    paper_four = [p for p in ("g-mscc", "s-mscc", "mgreedy") if p in planners]
    lines += margins_markdown(rows, labels, planners, against=paper_four, extra=["lawnmower"])
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["## Failed runs", ""] + [f"- `{r['key']}`: {r['error']}" for r in failed] + [""]
    return "\n".join(lines)


def run_table1(out: Path, *, labels: Sequence[str] = TABLE1_LABELS,
               planners: Sequence[str] | None = None, n_robots: int = 3, seed: int = 0,
               opts: SweepOptions = SweepOptions(),
               paper_conditions: bool = False) -> dict[str, Path]:
    """``doublecover bench table1``: table1.csv, table1.md, fig8.png and plans/."""
    from doublecover.bench.runner import paper_planners
    from doublecover.plotting.bench import save_plan_grid
    from doublecover.trajectory import Plan

    planners = list(planners or paper_planners())
    files = {"csv": out / "table1.csv", "md": out / "table1.md", "png": out / "fig8.png"}
    specs = table1_specs(labels, planners, n_robots=n_robots, seed=seed,
                         plan_dir=str(out / "plans"), paper_conditions=paper_conditions)
    report = _run(specs, files["csv"], opts, "table1")
    files["md"].write_text(table1_markdown(report.rows, labels, planners,
                                           paper_conditions=paper_conditions), encoding="utf-8")
    plans: dict[tuple[str, str], Plan] = {}
    for s in specs:
        p = s.plan_path()
        row = next((r for r in report.rows if r["key"] == s.key), None)
        if p is not None and p.exists() and row is not None and row["status"] == "ok":
            plan = Plan.from_file(p)
            plans[(s.planner, s.label)] = plan.with_metrics(
                {"total_path_length_m": float(row["total_path_length_m"]),
                 "task_time_s": float(row["task_time_s"])})
    save_plan_grid(plans, planners, labels, files["png"])
    return files


PAPER_CONDITIONS_NOTE = (
    "The paper's conditions (`--paper-conditions`): lanes per cell, r sqrt(2) apart (the "
    "SCC reference code's spacing), the baselines' tours realised as Hierholzer yields "
    "them (each cell swept in its traversal direction from a fixed corner, no choice of "
    "variants), no merged cell runs, no polish; HCMR's regulated tours keep the optimal "
    "realisation, which is what Morse boundedness is for.")


# ================================================================= Fig. 9

def density_specs(planners: Sequence[str], *, robots: Sequence[int] = (3, 1),
                  distributions: Sequence[str] = ("uniform", "gaussian"),
                  densities: Sequence[int] | None = None, seed: int = 0,
                  max_per_category: int | None = None) -> list[RunSpec]:
    """Every shared map of the chosen categories x planners x team sizes."""
    from doublecover.bench.data import all_maps, crackmaps_dir, map_label

    root = crackmaps_dir()
    per_cat: dict[tuple[str, int], list[Path]] = defaultdict(list)
    for p in all_maps():
        dist, dens = map_label(p)
        if dist in distributions and (densities is None or dens in densities):
            per_cat[(dist, dens)].append(p)
    specs = []
    for cat in sorted(per_cat):
        maps = per_cat[cat][:max_per_category] if max_per_category else per_cat[cat]
        for p in maps:
            rel = p.relative_to(root).as_posix()
            label = rel.replace("/", "-").rsplit(".", 1)[0]
            for n in robots:
                for pl in planners:
                    specs.append(RunSpec(f"shared:{rel}", label, pl, n, seed))
    return specs


def density_summary(rows: Sequence[Mapping[str, Any]], *, team: int = 3) -> list[dict[str, Any]]:
    """Mean and standard deviation per (distribution, density, planner, N).

    ``time_norm`` is the task time, divided by ``team`` for single-robot runs
    (paper Fig. 9: "the single-robot curve is normalized by the number of
    robots N").  Standard deviations are population ones (ddof = 0).
    """
    groups: dict[tuple[str, int, str, int], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("status") == "ok":
            groups[(str(r["distribution"]), int(r["density"]), str(r["planner"]),
                    int(r["n_robots"]))].append(r)
    out = []
    for (dist, dens, pl, n), rs in sorted(groups.items()):
        path = [_f(r, "total_path_length_m") for r in rs]
        tt = [_f(r, "task_time_s") for r in rs]
        norm = [t / team if n == 1 else t for t in tt]
        out.append({"distribution": dist, "density": dens, "planner": pl, "n_robots": n,
                    "n_maps": len(rs),
                    "path_mean": statistics.fmean(path), "path_std": statistics.pstdev(path),
                    "time_mean": statistics.fmean(tt), "time_std": statistics.pstdev(tt),
                    "time_norm_mean": statistics.fmean(norm),
                    "time_norm_std": statistics.pstdev(norm),
                    "sensor_min": min(_f(r, "sensor_coverage") for r in rs),
                    "filling_min": min(_f(r, "filling_coverage") for r in rs)})
    return out


def reductions(summary: Sequence[Mapping[str, Any]], planner: str, *, n_robots: int = 3
               ) -> dict[str, dict[str, Any]]:
    """Mean reduction of ``planner`` against the best other planner, per distribution.

    For each density the best other planner is the one with the lowest mean
    (separately for path length and task time); the reduction is
    ``1 - planner_mean / best_mean`` and is averaged over the densities.
    """
    out: dict[str, dict[str, Any]] = {}
    dists = sorted({str(r["distribution"]) for r in summary})
    for dist in dists:
        res: dict[str, Any] = {}
        for metric in ("path", "time"):
            per: list[tuple[int, float, str]] = []
            for dens in sorted({int(r["density"]) for r in summary if r["distribution"] == dist}):
                cell = {str(r["planner"]): float(r[f"{metric}_mean"]) for r in summary
                        if r["distribution"] == dist and int(r["density"]) == dens
                        and int(r["n_robots"]) == n_robots}
                if planner not in cell or len(cell) < 2:
                    continue
                best_name, best = min(((p, v) for p, v in cell.items() if p != planner),
                                      key=lambda t: t[1])
                per.append((dens, 1.0 - cell[planner] / best, best_name))
            res[metric] = {"mean": statistics.fmean(v for _, v, _ in per) if per else math.nan,
                           "min": min((v for _, v, _ in per), default=math.nan),
                           "per_density": per}
        out[dist] = res
    return out


def density_markdown(summary: Sequence[Mapping[str, Any]], planners: Sequence[str],
                     n_runs: int, failed: Sequence[Mapping[str, Any]]) -> str:
    teams = sorted({int(r["n_robots"]) for r in summary}, reverse=True)
    lines = ["# Fig. 9: path length and task time against crack density", "", SETUP_NOTE, "",
             f"{n_runs} runs; every shared map of each category; N = "
             + " and N = ".join(str(n) for n in teams)
             + " (single-robot task times divided by 3 in `time_norm`).", "", machine_line(), "",
             "| dist | density | planner | N | maps | path mean | path std | time mean | "
             "time std | time_norm mean | min sensor | min filling |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in summary:
        lines.append(f"| {r['distribution']} | {r['density']} | "
                     f"{PLANNER_NAMES.get(r['planner'], r['planner'])} | {r['n_robots']} | "
                     f"{r['n_maps']} | {r['path_mean']:.1f} | {r['path_std']:.1f} | "
                     f"{r['time_mean']:.0f} | {r['time_std']:.0f} | {r['time_norm_mean']:.0f} | "
                     f"{r['sensor_min']:.4f} | {r['filling_min']:.4f} |")
    lines += ["", "## Reductions against the best other planner (N = 3, mean over densities)", "",
              "Paper: HCMR improves path length by at least 10.0 % and task time by 16.9 %.", "",
              "| planner | distribution | path reduction | (worst density) | time reduction | "
              "(worst density) |", "|---|---|---:|---:|---:|---:|"]
    for pl in planners:
        for dist, res in reductions(summary, pl).items():
            p, t = res["path"], res["time"]
            lines.append(f"| {PLANNER_NAMES.get(pl, pl)} | {dist} | "
                         f"{100 * p['mean']:+.1f} % | {100 * p['min']:+.1f} % | "
                         f"{100 * t['mean']:+.1f} % | {100 * t['min']:+.1f} % |")
    if failed:
        lines += ["", "## Failed runs", ""] + [f"- `{r['key']}`: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


def _write_dicts(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    import csv

    with path.open("w", newline="", encoding="utf-8") as fh:
        if not rows:
            return
        w = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "per_density"])
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in w.fieldnames})


def run_density(out: Path, *, planners: Sequence[str] | None = None,
                robots: Sequence[int] = (3, 1),
                distributions: Sequence[str] = ("uniform", "gaussian"),
                densities: Sequence[int] | None = None, max_per_category: int | None = None,
                seed: int = 0, opts: SweepOptions = SweepOptions()) -> dict[str, Path]:
    """``doublecover bench density``: density.csv, density-summary.csv, density.md, density.png."""
    from doublecover.bench.runner import paper_planners
    from doublecover.plotting.bench import save_density_figure

    planners = list(planners or paper_planners())
    files = {"csv": out / "density.csv", "summary": out / "density-summary.csv",
             "md": out / "density.md", "png": out / "density.png"}
    specs = density_specs(planners, robots=robots, distributions=distributions,
                          densities=densities, seed=seed, max_per_category=max_per_category)
    report = _run(specs, files["csv"], opts, "density")
    team = max(robots)
    summary = density_summary(report.rows, team=team)
    _write_dicts(files["summary"], summary)
    files["md"].write_text(density_markdown(summary, planners, len(report.rows),
                                            [r for r in report.rows if r["status"] != "ok"]),
                           encoding="utf-8")
    save_density_figure(summary, files["png"], distributions=distributions, team=team)
    return files


# ================================================================= scaling

def scaling_specs(planners: Sequence[str], *, factors: Sequence[int] = (1, 2, 3, 4, 5),
                  distribution: str = "uniform", density: int = 100, n_robots: int = 3,
                  seed: int = 0) -> list[RunSpec]:
    """One run per planner on k x k mosaics of generated paper-sized maps."""
    tag = distribution[0]
    return [RunSpec(f"gen:{distribution}:{density}:{seed}:{k}", f"gen-{tag}{density}-x{k * k}",
                    pl, n_robots, seed, measure_memory=True)
            for k in factors for pl in planners]


def fit_exponents(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Least-squares slope of log(time) and log(memory) against log(area), per planner."""
    out: dict[str, dict[str, float]] = {}
    for pl in sorted({str(r["planner"]) for r in rows}):
        rs = [r for r in rows if r["planner"] == pl and r["status"] == "ok"]
        res: dict[str, float] = {"points": float(len(rs))}
        for name, key in (("time_exponent", "planning_time_s"), ("memory_exponent", "peak_mem_mb"),
                          ("routing_exponent", "time_routing_s")):
            pts = [(_f(r, "area_factor"), _f(r, key)) for r in rs]
            pts = [(a, v) for a, v in pts if a > 0 and v > 0 and math.isfinite(v)]
            if len({a for a, _ in pts}) >= 2:
                x = np.log([a for a, _ in pts])
                y = np.log([v for _, v in pts])
                res[name] = float(np.polyfit(x, y, 1)[0])
            else:
                res[name] = math.nan
        out[pl] = res
    return out


def scaling_markdown(rows: Sequence[Mapping[str, Any]], fits: Mapping[str, Mapping[str, float]]
                     ) -> str:
    lines = ["# Planning time and memory against map size", "",
             "Maps: k x k mosaics of generated uniform density-100 tiles, each the paper's "
             "4.7 m x 4.5 m with the paper's robot, N = 3; area factor k^2. Planning time is "
             "the whole pipeline from the crack polylines in memory (crack graph, "
             "decomposition, G_aug/G_sim, routing). Memory is the tracemalloc peak of a second, "
             "identical run (Python and numpy allocations; GEOS's own heap is not traced).", "",
             machine_line(), "",
             "| planner | area factor | crack length [m] | crack edges | cells | planning time [s]"
             " | routing [s] | peak memory [MiB] | path [m] | task time [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: (r["planner"], float(r["area_factor"]))):
        if r["status"] != "ok":
            lines.append(f"| {r['planner']} | {r['area_factor']} | failed: {r['error']} |")
            continue
        lines.append(f"| {PLANNER_NAMES.get(r['planner'], r['planner'])} | {r['area_factor']} | "
                     f"{_f(r, 'crack_length_m'):.1f} | {r['n_crack_edges']} | {r['n_cells']} | "
                     f"{_f(r, 'planning_time_s'):.2f} | {_f(r, 'time_routing_s'):.2f} | "
                     f"{_f(r, 'peak_mem_mb'):.1f} | {_f(r, 'total_path_length_m'):.1f} | "
                     f"{_f(r, 'task_time_s'):.0f} |")
    lines += ["", "## Fitted growth exponents (time ~ area^b)", "",
              "| planner | planning time b | routing time b | memory b |", "|---|---:|---:|---:|"]
    for pl, f in fits.items():
        lines.append(f"| {PLANNER_NAMES.get(pl, pl)} | {f['time_exponent']:.2f} | "
                     f"{f['routing_exponent']:.2f} | {f['memory_exponent']:.2f} |")
    return "\n".join(lines) + "\n"


def run_scaling(out: Path, *, planners: Sequence[str] | None = None,
                factors: Sequence[int] = (1, 2, 3, 4, 5), n_robots: int = 3, seed: int = 0,
                opts: SweepOptions = SweepOptions()) -> dict[str, Path]:
    """``doublecover bench scaling``: scaling.csv, scaling-fit.csv, scaling.md, scaling.png."""
    from doublecover.bench.runner import paper_planners
    from doublecover.plotting.bench import save_scaling_figure

    planners = list(planners or paper_planners())
    files = {"csv": out / "scaling.csv", "fit": out / "scaling-fit.csv",
             "md": out / "scaling.md", "png": out / "scaling.png"}
    specs = scaling_specs(planners, factors=factors, n_robots=n_robots, seed=seed)
    report = _run(specs, files["csv"], opts, "scaling")
    fits = fit_exponents(report.rows)
    _write_dicts(files["fit"], [{"planner": p, **f} for p, f in fits.items()])
    files["md"].write_text(scaling_markdown(report.rows, fits), encoding="utf-8")
    save_scaling_figure(report.rows, fits, files["png"])
    return files
