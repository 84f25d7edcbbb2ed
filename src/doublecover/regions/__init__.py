"""Regions for large sites: cut, plan each region on its own, join into one plan.

A large site is cut into regions of ``region_work`` seconds of nominal work
(:func:`default_region_work`: 1,600 s on sites of up to about 50 paper
tiles' work, 800 s on larger ones), each planned on its own (any planner, in parallel on
processes or Dask) and joined into one :class:`~doublecover.trajectory.Plan`
with the whole site's metrics.  Not :mod:`doublecover.decomposition.regions`.

Choices
-------
Nominal work of a piece of the site [s]: ``L / v_s + max(0, A - 2 r L) /
(2 r v_e)``, crack length L serviced at v_s plus what the service does not
sense already (its 2r-wide band) swept in lanes 2r apart at v_e.  Regions
are balanced on it, not on area.

Cutting and robots, one recursive bisection of the site's bounding box in
the planning frame (lanes along y), across the longer side.  A cell with
n > 1 robots is cut n // 2 : n - n // 2 of its work, its K regions in
proportion; a cell with one robot into its k regions, k // 2 : k - k // 2,
all driven by that robot; a cell meant for one region is a region, planned
with all its robots.  So the cuts balance every robot's work (no integer
apportionment), N >= K gives each region a robot, and N < K gives each
robot a run of neighbouring regions (depth-first order), driven in order,
each forwards or backwards as a dynamic programme finds shortest, joined by
free-path transits (the only place a robot leaves its own regions).

The cut line: among candidate lines within :data:`BALANCE_WINDOW` of a
region's work from the balanced one, the one crossing the fewest crack
segments.  A crack still crossing a border is cut there, each piece
serviced by the region holding it (as S-mSCC does at strip borders; pieces
under :data:`~doublecover.routing.baselines.MIN_PIECE` dropped).  Each side
must keep some crack and stay one connected polygon.

``K = auto``: one region per ``region_work`` of work (by default
:data:`COMPACT_REGION_WORK_S`, 1,600 s, on sites of less than
:data:`COMPACT_SITE_WORK_S`, and :data:`REGION_WORK_S`, 800 s, on larger
ones), no cut below :data:`AUTO_MIN_REGIONS` regions' worth (paper-sized maps
plan whole).
Region k's seed is ``SeedSequence([seed, k])``: the plan depends on the
seed and the cut only, never on where or in which order regions ran.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from doublecover.errors import InvalidScenarioError
from doublecover.graphs import free_path
from doublecover.metrics import evaluate
from doublecover.pipeline import plan, prepare
from doublecover.regions.cut import (
    AUTO_MIN_REGIONS,
    COMPACT_REGION_WORK_S,
    COMPACT_SITE_WORK_S,
    REGION_WORK_S,
    Region,
    auto_regions,
    cut_site,
    default_region_work,
    nominal_work,
    site_work,
)
from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.schedule import deconflict as deconflict_paths
from doublecover.trajectory import Mode, Plan, RobotPath, Segment

__all__ = ["AUTO_MIN_REGIONS", "COMPACT_REGION_WORK_S", "COMPACT_SITE_WORK_S", "REGION_WORK_S",
           "Region", "RegionResult", "RegionTask", "auto_regions", "chain_paths", "cut_site",
           "default_region_work", "join_plans", "nominal_work", "site_work",
           "plan_region", "plan_regions", "region_owners", "region_seed", "resolve_regions",
           "run_tasks", "true_free_area"]


# ----------------------------------------------------------------- planning

@dataclass(frozen=True)
class RegionTask:
    """What one worker plans: a region's own scenario, the planner and its seed."""

    index: int
    scenario: Scenario
    planner: str
    seed: int


