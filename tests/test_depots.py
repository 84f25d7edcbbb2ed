"""Depots (``team.depots``, ``team.return``): every planner starts there and, when
asked, ends there; lengths, times and lower bounds include the legs.

The plans are checked by the shared invariant checker (``checkers.check_plan``)
as well, determinism included.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from checkers import assert_plan_ok
from doublecover.cli import main
from doublecover.cracks.generator import generate_crack_network
from doublecover.errors import InvalidScenarioError
from doublecover.metrics import depot_reach, lower_bounds
from doublecover.pipeline import plan
from doublecover.routing import planner_names
from doublecover.routing.split import _best_cuts, _cut_legs, depot_assignment, split_chain
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.trajectory import Mode, Plan
from test_split import random_chain

WS = Scenario.rectangle(4.7, 4.5)
PER_ROBOT = ((0.2, 0.2, 0.0), (4.5, 0.2, 1.0), (2.3, 4.3, -1.0))
SHARED = ((0.1, 2.2, 0.5),)


def _scenario(depots, returns: bool, *, n: int = 3, seed: int = 3, density: float = 50,
              sweep_angle: float = 0.0) -> Scenario:
    cracks = generate_crack_network(WS, density=density, distribution="uniform", rng=seed)
    return Scenario(workspace=WS, cracks=cracks, sweep_angle=sweep_angle, name=f"depots-{seed}",
                    team=TeamParams(n_robots=n, depots=depots, return_to_depot=returns))


def check_depot_plan(p: Plan) -> None:
    """Robot i's path starts at depot i, ends there with return, and counts its legs."""
    sc = p.scenario
    depots = sc.depot_poses()
    assert depots is not None
    robot = sc.robot
    busy = 0
    for i, (path, depot) in enumerate(zip(p.robots, depots, strict=True)):
        if not path.segments:
            continue  # an idle robot stays at its depot
        busy += 1
        np.testing.assert_allclose(path.segments[0].xy[0], depot[:2], atol=1e-9,
                                   err_msg=f"robot {i} does not leave from its depot")
        work = [s for s in path.segments if s.mode is not Mode.TRANSIT]
        approach = float(np.linalg.norm(work[0].xy[0] - depot[:2]))
        legs = approach
        if sc.returns:
            np.testing.assert_allclose(path.segments[-1].xy[-1], depot[:2], atol=1e-9,
                                       err_msg=f"robot {i} does not return to its depot")
            legs += float(np.linalg.norm(work[-1].xy[-1] - depot[:2]))
        # The legs are driven and counted: path length >= own work + the straight legs.
        own = sum(s.length for s in work)
        assert path.length >= own + legs - 1e-9
        m = p.metrics["robots"][i]
        assert math.isclose(m["path_length_m"], path.length, rel_tol=1e-8)
        assert math.isclose(m["time_s"], path.duration(robot), rel_tol=1e-8)
    assert busy >= 1
    assert p.metrics["lower_bound_depot_reach_m"] > 0


CASES = [(PER_ROBOT, False), (PER_ROBOT, True), (SHARED, False), (SHARED, True)]


@pytest.mark.parametrize("planner", [p for p in planner_names() if p != "scc"])
@pytest.mark.parametrize(("depots", "returns"), CASES, ids=["own", "own-return", "shared",
                                                            "shared-return"])
def test_every_planner_honours_depots(planner: str, depots, returns: bool) -> None:
    sc = _scenario(depots, returns)
    p = plan(sc, planner=planner, seed=1)
    check_depot_plan(p)
    assert_plan_ok(p, seed_replan=lambda: plan(sc, planner=planner, seed=1))


@pytest.mark.parametrize("returns", [False, True])
def test_scc_honours_a_depot(returns: bool) -> None:
    sc = _scenario(((4.6, 4.4, 0.0),), returns, n=1)
    p = plan(sc, planner="scc")
    check_depot_plan(p)
    assert_plan_ok(p, seed_replan=lambda: plan(sc, planner="scc"))


def test_depots_with_a_sweep_angle_stay_in_the_site_frame() -> None:
    sc = _scenario(PER_ROBOT, True, sweep_angle=math.radians(35.0))
    p = plan(sc, planner="hcmr")
    check_depot_plan(p)
    assert_plan_ok(p)


