"""Morse boundedness of Eulerian tours of G_sim, as a checkable property (paper III-B).

The paper maps every edge e of G_sim to a manifold cell M(e), glues the
cells a tour visits with an attaching map, and calls the tour *Morse
bounded* when, for every sub-path p' of the tour (the interval topology on
the closed tour), the topological complexity of the stitched manifold stays
within the Morse bound::

    TC(M) = N_g(M) + N_bd(M) / 2          (holes, boundary components)
    MB(p') = max_{e in p'} TC(M(e))
    Morse bounded  <=>  TC(M^{p'}) <= MB(p')  for every p'.

Operational definitions used here
---------------------------------
Manifold cell of an edge (its region R(e) in the plane):

- ``cell`` edge: the cell polygon of the boustrophedon decomposition;
- ``crack`` edge: its service segment dilated by ``r`` (the part of A_c
  sensed while servicing it, paper III-A);
- ``transit`` edge: none.  A transit is a matching edge of G_sim, a
  stitching point the construction of G_sim forces on *every* tour (paper
  III-C: "except at odd node pairings"); the tour is cut there and the
  check applies to the pieces between transits.

``TC(M(e)) = holes(R(e)) + (1 + holes(R(e))) / 2``: 0.5 for the monotone
cells and the dilated segments that occur in practice.

Attachment continuity.  Two consecutive tour edges e -> f (no transit
between them) attach *continuously* when their regions can be glued along
a boundary arc: they share a piece of boundary of positive length, or, for
two crack edges, their regions overlap (the stitching Sigma identifies
points within ``a`` of a common stitching point, and two dilated segments
meeting at a crack node overlap in a disc around it).  Two cells meeting
only at a saddle point (paper Fig. 2d), a cell and a crack whose dilation
it does not border, or any two regions that only touch at points, attach
*discontinuously*: gluing them creates a second boundary component.

Stitched manifold of a sub-path.  The cells of a sub-path glued only at
consecutive attachments form a chain; a continuous attachment of two
manifolds merges two boundary components into one (a disc glued to a disc
along an arc is a disc), a discontinuous one keeps both.  Hence for a
sub-path with cells e_1..e_k and c continuous attachments::

    N_g(M^{p'}) = sum_i holes(e_i),  N_bd(M^{p'}) = sum_i N_bd(e_i) - c.

For disc-like cells this gives TC = (1 + d) / 2 with d the number of
discontinuous attachments, MB = 1/2: a sub-path is within its bound iff it
contains no discontinuous attachment, which is Lemma 1 read as a
definition.  :func:`morse_report` evaluates the general formula on every
interval of the (cyclic) tour and reports the worst excess
``TC - MB`` next to the tour's realised connection length, so that the
theory (zero excess) and the geometry (no connection needed) can be
compared on any tour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from doublecover.graphs import CELL, CRACK, TRANSIT
from doublecover.routing import PlanningProblem

__all__ = ["ManifoldCell", "MorseModel", "MorseReport", "is_morse_bounded", "morse_report"]

#: Tolerance [m] for "on the common boundary"; cells are snapped to 1e-6 m.
_TOUCH_TOL = 1e-5


@dataclass(frozen=True)
class ManifoldCell:
    """The manifold cell M(e) of one non-transit edge of G_sim.

    Attributes
    ----------
    edge : int
        Edge ``id`` in G_sim.
    kind : str
        ``"cell"`` or ``"crack"``.
    region : shapely.Polygon
        R(e) [m].
    n_holes : int
        Holes N_g of R(e).
    n_boundaries : int
        Boundary components N_bd of R(e).
    """

    edge: int
    kind: str
    region: Polygon
    n_holes: int
    n_boundaries: int

    @property
    def tc(self) -> float:
        """Topological complexity ``N_g + N_bd / 2`` of M(e)."""
        return self.n_holes + 0.5 * self.n_boundaries


@dataclass(frozen=True)
class MorseReport:
    """Morse boundedness of one tour, next to its realised discontinuity.

    Attributes
    ----------
    bounded : bool
        True when every sub-path satisfies ``TC <= MB``.
    max_excess : float
        ``max over sub-paths of TC(M^{p'}) - MB(p')`` (<= 0 iff bounded).
    discontinuities : tuple of (int, int)
        Edge ids (e, f) of each discontinuous attachment, in tour order.
    n_attachments : int
        Attachments checked (consecutive non-transit edge pairs).
    connection_length : float
        Realised connection length of the tour [m] (NaN when not given).
    """

    bounded: bool
    max_excess: float
    discontinuities: tuple[tuple[int, int], ...]
    n_attachments: int
    connection_length: float = float("nan")


@dataclass
class MorseModel:
    """Manifold cells of a problem's G_sim and a cached continuity test.

    Parameters
    ----------
    problem : PlanningProblem

    Examples
    --------
    A single cell (no crack): every tour is Morse bounded.

    >>> import numpy as np
    >>> from shapely.geometry import box
    >>> from doublecover.cracks.graph import CrackGraph
    >>> from doublecover.decomposition import decompose
    >>> from doublecover.graphs import build_global_graphs
    >>> from doublecover.scenario import CrackNetwork, Scenario
    >>> ws = box(0, 0, 2, 1)
    >>> cg = CrackGraph(np.zeros((0, 2)), (), frozenset(), ())
    >>> d = decompose(ws, [], r=0.25)
    >>> g = build_global_graphs(d, cg, workspace=ws, r=0.25)
    >>> sc = Scenario(workspace=ws, cracks=CrackNetwork((np.array([[0.5, 0.5], [1.0, 0.5]]),)))
    >>> m = MorseModel(PlanningProblem(sc, cg, d, g))
    >>> [round(c.tc, 2) for c in m.cells.values()]
    [0.5]
    """

    problem: PlanningProblem
    cells: dict[int, ManifoldCell] = field(init=False)
    _cache: dict[tuple[int, int], bool] = field(init=False, default_factory=dict)
    _kind: dict[int, str] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        sim = self.problem.graphs.sim
        dec = self.problem.decomposition
        cg = self.problem.crack_graph
        r = self.problem.scenario.robot.r
        self.cells = {}
        for _, _, data in sim.edges(data=True):
            eid = int(data["id"])
            self._kind[eid] = data["kind"]
            if data["kind"] == CELL:
                region = dec.cells[data["cell"]].polygon
            elif data["kind"] == CRACK:
                e = cg.edges[data["crack"]]
                xy = cg.nodes[[e.u, e.v]]
                line = LineString(xy) if not np.allclose(xy[0], xy[1]) else shapely.Point(xy[0])
                region = line.buffer(r, quad_segs=16)
            else:
                continue
            holes = len(region.interiors)
            self.cells[eid] = ManifoldCell(eid, data["kind"], region, holes, 1 + holes)
        for c in self.cells.values():
            shapely.prepare(c.region)

    def kind(self, edge_id: int) -> str:
        """Edge kind of G_sim edge ``edge_id``."""
        return self._kind[edge_id]

    def continuous(self, e: int, f: int) -> bool:
        """Whether edges ``e`` and ``f`` (ids, both non-transit) attach continuously."""
        key = (e, f) if e <= f else (f, e)
        hit = self._cache.get(key)
        if hit is None:
            hit = self._continuous(*key)
            self._cache[key] = hit
        return hit

    def _continuous(self, e: int, f: int) -> bool:
        if e == f:
            return True
        ce, cf = self.cells[e], self.cells[f]
        if ce.kind == CRACK and cf.kind == CRACK:
            # Dilated crack edges: overlapping regions are stitched (Sigma).
            return bool(ce.region.intersection(cf.region).area > 0.0)
        if not ce.region.buffer(_TOUCH_TOL).intersects(cf.region):
            return False
        # A common boundary arc of positive length (not just points).
        shared = ce.region.boundary.intersection(cf.region.buffer(_TOUCH_TOL))
        return bool(shared.length > 20 * _TOUCH_TOL)


def _work_runs(tour: Sequence[tuple[int, int, int]], problem: PlanningProblem,
               ) -> tuple[list[list[int]], bool]:
    """Edge ids of the tour cut at transits into runs; flag: no transit at all (cyclic)."""
    sim = problem.graphs.sim
    ids = [int(sim[u][v][k]["id"]) for u, v, k in tour]
    kinds = [sim[u][v][k]["kind"] for u, v, k in tour]
    if TRANSIT not in kinds:
        return [ids], True
    # Rotate so that the tour starts right after a transit: runs are then contiguous.
    first = kinds.index(TRANSIT)
    ids = ids[first + 1:] + ids[: first + 1]
    kinds = kinds[first + 1:] + kinds[: first + 1]
    runs: list[list[int]] = [[]]
    for i, kd in zip(ids, kinds, strict=True):
        if kd == TRANSIT:
            runs.append([])
        else:
            runs[-1].append(i)
    return [r for r in runs if r], False


def morse_report(problem: PlanningProblem, tour: Sequence[tuple[int, int, int]], *,
                 model: MorseModel | None = None,
                 connection_length: float = float("nan")) -> MorseReport:
    """Check Morse boundedness of an Eulerian tour of G_sim (paper Lemma 1).

    Parameters
    ----------
    problem : PlanningProblem
    tour : sequence of (u, v, key)
        A closed walk of G_sim.
    model : MorseModel, optional
        Reuse manifold cells and cached continuity tests across tours.
    connection_length : float
        The tour's realised connection length [m], copied into the report.

    Returns
    -------
    MorseReport

    Notes
    -----
    Every interval of the tour between transits (cyclic intervals when the
    tour has no transit) is checked with the formula of the module
    docstring, using prefix sums: ``O(n^2)`` numpy work for n edges, in
    blocks of start points (``O(n)`` memory).
    """
    model = MorseModel(problem) if model is None else model
    runs, cyclic = _work_runs(tour, problem)
    disc: list[tuple[int, int]] = []
    n_att = 0
    worst = -np.inf
    for run in runs:
        seq = run + run if cyclic else run
        n = len(run)
        tcs = np.array([model.cells[i].tc for i in seq])
        holes = np.array([model.cells[i].n_holes for i in seq], dtype=float)
        nbd = np.array([model.cells[i].n_boundaries for i in seq], dtype=float)
        pairs = len(seq) - 1
        cont = np.array([model.continuous(seq[i], seq[i + 1]) for i in range(pairs)], dtype=float)
        n_pairs_own = n if cyclic else n - 1
        n_att += n_pairs_own
        disc.extend((seq[i], seq[i + 1]) for i in range(n_pairs_own) if not cont[i])
        worst = max(worst, _worst_excess(tcs, holes, nbd, cont, n))
    worst = 0.0 if not np.isfinite(worst) else worst
    return MorseReport(worst <= 1e-12, worst, tuple(disc), n_att, float(connection_length))


def _worst_excess(tcs: np.ndarray, holes: np.ndarray, nbd: np.ndarray, cont: np.ndarray, n: int,
                  *, block: int = 256) -> float:
    """``max TC - MB`` over the intervals [i, i + L - 1] (i < n, L <= n) of a run.

    Interval [i, j]: TC = sum holes + (sum nbd - continuous pairs inside) / 2,
    from prefix sums.  Rows (start points) go in blocks, so memory is
    O(block x n), not O(n^2), on long runs.
    """
    ph = np.concatenate([[0.0], np.cumsum(holes)])
    pb = np.concatenate([[0.0], np.cumsum(nbd)])
    pc = np.concatenate([[0.0], np.cumsum(cont)])
    n_seq = len(tcs)
    length = np.arange(1, n + 1)[None, :]
    worst = -np.inf
    for lo in range(0, n, block):
        i = np.arange(lo, min(n, lo + block))[:, None]
        j = i + length - 1
        valid = j < n_seq
        j = np.minimum(j, n_seq - 1)
        tc = (ph[j + 1] - ph[i]) + 0.5 * ((pb[j + 1] - pb[i]) - (pc[j] - pc[i]))
        mb = _running_max(tcs, n, i[:, 0])
        worst = max(worst, float(np.where(valid, tc - mb, -np.inf).max()))
    return worst


def _running_max(tcs: np.ndarray, n: int, rows: np.ndarray) -> np.ndarray:
    """(len(rows), n): max of ``tcs[i .. i + L - 1]`` for start i in rows and length L."""
    out = np.empty((len(rows), n))
    for r, i in enumerate(rows):
        seg = tcs[i: i + n]
        m = np.maximum.accumulate(seg)
        out[r, : len(m)] = m
        out[r, len(m):] = m[-1]
    return out


def is_morse_bounded(problem: PlanningProblem, tour: Sequence[tuple[int, int, int]], *,
                     model: MorseModel | None = None) -> bool:
    """Shortcut for ``morse_report(problem, tour, model=model).bounded``."""
    return morse_report(problem, tour, model=model).bounded
