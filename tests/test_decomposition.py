"""Invariants of stages 3-5: regions, boustrophedon cells, Reeb graph, lanes."""

from __future__ import annotations

import doctest
import itertools

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

import doublecover.decomposition as dec
from doublecover.decomposition import Decomposition, cell_sweep, decompose, sweep_length
from doublecover.decomposition.lanes import slice_of
from doublecover.decomposition.sweeps import cell_hops
from doublecover.errors import InvalidScenarioError

R = 0.236
RECT = box(0.0, 0.0, 4.7, 4.5)


# ---------------------------------------------------------------------------
# invariant checker


def reeb_graph(d: Decomposition) -> nx.MultiGraph:
    g = nx.MultiGraph()
    g.add_nodes_from(range(d.n_reeb_vertices))
    g.add_edges_from((a, b, {"cell": c}) for a, b, c in d.reeb_edges())
    return g


def cyclomatic(d: Decomposition) -> int:
    g = reeb_graph(d)
    return g.number_of_edges() - g.number_of_nodes() + nx.number_connected_components(g)


def is_x_monotone(poly: Polygon, n: int = 60) -> bool:
    """Every vertical line meets ``poly`` in at most one interval (tested on n x)."""
    x0, y0, x1, y1 = poly.bounds
    xs = np.linspace(x0, x1, n + 2)[1:-1]
    # Also probe the vertex abscissae themselves, where monotonicity breaks first.
    vx = np.unique(np.asarray(poly.exterior.coords)[:, 0])
    xs = np.concatenate([xs, vx[(vx > x0) & (vx < x1)]])
    lines = shapely.linestrings(
        np.stack(
            [
                np.column_stack([xs, np.full_like(xs, y0 - 1)]),
                np.column_stack([xs, np.full_like(xs, y1 + 1)]),
            ],
            axis=1,
        )
    )
    for cut in shapely.intersection(poly, lines):
        segs = (
            [
                p
                for p in shapely.get_parts(
                    shapely.line_merge(
                        shapely.union_all(
                            [q for q in shapely.get_parts(cut) if q.geom_type == "LineString"]
                        )
                    )
                )
                if p.length > 1e-9
            ]
            if not cut.is_empty
            else []
        )
        if len(segs) > 1:
            return False
    return True


def check_invariants(d: Decomposition, workspace: Polygon, r: float) -> None:
    free = d.free
    raw_free = workspace.difference(d.sensed)
    scale = max(workspace.area, 1e-12)
    # The snapped A_w differs from the exact one only by grid noise.
    assert abs(free.area - raw_free.area) <= 1e-6 * scale
    assert free.symmetric_difference(raw_free).area <= 1e-6 * scale
    assert d.sensed.difference(workspace).area <= 1e-9 * scale

    polys = [c.polygon for c in d.cells]
    assert [c.id for c in d.cells] == list(range(len(d.cells)))
    if free.is_empty:
        assert not polys
        return
    # Tiling: the cells' union is A_w and their areas add up (no overlap).
    total = sum(p.area for p in polys)
    assert abs(total - free.area) <= 1e-6 * free.area
    union = shapely.union_all(polys)
    assert union.symmetric_difference(free).area <= 1e-6 * free.area
    tree = shapely.STRtree(polys)
    a_idx, b_idx = tree.query(polys, predicate="intersects")
    for a, b in zip(a_idx, b_idx, strict=True):
        if a < b:
            assert polys[a].intersection(polys[b]).area <= 1e-12 * free.area

    pos = d.reeb_pos
    assert pos.shape == (d.n_reeb_vertices, 2)
    used = set()
    w_cover = workspace.buffer(1e-7)
    reach = shapely.union_all(
        [
            (LineString(ln) if ln[1, 1] > ln[0, 1] else Point(ln[0])).buffer(r, quad_segs=16)
            for c in d.cells
            for ln in c.lanes
        ]
    )
    for c in d.cells:
        p = c.polygon
        assert isinstance(p, Polygon) and p.is_valid and p.area > 0
        assert not p.interiors
        assert is_x_monotone(p), f"cell {c.id} is not x-monotone"
        x0, _, x1, _ = p.bounds
        # Reeb consistency: each cell is an edge from its x_min to its x_max vertex.
        assert abs(pos[c.left, 0] - x0) <= 1e-9
        assert abs(pos[c.right, 0] - x1) <= 1e-9
        assert c.left != c.right
        used.update((c.left, c.right))
        # Lanes: vertical, ordered by x, inside the cell (hence inside W) ...
        xs = [lane[0, 0] for lane in c.lanes]
        assert xs == sorted(xs)
        cell_cover = p.buffer(1e-7)
        for lane in c.lanes:
            assert lane.shape == (2, 2)
            assert lane[0, 0] == lane[1, 0] and lane[0, 1] <= lane[1, 1]
            g = LineString(lane) if lane[1, 1] > lane[0, 1] else Point(lane[0])
            assert cell_cover.covers(g) and w_cover.covers(g)
        # ... and every point of the cell is within r of a lane (its own, or
        # a neighbour's where lanes are shared).
        assert p.difference(reach).area <= 1e-6 * p.area + 1e-14, f"cell {c.id} not covered"
    assert used == set(range(d.n_reeb_vertices))