def test_legacy_start_poses_are_depots_and_may_return() -> None:
    base = _scenario(None, False)
    sc = base.replace(start_poses=np.array(PER_ROBOT),
                      team=TeamParams(n_robots=3, return_to_depot=True))
    p = plan(sc, planner="g-mscc")
    check_depot_plan(p)
    assert_plan_ok(p)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.integers(1, 4), shared=st.booleans(), returns=st.booleans(),
       planner=st.sampled_from(["hcmr", "g-mscc", "s-mscc", "mgreedy", "lawnmower"]))
def test_random_depots(data: st.DataObject, n: int, shared: bool, returns: bool,
                       planner: str) -> None:
    xy = st.tuples(st.floats(0.0, 4.7), st.floats(0.0, 4.5), st.floats(-3.0, 3.0))
    poses = tuple(data.draw(st.lists(xy, min_size=1 if shared else n, max_size=1 if shared
                                     else n)))
    if n == 1 and planner == "hcmr" and not shared:
        planner = "scc"
    sc = _scenario(poses, returns, n=n, seed=data.draw(st.integers(0, 5)), density=35)
    p = plan(sc, planner=planner, seed=2)
    check_depot_plan(p)
    assert_plan_ok(p, seed_replan=lambda: plan(sc, planner=planner, seed=2))


# ------------------------------------------------------------------ the split

def _brute_force(depots, firsts, lasts, lengths, times, *, returns, v_e, alpha) -> float:
    n = len(depots)
    best = math.inf
    for perm in itertools.permutations(range(n)):
        legs, finish = 0.0, 0.0
        for r, j in enumerate(perm):
            f, q = firsts[j], lasts[j]
            fw = np.linalg.norm(depots[r] - f) + (np.linalg.norm(depots[r] - q) if returns else 0)
            bw = np.linalg.norm(depots[r] - q) + (np.linalg.norm(depots[r] - f) if returns else 0)
            leg = min(fw, bw)
            legs += leg
            finish = max(finish, times[j] + leg / v_e)
        best = min(best, float(np.sum(lengths)) + legs + alpha * finish)
    return best


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 5), returns=st.booleans(),
       alpha=st.sampled_from([0.0, 0.1, 1.0]))
def test_depot_assignment_is_optimal(seed: int, n: int, returns: bool, alpha: float) -> None:
    rng = np.random.default_rng(seed)
    depots = rng.uniform(0, 5, (n, 2))
    firsts = list(rng.uniform(0, 5, (n, 2)))
    lasts = list(rng.uniform(0, 5, (n, 2)))
    lengths = rng.uniform(0, 10, n)
    times = rng.uniform(0, 100, n)
    got = depot_assignment(depots, firsts, lasts, lengths, times, returns=returns, v_e=0.1,
                           alpha=alpha)
    want = _brute_force(depots, firsts, lasts, lengths, times, returns=returns, v_e=0.1,
                        alpha=alpha)
    assert sorted(got.cols.tolist()) == list(range(n))
    assert got.objective <= want * (1 + 1e-12) + 1e-12
    assert got.objective >= want * (1 - 1e-12) - 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 30), k=st.integers(1, 4),
       returns=st.booleans(), shared=st.booleans())
