"""The pipeline's stages on generated maps: G_sim, realisation, sweep angle, start poses.

What every plan of every planner must satisfy (coverage, service, continuity,
lower bounds, determinism) is checked once, by ``checkers.check_plan``, in
``test_invariants.py``.
"""

from __future__ import annotations

from collections import Counter

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point

from checkers import assert_plan_ok
from doublecover.cracks.generator import generate_crack_network
from doublecover.graphs import CELL, CRACK, TRANSIT, tour_is_eulerian
from doublecover.pipeline import plan, prepare
from doublecover.routing import allocate
from doublecover.routing.chain import join_pieces
from doublecover.routing.tours import scc_tour
from doublecover.scenario import Scenario, TeamParams
from doublecover.trajectory import Mode

WS = Scenario.rectangle(4.7, 4.5)


def generated(seed: int, density: float = 80, distribution: str = "uniform",
              n_robots: int = 3) -> Scenario:
    cracks = generate_crack_network(WS, density=density, distribution=distribution, rng=seed)
    return Scenario(workspace=WS, cracks=cracks, team=TeamParams(n_robots=n_robots),
                    name=f"gen-{distribution}-{density}-{seed}")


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
    # The allocation's chain has its lanes in pieces for the split: joined, they are
    # the realised lanes.
    lanes_whole, _, _ = join_pieces(chain.works, chain.joints[:-1], chain.joint_kinds[:-1])
    assert len(chain) > len(lanes_whole)
    by_edge = Counter(w.edge for w in lanes_whole)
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


def test_sweep_angle_rotates_the_lanes() -> None:
    sc = generated(5).replace(sweep_angle=np.pi / 2)
    p = plan(sc, planner="g-mscc")
    assert_plan_ok(p)
    lanes = [s.xy for r in p.robots for s in r.segments
             if s.mode is Mode.EXPLORE and s.length > 0.5]
    # Lanes now run along x: their y is constant.
    assert np.median([abs(xy[-1, 1] - xy[0, 1]) for xy in lanes]) < 1e-9


def test_start_poses_are_where_robots_start() -> None:
    poses = np.array([[0.1, 0.1, 0.0], [4.6, 0.1, 0.0], [2.3, 4.4, 0.0]])
    sc = generated(6).replace(start_poses=poses)
    p = plan(sc, planner="g-mscc")
    assert_plan_ok(p)
    starts = sorted(tuple(np.round(r.segments[0].xy[0], 9)) for r in p.robots)
    assert starts == sorted(tuple(np.round(q[:2], 9)) for q in poses)
