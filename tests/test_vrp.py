"""The OR-Tools ordering of works (doublecover.routing.vrp) keeps every invariant.

Pieces are moved as wholes (each exactly once, either way round), the
result is never worse than the seed on its own objective, the same input
gives the same routes, and plans made with ``Conditions(vrp=...)`` pass the
shared invariant checker and are never worse than the plans without it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from checkers import assert_plan_ok
from doublecover.cracks.generator import generate_crack_network
from doublecover.errors import InvalidScenarioError
from doublecover.pipeline import Prepared, plan, prepare
from doublecover.routing import Conditions
from doublecover.routing.vrp import improve_open, solve_routes
from doublecover.scenario import Scenario, TeamParams
from doublecover.trajectory import Plan
from strategies import WORKSPACE, crack_networks

LIMIT = 20


def _pieces(seed: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """(2P, 2P) move lengths between the ends of P random segments, and their durations."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 4, (p, 2))
    b = a + rng.uniform(-1, 1, (p, 2))
    ends = np.ravel(np.stack([a, b], axis=1)).reshape(-1, 2)
    return np.linalg.norm(ends[:, None] - ends[None], axis=2), np.linalg.norm(b - a, axis=1)


def _cost(D: np.ndarray, dur: np.ndarray, routes: list, alpha: float, v_e: float) -> float:
    total, longest = 0.0, 0.0
    for r in routes:
        ends = [(2 * i + 1, 2 * i) if rev else (2 * i, 2 * i + 1) for i, rev in r]
        moves = sum(D[e[1], s[0]] for e, s in zip(ends[:-1], ends[1:], strict=True))
        total += moves
        longest = max(longest, moves / v_e + sum(dur[i] for i, _ in r))
    return total + alpha * longest if len(routes) > 1 else total


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), p=st.integers(3, 25), n_veh=st.integers(1, 3))
def test_routes_keep_every_piece_once_and_never_cost_more(seed: int, p: int,
                                                          n_veh: int) -> None:
    D, dur = _pieces(seed, p)
    initial = [[(i, False) for i in range(p) if i % n_veh == v] for v in range(n_veh)]
    found = solve_routes(D, dur, initial, alpha=0.1, v_e=0.2, solution_limit=LIMIT)
    assert found is not None and len(found) == n_veh
    assert sorted(i for r in found for i, _ in r) == list(range(p))
    # The model rounds to 0.1 mm per arc.
    tol = 1e-4 * (2 * p + n_veh)
    assert _cost(D, dur, found, 0.1, 0.2) <= _cost(D, dur, initial, 0.1, 0.2) + tol
    again = solve_routes(D, dur, initial, alpha=0.1, v_e=0.2, solution_limit=LIMIT)
    assert again == found


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), p=st.integers(1, 20))
def test_an_open_path_is_only_replaced_by_a_shorter_one(seed: int, p: int) -> None:
    D, _ = _pieces(seed, p)
    order, rev = np.arange(p), np.zeros(p, dtype=np.int64)
    new_order, new_rev = improve_open(D, order, rev, solution_limit=LIMIT)
    assert sorted(new_order.tolist()) == list(range(p))

    def moves(o: np.ndarray, r: np.ndarray) -> float:
        s, e = 2 * o + r, 2 * o + 1 - r
        return float(D[e[:-1], s[1:]].sum())

    assert moves(new_order, new_rev) <= moves(order, rev) + 1e-12


def _plan(sc: Scenario, planner: str, vrp: str | None) -> Plan:
    """The plan as routed: the VRP's guarantee is on the objective before any
    deconfliction waits (which the schedule stage adds to either plan alike)."""
    prep = prepare(sc)
    problem = dataclasses.replace(prep.problem, conditions=Conditions(vrp=vrp))
    return plan(sc, planner=planner, prepared=Prepared(problem, prep.timings), deconflict=False)


def _objective(p: Plan) -> float:
    return p.metrics["total_path_length_m"] + p.scenario.team.alpha * p.metrics["task_time_s"]


@settings(max_examples=6, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(net=crack_networks(), n=st.integers(1, 3), scope=st.sampled_from(["team", "robot"]))
def test_plans_with_the_vrp_hold_the_invariants_and_are_never_worse(net, n: int,
                                                                    scope: str) -> None:
    sc = Scenario(workspace=WORKSPACE, cracks=net, team=TeamParams(n_robots=n),
                  name="hypothesis-vrp")
    for planner in ("hcmr", "lawnmower"):
        base = _plan(sc, planner, None)
        with_vrp = _plan(sc, planner, scope)
        assert_plan_ok(with_vrp, seed_replan=lambda planner=planner: _plan(sc, planner, scope))
        if planner == "hcmr":
            # The reordering is kept only when the objective drops.
            assert _objective(with_vrp) <= _objective(base) + 1e-9


def test_start_poses_are_kept_with_the_team_vrp() -> None:
    ws = Scenario.rectangle(4.7, 4.5)
    cracks = generate_crack_network(ws, density=50, distribution="uniform", rng=3)
    starts = np.array([[0.2, 0.2, 0.0], [4.5, 4.3, 0.0]])
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=2), start_poses=starts,
                  name="u50-3-starts")
    p = _plan(sc, "hcmr", "team")
    assert_plan_ok(p)
    for robot, s in zip(p.robots, starts, strict=True):
        np.testing.assert_allclose(robot.segments[0].xy[0], s[:2], atol=1e-9)
    assert _objective(p) <= _objective(_plan(sc, "hcmr", None)) + 1e-9


def test_an_unknown_scope_is_a_scenario_error() -> None:
    with pytest.raises(InvalidScenarioError, match="unknown vrp scope"):
        Conditions(vrp="fleet")