# ---------------------------------------------------------------------------
# known cases


def test_empty_crack_set_is_one_cell_two_vertices() -> None:
    d = decompose(RECT, [], r=R)
    check_invariants(d, RECT, R)
    assert len(d.cells) == 1 and d.n_reeb_vertices == 2
    assert d.sensed.is_empty
    np.testing.assert_allclose(d.reeb_pos, [[0.0, 2.25], [4.7, 2.25]])
    assert d.reeb_edges() == [(0, 1, 0)]


def test_one_hole_gives_four_cells_and_a_cycle() -> None:
    lines = [np.array([[2.0, 2.0], [2.6, 2.4]])]
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)
    assert len(d.cells) == 4
    assert cyclomatic(d) == 1 == d.cyclomatic_number()


def test_two_separated_holes_give_two_cycles() -> None:
    lines = [np.array([[1.0, 1.0], [1.5, 1.2]]), np.array([[3.2, 3.0], [3.5, 3.6]])]
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)
    assert cyclomatic(d) == 2
    assert len(d.free.interiors) == 2


def test_wall_spanning_the_height_gives_two_components() -> None:
    lines = [np.array([[2.3, -0.5], [2.4, 5.0]])]
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)
    assert d.free.geom_type == "MultiPolygon" and len(d.free.geoms) == 2
    assert nx.number_connected_components(reeb_graph(d)) == 2
    assert cyclomatic(d) == 0


def test_cracks_covering_everything_leave_no_cells() -> None:
    w = box(0, 0, 0.3, 0.3)
    d = decompose(w, [np.array([[0.15, 0.15]])], r=R)
    assert d.free.is_empty and d.cells == () and d.n_reeb_vertices == 0
    assert d.reeb_pos.shape == (0, 2)
    check_invariants(d, w, R)


def test_crack_touching_the_border() -> None:
    lines = [np.array([[0.0, 1.0], [1.2, 1.5]]), np.array([[4.7, 4.5], [4.0, 3.9]])]
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)
    # Bumps into the boundary are not holes.
    assert cyclomatic(d) == 0


def test_l_shaped_workspace() -> None:
    ell = Polygon([(0, 0), (3, 0), (3, 1.2), (1.3, 1.2), (1.3, 3), (0, 3)])
    d = decompose(ell, [], r=R)
    check_invariants(d, ell, R)
    # The L is x-monotone: one cell whose lanes still cover the step.
    assert len(d.cells) == 1
    d = decompose(ell, [np.array([[0.6, 1.8], [0.7, 2.2]])], r=R)
    check_invariants(d, ell, R)
    assert cyclomatic(d) == 1


