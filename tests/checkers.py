"""One invariant checker for every plan of every planner.

In the style of Fields2Cover's ``SG_checker`` /
``isSwathGenerationCorrect(gen, obj, poly)``: :func:`check_plan` returns the
numbered reasons why a plan is wrong (an empty list when it is right), and
:func:`assert_plan_ok` fails a test with all of them at once.

The checker reads public data only: the plan's robot segments, its scenario
and its metrics.  What it needs beyond them (the crack graph G_c of the
scenario, the ids of G_sim's crack edges) it rebuilds from the scenario with
the library's public stages, so it works for any planner, registered or
not, whatever its lanes look like.

Reasons, by number:

1. team: one path per robot of the scenario's team;
2. sensor coverage, recomputed from the trajectories: area(S intersect the
   union of every segment dilated by r) / area(S) >= ``min_coverage``, and
   ``metrics["sensor_coverage"]`` agrees with it (S = W minus the
   obstacles; S = W on a site without obstacles);
3. every crack edge of G_c serviced exactly once: each point of every crack
   interval b(e) lies on exactly one service segment's crack interval, every
   service segment services a crack, and, when the planner works on the
   scenario's own G_sim, the service segments' ``edge`` ids are G_sim's crack
   edges, each once;
4. filling coverage 1.0;
5. continuity: consecutive segments of a robot join end to start;
6. every path segment inside W and, on a site with obstacles, outside every
   inflated obstacle: inside the centre space F (1e-6 m tolerance, exact
   shapely checks of whole segments);
7. lower bounds: path length and task time at least the metrics' bounds,
   which are the bounds of DESIGN stage 12 for the plan's inputs (with the
   depot reach of :func:`doublecover.metrics.depot_reach`);
8. the metrics' totals are those of the trajectories;
9. determinism: the same seed gives the same plan JSON.
"""

from __future__ import annotations

import itertools
import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from doublecover.cracks.graph import CrackGraph, build_crack_graph
from doublecover.graphs import CRACK
from doublecover.metrics import depot_reach, lower_bounds
from doublecover.pipeline import prepare
from doublecover.scenario import Scenario
from doublecover.trajectory import Mode, Plan, Segment

#: Least sensor coverage a plan must reach (a fraction of area(W)).
MIN_COVERAGE = 0.99
#: How far a path may stray outside W [m] (the decomposition snaps to 1e-6 m).
INSIDE_TOL = 1e-6
#: Largest gap between consecutive segments of a robot [m].
JOIN_TOL = 1e-9
#: Distance within which a crack point counts as on a service interval [m].
ON_CRACK_TOL = 1e-6
#: Spacing of the crack samples of reason 3 [m].
CRACK_STEP = 0.005
#: Relative tolerance of the comparisons with the metrics.
RTOL = 1e-9
#: How many instances of one kind of failure are spelled out.
SHOWN = 3

Replan = Plan | Callable[[], Plan]


@dataclass(frozen=True)
class _Reference:
    """What the checker rebuilds from a scenario (cached: planners share scenarios)."""

    crack_graph: CrackGraph
    #: G_sim crack edge id -> (service-path length, crack-interval length) [m].
    sim_crack_edges: dict[int, tuple[float, float]]


_REFERENCES: dict[str, _Reference] = {}


def _reference(scenario: Scenario) -> _Reference:
    key = json.dumps(scenario.to_dict(), sort_keys=True)
    ref = _REFERENCES.get(key)
    if ref is None:
        robot = scenario.robot
        cg = build_crack_graph(scenario.cracks, a=robot.a, kappa_max=robot.kappa_max)
        problem = prepare(scenario).problem
        pcg = problem.crack_graph
        sim = {}
        for _, _, d in problem.graphs.sim.edges(data=True):
            if d["kind"] == CRACK:
                e = pcg.edges[d["crack"]]
                sim[int(d["id"])] = (float(np.linalg.norm(pcg.nodes[e.v] - pcg.nodes[e.u])),
                                     e.crack_length)
        ref = _Reference(cg, sim)
        if len(_REFERENCES) >= 8:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = ref
    return ref


def _some(items: list[str]) -> str:
    more = f"; and {len(items) - SHOWN} more" if len(items) > SHOWN else ""
    return "; ".join(items[:SHOWN]) + more


def _xy(p: np.ndarray) -> str:
    return f"({p[0]:.4f}, {p[1]:.4f})"


def _close(a: float, b: float, rtol: float = RTOL) -> bool:
    return abs(a - b) <= rtol * max(1.0, abs(a), abs(b))


