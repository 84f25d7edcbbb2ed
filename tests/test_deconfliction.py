"""Deconfliction with pull-overs and wait compaction: no close approach in nominal time,
the services and ends of every path kept, time only added, inside the free space."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from checkers import assert_plan_ok
from doublecover.pipeline import DECONFLICT_CANDIDATES, plan, prepare
from doublecover.routing import get_planner
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.schedule import (
    deconflict,
    insert_pullover,
    makespan,
    schedule_safety_distance,
    timed_conflicts,
)
from doublecover.trajectory import Mode, RobotPath, Segment, team_objective
from strategies import WORKSPACE, crack_networks
from test_schedule import crossing_teams

ROBOT = RobotParams()
D = schedule_safety_distance(ROBOT)
SPACE = box(-4.0, -4.0, 4.0, 4.0)


def _services(path: RobotPath) -> list[np.ndarray]:
    return [s.xy for s in path.segments if s.mode is Mode.SERVICE]


def _assert_kept(before: RobotPath, after: RobotPath, space: shapely.Geometry) -> None:
    """Same services in the same order, same ends, continuous, inside ``space``; time
    grows by the waits plus the pull-overs' drive."""
    sa, sb = _services(before), _services(after)
    assert len(sa) == len(sb) and all(np.array_equal(a, b) for a, b in zip(sa, sb, strict=True))
    assert np.allclose(after.segments[0].xy[0], before.segments[0].xy[0])
    assert np.allclose(after.segments[-1].xy[-1], before.segments[-1].xy[-1])
    # crossing_teams drops pieces shorter than 1e-6 m, so its paths may have such gaps.
    for a, b in zip(after.segments, after.segments[1:], strict=False):
        assert np.linalg.norm(a.xy[-1] - b.xy[0]) < 1e-6
    lines = shapely.linestrings([s.xy for s in after.segments if s.mode is not Mode.WAIT])
    assert shapely.covers(space.buffer(1e-9), lines).all()
    added = after.length - before.length
    assert added >= -1e-9
    assert math.isclose(after.duration(ROBOT) - before.duration(ROBOT),
                        after.waiting - before.waiting + added / ROBOT.v_e, abs_tol=1e-6)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crossing_teams())
def test_deconfliction_with_pullovers_leaves_no_close_approach(
        robots: tuple[RobotPath, ...]) -> None:
    out, rep = deconflict(robots, ROBOT, space=SPACE)
    assert rep.unresolved == 0
    assert timed_conflicts(out, ROBOT, distance=rep.distance) == []
    assert timed_conflicts(out, ROBOT, distance=D) == []
    for before, after in zip(robots, out, strict=True):
        _assert_kept(before, after, SPACE)
    assert rep.makespan_after_s >= rep.makespan_before_s - 1e-9
    assert math.isclose(rep.pullover_length_m,
                        sum(p.length for p in out) - sum(p.length for p in robots), abs_tol=1e-9)
    # Same input, same schedule.
    again, _ = deconflict(robots, ROBOT, space=SPACE)
    assert all(len(a.segments) == len(b.segments)
               and all(s.to_dict(ROBOT) == t.to_dict(ROBOT)
                       for s, t in zip(a.segments, b.segments, strict=True))
               for a, b in zip(out, again, strict=True))


def _opposite_lanes(gap: float, length: float) -> tuple[RobotPath, RobotPath]:
    """Two robots sweeping neighbouring lanes ``gap`` apart in opposite directions, each
    starting where the other's lane ends and then leaving: each start lies on the
    other's path, so neither can wait at its start for the other to pass."""
    a = RobotPath((Segment(Mode.EXPLORE, [(0.0, 0.0), (length, 0.0)]),
                   Segment(Mode.TRANSIT, [(length, 0.0), (length, -3.0)])))
    b = RobotPath((Segment(Mode.EXPLORE, [(length, gap), (0.0, gap)]),
                   Segment(Mode.TRANSIT, [(0.0, gap), (0.0, 3.0)])))
    return a, b


