"""Scenario values: defaults are the paper's, validation names the problem."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams, load_config

WS = Scenario.rectangle(4.7, 4.5)
LINE = CrackNetwork.from_lists([[(1, 1), (2, 1.5)]])


def test_defaults_are_the_papers_robot() -> None:
    r = RobotParams()
    assert (r.r, r.a, r.v_e, r.v_s, r.D) == (0.236, 0.069, 0.1, 0.03, 0.186)
    assert math.isclose(r.phi, math.radians(-60))
    assert (r.wheel_radius, r.wheel_base, r.kappa_max) == (0.076, 0.21, 8.0)
    assert r.kappa_max * r.a <= 0.6


@pytest.mark.parametrize("kw, msg", [
    ({"r": -0.1}, "robot.r must be positive"),
    ({"a": 0.0}, "robot.a must be positive"),
    ({"a": 0.3}, "must be smaller than sensing radius"),
    ({"v_s": float("nan")}, "must be finite"),
    ({"D": -1.0}, "robot.D must be non-negative"),
])
def test_bad_robot_parameters(kw: dict, msg: str) -> None:
    with pytest.raises(InvalidScenarioError, match=msg):
        RobotParams(**kw)


def test_team_needs_a_robot() -> None:
    with pytest.raises(InvalidScenarioError, match="at least one robot"):
        TeamParams(n_robots=0)


def test_nan_and_short_cracks_rejected() -> None:
    with pytest.raises(InvalidScenarioError, match="non-finite"):
        CrackNetwork.from_lists([[(0, 0), (float("nan"), 1)]])
    with pytest.raises(InvalidScenarioError, match="fewer than two distinct points"):
        CrackNetwork.from_lists([[(1, 1), (1, 1)]])


def test_cracks_outside_the_workspace_are_named() -> None:
    msg = r"crack 1 leaves the workspace at \(4\.900, 1\.200\)"
    with pytest.raises(InvalidScenarioError, match=msg):
        Scenario(workspace=WS, cracks=CrackNetwork.from_lists(
            [[(1, 1), (2, 2)], [(4, 1.2), (4.9, 1.2)]]))


def test_empty_map_rejected() -> None:
    with pytest.raises(InvalidScenarioError, match="empty"):
        Scenario(workspace=WS, cracks=CrackNetwork(()))


def test_scenario_round_trip() -> None:
    sc = Scenario(workspace=WS, cracks=LINE, team=TeamParams(2, 0.2), sweep_angle=0.3,
                  start_poses=np.zeros((2, 3)))
    back = Scenario.from_dict(sc.to_dict())
    assert back.workspace.equals(sc.workspace)
    assert back.team == sc.team and back.robot == sc.robot
    np.testing.assert_array_equal(back.cracks.polylines[0], sc.cracks.polylines[0])
    assert back.sweep_angle == 0.3


def test_config_file(tmp_path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("robot:\n  r: 0.3\nteam:\n  n_robots: 2\n")
    robot, team = load_config(cfg)
    assert robot.r == 0.3 and robot.a == 0.069 and team.n_robots == 2
    cfg.write_text("robot:\n  radius: 0.3\n")
    with pytest.raises(InvalidScenarioError, match="unknown key"):
        load_config(cfg)
    cfg.write_text("robot: [1, 2\n")
    with pytest.raises(InvalidScenarioError, match="not valid YAML"):
        load_config(cfg)


def test_a_workspace_with_holes_keeps_them_through_to_dict() -> None:
    """A workspace polygon with holes survives to_dict / from_dict (plan.json), so the
    reloaded site is the same (was: the holes were dropped, the site 1 m^2 larger); a
    simple site's dict has no holes key."""
    from shapely.geometry import box

    ws = box(0, 0, 4, 4).difference(box(1, 1, 2, 2))
    sc = Scenario(workspace=ws, cracks=CrackNetwork.from_lists([[(3, 0.5), (3, 3.5)]]))
    back = Scenario.from_dict(json.loads(json.dumps(sc.to_dict())))
    assert back.workspace.symmetric_difference(sc.workspace).area < 1e-12
    assert back.centre_space.symmetric_difference(sc.centre_space).area < 1e-9
    assert back.workspace.area == pytest.approx(15.0)
    assert "workspace_holes" not in sc.replace(workspace=box(0, 0, 4, 4)).to_dict()
    with pytest.raises(InvalidScenarioError, match="workspace hole 0"):
        Scenario.from_dict({**sc.to_dict(), "workspace_holes": [[[1, 1], [2, 2]]]})
