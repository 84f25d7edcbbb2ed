"""Timed schedules: nominal timing, deconfliction by waits, schedule.csv, old plans."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from doublecover.cli import main
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.schedule import (
    SCHEDULE_COLUMNS,
    ScheduleSettings,
    Timeline,
    deconflict,
    insert_wait,
    progress_gates,
    sample_schedule,
    schedule_safety_distance,
    timed_conflicts,
    write_schedule_csv,
)
from doublecover.trajectory import Mode, Plan, RobotPath, Segment, json_text

ROBOT = RobotParams()
D = schedule_safety_distance(ROBOT)


def _moving_xy(path: RobotPath) -> np.ndarray:
    """The path's polyline without waits and repeated points."""
    xy = np.vstack([s.xy for s in path.segments if s.mode is not Mode.WAIT])
    keep = np.r_[True, np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-12]
    return xy[keep]


@st.composite
def crossing_teams(draw: st.DrawFn) -> tuple[RobotPath, ...]:
    """2-3 robots that start and end at their own homes, far apart on a circle of
    radius 3 m, and wander through a shared 2 m x 2 m centre (explore, service
    and transit pieces): waits can always resolve them, at worst one robot after
    the other."""
    n = draw(st.integers(2, 3))
    paths = []
    for i in range(n):
        ang = 2 * math.pi * i / n + draw(st.floats(-0.3, 0.3))
        home = 3.0 * np.array([math.cos(ang), math.sin(ang)])
        k = draw(st.integers(1, 4))
        mids = np.array([[draw(st.floats(-1, 1)), draw(st.floats(-1, 1))] for _ in range(k)])
        pts = np.vstack([home, mids, home * 1.02])
        segs = []
        for j in range(len(pts) - 1):
            mode = draw(st.sampled_from([Mode.EXPLORE, Mode.SERVICE, Mode.TRANSIT]))
            ab = pts[j:j + 2]
            if np.linalg.norm(ab[1] - ab[0]) < 1e-6:
                continue
            segs.append(Segment(mode, ab, crack=ab.copy() if mode is Mode.SERVICE else None))
        paths.append(RobotPath(tuple(segs)))
    return tuple(paths)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crossing_teams())
def test_deconflicted_plans_have_no_timed_conflict(robots: tuple[RobotPath, ...]) -> None:
    out, rep = deconflict(robots, ROBOT)
    assert rep.unresolved == 0
    assert timed_conflicts(out, ROBOT, distance=rep.distance) == []
    assert timed_conflicts(out, ROBOT, distance=D) == []
    for before, after in zip(robots, out, strict=True):
        # Same geometry, same length; time only grows, by exactly the waits.
        la, lb = LineString(_moving_xy(before)), LineString(_moving_xy(after))
        assert la.hausdorff_distance(lb) < 1e-9
        assert np.allclose(_moving_xy(after)[[0, -1]], _moving_xy(before)[[0, -1]])
        assert math.isclose(before.length, after.length, abs_tol=1e-9)
        assert after.duration(ROBOT) >= before.duration(ROBOT) - 1e-9
        assert math.isclose(after.duration(ROBOT) - before.duration(ROBOT),
                            after.waiting - before.waiting, abs_tol=1e-6)
        # No service pass is cut by a wait.
        n_service = sum(s.mode is Mode.SERVICE for s in before.segments)
        assert sum(s.mode is Mode.SERVICE for s in after.segments) == n_service
    assert math.isclose(rep.waiting_s, sum(p.waiting for p in out), abs_tol=1e-6)
    assert rep.makespan_after_s >= rep.makespan_before_s - 1e-9


