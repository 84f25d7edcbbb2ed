"""Closed-loop simulation of a whole plan: N robots, MPC nozzle control, avoidance.

Model / controller / simulator, as in do-mpc: :class:`OmniRobotModel` is the
plant; each :class:`~doublecover.control.agent.Agent` owns one
:class:`AlignMPC`, one :class:`FollowMPC` (each built once and warm-started
every step) and a path tracker; :class:`~doublecover.control.avoidance.PriorityAvoidance`
decides who moves; :func:`simulate_plan` steps all robots together at ``dt``
and owns the :class:`~doublecover.control.recorder.SimulationRecorder`.

The simulator runs the plan's schedule: a robot at a wait segment holds
until the wait's nominal end, and :func:`~doublecover.schedule.gates.progress_gates`
keep the order of the deconflicted plan when robots fall behind their
nominal timing by different amounts (a robot stands still until the robots
that pass a shared place before it, nominally, have passed it).

Inputs are checked before anything is built: a bad step, horizon, safety
distance or time cap, a plan without robots or with non-finite coordinates
raise :class:`~doublecover.errors.InvalidScenarioError`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from doublecover.control.agent import Agent, AgentSettings, Proposal
from doublecover.control.avoidance import (
    AvoidanceSettings,
    Move,
    PriorityAvoidance,
    default_safety_distance,
    min_separation,
)
from doublecover.control.cluster import Polyline
from doublecover.control.model import OmniRobotModel
from doublecover.control.mpc import MAX_DT, MPCSettings, MPCSolveWarning
from doublecover.control.recorder import SimulationRecorder, StepRecord
from doublecover.control.result import (
    ALIGN,
    DONE,
    FILL_TOLERANCE,
    FOLLOW,
    PHASES,
    TRACK,
    WAIT,
    RobotTrace,
    SimulationResult,
    SolveFailure,
)
from doublecover.errors import InvalidScenarioError
from doublecover.schedule.gates import ProgressGates, progress_gates
from doublecover.trajectory import Mode, Plan, check_finite

__all__ = [
    "ALIGN", "DONE", "FILL_TOLERANCE", "FOLLOW", "MAX_DT", "PHASES", "TRACK", "AvoidanceSettings",
    "RobotTrace", "SimulationResult", "SimulationSettings", "SimulationWarning", "SolveFailure",
    "default_safety_distance", "filling_error", "simulate_plan", "write_simulation_outputs",
]


class SimulationWarning(UserWarning):
    """Something in a closed-loop simulation did not go to plan (failed solves, timeouts)."""


@dataclass(frozen=True)
class SimulationSettings:
    """Everything about a simulation run that is not MPC tuning.

    Attributes
    ----------
    agent : AgentSettings
        Task sequencing and path tracking of each robot.
    avoidance : AvoidanceSettings
        Priority-based collision avoidance.
    max_time_factor, max_time_margin : float
        Default time cap ``max_time_factor * T_nominal + max_time_margin`` [-, s],
        ``T_nominal`` the slowest robot's time at nominal speeds.
    crack_sample_spacing : float
        Spacing of the crack samples the filling coverage is measured on [m].
    nozzle_simplify : float
        Tolerance of the simplification of the open nozzle's path before the
        distance query [m] (well below :data:`FILL_TOLERANCE`).
    gates : bool
        Keep the plan's order at shared places (progress gates).
    gate_margin : float
        Added to the safety distance for the gates [m].
    gate_lookahead : float
        How far ahead in nominal time a robot checks its gate [s] (the gate of
        the last 0.1 s grid time within it: 0.6 s looks 0.5-0.6 s ahead).
    """

    agent: AgentSettings = field(default_factory=AgentSettings)
    avoidance: AvoidanceSettings = field(default_factory=AvoidanceSettings)
    max_time_factor: float = 3.0
    max_time_margin: float = 120.0
    crack_sample_spacing: float = 0.002
    nozzle_simplify: float = 2e-4
    gates: bool = True
    gate_margin: float = 0.05
    gate_lookahead: float = 0.6

    def __post_init__(self) -> None:
        for name in ("max_time_factor", "max_time_margin", "crack_sample_spacing",
                     "nozzle_simplify", "gate_margin", "gate_lookahead"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InvalidScenarioError(
                    f"SimulationSettings.{name} must be a non-negative number, got {value}")
        if not self.crack_sample_spacing > 0:
            raise InvalidScenarioError("SimulationSettings.crack_sample_spacing must be positive")


def simulate_plan(plan: Plan, *, dt: float = 0.01, horizon: int = 20,
                  safety_distance: float | None = None, max_time: float | None = None,
                  settings: MPCSettings | None = None,
                  simulation: SimulationSettings | None = None) -> SimulationResult:
    """Execute a plan in closed loop: all robots, MPC nozzle control, avoidance.

    Parameters
    ----------
    plan : Plan
        Any planner's plan (e.g. ``Plan.from_file("plan.json")``).
    dt : float
        Control and integration step [s] (paper: 0.01 s), ``0 < dt <=``
        :data:`~doublecover.control.mpc.MAX_DT`.
    horizon : int
        MPC horizon H [steps] (paper: 20), ``H >= 1``.
    safety_distance : float, optional
        Smallest allowed centre distance between robots [m]; replaces the one
        of ``simulation.avoidance`` (default :func:`default_safety_distance`).
    max_time : float, optional
        Simulated-time cap [s]; default three times the plan's slowest nominal
        robot time plus 120 s.  Robots not done by then are reported.
    settings : MPCSettings, optional
        MPC tuning; its ``dt`` and ``horizon`` are replaced by the arguments.
    simulation : SimulationSettings, optional
        Tracker, task sequencing, avoidance and measurement settings.

    Returns
    -------
    SimulationResult
        Traces, failures (also announced by a :class:`SimulationWarning`) and
        the data behind :meth:`SimulationResult.metrics`.

    Raises
    ------
    InvalidScenarioError
        Bad ``dt``, ``horizon``, ``safety_distance`` or ``max_time``; a plan
        without a robot that has a path, or with a non-finite coordinate.
    """
    # MPCSettings checks the ranges: 0 < dt <= MAX_DT, horizon >= 1.
    settings = dataclasses.replace(settings or MPCSettings(), dt=_number("dt", dt),
                                   horizon=int(horizon) if isinstance(horizon, np.integer)
                                   else horizon)
    sim = simulation or SimulationSettings()
    if safety_distance is not None:
        sim = dataclasses.replace(sim, avoidance=dataclasses.replace(
            sim.avoidance, safety_distance=_number("safety distance", safety_distance)))
    check_plan(plan)
    robot = plan.scenario.robot
    nominal = max(p.duration(robot) for p in plan.robots)
    t_max = (sim.max_time_factor * nominal + sim.max_time_margin if max_time is None
             else _checked_max_time(max_time))
    model = OmniRobotModel.from_params(robot)
    starts = plan.scenario.depot_poses()
    agents = [Agent(i, p.segments, robot, model, settings, sim.agent,
                    float(starts[i, 2]) if starts is not None and i < len(starts) else 0.0)
              for i, p in enumerate(plan.robots)]
    avoidance = PriorityAvoidance(len(agents), model, sim.avoidance, dt=settings.dt,
                                  detour_speed=robot.v_e, bounds=plan.scenario.workspace.bounds)
    recorder = SimulationRecorder([a.pose for a in agents])
    initial_sep = min_separation([a.pose for a in agents])
    gates = (progress_gates(plan, distance=avoidance.safety_distance, margin=sim.gate_margin,
                            lookahead=sim.gate_lookahead)
             if sim.gates and sum(bool(p.segments) for p in plan.robots) > 1 else None)
    wall = _run(agents, avoidance, recorder, settings.dt, t_max, gates)
    traces = tuple(recorder.trace(i, model, finish_time=a.finish_time,
                                  n_components=a.n_components, notes=tuple(a.notes))
                   for i, a in enumerate(agents))
    samples, weights = crack_samples(plan, sim.crack_sample_spacing)
    result = SimulationResult(
        plan=plan, robots=traces, dt=settings.dt, horizon=settings.horizon,
        safety_distance=avoidance.safety_distance, min_separation=recorder.min_separation,
        failures=tuple(recorder.failures), completed=all(a.phase == DONE for a in agents),
        crack_samples=samples, crack_weights=weights,
        filling_error=filling_error(samples, traces, simplify=sim.nozzle_simplify),
        wall_time=wall, settings=settings, initial_separation=initial_sep)
    _warn(result, t_max)
    return result


def _run(agents: list[Agent], avoidance: PriorityAvoidance, recorder: SimulationRecorder,
         dt: float, t_max: float, gates: ProgressGates | None = None) -> float:
    """Step the team until every robot is done or ``t_max`` [s]; returns the wall time [s]."""
    wall0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MPCSolveWarning)  # the result lists every failure
        t = 0.0
        while any(a.phase != DONE for a in agents) and t < t_max - 1e-9:
            _step(agents, avoidance, recorder, t, dt, gates)
            t += dt
    return time.perf_counter() - wall0


def _step(agents: list[Agent], avoidance: PriorityAvoidance, recorder: SimulationRecorder,
          t: float, dt: float, gates: ProgressGates | None = None) -> None:
    """One step of ``dt`` of the whole team at time ``t``: propose, hold, avoid, move, record."""
    proposals = [a.propose(t) for a in agents]
    for p in proposals:
        if p.failure is not None:
            recorder.record_failure(p.failure)
    holding = [a.phase == WAIT for a in agents]
    if gates is not None:
        # A robot the avoidance holds back for another one is not waited for:
        # that would be a standstill (the avoidance's order wins).
        own = [a.progress() for a in agents]
        progress = np.array([math.inf if a.avoided else p for a, p in zip(agents, own,
                                                                            strict=True)])
        for i, a in enumerate(agents):
            if a.phase not in (DONE, WAIT) and not gates.allows(i, progress, own[i]):
                proposals[i].u = np.zeros(3)
                proposals[i].nozzle_on = False
                holding[i] = True
    for i, a in enumerate(agents):
        if avoidance.detouring(i):
            a.abort_follow()
    moves = avoidance.resolve([a.pose for a in agents], [p.u for p in proposals],
                              [a.phase for a in agents],
                              _predictions(agents, avoidance, holding, t, dt))
    for a, p, m, h in zip(agents, proposals, moves, holding, strict=True):
        recorder.record_step(a.index, _apply(a, p, m, dt, h))
        a.avoided = m.avoiding
    recorder.record_separation(min_separation([a.pose for a in agents]))


def _predictions(agents: list[Agent], avoidance: PriorityAvoidance, holding: list[bool],
                 t: float, dt: float) -> list[np.ndarray | None] | None:
    """Every robot's positions along its reference path after this step, for yielding.

    None with the straight-line prediction.  A robot a progress gate holds
    gets none (its proposal is zero: the straight line has it stand still);
    one at a wait stands until the wait's end, then drives on.
    """
    s = avoidance.settings
    if s.prediction != "path":
        return None
    times = dt + avoidance.yield_times
    return [None if h and a.phase != WAIT
            else a.predicted_positions(t, times, off_path=s.path_tolerance)
            for a, h in zip(agents, holding, strict=True)]


def _apply(agent: Agent, proposal: Proposal, move: Move, dt: float,
           holding: bool = False) -> StepRecord:
    """Move ``agent`` as decided and describe the step."""
    phase = agent.phase
    on = proposal.nozzle_on and not move.avoiding
    agent.apply(move.u, dt)
    line = proposal.line
    band = (abs(float(line[:2] @ agent.pose[:2] + line[2]))
            if line is not None and phase == FOLLOW else math.nan)
    return StepRecord(u=move.u, phase=phase, nozzle_on=on,
                      tracking_error=float(proposal.tracking_error) if on else math.nan,
                      band_residual=band, avoiding=move.avoiding,
                      solve_time=float(proposal.solve_time), pose=agent.pose.copy(),
                      holding=holding)


def _warn(result: SimulationResult, t_max: float) -> None:
    """Announce failed solves and robots that did not finish."""
    failures = result.failures
    if failures:
        warnings.warn(f"{len(failures)} MPC solve(s) failed in the simulation "
                      f"(first at t = {failures[0].time:.2f} s, robot {failures[0].robot}, "
                      f"{failures[0].controller}: {failures[0].status})",
                      SimulationWarning, stacklevel=3)
    if not result.completed:
        late = [i for i, r in enumerate(result.robots) if not math.isfinite(r.finish_time)]
        warnings.warn(f"robot(s) {late} did not finish within max_time = {t_max:.1f} s",
                      SimulationWarning, stacklevel=3)


# --------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------

def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidScenarioError(f"{name} must be a number, got {value!r}")
    return float(value)


def _checked_max_time(max_time: object) -> float:
    value = _number("max_time", max_time)
    if not (math.isfinite(value) and value > 0):
        raise InvalidScenarioError(f"max_time must be a positive number of seconds, got {value:g}")
    return value


def check_plan(plan: Plan) -> None:
    """Raise :class:`InvalidScenarioError` unless ``plan`` can be simulated.

    It needs at least one robot with a path (idle robots beside it are fine),
    and every segment's path and crack interval finite coordinates.
    """
    n = len(plan.robots)
    if n == 0:
        raise InvalidScenarioError("the plan has no robots: nothing to simulate")
    if not any(path.segments for path in plan.robots):
        raise InvalidScenarioError(f"none of the plan's {n} robot(s) has a path: "
                                   "nothing to simulate")
    check_finite(plan.robots)


# --------------------------------------------------------------------------
# Filling coverage
# --------------------------------------------------------------------------

def crack_samples(plan: Plan, spacing: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` [m] along the crack intervals of all service segments.

    Returns
    -------
    samples : (S, 2) float array [m]
    weights : (S,) float array [m]
        Crack length each sample stands for.
    """
    pts: list[np.ndarray] = []
    wts: list[np.ndarray] = []
    for path in plan.robots:
        for seg in path.segments:
            if seg.mode is not Mode.SERVICE or seg.crack is None or len(seg.crack) < 2:
                continue
            try:
                poly = Polyline.from_points(seg.crack)
            except ValueError:
                continue
            m = max(1, int(math.ceil(poly.length / spacing)))
            s = (np.arange(m) + 0.5) * (poly.length / m)
            pts.append(poly.point(s))
            wts.append(np.full(m, poly.length / m))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0)
    return np.vstack(pts), np.concatenate(wts)


