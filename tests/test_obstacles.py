"""Sites with obstacles (issue 9, part 1): inputs, inflation, free paths, every planner.

Generated holey sites (L- and U-shaped sites, rectangles with 1 to 10
obstacles, obstacles on the site boundary, a thin obstacle between close
cracks) go through every registered planner and the shared checker
(:mod:`checkers`: coverage of S = W minus the obstacles, filling, every
crack edge serviced once, every segment in the centre space F, same plan
for the same seed).  The quick tests plan a handful of sites; the slow
sweep plans 100; the Hypothesis tests check the site geometry and the free
paths on 100 more.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from PIL import Image
from shapely.geometry import LineString, Point, Polygon, box

from checkers import assert_plan_ok, check_plan
from doublecover.cli import main
from doublecover.cracks.holey import SITE_KINDS, generate_holey_site
from doublecover.cracks.io import load_site_map
from doublecover.decomposition import decompose, footprint
from doublecover.errors import InvalidScenarioError, ObstacleWarning
from doublecover.freespace import FreeSpace
from doublecover.graphs import TRANSIT
from doublecover.pipeline import plan, prepare
from doublecover.routing import planner_names
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.sites import default_clearance, inflation_width
from strategies import holey_sites
from test_bad_inputs import plan_fails, write_json

SINGLE_ROBOT = {"scc"}


def holey_site(seed: int) -> Scenario:
    """Site ``seed`` of the seeded family: the shape, obstacle count and team cycle."""
    kind = SITE_KINDS[seed % 3]
    k = 1 + (seed // 3) % 10
    return generate_holey_site(kind, n_obstacles=k, rng=seed, density=40.0,
                               touching=0.5 if seed % 2 else 0.2, close_cracks=seed % 4 == 0,
                               team=TeamParams(n_robots=1 + seed % 3))


def planners_for(n: int) -> list[str]:
    return [p for p in planner_names() if n == 1 or p not in SINGLE_ROBOT]


def check_site(sc: Scenario, *, determinism: bool | str = True) -> None:
    """Every planner on ``sc`` through the checker; ``determinism`` a planner name or all."""
    prep = prepare(sc)
    for name in planners_for(sc.team.n_robots):
        p = plan(sc, planner=name, seed=0, prepared=prep)
        replan = None
        if determinism is True or determinism == name:
            def replan(name: str = name) -> object:
                return plan(sc, planner=name, seed=0)
        assert_plan_ok(p, seed_replan=replan)  # type: ignore[arg-type]


# ------------------------------------------------------------ site geometry

def test_default_clearance_is_half_the_body_size_plus_a_margin() -> None:
    robot = RobotParams()
    assert robot.clearance is None
    assert robot.centre_clearance == pytest.approx(robot.D / 2 + 0.02)
    assert RobotParams(clearance=0.3).centre_clearance == 0.3
    assert default_clearance(0.4) == pytest.approx(0.22)
    with pytest.raises(InvalidScenarioError, match="clearance"):
        RobotParams(clearance=-0.1)


def test_overlapping_obstacles_are_merged_and_inflated_by_the_clearance() -> None:
    obstacles = (box(1, 1, 2, 2), box(1.5, 1.5, 2.5, 2.5))
    sc = Scenario(workspace=box(0, 0, 4, 4), cracks=CrackNetwork.from_lists([[(0.2, 0.2),
                                                                              (3.8, 0.2)]]),
                  obstacles=obstacles)
    merged = shapely.union_all(obstacles)
    assert sc.sensing_region.area == pytest.approx(16 - merged.area)
    assert len(sc.centre_space.interiors) == 1  # one hole: the two obstacles are merged
    c = sc.robot.centre_clearance
    # Every boundary point of the inflation is at least c from the obstacles, at most c / cos.
    ring = shapely.get_coordinates(sc.inflated_obstacles.exterior)  # type: ignore[union-attr]
    d = shapely.distance(shapely.points(ring), merged)
    assert d.min() >= c * (1 - 1e-9) and d.max() <= inflation_width(c) * (1 + 1e-9)
    mids = shapely.line_interpolate_point(sc.inflated_obstacles.exterior,  # type: ignore
                                          np.linspace(0, 1, 400), normalized=True)
    assert shapely.distance(mids, merged).min() >= c * (1 - 1e-9)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(holey_sites())
def test_generated_sites_have_a_consistent_centre_space(sc: Scenario) -> None:
    W, S, F = sc.workspace, sc.sensing_region, sc.centre_space
    assert F.geom_type == "Polygon" and F.is_valid
    assert W.buffer(1e-9).covers(S) and S.buffer(1e-9).covers(F)
    assert F.intersection(sc.inflated_obstacles).area <= 1e-9
    grown = F.buffer(1e-9)
    assert all(grown.covers(LineString(pl)) for pl in sc.cracks.polylines)
    # The service path lies within a of its crack: clear of the inflation.
    far = shapely.distance(sc.cracks.geometry(),
                           sc.inflated_obstacles) if sc.obstacles else math.inf
    assert far >= sc.robot.a * (1 - 1e-9)


# ------------------------------------------------------------- free paths

def _brute_force(p: np.ndarray, q: np.ndarray, poly: Polygon) -> float:
    """Visibility-graph shortest path built from scratch with networkx."""
    rings = [np.asarray(r.coords)[:-1] for r in (poly.exterior, *poly.interiors)]
    pts = np.vstack([p, q, *rings])
    grown = poly.buffer(1e-9)
    g = nx.Graph()
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            if grown.covers(LineString([pts[i], pts[j]])):
                g.add_edge(i, j, weight=float(np.linalg.norm(pts[i] - pts[j])))
    return float(nx.shortest_path_length(g, 0, 1, weight="weight"))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(holey_sites(max_obstacles=6), st.integers(0, 2**32 - 1))
def test_free_paths_are_shortest_and_stay_in_the_centre_space(sc: Scenario, seed: int) -> None:
    F = sc.centre_space
    fs = FreeSpace(F)
    rng = np.random.default_rng(seed)
    minx, miny, maxx, maxy = F.bounds
    pts = []
    while len(pts) < 6:
        c = rng.uniform([minx, miny], [maxx, maxy])
        if F.contains(Point(c)):
            pts.append(c)
    P = np.array(pts)
    D = fs.distances(P)
    assert np.allclose(D, D.T)
    euclid = np.linalg.norm(P[:, None] - P[None], axis=2)
    assert np.all(euclid - 1e-9 <= D)  # Euclidean distance is only a lower bound
    for i, j in [(0, 1), (2, 3), (4, 5)]:
        path = fs.path(P[i], P[j])
        assert np.allclose(path[0], P[i]) and np.allclose(path[-1], P[j])
        assert F.buffer(1e-6).covers(LineString(path))
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        assert length == pytest.approx(D[i, j], rel=1e-9, abs=1e-12)
        assert length == pytest.approx(_brute_force(P[i], P[j], F), rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(holey_sites(max_obstacles=6), st.sampled_from(["holes", "L", "U"]),
       st.integers(0, 2**32 - 1))
def test_visibility_screen_agrees_with_the_exact_test(sc: Scenario, cut: str, seed: int) -> None:
    """The obstacle-edge screen only skips shapely's ``covers`` where it would say yes.

    Points are drawn inside, outside, on the boundary and at the polygon's
    vertices (the touching cases the screen must hand to the exact test).
    """
    F = sc.centre_space
    minx, miny, maxx, maxy = F.bounds
    if cut != "holes":  # a notch (L) or a slot (U) in the outer ring as well
        w, h = maxx - minx, maxy - miny
        notch = (box(minx + 0.5 * w, miny + 0.5 * h, maxx + 1, maxy + 1) if cut == "L"
                 else box(minx + 0.4 * w, miny + 0.3 * h, minx + 0.6 * w, maxy + 1))
        F = F.difference(notch)
        assume(isinstance(F, Polygon) and not F.is_empty)  # the cut kept one piece
    fs = FreeSpace(F)
    rng = np.random.default_rng(seed)
    inner = rng.uniform([minx, miny], [maxx, maxy], (60, 2))
    ring = np.asarray(F.exterior.coords)[:-1]
    on_edge = np.array([F.exterior.interpolate(t, normalized=True).coords[0]
                        for t in rng.uniform(0, 1, 15)])
    pts = np.vstack([inner, ring, on_edge, fs.vertices[:10]])
    i, j = np.triu_indices(len(pts), 1)
    exact = shapely.covers(fs.grown, shapely.linestrings(np.stack([pts[i], pts[j]], axis=1)))
    assert np.array_equal(fs._visible(pts, i, j), exact)


def test_free_space_is_cached_per_polygon() -> None:
    poly = box(0, 0, 3, 3).difference(box(1, 1, 2, 2))
    assert FreeSpace.of(poly) is FreeSpace.of(Polygon(poly.exterior, poly.interiors))


def test_matching_distances_and_transits_are_free_paths() -> None:
    sc = holey_site(7)
    problem = prepare(sc).problem
    F = problem.scenario.workspace
    fs = FreeSpace.of(F)
    transits = [d for _, _, d in problem.graphs.sim.edges(data=True) if d["kind"] == TRANSIT]
    assert transits
    for d in transits:
        geom = d["geometry"]
        assert F.buffer(1e-6).covers(LineString(geom))
        assert d["length"] == pytest.approx(fs.distance(geom[0], geom[-1]), rel=1e-9)


# ---------------------------------------------------------- decomposition

@pytest.mark.parametrize("seed", [1, 4, 8])
def test_cells_tile_the_centre_space_and_lanes_sense_the_rings(seed: int) -> None:
    sc = holey_site(seed)
    problem = prepare(sc).problem
    dec = problem.decomposition
    F = problem.scenario.workspace
    tiles = shapely.union_all([c.polygon for c in dec.cells])
    assert tiles.symmetric_difference(dec.free).area <= 1e-6 * dec.free.area
    assert sum(c.polygon.area for c in dec.cells) == pytest.approx(dec.free.area, rel=1e-6)
    lanes = [ln for c in dec.cells for ln in c.lanes]
    assert all(F.buffer(1e-6).covers(LineString(ln)) for ln in lanes if ln[1, 1] > ln[0, 1])
    assert dec.target is not None and dec.target.area > dec.free.area  # the clearance rings
    seen = shapely.union_all([footprint(ln, sc.robot.r) for ln in lanes])
    assert dec.target.difference(seen).area <= 1e-3 * dec.target.area
    # The Reeb graph has a cycle around every hole of A_w the obstacles make.
    assert dec.cyclomatic_number() >= 1


def test_decompose_without_sensing_is_unchanged() -> None:
    ws = box(0, 0, 4, 3)
    lines = [np.array([[2.0, 1.5]])]
    a, b = decompose(ws, lines, r=0.5), decompose(ws, lines, r=0.5, sensing=ws)
    assert a.target is None and b.target is None
    assert len(a.cells) == len(b.cells)
    assert all(np.array_equal(x, y) for ca, cb in zip(a.cells, b.cells, strict=True)
               for x, y in zip(ca.lanes, cb.lanes, strict=True))


# ------------------------------------------------------------ every planner

@pytest.mark.parametrize("seed", [0, 5, 10, 14])
def test_every_planner_on_a_holey_site(seed: int) -> None:
    check_site(holey_site(seed))


def test_an_obstacle_touching_the_boundary_and_one_between_close_cracks() -> None:
    c = RobotParams().centre_clearance
    reach = (c / math.cos(math.pi / 16) + RobotParams().a) / math.cos(math.pi / 16)
    gap = 0.1 + 2 * reach + 0.06  # two cracks just clear of a 10 cm wall between them
    cracks = CrackNetwork.from_lists([[(1.0, 0.5), (1.0, 3.5)], [(1.0 + gap, 0.5),
                                                                 (1.0 + gap, 3.5)]])
    wall = box(1.0 + gap / 2 - 0.05, 0.8, 1.0 + gap / 2 + 0.05, 3.2)
    corner = box(3.5, -0.3, 4.3, 0.6)  # cuts into the site's lower-right corner
    sc = Scenario(workspace=box(0, 0, 4, 4), cracks=cracks, obstacles=(wall, corner),
                  team=TeamParams(n_robots=2))
    assert len(sc.cracks.polylines) == 2  # nothing clipped
    check_site(sc)


def test_a_rotated_sweep_keeps_the_obstacles() -> None:
    sc = holey_site(2).replace(sweep_angle=0.4)
    for name in ("hcmr", "lawnmower"):
        assert_plan_ok(plan(sc, planner=name), seed_replan=lambda name=name: plan(sc,
                                                                                  planner=name))


def test_the_checker_catches_a_path_through_an_obstacle() -> None:
    from dataclasses import replace

    from doublecover.trajectory import Mode, RobotPath, Segment

    sc = Scenario(workspace=box(0, 0, 4, 3), cracks=CrackNetwork.from_lists(
        [[(0.3, 0.3), (1.0, 0.3)]]), obstacles=(box(1.5, 1, 2.5, 2),), team=TeamParams(1))
    p = plan(sc, planner="g-mscc")
    assert check_plan(p) == []
    bad = RobotPath((*p.robots[0].segments,
                     Segment(Mode.TRANSIT, np.vstack([p.robots[0].xy()[-1], [2.0, 1.5]]))))
    reasons = check_plan(replace(p, robots=(bad,)))
    assert any(r.startswith("[6]") and "inflated obstacle" in r for r in reasons), reasons


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(100, 200))
def test_sweep_of_holey_sites(seed: int) -> None:
    sc = holey_site(seed)
    names = planners_for(sc.team.n_robots)
    check_site(sc, determinism=names[seed % len(names)])


def test_the_seeded_family_covers_the_issue_s_kinds() -> None:
    sites = [holey_site(s) for s in range(100, 130)]
    kinds = {sc.workspace.equals(box(*sc.workspace.bounds)) for sc in sites}
    assert kinds == {True, False}
    counts = {len(sc.obstacles) for sc in sites}
    assert {1, 10} <= counts
    touching = sum(any(not sc.workspace.contains(ob) for ob in sc.obstacles) for sc in sites)
    assert touching >= 10


# ------------------------------------------------------------------ inputs

def _feature(geom: object, role: str | None) -> dict[str, object]:
    props = {} if role is None else {"role": role}
    return {"type": "Feature", "properties": props, "geometry": geom}


def test_geojson_site_with_holes_and_roles(tmp_path: Path) -> None:
    site = {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]],
                                               [[1, 1], [1.5, 1], [1.5, 1.5], [1, 1.5], [1, 1]]]}
    fc = {"type": "FeatureCollection", "features": [
        _feature(site, "site"),
        _feature({"type": "Polygon", "coordinates": [[[2.5, 1], [3, 1], [3, 2], [2.5, 2],
                                                      [2.5, 1]]]}, "no_go"),
        _feature({"type": "MultiPolygon", "coordinates": [[[[0.2, 2.2], [0.5, 2.2], [0.5, 2.5],
                                                            [0.2, 2.5], [0.2, 2.2]]]]},
                 "obstacle"),
        _feature({"type": "LineString", "coordinates": [[0.3, 0.3], [3.5, 0.3]]}, None),
        _feature({"type": "LineString", "coordinates": [[2, 2.7], [3.5, 2.7]]}, "crack")]}
    path = write_json(tmp_path / "site.geojson", fc)
    got = load_site_map(path)
    assert got.workspace.equals(box(0, 0, 4, 3))
    assert len(got.obstacles) == 3 and len(got.cracks.polylines) == 2
    out = tmp_path / "out"
    assert main(["plan", str(path), "--robots", "2", "--planner", "g-mscc",
                 "--out", str(out)]) == 0
    data = json.loads((out / "plan.json").read_text())
    assert len(data["scenario"]["obstacles"]) == 3
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["sensor_coverage"] >= 0.99 and metrics["filling_coverage"] == 1.0


def test_yaml_scenario_obstacles_and_clearance(tmp_path: Path) -> None:
    import yaml

    data = {"workspace": [4, 3], "cracks": [[[0.3, 0.3], [3.5, 0.3]]],
            "obstacles": [[[1, 1], [2, 1], [2, 2], [1, 2]]],
            "robot": {"clearance": 0.2}, "team": {"n_robots": 1}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    sc = Scenario.from_dict(yaml.safe_load(path.read_text()))
    assert sc.robot.centre_clearance == 0.2 and len(sc.obstacles) == 1
    assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()
    out = tmp_path / "out"
    assert main(["plan", str(path), "--planner", "lawnmower", "--out", str(out)]) == 0


def test_image_map_with_an_obstacle_mask(tmp_path: Path) -> None:
    grey = np.full((300, 400), 255, np.uint8)
    grey[250, 40:360] = 0  # a dark crack along the bottom
    Image.fromarray(grey).save(tmp_path / "map.png")
    mask = np.zeros((300, 400), np.uint8)
    mask[60:140, 150:250] = 255  # a 100 x 80 px obstacle
    Image.fromarray(mask).save(tmp_path / "mask.png")
    got = load_site_map(tmp_path / "map.png", scale=0.01, obstacles_mask=tmp_path / "mask.png")
    assert len(got.obstacles) == 1
    assert got.obstacles[0].area == pytest.approx(0.8, rel=1e-9)
    assert got.obstacles[0].bounds == pytest.approx((1.5, 1.6, 2.5, 2.4))
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "map.png"), "--scale", "0.01", "--obstacles",
                 str(tmp_path / "mask.png"), "--robots", "2", "--planner", "hcmr",
                 "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["sensor_coverage"] >= 0.99


# -------------------------------------------------------------- bad inputs

def _scenario(tmp_path: Path, **extra: object) -> Path:
    data = {"workspace": [4, 3], "cracks": [[[0.3, 0.3], [3.5, 0.3]]], **extra}
    return write_json(tmp_path / "s.json", data)


def test_an_obstacle_outside_the_site(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, obstacles=[[[5, 1], [6, 1], [6, 2]]])
    plan_fails(path, tmp_path, capsys, "obstacle 0", "outside the site")


def test_a_crack_wholly_inside_an_obstacle(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, cracks=[[[0.3, 0.3], [3.5, 0.3]], [[1.2, 1.5], [1.8, 1.5]]],
                     obstacles=[[[3, 2], [3.5, 2], [3.5, 2.5]], [[1, 1], [2, 1], [2, 2], [1, 2]]])
    plan_fails(path, tmp_path, capsys, "crack 1", "inside obstacle 1")


def test_a_crack_wholly_within_the_clearance(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, cracks=[[[0.3, 0.3], [3.5, 0.3]], [[1.2, 2.05], [1.8, 2.05]]],
                     obstacles=[[[1, 1], [2, 1], [2, 2], [1, 2]]])
    plan_fails(path, tmp_path, capsys, "crack 1", "clearance", "obstacle 0")


def test_a_site_cut_into_pieces(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, obstacles=[[[1.9, -1], [2.1, -1], [2.1, 4], [1.9, 4]]])
    plan_fails(path, tmp_path, capsys, "cut the site into 2 pieces", "cannot be reached")


def test_obstacles_leaving_no_room(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, cracks=[[[0.02, 0.05], [0.05, 0.05]]],
                     obstacles=[[[0.1, -1], [5, -1], [5, 4], [0.1, 4]]])
    plan_fails(path, tmp_path, capsys, "leave no room for the robot centre")


@pytest.mark.parametrize("depots", [[1.5, 1.5, 0.0], [[0.2, 2.8, 0.0], [1.95, 1.5, 0.0]]])
def test_a_depot_inside_an_obstacle_or_its_clearance(tmp_path: Path, capsys,
                                                     depots: list) -> None:
    # The second depot stands 5 cm off the obstacle, inside the robot's clearance.
    path = _scenario(tmp_path, obstacles=[[[1, 1], [2, 1], [2, 2], [1, 2]]],
                     team={"n_robots": 2, "depots": depots, "return": True})
    shared = not isinstance(depots[0], list)
    plan_fails(path, tmp_path, capsys, "the shared depot" if shared else "depot 1",
               "inside an obstacle", "clearance")


def test_a_start_pose_inside_an_obstacle(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, obstacles=[[[1, 1], [2, 1], [2, 2], [1, 2]]],
                     team={"n_robots": 1}, start_poses=[[1.5, 1.5, 0.0]])
    plan_fails(path, tmp_path, capsys, "start pose 0", "obstacle")


def test_bad_geojson_roles(tmp_path: Path, capsys) -> None:
    square = {"type": "Polygon", "coordinates": [[[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]]]}
    line = {"type": "LineString", "coordinates": [[0.3, 0.3], [3.5, 0.3]]}
    for role, words in ((None, ("without properties.role",)), ("pond", ("unknown", "pond")),
                        ("crack", ("role 'crack'",))):
        fc = {"type": "FeatureCollection", "features": [_feature(square, role),
                                                        _feature(line, None)]}
        plan_fails(write_json(tmp_path / "m.geojson", fc), tmp_path, capsys, *words)
    fc = {"type": "FeatureCollection", "features": [_feature(line, "obstacle")]}
    plan_fails(write_json(tmp_path / "m.geojson", fc), tmp_path, capsys, "obstacle",
               "Polygon")


def test_obstacle_mask_of_another_size(tmp_path: Path, capsys) -> None:
    grey = np.full((300, 400), 255, np.uint8)
    grey[250, 40:360] = 0
    Image.fromarray(grey).save(tmp_path / "map.png")
    Image.fromarray(np.full((30, 40), 255, np.uint8)).save(tmp_path / "mask.png")
    plan_fails(tmp_path / "map.png", tmp_path, capsys, "share one pixel frame",
               extra=("--obstacles", str(tmp_path / "mask.png")))


def test_a_crack_crossing_an_obstacle_is_clipped_with_one_warning(tmp_path: Path,
                                                                  capsys) -> None:
    obstacles = [[[1.5, 1], [2.5, 1], [2.5, 2], [1.5, 2]]]
    cracks = [[[0.2, 1.5], [3.8, 1.5]], [[0.3, 0.3], [1.0, 0.3]]]
    with pytest.warns(ObstacleWarning, match="crack 0 crosses or nears obstacle 0"):
        sc = Scenario.from_dict({"workspace": [4, 3], "cracks": cracks, "obstacles": obstacles})
    assert len(sc.cracks.polylines) == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc.replace(sweep_angle=0.3)  # already clipped: no second warning
    path = _scenario(tmp_path, cracks=cracks, obstacles=obstacles)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--planner", "g-mscc", "--out", str(out)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("doublecover: warning: crack 0"), err


def test_library_errors_name_the_problem() -> None:
    cracks = CrackNetwork.from_lists([[(0.3, 0.3), (3.5, 0.3)]])
    with pytest.raises(InvalidScenarioError, match="obstacle 0 must be a non-empty polygon"):
        Scenario(workspace=box(0, 0, 4, 3), cracks=cracks, obstacles=(Polygon(),))
    with pytest.raises(InvalidScenarioError, match="obstacle 1 .* outside the site"):
        Scenario(workspace=box(0, 0, 4, 3), cracks=cracks,
                 obstacles=(box(1, 1, 2, 2), box(5, 5, 6, 6)))
    with pytest.raises(InvalidScenarioError, match="crack 0 lies wholly inside obstacle 0"):
        Scenario(workspace=box(0, 0, 4, 3), cracks=cracks, obstacles=(box(-1, -1, 5, 0.5),))


def test_a_clearance_beyond_the_sensing_radius_warns() -> None:
    cracks = CrackNetwork.from_lists([[(0.3, 0.3), (1.0, 0.3)]])
    with pytest.warns(ObstacleWarning, match="cannot all be sensed"):
        Scenario(workspace=box(0, 0, 4, 3), cracks=cracks, obstacles=(box(2, 1, 3, 2),),
                 robot=RobotParams(clearance=0.3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Scenario(workspace=box(0, 0, 4, 3), cracks=cracks, obstacles=(box(2, 1, 3, 2),))
