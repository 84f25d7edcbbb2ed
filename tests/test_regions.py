"""Regions for large sites (doublecover.regions): the cut, the robots' shares, the joined plan.

Invariants of region-joined plans on generated multi-tile sites with a
small region target (the number of regions is drawn, so regions really are
used): the shared plan checker (coverage, each crack edge serviced exactly
once, continuity, inside W, bounds, metrics), plus the regions' own: the
regions tile W, every robot's exploration and service lie in its own
regions, the team is the scenario's.  Local processes and a Dask cluster
give the same plan as planning here.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from checkers import assert_plan_ok
from doublecover.cli import main
from doublecover.cracks.generator import demo_scenario
from doublecover.errors import InvalidScenarioError
from doublecover.pipeline import plan
from doublecover.regions import (
    auto_regions,
    chain_paths,
    cut_site,
    nominal_work,
    plan_regions,
    region_owners,
    resolve_regions,
    true_free_area,
)
from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.trajectory import Mode, RobotPath, Segment
from strategies import mosaic_sites

TOL = 1e-6


def _site(ws, cracks, n: int) -> Scenario:
    return Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n), name="mosaic")


def check_regions(sc: Scenario, k: int, planner: str, seed: int = 0) -> None:
    regions = cut_site(sc, k)
    # The regions tile W, every robot belongs to a region, groups are consecutive.
    polys = [r.polygon for r in regions]
    assert sum(p.area for p in polys) == pytest.approx(sc.workspace.area, rel=1e-9)
    assert shapely.union_all(polys).symmetric_difference(sc.workspace).area < 1e-9
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            assert polys[i].intersection(polys[j]).area < 1e-9
    groups = [r.group for r in regions]
    assert groups == sorted(groups)
    assert sum(r.robots for r in regions if groups.count(r.group) == 1) \
        + len({g for g in groups if groups.count(g) > 1}) == sc.team.n_robots
    assert all(r.robots == 1 for r in regions if groups.count(r.group) > 1)
    # Every region has cracks to service (a region without any is no scenario).
    assert all(r.cracks for r in regions)
    # Crack pieces: the cracks, cut at region borders, nothing lost.
    pieces = sum(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
                 for r in regions for p in r.cracks)
    assert pieces == pytest.approx(sc.cracks.length, abs=1e-6 * len(regions))

    p = plan_regions(sc, planner=planner, seed=seed, regions=k, jobs=1)
    assert_plan_ok(p)
    assert len(p.info["regions"]) == len(regions)
    owners = region_owners(p)
    assert all(owners), "every robot works in some region"
    for j, path in enumerate(p.robots):
        own = shapely.union_all([polys[i] for i in owners[j]]).buffer(TOL)
        for s in path.segments:
            if s.mode is not Mode.TRANSIT:
                assert own.covers(shapely.linestrings(s.xy)), (
                    f"robot {j}'s {s.mode.value} segment leaves its regions {owners[j]}")
    ids = [s.edge for r in p.robots for s in r.segments if s.mode is Mode.SERVICE]
    assert len(ids) == len(set(ids)), "service edge ids are unique across regions"


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(site=mosaic_sites(), n=st.integers(1, 5), k=st.integers(2, 6),
       planner=st.sampled_from(["lawnmower", "g-mscc"]))
@pytest.mark.slow
def test_region_joined_plans_hold_the_invariants(site, n, k, planner):
    check_regions(_site(*site, n), k, planner)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(site=mosaic_sites(), n=st.integers(1, 5), k=st.integers(2, 5))
def test_region_joined_plans_hold_the_invariants_quick(site, n, k):
    check_regions(_site(*site, n), k, "lawnmower")


def test_no_cut_just_past_the_last_crack_of_a_side():
    """Hypothesis found it: 4 robots, 6 regions on a 3 m site.  The lower left
    quarter's crack ends at x = 0.6823 and a cut at x = 0.686 left the side right of
    it with 1 ulp of crack length by the cut's sum and no crack piece at all."""
    import json
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "fixtures" / "regions"
                       / "crack-free-side.json").read_text())
    check_regions(Scenario.from_dict(data), 6, "lawnmower")


def test_hcmr_regions_with_more_robots_than_regions_and_fewer():
    ws, cracks = _fixed_site()
    for n in (1, 5):
        check_regions(_site(ws, cracks, n), 3, "hcmr")


def _fixed_site():
    from doublecover.cracks.generator import generate_crack_network

    polylines = []
    for i in range(2):
        for j in range(2):
            net = generate_crack_network(box(0, 0, 1.5, 1.5), density=40.0,
                                         distribution="uniform",
                                         rng=np.random.default_rng([7, i, j]))
            polylines += [q + np.array([1.5 * i, 1.5 * j]) for q in net.polylines]
    polylines.append(np.array([[0.05, 1.2], [2.95, 1.9]]))
    return box(0, 0, 3.0, 3.0), CrackNetwork(tuple(polylines))