@pytest.mark.parametrize("gap", [0.05, 0.2, 0.3, 0.45])
def test_a_start_on_a_team_mates_path_is_left_by_pulling_over(gap: float) -> None:
    robots = _opposite_lanes(gap, 3.0)
    space = box(-1.5, -3.5, 4.5, 3.5)
    _, waits_only = deconflict(robots, ROBOT)
    assert waits_only.unresolved > 0  # the diagnosis: waits alone cannot do it
    out, rep = deconflict(robots, ROBOT, space=space)
    assert rep.unresolved == 0 and rep.pullovers >= 1
    assert timed_conflicts(out, ROBOT, distance=D) == []
    for before, after in zip(robots, out, strict=True):
        _assert_kept(before, after, space)


def test_a_pullover_stays_inside_the_space() -> None:
    # A narrow corridor: the only room to pull over is the bay at x = 1.5.
    corridor = box(-0.3, -0.3, 3.3, 0.6).union(box(1.2, 0.0, 1.8, 2.0))
    robots = _opposite_lanes(0.3, 3.0)
    robots = tuple(RobotPath((p.segments[0],)) for p in robots)  # no exit legs
    out, rep = deconflict(robots, ROBOT, space=corridor)
    for after in out:
        lines = shapely.linestrings([s.xy for s in after.segments if s.mode is not Mode.WAIT])
        assert shapely.covers(corridor.buffer(1e-9), lines).all()
    assert rep.unresolved == len(timed_conflicts(out, ROBOT, distance=rep.distance))


@given(st.floats(0.0, 40.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.0, 20.0))
@settings(max_examples=40, deadline=None)
def test_insert_pullover_adds_a_round_trip_and_a_wait(t: float, px: float, py: float,
                                                       wait: float) -> None:
    path = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),
                      Segment(Mode.SERVICE, [(1, 0), (2, 0)], crack=[(1, 0), (2, 0)]),
                      Segment(Mode.TRANSIT, [(2, 0), (2, 1)])))
    q = insert_pullover(path, ROBOT, t, (px, py), wait)
    assert _services(q) == _services(path) or all(
        np.array_equal(a, b) for a, b in zip(_services(q), _services(path), strict=True))
    assert sum(s.mode is Mode.SERVICE for s in q.segments) == 1
    i = next(k for k, s in enumerate(q.segments) if s.mode is Mode.WAIT)
    out, stay, back = q.segments[i - 1], q.segments[i], q.segments[i + 1]
    assert out.mode is back.mode is Mode.TRANSIT and stay.wait == wait
    assert np.allclose(stay.xy[0], (px, py)) and np.allclose(out.xy[0], back.xy[-1])
    trip = 2 * LineString(out.xy).length
    assert math.isclose(q.length, path.length + trip, abs_tol=1e-9)
    assert math.isclose(q.duration(ROBOT), path.duration(ROBOT) + wait + trip / ROBOT.v_e,
                        abs_tol=1e-9)


def test_deconflicted_plan_keeps_every_invariant() -> None:
    """The pipeline's deconflicted plan (pull-overs inside the free space) passes the
    shared invariant checker and has no close approach in nominal time."""
    cracks = CrackNetwork.from_lists([[(0.5, 0.5), (2.5, 0.6)], [(0.6, 1.6), (2.4, 1.4)],
                                      [(1.5, 0.3), (1.4, 1.8)]])
    sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0), cracks=cracks,
                  team=TeamParams(n_robots=3), name="three crossing cracks")
    for planner in ("hcmr", "lawnmower"):
        p = plan(sc, planner=planner, deconflict=True)
        assert_plan_ok(p, seed_replan=lambda planner=planner: plan(sc, planner=planner,
                                                                   deconflict=True))
        rep = p.info["deconfliction"]
        assert p.metrics["conflicts_timed"] == 0 or rep["unresolved"] > 0
        assert p.metrics["conflicts_timed"] == 0


