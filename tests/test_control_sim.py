"""Closed-loop simulation invariants on hand-made plans (paper IV, Figs. 6-7)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from control_fixtures import example_plan
from doublecover.control.cluster import Polyline
from doublecover.control.mpc import MPCSettings
from doublecover.control.simulate import (
    FILL_TOLERANCE,
    FOLLOW,
    SimulationResult,
    SimulationWarning,
    filling_error,
    simulate_plan,
    write_simulation_outputs,
)

TOL = 1e-6
#: The README's claim (U80, HCMR: 99.9 %): at least 99 % of the crack length within 1 cm.
FILLED = 0.99


@pytest.fixture(scope="module", params=["straight", "arc", "branch"])
def filled(request: pytest.FixtureRequest) -> SimulationResult:
    return simulate_plan(example_plan(request.param))


def test_every_test_crack_is_filled_within_1cm(filled: SimulationResult) -> None:
    assert filled.completed and not filled.failures
    assert filled.filling_coverage >= FILLED
    # Each crack of the scenario on its own: >= 99 % of its length within 1 cm.
    for crack in filled.plan.scenario.cracks.polylines:
        pl = Polyline.from_points(crack)
        s = np.linspace(0, pl.length, max(20, int(pl.length / 0.002)))
        err = filling_error(pl.point(s), filled.robots)
        assert np.mean(err <= FILL_TOLERANCE) >= FILLED
    err = filled.tracking_errors()
    assert len(err) and np.mean(err < FILL_TOLERANCE) >= FILLED
    m = filled.metrics()
    assert m["tracking_error_p95_m"] < FILL_TOLERANCE and m["filling_coverage"] >= FILLED


def test_wheel_and_band_constraints_hold_at_every_step(filled: SimulationResult) -> None:
    limit = filled.plan.scenario.robot.max_wheel_speed
    eps = filled.settings.epsilon
    for tr in filled.robots:
        assert np.all(tr.wheel_speed <= limit * (1 + TOL))
        following = tr.phase == FOLLOW
        assert np.any(following)
        band = tr.band_residual[following]
        assert np.all(np.isfinite(band)) and np.all(band <= eps + TOL)
        # The nozzle only opens while following a crack.
        assert not np.any(tr.nozzle_on & ~following)


def test_curved_crack_is_at_kappa_max() -> None:
    plan = example_plan("arc")
    crack = plan.scenario.cracks.polylines[0]
    radius = np.linalg.norm(crack - crack.mean(axis=0) * [1, 0] - [0, crack[0, 1]], axis=1)
    assert np.allclose(radius, 1 / plan.scenario.robot.kappa_max, atol=1e-9)
    assert plan.scenario.robot.kappa_max * plan.scenario.robot.a <= 0.6


def test_crossing_robots_keep_the_safety_distance() -> None:
    res = simulate_plan(example_plan("crossing"))
    assert res.completed
    assert res.min_separation >= res.safety_distance - 1e-9
    # Both robots' traces, step by step (the recorded poses, not only the summary).
    a, b = res.robots
    k = min(len(a.pose), len(b.pose))
    d = np.linalg.norm(a.pose[:k, :2] - b.pose[:k, :2], axis=1)
    assert d.min() >= res.safety_distance - 1e-9
    assert res.metrics()["avoidance_time_s"] > 0  # the crossing needed a yield
    assert a.avoiding.sum() == 0  # robot 0 has right of way


@pytest.mark.parametrize("d_safe", [0.3, 0.6])
def test_crossing_with_other_safety_distances(d_safe: float) -> None:
    res = simulate_plan(example_plan("crossing"), safety_distance=d_safe)
    assert res.completed and res.min_separation >= d_safe - 1e-9


def test_failed_solves_show_up_in_the_result() -> None:
    # One working-set change per QP is too few: the active-set solver gives up.
    with pytest.warns(SimulationWarning, match="MPC solve"):
        res = simulate_plan(example_plan("straight"), max_time=8.0,
                            settings=MPCSettings(max_qp_iterations=1))
    assert res.failures and not res.success
    m = res.metrics()
    assert m["failed_solves"] == len(res.failures) > 0
    assert {f.controller for f in res.failures} <= {"ALIGNMPC", "FOLLOWMPC"}


def test_outputs_are_written(tmp_path: Path) -> None:
    from doublecover.plotting.simulation import animate_simulation

    res = simulate_plan(example_plan("crossing"))
    files = write_simulation_outputs(res, tmp_path / "out", animation=False)
    assert [f.name for f in files] == ["sim_metrics.json", "simulation.png"]
    files.append(animate_simulation(res, tmp_path / "out" / "simulation.gif", max_frames=8))
    m = json.loads((tmp_path / "out" / "sim_metrics.json").read_text())
    for key in ("filling_coverage", "tracking_error_mean_m", "tracking_error_p95_m",
                "tracking_error_max_m", "task_time_s", "avoidance_time_s",
                "mpc_solve_time_mean_s", "mpc_solve_time_p95_s", "mpc_solve_time_max_s",
                "failed_solves", "n_robots", "robots"):
        assert key in m
    assert 0 <= m["filling_coverage"] <= 1 and m["n_robots"] == 2 and len(m["robots"]) == 2
    assert all(f.stat().st_size > 0 for f in files)


@pytest.mark.slow
def test_team_plan_three_robots() -> None:
    res = simulate_plan(example_plan("team"))
    assert res.completed and not res.failures
    assert res.filling_coverage >= FILLED
    assert res.min_separation >= res.safety_distance - 1e-9
    assert math.isfinite(res.metrics()["task_time_s"])


@pytest.mark.slow
@pytest.mark.shared_data
def test_readme_claim_on_u80_with_hcmr(crackmaps_dir: Path, tmp_path: Path) -> None:
    # The README's Simulation section: U80, HCMR, 3 robots, filling within 1 cm 99.9 %.
    from doublecover.cli import main
    from doublecover.trajectory import Plan

    u80 = crackmaps_dir / "uniform" / "myCrack5_80_1.png"
    assert main(["plan", str(u80), "--robots", "3", "--planner", "hcmr",
                 "--out", str(tmp_path)]) == 0
    res = simulate_plan(Plan.from_file(tmp_path / "plan.json"))
    assert res.success
    assert res.filling_coverage >= FILLED
    assert res.min_separation >= min(res.safety_distance, res.initial_separation) - 1e-9
