"""ALIGNMPC and FOLLOWMPC, the paper's two optimal-control problems (paper IV).

Both problems use the model ``q_{k+1} = q_k + dt u_k`` with per-wheel limits
``|A_r(theta_k) u_k| <= omega_max`` over a horizon of ``H`` steps:

* **ALIGNMPC** minimises ``sum ||q_n^k - pi^0||^2_{Q_n} + Q_r (theta^k -
  theta_e*)^2 + ||u^k||^2_{R_r}``: it brings the nozzle to the entry point
  ``pi^0`` of a component's crack with the entry heading ``theta_e*``
  (:func:`doublecover.control.cluster.entry_pose`).
* **FOLLOWMPC** minimises ``sum ||q_n^k - pi'_t(b)||^2_{Q_n} + ||u^k||^2_{R_r}``
  (plus an optional small ``q_band`` pull of the body toward the centre of
  its band, zero reproduces the paper's cost) subject to the body band
  ``|A_e^T r^k + c_e| <= epsilon`` and non-negative nozzle progress
  ``t_e^T J_n(q^k) u^k >= 0``.

**Solver: real-time iteration (RTI) SQP.**  Each problem is built once as a
CasADi function that linearises the nonlinear problem (nozzle position and
progress depend on ``theta``; the wheel matrix rotates with ``theta``)
around the shifted previous solution and returns a Gauss-Newton QP, which
one call of a CasADi conic solver (qpOASES by default, active set, warm
started from the previous solution) solves per control step.  The
constraints on the applied first control are *exact*, not linearised:
``theta_0`` is measured, so wheel speeds, band (linear in position) and
progress at ``k = 0`` are linear in ``u_0``.  A failed QP is reported in
:class:`MPCStepResult` (``success=False``, solver status) and by an
:class:`MPCSolveWarning`; the returned control is then the zero twist,
which satisfies every constraint of both problems.
"""

from __future__ import annotations

import contextlib
import io
import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from doublecover.control.model import OmniRobotModel
from doublecover.errors import InvalidScenarioError

#: Largest control step the nozzle controller is meant for [s], ten times the paper's
#: 0.01 s; see :class:`MPCSettings`.
MAX_DT = 0.1


class MPCSolveWarning(UserWarning):
    """A QP of ALIGNMPC or FOLLOWMPC failed; the step used the zero twist."""


@dataclass(frozen=True)
class MPCSettings:
    """Tuning of both MPC problems; defaults follow the paper (H = 20, dt = 0.01 s).

    Attributes
    ----------
    horizon : int
        Prediction horizon H [steps].
    dt : float
        Step duration [s], ``0 < dt <= MAX_DT`` (0.1 s).  The MPC and the
        simulator share the forward-Euler model, so a larger step does not
        show up as a worse simulation, only as a model the real robot no
        longer follows.  With the paper's robot at the wheel limit, a step
        of 0.1 s moves the nozzle up to 2.5 cm; a robot holding its wheel
        speeds for it ends up to 0.25 mm (5 % of ``epsilon``) from the Euler
        prediction, and one holding the world twist exceeds the wheel limit
        by up to 3 % before the next sample.  Both grow as ``dt**2`` and
        ``dt`` (1 mm and 5.5 % at 0.2 s), and the path tracker's end-point
        gain of 4 1/s needs ``dt < 0.25 s`` not to overshoot.
    q_nozzle : float
        Nozzle position weight Q_n [1/m^2 per step].
    q_heading : float
        ALIGNMPC heading weight Q_r [1/rad^2].
    r_translation, r_rotation : float
        Control weights R_r on (x_dot, y_dot) [s^2/m^2] and theta_dot [s^2/rad^2].
    q_band : float
        Extra FOLLOWMPC weight on the body's band residual; 0 is the paper's cost.
    epsilon : float
        Half width of the body band around the current edge [m], ``<< a``.
    delta : float
        Edge completion threshold: an edge is done at ``s >= 1 - delta``.
    solver : str
        CasADi conic plugin (``qpoases``, ``osqp``, ``qrqp``, ...).
    max_qp_iterations : int
        Active-set working-set changes allowed per QP (qpOASES ``nWSR``).
    jit : bool
        Compile the QP-assembly function with the system C compiler (about
        5 s per problem at build time, about 80 us less per step).
    solver_options : dict
        Extra options for the conic plugin.
    """

    horizon: int = 20
    dt: float = 0.01
    q_nozzle: float = 400.0
    q_heading: float = 20.0
    r_translation: float = 1.0
    r_rotation: float = 0.05
    q_band: float = 50.0
    epsilon: float = 0.005
    delta: float = 0.01
    solver: str = "qpoases"
    max_qp_iterations: int = 200
    jit: bool = False
    solver_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise InvalidScenarioError(
                f"the MPC horizon must be a whole number of steps >= 1, got {self.horizon!r}")
        if not (math.isfinite(self.dt) and 0 < self.dt <= MAX_DT):
            raise InvalidScenarioError(
                f"dt must be in (0, {MAX_DT:g}] s for the nozzle controller, got {self.dt:g} s")
        if not (math.isfinite(self.epsilon) and self.epsilon > 0):
            raise InvalidScenarioError(f"epsilon must be positive, got {self.epsilon}")
        if not 0 <= self.delta < 1:
            raise InvalidScenarioError(f"delta must be in [0, 1), got {self.delta}")
        for name in ("q_nozzle", "q_heading", "r_translation", "r_rotation", "q_band"):
            if not getattr(self, name) >= 0:
                raise InvalidScenarioError(
                    f"{name} must be non-negative, got {getattr(self, name)}")
        if (isinstance(self.max_qp_iterations, bool) or not isinstance(self.max_qp_iterations, int)
                or self.max_qp_iterations < 1):
            raise InvalidScenarioError("max_qp_iterations must be a positive integer, "
                                       f"got {self.max_qp_iterations!r}")


