"""G_aug / G_sim: matching is minimum and perfect, the graph is connected and Eulerian
even when cracks cut the workspace in two or cover it."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from doublecover.graphs import distance_matching, euclidean_matching, match_odd_vertices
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


@pytest.mark.parametrize("seed", range(4))
def test_matching_on_a_distance_matrix_equals_the_complete_one(seed: int) -> None:
    """distance_matching (free-path distances around holes) beyond the exact size: the
    neighbour-restricted sparse blossom is perfect and as light as networkx's on the
    complete graph, and never pairs points that cannot reach each other."""
    from shapely.geometry import box

    from doublecover.freespace import FreeSpace

    rng = np.random.default_rng(seed)
    site = box(0, 0, 10, 10).difference(box(3, 0, 7, 7))  # a U: paths bend round the gap
    pts: list[np.ndarray] = []
    n = 2 * int(rng.integers(20, 50))
    while len(pts) < n:
        q = rng.uniform(0, 10, 2)
        if site.buffer(-1e-3).contains(Point(q)):
            pts.append(q)
    dist = FreeSpace.of(site).distances(np.array(pts))
    full = distance_matching(dist, exact_max=10_000)
    sparse = distance_matching(dist, exact_max=0)
    for m in (full, sparse):
        assert sorted(i for p in m for i in p) == list(range(len(pts)))

    def w(pairs: list[tuple[int, int]]) -> float:
        return float(sum(dist[i, j] for i, j in pairs))

    assert w(sparse) == pytest.approx(w(full), rel=1e-9)


def test_many_odd_vertices_on_a_non_convex_site_match_quickly() -> None:
    """600 odd vertices on an L-shaped site (the complete graph's blossom took minutes):
    a perfect matching of every odd vertex, each pair joined by a free path."""
    from shapely.geometry import box

    site = box(0, 0, 8, 8).difference(box(4, 4, 8, 8))
    rng = np.random.default_rng(7)
    g = nx.MultiGraph()
    k = 0
    while g.number_of_nodes() < 600:
        q = rng.uniform(0, 8, 2)
        if site.buffer(-0.05).contains(Point(q)):
            g.add_node(k, pos=q)
            k += 1
    for i in range(0, 600, 2):  # 300 disjoint edges: every vertex odd
        g.add_edge(i, i + 1)
    out = match_odd_vertices(g, site)
    assert sorted(i for u, v, _ in out for i in (u, v)) == list(range(600))
    for _, _, geom in out:
        assert site.buffer(1e-9).covers(LineString(geom))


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


# --------------------------------------------------------------------------
# near-linear kernels: the component tree and the sparse matching stay exact


def _brute_component_tree_weight(g: nx.MultiGraph) -> float:
    """Minimum spanning tree over components, weighted by their least vertex distance."""
    comps = [sorted(c) for c in nx.connected_components(g)]
    pos = [np.array([g.nodes[n]["pos"] for n in c]) for c in comps]
    tree = nx.Graph()
    for i in range(len(comps)):
        for j in range(i + 1, len(comps)):
            d = np.linalg.norm(pos[i][:, None, :] - pos[j][None, :, :], axis=2)
            tree.add_edge(i, j, weight=float(d.min()))
    return float(sum(d["weight"] for _, _, d in nx.minimum_spanning_edges(tree, data=True)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 70),
       layout=st.sampled_from(["uniform", "lattice", "collinear", "duplicates"]))
def test_component_tree_is_a_minimum_spanning_tree_over_components(seed, n, layout) -> None:
    from shapely.geometry import box

    from doublecover.graphs import _connect_components

    rng = np.random.default_rng(seed)
    if layout == "uniform":
        pts = rng.uniform(0, 10, (n, 2))
    elif layout == "lattice":  # many equal distances and cocircular points
        pts = rng.integers(0, 5, (n, 2)).astype(float)
    elif layout == "collinear":  # no Delaunay triangulation
        pts = np.column_stack([rng.uniform(0, 10, n), np.full(n, 2.0)])
    else:
        pts = rng.uniform(0, 10, (max(1, n // 3), 2))[rng.integers(0, max(1, n // 3), n)]
    g = nx.MultiGraph()
    for i, p in enumerate(pts):
        g.add_node(i, pos=p)
    for i in range(n):
        if rng.random() < 0.4:
            j = int(rng.integers(0, n))
            if j != i:
                g.add_edge(i, j)
    if nx.number_connected_components(g) < 2:
        return
    bridges = _connect_components(g, box(-1, -1, 11, 11))
    joined = nx.MultiGraph(g)
    joined.add_edges_from((u, v) for u, v, _ in bridges)
    assert nx.is_connected(joined)
    assert len(bridges) == nx.number_connected_components(g) - 1
    got = sum(float(np.linalg.norm(pts[u] - pts[v])) for u, v, _ in bridges)
    assert got == pytest.approx(_brute_component_tree_weight(g), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_sparse_matching_of_many_points_is_perfect_and_no_worse_than_networkx(seed) -> None:
    """Beyond EXACT_MATCHING_MAX the sparse blossom matches the k-NN graph at least as well."""
    from doublecover.graphs import MATCHING_NEIGHBOURS

    rng = np.random.default_rng(100 + seed)
    pts = rng.uniform(0, 10, (2 * int(rng.integers(60, 110)), 2))
    sparse = euclidean_matching(pts, exact_max=0)
    assert sorted(i for p in sparse for i in p) == list(range(len(pts)))
    # networkx's blossom on the same candidate graph (each point's nearest neighbours).
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(pts).query(pts, k=MATCHING_NEIGHBOURS + 1)
    g = nx.Graph()
    for i in range(len(pts)):
        for d, j in zip(dist[i, 1:], idx[i, 1:], strict=True):
            g.add_edge(i, int(j), weight=float(d))
    ref = nx.min_weight_matching(g, weight="weight")
    assert weight(pts, sparse) <= weight(pts, list(ref)) * (1 + 1e-9)