@dataclass(frozen=True)
class RegionResult:
    """A planned region.

    Attributes
    ----------
    index : int
    plan : Plan
        The region's own plan (world frame, the region's metrics).
    service_lines : (E, 2, 2) float array [m]
        The region's service segments (G_c edges), world frame.
    free : Polygon or MultiPolygon
        The region's A_w (the region minus its own A_c), world frame.
    max_edge : int
        Largest G_sim edge id in the plan (-1 if none).
    """

    index: int
    plan: Plan
    service_lines: np.ndarray
    free: Any
    max_edge: int


def plan_region(task: RegionTask) -> RegionResult:
    """Plan one region (the function the workers run)."""
    prep = prepare(task.scenario)
    result = plan(task.scenario, planner=task.planner, seed=task.seed, prepared=prep)
    cg = prep.problem.crack_graph
    lines = (np.stack([cg.nodes[[e.u for e in cg.edges]], cg.nodes[[e.v for e in cg.edges]]],
                      axis=1) if cg.edges else np.zeros((0, 2, 2)))
    free = prep.problem.decomposition.free
    th = task.scenario.sweep_angle
    if th != 0.0:
        c, s = math.cos(th), math.sin(th)
        lines = lines @ np.array([[c, -s], [s, c]]).T
        free = affinity.rotate(free, th, origin=(0, 0), use_radians=True)
    edges = [s.edge for p in result.robots for s in p.segments if s.edge is not None]
    return RegionResult(task.index, result, lines, free, max(edges, default=-1))


def region_seed(seed: int, index: int) -> int:
    """The seed of region ``index`` of a plan with ``seed``.

    >>> region_seed(0, 3) == region_seed(0, 3) != region_seed(0, 4)
    True
    """
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def run_tasks(tasks: Sequence[RegionTask], *, jobs: int | None = None,
              scheduler: str | None = None) -> list[RegionResult]:
    """Plan ``tasks`` here (``jobs`` 1), on local processes or a Dask cluster, in task order."""
    if scheduler is not None:
        from distributed import Client

        client = Client(scheduler)
        try:
            futures = client.map(plan_region, list(tasks), pure=False)
            results = client.gather(futures)
        finally:
            client.close()
    else:
        n = jobs if jobs is not None else (os.cpu_count() or 1)
        if n <= 1 or len(tasks) <= 1:
            results = [plan_region(t) for t in tasks]
        else:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(n, len(tasks))) as pool:
                results = list(pool.map(plan_region, tasks, chunksize=1))
    return sorted(results, key=lambda r: r.index)


# ----------------------------------------------------------------- joining

def _renumbered(path: RobotPath, offset: int) -> RobotPath:
    if offset == 0:
        return path
    return RobotPath(tuple(s if s.edge is None else dataclasses.replace(s, edge=s.edge + offset)
                           for s in path.segments))


def chain_paths(paths: Sequence[RobotPath], workspace: Polygon) -> RobotPath:
    """One robot's regions in order, each forwards or backwards, joined by transits.

    The directions minimise the total transit length (a dynamic programme
    over the two directions of each path); transits are free paths in W.
    """
    paths = [p for p in paths if p.segments]
    if not paths:
        return RobotPath(())
    ends = [((p.segments[0].xy[0], p.segments[-1].xy[-1]),
             (p.segments[-1].xy[-1], p.segments[0].xy[0])) for p in paths]
    cost = np.zeros(2)
    back: list[np.ndarray] = []
    for i in range(1, len(paths)):
        hop = np.array([[np.linalg.norm(ends[i - 1][a][1] - ends[i][b][0]) for b in (0, 1)]
                        for a in (0, 1)])
        total = cost[:, None] + hop
        back.append(np.argmin(total, axis=0))
        cost = total.min(axis=0)
    d = [int(np.argmin(cost))]
    for b in reversed(back):
        d.append(int(b[d[-1]]))
    d.reverse()
    segs: list[Segment] = []
    for p, di in zip(paths, d, strict=True):
        q = p if di == 0 else RobotPath(tuple(s.reversed() for s in reversed(p.segments)))
        if segs and not np.allclose(segs[-1].xy[-1], q.segments[0].xy[0], rtol=0, atol=1e-12):
            segs.append(Segment(Mode.TRANSIT, free_path(segs[-1].xy[-1], q.segments[0].xy[0],
                                                        workspace)))
        segs += q.segments
    return RobotPath(tuple(segs))


