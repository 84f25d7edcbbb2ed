"""Simulation pictures: no side effects, one palette, no import cycle with the simulator."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest
from matplotlib.colors import to_rgba

from control_fixtures import example_plan
from doublecover.control.result import SimulationResult
from doublecover.control.simulate import simulate_plan
from doublecover.plotting.palette import ROBOT_COLORS, robot_color
from doublecover.plotting.plan import plot_plan
from doublecover.plotting.simulation import (
    plot_error_histogram,
    plot_trajectories,
    save_simulation_figure,
)
from doublecover.trajectory import Mode

SRC = Path(__file__).resolve().parents[1] / "src" / "doublecover"


@pytest.fixture(scope="module")
def crossing() -> SimulationResult:
    return simulate_plan(example_plan("crossing"))


def test_plotting_takes_the_current_axes_and_returns_artists(crossing: SimulationResult) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    try:
        arts = plot_trajectories(crossing)
        assert arts and all(a.axes is ax for a in arts)
        assert plot_error_histogram(crossing, ax)
    finally:
        plt.close(fig)


def test_a_robot_has_the_same_colour_in_plan_and_simulation(crossing: SimulationResult) -> None:
    import matplotlib.pyplot as plt

    fig, (a0, a1) = plt.subplots(1, 2)
    try:
        plot_plan(crossing.plan, a0)
        plot_trajectories(crossing, a1)
        for i in range(len(crossing.robots)):
            want = to_rgba(robot_color(i))
            plan_line = next(ln for ln in a0.get_lines() if ln.get_label() == f"robot {i + 1}")
            sim_line = next(ln for ln in a1.get_lines() if ln.get_label() == f"robot {i} body")
            assert to_rgba(plan_line.get_color()) == to_rgba(sim_line.get_color()) == want
    finally:
        plt.close(fig)
    assert robot_color(len(ROBOT_COLORS)) == robot_color(0)


def test_the_plan_picture_draws_every_segment_once_in_its_style(
        crossing: SimulationResult) -> None:
    import matplotlib.pyplot as plt

    plan = crossing.plan
    fig, ax = plt.subplots()
    try:
        plot_plan(plan, ax)
        drawn: dict[tuple[Any, ...], list[tuple[Any, ...]]] = {}
        for coll in ax.collections:
            solid = all(dashes is None for _, dashes in coll.get_linestyle())
            key = (tuple(to_rgba(coll.get_color()[0])), solid)
            drawn.setdefault(key, []).extend(
                tuple(np.round(xy, 9).ravel()) for xy in coll.get_segments())
    finally:
        plt.close(fig)

    def want(segments: Any) -> list[tuple[Any, ...]]:
        return sorted(tuple(np.round(np.asarray(xy, float), 9).ravel()) for xy in segments)

    cracks = drawn.pop((to_rgba("black"), True))
    assert sorted(cracks) == want(plan.scenario.cracks.polylines)
    red = drawn.pop((to_rgba("red"), True))
    assert sorted(red) == want(s.xy for p in plan.robots for s in p.segments
                               if s.mode is Mode.SERVICE)
    for i, path in enumerate(plan.robots):
        colour = to_rgba(robot_color(i))
        assert sorted(drawn.pop((colour, True), [])) == want(
            s.xy for s in path.segments if s.mode is Mode.EXPLORE)
        assert sorted(drawn.pop((colour, False), [])) == want(
            s.xy for s in path.segments if s.mode in (Mode.TRANSIT, Mode.WAIT))
    assert not drawn


def test_the_library_keeps_the_callers_backend(crossing: SimulationResult,
                                               tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    before = matplotlib.get_backend()
    plt.switch_backend("svg")
    try:
        save_simulation_figure(crossing, tmp_path / "sim.png")
        assert matplotlib.get_backend() == "svg"
    finally:
        plt.switch_backend(before)
    assert (tmp_path / "sim.png").stat().st_size > 0


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at any level (function bodies and TYPE_CHECKING too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_plotting_does_not_import_the_simulator() -> None:
    # simulate.write_simulation_outputs draws through plotting.simulation, so that
    # module may only read results (control.result), never the simulator.
    assert "doublecover.plotting.simulation" in _imports(SRC / "control" / "simulate.py")
    plotting = _imports(SRC / "plotting" / "simulation.py")
    assert "doublecover.control.simulate" not in plotting
    assert not any(m.startswith("doublecover.plotting") for m in
                   _imports(SRC / "control" / "result.py"))
    assert "matplotlib.use" not in (SRC / "plotting" / "simulation.py").read_text(
        encoding="utf-8")