@dataclass(frozen=True)
class MPCStepResult:
    """One control step of an MPC.

    Attributes
    ----------
    u : (3,) float array
        Twist to apply ``(x_dot, y_dot, theta_dot)`` [m/s, m/s, rad/s]; the
        zero twist after a failed solve.
    success : bool
        Whether the QP solver reported success.
    status : str
        The solver's return status.
    solve_time : float
        Wall time of the step (QP assembly and solve) [s].
    predicted : (H + 1, 3) float array
        Predicted poses (the solution, or the warm start after a failure).
    """

    u: np.ndarray
    success: bool
    status: str
    solve_time: float
    predicted: np.ndarray


class _RTIProblem:
    """A condensed QP per step: decision ``w = vec(u_0..u_{H-1})``, built once."""

    def __init__(self, model: OmniRobotModel, settings: MPCSettings, *, follow: bool) -> None:
        import casadi as ca

        self.model = model
        self.settings = settings
        self.follow = follow
        H, dt = settings.horizon, settings.dt
        n_par_stage = 7 if follow else 0  # ref (2), band line (3), tangent (2)
        w = ca.SX.sym("w", 3 * H)
        q0 = ca.SX.sym("q0", 3)
        target = ca.SX.sym("target", 3)  # align: nozzle target (2) and theta* (1)
        stage = ca.SX.sym("stage", n_par_stage * H) if follow else ca.SX.sym("stage", 0)
        sq_n = math.sqrt(settings.q_nozzle)
        sq_r = np.sqrt([settings.r_translation, settings.r_translation, settings.r_rotation])
        res: list[Any] = []
        cons: list[Any] = []
        lb: list[float] = []
        ub: list[float] = []
        q = q0
        wmax = model.max_wheel_speed
        for k in range(H):
            u = w[3 * k:3 * k + 3]
            cons.append(model.casadi_wheel_speeds(q[2], u))
            lb += [-wmax] * 3
            ub += [wmax] * 3
            if follow:
                par = stage[n_par_stage * k:n_par_stage * (k + 1)]
                vel = model.casadi_nozzle_velocity(q[2], u)
                cons.append(par[5] * vel[0] + par[6] * vel[1])
                lb.append(0.0)
                ub.append(math.inf)
            q = q + dt * u
            res.append(sq_r * u)
            nz = model.casadi_nozzle(q)
            if follow:
                res.append(sq_n * (nz - par[0:2]))
                band = par[2] * q[0] + par[3] * q[1] + par[4]
                cons.append(band)
                lb.append(-settings.epsilon)
                ub.append(settings.epsilon)
                if settings.q_band > 0:
                    res.append(math.sqrt(settings.q_band) * band)
            else:
                res.append(sq_n * (nz - target[0:2]))
                res.append(math.sqrt(settings.q_heading) * (q[2] - target[2]))
        r = ca.vertcat(*res)
        c = ca.vertcat(*cons)
        Jr = ca.jacobian(r, w)
        Jc = ca.jacobian(c, w)
        # Gauss-Newton QP in w itself: r(w) ~ r(wb) + Jr (w - wb), likewise c(w).
        hess = ca.densify(ca.mtimes(Jr.T, Jr))
        grad = ca.mtimes(Jr.T, r - ca.mtimes(Jr, w))
        shift = c - ca.mtimes(Jc, w)
        fopts: dict[str, Any] = {}
        if settings.jit:
            fopts = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"]}}
        self._qp_data = ca.Function("qp_data", [w, q0, target, stage],
                                    [hess, grad, Jc, ca.DM(lb) - shift, ca.DM(ub) - shift],
                                    fopts)
        self._n_stage = n_par_stage * H
        opts: dict[str, Any] = {"error_on_fail": False}
        if settings.solver == "qpoases":
            opts.update({"printLevel": "none", "nWSR": settings.max_qp_iterations,
                         "hessian_type": "posdef"})
        elif settings.solver == "osqp":
            opts.update({"osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8,
                                  "max_iter": settings.max_qp_iterations * 50},
                         "warm_start_primal": True})
        else:
            opts.update({"print_iter": False, "print_header": False} if settings.solver == "qrqp"
                        else {})
        opts.update(settings.solver_options)
        hs = ca.Sparsity.dense(3 * H, 3 * H)
        # qpOASES prints its licence banner on every construction; keep stdout clean.
        with contextlib.redirect_stdout(io.StringIO()):
            self._solver = ca.conic(f"{'follow' if follow else 'align'}_qp", settings.solver,
                                    {"h": hs, "a": Jc.sparsity()}, opts)
        self._w = np.zeros(3 * H)
        self._lam_a: Any = None
        self._lam_x: Any = None

    def reset(self) -> None:
        """Forget the warm start (use after a jump in the reference)."""
        self._w = np.zeros(3 * self.settings.horizon)
        self._lam_a = None
        self._lam_x = None

    def solve(self, q0: np.ndarray, target: np.ndarray, stage: np.ndarray,
              label: str) -> MPCStepResult:
        H, dt = self.settings.horizon, self.settings.dt
        t0 = time.perf_counter()
        # Shift the previous solution by one step: the linearisation point.
        wb = np.concatenate([self._w[3:], self._w[-3:]])
        hmat, grad, amat, lba, uba = self._qp_data(wb, q0, target, stage)
        args: dict[str, Any] = {"h": hmat, "g": grad, "a": amat, "lba": lba, "uba": uba,
                                "x0": wb}
        if self._lam_a is not None:
            args["lam_a0"] = self._lam_a
            args["lam_x0"] = self._lam_x
        sol = self._solver(**args)
        stats = self._solver.stats()
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", "unknown"))
        w_new = sol["x"].full().ravel()
        if success and np.all(np.isfinite(w_new)):
            self._w = w_new
            self._lam_a = sol["lam_a"]
            self._lam_x = sol["lam_x"]
            u = w_new[:3].copy()
            u = self.model.saturate(q0, u)  # guards against last-digit excess only
        else:
            success = False
            self.reset()
            u = np.zeros(3)
            w_new = wb
        pred = q0 + dt * np.vstack([np.zeros(3), np.cumsum(w_new.reshape(H, 3), axis=0)])
        elapsed = time.perf_counter() - t0
        if not success:
            warnings.warn(f"{label} QP failed ({status}); applied the zero twist",
                          MPCSolveWarning, stacklevel=3)
        return MPCStepResult(u, success, status, elapsed, pred)


