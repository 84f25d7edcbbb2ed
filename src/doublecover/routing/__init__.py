"""Routing: tours of G_sim, their realisation and split, and the planners.

Every planner has the same signature, :data:`Planner`: it takes the
prepared :class:`PlanningProblem` and a random generator and returns a
:class:`RoutingResult`.  :func:`get_planner` looks one up by name; the
benchmark treats them all alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from doublecover.cracks.graph import CrackGraph
from doublecover.decomposition import Decomposition
from doublecover.errors import InvalidScenarioError
from doublecover.graphs import GlobalGraphs
from doublecover.routing.realise import Chain, Tour, realise_tour
from doublecover.routing.split import Split, split_chain
from doublecover.scenario import Scenario
from doublecover.trajectory import RobotPath

#: Default :attr:`Conditions.lane_piece` [m]: over the 80 shared maps (N = 3) HCMR's task
#: time is 0.970 of the lawnmower's (0.974 cutting only at joints), its objective lower on
#: 12 maps and higher on none (`benchmarks/results/density-summary-2026-12-22.txt`).
LANE_PIECE_M = 0.5


@dataclass(frozen=True)
class Conditions:
    """How the shared back end realises tours.

    Attributes
    ----------
    paper : bool
        The paper's published setting (``bench table1 --paper-conditions``):
        unregulated tours (every planner but HCMR) are realised as traversed,
        with fixed sweep corners (:func:`realise_tour`'s ``as_traversed``),
        and no run of cells is swept as one.  HCMR's regulated tours keep the
        optimal realisation, which is what Morse boundedness buys.  The lane
        spacing and layout of the paper's setting belong to the decomposition
        (:func:`doublecover.pipeline.prepare`).
    polish : bool
        Reorder the realised items of a tour by or-opt moves where that
        shortens the chain (off under the paper's conditions).
    vrp : str or None
        After the polish, reorder the chosen plan's works by OR-Tools
        vehicle routing (:func:`doublecover.routing.vrp.reorder_split`, one
        of its ``SCOPES``) and the lawnmower's strip pieces likewise, kept
        only where the objective drops; None (the default) skips it (see
        ``benchmarks/results/ordering-2026-12-15.md``: it costs seconds and
        gains little).
    lane_piece : float or None
        With several robots, the split may cut inside lanes, at pieces of at
        most this length [m] (:meth:`~doublecover.routing.chain.Chain.subdivided`):
        a robot's share then moves by pieces instead of whole lanes, which
        balances sparse sites (one lane of the paper's site is 45 s).  None
        cuts only at joints, as the paper's setting does (off under ``paper``,
        and with depots, whose cut search prices the legs at joints).
    """

    paper: bool = False
    polish: bool = True
    vrp: str | None = None
    lane_piece: float | None = LANE_PIECE_M

    def __post_init__(self) -> None:
        from doublecover.routing.vrp import SCOPES

        if self.vrp is not None and self.vrp not in SCOPES:
            raise InvalidScenarioError(
                f"unknown vrp scope {self.vrp!r} (choose from {', '.join(SCOPES)})")
        if self.lane_piece is not None and not (math.isfinite(self.lane_piece)
                                                and self.lane_piece > 0):
            raise InvalidScenarioError(
                f"lane pieces must be a positive length in metres, got {self.lane_piece}")


@dataclass(frozen=True)
class PlanningProblem:
    """Everything a planner needs, in the planning frame (sweep along x).

    Attributes
    ----------
    scenario : Scenario
        The scenario, rotated so that the sweep runs along x.
    crack_graph : CrackGraph
    decomposition : Decomposition
    graphs : GlobalGraphs
    conditions : Conditions
        How tours are realised (this project's optimal realisation, or the
        paper's published setting for the baselines).
    cache : dict
        Memo shared by the planners' realisations of this problem (edge
        variants); derived data only, never an input.
    sensing : Polygon or MultiPolygon or None
        On a site with obstacles, S = W minus the obstacles (what must be
        sensed), while ``scenario.workspace`` is the centre space F the
        robot centre stays in (:func:`doublecover.pipeline.centre_frame`).
        None: the workspace itself.
    """

    scenario: Scenario
    crack_graph: CrackGraph
    decomposition: Decomposition
    graphs: GlobalGraphs
    conditions: Conditions = field(default_factory=Conditions)
    cache: dict[Any, Any] = field(default_factory=dict, compare=False, repr=False)
    sensing: Polygon | MultiPolygon | None = None

    @property
    def workspace(self) -> Polygon:
        return self.scenario.workspace

    @property
    def to_sense(self) -> Polygon | MultiPolygon:
        """What must be sensed: :attr:`sensing`, or the workspace."""
        return self.scenario.workspace if self.sensing is None else self.sensing

    def start_positions(self) -> np.ndarray | None:
        """Each robot's depot position, (N, 2) [m], or None (start where the work starts)."""
        sp = self.scenario.depot_poses()
        return None if sp is None else sp[:, :2]

    @property
    def returns(self) -> bool:
        """Whether every robot's path ends back at its depot."""
        return self.scenario.returns


@dataclass(frozen=True)
class RoutingResult:
    """What a planner returns.

    Attributes
    ----------
    robots : tuple of RobotPath
        One per robot.
    connection_length : float
        Length of the connections the realiser inserted, kept in the paths [m].
    info : dict
        Planner-specific facts, JSON-ready.
    alternatives : tuple of Alternative
        Other plans the planner found on the way, nearly as good, built on
        demand; the pipeline's deconfliction may pick one of them when its
        schedule needs less waiting (:func:`doublecover.pipeline.plan`).
        Empty for most planners.
    """

    robots: tuple[RobotPath, ...]
    connection_length: float
    info: dict[str, Any] = field(default_factory=dict)
    alternatives: tuple[Alternative, ...] = ()


@dataclass(frozen=True)
class Alternative:
    """A candidate plan a planner did not choose, built only when asked for.

    Attributes
    ----------
    name : str
        What it is (e.g. ``tour 3``, ``mgreedy``), for the plan's info.
    objective : float
        Its ``sum L + alpha max t_f`` [m] as the planner ranked it (before any
        refinement ``build`` applies, so at least the built plan's).
    build : callable
        Returns the plan as a :class:`RoutingResult` (no alternatives).
    """

    name: str
    objective: float
    build: Callable[[], RoutingResult] = field(repr=False, compare=False)


Planner = Callable[[PlanningProblem, np.random.Generator], RoutingResult]


@dataclass(frozen=True)
class Allocation:
    """A tour, its realisation and its best split.

    ``chain`` is the chain the split cut: the realisation with its lanes in
    pieces (:attr:`Conditions.lane_piece`) for a team of several robots without
    depots, outside the paper's conditions.
    """

    tour: tuple[tuple[int, int, int], ...]
    chain: Chain
    split: Split


def allocate(problem: PlanningProblem, tour: Tour, *, merge_cells: bool = True,
             regulated: bool = False) -> Allocation:
    """Realise ``tour`` and split it among the team (the shared back end of planners).

    ``merge_cells`` is passed to :func:`~doublecover.routing.realise.realise_tour`;
    under the paper's conditions (:class:`Conditions`) no cells are merged,
    and a tour that is not ``regulated`` (HCMR's) is realised as traversed.
    """
    sc = problem.scenario
    paper = problem.conditions.paper
    chain = realise_tour(tour, problem.graphs.sim, decomposition=problem.decomposition,
                         crack_graph=problem.crack_graph, workspace=sc.workspace,
                         cache=problem.cache, merge_cells=merge_cells and not paper,
                         as_traversed=paper and not regulated,
                         polish=problem.conditions.polish and not paper)
    piece = problem.conditions.lane_piece
    pieces = piece is not None and not paper and sc.team.n_robots > 1 and sc.depot_poses() is None
    # Different tours often realise to the same chain (HCMR's candidates on U100: 9
    # tours, 4 chains); its pieces and split depend only on the chain and the problem.
    key = ("split", chain.signature())
    hit = problem.cache.get(key)
    if hit is None:
        if pieces:
            assert piece is not None
            chain = chain.subdivided(piece)  # the split may cut inside lanes
        split = split_chain(
            chain, n_robots=sc.team.n_robots, robot=sc.robot, alpha=sc.team.alpha,
            polish=problem.conditions.polish and not paper,
            start_positions=problem.start_positions(), workspace=sc.workspace,
            returns=problem.returns)
        hit = problem.cache[key] = (chain, split)
    chain, split = hit
    return Allocation(tuple(tour), chain, split)


def refine(problem: PlanningProblem, alloc: Allocation) -> Allocation:
    """``alloc`` with its works reordered by vehicle routing when :class:`Conditions` asks."""
    cond = problem.conditions
    if cond.vrp is None or cond.paper or not cond.polish:
        return alloc
    from doublecover.routing.vrp import reorder_split

    sc = problem.scenario
    split = reorder_split(alloc.chain, alloc.split, robot=sc.robot, alpha=sc.team.alpha,
                          start_positions=problem.start_positions(), workspace=sc.workspace,
                          scope=cond.vrp)
    return alloc if split is alloc.split else Allocation(alloc.tour, alloc.chain, split)


def get_planner(name: str) -> Planner:
    """The planner registered under ``name``."""
    from doublecover.routing.planners import PLANNERS

    try:
        return PLANNERS[name]
    except KeyError:
        raise InvalidScenarioError(
            f"unknown planner {name!r} (choose from {', '.join(sorted(PLANNERS))})") from None


def planner_names() -> list[str]:
    from doublecover.routing.planners import PLANNERS

    return sorted(PLANNERS)


__all__ = ["Allocation", "Alternative", "Conditions", "Planner", "PlanningProblem",
           "RoutingResult", "allocate", "get_planner", "planner_names", "refine"]
