"""The robot model: a three-wheel omnidirectional platform with an offset nozzle.

Paper IV, Fig. 5(c).  The pose is ``q = (x, y, theta)`` in the world frame
and the control is the world-frame twist ``u = q_dot = (x_dot, y_dot,
theta_dot)``.  The discrete model used by the MPC and by the simulator is
the paper's forward-Euler integrator ``q+ = q + dt u``.

Wheel ``j`` (``j = 0, 1, 2``) sits at body angle ``alpha_j = 2 pi j / 3`` and
distance ``L = wheel_base`` from the centre and rolls perpendicular to its
spoke, so its angular speed is

    omega_j = (-sin(theta + alpha_j) x_dot + cos(theta + alpha_j) y_dot
               + L theta_dot) / wheel_radius,

that is ``omega = A_r(theta) u`` with a full-rank ``A_r``.  The nozzle sits
at ``q_n = p + D R(theta) [cos phi, sin phi]`` with Jacobian
``J_n = [I_2, D (-sin(theta + phi), cos(theta + phi))]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import RobotParams

#: The paper's robot: the defaults below are its values (one home: RobotParams).
_PAPER_ROBOT = RobotParams()

#: Body angles of the three wheels [rad].
WHEEL_ANGLES = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)


@dataclass(frozen=True)
class OmniRobotModel:
    """Kinematics of one crack-filling robot, built from :class:`RobotParams`.

    The defaults are those of ``RobotParams()``, the paper's robot.

    Attributes
    ----------
    wheel_radius : float
        Omni-wheel radius r_w [m].
    wheel_base : float
        Centre-to-wheel distance L [m].
    max_wheel_speed : float
        Per-wheel limit ``|omega_j| <= omega_max`` [rad/s].
    D : float
        Nozzle offset from the body centre [m].
    phi : float
        Nozzle mounting angle in the body frame [rad].

    Examples
    --------
    >>> m = OmniRobotModel.from_params(RobotParams())
    >>> q = np.array([1.0, 2.0, 0.0])
    >>> np.round(m.nozzle(q) - q[:2], 3)
    array([ 0.093, -0.161])
    >>> bool(np.all(np.abs(m.wheel_speeds(q, np.array([0.1, 0.0, 0.0]))) <= m.max_wheel_speed))
    True
    """

    wheel_radius: float = _PAPER_ROBOT.wheel_radius
    wheel_base: float = _PAPER_ROBOT.wheel_base
    max_wheel_speed: float = _PAPER_ROBOT.max_wheel_speed
    D: float = _PAPER_ROBOT.D
    phi: float = _PAPER_ROBOT.phi

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "wheel_base", "max_wheel_speed"):
            if not getattr(self, name) > 0:
                raise InvalidScenarioError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.D >= 0:
            raise InvalidScenarioError(f"D must be non-negative, got {self.D}")

    @classmethod
    def from_params(cls, params: RobotParams) -> OmniRobotModel:
        """The model of a robot described by the scenario's parameters."""
        return cls(wheel_radius=params.wheel_radius, wheel_base=params.wheel_base,
                   max_wheel_speed=params.max_wheel_speed, D=params.D, phi=params.phi)

    # -- kinematics (numpy) -------------------------------------------------
    def wheel_matrix(self, theta: float) -> np.ndarray:
        """``A_r(theta)``, (3, 3): wheel speeds [rad/s] from a world twist."""
        ang = theta + np.asarray(WHEEL_ANGLES)
        return np.column_stack([-np.sin(ang), np.cos(ang),
                                np.full(3, self.wheel_base)]) / self.wheel_radius

    def wheel_speeds(self, pose: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Wheel angular speeds ``omega = A_r(theta) u``, (3,) [rad/s]."""
        return self.wheel_matrix(float(pose[2])) @ np.asarray(u, dtype=float)

    def nozzle(self, pose: np.ndarray) -> np.ndarray:
        """Nozzle position(s) ``q_n``; pose (3,) or (K, 3) -> (2,) or (K, 2) [m]."""
        q = np.asarray(pose, dtype=float)
        ang = q[..., 2] + self.phi
        return q[..., :2] + self.D * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    def nozzle_jacobian(self, theta: float) -> np.ndarray:
        """``J_n(theta)``, (2, 3): nozzle velocity from the world twist."""
        ang = theta + self.phi
        return np.array([[1.0, 0.0, -self.D * math.sin(ang)],
                         [0.0, 1.0, self.D * math.cos(ang)]])

    def step(self, pose: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The discrete model ``q+ = q + dt u`` (paper IV)."""
        return np.asarray(pose, dtype=float) + dt * np.asarray(u, dtype=float)

    def saturate(self, pose: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Scale ``u`` down (direction kept) until every wheel is within its limit."""
        u = np.asarray(u, dtype=float)
        peak = float(np.max(np.abs(self.wheel_speeds(pose, u))))
        if peak <= self.max_wheel_speed:
            return u
        return u * (self.max_wheel_speed / peak)

    def body_pose_for_nozzle(self, nozzle_xy: np.ndarray, theta: float) -> np.ndarray:
        """The body pose that puts the nozzle at ``nozzle_xy`` with yaw ``theta``."""
        ang = theta + self.phi
        p = np.asarray(nozzle_xy, dtype=float) - self.D * np.array([math.cos(ang), math.sin(ang)])
        return np.array([p[0], p[1], theta])

    @property
    def max_translation_speed(self) -> float:
        """Largest pure-translation speed reachable in every direction [m/s]."""
        # Spokes 120 deg apart: the worst wheel sees |sin| = 1 in some direction.
        return self.max_wheel_speed * self.wheel_radius

    # -- kinematics (CasADi) ------------------------------------------------
    def casadi_wheel_speeds(self, theta: Any, u: Any) -> Any:
        """Symbolic ``A_r(theta) u`` for CasADi expressions (3x1)."""
        import casadi as ca

        rows = [(-ca.sin(theta + a) * u[0] + ca.cos(theta + a) * u[1] + self.wheel_base * u[2])
                / self.wheel_radius for a in WHEEL_ANGLES]
        return ca.vertcat(*rows)

    def casadi_nozzle(self, q: Any) -> Any:
        """Symbolic nozzle position of the pose ``q`` (2x1)."""
        import casadi as ca

        return ca.vertcat(q[0] + self.D * ca.cos(q[2] + self.phi),
                          q[1] + self.D * ca.sin(q[2] + self.phi))

    def casadi_nozzle_velocity(self, theta: Any, u: Any) -> Any:
        """Symbolic ``J_n(theta) u`` (2x1)."""
        import casadi as ca

        return ca.vertcat(u[0] - self.D * ca.sin(theta + self.phi) * u[2],
                          u[1] + self.D * ca.cos(theta + self.phi) * u[2])
