"""The one function that knows the order of the stages: :func:`plan`.

scenario -> crack graph G_c -> regions and decomposition (G_w) -> G_aug /
G_sim -> planner (tours, realisation, split) -> timed schedule (waits that
deconflict the robots, :mod:`doublecover.schedule`) -> metrics.  A non-zero sweep
angle rotates the scenario so that every stage sweeps along x, and rotates
the trajectories back at the end.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon

from doublecover.cracks.graph import build_crack_graph
from doublecover.decomposition import decompose
from doublecover.graphs import build_global_graphs
from doublecover.metrics import evaluate
from doublecover.routing import Conditions, PlanningProblem, RoutingResult, get_planner
from doublecover.scenario import Scenario
from doublecover.schedule import DeconflictionReport, ScheduleSettings, makespan
from doublecover.schedule import deconflict as deconflict_paths
from doublecover.trajectory import Plan, RobotPath, team_objective


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _rotated_poses(poses: np.ndarray, angle: float) -> np.ndarray:
    """(K, 3) poses turned by ``angle`` about the origin (positions and headings)."""
    out = np.array(poses, dtype=float)
    out[:, :2] = out[:, :2] @ _rotation(angle).T
    out[:, 2] += angle
    return out


def to_planning_frame(scenario: Scenario) -> Scenario:
    """The scenario rotated by ``-sweep_angle`` about the origin (sweep along x)."""
    th = scenario.sweep_angle
    if th == 0.0:
        return scenario
    R = _rotation(-th)
    poses = None
    if scenario.start_poses is not None:
        poses = _rotated_poses(scenario.start_poses, -th)
    team = scenario.team
    if team.depots is not None:
        depots = _rotated_poses(np.array(team.depots, dtype=float), -th)
        team = dataclasses.replace(team, depots=tuple(map(tuple, depots.tolist())))

    def turn(g: Polygon) -> Polygon:
        return affinity.rotate(g, -th, origin=(0, 0), use_radians=True)

    return scenario.replace(
        workspace=turn(scenario.workspace), cracks=scenario.cracks.transformed(R),
        start_poses=poses, team=team, sweep_angle=0.0,
        obstacles=tuple(turn(o) for o in scenario.obstacles))


def centre_frame(frame: Scenario) -> tuple[Scenario, Polygon | MultiPolygon | None]:
    """A planning-frame scenario whose workspace is the centre space F, and S.

    On a site with obstacles every stage plans inside F (W minus the
    inflated obstacles, a polygon with holes) and senses S (W minus the
    obstacles); without obstacles the scenario is returned as it is, with None.
    """
    if not frame.obstacles:
        return frame, None
    return frame.replace(workspace=frame.centre_space, obstacles=()), frame.sensing_region


def _rotate_paths(robots: tuple[RobotPath, ...], angle: float) -> tuple[RobotPath, ...]:
    if angle == 0.0:
        return robots
    R = _rotation(angle)
    return tuple(RobotPath(tuple(
        dataclasses.replace(s, xy=s.xy @ R.T, crack=None if s.crack is None else s.crack @ R.T)
        for s in p.segments)) for p in robots)


@dataclass(frozen=True)
class Prepared:
    """The planning problem and the time each preparation stage took [s]."""

    problem: PlanningProblem
    timings: dict[str, float]


#: The lane half-spacing of the SCC reference code, as a fraction of r: lanes
#: r sqrt(2) apart (the paper's published setting).
PAPER_H_FRACTION = 0.5 * math.sqrt(2.0)


def prepare(scenario: Scenario, *, paper_conditions: bool = False) -> Prepared:
    """Stages 2-6: G_c, decomposition, G_aug and G_sim, in the planning frame.

    ``paper_conditions``: the paper's published setting: lanes per cell,
    r sqrt(2) apart, and the baselines' tours realised as traversed
    (:class:`doublecover.routing.Conditions`).
    """
    frame, sensing = centre_frame(to_planning_frame(scenario))
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    crack_graph = build_crack_graph(frame.cracks, a=frame.robot.a, kappa_max=frame.robot.kappa_max,
                                    workspace=frame.workspace)
    t1 = time.perf_counter()
    service_lines = [crack_graph.nodes[[e.u, e.v]] for e in crack_graph.edges]
    if paper_conditions:
        decomposition = decompose(frame.workspace, service_lines, r=frame.robot.r,
                                  h_max=PAPER_H_FRACTION * frame.robot.r, layout="cell",
                                  sensing=sensing)
    else:
        decomposition = decompose(frame.workspace, service_lines, r=frame.robot.r,
                                  sensing=sensing)
    t2 = time.perf_counter()
    graphs = build_global_graphs(decomposition, crack_graph, workspace=frame.workspace,
                                 r=frame.robot.r)
    t3 = time.perf_counter()
    timings.update(crack_graph=t1 - t0, decomposition=t2 - t1, graphs=t3 - t2)
    problem = PlanningProblem(frame, crack_graph, decomposition, graphs,
                              conditions=Conditions(paper=paper_conditions), sensing=sensing)
    return Prepared(problem, timings)


def candidate_sweep_angles(scenario: Scenario) -> list[float]:
    """Sweep angles worth trying [rad], in [0, pi): 0, pi/2, and the principal
    directions of the site (its minimum rotated rectangle's long side) and of
    the cracks (length-weighted mean of the doubled segment angles), each
    also turned by pi/2; duplicates within one degree dropped.

    Examples
    --------
    >>> from doublecover.scenario import CrackNetwork
    >>> cracks = CrackNetwork.from_lists([[(1, 1), (3, 1)], [(1, 0.5), (2, 1.5)]])
    >>> sc = Scenario(workspace=Scenario.rectangle(4.0, 2.0), cracks=cracks)
    >>> [round(math.degrees(a)) for a in candidate_sweep_angles(sc)]
    [0, 90, 18, 108]
    """
    angles = [0.0, 0.5 * math.pi]
    rect = np.asarray(scenario.workspace.minimum_rotated_rectangle.exterior.coords)
    if len(rect) >= 3:
        sides = np.diff(rect[:3], axis=0)
        long_side = sides[int(np.argmax(np.linalg.norm(sides, axis=1)))]
        angles.append(math.atan2(long_side[1], long_side[0]))
    segs = [np.diff(p, axis=0) for p in scenario.cracks.polylines if len(p) > 1]
    if segs:
        d = np.vstack(segs)
        w = np.linalg.norm(d, axis=1)
        th = np.arctan2(d[:, 1], d[:, 0])
        z = np.sum(w * np.exp(2j * th))
        if abs(z) > 1e-9 * w.sum():
            angles.append(0.5 * float(np.angle(z)))
    out: list[float] = []
    for a in angles:
        for b in (a, a + 0.5 * math.pi):
            b = b % math.pi
            if all(min(abs(b - c), math.pi - abs(b - c)) > math.radians(1.0) for c in out):
                out.append(b)
    return out


def plan_auto_angle(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0,
                    extra_timings: Mapping[str, float] | None = None,
                    rank_with: str | None = "g-mscc", deconflict: bool = False) -> Plan:
    """:func:`plan` at the best of :func:`candidate_sweep_angles`.

    Each candidate angle is prepared and planned with ``rank_with`` (a fast
    planner; None: ``planner`` itself); the requested planner then runs at the
    angle whose plan had the least ``sum L + alpha max t_f``.  The plan's
    ``info`` lists the objective of every angle tried; the preparation of the
    other angles counts in ``planning_time_by_stage["sweep_angle"]``.
    """
    t0 = time.perf_counter()
    ranker = planner if rank_with is None else rank_with
    if ranker == "scc" and scenario.team.n_robots > 1:
        ranker = "g-mscc"
    tried: dict[float, tuple[float, Prepared]] = {}
    for angle in candidate_sweep_angles(scenario):
        sc = scenario.replace(sweep_angle=angle)
        prep = prepare(sc)
        trial = plan(sc, planner=ranker, seed=seed, prepared=prep, deconflict=False)
        tried[angle] = (_objective(trial), prep)
    best = min(tried, key=lambda a: (tried[a][0], a))
    search = time.perf_counter() - t0
    out = plan(scenario.replace(sweep_angle=best), planner=planner, seed=seed,
               extra_timings={**dict(extra_timings or {}), "sweep_angle": search},
               prepared=tried[best][1], deconflict=deconflict)
    info = {**out.info, "sweep_angle_deg": math.degrees(best),
            "sweep_angle_objectives_m": {f"{math.degrees(a):.1f}": round(v, 3)
                                         for a, (v, _) in tried.items()}}
    return dataclasses.replace(out, info=info)


#: Plans the deconfliction schedules at most: the planner's own, then its
#: alternatives (:attr:`RoutingResult.alternatives`) in the order of their objective.
DECONFLICT_CANDIDATES = 6


def _deconflict_best(result: RoutingResult, scenario: Scenario,
                     schedule: ScheduleSettings | None
                     ) -> tuple[RoutingResult, tuple[RobotPath, ...], dict[str, Any]]:
    """The planner's plan, or one of its alternatives, deconflicted: of those no dearer
    in ``sum L + alpha max t_f`` than the planner's own plan after its waits, the one
    with the least makespan after its waits.

    Waits on a balanced team cost makespan nearly one for one, and how many a
    plan needs depends on when its robots meet, which nominal cost does not
    see: a plan 0.5 % dearer may need no waiting at all.  The planner's own
    plan is deconflicted first; its objective after, J, bounds the rest.  The
    alternatives follow in the order of their nominal objective, up to
    :data:`DECONFLICT_CANDIDATES` deconflicted plans in all: since
    deconfliction lowers neither objective nor makespan, the search stops at
    the first alternative whose nominal objective reaches J, and skips one
    whose nominal makespan is no shorter than the best found after waits, or
    whose objective equals one tried (the same split found twice).  Returns
    the chosen plan (as the planner's result), its deconflicted paths and the
    report for ``info``, with the planner's own plan's nominal makespan and
    objective to measure the growth against.
    """
    robot, alpha = scenario.robot, scenario.team.alpha

    def scheduled(res: RoutingResult) -> tuple[tuple[RobotPath, ...], DeconflictionReport]:
        return deconflict_paths(_rotate_paths(res.robots, scenario.sweep_angle), robot,
                                settings=schedule, space=scenario.centre_space)

    own = team_objective(result.robots, robot, alpha)
    paths, rep = scheduled(result)
    bound = team_objective(paths, robot, alpha)
    best = (rep.makespan_after_s, bound, "planner", result, paths, rep)
    tried, n_scheduled = [own], 1  # objectives as ranked, to skip a split found twice
    for alt in sorted(result.alternatives, key=lambda a: a.objective):
        if alt.objective >= bound or n_scheduled >= DECONFLICT_CANDIDATES:
            break
        if any(abs(alt.objective - t) <= 1e-9 * abs(t) for t in tried):
            continue
        tried.append(alt.objective)
        res = alt.build()
        if makespan(res.robots, robot) >= best[0] - 1e-9:
            continue
        paths, rep = scheduled(res)
        n_scheduled += 1
        value = team_objective(paths, robot, alpha)
        if value <= bound * (1 + 1e-12) and rep.makespan_after_s < best[0] - 1e-9:
            best = (rep.makespan_after_s, value, alt.name, res, paths, rep)
    _, value, chosen, res, paths, rep = best
    report = {**rep.to_dict(), "plans_scheduled": n_scheduled, "chosen": chosen,
              "planner_makespan_s": makespan(result.robots, robot),
              "planner_objective_m": own, "objective_m": value,
              "planner_objective_after_m": bound}
    return res, paths, report


def _objective(p: Plan) -> float:
    m = p.metrics
    return float(m["total_path_length_m"]) + p.scenario.team.alpha * float(m["task_time_s"])


def plan(scenario: Scenario, *, planner: str = "hcmr", seed: int = 0,
         extra_timings: Mapping[str, float] | None = None,
         prepared: Prepared | None = None, deconflict: bool = False,
         schedule: ScheduleSettings | None = None) -> Plan:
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
    deconflict : bool, optional
        Insert waits (and, where no wait on the path helps, pull-overs
        beside it inside the free space) so that no two robots come closer
        than the safety distance in nominal time
        (:func:`doublecover.schedule.deconflict`), when there is more than
        one robot.  Off by default in the library: it
        costs up to seconds a plan (more than routing on small maps), and the
        benchmarks compare planners on their routes; ``doublecover plan`` and
        ``demo`` switch it on (``--no-deconflict`` off).  The report is
        ``info["deconfliction"]``.
    schedule : ScheduleSettings, optional
        Sampling step, safety distance and margin of the deconfliction.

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
    info = dict(result.info)
    connection = result.connection_length
    if deconflict and scenario.team.n_robots > 1:
        result, robots, report = _deconflict_best(result, scenario, schedule)
        timings["schedule"] = time.perf_counter() - t1
        connection = result.connection_length
        info = {**result.info, "deconfliction": report}
    out = Plan(planner=planner, scenario=scenario, robots=robots,
               connection_length=connection, timings=timings,
               info=info, seed=seed)
    metrics = evaluate(out, service_length=problem.crack_graph.service_length,
                       free_area=float(problem.decomposition.to_sense.area), timings=timings,
                       safety_distance=None if schedule is None else schedule.safety_distance)
    return out.with_metrics(metrics)
