"""HCMR stages: invariants of the basis, hierarchy, CMS, BP, the coster and the planner."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import doublecover.routing.hcmr.bp as bp_module
import doublecover.routing.hcmr.cms as cms_module
from doublecover.cracks.generator import generate_crack_network
from doublecover.graphs import CELL, TRANSIT, tour_is_eulerian
from doublecover.pipeline import prepare
from doublecover.routing import Conditions, allocate
from doublecover.routing.hcmr import (
    BpMode,
    EdgeTable,
    Hierarchy,
    TourCoster,
    back_propagate,
    containment_hierarchy,
    cyclic_merging_search,
    disjoint_cycle_basis,
    hcmr_tours,
    hierarchical_components,
    merge_is_valid,
    plan_hcmr,
)
from doublecover.routing.hcmr.basis import _leftmost, _rank, _segment
from doublecover.routing.tours import eulerian_circuits, random_tour, scc_tour
from doublecover.scenario import Scenario, TeamParams
from hcmr_instances import small_problem

SEEDS = [(s, d) for d in ("uniform", "gaussian") for s in range(12)]


def _problems():
    out = []
    for s, d in SEEDS:
        p = small_problem(s, d, max_edges=40)
        if p is not None:
            out.append(p)
    return out


PROBLEMS = _problems()


def test_enough_instances():
    assert len(PROBLEMS) >= 12


@pytest.mark.parametrize("prob", PROBLEMS)
def test_basis_is_a_disjoint_cycle_basis(prob):
    sim = prob.graphs.sim
    t = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=t)
    work = nx.MultiGraph()
    work.add_nodes_from(sim.nodes)
    work.add_edges_from((u, v, k) for u, v, k, d in sim.edges(keys=True, data=True)
                        if d["kind"] != TRANSIT)
    work.remove_nodes_from([n for n in list(work) if work.degree(n) == 0])
    betti = work.number_of_edges() - work.number_of_nodes() + nx.number_connected_components(work)
    assert len(cycles) == betti
    assert _rank([c.mask for c in cycles]) == betti  # independent: a basis
    for c in cycles:
        deg: dict[int, int] = {}
        for i in c.edges:
            for n in t.ends(i):
                deg[n] = deg.get(n, 0) + 1
        assert set(deg.values()) == {2}  # a simple cycle (connected: checked by BFS below)
        assert nx.is_connected(nx.Graph([t.ends(i) for i in c.edges]))
    for a, b in itertools.permutations(cycles, 2):
        assert not (a.cells and a.cells <= b.cells)


@pytest.mark.parametrize("prob", PROBLEMS)
def test_components_partition_the_edges(prob):
    sim = prob.graphs.sim
    t = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=t)
    hier = containment_hierarchy(prob, cycles, table=t)
    for c, p in enumerate(hier.parent):
        assert (p is None) == (hier.depth[c] == 0)
        if p is not None:
            assert hier.depth[p] < hier.depth[c]
    comps = hierarchical_components(prob, cycles, hier, table=t)
    owned = [i for c in comps for i in c.edges]
    assert sorted(owned) == list(range(len(t)))
    assert [c.level for c in comps] == sorted(c.level for c in comps)


@pytest.mark.parametrize("prob", PROBLEMS)
def test_cms_sequences_respect_theorem_1(prob):
    sim = prob.graphs.sim
    t = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=t)
    comps = hierarchical_components(prob, cycles, containment_hierarchy(prob, cycles, table=t),
                                    table=t)
    for comp in comps:
        res = cyclic_merging_search(t, comp, rng=0)
        assert res.sequences
        for seq in res.sequences:
            assert sorted(seq) == list(range(len(comp.segments)))
            if res.relaxed:
                continue
            merged = 0
            for k in seq:
                s = comp.segments[k]
                if s.kind == "cycle":
                    touches = merged and s.nodes & {n for i in range(len(t)) if merged >> i & 1
                                                    for n in t.ends(i)}
                    if touches:
                        assert merge_is_valid(t, s.mask, merged)
                    merged ^= s.mask


@pytest.mark.parametrize("prob", PROBLEMS)
def test_hcmr_tours_are_eulerian(prob):
    cands = hcmr_tours(prob, rng=1)
    assert cands.tours
    assert len(set(cands.tours)) == len(cands.tours)
    for tour in cands.tours:
        assert tour_is_eulerian(prob.graphs.sim, list(tour))


@pytest.mark.parametrize("prob", PROBLEMS[:10])
def test_coster_equals_allocate_single_robot(prob):
    """The fast cost-only realisation is exactly allocate() with N = 1 (rectangle W)."""
    one = prob.scenario.replace(team=prob.scenario.team.__class__(n_robots=1,
                                                                  alpha=prob.scenario.team.alpha))
    # The coster mirrors the realisation itself, before any polish reordering.
    prob1 = prob.__class__(one, prob.crack_graph, prob.decomposition, prob.graphs,
                           conditions=Conditions(polish=False))
    rng = np.random.default_rng(3)
    tours = [random_tour(prob.graphs.sim, rng) for _ in range(6)]
    tours += list(hcmr_tours(prob, rng=0).tours)[:4]
    ev = TourCoster(prob).evaluate(tours)
    for k, tour in enumerate(tours):
        a = allocate(prob1, tour, merge_cells=False)
        assert ev["closed"][k] == pytest.approx(a.chain.length, rel=1e-12, abs=1e-9)
        assert ev["single"][k] == pytest.approx(sum(r.length for r in a.split.robots),
                                                rel=1e-12, abs=1e-9)
        assert ev["connection"][k] == pytest.approx(float(a.chain.connection_lengths().sum()),
                                                    rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("prob", PROBLEMS[:6])
def test_allocate_reuses_a_split_only_for_the_same_chain(prob):
    """allocate's split memo (keyed by the chain's content) gives every tour the split
    its own chain gets from split_chain, whether or not another tour made it first."""
    from doublecover.routing.split import split_chain

    sc = prob.scenario
    tours = list(hcmr_tours(prob, rng=0).tours)[:6] + [tuple(scc_tour(prob.graphs.sim))]
    for tour in tours:
        a = allocate(prob, tour)
        fresh = split_chain(a.chain, n_robots=sc.team.n_robots, robot=sc.robot,
                            alpha=sc.team.alpha, polish=prob.conditions.polish,
                            start_positions=prob.start_positions(), workspace=sc.workspace,
                            returns=prob.returns)
        assert a.split.objective == fresh.objective
        assert [[s.xy.tolist() for s in r.segments] for r in a.split.robots] == \
            [[s.xy.tolist() for s in r.segments] for r in fresh.robots]


def _brute_force_circuits(g: nx.MultiGraph) -> int:
    edges = sorted(g.edges(keys=True, data=True), key=lambda t: t[3]["id"])
    first, rest = edges[0], edges[1:]
    n = 0
    for perm in itertools.permutations(rest):
        node = first[1]
        ok = True
        for u, v, _, _ in perm:
            if node == u:
                node = v
            elif node == v:
                node = u
            else:
                ok = False
                break
        n += ok and node == first[0]
    return n


@pytest.mark.parametrize("seed", range(6))
def test_eulerian_circuit_enumeration_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    while True:
        g = nx.MultiGraph()
        nodes = int(rng.integers(2, 5))
        for i in range(7):
            u, v = rng.choice(nodes, 2, replace=False)
            g.add_edge(int(u), int(v), id=i)
        odd = [n for n, d in g.degree() if d % 2]
        for j, (u, v) in enumerate(zip(odd[::2], odd[1::2], strict=True)):
            g.add_edge(u, v, id=10 + j)
        if nx.is_connected(g) and g.number_of_edges() <= 9:
            break
    circuits = list(eulerian_circuits(g))
    assert len(circuits) == _brute_force_circuits(g)
    assert len({tuple(c) for c in circuits}) == len(circuits)
    assert all(tour_is_eulerian(g, c) for c in circuits)


def test_plan_hcmr_info_and_determinism():
    prob = PROBLEMS[0]
    a = plan_hcmr(prob, np.random.default_rng(5))
    b = plan_hcmr(prob, np.random.default_rng(5))
    for key in ("n_candidates", "n_morse_bounded", "objective_m", "chosen_morse_bounded",
                "chosen_scc_tour"):
        assert key in a.info
    assert a.info == b.info
    assert [r.xy().tolist() for r in a.robots] == [r.xy().tolist() for r in b.robots]
    assert a.info["n_morse_bounded"] <= a.info["n_candidates"]


@pytest.mark.parametrize(("seed", "density", "n_robots"), [(0, 20, 1), (1, 30, 2), (2, 40, 3),
                                                         (3, 25, 4)])
def test_plan_hcmr_never_worse_than_gmscc(seed, density, n_robots):
    """G-mSCC's tour is among HCMR's: HCMR's objective is at most G-mSCC's."""
    ws = Scenario.rectangle(2.4, 2.0)
    net = generate_crack_network(ws, density=density, distribution="uniform", rng=seed)
    prob = prepare(Scenario(workspace=ws, cracks=net,
                            team=TeamParams(n_robots=n_robots))).problem
    res = plan_hcmr(prob, np.random.default_rng(0))
    gmscc = allocate(prob, scc_tour(prob.graphs.sim)).split.objective
    assert res.info["objective_m"] <= gmscc + 1e-9
    robot, alpha = prob.scenario.robot, prob.scenario.team.alpha
    paths = sum(r.length for r in res.robots) + alpha * max(r.duration(robot) for r in res.robots)
    assert paths == pytest.approx(res.info["objective_m"], rel=1e-9)


def _deep_chain(n_links: int) -> nx.MultiGraph:
    """A G_sim-like chain: links alternate a 2-cycle of cell edges and a crack + transit pair.

    Every link is a separate CMS segment pair of one component, so the search
    and the walk are as deep as the chain is long (2,000 links: the depth of
    a map with 2,000 isolated cracks).
    """
    g = nx.MultiGraph()
    for i in range(n_links + 1):
        g.add_node(i, pos=np.array([float(i), 0.0]))
    eid = 0
    for i in range(n_links):
        kinds = ("cell", "cell") if i % 2 == 0 else ("crack", TRANSIT)
        for kind in kinds:
            g.add_edge(i, i + 1, id=eid, kind=kind)
            eid += 1
    return g


def test_deep_instance_has_no_recursion_limit():
    """CMS and back propagation are iterative: 2,000 links, far past Python's recursion limit."""
    sim = _deep_chain(2000)
    t = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=t)
    assert len(cycles) == 1000
    hier = Hierarchy(tuple(0 for _ in cycles), tuple(None for _ in cycles),
                     (tuple(range(len(cycles))),), ())
    (comp,) = hierarchical_components(None, cycles, hier, table=t)
    assert len(comp.segments) == 3000  # 1,000 cycles, 1,000 cracks, 1,000 transits
    res = cyclic_merging_search(t, comp, rng=0, n_restarts=1, max_expansions=10_000,
                                max_per_component=2)
    assert not res.relaxed
    for seq in res.sequences:
        assert sorted(seq) == list(range(len(comp.segments)))
    tour = back_propagate(None, t, [comp.segments[k] for k in res.sequences[0]])
    assert tour_is_eulerian(sim, tour)


