"""Invariants of the lawnmower baseline, on generated maps and on every shared map.

Coverage (each robot's own footprint covers its own strip), filling, every
crack edge serviced exactly once on its shared service segment, paths
continuous and inside W, time-balanced strips, determinism, start poses,
and the pieces it is built from (lanes, crack trails, the order search).
"""

from __future__ import annotations

import itertools
import math
from collections import Counter

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from doublecover.cracks.generator import generate_crack_network
from doublecover.graphs import CRACK
from doublecover.pipeline import plan, prepare
from doublecover.routing.baselines import vertical_strip
from doublecover.routing.lawnmower import (
    Piece,
    crack_trails,
    order_pieces,
    service_footprints,
    strip_lanes,
)
from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.trajectory import Mode, Plan, Segment
from shared_maps import crackmap_paths
from strategies import WORKSPACE, crack_networks

#: Strips are balanced on planned time, but a strip's time moves in steps: a
#: whole lane (a band more or less) or a whole crack edge (it changes owner at
#: its midpoint).  So no robot may be slower than the team's mean by more than
#: one full-height lane, its hop and the longest crack edge; on the Table I
#: maps (N = 3) the strips are within 20 % of each other.
TABLE1_MAX_RATIO = 1.2


def _scenario(seed: int, *, density: float = 80, dist: str = "uniform", n: int = 3,
              workspace: Polygon = WORKSPACE) -> Scenario:
    cracks = generate_crack_network(workspace, density=density, distribution=dist,  # type: ignore[arg-type]
                                    rng=seed)
    return Scenario(workspace=workspace, cracks=cracks, team=TeamParams(n_robots=n),
                    name=f"g{seed}")


def _geometry(xy: np.ndarray) -> shapely.Geometry:
    return LineString(xy) if np.any(xy[0] != xy[-1]) or len(xy) > 2 else Point(xy[0])


def check_lawnmower(p: Plan, prep, *, own_strips: bool = True) -> None:
    """Every invariant of a lawnmower plan (``own_strips``: robot i drives strip i)."""
    m = p.metrics
    sc = p.scenario
    problem = prep.problem
    assert len(p.robots) == sc.team.n_robots
    assert m["sensor_coverage"] >= 0.999, m["sensor_coverage"]
    if len(sc.cracks.polylines):
        assert m["filling_coverage"] == pytest.approx(1.0, abs=1e-9)
    # Every crack edge exactly once, by one robot, on the shared service segment.
    cg = problem.crack_graph
    crack_of = {d["id"]: d["crack"] for _, _, d in problem.graphs.sim.edges(data=True)
                if d["kind"] == CRACK}
    served = Counter(s.edge for r in p.robots for s in r.segments if s.mode is Mode.SERVICE)
    assert served == Counter(crack_of.keys())
    for r in p.robots:
        for s in r.segments:
            if s.mode is Mode.SERVICE:
                e = cg.edges[crack_of[s.edge]]
                ends = {tuple(s.xy[0]), tuple(s.xy[-1])}
                assert ends == {tuple(cg.nodes[e.u]), tuple(cg.nodes[e.v])}
                assert s.crack is not None and len(s.crack) == len(e.crack)
    # Continuous, and inside W.
    grown = sc.workspace.buffer(1e-7)
    for r in p.robots:
        for a, b in itertools.pairwise(r.segments):
            np.testing.assert_allclose(a.xy[-1], b.xy[0], atol=1e-9)
        assert all(grown.covers(_geometry(s.xy)) for s in r.segments)
    assert m["lower_bound_path_m"] <= m["total_path_length_m"] + 1e-9
    assert m["lower_bound_time_s"] <= m["task_time_s"] + 1e-9
    # Balanced strips, and each covered by its own robot alone.
    info = p.info
    borders = info["strip_borders_m"]
    shared = info["strips"] == "one strip shared by the team"
    assert len(borders) == (2 if shared else sc.team.n_robots + 1)
    assert all(a <= b for a, b in itertools.pairwise(borders))
    busy = [t for t in info["strip_times_s"] if t > 0]
    robot = sc.robot
    x0, y0, x1, y1 = sc.workspace.bounds
    edge = max((np.linalg.norm(cg.nodes[e.v] - cg.nodes[e.u]) for e in cg.edges), default=0.0)
    step = (y1 - y0 + 4 * robot.r) / robot.v_e + edge / robot.v_s
    assert max(busy) <= sum(busy) / len(busy) + step, info["strip_times_s"]
    if shared:
        # The robots drive shares of one route over the site: together they sense it.
        assert sc.team.n_robots > 1 and info["objective_m"] < info["strips_objective_m"]
        assert info["strip_times_s"] == [r.duration(robot) for r in p.robots]
        strip = vertical_strip(sc.workspace, *borders)
        seen = shapely.union_all([_geometry(r.xy()).buffer(robot.r, quad_segs=16)
                                  for r in p.robots if r.segments])
        assert strip.difference(seen).area <= 1e-6 * strip.area
        assert all(u <= 1e-6 * sc.workspace.area for u in info["strip_uncovered_m2"])
    elif own_strips and sc.start_poses is None:
        for r, a, b, t in zip(p.robots, borders[:-1], borders[1:], info["strip_times_s"],
                              strict=True):
            assert r.duration(sc.robot) == pytest.approx(t, rel=1e-9)
            strip = vertical_strip(sc.workspace, a, b)
            if not r.segments:
                assert strip.is_empty or strip.area <= 1e-9
                continue
            seen = _geometry(r.xy()).buffer(sc.robot.r, quad_segs=16)
            assert strip.difference(seen).area <= 1e-6 * strip.area
        assert all(u <= 1e-6 * sc.workspace.area for u in info["strip_uncovered_m2"])


