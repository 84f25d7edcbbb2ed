"""HCMR: hierarchical cyclic merging regulation (paper III-C, Algorithms 1-2).

HCMR does not take one Eulerian tour of G_sim, as SCC does: it builds a set
of *regulated* tours whose edge order follows the cycle structure of the
Reeb/crack graph (sweep the cells around a hole, cross through the crack
edges that separate them, leave through a cell), keeps those that are Morse
bounded (:mod:`doublecover.routing.morse`), realises and splits each of them
among the team and returns the best (tour, split).

Stages (each a pure function; modules by stage)
-----------------------------------------------
``basis`` (stages 1-3), ``cms`` (4), ``bp`` (5), ``costing`` (the batch
coster of stage 6) and this module (stage 6, :func:`hcmr_tours`,
:func:`plan_hcmr`).

1. :func:`disjoint_cycle_basis` (Theorem 1 (i)).  Cycles live in the *work
   graph*, G_sim without its transit (matching) edges; they are GF(2)
   edge-incidence vectors (Python ints as bit sets over edge indices) so
   parallel cell edges around a hole are handled like any other cycle.
   Start: fundamental cycles of a BFS spanning forest from the leftmost
   vertex.  Reduction: the *Reeb cells of a cycle* are its cell edges; while
   some cycle C_i has a non-empty cell set contained in another's, C_j,
   C_j is replaced by C_j xor C_i (split into simple cycles when it is not
   one, keeping the piece that preserves independence).  Cycles without
   cells (crack-only loops) are used to shorten others without changing
   their cells.  The potential (total cells, total edges) strictly drops,
   so the loop ends; the result is a cycle basis of the work graph in which
   no cycle's cells are contained in another's.
2. :func:`containment_hierarchy`.  Each cycle is drawn as a closed polygon
   (cell edges through their cell's centroid, crack and other edges along
   their geometry); the depth of a cycle is the number of cycle polygons
   that contain it; outer cycles come first.
3. :func:`hierarchical_components` (paper Fig. 4a).  Every edge belongs to
   the outermost level whose cycles contain it.  *Bridges* are the edges in
   no cycle of the work graph (crack trees, dead-end cells) plus the transit
   edges (they connect, they do not enclose); a bridge joins the outermost
   level it touches.  Each level's edges split into connected components.
4. :func:`cyclic_merging_search` (Algorithm 1).  Per component a DFS over
   sequences of its segments (cycles and bridges) from the leftmost bridge
   (leftmost cycle if there is none).  The visited cycles are merged into
   M = xor of their edge sets; a next cycle is admissible only if it meets M
   in a simple path (Theorem 1 (ii): shared edges forming one path and no
   other common vertex, or a single common vertex), a cycle entered from a
   bridge has a cell edge at the entry vertex and a bridge attached to
   cycles attaches at a vertex with a cell edge (Theorem 1 (iii)).
5. :func:`back_propagate` (Algorithm 2).  A sequence of all segments (the
   component sequences concatenated level by level, outer first) is
   expanded into an Eulerian circuit of G_sim by a priority Hierholzer
   walk: internal edges shared with the next cycle first
   (GREEDYCOVERINTERNALEDGES), leave the current cycle at its first vertex
   shared with the next segment (CYCLETONEXTSEGMENT), out of a bridge into a
   cell edge (Theorem 1 (iii)), continuous attachments before
   discontinuous ones.  Hierholzer's splicing of the closed sub-walks is
   exactly the concatenation of Theorem 2, so the result is always an
   Eulerian circuit, even where the rules cannot all be met.
6. :func:`plan_hcmr`: every candidate tour is checked for Morse
   boundedness; the Morse-bounded ones (all candidates if none is) are
   ranked by their single-robot realised length and the best
   ``max_allocations`` go through the balanced N-way split, together with
   the SCC tour (:func:`~doublecover.routing.tours.scc_tour`, the tour of
   G-mSCC, so that HCMR never does worse than G-mSCC); the least
   ``sum L + alpha * max t_f`` wins and is refined.  mGreedy's plan on the
   same problem (nearest unserved lane or crack edge) is the last candidate
   (:data:`BASELINE_CANDIDATES`): priced by the same objective from its robot
   paths, it replaces HCMR's plan only when strictly lower (relative margin
   :data:`CANDIDATE_RTOL`), so HCMR's objective is never above G-mSCC's or
   mGreedy's on a problem.  It runs with a copy of the rng HCMR was given,
   so it is exactly the plan mGreedy makes with the same seed.  S-mSCC's
   plan is not a candidate: it never beat HCMR's on the 200 maps of
   ``benchmarks/bench_hcmr_stress.py baselines`` (as a candidate: chosen on
   none) and costs up to minutes on large maps (it re-runs stages 2-6 per
   strip: 67 s on 1,500 separate cracks, mGreedy 2 s).

Bounded search (what it costs)
------------------------------
CMS is exponential in the worst case.  It is bounded by (a) memoising
dead-end visited sets (an exact pruning: whether a set of visited segments
can be completed does not depend on the order it was visited in), (b) at
most ``max_expansions`` DFS expansions per run, (c) ``n_restarts`` runs per
component, each keeping its first complete sequence, the first with the
geometric (sweep-order) child order and the others with rng-perturbed
orders, and (d) at most ``max_sequences`` global sequences.  The cost is
completeness: the candidate set is a sample of the admissible sequences,
not all of them, so the optimality of Theorem 1 is only as good as that
sample; the exhaustive tests measure the effect.  Every search is
iterative (explicit stacks), so no input is too deep for Python.  With the caps fixed,
planning time grows polynomially (about quadratically in the number of
segments: each expansion checks its neighbours against M in O(edges)).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from doublecover.routing import (
    Allocation,
    Alternative,
    Planner,
    PlanningProblem,
    RoutingResult,
    allocate,
    refine,
)
from doublecover.routing.baselines import plan_mgreedy
from doublecover.routing.hcmr.basis import (
    CmsSegment,
    Component,
    Cycle,
    EdgeTable,
    Hierarchy,
    Triple,
    containment_hierarchy,
    cycle_polygon,
    disjoint_cycle_basis,
    hierarchical_components,
)
from doublecover.routing.hcmr.bp import BpMode, Continuity, EdgeGeometry, back_propagate
from doublecover.routing.hcmr.cms import (
    CmsResult,
    MergeCache,
    cyclic_merging_search,
    merge_is_valid,
)
from doublecover.routing.hcmr.costing import TourCoster
from doublecover.routing.tours import scc_tour
from doublecover.trajectory import team_objective

__all__ = [
    "BASELINE_CANDIDATES",
    "CANDIDATE_RTOL",
    "BpMode",
    "CmsResult",
    "CmsSegment",
    "Component",
    "Cycle",
    "EdgeTable",
    "HcmrCandidates",
    "Hierarchy",
    "MergeCache",
    "TourCoster",
    "back_propagate",
    "containment_hierarchy",
    "cycle_polygon",
    "cyclic_merging_search",
    "disjoint_cycle_basis",
    "hcmr_tours",
    "hierarchical_components",
    "merge_is_valid",
    "path_objective",
    "plan_hcmr",
]

#: Baseline planners whose plans on the same problem are HCMR's last candidates
#: (G-mSCC's tour is a candidate tour of its own, before the refinement).
BASELINE_CANDIDATES: dict[str, Planner] = {"mgreedy": plan_mgreedy}
#: A baseline's plan replaces HCMR's only when its objective is lower by more than this
#: fraction (ties and rounding keep HCMR's own plan).
CANDIDATE_RTOL = 1e-9


@dataclass(frozen=True)
class HcmrCandidates:
    """HCMR's regulated tours and how they were found.

    Attributes
    ----------
    tours : tuple of tuple of (u, v, key)
        Distinct Eulerian circuits of G_sim.
    stats : dict
        Sizes of the basis, hierarchy and search (JSON-ready).
    """

    tours: tuple[tuple[Triple, ...], ...]
    stats: dict[str, Any] = field(default_factory=dict)


def _global_choices(results: Sequence[CmsResult], rng: np.random.Generator,
                    max_sequences: int) -> list[tuple[int, ...]]:
    """Which sequence of each component: the base and one-component variations."""
    n_comp = len(results)
    choice_sets: list[tuple[int, ...]] = [tuple(0 for _ in results)]
    for ci, res in enumerate(results):
        for a in range(1, len(res.sequences)):
            alt = [0] * n_comp
            alt[ci] = a
            choice_sets.append(tuple(alt))
    n_combos = float(np.prod([float(len(r.sequences)) for r in results]))
    while len(choice_sets) < min(max_sequences, n_combos):
        pick = tuple(int(rng.integers(len(r.sequences))) for r in results)
        if pick not in choice_sets:
            choice_sets.append(pick)
    return choice_sets[:max_sequences]


@dataclass(frozen=True)
class _Expansion:
    """One back propagation of a global sequence."""

    mode: BpMode
    continuity_first: bool
    orientation: list[int]
    rng: np.random.Generator | None


def _expansions(n_seq: int, modes: Sequence[BpMode], n_orientations: int,
                n_random_expansions: int, rng: np.random.Generator,
                light: bool) -> list[_Expansion]:
    """The back propagations of one sequence (``light``: a variation, a quarter of them)."""
    orients: list[list[int]] = [[1] * n_seq, [-1] * n_seq]
    orients += [list(rng.choice([-1, 1], n_seq)) for _ in range(n_orientations)]
    runs = [_Expansion(mode, cf, o, None) for o in orients for mode in modes
            for cf in (False, True)]
    runs += [_Expansion(modes[k % len(modes)], bool(k % 2), orients[k % len(orients)], rng)
             for k in range(n_random_expansions)]
    return runs[: max(4, len(runs) // 4)] if light else runs


def hcmr_tours(problem: PlanningProblem, *, rng: np.random.Generator | int | None = None,
               n_restarts: int = 8, max_expansions: int = 4000, max_sequences: int = 48,
               modes: Sequence[BpMode | str] = (BpMode.SWITCH, BpMode.FINISH),
               n_orientations: int = 2, n_random_expansions: int = 2,
               continuity: Continuity | None = None) -> HcmrCandidates:
    """Stages 1-5: the regulated Eulerian tours of G_sim.

    Parameters
    ----------
    problem : PlanningProblem
    rng : numpy.random.Generator or int or None
    n_restarts, max_expansions
        CMS budget per component (see :func:`cyclic_merging_search`).
    max_sequences : int
        Global sequences kept: the base (each component's first sequence)
        and single-component variations of it.
    modes : sequence of BpMode
        Back-propagation modes (see :class:`BpMode`); each runs with the
        bridge rule first and with continuity first.
    n_orientations : int
        Random cycle orientations per sequence, besides all-forward and
        all-backward (cycle commutativity in back propagation).
    n_random_expansions : int
        Further expansions per sequence with jittered tie breaking.
    continuity : callable, optional
        Attachment continuity for back propagation.

    Returns
    -------
    HcmrCandidates

    Examples
    --------
    >>> import numpy as np
    >>> from shapely.geometry import box
    >>> from doublecover.pipeline import prepare
    >>> from doublecover.scenario import CrackNetwork, Scenario
    >>> sc = Scenario(workspace=box(0, 0, 2, 1.5),
    ...               cracks=CrackNetwork((np.array([[0.8, 0.7], [1.2, 0.8]]),)))
    >>> cands = hcmr_tours(prepare(sc).problem, rng=0)
    >>> from doublecover.graphs import tour_is_eulerian
    >>> all(tour_is_eulerian(prepare(sc).problem.graphs.sim, list(t)) for t in cands.tours)
    True
    """
    rng = np.random.default_rng(rng)
    bp_modes = [BpMode(m) for m in modes]
    sim = problem.graphs.sim
    table = EdgeTable.of(sim)
    geometry = EdgeGeometry.of(table)
    cycles = disjoint_cycle_basis(sim, table=table)
    hier = containment_hierarchy(problem, cycles, table=table)
    comps = hierarchical_components(problem, cycles, hier, table=table)
    results = [cyclic_merging_search(table, c, rng=rng, n_restarts=n_restarts,
                                     max_expansions=max_expansions) for c in comps]
    choice_sets = _global_choices(results, rng, max_sequences)
    tours: list[tuple[Triple, ...]] = []
    seen = set()
    for ch in choice_sets:
        seq: list[CmsSegment] = []
        for comp, res, a in zip(comps, results, ch, strict=True):
            seq.extend(comp.segments[k] for k in res.sequences[a])
        for ex in _expansions(len(seq), bp_modes, n_orientations, n_random_expansions, rng,
                              light=ch != choice_sets[0]):
            tour = tuple(back_propagate(problem, table, seq, mode=ex.mode, continuity=continuity,
                                        continuity_first=ex.continuity_first,
                                        orientation=ex.orientation, rng=ex.rng,
                                        geometry=geometry))
            if tour not in seen:
                seen.add(tour)
                tours.append(tour)
    return HcmrCandidates(tuple(tours), _stats(cycles, hier, comps, results, choice_sets))


def _stats(cycles: Sequence[Cycle], hier: Hierarchy, comps: Sequence[Component],
           results: Sequence[CmsResult], choice_sets: Sequence[tuple[int, ...]]
           ) -> dict[str, Any]:
    """Sizes of the basis, hierarchy and search (JSON-ready)."""
    return {
        "n_cycles": len(cycles),
        "n_levels": len(hier.levels),
        "n_components": len(comps),
        "n_bridges": sum(s.kind == "bridge" for c in comps for s in c.segments),
        "cms_sequences": [len(r.sequences) for r in results],
        "cms_expansions": int(sum(r.expansions for r in results)),
        "cms_relaxed_components": int(sum(r.relaxed for r in results)),
        "n_global_sequences": len(choice_sets),
    }


def path_objective(problem: PlanningProblem, robots: Sequence[Any]) -> float:
    """``sum L + alpha * max t_f`` [m] of robot paths, as the split prices a plan."""
    return team_objective(robots, problem.scenario.robot, problem.scenario.team.alpha)


def _baseline_plans(problem: PlanningProblem, rng: np.random.Generator
                    ) -> dict[str, tuple[RoutingResult, float]]:
    """Every baseline's plan (:data:`BASELINE_CANDIDATES`) with its objective.

    Every baseline runs with its own copy of ``rng`` (the state HCMR was
    given), so each is the plan that planner makes alone with the same seed.
    """
    out = {}
    for name, planner in BASELINE_CANDIDATES.items():
        res = planner(problem, copy.deepcopy(rng))
        out[name] = (res, path_objective(problem, res.robots))
    return out


def _best_baseline(plans: dict[str, tuple[RoutingResult, float]], objective: float
                   ) -> str | None:
    """The baseline strictly better than ``objective`` (the best of them), or None."""
    best: str | None = None
    for name, (_, value) in plans.items():
        bar = objective if best is None else plans[best][1]
        if value < bar - CANDIDATE_RTOL * abs(bar):
            best = name
    return best


def _allocations(problem: PlanningProblem, tours: Sequence[tuple[Triple, ...]],
                 ids: Sequence[int], scc: tuple[Triple, ...] | None, *,
                 merge_cells: bool) -> tuple[int, dict[int, Allocation]]:
    """The split of each of ``tours`` (named by ``ids``) and of ``scc`` (id -1), and
    the id of the least objective.

    G-mSCC's tour ``scc`` goes last and wins only when strictly better; it is
    skipped when None or already among ``tours``.
    """
    allocs: dict[int, Allocation] = {}
    best: int | None = None
    for i, tour in zip(ids, tours, strict=True):
        allocs[i] = allocate(problem, tour, merge_cells=merge_cells, regulated=True)
        if best is None or allocs[i].split.objective < allocs[best].split.objective - 1e-12:
            best = i
    assert best is not None
    if scc is not None and scc not in set(tours):
        allocs[-1] = allocate(problem, scc, merge_cells=merge_cells)
        if allocs[-1].split.objective < allocs[best].split.objective - 1e-12:
            best = -1
    return best, allocs


def _alternatives(problem: PlanningProblem, info: dict[str, Any], best: int,
                  baseline: str | None, allocs: dict[int, Allocation], refined: Allocation,
                  baselines: dict[str, tuple[RoutingResult, float]]) -> tuple[Alternative, ...]:
    """Every candidate HCMR did not choose, as :class:`Alternative` plans.

    ``best`` is the tour whose refined split is ``refined`` and ``baseline``
    the baseline that beat it (None: none did, the tour is the plan).  Other
    tours' splits are refined (:func:`~doublecover.routing.refine`) only when
    built.
    """

    def tour_plan(i: int) -> RoutingResult:
        alloc = refined if i == best else refine(problem, allocs[i])
        return RoutingResult(alloc.split.robots, alloc.split.connection_length, info={
            **info, "objective_m": float(alloc.split.objective), "chosen_scc_tour": i < 0,
            "chosen_baseline": None, "alternative": _tour_name(i)})

    def baseline_plan(name: str) -> RoutingResult:
        res, value = baselines[name]
        return RoutingResult(res.robots, res.connection_length, info={
            **info, "objective_m": value, "chosen_scc_tour": False, "chosen_baseline": name,
            "alternative": name})

    out = [Alternative(_tour_name(i), float((refined if i == best else a).split.objective),
                       functools.partial(tour_plan, i))
           for i, a in allocs.items() if baseline is not None or i != best]
    out += [Alternative(name, value, functools.partial(baseline_plan, name))
            for name, (_, value) in baselines.items() if name != baseline]
    return tuple(out)


def _tour_name(i: int) -> str:
    return "scc tour" if i < 0 else f"tour {i}"


def _ranked_tours(problem: PlanningProblem, rng: np.random.Generator,
                  restrict_to_bounded: bool, search: dict[str, Any]) -> tuple[Any, ...]:
    """HCMR's candidate tours, their Morse reports, the bounded ones and the
    pool to allocate (bounded ones if asked and any, shortest single-robot
    realisation first)."""
    from doublecover.routing.morse import MorseModel, morse_report

    model = MorseModel(problem)
    cands = hcmr_tours(problem, rng=rng, continuity=model.continuous, **search)
    tours = list(cands.tours)
    ev = TourCoster(problem).evaluate(tours)
    reports = [morse_report(problem, t, model=model, connection_length=float(c))
               for t, c in zip(tours, ev["connection"], strict=True)]
    bounded = [i for i, r in enumerate(reports) if r.bounded]
    pool = bounded if (bounded and restrict_to_bounded) else list(range(len(tours)))
    pool.sort(key=lambda i: (float(ev["single"][i]), i))
    return model, cands, tours, reports, bounded, pool


def plan_hcmr(problem: PlanningProblem, rng: np.random.Generator, *,
              max_allocations: int = 8, restrict_to_bounded: bool = True,
              merge_cells: bool = True, include_scc_tour: bool = True,
              include_baselines: bool = True, **search: Any) -> RoutingResult:
    """HCMR planner: regulated tours, Morse-bounded set, best balanced split.

    Parameters
    ----------
    problem : PlanningProblem
    rng : numpy.random.Generator
    max_allocations : int
        Tours of the Morse-bounded set that go through the N-way split, the
        shortest single-robot realisations first (all of them when the set
        is smaller).
    restrict_to_bounded : bool
        Choose only among Morse-bounded tours (the paper's set P) when it
        is not empty; otherwise among all candidates.
    merge_cells : bool
        Realise runs of continuously attached cells as one sweep region
        (:func:`~doublecover.routing.realise.realise_tour`).  The candidates
        are ranked by the per-cell realisation (:class:`TourCoster`) either
        way; False makes the plan's length exactly the coster's.
    include_scc_tour : bool
        Also allocate G-mSCC's tour (:func:`~doublecover.routing.tours.scc_tour`),
        so that the plan is never worse than G-mSCC's.  False leaves only
        the regulated tours (the set Theorem 1 is about) and no baseline plan.
    include_baselines : bool
        Also mGreedy's plan (:data:`BASELINE_CANDIDATES`; with ``include_scc_tour``).
    **search
        Passed to :func:`hcmr_tours`.

    Returns
    -------
    RoutingResult
        ``info``: ``n_candidates``, ``n_morse_bounded``, ``objective_m``,
        ``chosen_morse_bounded``, ``morse_max_excess`` (of HCMR's own tour),
        ``chosen_scc_tour``, ``chosen_baseline`` (whose plan won, or None)
        and the search statistics.
    """
    from doublecover.routing.morse import morse_report

    rng0 = copy.deepcopy(rng)  # the baselines' seed state, before the search draws from it
    model, cands, tours, reports, bounded, pool = _ranked_tours(
        problem, rng, restrict_to_bounded, search)
    scc = tuple(scc_tour(problem.graphs.sim))
    i, allocs = _allocations(problem, [tours[k] for k in pool[:max_allocations]],
                             pool[:max_allocations], scc if include_scc_tour else None,
                             merge_cells=merge_cells)
    scc_chosen = i < 0
    before = allocs[i].split.objective
    alloc = refine(problem, allocs[i])
    report = morse_report(problem, scc, model=model) if scc_chosen else reports[i]
    info: dict[str, Any] = {
        "n_tours": len(pool[:max_allocations]),
        "n_candidates": len(tours),
        "n_morse_bounded": len(bounded),
        "objective_m": float(alloc.split.objective),
        "chosen_morse_bounded": bool(report.bounded),
        "morse_max_excess": float(report.max_excess),
        "chosen_connection_m": float(alloc.chain.connection_lengths().sum()),
        "chosen_scc_tour": scc_chosen,
        "chosen_baseline": None,
        "vrp_gain_m": float(before - alloc.split.objective),
        **cands.stats,
    }
    baselines = _baseline_plans(problem, rng0) if include_scc_tour and include_baselines else {}
    name = _best_baseline(baselines, path_objective(problem, alloc.split.robots))
    alternatives = _alternatives(problem, info, i, name, allocs, alloc, baselines)
    if name is None:
        return RoutingResult(alloc.split.robots, alloc.split.connection_length, info=info,
                             alternatives=alternatives)
    res, value = baselines[name]
    info.update(chosen_baseline=name, chosen_scc_tour=False, objective_m=value,
                hcmr_objective_m=float(alloc.split.objective),
                baseline_objectives_m={k: v for k, (_, v) in baselines.items()})
    return RoutingResult(res.robots, res.connection_length, info=info,
                         alternatives=alternatives)