def test_c_shaped_workspace_splits_at_the_notch() -> None:
    c_shape = Polygon([(0, 0), (3, 0), (3, 1), (1, 1), (1, 2), (3, 2), (3, 3), (0, 3)])
    d = decompose(c_shape, [], r=R)
    check_invariants(d, c_shape, R)
    assert len(d.cells) == 3 and d.n_reeb_vertices == 4
    split = [v for v in range(d.n_reeb_vertices) if d.reeb_pos[v, 0] == 1.0]
    assert len(split) == 1
    np.testing.assert_allclose(d.reeb_pos[split[0]], [1.0, 1.5])


def test_rotated_nonconvex_workspace() -> None:
    star = Polygon(
        [
            (
                2 + (1.8 if k % 2 else 0.8) * np.cos(k * np.pi / 5),
                2 + (1.8 if k % 2 else 0.8) * np.sin(k * np.pi / 5),
            )
            for k in range(10)
        ]
    )
    d = decompose(star, [np.array([[2.0, 2.0], [2.8, 2.3]])], r=0.2)
    check_invariants(d, star, 0.2)


def test_workspace_holes_touching_at_a_point_and_vertical_edges() -> None:
    w = Polygon(
        [(0, 0), (6, 0), (6, 4), (0, 4)],
        holes=[[(1, 1), (2, 1), (2, 2), (1, 2)], [(2, 2), (3, 2), (3, 3), (2, 3)]],
    )
    assert w.is_valid
    d = decompose(w, [], r=R)
    check_invariants(d, w, R)
    # The two squares form one obstacle (touching at (2, 2)): one cycle.
    assert cyclomatic(d) == 1
    w2 = Polygon(
        [(0, 0), (6, 0), (6, 4), (0, 4)],
        holes=[[(1, 1), (2, 1), (2, 2), (1, 2)], [(2, 2.5), (3, 2.5), (3, 3.5), (2, 3.5)]],
    )
    d2 = decompose(w2, [np.array([[4.5, 2.0]])], r=R)
    check_invariants(d2, w2, R)
    assert cyclomatic(d2) == 3


def test_hole_touching_workspace_border_at_a_point() -> None:
    w = Polygon([(0, 0), (4, 0), (4, 3), (0, 3)], holes=[[(2, 0), (2.5, 1), (1.5, 1)]])
    assert w.is_valid
    d = decompose(w, [], r=R)
    check_invariants(d, w, R)
    # The two wedges under the triangle meet only at its apex (2, 0); cells
    # touching at a point share the Reeb vertex there (a robot can pass), so
    # the hole still closes a cycle of G_w.
    apex = [v for v in range(d.n_reeb_vertices) if np.allclose(d.reeb_pos[v], [2.0, 0.0])]
    assert len(apex) == 1
    assert reeb_graph(d).degree(apex[0]) == 2
    assert cyclomatic(d) == 1


def test_tangent_buffers_and_point_cracks() -> None:
    # Two discs tangent at (2, 2) and a single-point crack.
    lines = [np.array([[2.0 - R, 2.0]]), np.array([[2.0 + R, 2.0]]), np.array([[1.0, 3.5]])]
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)


def test_buffer_arcs_do_not_create_sliver_cells() -> None:
    # A dense polyline: the union of many overlapping round caps.
    t = np.linspace(0, 2 * np.pi, 120)
    line = np.column_stack([2.35 + 1.2 * np.cos(t), 2.25 + 1.0 * np.sin(3 * t) * 0.6])
    d = decompose(RECT, [line], r=R)
    check_invariants(d, RECT, R)
    assert len(d.cells) < 40
    assert cyclomatic(d) == sum(len(p.interiors) for p in shapely.get_parts(d.free))