def true_free_area(results: Sequence[RegionResult], regions: Sequence[Region], r: float
                   ) -> float:
    """area(A_w) of the whole site: the regions' A_w less what neighbours' service senses."""
    total = float(sum(res.free.area for res in results))
    lines = np.concatenate([res.service_lines for res in results])
    if not len(lines):
        return total
    borders = shapely.union_all([reg.polygon.boundary for reg in regions])
    geoms = shapely.linestrings(lines)
    near = shapely.STRtree(geoms).query(borders, predicate="dwithin", distance=r)
    if not len(near):
        return total
    # Each region's A_w against the union of only the buffers that reach it: the whole
    # band against every region was quadratic in the number of regions (38 s at 1,000x).
    buffers = shapely.buffer(geoms[np.unique(near)], r, quad_segs=16)
    frees = np.array([res.free for res in results], dtype=object)
    fi, bi = shapely.STRtree(buffers).query(frees, predicate="intersects")
    order = np.argsort(fi, kind="stable")
    fi, bi = fi[order], bi[order]
    cut = np.flatnonzero(np.diff(fi)) + 1  # where the next region's pairs begin
    lost = 0.0
    if len(fi):
        for i, reach in zip(fi[np.r_[0, cut]], np.split(bi, cut), strict=True):
            band = shapely.union_all(buffers[reach])
            lost += float(shapely.area(shapely.intersection(frees[i], band)))
    return total - lost


def join_plans(scenario: Scenario, regions: Sequence[Region], results: Sequence[RegionResult],
               *, planner: str, seed: int, timings: dict[str, float],
               deconflict: bool = False) -> Plan:
    """One plan of the whole site from the region plans (a group of several regions is
    one robot's, chained in order), deconflicted as a whole with ``deconflict``."""
    groups: list[list[int]] = []
    for i, reg in enumerate(regions):
        if i and reg.group == regions[i - 1].group:
            groups[-1].append(i)
        else:
            groups.append([i])
    offsets = np.concatenate([[0], np.cumsum([res.max_edge + 1 for res in results])[:-1]])
    paths = [[_renumbered(p, int(offsets[res.index])) for p in res.plan.robots]
             for res in results]
    robots: list[RobotPath] = []
    owner: list[list[int]] = []
    for g in groups:
        if len(g) == 1:
            robots += paths[g[0]]
            owner += [[g[0]]] * len(paths[g[0]])
        else:
            robots.append(chain_paths([paths[i][0] for i in g], scenario.workspace))
            owner.append(list(g))
    if scenario.start_poses is not None:
        from doublecover.routing.split import assign_starts

        placed = assign_starts([list(p.segments) for p in robots], scenario.start_poses,
                               scenario.workspace)
        robots = [RobotPath(tuple(p)) for p in placed]
    info: dict[str, Any] = {}
    if deconflict and len(robots) > 1:
        t0 = time.perf_counter()
        joined, rep = deconflict_paths(tuple(robots), scenario.robot, space=scenario.centre_space)
        robots, info["deconfliction"] = list(joined), rep.to_dict()
        timings = {**timings, "schedule": time.perf_counter() - t0}
    t0 = time.perf_counter()
    free_area = true_free_area(results, regions, scenario.robot.r)
    service_length = float(sum(res.plan.metrics["service_length_m"] for res in results))
    timings = {**timings, "region_join": time.perf_counter() - t0}
    info |= {"regions": [
        {"index": i, "work_s": round(reg.work, 3), "area_m2": round(reg.polygon.area, 6),
         "bounds": [round(v, 9) for v in reg.polygon.bounds], "cracks": len(reg.cracks),
         "robots": [j for j, o in enumerate(owner) if i in o],
         "seed": region_seed(seed, i)}
        for i, reg in enumerate(regions)],
        "region_groups": groups}
    out = Plan(planner=planner, scenario=scenario, robots=tuple(robots),
               connection_length=float(sum(res.plan.connection_length for res in results)),
               timings=timings, info=info, seed=seed)
    return out.with_metrics(evaluate(out, service_length=service_length, free_area=free_area,
                                     timings=timings))