class AlignMPC:
    """ALIGNMPC: bring the nozzle to a crack's entry point with the entry heading.

    Parameters
    ----------
    model : OmniRobotModel
    settings : MPCSettings

    Examples
    --------
    >>> mpc = AlignMPC(OmniRobotModel(), MPCSettings())
    >>> res = mpc.step(np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.0]), 0.5)
    >>> res.success and bool(np.all(np.abs(OmniRobotModel().wheel_speeds(
    ...     np.zeros(3), res.u)) <= 2.0 + 1e-9))
    True
    """

    def __init__(self, model: OmniRobotModel, settings: MPCSettings | None = None) -> None:
        self.settings = settings or MPCSettings()
        self.model = model
        self._problem = _RTIProblem(model, self.settings, follow=False)

    def reset(self) -> None:
        """Drop the warm start."""
        self._problem.reset()

    def step(self, pose: np.ndarray, nozzle_target: np.ndarray,
             theta_target: float) -> MPCStepResult:
        """One control step from ``pose`` toward ``nozzle_target`` [m] and ``theta_target``."""
        tgt = np.array([nozzle_target[0], nozzle_target[1], theta_target], dtype=float)
        return self._problem.solve(np.asarray(pose, dtype=float), tgt, np.zeros(0), "ALIGNMPC")


class FollowMPC:
    """FOLLOWMPC: nozzle on the crack, body in the band of its edge, forward progress.

    Parameters
    ----------
    model : OmniRobotModel
    settings : MPCSettings
    """

    def __init__(self, model: OmniRobotModel, settings: MPCSettings | None = None) -> None:
        self.settings = settings or MPCSettings()
        self.model = model
        self._problem = _RTIProblem(model, self.settings, follow=True)

    def reset(self) -> None:
        """Drop the warm start."""
        self._problem.reset()

    def step(self, pose: np.ndarray, refs: np.ndarray, lines: np.ndarray,
             tangents: np.ndarray) -> MPCStepResult:
        """One control step.

        Parameters
        ----------
        pose : (3,) float array
            Current pose ``(x, y, theta)``.
        refs : (H, 2) float array [m]
            Nozzle reference ``pi'_t(b)`` at prediction steps 1..H.
        lines : (H, 3) float array
            Body band line ``(A_e, c_e)`` (unit normal, offset) at steps 1..H.
        tangents : (H, 2) float array
            Unit edge tangent ``t_e`` for the progress constraint of control 0..H-1.
        """
        stage = np.hstack([refs, lines, tangents]).ravel()
        return self._problem.solve(np.asarray(pose, dtype=float), np.zeros(3), stage, "FOLLOWMPC")


def band_line(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Normalised implicit form ``(A_e, c_e)`` of the line through ``a`` and ``b``.

    ``A_e`` is the unit normal on the left of ``a -> b``; ``A_e^T r + c_e`` is
    the signed distance of ``r`` from the line.
    """
    t = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    t = t / np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    return np.array([n[0], n[1], -float(n @ a)])