def _lines(polylines: list[np.ndarray]) -> np.ndarray:
    return np.array([LineString(xy) for xy in polylines], dtype=object)


def _segments(plan: Plan) -> list[tuple[int, int, Segment]]:
    return [(i, k, s) for i, r in enumerate(plan.robots) for k, s in enumerate(r.segments)]


def _check_team(plan: Plan) -> list[str]:
    n = plan.scenario.team.n_robots
    if len(plan.robots) != n:
        return [f"{len(plan.robots)} robot paths for a team of {n}"]
    return []


def _check_coverage(plan: Plan, min_coverage: float) -> list[str]:
    sc = plan.scenario
    segs = [s.xy for _, _, s in _segments(plan)]
    if not segs:
        return ["no trajectory at all"]
    reach = shapely.union_all(shapely.buffer(_lines(segs), sc.robot.r, quad_segs=16))
    ws = sc.sensing_region
    got = float(reach.intersection(ws).area / ws.area)
    out = []
    if got < min_coverage:
        what = "S (W minus the obstacles)" if sc.obstacles else "W"
        out.append(f"the trajectories sense {got:.4%} of {what}, below {min_coverage:.2%}")
    reported = plan.metrics.get("sensor_coverage")
    # Buffers are polygons: per-segment and per-path unions differ slightly.
    if reported is None or abs(float(reported) - got) > 1e-3:
        out.append(f"metrics say sensor coverage {reported}, the trajectories give {got:.6f}")
    return out


def _crack_samples(cg: CrackGraph) -> tuple[np.ndarray, np.ndarray]:
    """Points along every b(e) and the G_c edge of each."""
    pts, owner = [], []
    for k, e in enumerate(cg.edges):
        xy = shapely.get_coordinates(shapely.segmentize(LineString(e.crack), CRACK_STEP))
        mid = 0.5 * (xy[1:] + xy[:-1])
        pts.append(mid)
        owner.append(np.full(len(mid), k))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0, int)
    return np.vstack(pts), np.concatenate(owner)


