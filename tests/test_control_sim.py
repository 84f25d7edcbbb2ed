"""Closed-loop simulation invariants on hand-made plans (paper IV, Figs. 6-7)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from control_fixtures import example_plan
from doublecover.control.agent import Agent, AgentSettings
from doublecover.control.avoidance import PREDICTIONS, AvoidanceSettings, PriorityAvoidance
from doublecover.control.cluster import Polyline
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import MPCSettings
from doublecover.control.prediction import ReferenceTimeline
from doublecover.control.result import TRACK, WAIT
from doublecover.control.simulate import (
    FILL_TOLERANCE,
    FOLLOW,
    SimulationResult,
    SimulationSettings,
    SimulationWarning,
    filling_error,
    simulate_plan,
    write_simulation_outputs,
)
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.trajectory import Mode, Plan, RobotPath, Segment

TOL = 1e-6
MODEL = OmniRobotModel()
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
    # One working-set change per QP is too few: the active-set solver gives up (and
    # the robot, slowed down, does not finish in 8 s: also warned, and expected).
    with pytest.warns(SimulationWarning) as warned:
        res = simulate_plan(example_plan("straight"), max_time=8.0,
                            settings=MPCSettings(max_qp_iterations=1))
    assert any("MPC solve" in str(w.message) for w in warned)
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


# --------------------------------------------------------------------------
# The yield prediction along the reference path (AvoidanceSettings.prediction)
# --------------------------------------------------------------------------

ROBOT = RobotParams()


def _corner(before: float, turn: float, after: float = 1.0) -> np.ndarray:
    """An explore path along +x for ``before`` [m], then turning by ``turn`` [rad]."""
    corner = np.array([0.5 + before, 1.0])
    return np.array([[0.5, 1.0], corner,
                     corner + after * np.array([math.cos(turn), math.sin(turn)])])


def _agent(segments: tuple[Segment, ...]) -> Agent:
    return Agent(0, segments, ROBOT, MODEL, MPCSettings(), AgentSettings(), 0.0)


def _drive(agent: Agent, seconds: float, dt: float = 0.01) -> float:
    """Run the agent's own controllers for ``seconds`` (no team); returns the time reached."""
    t = 0.0
    for _ in range(int(round(seconds / dt))):
        agent.apply(agent.propose(t).u, dt)
        t += dt
    return t


@given(before=st.floats(0.05, 0.3), turn=st.floats(math.pi / 4, 3 * math.pi / 4),
       lookahead=st.floats(1.0, 6.0))
@settings(max_examples=30, deadline=None)
def test_path_prediction_stays_on_the_path(before: float, turn: float, lookahead: float) -> None:
    # From anywhere along the path: every predicted point on it, at nominal speed.
    xy = _corner(before, turn)
    line = ReferenceTimeline.from_segments((Segment(Mode.EXPLORE, xy),), ROBOT)
    assert line is not None
    times = np.linspace(0.0, lookahead, 9)
    tau = 0.5 * before / ROBOT.v_e
    pred = line.predict(tau, 10.0, times)
    path = Polyline.from_points(xy)
    assert np.all(path.distance(pred) < 1e-9)
    arc = np.array([path.project(p)[0] for p in pred])
    expected = np.minimum(ROBOT.v_e * (tau + times), path.length)
    assert np.allclose(arc, expected, atol=1e-9)


def test_path_prediction_turns_the_corner() -> None:
    # 5 cm before a 90-degree turn, 4 s ahead: around the corner, not straight on.
    agent = _agent((Segment(Mode.EXPLORE, _corner(0.3, math.pi / 2)),))
    t = _drive(agent, 0.25 / ROBOT.v_e)
    times = AvoidanceSettings().yield_times()
    pred = agent.predicted_positions(t, times, off_path=0.05)
    assert pred is not None
    corner = np.array([0.8, 1.0])
    assert np.hypot(*(agent.pose[:2] - (corner - (0.05, 0.0)))) < 0.01
    assert np.all(pred[:, 0] <= corner[0] + 1e-6)  # never past the corner in x
    assert pred[-1, 1] > 1.0 + 0.3  # up the second leg
    straight = agent.pose[:2] + np.outer(times, agent.propose(t).u[:2])
    assert straight[-1, 0] > corner[0] + 0.3  # the old prediction drives on in x


def test_waiting_robot_is_predicted_to_stand_still() -> None:
    start, stop = np.array([0.5, 1.0]), np.array([0.7, 1.0])
    agent = _agent((Segment(Mode.TRANSIT, np.array([start, stop])), Segment.waiting(stop, 8.0),
                    Segment(Mode.TRANSIT, np.array([stop, stop + (0.0, 0.5)]))))
    arrive = 0.2 / ROBOT.v_e
    t = _drive(agent, arrive + 1.0)
    assert agent.phase == WAIT
    until = arrive + 8.0
    times = np.linspace(0.0, until - t, 11)
    pred = agent.predicted_positions(t, times, off_path=0.05)
    assert pred is not None and np.allclose(pred, stop, atol=1e-9)
    # After the wait's nominal end it drives on at the nominal speed.
    later = agent.predicted_positions(t, np.array([until - t + 2.0]), off_path=0.05)
    assert later is not None and np.allclose(later[0], stop + (0.0, 2.0 * ROBOT.v_e))