def _plan(sc: Scenario, seed: int = 0) -> tuple[Plan, object]:
    prep = prepare(sc)
    return plan(sc, planner="lawnmower", seed=seed, prepared=prep), prep


# ----------------------------------------------------------------- whole plans

@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cracks=crack_networks(), n=st.integers(1, 4))
def test_invariants_on_generated_maps(cracks, n):
    sc = Scenario(workspace=WORKSPACE, cracks=cracks, team=TeamParams(n_robots=n))
    check_lawnmower(*_plan(sc))


@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("seed,dist,density", [(1, "uniform", 100), (2, "gaussian", 80)])
def test_invariants_by_team_size(seed, dist, density, n):
    check_lawnmower(*_plan(_scenario(seed, density=density, dist=dist, n=n)))


def test_deterministic_for_a_seed():
    sc = _scenario(3)
    prep = prepare(sc)
    a = plan(sc, planner="lawnmower", seed=5, prepared=prep)
    b = plan(sc, planner="lawnmower", seed=5, prepared=prepare(sc))
    assert a.to_json() == b.to_json()


@pytest.mark.parametrize("ws", [
    Polygon([(0, 0), (4, 0), (4, 1.5), (1.5, 1.5), (1.5, 4), (0, 4)]),
    Polygon([(0, 0), (3.5, 0.5), (2.6, 3.2), (0.2, 2.4)]),
    Polygon([(0, 0), (4.5, 0), (4.5, 3), (2.4, 3), (2.4, 1.2), (2.0, 1.2), (2.0, 3), (0, 3)]),
], ids=["L-shape", "quadrilateral", "U-shape"])
@pytest.mark.parametrize("n", [1, 3])
def test_non_convex_and_slanted_sites(ws, n):
    # Cracks inside the site, some crossing the strip borders.
    cracks = CrackNetwork.from_lists([
        [(0.3, 0.3), (1.2, 0.9), (2.2, 0.5), (3.4, 0.8)],
        [(0.5, 1.2), (0.9, 2.0), (1.2, 2.6)],
        [(0.7, 0.4), (0.6, 1.0)],
    ])
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n))
    check_lawnmower(*_plan(sc))


def test_many_robots_share_one_strip():
    # Twelve robots on the paper's 4.7 m site: strips 0.39 m wide, narrower than the
    # 0.45 m band one lane needs, would each drive a whole lane.  The team shares one
    # route over the site instead, cut by the split: cheaper on the objective.
    sc = _scenario(4, n=12)
    p, prep = _plan(sc)
    check_lawnmower(p, prep)
    assert p.info["strips"] == "one strip shared by the team"
    assert p.info["objective_m"] < p.info["strips_objective_m"]
    one = plan(sc.replace(team=TeamParams(n_robots=1)), planner="lawnmower", seed=0,
               prepared=prep)
    # Sharing one route drops moves between the shares and adds none.
    assert p.metrics["total_path_length_m"] <= one.metrics["total_path_length_m"] + 1e-9
    # The strips stay an alternative for the deconfliction, built as ranked.
    from doublecover.routing import get_planner

    res = get_planner("lawnmower")(prep.problem, np.random.default_rng(0))
    (alt,) = res.alternatives
    built = alt.build()
    assert alt.name == "strips" and built.info["strips"] == "time-balanced vertical strips"
    assert built.info["objective_m"] == alt.objective == p.info["strips_objective_m"]
    assert len(built.robots) == 12 and not built.alternatives