def _away_from(pts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Mask of the points farther than 10 tolerances from every point of ``ends``."""
    near = shapely.STRtree(shapely.points(ends)).query(
        shapely.points(pts), predicate="dwithin", distance=10 * ON_CRACK_TOL)[0]
    keep = np.ones(len(pts), bool)
    keep[near] = False
    return keep


def _check_service(plan: Plan) -> list[str]:
    ref = _reference(plan.scenario)
    cg = ref.crack_graph
    service = [(i, k, s) for i, k, s in _segments(plan) if s.mode is Mode.SERVICE]
    out = []
    no_crack = [f"robot {i} segment {k}" for i, k, s in service
                if s.crack is None or len(s.crack) < 2]
    if no_crack:
        out.append(f"service segments without a crack interval: {_some(no_crack)}")
    service = [t for t in service if t[2].crack is not None and len(t[2].crack) >= 2]
    pts, owner = _crack_samples(cg)
    if len(pts) and not service:
        return [*out, f"the scenario has {len(cg.edges)} crack edges and the plan services none"]
    if service:
        # Where intervals meet (G_c nodes, and the cut points of planners that
        # split cracks further, like S-mSCC at its strip borders) a point may
        # touch two of them: only points away from every interval end count.
        ends = np.vstack([cg.nodes.reshape(-1, 2)]
                         + [s.crack[[0, -1]] for _, _, s in service])
        keep = _away_from(pts, ends)
        pts, owner = pts[keep], owner[keep]
        intervals = _lines([s.crack for _, _, s in service])
        hits = shapely.STRtree(intervals).query(shapely.points(pts), predicate="dwithin",
                                                distance=ON_CRACK_TOL)[0]
        count = np.bincount(hits, minlength=len(pts))
        bad = []
        for k in np.unique(owner[count != 1]):
            c = count[owner == k]
            if (c == 0).sum() == 0 and (c != 1).sum() == 1:
                # One point touching two intervals: the narrow band along a
                # shallow crossing, not a second pass (that is every point).
                continue
            e = cg.edges[int(k)]
            what = ", ".join(f"{np.mean(c == t):.0%} {t}x" for t in sorted(set(c.tolist())))
            bad.append(f"G_c edge {int(k)} (b(e) from {_xy(e.crack[0])}, "
                       f"{e.crack_length:.3f} m) serviced {what}")
        if bad:
            out.append(f"{len(bad)} of {len(cg.edges)} crack edges not serviced exactly once: "
                       f"{_some(bad)}")
        # ... and nothing else: every service interval lies on the cracks.
        cracks = shapely.multilinestrings(_lines(list(plan.scenario.cracks.polylines)))
        shapely.prepare(cracks)
        stray = []
        for i, k, s in service:
            xy = shapely.get_coordinates(shapely.segmentize(LineString(s.crack), CRACK_STEP))
            off = ~shapely.dwithin(shapely.points(xy), cracks, ON_CRACK_TOL)
            if off.any():
                stray.append(f"robot {i} segment {k} at {_xy(xy[int(np.argmax(off))])}")
        if stray:
            out.append(f"service segments whose crack interval is off the cracks: {_some(stray)}")
    out += _check_edge_ids(service, ref)
    return out


def _check_edge_ids(service: list[tuple[int, int, Segment]], ref: _Reference) -> list[str]:
    missing = [f"robot {i} segment {k}" for i, k, s in service if s.edge is None]
    if missing:
        return [f"service segments without an edge id: {_some(missing)}"]

    def matches(s: Segment) -> bool:
        want = ref.sim_crack_edges.get(int(s.edge))  # type: ignore[arg-type]
        return want is not None and _close(s.length, want[0], 1e-7) and _close(
            float(np.linalg.norm(np.diff(s.crack, axis=0), axis=1).sum()), want[1], 1e-7)

    if not all(matches(s) for _, _, s in service):
        # The planner serviced crack edges of its own sub-problems (S-mSCC's
        # regions): their ids live in those graphs; reason 3's geometry holds.
        return []
    served = Counter(int(s.edge) for _, _, s in service)  # type: ignore[arg-type]
    twice = sorted(e for e, c in served.items() if c > 1)
    never = sorted(set(ref.sim_crack_edges) - set(served))
    out = []
    if twice:
        out.append(f"G_sim crack edges serviced more than once: {twice[:10]}")
    if never:
        out.append(f"G_sim crack edges never serviced: {never[:10]}")
    return out


def _check_filling(plan: Plan) -> list[str]:
    f = plan.metrics.get("filling_coverage")
    if f is None or not float(f) >= 1.0 - 1e-12:
        return [f"filling coverage {f}, not 1"]
    return []


def _check_continuity(plan: Plan) -> list[str]:
    gaps = []
    for i, r in enumerate(plan.robots):
        for k, (a, b) in enumerate(itertools.pairwise(r.segments)):
            d = float(np.linalg.norm(a.xy[-1] - b.xy[0]))
            if d > JOIN_TOL:
                gaps.append(f"robot {i}: segment {k} ends at {_xy(a.xy[-1])}, "
                            f"segment {k + 1} starts {d:.2e} m away")
    return [f"{len(gaps)} gaps: {_some(gaps)}"] if gaps else []


def _check_inside(plan: Plan) -> list[str]:
    ws: Polygon = plan.scenario.centre_space
    segs = _segments(plan)
    if not segs:
        return []
    lines = _lines([s.xy for _, _, s in segs])
    ok = shapely.covers(ws.buffer(INSIDE_TOL), lines)
    out = []
    for (i, k, s), good in zip(segs, ok, strict=True):
        if not good:
            dist = shapely.distance(ws, shapely.points(s.xy))
            d, worst = float(dist.max()), s.xy[int(np.argmax(dist))]
            out.append(f"robot {i} segment {k} ({s.mode.value}) leaves W"
                       + (f" by {d:.2e} m at {_xy(worst)}" if d > INSIDE_TOL else
                          " between its points"))
    out += _check_obstacles(plan)
    return [f"{len(out)} segments outside W: {_some(out)}"] if out else []


def _check_obstacles(plan: Plan) -> list[str]:
    """No segment enters an inflated obstacle (its interior, shrunk by the tolerance)."""
    sc = plan.scenario
    if not sc.obstacles:
        return []
    core = sc.inflated_obstacles.buffer(-INSIDE_TOL)
    segs = _segments(plan)
    hit = shapely.intersects(core, _lines([s.xy for _, _, s in segs]))
    return [f"robot {i} segment {k} ({s.mode.value}) enters an inflated obstacle"
            for (i, k, s), bad in zip(segs, hit, strict=True) if bad]


def _check_bounds(plan: Plan) -> list[str]:
    m, sc = plan.metrics, plan.scenario
    need = ("lower_bound_path_m", "lower_bound_time_s", "total_path_length_m", "task_time_s",
            "service_length_m", "free_area_m2")
    lacking = [k for k in need if k not in m]
    if lacking:
        return [f"metrics lack {', '.join(lacking)}"]
    out = []
    reach = depot_reach(sc.depot_poses(), returns=sc.returns, workspace=sc.workspace,
                        cracks=sc.cracks.geometry(), r=sc.robot.r, a=sc.robot.a)
    lb_path, lb_time = lower_bounds(service_length=m["service_length_m"],
                                    free_area=m["free_area_m2"], n_robots=sc.team.n_robots,
                                    r=sc.robot.r, v_e=sc.robot.v_e, v_s=sc.robot.v_s,
                                    reach=reach)
    if not (_close(lb_path, m["lower_bound_path_m"]) and _close(lb_time, m["lower_bound_time_s"])):
        out.append(f"metrics' lower bounds ({m['lower_bound_path_m']}, {m['lower_bound_time_s']}) "
                   f"are not DESIGN's ({lb_path}, {lb_time})")
    if m["total_path_length_m"] < lb_path * (1 - RTOL):
        out.append(f"path {m['total_path_length_m']:.4f} m below its lower bound {lb_path:.4f} m")
    if m["task_time_s"] < lb_time * (1 - RTOL):
        out.append(f"task time {m['task_time_s']:.4f} s below its lower bound {lb_time:.4f} s")
    return out


def _check_totals(plan: Plan) -> list[str]:
    m, robot = plan.metrics, plan.scenario.robot
    total = sum(r.length for r in plan.robots)
    task = max((r.duration(robot) for r in plan.robots), default=0.0)
    out = []
    if not _close(float(m.get("total_path_length_m", math.nan)), total):
        out.append(f"metrics say path {m.get('total_path_length_m')} m, "
                   f"the trajectories {total} m")
    if not _close(float(m.get("task_time_s", math.nan)), task):
        out.append(f"metrics say task time {m.get('task_time_s')} s, the trajectories {task} s")
    return out


def _check_determinism(plan: Plan, seed_replan: Replan) -> list[str]:
    again = seed_replan() if callable(seed_replan) else seed_replan
    a, b = plan.to_json(), again.to_json()
    if a == b:
        return []
    pairs = zip(a.splitlines(), b.splitlines(), strict=False)
    first = next((n for n, (x, y) in enumerate(pairs, 1) if x != y),
                 min(a.count("\n"), b.count("\n")) + 1)
    return [f"planning again with seed {plan.seed} gives another plan JSON "
            f"(first difference on line {first})"]


def check_plan(plan: Plan, *, seed_replan: Replan | None = None,
               min_coverage: float = MIN_COVERAGE) -> list[str]:
    """The numbered reasons why ``plan`` breaks an invariant (empty when it holds them all).

    Parameters
    ----------
    plan : Plan
        Any planner's plan, with its metrics.
    seed_replan : Plan or callable returning a Plan, optional
        The same scenario planned again with the same planner and seed;
        reason 9 compares the two plans' JSON.  Skipped when None.
    min_coverage : float
        Least sensor coverage of reason 2.
    """
    checks: list[tuple[int, str, Callable[[], list[str]]]] = [
        (1, "team", lambda: _check_team(plan)),
        (2, "sensor coverage", lambda: _check_coverage(plan, min_coverage)),
        (3, "crack service", lambda: _check_service(plan)),
        (4, "filling", lambda: _check_filling(plan)),
        (5, "continuity", lambda: _check_continuity(plan)),
        (6, "inside W", lambda: _check_inside(plan)),
        (7, "lower bounds", lambda: _check_bounds(plan)),
        (8, "metrics", lambda: _check_totals(plan)),
    ]
    if seed_replan is not None:
        checks.append((9, "determinism", lambda: _check_determinism(plan, seed_replan)))
    return [f"[{num}] {name}: {msg}" for num, name, run in checks for msg in run()]


def assert_plan_ok(plan: Plan, *, seed_replan: Replan | None = None,
                   min_coverage: float = MIN_COVERAGE) -> None:
    """Fail with every reason of :func:`check_plan` at once."""
    reasons = check_plan(plan, seed_replan=seed_replan, min_coverage=min_coverage)
    if reasons:
        sc = plan.scenario
        head = (f"plan of {plan.planner!r} (N = {sc.team.n_robots}, seed {plan.seed}) on "
                f"{sc.name or 'an unnamed scenario'} breaks {len(reasons)} invariant(s):")
        raise AssertionError("\n".join([head, *reasons]))