def test_cut_borders_avoid_cracks_when_they_can():
    # Two clusters of cracks with a crack-free gap between: the cut lies in the gap.
    cracks = CrackNetwork.from_lists([[(0.2, 0.5), (1.2, 2.5)], [(0.3, 2.0), (1.1, 0.4)],
                                      [(2.2, 0.5), (3.0, 2.5)], [(2.4, 2.4), (2.9, 0.3)]])
    sc = Scenario(workspace=box(0, 0, 3.2, 3.0), cracks=cracks, team=TeamParams(n_robots=2))
    regions = cut_site(sc, 2)
    assert len(regions) == 2
    border = regions[0].polygon.bounds[2]
    assert 1.2 < border < 2.2
    assert sorted(len(r.cracks) for r in regions) == [2, 2]


def test_work_is_balanced_per_robot():
    ws, cracks = _fixed_site()
    sc = _site(ws, cracks, 4)
    regions = cut_site(sc, 4)
    per_robot = [r.work / r.robots for r in regions]
    # Cut lines are discrete and step around cracks: within a quarter.
    assert max(per_robot) <= 1.25 * min(per_robot)
    total = float(nominal_work(ws.area, cracks.length, sc.robot))
    assert sum(r.work for r in regions) == pytest.approx(total, rel=0.02)


def test_small_sites_plan_whole_exactly_as_before():
    sc = demo_scenario(seed=3)
    assert auto_regions(sc) == 1
    assert plan_regions(sc, planner="lawnmower").to_json() == plan(
        sc, planner="lawnmower").to_json()


def test_default_region_work_is_larger_on_compact_sites():
    """``auto`` without a region work takes 1,600 s regions below 40,000 s of site work
    and 800 s ones above, and never cuts below three regions' worth of that."""
    from doublecover.bench.runner import load_map
    from doublecover.regions import (
        AUTO_MIN_REGIONS,
        COMPACT_REGION_WORK_S,
        COMPACT_SITE_WORK_S,
        REGION_WORK_S,
        default_region_work,
        site_work,
    )

    assert default_region_work(COMPACT_SITE_WORK_S - 1.0) == COMPACT_REGION_WORK_S
    assert default_region_work(COMPACT_SITE_WORK_S) == REGION_WORK_S
    for k in (2, 3):
        sc, _ = load_map(f"gen:uniform:100:0:{k}")
        work = site_work(sc)
        assert work < COMPACT_SITE_WORK_S
        expected = (1 if work < AUTO_MIN_REGIONS * COMPACT_REGION_WORK_S
                    else math.ceil(work / COMPACT_REGION_WORK_S))
        assert auto_regions(sc) == resolve_regions(sc, "auto") == expected
        assert auto_regions(sc) == auto_regions(sc, default_region_work(work))


def test_region_work_sets_the_number_of_auto_regions():
    from doublecover.bench.runner import load_map

    sc, _ = load_map("gen:uniform:100:0:2")  # 2 x 2 paper tiles, ~3,200 s of work
    work = float(nominal_work(sc.workspace.area, sc.cracks.length, sc.robot))
    for region_work in (work / 12, work / 5):
        assert auto_regions(sc, region_work) == math.ceil(work / region_work)
        assert resolve_regions(sc, "auto", region_work) == auto_regions(sc, region_work)
    # Smaller regions never cut a paper-sized map; larger ones cut only 3 regions' worth.
    assert auto_regions(demo_scenario(), 10.0) == 1
    assert auto_regions(sc, work / 2.5) == 1
    for bad in (0.0, -5.0, math.inf, math.nan):
        with pytest.raises(InvalidScenarioError):
            auto_regions(sc, bad)


def test_bad_region_counts_are_refused():
    sc = demo_scenario()
    for bad in ("x", "0", 0, -2, True):
        with pytest.raises(InvalidScenarioError):
            resolve_regions(sc, bad)  # type: ignore[arg-type]


def test_cli_regions_flag(tmp_path):
    ws, cracks = _fixed_site()
    f = tmp_path / "site.yaml"
    import yaml

    d = _site(ws, cracks, 2).to_dict()
    d["workspace"] = [3.0, 3.0]
    f.write_text(yaml.safe_dump(d))
    assert main(["plan", str(f), "--planner", "lawnmower", "--regions", "0",
                 "--out", str(tmp_path / "bad")]) == 2
    assert main(["plan", str(f), "--planner", "lawnmower", "--regions", "3", "--jobs", "1",
                 "--out", str(tmp_path / "ok")]) == 0
    import json

    info = json.loads((tmp_path / "ok" / "plan.json").read_text())["info"]
    assert len(info["regions"]) == 3


