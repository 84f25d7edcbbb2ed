"""G_aug / G_sim: matching is minimum and perfect, the graph is connected and Eulerian
even when cracks cut the workspace in two or cover it."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from doublecover.graphs import euclidean_matching
from doublecover.pipeline import plan, prepare
from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.trajectory import Mode


def weight(pts: np.ndarray, pairs: list[tuple[int, int]]) -> float:
    return float(sum(np.linalg.norm(pts[i] - pts[j]) for i, j in pairs))


@pytest.mark.parametrize("seed", range(6))
def test_neighbour_restricted_matching_equals_the_complete_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 10, (2 * int(rng.integers(20, 60)), 2))
    full = euclidean_matching(pts, exact_max=10_000)
    sparse = euclidean_matching(pts, exact_max=0)
    for m in (full, sparse):
        assert sorted(i for p in m for i in p) == list(range(len(pts)))  # perfect
    assert weight(pts, sparse) == pytest.approx(weight(pts, full), rel=1e-12)


def test_matching_is_minimum_on_small_sets_by_brute_force() -> None:
    rng = np.random.default_rng(1)

    def brute(idx: list[int], pts: np.ndarray) -> float:
        if not idx:
            return 0.0
        a, rest = idx[0], idx[1:]
        return min(float(np.linalg.norm(pts[a] - pts[b])) + brute([c for c in rest if c != b], pts)
                   for b in rest)

    for _ in range(20):
        pts = rng.uniform(0, 5, (8, 2))
        assert weight(pts, euclidean_matching(pts)) == pytest.approx(brute(list(range(8)), pts))


def scenario(lines: list, n: int = 2) -> Scenario:
    return Scenario(workspace=Scenario.rectangle(4.7, 4.5), cracks=CrackNetwork.from_lists(lines),
                    team=TeamParams(n_robots=n))


@pytest.mark.parametrize("lines", [
    [[(2.3, 0.0), (2.35, 2.2), (2.3, 4.5)]],              # a crack cutting W in two
    [[(0.0, 2.2), (4.7, 2.3)], [(2.3, 0.0), (2.4, 4.5)]],  # four separate quarters
    [[(0.1, 0.1), (4.6, 4.4)]],                           # corner to corner
], ids=["wall", "cross", "diagonal"])
def test_gsim_stays_connected_and_eulerian_when_cracks_cut_the_workspace(lines) -> None:
    sc = scenario(lines)
    prep = prepare(sc)
    sim = prep.problem.graphs.sim
    assert nx.is_connected(sim) and nx.is_eulerian(sim)
    p = plan(sc, planner="g-mscc", prepared=prep)
    assert p.metrics["sensor_coverage"] >= 0.99
    assert p.metrics["filling_coverage"] >= 0.999


def test_cracks_that_leave_nothing_to_explore() -> None:
    """Dense parallel cracks: A_w is (almost) empty, the plan is all service and transit."""
    lines = [[(0.05, y), (4.65, y)] for y in np.arange(0.2, 4.5, 0.4)]
    sc = Scenario(workspace=Scenario.rectangle(4.7, 4.5), cracks=CrackNetwork.from_lists(lines),
                  team=TeamParams(n_robots=1))
    p = plan(sc, planner="scc")
    assert p.metrics["sensor_coverage"] >= 0.99
    assert p.metrics["filling_coverage"] >= 0.999
    served = sum(s.length for r in p.robots for s in r.segments if s.mode is Mode.SERVICE)
    assert served == pytest.approx(p.metrics["service_length_m"])