def _stranded_transit() -> nx.MultiGraph:
    """A cell 2-cycle (0, 1), a crack triangle (1, 2, 3) on it, a transit 2-3 between
    the triangle's crack-only vertices and a crack 4-0 sticking out on the left."""
    g = nx.MultiGraph()
    for n, xy in enumerate([(0, 0), (1, 0), (2, 1), (2, -1), (-1, 0)]):
        g.add_node(n, pos=np.array(xy, dtype=float))
    for eid, (u, v, kind) in enumerate([(0, 1, "cell"), (0, 1, "cell"), (1, 2, "crack"),
                                        (2, 3, "crack"), (3, 1, "crack"), (2, 3, TRANSIT),
                                        (4, 0, "crack")]):
        g.add_edge(u, v, id=eid, kind=kind)
    return g


def test_cms_skips_the_runs_of_a_component_with_a_stranded_bridge(monkeypatch):
    """The transit touches no other bridge and no cell vertex: it is never admissible, so
    no run can complete.  CMS skips the runs (no expansion) and answers as if it had run
    them all: the same relaxed order and the same draws from the rng."""
    sim = _stranded_transit()
    t = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=t)
    hier = Hierarchy(tuple(0 for _ in cycles), tuple(None for _ in cycles),
                     (tuple(range(len(cycles))),), ())
    (comp,) = hierarchical_components(None, cycles, hier, table=t)
    assert sorted(s.kind for s in comp.segments) == ["bridge", "bridge", "cycle", "cycle"]
    skip_rng, full_rng = np.random.default_rng(5), np.random.default_rng(5)
    skipped = cyclic_merging_search(t, comp, rng=skip_rng)
    monkeypatch.setattr(cms_module._Search, "unreachable", lambda self, first: False)
    full = cyclic_merging_search(t, comp, rng=full_rng)
    assert full.relaxed and full.expansions > 0
    assert skipped.relaxed and skipped.expansions == 0
    assert skipped.sequences == full.sequences
    assert skip_rng.random() == full_rng.random()


