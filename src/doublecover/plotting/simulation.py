"""Pictures of a closed-loop simulation: a Fig. 7-style figure and a team animation.

Functions take ``ax=None`` (the current axes), import matplotlib inside and
return artists; nothing here selects a backend or calls ``plt.show()``.  Robot
colours come from :mod:`~doublecover.plotting.palette`, as in the plan pictures.
Results are read through :mod:`doublecover.control.result`, never the
simulator, so control and plotting do not import each other in a cycle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from doublecover.control.result import FILL_TOLERANCE, PHASES, SimulationResult
from doublecover.plotting.palette import robot_color


def _axes(ax: Any) -> Any:
    if ax is None:
        import matplotlib.pyplot as plt

        ax = plt.gca()
    return ax


def plot_trajectories(result: SimulationResult, ax: Any = None) -> list[Any]:
    """Cracks, body paths (dashed), filled crack (red), start and end markers.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib Axes, optional
        Default: the current axes.

    Returns
    -------
    list of matplotlib artists
    """
    ax = _axes(ax)
    arts: list[Any] = []
    ws = result.plan.scenario.workspace
    x, y = ws.exterior.xy
    arts += ax.plot(x, y, color="0.4", lw=0.8)
    for k, pl in enumerate(result.plan.scenario.cracks.polylines):
        arts += ax.plot(pl[:, 0], pl[:, 1], color="0.15", lw=2.2, solid_capstyle="round",
                        label="crack" if k == 0 else None, zorder=1)
    filled = result.filling_error <= FILL_TOLERANCE
    s = result.crack_samples
    if len(s):
        arts.append(ax.scatter(s[filled, 0], s[filled, 1], s=1.5, color="red", zorder=3,
                               label="filled (within 1 cm)", linewidths=0))
        if np.any(~filled):
            arts.append(ax.scatter(s[~filled, 0], s[~filled, 1], s=4, color="gold", zorder=3,
                                   label="not filled", linewidths=0))
    for i, tr in enumerate(result.robots):
        c = robot_color(i)
        p = tr.pose
        arts += ax.plot(p[:, 0], p[:, 1], ls="--", lw=0.9, color=c, label=f"robot {i} body",
                        zorder=2)
        for j, run in enumerate(tr.nozzle_runs()):
            arts += ax.plot(run[:, 0], run[:, 1], lw=0.7, color=c, alpha=0.9, zorder=4,
                            label=f"robot {i} nozzle (on)" if j == 0 else None)
        arts += ax.plot(p[0, 0], p[0, 1], marker="*", ms=11, color=c, mec="k", mew=0.5, zorder=5)
        arts += ax.plot(p[-1, 0], p[-1, 1], marker="^", ms=8, color=c, mec="k", mew=0.5, zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{result.plan.planner}: filling coverage {100 * result.filling_coverage:.1f} %"
                 f" (star start, triangle end)")
    ax.legend(loc="best", fontsize=7, framealpha=0.85, markerscale=3)
    return arts


def plot_error_histogram(result: SimulationResult, ax: Any = None) -> list[Any]:
    """Histogram of the nozzle tracking error (nozzle open), with the 1 cm line [cm]."""
    ax = _axes(ax)
    err = result.tracking_errors() * 100.0
    arts: list[Any] = []
    if len(err):
        top = max(1.2, float(np.percentile(err, 99.5)) * 1.1)
        _, _, patches = ax.hist(np.clip(err, 0, top), bins=60, range=(0, top), color="tab:red",
                                alpha=0.8, weights=np.full(len(err), 100.0 / len(err)))
        arts += list(patches)
    arts.append(ax.axvline(FILL_TOLERANCE * 100, color="k", ls="--", lw=1))
    m = result.metrics()
    ax.set_xlabel("nozzle tracking error [cm]")
    ax.set_ylabel("share of nozzle-on time [%]")
    ax.set_title(f"mean {100 * m['tracking_error_mean_m']:.2f} cm, "
                 f"p95 {100 * m['tracking_error_p95_m']:.2f} cm, "
                 f"max {100 * m['tracking_error_max_m']:.2f} cm", fontsize=9)
    return arts


def save_simulation_figure(result: SimulationResult, path: Path, *, dpi: int = 150) -> Path:
    """The Fig. 7-style picture: trajectories and filled crack, error histogram."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 6.2))
    gs = fig.add_gridspec(1, 2, width_ratios=[1.9, 1.0])
    ax0 = fig.add_subplot(gs[0])
    ax1 = fig.add_subplot(gs[1])
    plot_trajectories(result, ax0)
    plot_error_histogram(result, ax1)
    m = result.metrics()
    ax1.text(0.98, 0.97,
             f"task time {m['task_time_s']:.1f} s\navoidance {m['avoidance_time_s']:.1f} s\n"
             f"MPC solve mean {1e3 * m['mpc_solve_time_mean_s']:.2f} ms\n"
             f"failed solves {m['failed_solves']}",
             transform=ax1.transAxes, ha="right", va="top", fontsize=8,
             bbox={"fc": "white", "ec": "0.7"})
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def animate_simulation(result: SimulationResult, path: Path, *, fps: int = 15,
                       max_frames: int = 160, dpi: int = 72) -> Path:
    """Animate the whole team (GIF through Pillow, or MP4 by suffix through ffmpeg).

    Bodies are drawn as footprint circles with a heading tick, the nozzle as a
    dot (red while open), the filled crack grows as the nozzle passes.
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    k_max = max((len(tr.u) for tr in result.robots), default=0)
    frames = np.unique(np.linspace(0, k_max, min(max_frames, k_max + 1)).astype(int))
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    ws = result.plan.scenario.workspace
    x, y = ws.exterior.xy
    ax.plot(x, y, color="0.4", lw=0.8)
    for pl in result.plan.scenario.cracks.polylines:
        ax.plot(pl[:, 0], pl[:, 1], color="0.2", lw=2.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    radius = result.safety_distance / 2
    bodies, ticks, trails, nozzles, fills = [], [], [], [], []
    for i, _ in enumerate(result.robots):
        c = robot_color(i)
        circ = Circle((0, 0), radius, fc=c, ec="k", alpha=0.25)
        ax.add_patch(circ)
        bodies.append(circ)
        ticks.append(ax.plot([], [], color="k", lw=1)[0])
        trails.append(ax.plot([], [], ls="--", lw=0.8, color=c)[0])
        fills.append(ax.plot([], [], color="red", lw=1.6)[0])
        nozzles.append(ax.plot([], [], "o", ms=3, color=c)[0])
    title = ax.set_title("")

    def draw(k: int) -> list[Any]:
        labels = []
        for i, tr in enumerate(result.robots):
            kk = min(k, len(tr.u))
            p = tr.pose[kk]
            bodies[i].center = (p[0], p[1])
            ticks[i].set_data([p[0], p[0] + radius * np.cos(p[2])],
                              [p[1], p[1] + radius * np.sin(p[2])])
            trail = tr.pose[:kk + 1:5]
            trails[i].set_data(trail[:, 0], trail[:, 1])
            on = tr.nozzle_on[:kk]
            nz = tr.nozzle[:kk + 1].copy()
            if len(on):
                mask = np.concatenate([on, [False]]) | np.concatenate([[False], on])
                nz[~mask] = np.nan
                fills[i].set_data(nz[:, 0], nz[:, 1])
            q = tr.nozzle[kk]
            nozzles[i].set_data([q[0]], [q[1]])
            is_on = kk < len(tr.nozzle_on) and tr.nozzle_on[kk]
            nozzles[i].set_color("red" if is_on else robot_color(i))
            ph = PHASES[tr.phase[kk]] if kk < len(tr.phase) else "done"
            labels.append(f"R{i}:{ph}")
        title.set_text(f"t = {k * result.dt:6.1f} s   " + "  ".join(labels))
        return [*bodies, *ticks, *trails, *fills, *nozzles, title]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    path = Path(path)
    writer: Any = (FFMpegWriter(fps=fps) if path.suffix.lower() == ".mp4"
                   else PillowWriter(fps=fps))
    anim.save(str(path), writer=writer, dpi=dpi)
    plt.close(fig)
    return path