def test_route_chain_is_the_route_closed():
    from doublecover.routing.chain import CONNECTION, HOP
    from doublecover.routing.lawnmower.strips import _StripRoutes

    sc = _scenario(6)
    prep = prepare(sc)
    routes = _StripRoutes(prep.problem)
    whole = routes.plan_one(0.0, 4.7)
    chain = whole.chain(routes.moves)
    assert chain is not None and len(chain.joints) == len(chain.works)
    # Works and non-empty joints, interleaved, are the route; the last joint closes it.
    driven = [seg for w, j in zip(chain.works, chain.joints[:-1], strict=False)
              for seg in (w, j) if seg.length > 0.0 or seg is w] + [chain.works[-1]]
    assert len(driven) == len(whole.segments)
    for a, b in zip(driven, whole.segments, strict=True):
        assert a.mode is b.mode and np.array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(chain.joints[-1].xy[0], whole.segments[-1].xy[-1])
    np.testing.assert_array_equal(chain.joints[-1].xy[-1], whole.segments[0].xy[0])
    assert chain.length == pytest.approx(whole.length + chain.joints[-1].length, rel=1e-12)
    kinds = {k for k, j in zip(chain.joint_kinds, chain.joints, strict=True) if j.length > 0}
    assert kinds <= {HOP, CONNECTION} and HOP in kinds
    assert [w.mode for w in chain.works].count(Mode.SERVICE) == len(prep.problem.crack_graph.edges)


def test_start_poses_are_used():
    starts = np.array([[0.1, 0.1, 0.0], [4.6, 0.1, 0.0], [2.3, 4.4, 0.0]])
    sc = _scenario(5).replace(start_poses=starts)
    p, prep = _plan(sc)
    check_lawnmower(p, prep)
    firsts = sorted(tuple(np.round(r.segments[0].xy[0], 9)) for r in p.robots)
    assert firsts == sorted(tuple(np.round(s[:2], 9)) for s in starts)


def test_one_short_crack_is_a_plain_lawnmower():
    cracks = CrackNetwork.from_lists([[(1.4, 1.0), (1.6, 1.05)]])
    sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0), cracks=cracks,
                  team=TeamParams(n_robots=2))
    p, prep = _plan(sc)
    check_lawnmower(p, prep)
    # 3 m / 2 h_max = 6.7 bands: seven lanes at the least, eight with a border between.
    assert p.info["n_lanes"] in (7, 8)


def test_registered_and_in_the_bench_defaults():
    from doublecover.bench.paper import PLANNER_NAMES
    from doublecover.bench.runner import paper_planners
    from doublecover.plotting.bench import PLANNER_COLOURS
    from doublecover.routing import planner_names

    assert "lawnmower" in planner_names()
    assert "lawnmower" in paper_planners()
    assert PLANNER_NAMES["lawnmower"] == "lawnmower (practitioner)"
    assert PLANNER_COLOURS["lawnmower"] not in {
        c for k, c in PLANNER_COLOURS.items() if k != "lawnmower"}


# ----------------------------------------------------------------- building blocks

@settings(max_examples=40, deadline=None)
@given(x0=st.floats(0.0, 2.0), width=st.floats(0.05, 2.5),
       segs=st.lists(st.tuples(st.floats(0, 4.7), st.floats(0, 4.5), st.floats(0, 4.7),
                               st.floats(0, 4.5)), max_size=6))
def test_strip_lanes_cover_what_service_does_not(x0, width, segs):
    r = 0.236
    strip = vertical_strip(WORKSPACE, x0, min(x0 + width, 4.7))
    service = [np.array([[a, b], [c, d]]) for a, b, c, d in segs]
    sensed, reach = (map(shapely.union_all, service_footprints(service, r)) if service
                     else (Polygon(), Polygon()))
    lanes = strip_lanes(strip, sensed, reach, r=r, workspace=WORKSPACE)
    seen = [_geometry(ln) for ln in lanes] + [_geometry(s) for s in service]
    cover = shapely.union_all(shapely.buffer(np.array(seen, dtype=object), r, quad_segs=16))
    assert strip.difference(cover).area <= 1e-9 * strip.area
    assert all(WORKSPACE.covers(_geometry(ln)) for ln in lanes)
    # Lanes run along y, inside the strip's x-range, spaced at most 2 h_max apart.
    xs = sorted({float(ln[0, 0]) for ln in lanes})
    assert all(ln[0, 0] == ln[1, 0] and ln[0, 1] <= ln[1, 1] for ln in lanes)
    assert all(strip.bounds[0] <= x <= strip.bounds[2] for x in xs)


def test_strip_lanes_drop_what_a_crack_senses():
    r = 0.236
    site = box(0, 0, 1.0, 4.0)
    bare = strip_lanes(site, Polygon(), Polygon(), r=r, workspace=site)
    # Three bands of 1/3 m; a crack at x = 0.17 senses all of the first.
    crack = [np.array([[0.17, 0.0], [0.17, 4.0]])]
    sensed, reach = map(shapely.union_all, service_footprints(crack, r))
    cut = strip_lanes(site, sensed, reach, r=r, workspace=site)
    assert len(bare) == 3 and len(cut) == 2
    assert min(float(ln[0, 0]) for ln in cut) > 0.34