@st.composite
def _small_work_graphs(draw):
    """Random multigraphs of cell, crack and transit edges on up to 7 vertices."""
    n = draw(st.integers(3, 7))
    g = nx.MultiGraph()
    for v in range(n):
        g.add_node(v, pos=np.array([float(v), float(draw(st.integers(-2, 2)))]))
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1),
                                    st.sampled_from(["cell", "crack", TRANSIT])),
                          min_size=2, max_size=12))
    for eid, (u, v, kind) in enumerate((u, v, k) for u, v, k in edges if u != v):
        g.add_edge(u, v, id=eid, kind=kind)
    return g


def _one_level(g: nx.MultiGraph) -> tuple[EdgeTable, list, Hierarchy]:
    """Table, disjoint cycle basis and a one-level hierarchy of ``g`` (integer nodes, ids)."""
    g = nx.convert_node_labels_to_integers(g)
    for i, (u, v, k) in enumerate(g.edges(keys=True)):
        g.edges[u, v, k]["id"] = i
    t = EdgeTable.of(g)
    cycles = disjoint_cycle_basis(g, table=t)
    return t, cycles, Hierarchy(tuple(0 for _ in cycles), tuple(None for _ in cycles),
                                (tuple(range(len(cycles))),), ())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(g=_small_work_graphs())
