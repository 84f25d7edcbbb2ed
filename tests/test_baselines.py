"""The S-mSCC and mGreedy baselines: the shared invariants (``checkers``) and their own."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from checkers import assert_plan_ok
from doublecover.bench.runner import _plan
from doublecover.cracks.generator import generate_crack_network
from doublecover.pipeline import prepare
from doublecover.routing.baselines import (
    equal_area_strips,
    plan_mgreedy,
    plan_smscc,
    region_problem,
)
from doublecover.scenario import Scenario, TeamParams
from doublecover.trajectory import Mode

BASELINES = {"s-mscc": plan_smscc, "mgreedy": plan_mgreedy}


def _scenario(seed: int, *, density: float = 80, dist: str = "uniform", n: int = 3,
              size: tuple[float, float] = (4.7, 4.5)) -> Scenario:
    ws = Scenario.rectangle(*size)
    cracks = generate_crack_network(ws, density=density, distribution=dist,  # type: ignore[arg-type]
                                    rng=seed)
    return Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n), name=f"g{seed}")


@pytest.fixture(scope="module", params=[(1, "uniform"), (2, "gaussian")],
                ids=["uniform80", "gaussian80"])
def prepared(request):
    seed, dist = request.param
    sc = _scenario(seed, dist=dist)
    return sc, prepare(sc)


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_invariants(prepared, name):
    sc, prep = prepared
    assert_plan_ok(_plan(sc, prep, name, 7, {}),
                   seed_replan=lambda: _plan(sc, prepare(sc), name, 7, {}))


def test_mgreedy_services_every_crack_edge_once(prepared):
    sc, prep = prepared
    res = plan_mgreedy(prep.problem, np.random.default_rng(0))
    served = [s.edge for p in res.robots for s in p.segments if s.mode is Mode.SERVICE]
    crack_ids = sorted(d["id"] for _, _, d in prep.problem.graphs.sim.edges(data=True)
                       if d["kind"] == "crack")
    assert sorted(served) == crack_ids
    lanes = [s for p in res.robots for s in p.segments if s.mode is Mode.EXPLORE]
    assert len(lanes) == sum(len(c.lanes) for c in prep.problem.decomposition.cells)


def test_smscc_services_every_region_crack_edge_once(prepared):
    sc, prep = prepared
    res = plan_smscc(prep.problem, np.random.default_rng(0))
    strips = equal_area_strips(sc.workspace, sc.team.n_robots)
    for strip, path in zip(strips, res.robots, strict=True):
        region = region_problem(strip, sc.cracks.polylines, robot=sc.robot)
        served = [s for s in path.segments if s.mode is Mode.SERVICE]
        expected = sorted(d["id"] for _, _, d in region.graphs.sim.edges(data=True)
                          if d["kind"] == "crack")
        assert sorted(s.edge for s in served) == expected
        # The robot stays in its own strip.
        grown = strip.buffer(1e-7)
        assert all(grown.covers(shapely.linestrings(s.xy)) for s in path.segments)


def test_smscc_one_robot_is_scc():
    sc = _scenario(4, n=1)
    prep = prepare(sc)
    a = _plan(sc, prep, "s-mscc", 0, {}).metrics
    b = _plan(sc, prep, "g-mscc", 0, {}).metrics
    assert a["total_path_length_m"] == pytest.approx(b["total_path_length_m"], rel=1e-9)


@pytest.mark.parametrize("ws", [box(0, 0, 4.7, 4.5),
                                Polygon([(0, 0), (4, 0), (4, 1.5), (1.5, 1.5), (1.5, 4), (0, 4)]),
                                Polygon([(0, 0), (3, 0.5), (2, 3), (0.2, 2)])],
                         ids=["rectangle", "L-shape", "quadrilateral"])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_strips_equal_area_and_disjoint(ws, n):
    strips = equal_area_strips(ws, n)
    assert len(strips) == n
    for s in strips:
        assert s.area == pytest.approx(ws.area / n, rel=1e-6)
    for i in range(n):
        for j in range(i + 1, n):
            assert strips[i].intersection(strips[j]).area <= 1e-12
    assert shapely.union_all(strips).symmetric_difference(ws).area <= 1e-9


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_start_poses_are_used(name):
    starts = np.array([[0.1, 0.1, 0.0], [4.6, 0.1, 0.0], [2.3, 4.4, 0.0]])
    sc = _scenario(5).replace(start_poses=starts)
    plan = _plan(sc, prepare(sc), name, 0, {})
    firsts = sorted(tuple(np.round(p.segments[0].xy[0], 9)) for p in plan.robots)
    assert firsts == sorted(tuple(np.round(s[:2], 9)) for s in starts)
    assert_plan_ok(plan)


def _shared_case(path):
    from doublecover.cracks.io import load_crack_map

    cracks, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    sc = Scenario(workspace=ws, cracks=cracks, name=path.stem)
    return sc, prepare(sc)


@pytest.mark.shared_data
@pytest.mark.parametrize("rel", ["uniform/myCrack8_100_1.png",
                                 "gaussian/Gaussian1/myCrackGauss_s10_100.mat"])
def test_invariants_on_two_shared_maps(crackmaps_dir, rel):
    # Every planner on all 80 maps: test_invariants.test_every_planner_on_every_real_map.
    sc, prep = _shared_case(crackmaps_dir / rel)
    for name in sorted(BASELINES):
        assert_plan_ok(_plan(sc, prep, name, 0, {}))


def test_smscc_strip_borders_on_the_snapping_grid():
    # Regression: a border off the 1e-6 m grid left a critical point outside its strip.
    from doublecover.bench.runner import load_map

    sc, _ = load_map("gen:uniform:100:0:1")
    assert_plan_ok(_plan(sc, prepare(sc), "s-mscc", 0, {}))