def test_a_crossing_is_resolved_by_the_robot_whose_wait_costs_least() -> None:
    # Robot 0 has a long path, robot 1 a short one: robot 1 yields, makespan unchanged.
    long_path = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (4, 0)]),
                           Segment(Mode.EXPLORE, [(4, 0), (4, 3)])))
    short = RobotPath((Segment(Mode.EXPLORE, [(1.5, -1.5), (1.5, 1.5)]),))
    assert timed_conflicts((long_path, short), ROBOT, distance=D)
    out, rep = deconflict((long_path, short), ROBOT)
    assert out[0] == long_path and out[1].waiting > 0
    assert rep.makespan_after_s == pytest.approx(rep.makespan_before_s)
    assert timed_conflicts(out, ROBOT, distance=D) == []


def test_robots_parked_at_a_shared_start_do_not_conflict() -> None:
    depot = (0.0, 0.0)
    a = RobotPath((Segment(Mode.EXPLORE, [depot, (3, 0)]),))
    b = RobotPath((Segment(Mode.EXPLORE, [depot, (0, 3)]),))
    before = timed_conflicts((a, b), ROBOT, distance=D)
    assert before and before[0].t_start == 0.0  # leaving together: a real conflict
    out, rep = deconflict((a, b), ROBOT)
    assert rep.unresolved == 0 and rep.waiting_s > 0
    # The resolution is a staggered departure: one robot waits at the depot.
    waiter = [p for p in out if p.waiting > 0]
    assert len(waiter) == 1 and waiter[0].segments[0].mode is Mode.WAIT
    assert np.allclose(waiter[0].segments[0].xy[0], depot)


def test_insert_wait_splits_explore_never_service() -> None:
    path = RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),
                      Segment(Mode.SERVICE, [(1, 0), (1, 0.3)], crack=[(1, 0), (1, 0.3)])))
    t_service = 10.0  # 1 m at v_e
    mid_service = insert_wait(path, ROBOT, t_service + 2.0, 4.0)
    assert [s.mode for s in mid_service.segments] == [Mode.EXPLORE, Mode.WAIT, Mode.SERVICE]
    mid_explore = insert_wait(path, ROBOT, 3.0, 4.0)
    assert [s.mode for s in mid_explore.segments] == [Mode.EXPLORE, Mode.WAIT, Mode.EXPLORE,
                                                      Mode.SERVICE]
    assert np.allclose(mid_explore.segments[1].xy[0], (0.3, 0.0))
    twice = insert_wait(mid_explore, ROBOT, 3.5, 1.0)  # inside the wait: it grows
    assert [s.wait for s in twice.segments if s.mode is Mode.WAIT] == [5.0]
    for p in (mid_service, mid_explore, twice):
        assert p.length == pytest.approx(path.length)
        assert p.duration(ROBOT) == pytest.approx(path.duration(ROBOT) + p.waiting)


def test_wait_segments_are_validated() -> None:
    with pytest.raises(ValueError, match="one point"):
        Segment(Mode.WAIT, [(0, 0), (1, 0)], wait=1.0)
    with pytest.raises(ValueError, match="non-negative"):
        Segment.waiting((0, 0), -1.0)
    with pytest.raises(ValueError, match="only a wait"):
        Segment(Mode.EXPLORE, [(0, 0), (1, 0)], wait=1.0)
    w = Segment.waiting((0.5, 0.5), 3.0)
    assert w.length == 0 and w.duration(ROBOT) == 3.0 and w.speed(ROBOT) == 0.0


def _plan(robots: tuple[RobotPath, ...]) -> Plan:
    sc = Scenario(workspace=Scenario.rectangle(6.0, 6.0),
                  cracks=CrackNetwork.from_lists([[(1.0, 1.0), (2.0, 1.0)]]),
                  team=TeamParams(n_robots=len(robots)))
    return Plan("test", sc, robots)


def _example_plan_with_waits() -> Plan:
    # They meet near (3, 3) at about 28 s.
    a = RobotPath((Segment(Mode.EXPLORE, [(0.2, 3), (5.8, 3)]),))
    b = RobotPath((Segment(Mode.TRANSIT, [(3, 0.5), (3, 1.0)]),
                   Segment(Mode.SERVICE, [(3, 1.0), (3, 1.3)], crack=[(3, 1.0), (3, 1.3)]),
                   Segment(Mode.EXPLORE, [(3, 1.3), (3, 5.5)])))
    out, rep = deconflict((a, b), ROBOT)
    assert rep.waiting_s > 0
    return _plan(out)