def test_cms_unreachable_segments_mean_no_run_completes(g):
    """Soundness of the closure: whenever it finds a segment no run can admit, an
    exhaustive search (budget far above these components' size) finds no sequence."""
    if g.number_of_edges() == 0:
        return
    t, cycles, hier = _one_level(g)
    for comp in hierarchical_components(None, cycles, hier, table=t):
        segs = comp.segments
        pool = [k for k, sg in enumerate(segs) if sg.kind == "bridge"] or list(range(len(segs)))
        first = min(pool, key=lambda k: (min(float(t.pos[x][0]) for x in segs[k].nodes),
                                         segs[k].y, k))
        search = cms_module._Search(t, segs)
        if not search.unreachable(first):
            continue
        search.budget, search.want, search.found = 10**6, 1, []
        search.run(first, np.array([sg.x for sg in segs]))
        assert search.found == []


def _plain_back_propagation(table, sequence, mode, continuity, continuity_first, orientation,
                            rng):
    """Back propagation as plainly as it can be said: Hierholzer's walk taking, at every
    vertex, the least unused edge by ``(tier, bridge rule, discontinuity, off orientation,
    jittered distance, edge)`` (the two rules swapped with ``continuity_first``)."""
    n_seq, kinds, ids = len(sequence), table.kinds, table.ids
    seg_of = [[p for p, s in enumerate(sequence) if s.mask >> i & 1] or [n_seq]
              for i in range(len(table))]
    inc: dict[int, list[int]] = {}
    for i, (u, v, _) in enumerate(table.triples):
        inc.setdefault(u, []).append(i)
        if v != u:
            inc.setdefault(v, []).append(i)
    mid = [0.5 * (table.pos[u] + table.pos[v]) for u, v, _ in table.triples]
    prefer = [bp_module._cycle_successors(table, s.mask, 1 if orientation is None
                                          else int(orientation[p]))
              if s.kind == "cycle" else {} for p, s in enumerate(sequence)]

    def tier(sf, cur):
        here, nxt = cur in sf, cur + 1 in sf
        if mode is BpMode.SWITCH and (here or nxt):
            return (0 if here and nxt else 1 if nxt else 2), (cur + 1 if nxt else cur)
        if here or nxt:
            return (0 if here and nxt else 1 if here else 2), (cur if here else cur + 1)
        ahead = [p for p in sf if p > cur + 1]
        return (3 + min(ahead) - cur, min(ahead)) if ahead else (3, max(sf))

    def key(v, f, e_in, cur):
        rank, new = tier(seg_of[f], cur)
        bridge, cont, d = 0, 0, 0.0
        if e_in is not None:
            bridge = int(cur < n_seq and sequence[cur].kind == "bridge"
                         and kinds[f] != CELL and kinds[e_in] != TRANSIT)
            cont = int(continuity is not None and TRANSIT not in (kinds[f], kinds[e_in])
                       and not continuity(ids[e_in], ids[f]))
            d = float(np.linalg.norm(mid[f] - mid[e_in]))
            if rng is not None:
                d *= float(rng.uniform(0.5, 1.5))
        orient = int(new < n_seq and prefer[new].get(v, f) != f)
        rules = (cont, bridge) if continuity_first else (bridge, cont)
        return (rank, *rules, orient, d, f), new

    used = [False] * len(table)
    stack = [(_leftmost(table, sequence[0].nodes if sequence else frozenset(table.pos)),
              None, 0)]
    rev = []
    while stack:
        v, e_in, cur = stack[-1]
        ranked = [key(v, f, e_in, cur) for f in inc.get(v, []) if not used[f]]
        if not ranked:
            stack.pop()
            if e_in is not None:
                u, w, k = table.triples[e_in]
                rev.append((u, w, k) if w == v else (w, u, k))
            continue
        (*_, f), new = min(ranked)
        used[f] = True
        stack.append((table.other(f, v), f, new))
    return rev[::-1]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(g=_small_work_graphs(), data=st.data())