def filling_error(samples: np.ndarray, traces: tuple[RobotTrace, ...], *,
                  simplify: float = 2e-4) -> np.ndarray:
    """Distance of each crack sample (S, 2) to the open nozzle's path, (S,) [m] (inf if never open).

    The nozzle runs are simplified by ``simplify`` [m] before the nearest-segment query.
    """
    import shapely
    from shapely import STRtree

    if len(samples) == 0:
        return np.zeros(0)
    pieces = []
    for tr in traces:
        for run in tr.nozzle_runs():
            line = shapely.simplify(shapely.linestrings(run), simplify)
            c = shapely.get_coordinates(line)
            if len(c) < 2:
                c = np.vstack([run[0], run[-1]])
            pieces.append(shapely.linestrings(np.stack([c[:-1], c[1:]], axis=1)))
    if not pieces:
        return np.full(len(samples), np.inf)
    geoms = np.concatenate(pieces)
    tree = STRtree(geoms)
    points = shapely.points(samples)
    idx, dist = tree.query_nearest(points, return_distance=True, all_matches=False)
    out = np.full(len(samples), np.inf)
    out[idx[0]] = dist
    return out


# --------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------

def write_simulation_outputs(result: SimulationResult, out_dir: Path, *,
                             animation: bool = True) -> list[Path]:
    """Write ``sim_metrics.json``, ``simulation.png`` and (optionally) ``simulation.gif``.

    The directory is created if needed; files are written as given (the
    caller decides about overwriting).  The pictures use matplotlib's current
    backend: a caller without a display selects one (``MPLBACKEND=Agg``).
    """
    from doublecover.plotting.simulation import animate_simulation, save_simulation_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    mpath = out / "sim_metrics.json"
    mpath.write_text(json.dumps(result.metrics(), indent=1, sort_keys=True) + "\n",
                     encoding="utf-8")
    written.append(mpath)
    png = out / "simulation.png"
    save_simulation_figure(result, png)
    written.append(png)
    if animation:
        gif = out / "simulation.gif"
        animate_simulation(result, gif)
        written.append(gif)
    return written