@settings(max_examples=30, deadline=None)
@given(cracks=crack_networks(), x0=st.floats(0, 2.5), width=st.floats(0.3, 4.7))
def test_crack_trails_service_each_edge_once(cracks, x0, width):
    sc = Scenario(workspace=WORKSPACE, cracks=cracks)
    problem = prepare(sc).problem
    cg = problem.crack_graph
    mids = np.array([0.5 * (cg.nodes[e.u, 0] + cg.nodes[e.v, 0]) for e in cg.edges])
    edges = [int(k) for k in np.flatnonzero((mids >= x0) & (mids < x0 + width))]
    trails = crack_trails(problem, edges)
    sim_id = {d["crack"]: d["id"] for _, _, d in problem.graphs.sim.edges(data=True)
              if d["kind"] == CRACK}
    served = Counter(s.edge for t in trails for s in t.segments)
    assert served == Counter(sim_id[k] for k in edges)
    for t in trails:
        for a, b in itertools.pairwise(t.segments):
            np.testing.assert_allclose(a.xy[-1], b.xy[0])
        if t.closed:
            np.testing.assert_allclose(t.start, t.end)
    # The fewest trails: one per matched pair of odd vertices, one per even component.
    g = nx.MultiGraph()
    g.add_edges_from((cg.edges[k].u, cg.edges[k].v) for k in edges)
    odd = sum(1 for _, d in g.degree() if d % 2)
    even = sum(1 for c in nx.connected_components(g)
               if all(g.degree(v) % 2 == 0 for v in c))
    assert len(trails) == odd // 2 + even


def _lane(x: float, lo: float, hi: float) -> Piece:
    return Piece((Segment(Mode.EXPLORE, np.array([[x, lo], [x, hi]])),), lane_x=x)


def _cost(pieces, D, order, rev) -> float:
    ends = [(2 * i + 1 - r, 2 * i + r) for i, r in zip(order, rev, strict=True)]
    return float(sum(D[a[0], b[1]] for a, b in itertools.pairwise(ends)))


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(0, 4), st.floats(0, 4), st.floats(0, 4),
                              st.floats(0, 4)), min_size=1, max_size=6))
def test_order_is_a_permutation_no_worse_than_its_starts_and_near_optimal(pts):
    pieces = [Piece((Segment(Mode.SERVICE, np.array([[a, b], [c, d]])),)) for a, b, c, d in pts]
    ends = np.array([p for pc in pieces for p in (pc.start, pc.end)])
    D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    order, rev = order_pieces(pieces, D)
    assert sorted(order.tolist()) == list(range(len(pieces)))
    cost = _cost(pieces, D, order, rev)
    best = math.inf
    n = len(pieces)
    for perm in itertools.permutations(range(n)):
        for flips in itertools.product((0, 1), repeat=n):
            best = min(best, _cost(pieces, D, perm, flips))
    assert cost <= best * 1.25 + 1e-9


def test_order_sweeps_parallel_lanes_in_boustrophedon():
    lanes = [_lane(x, 0.0, 3.0) for x in (1.2, 0.0, 0.8, 0.4, 1.6)]
    ends = np.array([p for pc in lanes for p in (pc.start, pc.end)])
    D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    order, rev = order_pieces(lanes, D)
    assert _cost(lanes, D, order, rev) == pytest.approx(4 * 0.4)


# ----------------------------------------------------------------- shared maps

#: A session's hand-made lawnmower (N = 3) on the Table I maps: path [m].
HAND_MADE_PATH = {"U80": 69.2, "U100": 78.0, "G80": 65.1, "G100": 67.2}


def _shared_scenario(path, n: int = 3) -> Scenario:
    from doublecover.cracks.io import load_crack_map

    cracks, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    return Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n), name=path.stem)


@pytest.mark.shared_data
@pytest.mark.parametrize("label", sorted(HAND_MADE_PATH))
def test_table1_maps_beat_the_hand_made_lawnmower(crackmaps_dir, label):
    from doublecover.bench.suites import TABLE1_MAPS

    p, prep = _plan(_shared_scenario(crackmaps_dir / TABLE1_MAPS[label]))
    check_lawnmower(p, prep)
    assert p.metrics["total_path_length_m"] <= HAND_MADE_PATH[label]
    assert p.info["strip_time_ratio"] <= TABLE1_MAX_RATIO


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("path", crackmap_paths(), ids=lambda p: p.stem)
def test_invariants_on_every_shared_map(path):
    sc = _shared_scenario(path)
    for n in (3, 1):
        s = sc.replace(team=TeamParams(n_robots=n))
        check_lawnmower(*_plan(s))