def test_split_with_depots_is_never_worse_than_ignoring_them(
        seed: int, n: int, k: int, returns: bool, shared: bool) -> None:
    chain = random_chain(seed, n)
    rng = np.random.default_rng(seed + 1)
    depots = np.repeat(rng.uniform(0, 4, (1, 2)), k, axis=0) if shared else rng.uniform(0, 4,
                                                                                          (k, 2))
    robot, alpha = RobotParams(), 0.1
    split = split_chain(chain, n_robots=k, robot=robot, alpha=alpha, start_positions=depots,
                        returns=returns)
    for p, d in zip(split.robots, depots, strict=True):
        if p.segments:
            np.testing.assert_allclose(p.segments[0].xy[0], d)
            if returns:
                np.testing.assert_allclose(p.segments[-1].xy[-1], d)
    # Each work segment is driven exactly once (either way round).
    def key(xy: np.ndarray) -> tuple[float, ...]:
        a, b = tuple(np.round(xy, 9).ravel()), tuple(np.round(xy[::-1], 9).ravel())
        return min(a, b)

    driven = sorted(key(s.xy) for p in split.robots for s in p.segments
                    if s.mode is not Mode.TRANSIT)
    assert driven == sorted(key(w.xy) for w in chain.works)
    total = sum(p.length for p in split.robots)
    assert math.isclose(split.objective,
                        total + alpha * max(p.duration(robot) for p in split.robots))
    # The depot-blind cuts, matched to the depots afterwards, are never better.
    wt, jt = chain.durations(robot)
    wl = np.array([w.length for w in chain.works])
    jl = np.array([j.length for j in chain.joints])
    blind = split_chain(chain, n_robots=k, robot=robot, alpha=alpha)
    assert sorted(blind.cuts) == sorted(_best_cuts(wt, jt, wl, jl, k=min(k, n), alpha=alpha))
    paths = [list(p.segments) for p in blind.robots]
    firsts = [p[0].xy[0] if p else None for p in paths]
    lasts = [p[-1].xy[-1] if p else None for p in paths]
    worse = depot_assignment(depots, firsts, lasts, np.array([p.length for p in blind.robots]),
                             np.array([p.duration(robot) for p in blind.robots]),
                             returns=returns, v_e=robot.v_e, alpha=alpha).objective
    assert split.objective <= worse + 1e-9


def test_the_split_moves_cuts_towards_a_shared_depot() -> None:
    """Two robots, a depot at one end of a row of lanes: pricing the legs in the
    search puts the far robot's share where its approach is paid for."""
    chain = random_chain(11, 24)
    depots = np.zeros((2, 2))
    robot = RobotParams()
    legs = _cut_legs(chain, depots, returns=True)
    assert legs[0].shape == (24,) and np.all(legs[0] >= 0) and np.all(legs[1] >= 0)
    split = split_chain(chain, n_robots=2, robot=robot, alpha=0.1, start_positions=depots,
                        returns=True)
    blind = split_chain(chain, n_robots=2, robot=robot, alpha=0.1)
    # Same work, legs added: the objective with depots is at least the blind one.
    assert split.objective >= blind.objective - 1e-9


# ------------------------------------------------------------------ lower bounds

def test_the_depot_reach_is_a_binding_valid_bound() -> None:
    """A long corridor with the depot at one end and a crack at the other: the
    robot must drive there and back, more than the sweep bound says."""
    ws = Scenario.rectangle(20.0, 0.4)
    cracks = CrackNetwork.from_lists([[(19.0, 0.2), (19.6, 0.2)]])
    sc = Scenario(workspace=ws, cracks=cracks,
                  team=TeamParams(n_robots=1, depots=((0.1, 0.2, 0.0),), return_to_depot=True))
    reach = depot_reach(sc.depot_poses(), returns=True, workspace=ws,
                        cracks=cracks.geometry(), r=sc.robot.r, a=sc.robot.a)
    # Farthest corner (20, 0) or (20, 0.4): sqrt(19.9^2 + 0.2^2) - r, twice.
    assert reach == pytest.approx(2 * (math.hypot(19.9, 0.2) - sc.robot.r))
    p = plan(sc, planner="scc")
    m = p.metrics
    blind = lower_bounds(service_length=m["service_length_m"], free_area=m["free_area_m2"],
                         n_robots=1, r=sc.robot.r, v_e=sc.robot.v_e, v_s=sc.robot.v_s)
    assert m["lower_bound_path_m"] == pytest.approx(reach) and reach > blind[0]
    assert m["lower_bound_time_s"] >= reach / sc.robot.v_e - 1e-9
    assert m["total_path_length_m"] >= m["lower_bound_path_m"]
    assert m["task_time_s"] >= m["lower_bound_time_s"]
    check_depot_plan(p)
    assert_plan_ok(p)


# ------------------------------------------------------------------ input