def region_owners(plan_: Plan) -> list[list[int]]:
    """For each robot of a region-joined plan, the regions it works in."""
    regs = plan_.info.get("regions", [])
    return [[r["index"] for r in regs if j in r["robots"]] for j in range(len(plan_.robots))]


def resolve_regions(scenario: Scenario, regions: int | str,
                    region_work: float | None = None) -> int:
    """``auto`` or a number of regions, as a number (1: plan the site whole)."""
    if isinstance(regions, str):
        if regions.strip().lower() == "auto":
            return auto_regions(scenario, region_work)
        try:
            regions = int(regions)
        except ValueError:
            raise InvalidScenarioError(
                f"--regions must be 'auto' or a whole number >= 1, got {regions!r}") from None
    if isinstance(regions, bool) or not isinstance(regions, (int, np.integer)) or regions < 1:
        raise InvalidScenarioError(f"the number of regions must be >= 1, got {regions!r}")
    return int(regions)


def plan_regions(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0,
                 regions: int | str = "auto", jobs: int | None = None,
                 scheduler: str | None = None,
                 extra_timings: dict[str, float] | None = None,
                 region_work: float | None = None,
                 runner: Callable[[Sequence[RegionTask]], Iterable[RegionResult]] | None = None,
                 deconflict: bool = False) -> Plan:
    """Plan a site in regions (module docstring), or whole when it is small.

    Parameters
    ----------
    scenario : Scenario
    planner : str
        Any registered planner; each region is planned with it.
    seed : int
        Region k is planned with :func:`region_seed` ``(seed, k)``.
    regions : int or ``"auto"``
        Number of regions K; 1 (or ``auto`` on a small site) plans the site
        whole with :func:`doublecover.pipeline.plan`, exactly as without regions.
    jobs : int, optional
        Local worker processes (default: every core); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler; the plan is the same as local.
    extra_timings : dict, optional
        Stage times measured before the scenario existed (crack extraction).
    region_work : float, optional
        Nominal work per region [s] of ``auto`` (:func:`auto_regions`; default
        :func:`default_region_work` of the site's work).
    runner : callable, optional
        Replaces :func:`run_tasks` (tests).
    deconflict : bool
        Deconflict the joined plan in time (:func:`join_plans`; the CLI's default).

    Returns
    -------
    Plan
        With the whole site's metrics; ``info["regions"]`` lists each region's
        bounds, work, robots and seed.
    """
    k = resolve_regions(scenario, regions, region_work)
    if k == 1:
        return plan(scenario, planner=planner, seed=seed, extra_timings=extra_timings,
                    deconflict=deconflict)
    t0 = time.perf_counter()
    cut = cut_site(scenario, k)
    tasks = [RegionTask(i, scenario.replace(
        workspace=reg.polygon, cracks=CrackNetwork(reg.cracks), start_poses=None,
        team=TeamParams(n_robots=reg.robots, alpha=scenario.team.alpha),
        name=f"{scenario.name}-region{i}"), planner, region_seed(seed, i))
        for i, reg in enumerate(cut)]
    t1 = time.perf_counter()
    results = list(runner(tasks) if runner is not None
                   else run_tasks(tasks, jobs=jobs, scheduler=scheduler))
    t2 = time.perf_counter()
    timings = {**dict(extra_timings or {}), "region_cut": t1 - t0, "regions": t2 - t1}
    return join_plans(scenario, cut, results, planner=planner, seed=seed, timings=timings,
                      deconflict=deconflict)
