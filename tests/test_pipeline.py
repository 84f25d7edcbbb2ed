"""End-to-end invariants of the planning pipeline on generated and real maps.

Coverage, every crack edge serviced exactly once, continuity, lower bounds,
Eulerian G_sim, and determinism for a seed.
"""

from __future__ import annotations

import itertools
from collections import Counter

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from doublecover.cracks.generator import generate_crack_network
from doublecover.graphs import CELL, CRACK, TRANSIT, tour_is_eulerian
from doublecover.pipeline import plan, prepare
from doublecover.routing import allocate
from doublecover.routing.tours import scc_tour
from doublecover.scenario import Scenario, TeamParams
from doublecover.trajectory import Mode, Plan
from shared_maps import crackmap_paths

WS = Scenario.rectangle(4.7, 4.5)


def generated(seed: int, density: float = 80, distribution: str = "uniform",
              n_robots: int = 3) -> Scenario:
    cracks = generate_crack_network(WS, density=density, distribution=distribution, rng=seed)
    return Scenario(workspace=WS, cracks=cracks, team=TeamParams(n_robots=n_robots),
                    name=f"gen-{distribution}-{density}-{seed}")


def check_plan_invariants(p: Plan, prep) -> None:
    """What every plan of every planner must satisfy."""
    m = p.metrics
    assert m["sensor_coverage"] >= 0.99, m["sensor_coverage"]
    assert m["filling_coverage"] >= 0.999, m["filling_coverage"]
    # Every crack edge serviced exactly once.
    sim = prep.problem.graphs.sim
    crack_ids = sorted(d["id"] for _, _, d in sim.edges(data=True) if d["kind"] == CRACK)
    served = Counter(s.edge for r in p.robots for s in r.segments if s.mode is Mode.SERVICE)
    assert sorted(served) == crack_ids
    assert all(c == 1 for c in served.values())
    # Every path is continuous.
    for r in p.robots:
        for a, b in itertools.pairwise(r.segments):
            np.testing.assert_allclose(a.xy[-1], b.xy[0], atol=1e-9)
    # Lower bounds hold.
    assert m["lower_bound_path_m"] <= m["total_path_length_m"] + 1e-9
    assert m["lower_bound_time_s"] <= m["task_time_s"] + 1e-9
    assert len(p.robots) == p.scenario.team.n_robots


def test_gsim_is_connected_and_eulerian_and_holds_every_edge() -> None:
    prep = prepare(generated(1))
    g = prep.problem.graphs
    assert nx.is_connected(g.sim) and nx.is_eulerian(g.sim)
    kinds = Counter(d["kind"] for _, _, d in g.sim.edges(data=True))
    assert kinds[CELL] == len(prep.problem.decomposition.cells)
    assert kinds[CRACK] == len(prep.problem.crack_graph.edges)
    assert set(kinds) <= {CELL, CRACK, TRANSIT}
    # Links pair a crack vertex with a Reeb vertex, each at most once.
    reebs = [r for _, r in g.links]
    cracks = [c for c, _ in g.links]
    assert len(set(reebs)) == len(reebs) and len(set(cracks)) == len(cracks)
    assert all(r < g.n_reeb <= c for c, r in g.links)
    ids = [d["id"] for _, _, d in g.sim.edges(data=True)]
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize("merge", [False, True])
def test_realised_tour_holds_every_lane_and_crack_edge_once(merge: bool) -> None:
    prep = prepare(generated(2))
    pr = prep.problem
    tour = scc_tour(pr.graphs.sim)
    assert tour_is_eulerian(pr.graphs.sim, tour)
    chain = allocate(pr, tour, merge_cells=merge).chain
    by_edge = Counter(w.edge for w in chain.works)
    for _, _, d in pr.graphs.sim.edges(data=True):
        if d["kind"] == CELL and not merge:
            assert by_edge[d["id"]] == len(pr.decomposition.cells[d["cell"]].lanes)
        elif d["kind"] == CRACK:
            assert by_edge[d["id"]] == 1
    # Merged runs re-lane their cells: what matters is that A_w stays covered.
    r = pr.scenario.robot.r
    lanes = [w.xy for w in chain.works if w.mode is Mode.EXPLORE]
    reach = shapely.union_all([shapely.buffer(LineString(xy) if np.ptp(xy[:, 1]) > 0
                                              else Point(xy[0]), r, quad_segs=16)
                               for xy in lanes])
    free = pr.decomposition.free
    assert free.difference(reach).area <= 1e-6 * free.area
    for k, (w, j) in enumerate(zip(chain.works, chain.joints, strict=True)):
        np.testing.assert_allclose(w.xy[-1], j.xy[0])
        np.testing.assert_allclose(j.xy[-1], chain.works[(k + 1) % len(chain)].xy[0])


