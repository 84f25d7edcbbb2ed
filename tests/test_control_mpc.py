"""ALIGNMPC / FOLLOWMPC: convergence, exact constraints on the applied step, failures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import AlignMPC, FollowMPC, MPCSettings, MPCSolveWarning, band_line

MODEL = OmniRobotModel()
TOL = 1e-9


@pytest.fixture(scope="module")
def align() -> AlignMPC:
    return AlignMPC(MODEL, MPCSettings())


START_POSES = [(0.0, 0.0, 0.0), (0.6, 0.0, math.pi), (-0.4, 0.3, -2.5), (0.2, -0.5, 1.2),
               (0.05, 0.02, 3.0), (-0.3, -0.3, -math.pi / 2), (0.5, 0.5, 6.0)]


@pytest.mark.parametrize("start", START_POSES)
def test_alignment_converges_from_start_poses(align: AlignMPC, start: tuple[float, ...]) -> None:
    target, theta_t = np.array([0.2, 0.1]), 0.7
    q = np.asarray(start, dtype=float)
    align.reset()
    for _ in range(1500):  # 15 s of simulated time at most
        res = align.step(q, target, theta_t)
        assert res.success, res.status
        assert np.max(np.abs(MODEL.wheel_speeds(q, res.u))) <= MODEL.max_wheel_speed + TOL
        q = MODEL.step(q, res.u, 0.01)
        if np.linalg.norm(MODEL.nozzle(q) - target) < 1e-3 and abs(q[2] - theta_t) < 1e-3:
            break
    else:
        pytest.fail(f"alignment from {start} did not converge: nozzle error "
                    f"{np.linalg.norm(MODEL.nozzle(q) - target):.4f} m, yaw {q[2] - theta_t:.3f}")


def _follow_inputs(q: np.ndarray, H: int, v: float = 0.03) -> tuple[np.ndarray, ...]:
    # Straight crack along y = 0, body band around y = 0.
    noz = MODEL.nozzle(q)
    refs = np.column_stack([noz[0] + v * 0.01 * np.arange(1, H + 1), np.zeros(H)])
    lines = np.tile(band_line(np.zeros(2), np.array([1.0, 0.0])), (H, 1))
    tangents = np.tile([1.0, 0.0], (H, 1))
    return refs, lines, tangents


def test_follow_keeps_band_progress_and_wheel_limits() -> None:
    s = MPCSettings()
    mpc = FollowMPC(MODEL, s)
    # Body on the line, nozzle trailing on the crack: theta + phi = pi.
    q = np.array([0.3, 0.0, math.pi - MODEL.phi])
    for _ in range(300):
        refs, lines, tangents = _follow_inputs(q, s.horizon)
        res = mpc.step(q, refs, lines, tangents)
        assert res.success
        assert np.max(np.abs(MODEL.wheel_speeds(q, res.u))) <= MODEL.max_wheel_speed + TOL
        assert float(MODEL.nozzle_jacobian(q[2])[0] @ res.u) >= -TOL   # progress
        q = MODEL.step(q, res.u, s.dt)
        assert abs(q[1]) <= s.epsilon + TOL                           # band
    assert abs(MODEL.nozzle(q)[1]) < 1e-3
    assert MODEL.nozzle(q)[0] > 0.3 - MODEL.D + 0.08  # moved about v_s * 3 s along


def test_infeasible_follow_is_reported_not_hidden() -> None:
    s = MPCSettings()
    mpc = FollowMPC(MODEL, s)
    q = np.array([0.3, 0.05, math.pi - MODEL.phi])  # body 5 cm outside a 5 mm band
    refs, lines, tangents = _follow_inputs(q, s.horizon)
    with pytest.warns(MPCSolveWarning, match="FOLLOWMPC QP failed"):
        res = mpc.step(q, refs, lines, tangents)
    assert not res.success
    assert res.status
    assert np.array_equal(res.u, np.zeros(3))


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="horizon"):
        MPCSettings(horizon=0)
    with pytest.raises(ValueError, match="epsilon"):
        MPCSettings(epsilon=0.0)