@given(crossing_teams())
@settings(max_examples=8, deadline=None)
def test_schedule_sampling_matches_the_plan(robots: tuple[RobotPath, ...]) -> None:
    plan = _plan(robots)
    sch = sample_schedule(plan)
    for i, path in enumerate(plan.robots):
        rows = sch.robot == i
        t = sch.t[rows]
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # monotone timestamps
        bounds = path.timestamps(ROBOT)
        assert np.all(np.isin(np.round(bounds, 9), np.round(t, 9)))  # every boundary
        assert np.max(np.diff(t)) <= 0.1 + 1e-9  # the fixed step at most
        xy = np.column_stack([sch.x[rows], sch.y[rows]])
        line = LineString(_moving_xy(path))
        assert max(line.distance(Point(p)) for p in xy) < 1e-6  # on the path
        assert np.allclose(xy, Timeline.of(path, ROBOT).at(t), atol=1e-6)
        # Speeds follow from consecutive rows, nozzle exactly while servicing.
        step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        expect = sch.speed[rows][:-1] * np.diff(t)
        bad = np.flatnonzero(np.abs(step - expect) > 1e-6)
        assert len(bad) == 0, (i, t[bad[:3]], step[bad[:3]], expect[bad[:3]])
        expected = sch.mode[rows] == "service"
        expected[-1] = False  # the end point: standing, nozzle off
        assert np.array_equal(sch.nozzle[rows], expected)
        assert sch.speed[rows][-1] == 0.0


def test_schedule_csv_columns_and_waits() -> None:
    plan = _example_plan_with_waits()
    text = sample_schedule(plan).to_csv()
    rows = list(csv.DictReader(io.StringIO(text)))
    assert tuple(rows[0]) == SCHEDULE_COLUMNS
    assert {r["nozzle"] for r in rows} == {"on", "off"}
    waits = [r for r in rows if r["mode"] == "wait"]
    assert waits and all(float(r["speed"]) == 0 and r["nozzle"] == "off" for r in waits)
    assert {r["robot"] for r in rows} == {"0", "1"}
    on = [r for r in rows if r["nozzle"] == "on"]
    assert all(r["mode"] == "service" for r in on)


@given(robots=crossing_teams(), idle=st.integers(0, 2))
@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_schedule_csv_written_robot_by_robot_is_the_whole_text(
        robots: tuple[RobotPath, ...], idle: int, tmp_path: Path) -> None:
    # An idle robot (no segments) has no rows, wherever it stands in the team.
    robots = (*robots[:idle], RobotPath(()), *robots[idle:])
    plan = _plan(robots)
    out = tmp_path / "schedule.csv"
    write_schedule_csv(plan, out)
    text = out.read_text(encoding="utf-8")
    assert text == sample_schedule(plan).to_csv()
    assert text.count("\n") == 1 + len(sample_schedule(plan))
    write_schedule_csv(_plan((RobotPath(()),)), out)
    assert out.read_text(encoding="utf-8") == ",".join(SCHEDULE_COLUMNS) + "\n"


@given(robots=crossing_teams(), idle=st.integers(0, 2))
@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_plan_files_written_piece_by_piece_are_the_whole_texts(
        robots: tuple[RobotPath, ...], idle: int, tmp_path: Path) -> None:
    robots = (*robots[:idle], RobotPath(()), *robots[idle:])
    # Info that looks like the streamed key and like its placeholder.
    info = {"robots": [1, {"a": "x\ny"}], "odd": "\x00robots\x000", "features": None}
    plan = replace(_plan(robots), info=info)
    plan.write_json(tmp_path / "plan.json")
    assert (tmp_path / "plan.json").read_text(encoding="utf-8") == plan.to_json()
    plan.write_geojson(tmp_path / "plan.geojson")
    assert (tmp_path / "plan.geojson").read_text(encoding="utf-8") == json_text(plan.to_geojson())
    empty = _plan((RobotPath(()),))
    empty.write_geojson(tmp_path / "empty.geojson")
    assert (tmp_path / "empty.geojson").read_text(encoding="utf-8") == json_text(
        empty.to_geojson())
    assert json.loads((tmp_path / "empty.geojson").read_text())["features"] == []