def test_merging_runs_of_cells_never_lengthens_the_sweep() -> None:
    pr = prepare(generated(8)).problem
    tour = scc_tour(pr.graphs.sim)
    own = allocate(pr, tour, merge_cells=False).chain
    merged = allocate(pr, tour, merge_cells=True).chain

    def lane_length(chain) -> float:
        return sum(w.length for w in chain.works if w.mode is Mode.EXPLORE)

    assert lane_length(merged) <= lane_length(own) + 1e-9


@pytest.mark.parametrize("planner, n", [("g-mscc", 3), ("g-mscc", 1), ("scc", 1)])
def test_plan_invariants_on_a_generated_map(planner: str, n: int) -> None:
    sc = generated(3, n_robots=n)
    prep = prepare(sc)
    p = plan(sc, planner=planner, prepared=prep)
    check_plan_invariants(p, prep)


def test_same_seed_same_plan_bytes() -> None:
    sc = generated(4, distribution="gaussian")
    a = plan(sc, planner="g-mscc", seed=5).to_json()
    b = plan(sc, planner="g-mscc", seed=5).to_json()
    assert a == b


def test_sweep_angle_rotates_the_lanes() -> None:
    sc = generated(5).replace(sweep_angle=np.pi / 2)
    prep = prepare(sc)
    p = plan(sc, planner="g-mscc", prepared=prep)
    check_plan_invariants(p, prep)
    lanes = [s.xy for r in p.robots for s in r.segments
             if s.mode is Mode.EXPLORE and s.length > 0.5]
    # Lanes now run along x: their y is constant.
    assert np.median([abs(xy[-1, 1] - xy[0, 1]) for xy in lanes]) < 1e-9


def test_start_poses_are_where_robots_start() -> None:
    poses = np.array([[0.1, 0.1, 0.0], [4.6, 0.1, 0.0], [2.3, 4.4, 0.0]])
    sc = generated(6).replace(start_poses=poses)
    p = plan(sc, planner="g-mscc")
    starts = sorted(tuple(np.round(r.segments[0].xy[0], 9)) for r in p.robots)
    assert starts == sorted(tuple(np.round(q[:2], 9)) for q in poses)


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), density=st.sampled_from([35, 45, 50, 65, 80, 90, 95, 100]),
       distribution=st.sampled_from(["uniform", "gaussian"]), n=st.integers(1, 4))
def test_plan_invariants_on_200_generated_maps(seed: int, density: int, distribution: str,
                                               n: int) -> None:
    sc = generated(seed, density, distribution, n_robots=n)
    prep = prepare(sc)
    check_plan_invariants(plan(sc, planner="g-mscc", prepared=prep), prep)


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("path", crackmap_paths(), ids=lambda p: p.stem)
def test_plan_invariants_on_every_real_map(path) -> None:
    from doublecover.cracks.io import load_crack_map

    cracks, ws = load_crack_map(path, workspace=WS)
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=3), name=path.stem)
    prep = prepare(sc)
    for planner in ("g-mscc", "hcmr"):
        check_plan_invariants(plan(sc, planner=planner, prepared=prep), prep)


def test_real_maps_are_found_or_skipped_clearly(crackmaps_dir) -> None:
    assert len(crackmap_paths()) == 80
