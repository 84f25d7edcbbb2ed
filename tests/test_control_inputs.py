"""Bad simulation inputs: the package's own error, one line and exit 2, before any work."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from control_fixtures import example_plan
from doublecover.cli import main
from doublecover.control import (
    MAX_DT,
    AgentSettings,
    AvoidanceSettings,
    MPCSettings,
    OmniRobotModel,
    SimulationSettings,
    TrackerSettings,
)
from doublecover.control import agent as agent_module
from doublecover.control.simulate import SimulationWarning, simulate_plan
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import RobotParams


@pytest.fixture()
def plan_data() -> dict[str, Any]:
    return example_plan("straight").to_dict()


def write_plan(tmp_path: Path, data: dict[str, Any]) -> Path:
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))  # json writes NaN / Infinity as Python reads them
    return path


def simulate_cli(plan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                 *extra: str) -> str:
    """Run ``doublecover simulate``; assert exit 2 with one error line, early; return it.

    Early means before any MPC is built (building one is what takes seconds).
    """
    with pytest.MonkeyPatch.context() as mp:
        for name in ("AlignMPC", "FollowMPC"):
            mp.setattr(agent_module, name, _must_not_build)
        code = main(["simulate", str(plan), "--out", str(tmp_path / "sim"), "--no-animation",
                     *extra])
    out = capsys.readouterr()
    assert code == 2, out.err
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("doublecover: error: "), out.err
    assert "internal error" not in out.err and "Traceback" not in out.err
    assert not (tmp_path / "sim" / "sim_metrics.json").exists()
    return lines[0]


def _must_not_build(*args: object, **kwargs: object) -> None:
    raise AssertionError("an MPC was built for input that should have been rejected first")


@pytest.mark.parametrize(("args", "match"), [
    (["--dt", "0"], "dt must be in"),
    (["--dt", "-0.01"], "dt must be in"),
    (["--dt", str(2 * MAX_DT)], "dt must be in"),
    (["--dt", "1"], "dt must be in"),
    (["--horizon", "0"], "horizon"),
    (["--horizon", "-3"], "horizon"),
])
def test_bad_step_or_horizon_is_a_one_line_error(plan_data: dict[str, Any], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str],
                                                 args: list[str], match: str) -> None:
    line = simulate_cli(write_plan(tmp_path, plan_data), tmp_path, capsys, *args)
    assert match in line


def test_plan_without_robots_is_a_one_line_error(plan_data: dict[str, Any], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    plan_data["robots"] = []
    line = simulate_cli(write_plan(tmp_path, plan_data), tmp_path, capsys)
    assert "no robots" in line


def test_plan_whose_robots_have_no_path_is_a_one_line_error(
        plan_data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # It used to "simulate" to task time 0.0 s and filling coverage 1.0 beside an unserviced crack.
    plan_data["robots"][0]["segments"] = []
    line = simulate_cli(write_plan(tmp_path, plan_data), tmp_path, capsys)
    assert "has a path" in line


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["xy", "crack"])
def test_non_finite_coordinates_are_a_one_line_error(plan_data: dict[str, Any], tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str],
                                                     bad: float, field: str) -> None:
    seg = plan_data["robots"][0]["segments"][1]  # the service segment
    assert seg[field] is not None
    seg[field][1][0] = bad
    line = simulate_cli(write_plan(tmp_path, plan_data), tmp_path, capsys)
    assert "robot 1 of 1, segment 2" in line and "not finite" in line


def test_the_largest_step_is_accepted() -> None:
    # The bound itself is a valid step, and the controller still fills the crack with it.
    res = simulate_plan(example_plan("straight"), dt=MAX_DT)
    assert res.success and res.filling_coverage >= 0.99
    with pytest.raises(InvalidScenarioError, match="dt must be in"):
        MPCSettings(dt=MAX_DT * 1.0001)


@pytest.mark.parametrize("kwargs", [
    {"dt": 0.0}, {"dt": math.nan}, {"dt": 0.2}, {"horizon": 0}, {"horizon": -1},
    {"safety_distance": 0.0}, {"safety_distance": -0.5}, {"safety_distance": math.inf},
    {"max_time": 0.0}, {"max_time": math.nan},
])
def test_library_raises_the_package_error(kwargs: dict[str, float]) -> None:
    with pytest.raises(InvalidScenarioError):
        simulate_plan(example_plan("straight"), **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(("cls", "kwargs"), [
    (MPCSettings, {"epsilon": 0.0}), (MPCSettings, {"max_qp_iterations": 0}),
    (TrackerSettings, {"lookahead": 0.0}), (TrackerSettings, {"stop_gain": math.nan}),
    (AgentSettings, {"align_timeout": -1.0}), (AgentSettings, {"follow_failure_limit": 0}),
    (AvoidanceSettings, {"yield_samples": 1}), (AvoidanceSettings, {"yield_margin": -0.1}),
    (AvoidanceSettings, {"prediction": "curved"}), (AvoidanceSettings, {"prediction": None}),
    (AvoidanceSettings, {"path_tolerance": -0.01}),
    (SimulationSettings, {"crack_sample_spacing": 0.0}),
    (OmniRobotModel, {"wheel_radius": 0.0}),
])
def test_settings_validate_their_fields(cls: Any, kwargs: dict[str, Any]) -> None:
    with pytest.raises(InvalidScenarioError):
        cls(**kwargs)


def test_bad_yield_prediction_names_the_choices() -> None:
    with pytest.raises(InvalidScenarioError, match="prediction must be one of path, straight"):
        AvoidanceSettings(prediction="Path")
    with pytest.raises(InvalidScenarioError, match="prediction"):
        simulate_plan(example_plan("crossing"), simulation=SimulationSettings(
            avoidance=AvoidanceSettings(prediction="spline")))


def test_model_defaults_are_the_scenario_robot() -> None:
    assert OmniRobotModel() == OmniRobotModel.from_params(RobotParams())


def test_metrics_of_a_cut_short_run_are_strict_json() -> None:
    # A run stopped by its time cap leaves crack points unfilled; their nozzle-error
    # statistics used to be NaN, which strict JSON readers reject.
    with pytest.warns(SimulationWarning, match="did not finish"):
        result = simulate_plan(example_plan("straight"), dt=0.01, max_time=0.5)
    metrics = result.metrics()
    assert not result.completed
    text = json.dumps(metrics, allow_nan=False)
    assert json.loads(text)["filling_coverage"] < 1.0