def test_plan_json_carries_t0_t1_and_old_files_still_load() -> None:
    plan = _example_plan_with_waits()
    data = json.loads(plan.to_json())
    for robot in data["robots"]:
        segs = robot["segments"]
        assert segs[0]["t0"] == 0.0
        assert all(a["t1"] == pytest.approx(b["t0"]) for a, b in zip(segs, segs[1:], strict=False))
        assert segs[-1]["t1"] == pytest.approx(robot["time_s"])
        for s in segs:
            if s["mode"] == "wait":
                assert s["xy"][0] == s["xy"][-1] and s["t1"] - s["t0"] > 0
    again = Plan.from_dict(data)
    for p, q in zip(again.robots, plan.robots, strict=True):
        assert p.timestamps(ROBOT) == pytest.approx(q.timestamps(ROBOT))
        assert p.waiting == pytest.approx(q.waiting)
    # A plan.json written before timestamps existed: no t0/t1, no waits.
    old = _plan((RobotPath((Segment(Mode.EXPLORE, [(0, 0), (1, 0)]),
                            Segment(Mode.SERVICE, [(1, 0), (1, 0.3)],
                                    crack=[(1, 0), (1, 0.3)]))),))
    legacy = json.loads(old.to_json())
    for r in legacy["robots"]:
        for s in r["segments"]:
            del s["t0"], s["t1"]
    loaded = Plan.from_dict(legacy)
    assert loaded.robots[0].timestamps(ROBOT) == pytest.approx([0.0, 10.0, 20.0])
    assert json.loads(loaded.to_json())["robots"][0]["segments"][1]["t1"] == pytest.approx(20.0)


def test_metrics_count_waits_in_time_not_length() -> None:
    from doublecover.metrics import evaluate

    plan = _example_plan_with_waits()
    m = evaluate(plan, service_length=0.3, free_area=30.0)
    assert m["conflicts_timed"] == 0
    assert m["waiting_s"] == pytest.approx(sum(p.waiting for p in plan.robots))
    assert m["waiting_s"] > 0
    waiter = int(np.argmax([p.waiting for p in plan.robots]))
    r = m["robots"][waiter]
    assert r["time_s"] == pytest.approx(plan.robots[waiter].duration(ROBOT))
    assert r["length_by_mode_m"]["wait"] == 0.0
    assert r["path_length_m"] == pytest.approx(plan.robots[waiter].length)
    plain = _plan(tuple(RobotPath(tuple(s for s in p.segments if s.mode is not Mode.WAIT))
                        for p in plan.robots))
    m0 = evaluate(plain, service_length=0.3, free_area=30.0)
    assert m0["conflicts_timed"] > 0 and m0["waiting_s"] == 0.0
    assert m0["total_path_length_m"] == pytest.approx(m["total_path_length_m"])


def test_progress_gates_order_shared_places() -> None:
    plan = _example_plan_with_waits()
    gates = progress_gates(plan)
    n = len(plan.robots)
    for j in range(n):
        req = gates.required[j]
        assert req.shape[0] == n
        assert np.array_equal(np.maximum.accumulate(req, axis=1), req)  # monotone
        times = np.arange(req.shape[1]) * gates.dt
        finite = np.isfinite(req)
        # Every requirement points to a strictly earlier nominal time: no deadlock.
        assert np.all(req[finite] <= np.broadcast_to(times, req.shape)[finite] - gates.lookahead
                      + 1e-9)
    assert any(np.isfinite(r).any() for r in gates.required)


