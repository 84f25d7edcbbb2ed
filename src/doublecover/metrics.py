"""Stage 12: metrics (paper V), one module for planners, baselines and benchmarks.

All lengths in metres, times in seconds, coverages as fractions in [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import LineString, MultiLineString

from doublecover.geometry import distance_matrix
from doublecover.schedule import schedule_safety_distance, timed_conflicts
from doublecover.trajectory import Mode, Plan, RobotPath

#: Resolution at which crack length is sampled for filling coverage [m].
CRACK_SAMPLE_STEP = 0.002


def lower_bounds(*, service_length: float, free_area: float, n_robots: int, r: float,
                 v_e: float, v_s: float, reach: float = 0.0) -> tuple[float, float]:
    """(path [m], task time [s]) lower bounds of DESIGN stage 12.

    Path: every service edge must be driven, and a path of length L sweeps at
    most 2 r L + pi r^2 of A_w.  Time: the team's work divided evenly.
    ``reach`` [m] (:func:`depot_reach`): the length that some single robot
    must drive from its depot, and back with ``team.return``; the total path
    is at least that long and the task time at least that length at the
    faster speed.  Each bound is the larger of the two arguments (the depot
    legs can sense A_w on the way, so they do not add to the sweep bound).

    >>> lower_bounds(service_length=1.0, free_area=0.0, n_robots=2, r=0.2, v_e=0.1, v_s=0.05)
    (1.0, 10.0)
    >>> lower_bounds(service_length=1.0, free_area=0.0, n_robots=2, r=0.2, v_e=0.1, v_s=0.05,
    ...              reach=3.0)
    (3.0, 30.0)
    """
    explore = max(0.0, free_area - n_robots * math.pi * r * r) / (2.0 * r)
    work_path = service_length + explore
    work_time = (service_length / v_s + explore / v_e) / n_robots
    return max(work_path, reach), max(work_time, reach / max(v_e, v_s))


def depot_reach(depots: np.ndarray | None, *, returns: bool, workspace: shapely.Geometry,
                cracks: MultiLineString, r: float, a: float) -> float:
    """Length [m] some robot must drive because the robots leave from depots.

    Every vertex of the site's boundary must come within r of some robot's
    path (it is sensed) and every crack vertex within a (it is filled), and
    every path starts at its robot's depot.  So for the point ``p`` of those
    farthest from every depot, the robot that reaches it drives at least
    ``min_i |p - d_i| - r`` (``- a`` for a crack point), twice with
    ``returns``: the largest of these is a valid lower bound on the total
    path and, at the faster speed, on the task time.  Straight-line
    distances, so it stays a lower bound around obstacles too.  0 without
    depots.

    >>> from shapely.geometry import box
    >>> cracks = MultiLineString([[(1.0, 1.0), (2.0, 1.0)]])
    >>> round(depot_reach(np.array([[0.0, 0.0, 0.0]]), returns=True, workspace=box(0, 0, 2, 2),
    ...                   cracks=cracks, r=0.25, a=0.05), 4)
    5.1569
    """
    if depots is None:
        return 0.0
    d = np.asarray(depots, dtype=float).reshape(-1, 3)[:, :2]
    site = shapely.get_coordinates(shapely.boundary(workspace))
    crack = shapely.get_coordinates(cracks)

    def farthest(pts: np.ndarray, radius: float) -> float:
        if len(pts) == 0:
            return 0.0
        near = distance_matrix(pts, d).min(axis=1)
        return float(max(0.0, near.max() - radius))

    reach = max(farthest(site, r), farthest(crack, a))
    return (2.0 if returns else 1.0) * reach


def sensor_coverage(robots: tuple[RobotPath, ...], workspace, r: float) -> float:
    """Area of W covered by the robots' r-footprints, over area(W).

    On a site with obstacles pass S (W minus the obstacles,
    :attr:`Scenario.sensing_region`): the free space is what must be sensed.
    """
    paths = [p.xy() for p in robots if p.segments]
    if not paths:
        return 0.0
    if sum(len(xy) for xy in paths) > COVERAGE_CHUNK_ABOVE:
        # GEOS buffers a long boustrophedon path superlinearly (its offset curve
        # crosses itself at every lane): buffer pieces of COVERAGE_CHUNK segments
        # and union them (10.4 -> 2.0 s on a 1,000x plan; the same area but for
        # the polygonal arcs at the cuts).
        paths = [xy[k:k + COVERAGE_CHUNK + 1] for xy in paths
                 for k in range(0, max(len(xy) - 1, 1), COVERAGE_CHUNK)]
    covered = shapely.union_all(shapely.buffer([LineString(xy) for xy in paths], r,
                                               quad_segs=16))
    return float(covered.intersection(workspace).area / workspace.area)


#: Path vertices above which :func:`sensor_coverage` buffers the paths in pieces.
COVERAGE_CHUNK_ABOVE = 20_000
#: Segments per piece of :func:`sensor_coverage` on large plans.
COVERAGE_CHUNK = 64


def filling_coverage(robots: tuple[RobotPath, ...], cracks: MultiLineString, tol: float) -> float:
    """Share of crack length within ``tol`` of some robot's service path.

    Planner level uses ``tol = a`` (robot centre on the simplified path); the
    crack is sampled every :data:`CRACK_SAMPLE_STEP` and each sample weighted
    by the crack length it stands for.

    A sample is within ``tol`` of the service path iff it is within ``tol`` of
    one of its pieces (an STRtree query, :data:`FILLING_BATCH` samples at a
    time).  Most samples need no query: the distance to a straight service
    segment is convex along a straight crack segment, so when both ends of a
    crack segment are within ``tol`` of one service segment every sample of it
    is (:class:`_ServiceSegments`).  The answer is the one of testing every
    sample.
    """
    service = [s.xy for p in robots for s in p.segments if s.mode is Mode.SERVICE]
    if not service or cracks.is_empty:
        return 0.0
    segments = _ServiceSegments(service, tol)
    lines = np.array(list(cracks.geoms), dtype=object)
    # Batches of whole cracks of about FILLING_BATCH samples each (bounded memory).
    samples = np.cumsum(shapely.length(lines) / CRACK_SAMPLE_STEP
                        + shapely.get_num_coordinates(lines))
    cuts = np.flatnonzero(np.diff(samples // FILLING_BATCH) > 0) + 1
    total = hit = 0.0
    for part in np.split(lines, cuts):
        for t, h in _filling_batch(part, segments):  # crack by crack, in order
            total += t
            hit += h
    return float(hit / total) if total > 0 else 0.0


#: Crack samples tested per STRtree query of :func:`filling_coverage` (bounds its memory).
FILLING_BATCH = 400_000


class _ServiceSegments:
    """The service path's pieces (an STRtree, built when a sample needs it) and straight
    segments, to certify crack segments near them.

    Each segment is cut into pieces at most ``tol`` long; a k-d tree over the pieces'
    midpoints gives every crack vertex a nearby segment (the one of its nearest piece).
    """

    def __init__(self, service: list[np.ndarray], tol: float) -> None:
        self.service = service
        self._pieces: shapely.STRtree | None = None
        self.tol = tol
        self.tree: cKDTree | None = None
        ends = [np.stack([xy[:-1], xy[1:]], axis=1) for xy in service if len(xy) > 1]
        seg = np.concatenate(ends) if ends else np.zeros((0, 2, 2))
        self.a, self.ab = seg[:, 0], seg[:, 1] - seg[:, 0]
        # The margin of the certificate (1e-9 tol) must dwarf the rounding of the
        # coordinates and of both distance computations (a few ulp of the largest).
        scale = float(np.abs(seg).max()) if len(seg) else 0.0
        if not len(seg) or tol <= 1e-5 * max(1.0, scale):
            return
        n = np.maximum(np.ceil(np.linalg.norm(self.ab, axis=1) / tol), 1).astype(np.int64)
        self.parent = np.repeat(np.arange(len(seg)), n)
        first = np.repeat(np.cumsum(n) - n, n)
        t = (np.arange(len(self.parent)) - first + 0.5) / n[self.parent]
        mids = self.a[self.parent] + t[:, None] * self.ab[self.parent]
        self.tree = cKDTree(mids)

    def within(self, points: np.ndarray) -> np.ndarray:
        """Indices of ``points`` within ``tol`` of a service piece (GEOS, the reference test)."""
        if self._pieces is None:
            self._pieces = shapely.STRtree([LineString(xy) for xy in self.service])
        return self._pieces.query(shapely.points(points), predicate="dwithin",
                                  distance=self.tol * (1 + 1e-9))[0]

    def distance(self, p: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Distance of points ``p`` to segments ``s`` (index arrays of the same length)."""
        a, ab = self.a[s], self.ab[s]
        den = np.einsum("ij,ij->i", ab, ab)
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)

    def certified(self, coords: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Per crack segment (vertex k to k + 1 of ``coords``, -1 entry fewer): whether it is
        all within ``tol`` of one service segment.

        Both its ends within ``tol`` of that segment (with a relative margin far above the
        rounding of the test) suffice: the distance to a segment is convex along a line.
        """
        out = np.zeros(max(len(coords) - 1, 0), dtype=bool)
        if self.tree is None or len(coords) < 2:
            return out
        near = self.parent[self.tree.query(coords)[1]]
        lim = self.tol * (1.0 - 1e-9)
        for s in (near[:-1], near[1:]):  # the segment nearest either end
            out |= ((self.distance(coords[:-1], s) <= lim)
                    & (self.distance(coords[1:], s) <= lim))
        return out & (owner[:-1] == owner[1:])


def _filling_batch(lines: np.ndarray, segments: _ServiceSegments
                   ) -> list[tuple[float, float]]:
    """Per crack of ``lines``: its sampled length and the part within ``tol`` of the
    service (:func:`filling_coverage`)."""
    coords, owner = shapely.get_coordinates(lines, return_index=True)
    xy, idx = shapely.get_coordinates(shapely.segmentize(lines, CRACK_SAMPLE_STEP),
                                      return_index=True)
    # Where each crack vertex sits among the samples: segmentize splits a segment of
    # length L into max(1, ceil(L / step)) pieces and keeps the vertices exactly.
    length = np.linalg.norm(np.diff(coords, axis=0), axis=1)
    pieces = np.maximum(np.ceil(length / CRACK_SAMPLE_STEP), 1).astype(np.int64)
    pieces[owner[:-1] != owner[1:]] = 1  # from one crack's last vertex to the next's first
    pos = np.r_[0, np.cumsum(pieces)]
    inside = np.zeros(len(xy), dtype=bool)
    if pos[-1] == len(xy) - 1 and np.array_equal(xy[pos], coords):
        cert = segments.certified(coords, owner)
        mark = np.zeros(len(xy) + 1, dtype=np.int64)
        np.add.at(mark, pos[:-1][cert], 1)
        np.add.at(mark, pos[1:][cert] + 1, -1)
        inside = np.cumsum(mark[:-1]) > 0
    todo = np.flatnonzero(~inside)
    for k in range(0, len(todo), FILLING_BATCH):
        part = todo[k:k + FILLING_BATCH]
        inside[part[segments.within(xy[part])]] = True
    # Weights as each crack alone: half of each neighbouring sample gap.
    between = idx[:-1] != idx[1:]  # from one crack's last sample to the next's first
    gap = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    gap[between] = 0.0
    w = np.zeros(len(xy))
    w[:-1] += gap / 2
    w[1:] += gap / 2
    cut = np.flatnonzero(between) + 1
    return [(float(wc.sum()), float(wc[ic].sum()))
            for wc, ic in zip(np.split(w, cut), np.split(inside, cut), strict=True)]


def count_crossings(a: np.ndarray, b: np.ndarray) -> int:
    """Number of places where two polylines meet (points and overlapping pieces)."""
    if len(a) < 2 or len(b) < 2:
        return 0
    inter = LineString(a).intersection(LineString(b))
    if inter.is_empty:
        return 0
    merged = shapely.line_merge(inter) if inter.geom_type in ("MultiLineString",) else inter
    parts = shapely.get_parts(merged)
    lines = [p for p in parts if p.geom_type != "Point"]
    points = [p for p in parts if p.geom_type == "Point"]
    # A point that lies on an overlapping piece is not a separate crossing.
    if lines:
        union = shapely.union_all(lines)
        points = [p for p in points if not union.buffer(1e-9).contains(p)]
    return len(lines) + len(points)


def conflicts(robots: tuple[RobotPath, ...], *, modes: tuple[Mode, ...] | None = None) -> int:
    """Crossings between different robots' paths (only segments of ``modes`` if given).

    Waits (zero length) add no geometry.
    """
    def parts(p: RobotPath) -> list[np.ndarray]:
        if modes is None:
            return [p.xy()] if p.segments else []
        return [s.xy for s in p.segments if s.mode in modes and s.mode is not Mode.WAIT]

    pieces = [(i, xy) for i, p in enumerate(robots) for xy in parts(p) if len(xy) >= 2]
    if not pieces:
        return 0
    # Only pairs that meet can cross: an STRtree finds them, so the count
    # costs the meeting pairs, not every pair of pieces (large region-joined
    # plans have thousands of segments per robot).
    lines = np.array([LineString(xy) for _, xy in pieces], dtype=object)
    left, right = shapely.STRtree(lines).query(lines, predicate="intersects")
    owner = np.array([i for i, _ in pieces])
    keep = (left < right) & (owner[left] != owner[right])
    return int(sum(count_crossings(pieces[a][1], pieces[b][1])
                   for a, b in zip(left[keep].tolist(), right[keep].tolist(), strict=True)))


def evaluate(plan: Plan, *, service_length: float, free_area: float,
             timings: Mapping[str, float] | None = None,
             safety_distance: float | None = None) -> dict[str, Any]:
    """The ``metrics.json`` body of a plan.

    Times include waits (a robot's time is its nominal finishing time);
    ``conflicts_timed`` counts close approaches in nominal time (two robots
    closer than the safety distance at the same time, see
    :func:`doublecover.schedule.timed_conflicts`) and ``waiting_s`` the
    plan's total waiting.

    Parameters
    ----------
    plan : Plan
    service_length : float
        Length of the simplified service path of G_c [m].
    free_area : float
        Area of A_w [m^2].
    timings : mapping of str to float, optional
        Planning time per stage [s].
    safety_distance : float, optional
        Of ``conflicts_timed`` [m]; default the simulator's for the robot.
    """
    sc = plan.scenario
    robot = sc.robot
    n = sc.team.n_robots
    lengths = [p.length for p in plan.robots]
    times = [p.duration(robot) for p in plan.robots]
    reach = depot_reach(sc.depot_poses(), returns=sc.returns, workspace=sc.workspace,
                        cracks=sc.cracks.geometry(), r=robot.r, a=robot.a)
    lb_path, lb_time = lower_bounds(service_length=service_length, free_area=free_area,
                                    n_robots=n, r=robot.r, v_e=robot.v_e, v_s=robot.v_s,
                                    reach=reach)
    total = float(sum(lengths))
    task = float(max(times)) if times else 0.0
    stage_times = {k: float(v) for k, v in (timings or {}).items()}
    by_mode = [p.length_by_mode() for p in plan.robots]
    explore = float(sum(m.get(Mode.EXPLORE.value, 0.0) for m in by_mode))
    ideal = free_area / (2.0 * robot.r)
    return {
        "planner": plan.planner,
        "scenario": sc.name,
        "n_robots": n,
        "seed": plan.seed,
        "total_path_length_m": total,
        "task_time_s": task,
        "sensor_coverage": sensor_coverage(plan.robots, sc.sensing_region, robot.r),
        "filling_coverage": filling_coverage(plan.robots, sc.cracks.geometry(), robot.a),
        "conflicts": conflicts(plan.robots),
        "conflicts_exploration": conflicts(plan.robots, modes=(Mode.EXPLORE,)),
        "conflicts_timed": len(timed_conflicts(
            plan.robots, robot, distance=(schedule_safety_distance(robot)
                                          if safety_distance is None else safety_distance))),
        "waiting_s": float(sum(p.waiting for p in plan.robots)),
        "connection_length_m": float(plan.connection_length),
        # Lanes and hops driven in exploration mode, against the ideal sweep
        # of A_w, area / 2r (no overlap, no turns).
        "exploration_length_m": explore,
        "exploration_to_ideal": explore / ideal if ideal > 0 else math.inf,
        "lower_bound_path_m": lb_path,
        "lower_bound_time_s": lb_time,
        "lower_bound_depot_reach_m": reach,
        "path_to_lower_bound": total / lb_path if lb_path > 0 else math.inf,
        "time_to_lower_bound": task / lb_time if lb_time > 0 else math.inf,
        "service_length_m": service_length,
        "crack_length_m": sc.cracks.length,
        "free_area_m2": free_area,
        "planning_time_s": float(sum(stage_times.values())),
        "planning_time_by_stage": stage_times,
        "robots": [
            {"robot": i, "path_length_m": float(lengths[i]), "time_s": float(times[i]),
             "waiting_s": plan.robots[i].waiting, "length_by_mode_m": by_mode[i]}
            for i in range(len(plan.robots))
        ],
    }