def test_decompose_rejects_bad_input() -> None:
    with pytest.raises(InvalidScenarioError, match="radius"):
        decompose(RECT, [], r=-1.0)
    with pytest.raises(InvalidScenarioError, match="NaN"):
        decompose(RECT, [np.array([[0.0, np.nan], [1.0, 1.0]])], r=R)
    with pytest.raises(InvalidScenarioError, match="shape"):
        decompose(RECT, [np.zeros((3, 3))], r=R)
    with pytest.raises(InvalidScenarioError, match="h_max"):
        decompose(RECT, [], r=R, h_max=2 * R)
    with pytest.raises(InvalidScenarioError, match="invalid"):
        decompose(Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]), [], r=R)


def test_decompose_does_not_mutate_inputs() -> None:
    line = np.array([[1.0, 1.0], [2.0, 1.5]])
    before = line.copy()
    decompose(RECT, [line], r=R)
    np.testing.assert_array_equal(line, before)


@pytest.mark.parametrize("layout", ["site", "cell"])
def test_lane_spacing_and_count(layout: str) -> None:
    d = decompose(box(0, 0, 4.0, 1.0), [], r=0.25, layout=layout)
    (cell,) = d.cells
    n = int(np.ceil(4.0 / (2 * 0.95 * 0.25)))
    assert len(cell.lanes) == n
    xs = np.array([lane[0, 0] for lane in cell.lanes])
    np.testing.assert_allclose(np.diff(xs), 4.0 / n)
    assert np.all(np.diff(xs) <= 2 * 0.25)


def test_site_lanes_line_up_across_cells() -> None:
    """Every lane of the site layout lies on one family of lines (or is a repair lane)."""
    d = decompose(RECT, synthetic_map(1), r=R)
    check_invariants(d, RECT, R)
    s = d.lane_spacing
    assert 0 < s <= 2 * 0.95 * R + 1e-12
    xs = np.array([ln[0, 0] for c in d.cells for ln in c.lanes])
    length = np.array([ln[1, 1] - ln[0, 1] for c in d.cells for ln in c.lanes])
    _, family = np.unique(np.round(np.mod(xs, s) / 1e-7).astype(int), return_inverse=True)
    # Short repairs next to steep walls are the exception; the family is the rule.
    assert np.bincount(family, weights=length).max() >= 0.7 * length.sum()


def test_site_layout_is_no_longer_than_per_cell() -> None:
    for seed in range(3):
        site = decompose(RECT, synthetic_map(seed), r=R)
        cell = decompose(RECT, synthetic_map(seed), r=R, layout="cell")
        total = sum(sweep_length(c) for c in site.cells)
        assert total <= sum(sweep_length(c) for c in cell.cells)


def test_sweep_variants() -> None:
    d = decompose(RECT, [np.array([[2.0, 2.0], [2.6, 2.4]])], r=R)
    for cell in d.cells:
        lanes = cell.lanes
        lane_len = sum(float(lane[1, 1] - lane[0, 1]) for lane in lanes)
        cover = cell.polygon.buffer(1e-7)
        for sw in dec.sweeps(cell):
            # Every lane once, in x order or reversed, each driven whole.
            xs = [float(ln[0, 0]) for ln in sw.lanes]
            assert xs in (sorted(xs), sorted(xs, reverse=True))
            assert sorted(map(tuple, (np.sort(ln, axis=0).ravel() for ln in sw.lanes))) == \
                sorted(map(tuple, (ln.ravel() for ln in lanes)))
            for hop, a, b in zip(sw.hops, sw.lanes[:-1], sw.lanes[1:], strict=True):
                np.testing.assert_array_equal(hop[0], a[-1])
                np.testing.assert_array_equal(hop[-1], b[0])
                assert cover.covers(LineString(hop))
        best = dec.best_sweep(cell)
        assert best is not None
        for reverse, start_top in itertools.product([False, True], repeat=2):
            path = cell_sweep(cell, reverse=reverse, start_top=start_top)
            assert path.ndim == 2 and path.shape[1] == 2
            assert cover.covers(LineString(path) if len(path) > 1 else Point(path[0]))
            first = lanes[-1] if reverse else lanes[0]
            np.testing.assert_allclose(path[0], first[1] if start_top else first[0])
            length = sweep_length(cell, reverse=reverse, start_top=start_top)
            assert length >= lane_len - 1e-9
            assert length >= sweep_length(cell) - 1e-9
            assert length == pytest.approx(
                float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            )