def test_progress_gates_see_the_body_drive_on_past_a_service_pass() -> None:
    """The nozzle trails the body, so a robot's body drives up to D past the end of a
    service pass: a team-mate crossing 0.6 m beyond that end later (outside the gate
    distance of the planned path, inside it of the overshoot) waits for the pass to end,
    and only with the overshoot counted.  The requirement still points strictly back."""
    sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0),
                  cracks=CrackNetwork.from_lists([[(0.2, 1.0), (1.0, 1.0)]]))
    a = RobotPath((Segment(Mode.SERVICE, [(0.2, 1.0), (1.0, 1.0)],
                           crack=np.array([(0.2, 1.0), (1.0, 1.0)])),
                   Segment(Mode.TRANSIT, [(1.0, 1.0), (1.0, 1.9)])))
    b = RobotPath((Segment.waiting((1.6, 0.1), 30.0),
                   Segment(Mode.EXPLORE, [(1.6, 0.1), (1.6, 1.9)])))
    plan = Plan("x", sc, (a, b))
    t_end = a.timestamps(sc.robot)[1]
    with_overshoot = progress_gates(plan)
    without = progress_gates(plan, overshoot=0.0)
    assert not np.isfinite(without.required[1][0]).any()
    need = with_overshoot.required[1][0]
    assert np.isfinite(need).any() and need.max() == pytest.approx(t_end)
    times = np.arange(len(need)) * with_overshoot.dt
    first = int(np.flatnonzero(np.isfinite(need))[0])
    assert need[first] <= times[first] - with_overshoot.lookahead + 1e-9


def test_progress_gates_count_the_body_beside_a_service_pass() -> None:
    """On a service pass the plan's path is the nozzle's and the body may be D from it:
    a team-mate crossing 0.6 m from the middle of the pass later (outside the gate
    distance of the nozzle's path, inside it plus D) is ordered after the pass."""
    sc = Scenario(workspace=Scenario.rectangle(3.0, 2.0),
                  cracks=CrackNetwork.from_lists([[(0.2, 1.0), (2.0, 1.0)]]))
    a = RobotPath((Segment(Mode.SERVICE, [(0.2, 1.0), (2.0, 1.0)],
                           crack=np.array([(0.2, 1.0), (2.0, 1.0)])),))
    b = RobotPath((Segment.waiting((1.1, 1.6), 60.0),
                   Segment(Mode.EXPLORE, [(1.1, 1.6), (2.9, 1.6)])))
    plan = Plan("x", sc, (a, b))
    assert np.isfinite(progress_gates(plan).required[1][0]).any()
    assert not np.isfinite(progress_gates(plan, overshoot=0.0).required[1][0]).any()


def test_plan_cli_writes_schedule_and_no_deconflict_switches_off(tmp_path: Path) -> None:
    from doublecover.cracks.generator import demo_scenario

    sc = demo_scenario(seed=1, n_robots=3)
    scen = tmp_path / "scen.json"
    scen.write_text(json.dumps(sc.to_dict()))
    assert main(["plan", str(scen), "--planner", "lawnmower", "--out", str(tmp_path / "on")]) == 0
    assert main(["plan", str(scen), "--planner", "lawnmower", "--no-deconflict",
                 "--out", str(tmp_path / "off")]) == 0
    on = json.loads((tmp_path / "on" / "metrics.json").read_text())
    off = json.loads((tmp_path / "off" / "metrics.json").read_text())
    plan_on = json.loads((tmp_path / "on" / "plan.json").read_text())
    plan_off = json.loads((tmp_path / "off" / "plan.json").read_text())
    assert "deconfliction" in plan_on["info"] and "deconfliction" not in plan_off["info"]
    assert off["waiting_s"] == 0.0
    assert all(s["mode"] != "wait" for r in plan_off["robots"] for s in r["segments"])
    assert on["conflicts_timed"] <= off["conflicts_timed"]
    assert on["conflicts_timed"] == 0 or plan_on["info"]["deconfliction"]["unresolved"] > 0
    # Waits add no length; a pull-over adds exactly its drive there and back.
    assert on["total_path_length_m"] == pytest.approx(
        off["total_path_length_m"] + plan_on["info"]["deconfliction"]["pullover_length_m"])
    assert on["task_time_s"] >= off["task_time_s"] - 1e-9
    for d in ("on", "off"):
        header = (tmp_path / d / "schedule.csv").read_text().splitlines()[0]
        assert header == ",".join(SCHEDULE_COLUMNS)


