"""HCMR stage 5: back propagation (paper Algorithm 2).

A sequence of segments becomes an Eulerian circuit of G_sim by a priority
Hierholzer walk (iterative, explicit stack).  At every vertex the walk ranks
the unused edges by a key built from small named rules:

- :func:`_tier`: where the edge stands in the sequence (GREEDYCOVERINTERNALEDGES
  and CYCLETONEXTSEGMENT, or finishing the current segment, by :class:`BpMode`);
- the bridge rule of Theorem 1 (iii) and attachment continuity;
- the cycle's own orientation, then distance, then edge index.

The walk is one numba kernel, :func:`_circuit`, over arrays of the table:
the incidence, the midpoint distance and attachment continuity of every pair
of edges at a vertex (:class:`_Incidence`, built once per
:class:`EdgeGeometry`) and the segments of every edge (:class:`_Segments`,
once per sequence).  Jittered distances take their factors from one batch of
draws, and the generator is then left exactly where one draw per ranked edge
would have left it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, NamedTuple

import numba
import numpy as np

from doublecover.graphs import CELL, TRANSIT
from doublecover.routing.hcmr.basis import CmsSegment, EdgeTable, Triple, _bits, _leftmost

__all__ = ["BpMode", "back_propagate"]

#: Attachment continuity of two G_sim edges, by ``id`` (:meth:`MorseModel.continuous`).
Continuity = Callable[[int, int], bool]


class BpMode(Enum):
    """Which edge back propagation prefers at a vertex it can leave in several ways."""

    #: Leave the current cycle at its first vertex shared with the next segment
    #: (CYCLETONEXTSEGMENT, the paper's rule).
    SWITCH = "switch"
    #: Complete the current segment first where it can.
    FINISH = "finish"


@numba.njit(cache=True)
def _tier(switch: bool, sf: np.ndarray, cur: int) -> tuple[int, int]:
    """Rank of an edge in segments ``sf`` (ascending) while in segment ``cur``; and the
    position in ``sf`` of the segment it leads to."""
    at_cur, at_next = -1, -1
    for j in range(sf.shape[0]):
        if sf[j] == cur:
            at_cur = j
        elif sf[j] == cur + 1:
            at_next = j
    if switch:
        if at_cur >= 0 and at_next >= 0:
            return 0, at_next
        if at_next >= 0:
            return 1, at_next
        if at_cur >= 0:
            return 2, at_cur
    else:
        if at_cur >= 0 and at_next >= 0:
            return 0, at_cur
        if at_cur >= 0:
            return 1, at_cur
        if at_next >= 0:
            return 2, at_next
    for j in range(sf.shape[0]):
        if sf[j] > cur + 1:  # the nearest segment ahead
            return 3 + sf[j] - cur, j
    # Left behind by an earlier segment: pick it up (Hierholzer would anyway).
    return 3, sf.shape[0] - 1


@numba.njit(cache=True)
def _circuit(v0: int, switch: bool, continuity_first: bool, inc_ptr: np.ndarray,
             inc_edge: np.ndarray, ends: np.ndarray, slot: np.ndarray, pair_ptr: np.ndarray,
             dist: np.ndarray, discontinuous: np.ndarray, not_cell: np.ndarray,
             not_transit: np.ndarray, seg_ptr: np.ndarray, seg: np.ndarray,
             from_bridge: np.ndarray, off_orientation: np.ndarray, backwards: np.ndarray,
             jitter: np.ndarray) -> tuple[np.ndarray, int]:
    """Hierholzer's walk from vertex v0; closed sub-walks splice into one circuit (Theorem 2).

    At vertex v, entered by edge e_in (-1 at the start) while in segment cur,
    each unused edge f is ranked by ``(tier, bridge rule, discontinuity,
    off orientation, distance, f)`` (discontinuity before the bridge rule
    with ``continuity_first``; no bridge rule, continuity or distance
    before the first edge) and the least is taken:

    - tier: :func:`_tier` of f's segments ``seg[seg_ptr[f]:seg_ptr[f + 1]]``;
    - bridge rule: 1 when cur is a bridge (``from_bridge[cur]``), f is not a
      cell and e_in is not a transit;
    - discontinuity and distance of the pair (e_in, f):
      ``discontinuous[pair]``, ``dist[pair]``, the pair of the edges at
      slots a and b of v being ``pair_ptr[v] + a * deg(v) + b``; with
      ``jitter``, the distance is multiplied by the next jitter factor,
      one per ranked edge;
    - off orientation: ``off_orientation[k, backwards[new], end]``, k the
      entry of f's segment ``new`` in ``seg``, ``end`` whether v is f's
      second end.

    Returns the circuit as codes ``2 * edge + (driven from its second end)``
    and how many jitter factors it used.
    """
    n_e = ends.shape[0]
    used = np.zeros(n_e, dtype=np.bool_)
    # The stack: vertex, edge in (-1: none), its slot at the vertex, segment.
    st_v, st_e = np.empty(n_e + 1, dtype=np.int64), np.empty(n_e + 1, dtype=np.int64)
    st_slot, st_cur = np.empty(n_e + 1, dtype=np.int64), np.empty(n_e + 1, dtype=np.int64)
    st_v[0], st_e[0], st_slot[0], st_cur[0] = v0, -1, -1, 0
    rev = np.empty(n_e, dtype=np.int64)  # the circuit, last edge first
    top, n_rev, drawn = 0, 0, 0
    while top >= 0:
        v, e_in, a, cur = st_v[top], st_e[top], st_slot[top], st_cur[top]
        lo, deg = inc_ptr[v], inc_ptr[v + 1] - inc_ptr[v]
        best, best_new, best_rank, best_dist = -1, 0, 0, 0.0
        for b in range(deg):
            f = inc_edge[lo + b]
            if used[f]:
                continue
            tier, j = _tier(switch, seg[seg_ptr[f]:seg_ptr[f + 1]], cur)
            bridge_rule, cont, d = 0, 0, 0.0
            if e_in >= 0:
                bridge_rule = int(from_bridge[cur] and not_cell[f] and not_transit[e_in])
                pair = pair_ptr[v] + a * deg + b
                cont, d = int(discontinuous[pair]), dist[pair]
                if jitter.shape[0] > 0:
                    d *= jitter[drawn]
                    drawn += 1
            orient = int(off_orientation[seg_ptr[f] + j, backwards[seg[seg_ptr[f] + j]],
                                         0 if ends[f, 0] == v else 1])
            first, second = (cont, bridge_rule) if continuity_first else (bridge_rule, cont)
            rank = ((tier * 2 + first) * 2 + second) * 2 + orient
            if (best < 0 or rank < best_rank
                    or (rank == best_rank and (d < best_dist or (d == best_dist and f < best)))):
                best, best_new, best_rank, best_dist = f, seg[seg_ptr[f] + j], rank, d
        if best < 0:
            top -= 1
            if e_in >= 0:
                rev[n_rev] = 2 * e_in + (ends[e_in, 1] != v)
                n_rev += 1
            continue
        used[best] = True
        side = 1 if ends[best, 0] == v else 0  # the end the walk arrives at
        top += 1
        st_v[top], st_e[top] = ends[best, side], best
        st_slot[top], st_cur[top] = slot[best, side], best_new
    return rev[:n_rev][::-1].copy(), drawn


def _cycle_successors(table: EdgeTable, mask: int, orientation: int) -> dict[int, int]:
    """For a simple cycle: vertex -> the edge leaving it in the given orientation."""
    edges = _bits(mask)
    adj: dict[int, list[int]] = {}
    for i in edges:
        u, v = table.ends(i)
        adj.setdefault(u, []).append(i)
        adj.setdefault(v, []).append(i)
    start = _leftmost(table, set(adj))
    order: list[tuple[int, int]] = []  # (vertex, edge leaving it)
    node, prev = start, None
    for _ in range(len(edges)):
        nxt = min(adj[node]) if prev is None else next((e for e in adj[node] if e != prev),
                                                         adj[node][0])
        order.append((node, nxt))
        node, prev = table.other(nxt, node), nxt
    if orientation < 0:
        # Reverse: the edge leaving vertex w backwards is the one that entered it.
        rev = {}
        for k, (w, _) in enumerate(order):
            rev[w] = order[k - 1][1]
        return rev
    return dict(order)


def _pairs(blocks: Sequence[Sequence[int]]) -> Iterator[tuple[int, int]]:
    """(edge in, edge out) of every pair entry of :class:`_Incidence`, in order: per
    vertex v, each edge of ``blocks[v]`` with each (itself too)."""
    for block in blocks:
        for e_in in block:
            for f in block:
                yield e_in, f


class _Incidence(NamedTuple):
    """The incidence of an :class:`EdgeGeometry` as arrays, for :func:`_circuit`.

    Vertices are numbered 0..V-1 in node order (``node``); the edges at
    vertex v are ``inc_edge[inc_ptr[v]:inc_ptr[v + 1]]``, in the order of
    :attr:`EdgeGeometry.inc`.  ``ends``, ``slot`` : (E, 2) int arrays, each
    edge's end vertices and its position in their incidence.  Per pair of
    edges at a vertex (:func:`_pairs`, from ``pair_ptr``): ``dist``, the
    distance of their midpoints [m] (:attr:`EdgeGeometry.dist`).
    ``oriented`` holds edge i as a triple driven from its first end (2i) and
    from its second (2i + 1); ``max_draws`` bounds the edges one walk ranks
    after its first (each vertex of degree k: k + (k - 1) + ... + 1).
    """

    node: dict[int, int]
    blocks: tuple[tuple[int, ...], ...]
    inc_ptr: np.ndarray
    inc_edge: np.ndarray
    ends: np.ndarray
    slot: np.ndarray
    pair_ptr: np.ndarray
    dist: np.ndarray
    not_cell: np.ndarray
    not_transit: np.ndarray
    oriented: tuple[Triple, ...]
    max_draws: int

    @classmethod
    def of(cls, table: EdgeTable, geo: EdgeGeometry) -> _Incidence:
        nodes = sorted(set(table.pos) | set(geo.inc))
        node = {n: k for k, n in enumerate(nodes)}
        blocks = tuple(tuple(geo.inc.get(n, ())) for n in nodes)
        degree = np.array([len(b) for b in blocks], dtype=np.int64)
        inc_ptr = np.concatenate([[0], np.cumsum(degree)]).astype(np.int64)
        pair_ptr = np.concatenate([[0], np.cumsum(degree ** 2)[:-1]]).astype(np.int64)
        position = {(f, n): b for n, block in zip(nodes, blocks, strict=True)
                    for b, f in enumerate(block)}
        ends = np.array([[node[u], node[v]] for u, v, _ in table.triples],
                        dtype=np.int64).reshape(-1, 2)
        slot = np.array([[position[i, u], position[i, v]]
                         for i, (u, v, _) in enumerate(table.triples)],
                        dtype=np.int64).reshape(-1, 2)
        dist = np.array([0.0 if e_in == f else geo.distance(e_in, f)
                         for e_in, f in _pairs(blocks)], dtype=float)
        return cls(node, blocks, inc_ptr, np.array([f for b in blocks for f in b], dtype=np.int64),
                   ends, slot, pair_ptr, dist,
                   np.array([k != CELL for k in table.kinds], dtype=np.bool_),
                   np.array([k != TRANSIT for k in table.kinds], dtype=np.bool_),
                   tuple(t for u, v, k in table.triples for t in ((u, v, k), (v, u, k))),
                   int(np.sum(degree * (degree + 1) // 2)))


class _Segments(NamedTuple):
    """The segments of every edge in one sequence, as arrays, for :func:`_circuit`.

    Edge i stands in segments ``seg[seg_ptr[i]:seg_ptr[i + 1]]`` (ascending;
    an edge of no segment stands in segment ``len(sequence)``, beyond the
    last).  ``from_bridge`` : (len(sequence) + 1,) bool, whether the walk is
    in a bridge.  ``off_orientation`` : (len(seg), 2, 2) bool, per entry of
    ``seg``, orientation (forwards, backwards) and end of the edge: the
    entry's segment is a cycle that leaves that end by another edge.
    """

    seg_ptr: np.ndarray
    seg: np.ndarray
    from_bridge: np.ndarray
    off_orientation: np.ndarray

    @classmethod
    def of(cls, table: EdgeTable, geo: EdgeGeometry, sequence: Sequence[CmsSegment]
           ) -> _Segments:
        n_e, n_seq = len(table), len(sequence)
        parts = [geo.segment_edges(table, s.kind, s.mask) for s in sequence]
        edges = np.concatenate([e for e, _ in parts] + [np.empty(0, dtype=np.int64)])
        loose = np.flatnonzero(np.bincount(edges, minlength=n_e) == 0)
        edges = np.concatenate([edges, loose])
        labels = np.repeat(np.arange(n_seq + 1, dtype=np.int64),
                           [len(e) for e, _ in parts] + [len(loose)])
        off = np.concatenate([b for _, b in parts] + [np.zeros((len(loose), 2, 2), dtype=bool)])
        order = np.argsort(edges, kind="stable")  # each edge's segments stay ascending
        seg_ptr = np.concatenate([[0], np.cumsum(np.bincount(edges, minlength=n_e))])
        return cls(seg_ptr.astype(np.int64), labels[order], np.array(
            [s.kind == "bridge" for s in sequence] + [False], dtype=np.bool_), off[order])


@dataclass
class _Memo:
    """What the walks of one :class:`EdgeGeometry` share beyond its fields."""

    incidence: _Incidence | None = None
    #: (continuity, its discontinuity per pair entry) of the last walk.
    continuity: tuple[Continuity | None, np.ndarray] | None = None
    #: (kind, mask) -> :meth:`EdgeGeometry.segment_edges`.
    segments: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: ((kind, mask) of each segment, its :class:`_Segments`) of the last walk.
    sequence: tuple[tuple[tuple[str, int], ...], _Segments] | None = None


@dataclass(frozen=True)
class EdgeGeometry:
    """Incidence and edge midpoints of a table, shared by every back propagation of it."""

    inc: dict[int, list[int]]
    mid: tuple[np.ndarray, ...]
    #: (edge in, edge out) -> distance of their midpoints, for every pair at a vertex.
    dist: dict[tuple[int, int], float] = field(default_factory=dict, compare=False, repr=False)
    #: (cycle mask, orientation) -> :func:`_cycle_successors` (read only), as asked.
    successors: dict[tuple[int, int], dict[int, int]] = field(default_factory=dict,
                                                              compare=False, repr=False)
    _memo: _Memo = field(default_factory=_Memo, init=False, compare=False, repr=False)

    def cycle_successors(self, table: EdgeTable, mask: int, orientation: int) -> dict[int, int]:
        """:func:`_cycle_successors` of ``table`` (the table this geometry is of), memoised."""
        key = (mask, orientation)
        hit = self.successors.get(key)
        if hit is None:
            hit = self.successors[key] = _cycle_successors(table, mask, orientation)
        return hit

    def distance(self, e_in: int, f: int) -> float:
        """Distance of the midpoints of edges ``e_in`` and ``f`` [m], memoised."""
        hit = self.dist.get((e_in, f))
        if hit is None:
            hit = self.dist[e_in, f] = float(np.linalg.norm(self.mid[f] - self.mid[e_in]))
        return hit

    def segment_edges(self, table: EdgeTable, kind: str, mask: int
                      ) -> tuple[np.ndarray, np.ndarray]:
        """A segment's edges (ascending) and, per edge, orientation (forwards, backwards)
        and end, whether a cycle segment leaves that end by another edge; memoised."""
        hit = self._memo.segments.get((kind, mask))
        if hit is None:
            edges = _bits(mask)
            off = np.zeros((len(edges), 2, 2), dtype=np.bool_)
            if kind == "cycle":
                for o, orientation in enumerate((1, -1)):
                    succ = self.cycle_successors(table, mask, orientation)
                    for r, f in enumerate(edges):
                        for end, v in enumerate(table.ends(f)):
                            off[r, o, end] = succ.get(v, f) != f
            hit = self._memo.segments[kind, mask] = (np.array(edges, dtype=np.int64), off)
        return hit

    def incidence(self, table: EdgeTable) -> _Incidence:
        """:class:`_Incidence` of ``table``, built once."""
        if self._memo.incidence is None:
            self._memo.incidence = _Incidence.of(table, self)
        return self._memo.incidence

    def discontinuity(self, table: EdgeTable, continuity: Continuity | None) -> np.ndarray:
        """Per pair entry of :meth:`incidence`: the attachment of edge in to edge out is
        not continuous (two non-transit edges); kept for the last ``continuity``."""
        memo = self._memo
        if memo.continuity is None or memo.continuity[0] != continuity:
            kinds, ids = table.kinds, table.ids
            out = np.array([continuity is not None and e_in != f and kinds[f] != TRANSIT
                            and kinds[e_in] != TRANSIT and not continuity(ids[e_in], ids[f])
                            for e_in, f in _pairs(self.incidence(table).blocks)], dtype=np.bool_)
            memo.continuity = (continuity, out)
        return memo.continuity[1]

    def segments(self, table: EdgeTable, sequence: Sequence[CmsSegment]) -> _Segments:
        """:class:`_Segments` of ``sequence``; kept for the last sequence."""
        key = tuple((s.kind, s.mask) for s in sequence)
        memo = self._memo
        if memo.sequence is None or memo.sequence[0] != key:
            memo.sequence = (key, _Segments.of(table, self, sequence))
        return memo.sequence[1]

    @classmethod
    def of(cls, table: EdgeTable) -> EdgeGeometry:
        inc: dict[int, list[int]] = {}
        for i in range(len(table)):
            u, v = table.ends(i)
            inc.setdefault(u, []).append(i)
            if v != u:
                inc.setdefault(v, []).append(i)
        mid = tuple(0.5 * (table.pos[table.ends(i)[0]] + table.pos[table.ends(i)[1]])
                    for i in range(len(table)))
        return cls(inc, mid)


class _Walk:
    """One back propagation: the arrays of its rules; :meth:`circuit` walks."""

    def __init__(self, table: EdgeTable, sequence: Sequence[CmsSegment], mode: BpMode,
                 continuity: Continuity | None, continuity_first: bool,
                 orientation: Sequence[int] | None, rng: np.random.Generator | None,
                 geometry: EdgeGeometry) -> None:
        self.mode, self.continuity_first, self.rng = mode, continuity_first, rng
        self.inc = geometry.incidence(table)
        self.discontinuous = geometry.discontinuity(table, continuity)
        self.segments = geometry.segments(table, sequence)
        # Per segment: its cycle is driven backwards (the segment past the end is not).
        self.backwards = np.zeros(len(sequence) + 1, dtype=np.int64)
        if orientation is not None:
            for p, s in enumerate(sequence):
                if s.kind == "cycle" and int(orientation[p]) < 0:
                    self.backwards[p] = 1

    def circuit(self, v0: int) -> list[Triple]:
        """Hierholzer's walk from v0 (:func:`_circuit`), as triples in driving order."""
        inc, segs, rng = self.inc, self.segments, self.rng
        if v0 not in inc.node:
            return []
        jitter = np.empty(0)
        if rng is not None:
            state = rng.bit_generator.state
            jitter = rng.uniform(0.5, 1.5, size=inc.max_draws)
        codes, drawn = _circuit(inc.node[v0], self.mode is BpMode.SWITCH, self.continuity_first,
                                inc.inc_ptr, inc.inc_edge, inc.ends, inc.slot, inc.pair_ptr,
                                inc.dist, self.discontinuous, inc.not_cell, inc.not_transit,
                                segs.seg_ptr, segs.seg, segs.from_bridge, segs.off_orientation,
                                self.backwards, jitter)
        if rng is not None:
            # Leave the generator where one uniform(0.5, 1.5) per ranked edge leaves it
            # (a batch of n draws is the same n draws).
            rng.bit_generator.state = state
            rng.uniform(0.5, 1.5, size=drawn)
        return [inc.oriented[c] for c in codes.tolist()]


