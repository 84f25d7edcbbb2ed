"""HCMR stage 5: back propagation (paper Algorithm 2).

A sequence of segments becomes an Eulerian circuit of G_sim by a priority
Hierholzer walk (iterative, explicit stack).  At every vertex the walk ranks
the unused edges by a key built from small named rules:

- :func:`_tier`: where the edge stands in the sequence (GREEDYCOVERINTERNALEDGES
  and CYCLETONEXTSEGMENT, or finishing the current segment, by :class:`BpMode`);
- the bridge rule of Theorem 1 (iii) and attachment continuity (:meth:`_Walk.rules`);
- the cycle's own orientation, then distance, then edge index.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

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


def _ahead(sf: list[int], cur: int) -> tuple[int, int]:
    ahead = [p for p in sf if p > cur + 1]
    if ahead:
        return 3 + (min(ahead) - cur), min(ahead)
    # Left behind by an earlier segment: pick it up (Hierholzer would anyway).
    return 3, max(sf)


def _tier(mode: BpMode, sf: list[int], cur: int) -> tuple[int, int]:
    """Rank of an edge in segments ``sf`` while in segment ``cur``; and the segment it leads to."""
    in_cur, in_next = cur in sf, (cur + 1) in sf
    if mode is BpMode.SWITCH:
        if in_cur and in_next:
            return 0, cur + 1
        if in_next:
            return 1, cur + 1
        if in_cur:
            return 2, cur
    else:
        if in_cur and in_next:
            return 0, cur
        if in_cur:
            return 1, cur
        if in_next:
            return 2, cur + 1
    return _ahead(sf, cur)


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


@dataclass(frozen=True)
class EdgeGeometry:
    """Incidence and edge midpoints of a table, shared by every back propagation of it."""

    inc: dict[int, list[int]]
    mid: tuple[np.ndarray, ...]
    #: (edge in, edge out) -> distance of their midpoints, filled as the walks ask.
    dist: dict[tuple[int, int], float] = field(default_factory=dict, compare=False, repr=False)
    #: (cycle mask, orientation) -> :func:`_cycle_successors` (read only), filled likewise.
    successors: dict[tuple[int, int], dict[int, int]] = field(default_factory=dict,
                                                              compare=False, repr=False)

    def cycle_successors(self, table: EdgeTable, mask: int, orientation: int) -> dict[int, int]:
        """:func:`_cycle_successors` of ``table`` (the table this geometry is of), memoised."""
        key = (mask, orientation)
        hit = self.successors.get(key)
        if hit is None:
            hit = self.successors[key] = _cycle_successors(table, mask, orientation)
        return hit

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
    """The rules of one back propagation; :meth:`choose` picks the next edge."""

    def __init__(self, table: EdgeTable, sequence: Sequence[CmsSegment], mode: BpMode,
                 continuity: Continuity | None, continuity_first: bool,
                 orientation: Sequence[int] | None, rng: np.random.Generator | None,
                 geometry: EdgeGeometry) -> None:
        self.table, self.mode, self.rng = table, mode, rng
        self.continuity, self.continuity_first = continuity, continuity_first
        self.geo = geometry
        self.n_seq = len(sequence)
        n_e = len(table)
        self.seg_of: list[list[int]] = [[] for _ in range(n_e)]
        for p, s in enumerate(sequence):
            for i in _bits(s.mask):
                self.seg_of[i].append(p)
        for i in range(n_e):
            if not self.seg_of[i]:
                self.seg_of[i].append(len(sequence))
        self.is_bridge_seg = [s.kind == "bridge" for s in sequence]
        # Preferred edge of each cycle at each of its vertices, for its orientation.
        self.prefer: list[dict[int, int]] = [
            geometry.cycle_successors(table, s.mask,
                                      1 if orientation is None else int(orientation[p]))
            if s.kind == "cycle" else {} for p, s in enumerate(sequence)]
        self.used = [False] * n_e

    def rules(self, f: int, e_in: int, cur: int) -> tuple[int, int, float]:
        """Bridge rule, continuity (0 = met) and distance of leaving e_in by f."""
        t = self.table
        from_bridge = cur < self.n_seq and self.is_bridge_seg[cur]
        bridge_rule = int(from_bridge and t.kinds[f] != CELL and t.kinds[e_in] != TRANSIT)
        cont = int(self.continuity is not None and t.kinds[f] != TRANSIT
                   and t.kinds[e_in] != TRANSIT
                   and not self.continuity(t.ids[e_in], t.ids[f]))
        geo = self.geo
        dist = geo.dist.get((e_in, f))
        if dist is None:
            dist = geo.dist[e_in, f] = float(np.linalg.norm(geo.mid[f] - geo.mid[e_in]))
        if self.rng is not None:
            dist *= float(self.rng.uniform(0.5, 1.5))
        return bridge_rule, cont, dist

    def key(self, v: int, f: int, e_in: int | None, cur: int) -> tuple[tuple[Any, ...], int]:
        tier, new = _tier(self.mode, self.seg_of[f], cur)
        bridge_rule, cont, dist = (0, 0, 0.0) if e_in is None else self.rules(f, e_in, cur)
        orient = 0 if new >= len(self.prefer) or self.prefer[new].get(v, f) == f else 1
        if self.continuity_first:
            return (tier, cont, bridge_rule, orient, dist, f), new
        return (tier, bridge_rule, cont, orient, dist, f), new

    def choose(self, v: int, e_in: int | None, cur: int) -> tuple[int, int] | None:
        """The best unused edge at v (and the segment it leads to), or None."""
        best = None
        best_key: tuple[Any, ...] | None = None
        for f in self.geo.inc.get(v, ()):
            if self.used[f]:
                continue
            key, new = self.key(v, f, e_in, cur)
            if best_key is None or key < best_key:
                best_key, best = key, (f, new)
        return best

    def circuit(self, v0: int) -> list[Triple]:
        """Hierholzer's walk from v0; closed sub-walks splice into one circuit (Theorem 2)."""
        stack: list[tuple[int, int | None, int]] = [(v0, None, 0)]
        rev: list[tuple[int, int]] = []  # (edge, node it ends at), last edge first
        while stack:
            v, e_in, cur = stack[-1]
            pick = self.choose(v, e_in, cur)
            if pick is None:
                stack.pop()
                if e_in is not None:
                    rev.append((e_in, v))
                continue
            f, new = pick
            self.used[f] = True
            stack.append((self.table.other(f, v), f, new))
        out = []
        for i, end in reversed(rev):
            u, w, k = self.table.triples[i]
            out.append((u, w, k) if w == end else (w, u, k))
        return out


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
        attachments are preferred among equals.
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
        (more diverse expansions of one sequence).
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