def test_deconfliction_settings_are_checked() -> None:
    from doublecover.errors import InvalidScenarioError

    with pytest.raises(InvalidScenarioError, match="dt"):
        ScheduleSettings(dt=0.0)
    with pytest.raises(InvalidScenarioError, match="safety distance"):
        ScheduleSettings(safety_distance=-1.0)


def test_simulation_runs_a_plan_with_waits() -> None:
    from doublecover.control.result import WAIT
    from doublecover.control.simulate import simulate_plan

    a = RobotPath((Segment(Mode.EXPLORE, [(0.5, 1.5), (2.5, 1.5)]),))
    b = RobotPath((Segment(Mode.EXPLORE, [(1.5, 0.4), (1.5, 2.6)]),))
    out, rep = deconflict((a, b), ROBOT)
    assert rep.waiting_s > 0
    sc = Scenario(workspace=Scenario.rectangle(3.0, 3.0),
                  cracks=CrackNetwork.from_lists([[(0.2, 0.2), (0.4, 0.2)]]),
                  team=TeamParams(n_robots=2))
    res = simulate_plan(Plan("test", sc, out))
    assert res.completed
    assert res.min_separation >= res.safety_distance - 1e-9
    waiter = int(np.argmax([p.waiting for p in out]))
    tr = res.robots[waiter]
    waiting = tr.phase == WAIT
    k = np.flatnonzero(waiting)
    # It stands still at the wait until the wait's nominal end (a late robot waits
    # less), and that is schedule holding, not avoidance.
    bounds = out[waiter].timestamps(ROBOT)
    j = [i for i, s in enumerate(out[waiter].segments) if s.mode is Mode.WAIT][0]
    assert (k[-1] + 1) * res.dt == pytest.approx(bounds[j + 1], abs=res.dt + 1e-9)
    assert len(k) == k[-1] - k[0] + 1 and len(k) * res.dt > 0.5 * out[waiter].waiting
    assert np.allclose(tr.pose[k, :2], tr.pose[k[0], :2], atol=1e-12)
    assert np.all(tr.holding[waiting])
    m = res.metrics()
    assert m["schedule_hold_time_s"] >= len(k) * res.dt - 1e-9
    assert m["avoidance_time_s"] == 0.0


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 4), st.integers(0, 2**32 - 1))
def test_the_robot_with_the_least_progress_is_never_held(n: int, seed: int) -> None:
    """Gates whose every requirement points at least the look-ahead back (as
    progress_gates builds them) never hold the least advanced robot, whatever the
    progress values, on or off the grid: no deadlock.  (The gate of the next grid time
    could ask for up to dt more, and two robots 0.01 s apart each waited for the
    other.)"""
    from doublecover.schedule import ProgressGates

    rng = np.random.default_rng(seed)
    dt, lookahead, k = 0.1, 0.5, 400
    times = np.arange(k) * dt
    required = []
    for j in range(n):
        # Requirements as late as allowed (a team-mate just ahead) or further back.
        back = np.where(rng.uniform(size=(n, k)) < 0.5, 0.0, rng.uniform(0, 5, (n, k)))
        req = np.where(rng.uniform(size=(n, k)) < 0.3, times - lookahead - back, -np.inf)
        req[j] = -np.inf
        required.append(np.maximum.accumulate(req, axis=1))
    gates = ProgressGates(dt, lookahead, tuple(required))
    progress = rng.uniform(0, k * dt, n)
    if rng.uniform() < 0.5:  # robots side by side, a hair apart, on or off the grid
        progress = np.round(progress[0], 1) + rng.integers(0, 3, n) * 0.01
    least = int(np.argmin(progress))
    assert gates.allows(least, progress)