def back_propagate(problem: Any, table: EdgeTable, sequence: Sequence[CmsSegment], *,
                   mode: BpMode | str = BpMode.SWITCH, continuity: Continuity | None = None,
                   continuity_first: bool = False, orientation: Sequence[int] | None = None,
                   rng: np.random.Generator | None = None,
                   geometry: EdgeGeometry | None = None) -> list[Triple]:
    """Algorithm 2: expand a segment sequence into an Eulerian circuit of G_sim.

    Parameters
    ----------
    problem : PlanningProblem
        Unused; kept so that every stage takes the problem first.
    table : EdgeTable
    sequence : sequence of CmsSegment
        Every segment of every component, in visiting order.
    mode : BpMode or {"switch", "finish"}
        See :class:`BpMode`.
    continuity : callable (edge id, edge id) -> bool, optional
        Attachment continuity (:meth:`MorseModel.continuous`); continuous
        attachments are preferred among equals.  It must be deterministic:
        a geometry keeps its answers for every pair of edges at a vertex.
    continuity_first : bool
        Rank attachment continuity above the bridge rule of Theorem 1 (iii)
        (the two conflict where a bridge cell meets a cycle's cell only at a
        saddle point but borders its crack edge).
    orientation : sequence of {+1, -1}, optional
        Per segment of ``sequence``, the direction its cycle is driven in
        where the walk has a choice (cycle commutativity: a cycle may be
        expanded either way round); default +1 (the cycle's own order).
    rng : numpy.random.Generator, optional
        When given, equal-tier edges are ordered by a jittered distance
        (more diverse expansions of one sequence): one ``uniform(0.5, 1.5)``
        per edge ranked after the first, in the walk's order.
    geometry : EdgeGeometry, optional
        Incidence of ``table``, to share between calls.

    Returns
    -------
    list of (u, v, key)
        An Eulerian circuit (Hierholzer splicing guarantees it).
    """
    geo = EdgeGeometry.of(table) if geometry is None else geometry
    walk = _Walk(table, sequence, BpMode(mode), continuity, continuity_first, orientation, rng,
                 geo)
    start = sequence[0].nodes if sequence else frozenset(table.pos)
    return walk.circuit(_leftmost(table, start))