def _objective(robots: tuple[RobotPath, ...], sc: Scenario) -> float:
    return team_objective(robots, sc.robot, sc.team.alpha)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crack_networks(), st.integers(2, 3))
def test_deconfliction_keeps_the_quickest_candidate_after_its_waits(cracks: CrackNetwork,
                                                                    n: int) -> None:
    """The pipeline schedules HCMR's plan and its alternatives and keeps the quickest
    after deconfliction among those no dearer than the planner's own plan after its
    waits: never slower nor dearer than deconflicting the planner's own plan, the
    report's figures are the plans', and the kept plan holds every invariant."""
    sc = Scenario(workspace=WORKSPACE, cracks=cracks, team=TeamParams(n_robots=n))
    off = plan(sc, planner="hcmr")
    on = plan(sc, planner="hcmr", deconflict=True)
    rep = on.info["deconfliction"]
    assert_plan_ok(on)
    own, _ = deconflict(off.robots, sc.robot, space=sc.centre_space)
    assert rep["objective_m"] == pytest.approx(_objective(on.robots, sc), rel=1e-12)
    assert rep["objective_m"] <= _objective(own, sc) * (1 + 1e-9)
    assert rep["planner_objective_after_m"] == pytest.approx(_objective(own, sc), rel=1e-12)
    assert makespan(on.robots, sc.robot) <= makespan(own, sc.robot) + 1e-9
    assert rep["planner_objective_m"] == pytest.approx(_objective(off.robots, sc), rel=1e-12)
    assert rep["planner_makespan_s"] == pytest.approx(makespan(off.robots, sc.robot), rel=1e-12)
    assert 1 <= rep["plans_scheduled"] <= DECONFLICT_CANDIDATES
    if rep["chosen"] == "planner":
        assert all(len(a.segments) == len(b.segments) and all(
            x.mode is y.mode and x.wait == y.wait and np.array_equal(x.xy, y.xy)
            for x, y in zip(a.segments, b.segments, strict=True))
            for a, b in zip(on.robots, own, strict=True))
    assert on.metrics["conflicts_timed"] == 0 or rep["unresolved"] > 0


def test_hcmr_alternatives_are_built_no_dearer_than_ranked() -> None:
    """Every alternative HCMR offers builds into a plan of the team size whose objective
    is at most the one it was ranked by, with every crack edge serviced."""
    cracks = CrackNetwork.from_lists([[(0.5, 0.5), (2.5, 0.6)], [(0.6, 1.6), (2.4, 1.4)],
                                      [(1.5, 0.3), (1.4, 1.8)], [(2.6, 0.2), (2.8, 1.8)]])
    sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0), cracks=cracks,
                  team=TeamParams(n_robots=3))
    problem = prepare(sc).problem
    result = get_planner("hcmr")(problem, np.random.default_rng(0))
    assert result.alternatives, "HCMR found no alternative on a four-crack map"
    service = problem.crack_graph.service_length
    for alt in result.alternatives:
        built = alt.build()
        assert len(built.robots) == 3 and not built.alternatives
        assert _objective(built.robots, sc) <= alt.objective * (1 + 1e-9), alt.name
        serviced = sum(s.length for p in built.robots for s in p.segments
                       if s.mode is Mode.SERVICE)
        assert serviced == pytest.approx(service, rel=1e-9), alt.name