def test_back_propagation_is_the_plain_ranking_rule(g, data):
    """The array walk (one numba kernel, caches shared through one geometry) returns the
    plain statement's circuit and leaves the rng where its one draw per ranked edge does,
    for random sequences, modes, orientations and continuities."""
    t, cycles, hier = _one_level(g)
    # The components' segments, and any edge as a bridge of its own.
    segments = [s for c in hierarchical_components(None, cycles, hier, table=t)
                for s in c.segments] + [_segment(t, "bridge", i, 1 << i) for i in range(len(t))]
    geometry = bp_module.EdgeGeometry.of(t)
    for _ in range(data.draw(st.integers(1, 3))):
        # Segments left out, or twice (their edges then stand in several).
        seq = data.draw(st.lists(st.sampled_from(segments), max_size=len(segments) + 2)
                        if segments else st.just([]))
        mode = data.draw(st.sampled_from(BpMode))
        orientation = data.draw(st.none() | st.lists(st.sampled_from([-1, 1]),
                                                     min_size=len(seq), max_size=len(seq)))
        # All, half or a third of the ordered pairs discontinuous, deterministically.
        salt = data.draw(st.none() | st.tuples(st.integers(0, 2**16), st.integers(1, 3)))
        continuity = None if salt is None else (lambda a, b, x=salt: hash((a, b, x[0])) % x[1] != 0)
        seed = data.draw(st.none() | st.integers(0, 2**32))
        for first in (False, True):
            rngs = [None if seed is None else np.random.default_rng(seed) for _ in range(2)]
            tour = back_propagate(None, t, seq, mode=mode, continuity=continuity,
                                  continuity_first=first, orientation=orientation, rng=rngs[0],
                                  geometry=geometry)
            assert tour == _plain_back_propagation(t, seq, mode, continuity, first, orientation,
                                                   rngs[1])
            if seed is not None:
                assert rngs[0].bit_generator.state == rngs[1].bit_generator.state


