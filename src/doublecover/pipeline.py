"""The one function that knows the order of the stages: :func:`plan`.

scenario -> crack graph G_c -> regions and decomposition (G_w) -> G_aug /
G_sim -> planner (tours, realisation, split) -> metrics.  A non-zero sweep
angle rotates the scenario so that every stage sweeps along x, and rotates
the trajectories back at the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from shapely import affinity

from doublecover.cracks.graph import build_crack_graph
from doublecover.decomposition import decompose
from doublecover.graphs import build_global_graphs
from doublecover.metrics import evaluate
from doublecover.routing import PlanningProblem, get_planner
from doublecover.scenario import Scenario
from doublecover.trajectory import Plan, RobotPath, Segment


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def to_planning_frame(scenario: Scenario) -> Scenario:
    """The scenario rotated by ``-sweep_angle`` about the origin (sweep along x)."""
    th = scenario.sweep_angle
    if th == 0.0:
        return scenario
    R = _rotation(-th)
    poses = None
    if scenario.start_poses is not None:
        sp = scenario.start_poses.copy()
        sp[:, :2] = sp[:, :2] @ R.T
        sp[:, 2] -= th
        poses = sp
    return scenario.replace(
        workspace=affinity.rotate(scenario.workspace, -th, origin=(0, 0), use_radians=True),
        cracks=scenario.cracks.transformed(R), start_poses=poses, sweep_angle=0.0)


def _rotate_paths(robots: tuple[RobotPath, ...], angle: float) -> tuple[RobotPath, ...]:
    if angle == 0.0:
        return robots
    R = _rotation(angle)
    return tuple(RobotPath(tuple(
        Segment(s.mode, s.xy @ R.T, None if s.crack is None else s.crack @ R.T, s.edge)
        for s in p.segments)) for p in robots)


@dataclass(frozen=True)
class Prepared:
    """The planning problem and the time each preparation stage took [s]."""

    problem: PlanningProblem
    timings: dict[str, float]


def prepare(scenario: Scenario) -> Prepared:
    """Stages 2-6: G_c, decomposition, G_aug and G_sim, in the planning frame."""
    frame = to_planning_frame(scenario)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    crack_graph = build_crack_graph(frame.cracks, a=frame.robot.a, kappa_max=frame.robot.kappa_max)
    t1 = time.perf_counter()
    service_lines = [crack_graph.nodes[[e.u, e.v]] for e in crack_graph.edges]
    decomposition = decompose(frame.workspace, service_lines, r=frame.robot.r)
    t2 = time.perf_counter()
    graphs = build_global_graphs(decomposition, crack_graph, workspace=frame.workspace,
                                 r=frame.robot.r)
    t3 = time.perf_counter()
    timings.update(crack_graph=t1 - t0, decomposition=t2 - t1, graphs=t3 - t2)
    return Prepared(PlanningProblem(frame, crack_graph, decomposition, graphs), timings)


def plan(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0,
         extra_timings: Mapping[str, float] | None = None,
         prepared: Prepared | None = None) -> Plan:
    """Plan a double-coverage mission.

    Parameters
    ----------
    scenario : Scenario
    planner : str
        A name from :func:`doublecover.routing.planner_names`.
    seed : int
        Seed of the planner's random generator: same seed, same plan.
    extra_timings : mapping, optional
        Stage times measured before the scenario existed (crack extraction
        from an image), added to ``planning_time_by_stage``.
    prepared : Prepared, optional
        Reuse stages 2-6 from :func:`prepare` (benchmarks comparing planners).

    Returns
    -------
    Plan
        With ``metrics`` filled in.
    """
    run = get_planner(planner)
    prep = prepare(scenario) if prepared is None else prepared
    problem = prep.problem
    t0 = time.perf_counter()
    result = run(problem, np.random.default_rng(seed))
    t1 = time.perf_counter()
    timings = {**dict(extra_timings or {}), **prep.timings, "routing": t1 - t0}
    robots = _rotate_paths(result.robots, scenario.sweep_angle)
    out = Plan(planner=planner, scenario=scenario, robots=robots,
               connection_length=result.connection_length, timings=timings,
               info=result.info, seed=seed)
    metrics = evaluate(out, service_length=problem.crack_graph.service_length,
                       free_area=float(problem.decomposition.free.area), timings=timings)
    return out.with_metrics(metrics)
