"""Pictures of plans, like the paper's Fig. 8.

Workspace outline, cracks in thick black, each robot's trajectory in its own
colour (exploration solid, transit dashed), service segments in red, start
(star) and end (triangle) markers, depots as open squares.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

from doublecover.plotting.palette import robot_color
from doublecover.trajectory import Mode, Plan


def plot_plan(plan: Plan, ax: Any = None, *, title: str | None = None,
              legend: bool = True) -> list[Any]:
    """Draw ``plan`` on ``ax`` (the current axes if None); return the artists.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import doublecover as dc
    >>> artists = plot_plan(dc.plan(dc.demo_scenario(), planner="g-mscc"))
    >>> len(artists) > 0
    True
    """
    import matplotlib.pyplot as plt

    if ax is None:
        ax = plt.gca()
    artists: list[Any] = []
    ws = plan.scenario.workspace
    x, y = ws.exterior.xy
    artists += ax.plot(x, y, color="0.3", lw=1.0)
    artists += _plot_obstacles(plan, ax)
    for i, pl in enumerate(plan.scenario.cracks.polylines):
        artists += ax.plot(pl[:, 0], pl[:, 1], color="black", lw=2.6, solid_capstyle="round",
                           label="crack" if i == 0 else None, zorder=2)
    for i, path in enumerate(plan.robots):
        colour = robot_color(i)
        artists += ax.plot([], [], "-", color=colour, lw=1.1, label=f"robot {i + 1}")
        for seg in path.segments:
            if seg.mode is Mode.SERVICE:
                continue
            style = "-" if seg.mode is Mode.EXPLORE else "--"
            artists += ax.plot(seg.xy[:, 0], seg.xy[:, 1], style, color=colour,
                               lw=1.1 if seg.mode is Mode.EXPLORE else 0.9, zorder=3)
        for seg in path.segments:
            if seg.mode is Mode.SERVICE:
                artists += ax.plot(seg.xy[:, 0], seg.xy[:, 1], color="red", lw=1.6, zorder=4)
        if path.segments:
            xy = path.xy()
            artists += ax.plot(*xy[0], marker="*", ms=15, color=colour, mec="black", zorder=6)
            artists += ax.plot(*xy[-1], marker="^", ms=10, color=colour, mec="black", zorder=6)
    depots = plan.scenario.depot_poses()
    if depots is not None:
        artists += ax.plot(depots[:, 0], depots[:, 1], "s", ms=9, mfc="none", mec="black",
                           mew=1.6, zorder=7, label="depot")
    artists += ax.plot([], [], color="red", lw=1.6, label="service path")
    artists += ax.plot([], [], "--", color="0.4", lw=0.9, label="transit")
    ax.set_aspect("equal")
    minx, miny, maxx, maxy = ws.bounds
    pad = 0.02 * max(maxx - minx, maxy - miny)
    ax.set_xlim(minx - pad, maxx + pad)
    ax.set_ylim(miny - pad, maxy + pad)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    m = plan.metrics
    if title is None and m:
        title = (f"{plan.planner}, N = {len(plan.robots)}: "
                 f"L = {m['total_path_length_m']:.1f} m, T = {m['task_time_s']:.0f} s")
    if title:
        ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    return artists


def _plot_obstacles(plan: Plan, ax: Any) -> list[Any]:
    """Holes and obstacles filled grey, their clearance outlines dotted."""
    import shapely

    sc = plan.scenario
    artists: list[Any] = []
    holes = [sc.workspace.difference(sc.sensing_region)] if sc.obstacles else []
    for k, ob in enumerate(g for h in holes for g in shapely.get_parts(h)
                           if g.geom_type == "Polygon"):
        x, y = ob.exterior.xy
        artists += ax.fill(x, y, color="0.55", alpha=0.8, lw=0, zorder=1,
                           label="obstacle" if k == 0 else None)
    if sc.obstacles:
        for k, ring in enumerate(r for g in shapely.get_parts(sc.inflated_obstacles)
                                 for r in (g.exterior, *g.interiors)):
            x, y = ring.xy
            artists += ax.plot(x, y, ":", color="0.35", lw=0.8, zorder=1,
                               label="clearance" if k == 0 else None)
    return artists


def save_plan_figure(plan: Plan, path: str | Path, *, dpi: int = 130) -> Path:
    """Render :func:`plot_plan` to a PNG file (no pyplot state, any backend)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 6.7))
    ax = fig.subplots()
    plot_plan(plan, ax)
    with warnings.catch_warnings():
        # With many robots the legend is taller than the figure and
        # tight_layout gives up (keeping the default layout) with a warning
        # that would reach the CLI's user; the picture is still complete.
        warnings.filterwarnings("ignore", message="Tight layout not applied",
                                category=UserWarning)
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return Path(path)