# ------------------------------------------------- the baselines' plans as candidates

def _objective(prob, robots) -> float:
    robot, alpha = prob.scenario.robot, prob.scenario.team.alpha
    return sum(r.length for r in robots) + alpha * max(r.duration(robot) for r in robots)


def _baselines_map(seed: int, density: float, n_robots: int, dist: str):
    """A map of ``benchmarks/bench_hcmr_stress.py baselines`` (the paper's site)."""
    ws = Scenario.rectangle(4.7, 4.5)
    net = generate_crack_network(ws, density=density, distribution=dist, rng=seed)
    return prepare(Scenario(workspace=ws, cracks=net, team=TeamParams(n_robots=n_robots)))


def test_plan_hcmr_keeps_a_better_baseline_plan():
    """Map 9 of the 200 (density 20, N = 2, Gaussian): mGreedy's plan beats HCMR's own
    tours by 0.3 %; HCMR returns it, priced by its objective, and is then no worse than
    G-mSCC or mGreedy run alone with the same seed."""
    from doublecover.routing import get_planner
    from doublecover.routing.hcmr import BASELINE_CANDIDATES

    prob = _baselines_map(9, 20, 2, "gaussian").problem
    res = plan_hcmr(prob, np.random.default_rng(0))
    own = plan_hcmr(prob, np.random.default_rng(0), include_baselines=False)
    assert res.info["chosen_baseline"] == "mgreedy"
    assert own.info["chosen_baseline"] is None
    assert _objective(prob, res.robots) < _objective(prob, own.robots) * (1 - 1e-9)
    assert res.info["hcmr_objective_m"] == pytest.approx(_objective(prob, own.robots), rel=1e-12)
    assert res.info["objective_m"] == pytest.approx(_objective(prob, res.robots), rel=1e-12)
    for name in ("g-mscc", *BASELINE_CANDIDATES):
        alone = get_planner(name)(prob, np.random.default_rng(0))
        assert _objective(prob, res.robots) <= _objective(prob, alone.robots) * (1 + 1e-9)
    mg = get_planner("mgreedy")(prob, np.random.default_rng(0))
    assert [r.xy().tolist() for r in res.robots] == [r.xy().tolist() for r in mg.robots]


def test_a_baseline_plan_chosen_by_hcmr_passes_the_checker():
    from checkers import assert_plan_ok
    from doublecover.pipeline import plan

    sc = _baselines_map(9, 20, 2, "gaussian").problem.scenario
    p = plan(sc, planner="hcmr", seed=0)
    assert p.info["chosen_baseline"] == "mgreedy"
    assert_plan_ok(p, seed_replan=lambda: plan(sc, planner="hcmr", seed=0))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), density=st.floats(20, 45), n_robots=st.integers(1, 3),
       dist=st.sampled_from(["uniform", "gaussian"]))
def test_hcmr_is_never_worse_than_a_baseline(seed, density, n_robots, dist):
    from doublecover.routing import get_planner
    from doublecover.routing.hcmr import BASELINE_CANDIDATES

    ws = Scenario.rectangle(2.4, 2.0)
    net = generate_crack_network(ws, density=density, distribution=dist, rng=seed)
    prob = prepare(Scenario(workspace=ws, cracks=net, team=TeamParams(n_robots=n_robots))).problem
    res = plan_hcmr(prob, np.random.default_rng(seed))
    for name in ("g-mscc", *BASELINE_CANDIDATES):
        alone = get_planner(name)(prob, np.random.default_rng(seed))
        assert _objective(prob, res.robots) <= _objective(prob, alone.robots) * (1 + 1e-9)