def _reference_timeline(path: RobotPath, robot: RobotParams):
    """Knot times segment by segment with numpy, as Timeline.of computed them before its
    compiled kernel: cumulative arc length over speed, waits as [0, duration]."""
    ts, t0, moving = [], 0.0, []
    for seg in path.segments:
        if seg.mode is Mode.WAIT:
            t_seg = np.array([0.0, seg.wait])
        else:
            step = np.linalg.norm(np.diff(seg.xy, axis=0), axis=1)
            t_seg = np.concatenate([[0.0], np.cumsum(step)]) / seg.speed(robot)
            if seg.length > 0:
                moving.append((t0, t0 + float(t_seg[-1])))
        ts.append(t0 + t_seg)
        t0 += float(t_seg[-1])
    dep = moving[0][0] if moving else t0
    arr = moving[-1][1] if moving else t0
    return np.concatenate(ts), dep, arr


@settings(max_examples=80, deadline=None)
@given(parts=st.lists(st.tuples(st.sampled_from(list(Mode)), st.integers(1, 6),
                                st.floats(0.0, 30.0), st.booleans()), min_size=1, max_size=8),
       seed=st.integers(0, 2**16))
def test_timeline_knots_equal_the_segment_by_segment_sums(parts, seed):
    """The kernel gives the very floats of the per-segment sums (waits, zero-length
    segments and repeated points included), and the same departure and arrival."""
    rng = np.random.default_rng(seed)
    segs, last = [], np.zeros(2)
    for mode, n, wait, still in parts:
        if mode is Mode.WAIT:
            segs.append(Segment.waiting(last, wait))
            continue
        steps = np.zeros((n, 2)) if still else rng.normal(0.0, 0.7, (n, 2))
        xy = np.vstack([last, last + np.cumsum(steps, axis=0)])
        segs.append(Segment(mode, xy))
        last = xy[-1]
    path, robot = RobotPath(tuple(segs)), RobotParams()
    line = Timeline.of(path, robot)
    t, dep, arr = _reference_timeline(path, robot)
    assert np.array_equal(line.t, t) and (line.departure, line.arrival) == (dep, arr)
    assert np.array_equal(line.xy, np.vstack([s.xy for s in segs]))


@given(starts=st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=12),
       ends=st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=12),
       d=st.sampled_from([0.3, 0.5, 0.7071067811865476, 1.0, 1.5]))
@settings(max_examples=60, deadline=None)
def test_depot_points_are_the_pairwise_statement(starts, ends, d) -> None:
    from doublecover.schedule.timing import depot_points

    # Points on a 0.5 m grid: many pairs exactly d apart (not shared: closer than d).
    n = min(len(starts), len(ends))
    robots = tuple(RobotPath((Segment(Mode.EXPLORE, [np.multiply(a, 0.5), np.multiply(b, 0.5)]),))
                   for a, b in zip(starts[:n], ends[:n], strict=True))
    robots += (RobotPath(()),)  # an idle robot has neither
    want = []
    for pts in ([p.segments[0].xy[0] for p in robots if p.segments],
                [p.segments[-1].xy[-1] for p in robots if p.segments]):
        want += [q for i, q in enumerate(pts)
                 if any(j != i and np.hypot(*(q - o)) < d for j, o in enumerate(pts))]
    assert np.array_equal(depot_points(robots, d), np.array(want).reshape(-1, 2))