def test_chain_paths_turns_paths_to_shorten_transits():
    a = RobotPath((Segment(Mode.EXPLORE, np.array([[0.0, 0.0], [1.0, 0.0]])),))
    b = RobotPath((Segment(Mode.EXPLORE, np.array([[3.0, 0.0], [1.5, 0.0]])),))
    joined = chain_paths([a, b], box(-1, -1, 4, 1))
    assert [s.mode for s in joined.segments] == [Mode.EXPLORE, Mode.TRANSIT, Mode.EXPLORE]
    assert joined.length == pytest.approx(1.0 + 0.5 + 1.5)


def test_processes_give_the_same_plan():
    sc = _site(*_fixed_site(), 3)
    here = plan_regions(sc, planner="lawnmower", seed=5, regions=4, jobs=1)
    pool = plan_regions(sc, planner="lawnmower", seed=5, regions=4, jobs=2)
    assert pool.to_json() == here.to_json()


def test_dask_gives_the_same_plan_as_local():
    distributed = pytest.importorskip("distributed")
    sc = _site(*_fixed_site(), 3)
    local = plan_regions(sc, planner="lawnmower", seed=1, regions=4, jobs=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = plan_regions(sc, planner="lawnmower", seed=1, regions=4,
                              scheduler=cluster.scheduler_address)
    assert remote.to_json() == local.to_json()


def test_start_poses_are_matched_to_the_joined_paths():
    ws, cracks = _fixed_site()
    starts = np.array([[0.1, 0.1, 0.0], [2.9, 2.9, 0.0], [1.5, 0.2, 1.0]])
    sc = _site(ws, cracks, 3).replace(start_poses=starts)
    p = plan_regions(sc, planner="lawnmower", regions=4, jobs=1)
    assert_plan_ok(p)
    firsts = np.array([r.segments[0].xy[0] for r in p.robots])
    assert np.allclose(firsts, starts[:, :2])


def test_region_joined_plans_are_deconflicted_as_a_whole():
    """plan_regions(deconflict=True), the CLI's default: the joined team has no close
    approach left in nominal time (or reports what it could not resolve), keeps every
    invariant, and differs from the plain join only by waits and pull-overs."""
    ws, cracks = _fixed_site()
    sc = _site(ws, cracks, 3)
    plain = plan_regions(sc, planner="lawnmower", regions=3, jobs=1)
    p = plan_regions(sc, planner="lawnmower", regions=3, jobs=1, deconflict=True)
    assert_plan_ok(p)
    rep = p.info["deconfliction"]
    assert p.metrics["conflicts_timed"] == 0 or rep["unresolved"] > 0
    assert p.metrics["total_path_length_m"] == pytest.approx(
        plain.metrics["total_path_length_m"] + rep["pullover_length_m"])
    assert p.metrics["task_time_s"] >= plain.metrics["task_time_s"] - 1e-9
    assert "deconfliction" not in plain.info


@settings(max_examples=25, deadline=None)
@given(k=st.integers(1, 4), n=st.integers(0, 12), seed=st.integers(0, 10_000))
def test_true_free_area_is_the_whole_band_formula(k, n, seed):
    """true_free_area (each region against the buffers that reach it) equals its
    definition: the regions' A_w less their overlap with the r-band of every service
    line near a border, the band taken whole."""
    rng = np.random.default_rng(seed)
    r = 0.236
    regions, results = [], []
    for i in range(k):
        for j in range(k):
            lo = np.array([i * 4.7, j * 4.5])
            p = rng.uniform(lo, lo + [4.7, 4.5], (n, 2))
            q = np.clip(p + rng.normal(0, 0.8, (n, 2)), lo, lo + [4.7, 4.5])
            lines = np.stack([p, q], axis=1) if n else np.zeros((0, 2, 2))
            cell = box(*lo, *(lo + [4.7, 4.5]))
            own = shapely.union_all(shapely.buffer(shapely.linestrings(lines), r)) if n else None
            free = cell if own is None else cell.difference(own)
            regions.append(SimpleNamespace(polygon=cell))
            results.append(SimpleNamespace(free=free, service_lines=lines))
    got = true_free_area(results, regions, r)
    lines = np.concatenate([res.service_lines for res in results])
    want = float(sum(res.free.area for res in results))
    if len(lines):
        borders = shapely.union_all([reg.polygon.boundary for reg in regions])
        geoms = shapely.linestrings(lines)
        near = shapely.STRtree(geoms).query(borders, predicate="dwithin", distance=r)
        if len(near):
            band = shapely.union_all(shapely.buffer(geoms[np.unique(near)], r, quad_segs=16))
            want -= float(shapely.area(shapely.intersection(
                [res.free for res in results], band)).sum())
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