def test_sweep_hops_stay_inside_a_nonconvex_cell() -> None:
    # A cell whose top dips between lanes: a straight hop would leave it.
    w = Polygon([(0, 0), (2, 0), (2, 2), (1, 0.6), (0, 2)])
    d = decompose(w, [], r=0.3)
    check_invariants(d, w, 0.3)
    for cell in d.cells:
        for reverse, start_top in itertools.product([False, True], repeat=2):
            path = cell_sweep(cell, reverse=reverse, start_top=start_top)
            assert cell.polygon.buffer(1e-7).covers(LineString(path))


def _hop_as_stated(cell: dec.Cell, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The hop from p to q, one at a time: straight if the cell covers it, else through a
    point just before and after each vertex abscissa passed, clamped to the slice there."""
    straight = np.vstack([p, q])
    if cell.polygon.covers(LineString(straight) if not np.array_equal(p, q) else Point(p)):
        return straight
    lo_x, hi_x = sorted((float(p[0]), float(q[0])))
    xs = np.unique(np.asarray(cell.polygon.exterior.coords)[:, 0])
    xs = xs[(xs >= lo_x) & (xs <= hi_x)]
    step = 1e-9 * max(1.0, abs(hi_x))
    right = p[0] < q[0]
    out = [p]
    for x in xs if right else xs[::-1]:
        for xx in ((x - step, x + step) if right else (x + step, x - step)):
            if not lo_x < xx < hi_x:
                continue
            sl = slice_of(cell.polygon, float(xx))
            if sl is not None:
                y = p[1] + (xx - p[0]) / (q[0] - p[0]) * (q[1] - p[1])
                out.append(np.array([xx, min(max(y, sl[0]), sl[1])]))
    return np.vstack([*out, q])


@settings(max_examples=60, deadline=None)
@given(dip=st.floats(0.05, 1.9), ends=st.lists(
    st.tuples(st.floats(0.0, 2.0), st.floats(0.0, 1.0), st.floats(0.0, 2.0), st.floats(0.0, 1.0),
              st.booleans()), min_size=1, max_size=12))
def test_batched_hops_are_the_hops_one_at_a_time(dip: float, ends: list) -> None:
    # A cell with a dip in its top and a vertical edge; hops between random points of it
    # (many cross the dip and bend, some have zero length): each batched hop is the hop
    # computed on its own, as first stated.
    poly = Polygon([(0, 0), (2, 0), (2, 2), (1, dip), (0.5, dip), (0.5, 1.5), (0, 2)])

    def point(x: float, f: float) -> np.ndarray:
        lo, hi = slice_of(poly, x) or (0.0, 0.0)
        return np.array([x, lo + f * (hi - lo)])

    pairs = [(point(x0, f0), point(x0, f0) if same else point(x1, f1))
             for x0, f0, x1, f1, same in ends]
    got = cell_hops(dec.Cell(0, poly, 0, 1, ()), pairs)
    fresh = dec.Cell(0, poly, 0, 1, ())
    for (p, q), hop in zip(pairs, got, strict=True):
        np.testing.assert_array_equal(hop, _hop_as_stated(fresh, p, q))
        np.testing.assert_array_equal(dec.cell_hop(dec.Cell(0, poly, 0, 1, ()), p, q), hop)


@pytest.mark.parametrize("module", ["", ".regions", ".cells", ".lanes", ".sweeps", ".types"])
def test_module_doctests(module: str) -> None:
    import importlib

    mod = importlib.import_module("doublecover.decomposition" + module)
    result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


# ---------------------------------------------------------------------------
# property-based


def synthetic_map(seed: int, n_branches: int = 10, total: float = 8.0, n_seg: int = 150):
    """Seeded smooth random polylines in the 4.7 x 4.5 m workspace."""
    rng = np.random.default_rng(seed)
    k = n_seg // n_branches
    step = total / n_branches / k
    lines = []
    for _ in range(n_branches):
        pts = [rng.uniform([0.3, 0.3], [4.4, 4.2])]
        heading = rng.uniform(0, 2 * np.pi)
        for _ in range(k):
            heading += rng.normal(0.0, 0.3)
            q = pts[-1] + step * np.array([np.cos(heading), np.sin(heading)])
            pts.append(np.clip(q, [0.05, 0.05], [4.65, 4.45]))
        lines.append(np.array(pts))
    return lines


segments = st.lists(
    st.tuples(
        st.floats(0.0, 4.7),
        st.floats(0.0, 4.5),
        st.floats(0.0, 2 * np.pi),
        st.floats(0.0, 1.2),
    ).map(
        lambda s: np.array([[s[0], s[1]], [s[0] + s[3] * np.cos(s[2]), s[1] + s[3] * np.sin(s[2])]])
    ),
    min_size=0,
    max_size=8,
)


def rings_are_separate(free) -> bool:
    rings = [ring for p in shapely.get_parts(free) for ring in [p.exterior, *p.interiors]]
    tree = shapely.STRtree(rings)
    a, b = tree.query(rings, predicate="intersects")
    return bool(np.all(a == b))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines=segments)
def test_random_segments_invariants(lines) -> None:
    d = decompose(RECT, lines, r=R)
    check_invariants(d, RECT, R)
    if rings_are_separate(d.free):
        holes = sum(len(p.interiors) for p in shapely.get_parts(d.free))
        assert cyclomatic(d) == holes


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines=segments, r=st.floats(0.05, 0.5))
def test_random_segments_invariants_many(lines, r) -> None:
    d = decompose(RECT, lines, r=r)
    check_invariants(d, RECT, r)
    if rings_are_separate(d.free):
        holes = sum(len(p.interiors) for p in shapely.get_parts(d.free))
        assert cyclomatic(d) == holes


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_realistic_map_invariants(seed: int) -> None:
    d = decompose(RECT, synthetic_map(seed), r=R)
    check_invariants(d, RECT, R)
    if rings_are_separate(d.free):
        assert cyclomatic(d) == sum(len(p.interiors) for p in shapely.get_parts(d.free))


def test_per_cell_lanes_cover_each_cell_on_their_own() -> None:
    """With sharing off, every cell has lanes and is covered by them alone."""
    rng = np.random.default_rng(4)
    lines = [np.cumsum(rng.normal(0, 0.15, (8, 2)), axis=0) + rng.uniform(0.8, 3.8, 2)
             for _ in range(6)]
    lines = [np.clip(ln, 0.05, 4.45) for ln in lines]
    d = decompose(RECT, lines, r=R, layout="cell", share_lanes=False)
    for c in d.cells:
        assert c.lanes
        reach = shapely.union_all([(LineString(ln) if ln[1, 1] > ln[0, 1] else Point(ln[0]))
                                   .buffer(R, quad_segs=16) for ln in c.lanes])
        assert c.polygon.difference(reach).area <= 1e-6 * c.polygon.area + 1e-14


def test_sharing_never_adds_lanes() -> None:
    rng = np.random.default_rng(5)
    lines = [np.cumsum(rng.normal(0, 0.2, (10, 2)), axis=0) + rng.uniform(0.8, 3.8, 2)
             for _ in range(8)]
    lines = [np.clip(ln, 0.05, 4.45) for ln in lines]
    shared = decompose(RECT, lines, r=R, layout="cell")
    own = decompose(RECT, lines, r=R, layout="cell", share_lanes=False)
    n_shared = sum(len(c.lanes) for c in shared.cells)
    n_own = sum(len(c.lanes) for c in own.cells)
    assert n_shared <= n_own
    check_invariants(shared, RECT, R)