def test_following_robot_is_predicted_past_its_skeleton_end() -> None:
    # The body leads the nozzle by D: it drives on beyond the skeleton's end, then stands.
    plan = example_plan("straight")
    agent = _agent(plan.robots[0].segments)
    t, dt = 0.0, 0.01
    while agent.phase != FOLLOW:
        agent.apply(agent.propose(t).u, dt)
        t += dt
        assert t < 30.0
    agent.propose(t)
    times = np.array([0.0, 1.0, 60.0])
    pred = agent.predicted_positions(t, times, off_path=0.05)
    assert pred is not None
    end = plan.robots[0].segments[1].xy[-1]  # the skeleton's end, the last piece along +x
    assert np.hypot(*(pred[0] - agent.pose[:2])) < 0.05
    assert np.isclose(pred[1, 0] - pred[0, 0], ROBOT.v_s)
    assert np.allclose(pred[-1], end + (MODEL.D, 0.0))


def test_robot_off_its_path_has_no_path_prediction() -> None:
    agent = _agent((Segment(Mode.EXPLORE, _corner(0.3, math.pi / 2)),))
    agent.pose[:2] += (0.0, 0.2)
    assert agent.predicted_positions(0.0, np.zeros(1), off_path=0.05) is None


@pytest.mark.parametrize("prediction", PREDICTIONS)
def test_yield_decision_uses_the_prediction(prediction: str) -> None:
    # Robot 0 heads for robot 1 but turns away in 1 s: only a straight line collides.
    s = AvoidanceSettings(prediction=prediction)
    av = PriorityAvoidance(2, MODEL, s, dt=0.01, detour_speed=ROBOT.v_e, bounds=(0, 0, 3, 3))
    poses = [np.array([1.0, 1.0, 0.0]), np.array([1.75, 1.0, 0.0])]
    twists = [np.array([ROBOT.v_e, 0.0, 0.0]), np.array([-ROBOT.v_e, 0.0, 0.0])]
    line = ReferenceTimeline.from_segments((Segment(Mode.EXPLORE, np.array(
        [[1.0, 1.0], [1.1, 1.0], [1.1, 2.0]])),), ROBOT)
    assert line is not None
    path = line.predict(0.0, 0.0, 0.01 + av.yield_times)
    moves = av.resolve(poses, twists, [TRACK, TRACK], [path, None] if prediction == "path"
                       else None)
    assert not moves[0].avoiding
    assert moves[1].avoiding == (prediction == "straight")


def _turning_plan() -> Plan:
    """Robot 0 drives at robot 1's lane and turns away before it; robot 1 crosses that spot."""
    sc = Scenario(Scenario.rectangle(2.0, 2.0), CrackNetwork((np.array([[0.2, 0.2],
                                                                       [0.4, 0.2]]),)),
                  team=TeamParams(n_robots=2), name="example-turning")
    return Plan("hand", sc, (
        RobotPath((Segment(Mode.EXPLORE, np.array([(0.2, 1.0), (0.7, 1.0), (0.7, 1.8)])),)),
        RobotPath((Segment(Mode.EXPLORE, np.array([(1.3, 0.2), (1.3, 1.8)])),))))


@pytest.mark.parametrize("prediction", PREDICTIONS)
@pytest.mark.parametrize("kind", ["crossing", "turning"])
def test_two_robots_keep_the_safety_distance_with_either_prediction(
        prediction: str, kind: str) -> None:
    plan = example_plan("crossing") if kind == "crossing" else _turning_plan()
    sim = SimulationSettings(avoidance=AvoidanceSettings(prediction=prediction))
    res = simulate_plan(plan, simulation=sim)
    assert res.completed
    a, b = res.robots
    k = min(len(a.pose), len(b.pose))
    d = np.linalg.norm(a.pose[:k, :2] - b.pose[:k, :2], axis=1)
    assert d.min() >= res.safety_distance - 1e-9
    assert res.min_separation >= res.safety_distance - 1e-9


def test_path_prediction_spares_the_yield_to_a_robot_turning_away() -> None:
    # Robot 0 turns off 0.6 m before robot 1's lane: only the straight line makes robot 1 wait.
    runs = {p: simulate_plan(_turning_plan(), simulation=SimulationSettings(
        avoidance=AvoidanceSettings(prediction=p))) for p in PREDICTIONS}
    assert runs["straight"].robots[1].avoiding.any()
    assert not any(tr.avoiding.any() for tr in runs["path"].robots)