def test_team_depots_parse_shared_and_per_robot() -> None:
    t = TeamParams.from_dict({"n_robots": 3, "depots": [1.0, 2.0, 0.0], "return": True})
    assert t.depots == ((1.0, 2.0, 0.0),) and t.return_to_depot
    assert t.depot_poses().shape == (3, 3)
    t = TeamParams.from_dict({"n_robots": 2, "depots": [[1, 2, 0], [3, 4, 0.5]]})
    assert t.depots == ((1.0, 2.0, 0.0), (3.0, 4.0, 0.5)) and not t.return_to_depot
    assert TeamParams.from_dict(t.to_dict()) == t
    sc = _scenario(SHARED, True)
    again = Scenario.from_dict(json.loads(json.dumps(sc.to_dict())))
    assert again.team == sc.team and again.returns
    # No depots: the team section reads as before (no new keys in plan.json).
    assert TeamParams().to_dict() == {"n_robots": 3, "alpha": 0.1}


@pytest.mark.parametrize(("team", "words"), [
    ({"n_robots": 3, "depots": [[1, 1, 0], [2, 2, 0]]}, "2 poses for a team of 3 robots"),
    ({"n_robots": 2, "depots": [[1, 1], [2, 2]]}, "3-number rows"),
    ({"n_robots": 2, "depots": [[1, 1, 0], [2, "x", 0]]}, "3-number rows"),
    ({"n_robots": 2, "depots": [1, 1, float("nan")]}, "finite"),
    ({"n_robots": 2, "depots": [9, 1, 0]},
     "the shared depot at (9.000, 1.000) is outside the site"),
    ({"n_robots": 2, "depots": [[1, 1, 0], [1, -3, 0]]},
     "depot 1 at (1.000, -3.000) is outside the site"),
    ({"n_robots": 2, "return": True}, "team.return is true but the team has no depots"),
    ({"n_robots": 2, "depots": [1, 1, 0], "return": "yes"}, "team.return must be true or false"),
    ({"n_robots": 2, "depot": [1, 1, 0]}, "unknown key(s) in 'team': depot"),
])
def test_bad_depots_are_one_line_errors(tmp_path: Path, capsys, team: dict, words: str) -> None:
    sc = {"workspace": [4.7, 4.5], "cracks": [[[1.0, 1.0], [3.0, 2.0]]], "team": team}
    path = tmp_path / "sc.json"
    path.write_text(json.dumps(sc))
    code = main(["plan", str(path), "--out", str(tmp_path / "out"), "--planner", "g-mscc"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "out").exists()


def test_depots_and_start_poses_together_are_refused() -> None:
    with pytest.raises(InvalidScenarioError, match="either start_poses or team.depots"):
        _scenario(SHARED, False).replace(start_poses=np.zeros((3, 3)))


def test_cli_reads_depots_from_the_scenario_and_the_config(tmp_path: Path, capsys) -> None:
    import yaml

    sc = {"workspace": [4.7, 4.5], "cracks": [[[1.0, 1.0], [3.0, 2.0]], [[2, 3], [4, 4]]],
          "team": {"n_robots": 2, "depots": [0.3, 0.3, 0.0], "return": True}}
    path = tmp_path / "sc.yaml"
    path.write_text(yaml.safe_dump(sc))
    # --robots keeps the shared depot; a config without a team section keeps it too.
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(yaml.safe_dump({"robot": {"v_e": 0.12}}))
    assert main(["plan", str(path), "--robots", "3", "--config", str(cfg), "--out",
                 str(tmp_path / "a")]) == 0
    p = Plan.from_file(tmp_path / "a" / "plan.json")
    assert len(p.robots) == 3 and p.scenario.returns
    check_depot_plan(p.with_metrics(json.loads((tmp_path / "a" / "metrics.json").read_text())))
    # Depots in the config's team section override the scenario's.
    cfg.write_text(yaml.safe_dump({"team": {"depots": [[4.0, 4.0, 0.0], [0.5, 4.0, 0.0]],
                                            "return": False}}))
    assert main(["plan", str(path), "--config", str(cfg), "--out", str(tmp_path / "b")]) == 0
    p = Plan.from_file(tmp_path / "b" / "plan.json")
    firsts = sorted(tuple(np.round(r.segments[0].xy[0], 9)) for r in p.robots)
    assert firsts == [(0.5, 4.0), (4.0, 4.0)] and not p.scenario.returns
    capsys.readouterr()
