"""Benchmark figures: the Fig. 8 plan grid, the Fig. 9 density curves, scaling.

Functions take already computed rows or plans, draw with matplotlib
(imported inside) and save PNG files; nothing here plans or measures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from doublecover.trajectory import Plan

PLANNER_COLOURS = {"hcmr": "tab:red", "g-mscc": "tab:blue", "s-mscc": "tab:green",
                   "mgreedy": "tab:orange", "scc": "tab:gray", "lawnmower": "tab:purple"}


def _names() -> dict[str, str]:
    from doublecover.bench.paper import PLANNER_NAMES

    return PLANNER_NAMES


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_plan_grid(plans: Mapping[tuple[str, str], Plan], planners: Sequence[str],
                   labels: Sequence[str], path: str | Path, *, dpi: int = 110) -> Path:
    """Fig. 8-style picture: one panel per planner (columns) and map (rows).

    Parameters
    ----------
    plans : mapping of (planner, map label) to Plan
        Plans with metrics; missing pairs leave an empty panel.
    planners, labels : sequences of str
        Column and row order.
    path : str or Path
        PNG file.
    """
    from doublecover.plotting.plan import plot_plan

    plt = _pyplot()
    names = _names()
    fig, axes = plt.subplots(len(labels), len(planners), squeeze=False,
                             figsize=(3.6 * len(planners), 3.5 * len(labels)))
    for i, lab in enumerate(labels):
        for j, pl in enumerate(planners):
            ax = axes[i][j]
            plan = plans.get((pl, lab))
            if plan is None:
                ax.set_axis_off()
                continue
            m = plan.metrics
            title = f"{names.get(pl, pl)} on {lab}"
            if m:
                title += f"\nL = {m['total_path_length_m']:.1f} m, T = {m['task_time_s']:.0f} s"
            plot_plan(plan, ax, title=title, legend=False)
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def save_density_figure(summary: Sequence[Mapping[str, Any]], path: str | Path, *,
                        distributions: Sequence[str] = ("uniform", "gaussian"),
                        team: int = 3, dpi: int = 130) -> Path:
    """Fig. 9: rows = distributions, columns = total path length and task time.

    ``summary`` rows carry ``distribution``, ``density``, ``planner``,
    ``n_robots`` and ``path_mean``/``path_std``, ``time_norm_mean``/
    ``time_norm_std`` (task time, divided by ``team`` for N = 1).  N = ``team``
    is drawn solid, N = 1 dashed; bands are one standard deviation.
    """
    plt = _pyplot()
    names = _names()
    fig, axes = plt.subplots(len(distributions), 2, squeeze=False,
                             figsize=(11, 4.0 * len(distributions)))
    planners = sorted({str(r["planner"]) for r in summary},
                      key=lambda p: list(PLANNER_COLOURS).index(p) if p in PLANNER_COLOURS else 99)
    for i, dist in enumerate(distributions):
        for j, (metric, ylabel) in enumerate((("path", "total path length [m]"),
                                              ("time_norm", "task time [s]"))):
            ax = axes[i][j]
            for pl in planners:
                for n in sorted({int(r["n_robots"]) for r in summary}, reverse=True):
                    pts = sorted((float(r["density"]), float(r[f"{metric}_mean"]),
                                  float(r[f"{metric}_std"])) for r in summary
                                 if r["distribution"] == dist and r["planner"] == pl
                                 and int(r["n_robots"]) == n)
                    if not pts:
                        continue
                    x = [p[0] for p in pts]
                    mu = [p[1] for p in pts]
                    sd = [p[2] for p in pts]
                    colour = PLANNER_COLOURS.get(pl, "black")
                    lab = f"{names.get(pl, pl)}, N = {n}" + (
                        f" (time / {team})" if n == 1 and metric == "time_norm" else "")
                    ax.plot(x, mu, "-" if n == team else "--", color=colour, marker="o", ms=3,
                            label=lab)
                    ax.fill_between(x, [m - s for m, s in zip(mu, sd, strict=True)],
                                    [m + s for m, s in zip(mu, sd, strict=True)],
                                    color=colour, alpha=0.15 if n == team else 0.07, lw=0)
            ax.set_xlabel("crack density label [%]")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{dist}: {ylabel.split(' [')[0]}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def save_scaling_figure(rows: Sequence[Mapping[str, Any]], fits: Mapping[str, Mapping[str, float]],
                        path: str | Path, *, dpi: int = 130) -> Path:
    """Planning time and peak memory against map area, log-log, per planner."""
    plt = _pyplot()
    names = _names()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for pl in sorted({str(r["planner"]) for r in rows}):
        pts = sorted((float(r["area_factor"]), float(r["planning_time_s"]),
                      float(r["peak_mem_mb"]) if r.get("peak_mem_mb") not in ("", None) else None)
                     for r in rows if r["planner"] == pl and r["status"] == "ok")
        if not pts:
            continue
        colour = PLANNER_COLOURS.get(pl, "black")
        f = fits.get(pl, {})
        x = [p[0] for p in pts]
        slope = f.get("time_exponent", float("nan"))
        axes[0].loglog(x, [p[1] for p in pts], "o-", color=colour,
                       label=f"{names.get(pl, pl)} (slope {slope:.2f})")
        mem = [(p[0], p[2]) for p in pts if p[2] is not None]
        if mem:
            axes[1].loglog([m[0] for m in mem], [m[1] for m in mem], "o-", color=colour,
                           label=f"{names.get(pl, pl)} "
                                 f"(slope {f.get('memory_exponent', float('nan')):.2f})")
    axes[0].set_ylabel("planning time [s]")
    axes[1].set_ylabel("peak traced memory [MiB]")
    for ax in axes:
        ax.set_xlabel("workspace area / paper's 4.7 x 4.5 m")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)