def test_a_finished_robot_in_a_team_mates_way_is_parked() -> None:
    """Robot 0 ends after 10 s on the lane robot 1 sweeps from 20 s on: no wait helps
    (a finished robot never leaves) and no pull-over either (robot 1's own path runs
    through the end), so the deconfliction parks robot 0 beside its end.  (The
    lawnmower's strips on Gaussian1/s5_90, N = 3, did this before it shared a strip.)"""
    a = RobotPath((Segment(Mode.EXPLORE, [(0.0, 0.0), (1.0, 0.0)]),))
    b = RobotPath((Segment(Mode.EXPLORE, [(3.0, 2.0), (3.0, 0.0)]),
                   Segment(Mode.EXPLORE, [(3.0, 0.0), (-1.0, 0.0)])))
    assert timed_conflicts((a, b), ROBOT, distance=D)
    out, rep = deconflict((a, b), ROBOT, space=SPACE)
    assert rep.parks >= 1 and rep.unresolved == 0
    assert timed_conflicts(out, ROBOT, distance=D) == []
    # Robot 0 keeps its work and only drives on at the end; robot 1 keeps its path.
    assert out[0].segments[0] is a.segments[0] and out[0].segments[-1].mode is Mode.TRANSIT
    assert [s.xy.tolist() for s in out[1].segments if s.mode is not Mode.WAIT] == [
        s.xy.tolist() for s in b.segments]


def test_ends_exempt_as_the_metric_exempts_them() -> None:
    """Two ends 0.48 m apart: farther than the safety distance D (0.467 m), nearer than D
    plus the schedule's margin.  Only ends closer than D are a shared end where parked
    robots conflict with no one, for the deconfliction as for ``conflicts_timed``: robot
    1 drives past robot 0, parked at its end, and that close approach is resolved."""
    a = RobotPath((Segment(Mode.EXPLORE, [(-1.0, 0.0), (0.0, 0.0)]),))
    b = RobotPath((Segment(Mode.EXPLORE, [(2.0, 0.3), (0.3, 0.3)]),
                   Segment(Mode.EXPLORE, [(0.3, 0.3), (0.48, 0.0)])))
    assert D < 0.48 < D + 0.03
    assert timed_conflicts((a, b), ROBOT, distance=D)
    out, rep = deconflict((a, b), ROBOT, space=SPACE)
    assert rep.unresolved == 0
    assert timed_conflicts(out, ROBOT, distance=D) == []


def test_a_team_mate_parked_at_a_shared_start_all_along_limits_no_stand() -> None:
    """Robots 1 and 2 wait 100 s at a shared start (a depot: exempt).  Measuring where
    robot 0 could stand during the first 5 s must skip robot 1, not fail on it (the
    lawnmower's 200-robot team stopped there with an empty argmax)."""
    from doublecover.schedule.deconfliction import _Search
    from doublecover.schedule.timing import ScheduleSettings

    a = RobotPath((Segment(Mode.EXPLORE, [(0.0, 0.0), (1.0, 0.0)]),))
    b = RobotPath((Segment.waiting((3.0, 3.0), 100.0),
                   Segment(Mode.EXPLORE, [(3.0, 3.0), (3.0, 4.0)])))
    c = RobotPath((Segment.waiting((3.0, 3.1), 100.0),
                   Segment(Mode.EXPLORE, [(3.0, 3.1), (2.0, 3.1)])))
    search = _Search([a, b, c], ROBOT, ScheduleSettings(), D + 0.03, SPACE)
    pts = np.array([[0.5, 0.5], [2.9, 3.0]])
    assert search._standing_limits([1, 2], 0.0, pts, 50).tolist() == [50, 50]
    # A robot that is not parked does limit a point next to it.
    assert search._standing_limits([0], 0.0, np.array([[0.2, 0.1]]), 50).tolist() == [-1]


def test_append_park_ends_beside_the_old_end() -> None:
    from doublecover.schedule import append_park

    path = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),
                      Segment(Mode.SERVICE, [(1, 0), (2, 0)], crack=[(1, 0), (2, 0)])))
    q = append_park(path, (2.0, 0.6))
    assert all(a is b for a, b in zip(q.segments[:-1], path.segments, strict=True))
    last = q.segments[-1]
    assert last.mode is Mode.TRANSIT and np.allclose(last.xy, [(2.0, 0.0), (2.0, 0.6)])
    assert math.isclose(q.length, path.length + 0.6)
    assert math.isclose(q.duration(ROBOT), path.duration(ROBOT) + 0.6 / ROBOT.v_e)
    assert append_park(RobotPath(()), (1.0, 1.0)).segments == ()