def _every_sample_conflicts(robots, robot, distance, dt=0.1):
    """Close approaches from every pair's distance at every sample (no window filter)."""
    from doublecover.schedule.timing import Conflict, Exempt, _grid, _runs, depot_points, timelines

    lines, grid = timelines(robots, robot), _grid(robots, robot, dt)
    exempt = Exempt(depot_points(robots, distance))
    pos = [ln.at(grid) for ln in lines]
    free = [exempt.mask(ln, grid, p) for ln, p in zip(lines, pos, strict=True)]
    out = []
    for i in range(len(robots)):
        for j in range(i + 1, len(robots)):
            dist = np.linalg.norm(pos[i] - pos[j], axis=1)
            for a, b in _runs((dist < distance) & ~free[i] & ~free[j]):
                out.append(Conflict((i, j), float(grid[a]), float(grid[b - 1]),
                                    float(dist[a:b].min())))
    return sorted(out, key=lambda c: (c.t_start, c.robots))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 4), seed=st.integers(0, 2**16), distance=st.sampled_from([0.2, 0.5, 1.5]))
def test_timed_conflicts_window_filter_misses_nothing(n, seed, distance):
    """Random walks long enough for many filter windows: the same conflicts as measuring
    every pair at every sample."""
    rng = np.random.default_rng(seed)
    robots = []
    for _ in range(n):
        xy = rng.uniform(0, 3, 2) + np.cumsum(rng.normal(0.0, 0.4, (rng.integers(5, 40), 2)),
                                              axis=0)
        robots.append(RobotPath((Segment(Mode.EXPLORE, xy),)))
    robots = tuple(robots)
    assert timed_conflicts(robots, ROBOT, distance=distance) == _every_sample_conflicts(
        robots, ROBOT, distance)


def _team_from_shared_depots(rng: np.random.Generator, n: int) -> tuple[RobotPath, ...]:
    """Random walks from two shared start points, some waiting before they leave."""
    starts = np.array([[0.0, 0.0], [2.0, 1.0]])
    robots = []
    for k in range(n):
        start = starts[k % 2]
        xy = start + np.cumsum(np.vstack([[0.0, 0.0], rng.normal(0.0, 0.4,
                                                                  (rng.integers(3, 25), 2))]),
                               axis=0)
        segs = [Segment(Mode.EXPLORE, xy)]
        if rng.random() < 0.5:
            segs.insert(0, Segment.waiting(start, float(rng.uniform(1.0, 20.0))))
        robots.append(RobotPath(tuple(segs)))
    return tuple(robots)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 5), seed=st.integers(0, 2**16))
def test_exempt_mask_is_the_distance_of_every_parked_sample(n, seed):
    """The mask measures each run of equal parked points once: the same as measuring
    every parked sample against every depot point."""
    from doublecover.schedule.timing import _AT_DEPOT, Exempt, _grid, depot_points, timelines

    robots = _team_from_shared_depots(np.random.default_rng(seed), n)
    depots = depot_points(robots, D)
    grid = _grid(robots, ROBOT, 0.1)
    for line in timelines(robots, ROBOT):
        pos = line.at(grid)
        want = np.zeros(len(grid), dtype=bool)
        for k in np.flatnonzero(line.parked(grid)):
            want[k] = len(depots) > 0 and np.hypot(*(depots - pos[k]).T).min() <= _AT_DEPOT
        assert np.array_equal(Exempt(depots).mask(line, grid, pos), want)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 5), seed=st.integers(0, 2**16))
def test_conflict_memo_gives_the_conflicts_of_a_fresh_call(n, seed):
    """Calls sharing a memo while one robot's path changes at a time (a wait, a new
    walk) find what a call without a memo finds."""
    from doublecover.schedule.timing import ConflictMemo

    rng = np.random.default_rng(seed)
    robots = list(_team_from_shared_depots(rng, n))
    memo = ConflictMemo()
    for _ in range(6):
        team = tuple(robots)
        assert timed_conflicts(team, ROBOT, distance=D, memo=memo) == timed_conflicts(
            team, ROBOT, distance=D)
        k = int(rng.integers(n))
        robots[k] = (RobotPath((Segment.waiting(robots[k].segments[0].xy[0], 3.0),
                                *robots[k].segments)) if rng.random() < 0.5
                     else _team_from_shared_depots(rng, n)[k])
