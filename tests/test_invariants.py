"""Every registered planner's plans meet the invariants of :mod:`checkers`.

The planners are read from the registry, so a planner added there is checked
without touching this file; ``scc`` is single-robot and runs only for N = 1.
The checker itself is tested first: a plan broken on purpose must fail with
the right numbered reason (a checker that cannot fail checks nothing).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from checkers import assert_plan_ok, check_plan
from doublecover.cracks.generator import generate_crack_network
from doublecover.errors import InvalidScenarioError
from doublecover.pipeline import plan, prepare
from doublecover.routing import planner_names
from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.trajectory import Mode, Plan, RobotPath, Segment
from shared_maps import crackmap_paths
from strategies import WORKSPACE, crack_networks, l_shaped_sites

#: Planners that plan for one robot only.
SINGLE_ROBOT = {"scc"}


def planners_for(n_robots: int) -> list[str]:
    return [p for p in planner_names() if n_robots == 1 or p not in SINGLE_ROBOT]


def check_every_planner(sc: Scenario, *, seed: int = 0, determinism: bool = True) -> None:
    """Plan ``sc`` with every registered planner and check each plan.

    Each planner gets its own :func:`prepare` (sharing one is tested on its own:
    ``test_a_plan_does_not_depend_on_the_planners_run_before_on_the_same_problem``).
    """
    for name in planners_for(sc.team.n_robots):
        p = plan(sc, planner=name, seed=seed)
        again = (lambda name=name: plan(sc, planner=name, seed=seed)) if determinism else None
        assert_plan_ok(p, seed_replan=again)


# ---------------------------------------------------------------- the checker

@pytest.fixture(scope="module")
def good() -> Plan:
    ws = Scenario.rectangle(4.7, 4.5)
    cracks = generate_crack_network(ws, density=50, distribution="uniform", rng=3)
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=2), name="u50-3")
    return plan(sc, planner="g-mscc", seed=0)


def _with_segments(p: Plan, robot: int, segments: list[Segment]) -> Plan:
    robots = list(p.robots)
    robots[robot] = RobotPath(tuple(segments))
    return dataclasses.replace(p, robots=tuple(robots))


def _numbers(reasons: list[str]) -> set[int]:
    return {int(r[1:r.index("]")]) for r in reasons}


def _first_service(p: Plan) -> tuple[int, int]:
    return next((i, k) for i, r in enumerate(p.robots) for k, s in enumerate(r.segments)
                if s.mode is Mode.SERVICE)


def test_a_good_plan_has_no_reasons(good: Plan) -> None:
    assert check_plan(good, seed_replan=good) == []


def test_a_crack_edge_serviced_twice_is_caught(good: Plan) -> None:
    i, k = _first_service(good)
    segs = list(good.robots[i].segments)
    s = segs[k]
    # Back and forth over the same edge: the path stays continuous.
    bad = _with_segments(good, i, segs[:k + 1] + [s.reversed(), s] + segs[k + 1:])
    reasons = check_plan(bad)
    assert 3 in _numbers(reasons), reasons
    assert any("serviced more than once" in r for r in reasons)
    assert any("not serviced exactly once" in r and "100% 3x" in r for r in reasons)


def test_a_crack_edge_left_out_is_caught(good: Plan) -> None:
    i, k = _first_service(good)
    segs = list(good.robots[i].segments)
    s = segs[k]
    # Drive the edge in transit instead: continuous, covered, but not serviced.
    bad = _with_segments(good, i, segs[:k] + [Segment(Mode.TRANSIT, s.xy)] + segs[k + 1:])
    reasons = check_plan(bad)
    assert 3 in _numbers(reasons), reasons
    assert any("never serviced" in r for r in reasons)
    assert any("0x" in r for r in reasons)


def test_a_service_segment_with_a_wrong_id_is_caught(good: Plan) -> None:
    i, k = _first_service(good)
    segs = list(good.robots[i].segments)
    segs[k] = dataclasses.replace(segs[k], edge=None)
    assert any("without an edge id" in r for r in check_plan(_with_segments(good, i, segs)))


def test_a_gap_a_detour_outside_w_and_lost_coverage_are_caught(good: Plan) -> None:
    segs = list(good.robots[0].segments)
    gap = _with_segments(good, 0, segs[:1] + segs[2:])
    assert 5 in _numbers(check_plan(gap))
    end = segs[-1].xy[-1]
    out = _with_segments(good, 0, [*segs, Segment(Mode.TRANSIT, np.array([end, [-0.5, -0.5]]))])
    assert 6 in _numbers(check_plan(out))
    idle = dataclasses.replace(good, robots=(RobotPath(()),) * len(good.robots))
    assert {2, 3} <= _numbers(check_plan(idle))


def test_stale_metrics_and_a_different_replan_are_caught(good: Plan) -> None:
    m = dict(good.metrics)
    m["total_path_length_m"] *= 1.01
    m["lower_bound_time_s"] = 2 * m["task_time_s"]
    m["filling_coverage"] = 0.99
    nums = _numbers(check_plan(good.with_metrics(m)))
    assert {4, 7, 8} <= nums
    other = dataclasses.replace(good, robots=good.robots[::-1])
    assert _numbers(check_plan(good, seed_replan=lambda: other)) == {9}
    assert _numbers(check_plan(dataclasses.replace(good, robots=good.robots[:1]))) >= {1}


# ----------------------------------------------------------- every planner

@pytest.mark.parametrize("n", [1, 3])
def test_every_planner_on_a_generated_map(n: int) -> None:
    ws = Scenario.rectangle(4.7, 4.5)
    cracks = generate_crack_network(ws, density=80, distribution="gaussian", rng=4)
    check_every_planner(Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n),
                                 name=f"g80-4-N{n}"), seed=5)


def runs_along_another(net: CrackNetwork, tol: float = 1e-6) -> bool:
    """True when two cracks run within ``tol`` of each other for more than 10 tol.

    Such a pair is one physical crack drawn twice: G_c keeps both (its overlap
    check is exact), so a plan services it twice and reason 3 says so.  That
    is bad input, not a planner's fault; the examples leave it out.
    """
    lines = [LineString(p) for p in net.polylines]
    return any(a.intersection(b.buffer(tol)).length > 10 * tol
               for a, b in itertools.combinations(lines, 2))


def _scenarios() -> st.SearchStrategy[Scenario]:
    return st.builds(
        lambda net, n, angle: Scenario(workspace=WORKSPACE, cracks=net,
                                       team=TeamParams(n_robots=n), sweep_angle=angle,
                                       name="hypothesis"),
        crack_networks().filter(lambda net: not runs_along_another(net)),
        st.integers(1, 4), st.sampled_from([0.0, 0.0, math.pi / 2, 0.3]))


@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sc=_scenarios(), seed=st.integers(0, 2**16))
def test_every_planner_on_hypothesis_maps(sc: Scenario, seed: int) -> None:
    check_every_planner(sc, seed=seed)


@pytest.mark.slow
@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sc=_scenarios(), seed=st.integers(0, 2**16))
def test_every_planner_on_many_hypothesis_maps(sc: Scenario, seed: int) -> None:
    check_every_planner(sc, seed=seed)


def test_cracks_drawn_twice_are_refused() -> None:
    # Found by the Hypothesis run: two cracks 7 nm apart over 3 cm, which a plan
    # serviced twice; G_c now refuses them (test_cracks_graph.py has the details).
    a = np.array([[2.98002376, 1.23706154], [2.93103539, 1.19824931], [2.88295045, 1.15832327],
                  [2.83052751, 1.12429261], [2.78095747, 1.08622608]])
    b = np.array([[2.98002376, 1.23706154], [2.95552957, 1.21765543], [2.93125965, 1.19796956],
                  [2.90587865, 1.17973861], [2.88123834, 1.16051837]])
    assert runs_along_another(CrackNetwork((a, b)))
    assert not runs_along_another(CrackNetwork((a, b + [0.0, 0.05])))
    sc = Scenario(workspace=WORKSPACE, cracks=CrackNetwork((a, b)), team=TeamParams(n_robots=1))
    with pytest.raises(InvalidScenarioError, match="drawn twice"):
        plan(sc, planner="g-mscc")


def test_a_plan_does_not_depend_on_the_planners_run_before_on_the_same_problem() -> None:
    crack = np.array([[2.98002376167869, 1.2370615405610295],
                      [2.9677766678794377, 1.2273584833895852],
                      [2.9555854390725145, 1.217585328055854],
                      [2.9431131829630877, 1.2081734497873642],
                      [2.9308294705670836, 1.198516792251122]])
    sc = Scenario(workspace=WORKSPACE, cracks=CrackNetwork((crack,)), name="one-crack")
    sc = sc.replace(team=TeamParams(n_robots=1))
    alone = plan(sc, planner="hcmr")
    shared = prepare(sc)
    plan(sc, planner="scc", prepared=shared)
    assert_plan_ok(plan(sc, planner="hcmr", prepared=shared), seed_replan=alone)


def test_smscc_with_an_oblique_sweep() -> None:
    # Found by the Hypothesis test with angle 0.3: region_problem's graphs found
    # no free path between two points of one strip of the rotated workspace
    # (critical points snapped to the 1e-6 m grid lay just outside the strip,
    # beyond the old 1e-9 m visibility tolerance; doublecover.freespace.TOL).
    cracks = generate_crack_network(WORKSPACE, density=50, distribution="uniform", rng=0)
    sc = Scenario(workspace=WORKSPACE, cracks=cracks, team=TeamParams(n_robots=3),
                  sweep_angle=0.3, name="u50-0-oblique")
    assert_plan_ok(plan(sc, planner="s-mscc"))


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("path", crackmap_paths(), ids=lambda p: p.stem)
def test_every_planner_on_every_real_map(path) -> None:
    from doublecover.cracks.io import load_crack_map

    cracks, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=3), name=path.stem)
    # Same seed, same plan is checked on the Hypothesis maps; a second
    # planning of 80 real maps would double this test for nothing new.
    check_every_planner(sc, determinism=False)


def test_the_80_real_maps_are_found_or_skipped_clearly(crackmaps_dir) -> None:
    assert len(crackmap_paths()) == 80


@pytest.mark.parametrize("planner", planners_for(1))
def test_hops_stay_inside_an_l_shaped_site(planner) -> None:
    """A hop between lanes of a cell that spans a reflex corner stays inside W.

    Found by ``benchmarks/bench_fuzz.py``: the hop was clamped at the corner's
    abscissa to the slice of the vertical edge there and cut the corner.
    """
    from shapely.geometry import Polygon

    site = Polygon([(0, 0), (8, 0), (8, 1), (5, 1), (5, 2), (0, 2)])
    sc = Scenario(workspace=site, cracks=CrackNetwork.from_lists([[(1, 0.5), (1.2, 0.5)]]),
                  team=TeamParams(n_robots=1), name="l-site")
    assert_plan_ok(plan(sc, planner=planner))


@pytest.mark.parametrize("planner", planners_for(2))
def test_service_round_a_reflex_corner_stays_inside(planner) -> None:
    """A crack hugging the reflex corner of an L-shaped site, 1-3 cm inside it.

    Found by ``benchmarks/bench_fuzz.py`` (boundary family, seed 2): every
    planner's service segment cut the corner, because G_c simplified the
    crack blind to W (test_cracks_graph.py checks G_c itself).
    """
    from shapely.geometry import Polygon

    site = Polygon([(0, 0), (6.506, 0), (6.506, 2.455), (2.708, 2.455), (2.708, 7.494),
                    (0, 7.494)])
    crack = [(2.694, 2.54), (2.69, 2.514), (2.679, 2.488), (2.689, 2.462), (2.702, 2.439),
             (2.727, 2.428), (2.753, 2.439), (2.779, 2.427), (2.805, 2.441)]
    sc = Scenario(workspace=site, cracks=CrackNetwork.from_lists([crack, [(5, 1), (5.5, 1.2)]]),
                  team=TeamParams(n_robots=2), name="l-corner")
    assert_plan_ok(plan(sc, planner=planner))


def _l_scenarios() -> st.SearchStrategy[Scenario]:
    return st.builds(
        lambda site_net, n: Scenario(workspace=site_net[0], cracks=site_net[1],
                                     team=TeamParams(n_robots=n), name="hypothesis-l"),
        l_shaped_sites(), st.integers(1, 3))


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sc=_l_scenarios(), seed=st.integers(0, 2**16))
def test_every_planner_on_l_shaped_sites(sc: Scenario, seed: int) -> None:
    """Lanes, hops, joints and service paths keep inside an L-shaped site (reason 6 and
    the rest), with cracks round and across its reflex corner; determinism is the
    rectangle maps' test (and the slow variant's)."""
    check_every_planner(sc, seed=seed, determinism=False)


@pytest.mark.slow
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sc=_l_scenarios(), seed=st.integers(0, 2**16))
def test_every_planner_on_many_l_shaped_sites(sc: Scenario, seed: int) -> None:
    check_every_planner(sc, seed=seed)
