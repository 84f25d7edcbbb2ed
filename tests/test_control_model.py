"""Invariants of the robot model, CLUSTEREDGES and the entry pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from doublecover.control.cluster import Polyline, cluster_edges, entry_pose
from doublecover.control.model import OmniRobotModel
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, RobotPath, Segment

MODEL = OmniRobotModel.from_params(RobotParams())
angles = st.floats(-10.0, 10.0, allow_nan=False)


@given(theta=angles, u=st.tuples(*[st.floats(-1, 1)] * 3))
@settings(max_examples=60, deadline=None)
def test_wheel_matrix_inverts_and_saturation_holds(theta: float, u: tuple[float, ...]) -> None:
    a = MODEL.wheel_matrix(theta)
    assert abs(np.linalg.det(a)) > 1e-6  # full rank
    v = np.asarray(u)
    # Pure rotation spins every wheel alike; translation sums to zero over the wheels.
    assert np.allclose(a @ np.array([0, 0, 1.0]), MODEL.wheel_base / MODEL.wheel_radius)
    assert abs(float(np.sum(a @ np.array([v[0], v[1], 0.0])))) < 1e-9
    s = MODEL.saturate(np.array([0, 0, theta]), v * 5)
    assert np.max(np.abs(MODEL.wheel_speeds(np.array([0, 0, theta]), s))) <= \
        MODEL.max_wheel_speed * (1 + 1e-12)


@given(theta=angles, u=st.tuples(*[st.floats(-1, 1)] * 3))
@settings(max_examples=60, deadline=None)
def test_nozzle_jacobian_matches_finite_differences(theta: float, u: tuple[float, ...]) -> None:
    q = np.array([0.3, -0.2, theta])
    v = np.asarray(u)
    h = 1e-7
    fd = (MODEL.nozzle(q + h * v) - MODEL.nozzle(q - h * v)) / (2 * h)
    assert np.allclose(MODEL.nozzle_jacobian(theta) @ v, fd, atol=1e-6)
    assert math.isclose(float(np.linalg.norm(MODEL.nozzle(q) - q[:2])), MODEL.D)


def test_paper_speed_fits_wheel_limit() -> None:
    # v_e in any direction must be reachable within the wheel limit.
    for psi in np.linspace(0, 2 * np.pi, 37):
        u = 0.1 * np.array([math.cos(psi), math.sin(psi), 0.0])
        assert np.max(np.abs(MODEL.wheel_speeds(np.zeros(3), u))) <= MODEL.max_wheel_speed


def _svc(xy: list[tuple[float, float]], crack: list[tuple[float, float]] | None = None,
         edge: int = 0) -> Segment:
    return Segment(Mode.SERVICE, np.asarray(xy, float),
                   np.asarray(crack if crack else xy, float), edge)


def test_cluster_edges_groups_head_to_tail_runs() -> None:
    segs = (
        Segment(Mode.TRANSIT, np.array([(-1.0, 0.0), (0.0, 0.0)])),
        _svc([(0, 0), (1, 0)], [(0, 0), (0.5, 0.03), (1, 0)], 0),
        _svc([(1, 0), (2, 0.3)], edge=1),            # 17 deg turn: same component
        _svc([(2, 0.3), (2, 1.3)], edge=2),          # 73 deg turn: split (re-align)
        Segment(Mode.EXPLORE, np.array([(2.0, 1.3), (3.0, 1.3)])),
        _svc([(3, 1.3), (3, 2.0)], edge=3),
        _svc([(3.5, 2.0), (3.5, 3.0)], edge=4),      # gap: split
    )
    comps = cluster_edges(RobotPath(segs))
    assert [c.segments for c in comps] == [(1, 2), (3,), (5,), (6,)]
    assert [c.split_reason for c in comps] == ["turn", "mode", "gap", "mode"]
    c0 = comps[0]
    # The component's crack is the union of its intervals, in driving order.
    assert c0.crack.length == pytest.approx(2 * math.hypot(0.5, 0.03) + math.hypot(1, 0.3))
    assert c0.edge_breaks[-1] == pytest.approx(c0.crack.length)
    assert c0.edge_at(0.5) == 0 and c0.edge_at(c0.crack.length - 0.01) == 1
    # Every service segment is in exactly one component.
    members = [i for c in comps for i in c.segments]
    assert sorted(members) == [i for i, s in enumerate(segs) if s.mode is Mode.SERVICE]


@given(sigma=st.floats(0.0, 1.0), dev=st.floats(-0.06, 0.06), theta0=angles)
@settings(max_examples=50, deadline=None)
def test_entry_pose_puts_nozzle_on_crack_and_body_on_skeleton(sigma: float, dev: float,
                                                              theta0: float) -> None:
    x = np.linspace(0, 1, 51)
    crack = np.column_stack([x, dev * np.sin(np.pi * x)])
    comp = cluster_edges(RobotPath((_svc([(0, 0), (1, 0)], crack.tolist()),)))[0]
    pose = entry_pose(comp, sigma, MODEL.D, MODEL.phi, theta0)
    assert np.allclose(MODEL.nozzle(pose), comp.crack.point(sigma), atol=1e-9)
    assert abs(pose[1]) < 1e-9                     # body on the (extended) edge line
    assert pose[0] > comp.crack.point(sigma)[0]    # the nozzle trails the body
    assert abs(pose[2] - theta0) <= math.pi + 1e-9


def test_polyline_projection_and_extension() -> None:
    pl = Polyline.from_points(np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]))
    assert pl.project(np.array([0.4, 0.1])) == pytest.approx((0.4, 0.1))
    assert pl.project(np.array([1.2, 1.5]), extend=True)[0] == pytest.approx(2.5)
    assert np.allclose(pl.point(2.5), (1.0, 1.5))
    assert pl.distance(np.array([[0.5, -0.2], [2.0, 0.5]])) == pytest.approx([0.2, 1.0])
