"""Invariants of the min-# simplification and of the crack graph G_c."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from doublecover.cracks.graph import SAFETY, branch_curvature, build_crack_graph
from doublecover.cracks.simplify import min_node_cover, min_node_covers, shortcut_is_valid
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork
from strategies import crack_networks, small_polylines, smooth_polylines

A = 0.069
KAPPA = 8.0


def brute_force_min_nodes(xy: np.ndarray, tol: float) -> int:
    """Fewest nodes of a valid simplification, by enumerating vertex subsets."""
    k = len(xy)
    for m in range(k - 1):
        for sub in itertools.combinations(range(1, k - 1), m):
            idx = (0, *sub, k - 1)
            if all(shortcut_is_valid(xy, idx[t], idx[t + 1], tol) for t in range(len(idx) - 1)):
                return len(idx)
    return k


def _hausdorff_ok(xy: np.ndarray, idx: np.ndarray, tol: float) -> None:
    for i, j in itertools.pairwise(idx.tolist()):
        seg = LineString([xy[i], xy[j]]) if not np.array_equal(xy[i], xy[j]) else None
        piece = xy[i:j + 1]
        if seg is None:
            assert np.hypot(*(piece - xy[i]).T).max() <= tol
            continue
        assert LineString(piece).hausdorff_distance(seg) <= tol * (1 + 1e-9)


@settings(max_examples=150, deadline=None)
@given(xy=small_polylines(), tol=st.floats(0.05, 1.5))
def test_min_node_cover_is_optimal(xy: np.ndarray, tol: float) -> None:
    idx = min_node_cover(xy, tol)
    assert idx[0] == 0 and idx[-1] == len(xy) - 1 and np.all(np.diff(idx) > 0)
    assert all(shortcut_is_valid(xy, i, j, tol) for i, j in itertools.pairwise(idx.tolist()))
    assert len(idx) == brute_force_min_nodes(xy, tol)


@settings(max_examples=40, deadline=None)
@given(xy=smooth_polylines(), tol=st.floats(0.01, 0.2))
def test_min_node_cover_hausdorff(xy: np.ndarray, tol: float) -> None:
    idx = min_node_cover(xy, tol)
    _hausdorff_ok(xy, idx, tol)


@settings(max_examples=30, deadline=None)
@given(lines=st.lists(smooth_polylines(), min_size=1, max_size=6), tol=st.floats(0.01, 0.2))
def test_the_threaded_covers_are_each_polyline_s_own(lines: list[np.ndarray], tol: float) -> None:
    # threaded_vertices=0: on a thread pool whatever the size (the machine has >= 2 cores
    # in CI; on one core this is the serial path, equal by construction).
    got = min_node_covers(lines, tol, threaded_vertices=0)
    assert len(got) == len(lines)
    for xy, idx in zip(lines, got, strict=True):
        assert np.array_equal(idx, min_node_cover(xy, tol))


def test_min_node_cover_straight_and_closed() -> None:
    line = np.column_stack((np.linspace(0, 1, 50), np.zeros(50)))
    assert min_node_cover(line, 0.01).tolist() == [0, 49]
    t = np.linspace(0, 2 * np.pi, 41)
    circle = np.column_stack((np.cos(t), np.sin(t)))
    idx = min_node_cover(circle, 0.05)
    _hausdorff_ok(circle, idx, 0.05)
    # A chord of a unit circle with sagitta <= 0.05 spans ~0.64 rad: >= 10 edges.
    assert len(idx) - 1 >= 10


def test_min_node_cover_of_a_long_pixel_polyline() -> None:
    # 2000 staircase pixels, the shape of a traced skeleton (its timing,
    # numba compilation apart, is benchmarks/bench_cracks.py's job).
    t = np.linspace(0, 6, 2000)
    xy = np.round(np.column_stack((300 * t, 200 * np.sin(t)))) * 0.00154
    idx = min_node_cover(xy, A)
    assert idx[0] == 0 and idx[-1] == len(xy) - 1
    assert np.all(np.diff(idx) > 0)
    _hausdorff_ok(xy, idx, A)


def _check_graph(net: CrackNetwork, g) -> None:  # noqa: ANN001
    deg = g.degrees()
    # Intervals: start/end at their nodes, partition each branch (length kept).
    per_branch: dict[int, float] = {}
    for e in g.edges:
        assert np.allclose(e.crack[0], g.nodes[e.u]) and np.allclose(e.crack[-1], g.nodes[e.v])
        per_branch[e.branch] = per_branch.get(e.branch, 0.0) + e.crack_length
        seg = g.segment(e)
        d = shapely.distance(seg, shapely.points(e.crack))
        assert d.max() <= A, "crack vertex farther than a from its service segment"
        if seg.length > 0:
            assert LineString(e.crack).hausdorff_distance(seg) <= A
    for bi, b in enumerate(g.branches):
        blen = float(np.hypot(*np.diff(b, axis=0).T).sum())
        assert per_branch[bi] == pytest.approx(blen, rel=1e-12, abs=1e-12)
    assert g.crack_length == pytest.approx(net.length, rel=1e-9)
    # Every crack point lies in some edge's interval.
    intervals = shapely.union_all([LineString(e.crack) for e in g.edges]).buffer(1e-7)
    for pl in net.polylines:
        assert shapely.contains_xy(intervals, pl[:, 0], pl[:, 1]).all()
    # V_m: branch ends and junctions, and every other node has degree 2.
    vm = set(g.endpoints)
    assert vm == {i for i in range(len(g.nodes))
                  if any(np.array_equal(g.nodes[i], b[0]) or np.array_equal(g.nodes[i], b[-1])
                         for b in g.branches)}
    for i in range(len(g.nodes)):
        if i not in vm:
            assert deg[i] == 2
    assert all(deg[i] != 2 or _is_loop_node(g, i) for i in vm)


def _is_loop_node(g, i: int) -> bool:  # noqa: ANN001
    return any(np.allclose(b[0], g.nodes[i]) and np.allclose(b[-1], g.nodes[i]) for b in g.branches)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(net=crack_networks())
def test_graph_invariants_random(net: CrackNetwork) -> None:
    g = build_crack_graph(net, a=A, kappa_max=KAPPA)
    _check_graph(net, g)
    again = build_crack_graph(net, a=A, kappa_max=KAPPA)
    assert np.array_equal(g.nodes, again.nodes)
    assert [(e.u, e.v) for e in g.edges] == [(e.u, e.v) for e in again.edges]


def test_crossing_becomes_degree_four_junction() -> None:
    net = CrackNetwork.from_lists([[(0, 1), (2, 1)], [(1, 0), (1, 2)]])
    g = build_crack_graph(net, a=A, kappa_max=KAPPA)
    _check_graph(net, g)
    deg = g.degrees()
    centre = [i for i in g.endpoints if np.allclose(g.nodes[i], (1, 1))]
    assert len(centre) == 1 and deg[centre[0]] == 4
    assert sorted(deg[list(g.endpoints)].tolist()) == [1, 1, 1, 1, 4]
    assert len(g.branches) == 4


def test_t_junction_and_degree2_chain_merge() -> None:
    # Two collinear pieces meeting end to end merge into one branch; the
    # third crack ends on the first one's interior (a T).
    net = CrackNetwork.from_lists([[(0, 0), (1, 0)], [(1, 0), (2, 0)], [(0.5, 0), (0.5, 1)]])
    g = build_crack_graph(net, a=A, kappa_max=KAPPA)
    _check_graph(net, g)
    assert len(g.branches) == 3
    assert sorted(g.degrees()[list(g.endpoints)].tolist()) == [1, 1, 1, 3]


def test_closed_loop_is_rooted_deterministically() -> None:
    t = np.linspace(0, 2 * np.pi, 60)
    ring = np.column_stack((2 + 0.5 * np.cos(t), 2 + 0.5 * np.sin(t)))
    ring[-1] = ring[0]
    g1 = build_crack_graph(CrackNetwork((ring,)), a=A, kappa_max=KAPPA)
    rolled = np.roll(ring[:-1], 17, axis=0)[::-1]
    g2 = build_crack_graph(CrackNetwork((np.vstack((rolled, rolled[:1])),)), a=A,
                           kappa_max=KAPPA)
    assert len(g1.branches) == 1 and len(g1.endpoints) == 1
    assert np.allclose(g1.branches[0][0], g1.branches[0][-1])
    assert np.array_equal(g1.nodes[list(g1.endpoints)], g2.nodes[list(g2.endpoints)])
    assert g1.degrees()[next(iter(g1.endpoints))] == 2
    _check_graph(CrackNetwork((ring,)), g1)


def test_self_overlap_rejected() -> None:
    back = CrackNetwork.from_lists([[(0, 0), (2, 0), (1, 0), (1, 1)]])
    with pytest.raises(InvalidScenarioError, match=r"crack 0 overlaps itself near \(1\.000"):
        build_crack_graph(back, a=A, kappa_max=KAPPA)
    two = CrackNetwork.from_lists([[(0, 0), (2, 0)], [(1, 1), (1, 0.5)], [(1.5, 0), (3, 0)]])
    with pytest.raises(InvalidScenarioError, match=r"cracks 0 and 2 overlap collinearly"):
        build_crack_graph(two, a=A, kappa_max=KAPPA)


def test_kappa_a_limit() -> None:
    net = CrackNetwork.from_lists([[(0, 0), (1, 0)]])
    with pytest.raises(InvalidScenarioError, match="exceeds 0.6"):
        build_crack_graph(net, a=0.1, kappa_max=6.1)
    build_crack_graph(net, a=0.1, kappa_max=6.0)  # exactly at the limit is allowed
    with pytest.raises(InvalidScenarioError):
        build_crack_graph(net, a=-0.1, kappa_max=1.0)


def test_curvature_violations() -> None:
    t = np.linspace(0, np.pi, 300)
    tight = np.column_stack((1 + 0.1 * np.cos(t), 1 + 0.1 * np.sin(t)))  # kappa = 10
    wide = np.column_stack((3 + 0.5 * np.cos(t), 1 + 0.5 * np.sin(t)))  # kappa = 2
    g = build_crack_graph(CrackNetwork((tight, wide)), a=A, kappa_max=KAPPA)
    flagged = {tuple(np.round(g.branches[i][0], 3)) for i in g.curvature_violations}
    assert flagged == {tuple(np.round(tight[-1], 3))} or flagged == {tuple(np.round(tight[0], 3))}
    assert branch_curvature(tight, A) == pytest.approx(10.0, rel=0.02)
    # One-pixel noise on a straight skeleton does not trip the estimate.
    rng = np.random.default_rng(0)
    px = 0.00154
    x = np.arange(0, 1, px)
    noisy = np.column_stack((x, 1 + np.round(rng.normal(0, 0.7, len(x))) * px))
    assert branch_curvature(noisy, A) < 0.5 * KAPPA


def test_safety_factor_keeps_buffer_check() -> None:
    assert 0 < SAFETY < 1e-3
    xy = np.column_stack((np.linspace(0, 1, 11), [0, A, 0, A, 0, A, 0, A, 0, A, 0]))
    g = build_crack_graph(CrackNetwork((xy,)), a=A, kappa_max=KAPPA)
    for e in g.edges:
        cover = g.segment(e).buffer(A, quad_segs=64)
        assert cover.buffer(1e-12).contains(LineString(e.crack))


# ------------------------------------------------- non-convex sites: service inside W

_L_SITE = shapely.Polygon([(0, 0), (6.506, 0), (6.506, 2.455), (2.708, 2.455), (2.708, 7.494),
                           (0, 7.494)])


def _assert_inside_and_covering(g, ws: shapely.Polygon) -> None:
    segs = shapely.linestrings([g.nodes[[e.u, e.v]] for e in g.edges])
    assert np.all(shapely.covers(ws, segs))
    for e, seg in zip(g.edges, segs, strict=True):  # every crack point within a of its edge
        assert np.all(shapely.distance(seg, shapely.points(e.crack)) <= A)


def test_service_path_does_not_cut_a_reflex_corner() -> None:
    # Fuzz reproducer (boundary family, seed 2): a crack running round the
    # reflex corner (2.708, 2.455) 1-3 cm inside; all five planners left W.
    crack = [(2.694, 2.54), (2.69, 2.514), (2.679, 2.488), (2.689, 2.462), (2.702, 2.439),
             (2.727, 2.428), (2.753, 2.439), (2.779, 2.427), (2.805, 2.441)]
    net = CrackNetwork.from_lists([crack])
    blind = build_crack_graph(net, a=A, kappa_max=KAPPA)
    segs = shapely.linestrings([blind.nodes[[e.u, e.v]] for e in blind.edges])
    assert not np.all(shapely.covers(_L_SITE, segs))  # the corner is cut without W
    g = build_crack_graph(net, a=A, kappa_max=KAPPA, workspace=_L_SITE)
    _assert_inside_and_covering(g, _L_SITE)
    # Fewest nodes among the simplifications inside W: a brute force agrees.
    xy = np.asarray(crack, dtype=float)
    tol = A * (1 - SAFETY)
    best = next(len(idx) for m in range(len(xy) - 1)
                for sub in itertools.combinations(range(1, len(xy) - 1), m)
                for idx in [(0, *sub, len(xy) - 1)]
                if all(shortcut_is_valid(xy, i, j, tol)
                       and _L_SITE.covers(LineString([xy[i], xy[j]]))
                       for i, j in itertools.pairwise(idx)))
    assert len(g.nodes) == best


@settings(max_examples=60, deadline=None)
@given(r=st.floats(0.005, 0.06), start=st.floats(1.65, 3.5), sweep=st.floats(1.0, 4.5),
       jitter=st.integers(0, 2**16))
def test_arcs_round_a_reflex_corner_stay_inside(r: float, start: float, sweep: float,
                                                jitter: int) -> None:
    # An arc of radius r round the reflex corner through the site (the
    # corner's free directions are the angles in (pi/2, 2 pi)), pixel noise.
    corner = np.array([2.708, 2.455])
    t = np.linspace(start, min(start + sweep, 2 * math.pi - 0.1), 40)
    xy = corner + r * np.column_stack((np.cos(t), np.sin(t)))
    xy += np.random.default_rng(jitter).normal(0.0, 2e-4, xy.shape)
    if not _L_SITE.covers(LineString(xy)):
        return  # the noise pushed the crack itself out of W
    g = build_crack_graph(CrackNetwork((xy,)), a=A, kappa_max=KAPPA, workspace=_L_SITE)
    _assert_inside_and_covering(g, _L_SITE)


def test_admissible_everything_is_the_all_candidate_optimum() -> None:
    rng = np.random.default_rng(7)
    xy = np.cumsum(rng.normal(0, 0.02, (60, 2)), axis=0)
    free = min_node_cover(xy, 0.05, admissible=lambda p, q: np.ones(len(p), dtype=bool))
    assert np.array_equal(free, min_node_cover(xy, 0.05, candidates_per_tol=np.inf))
    # Only the polyline's own edges allowed: every vertex is a node.
    own = min_node_cover(xy, 0.05, admissible=lambda p, q: np.zeros(len(p), dtype=bool))
    assert own.tolist() == list(range(len(xy)))


# ------------------------------------------------- near-coincident cracks

def test_a_crack_drawn_twice_is_refused() -> None:
    # Fuzz / Hypothesis reproducer: two cracks 7 nm apart over 3 cm.
    a = np.array([[2.98002376, 1.23706154], [2.93103539, 1.19824931], [2.88295045, 1.15832327],
                  [2.83052751, 1.12429261], [2.78095747, 1.08622608]])
    b = np.array([[2.98002376, 1.23706154], [2.95552957, 1.21765543], [2.93125965, 1.19796956],
                  [2.90587865, 1.17973861], [2.88123834, 1.16051837]])
    with pytest.raises(InvalidScenarioError, match=r"cracks 0 and 1 run within 1e-06 m of each "
                                                   r"other for 3\.1 cm .*drawn twice"):
        build_crack_graph(CrackNetwork((a, b)), a=A, kappa_max=KAPPA)
    # 5 cm apart, or meeting at a shallow 1 degree angle: both kept whole.
    apart = CrackNetwork((a, b + [0.0, 0.05]))
    assert build_crack_graph(apart, a=A, kappa_max=KAPPA).crack_length == pytest.approx(
        apart.length)
    t = math.radians(1.0)
    fork = CrackNetwork.from_lists([[(0, 0), (1, 0)], [(0, 0), (math.cos(t), math.sin(t))]])
    assert build_crack_graph(fork, a=A, kappa_max=KAPPA).crack_length == pytest.approx(2.0)


@settings(max_examples=40, deadline=None)
@given(xy=smooth_polylines(), offset=st.floats(1e-9, 9e-7), angle=st.floats(0, 2 * math.pi))
def test_any_crack_drawn_twice_within_a_micrometre_is_refused(xy: np.ndarray, offset: float,
                                                             angle: float) -> None:
    if LineString(xy).length <= 2e-3:
        return
    twin = xy + offset * np.array([math.cos(angle), math.sin(angle)])
    with pytest.raises(InvalidScenarioError, match="drawn twice|overlap"):
        build_crack_graph(CrackNetwork((xy, twin)), a=A, kappa_max=KAPPA)
