"""Pictures of plans, like the paper's Fig. 8.

Workspace outline, cracks in thick black, each robot's trajectory in its own
colour (exploration solid, transit dashed), service segments in red, start
(star) and end (triangle) markers, depots as open squares.

Paths are drawn as one :class:`~matplotlib.collections.LineCollection` per
robot and kind of segment, not one line per segment: a plan of a site a
hundred times the paper's has about 17,000 segments, which took 12 s to draw
one by one.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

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
    cracks = plan.scenario.cracks.polylines
    if cracks:
        artists += ax.plot([], [], color="black", lw=2.6, label="crack")
        artists.append(_lines(ax, cracks, color="black", lw=2.6, capstyle="round", zorder=2))
    for i, path in enumerate(plan.robots):
        colour = robot_color(i)
        artists += ax.plot([], [], "-", color=colour, lw=1.1, label=f"robot {i + 1}")
        segs = path.segments
        artists.append(_lines(ax, [s.xy for s in segs if s.mode is Mode.EXPLORE],
                              color=colour, lw=1.1, zorder=3))
        artists.append(_lines(ax, [s.xy for s in segs
                                   if s.mode is not Mode.EXPLORE and s.mode is not Mode.SERVICE],
                              color=colour, lw=0.9, linestyle="--", zorder=3))
        artists.append(_lines(ax, [s.xy for s in segs if s.mode is Mode.SERVICE],
                              color="red", lw=1.6, zorder=4))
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


def _lines(ax: Any, polylines: Any, **style: Any) -> Any:
    """One LineCollection of ``polylines`` ((K, 2) arrays) on ``ax``, with the ends and
    joins ``ax.plot`` gives a line (matplotlib's defaults: round joins, projecting ends
    when solid, butt ends when dashed) unless ``capstyle`` is given."""
    import matplotlib as mpl
    from matplotlib.collections import LineCollection

    dashed = style.get("linestyle", "-") != "-"
    style.setdefault("capstyle", mpl.rcParams["lines.dash_capstyle" if dashed
                                              else "lines.solid_capstyle"])
    lines = LineCollection([np.asarray(xy, dtype=float) for xy in polylines],
                           joinstyle="round", **style)
    return ax.add_collection(lines, autolim=False)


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

