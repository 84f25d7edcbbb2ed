"""HCMR: hierarchical cyclic merging regulation (paper III-C, Algorithms 1-2).

HCMR does not take one Eulerian tour of G_sim, as SCC does: it builds a set
of *regulated* tours whose edge order follows the cycle structure of the
Reeb/crack graph (sweep the cells around a hole, cross through the crack
edges that separate them, leave through a cell), keeps those that are Morse
bounded (:mod:`doublecover.routing.morse`), realises and splits each of them
among the team and returns the best (tour, split).

Stages (each a pure function of this module)
--------------------------------------------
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
   ``max_allocations`` go through the balanced N-way split; the least
   ``sum L + alpha * max t_f`` wins.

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
sample; the exhaustive tests measure the effect.  With the caps fixed,
planning time grows polynomially (about quadratically in the number of
segments: each expansion checks its neighbours against M in O(edges)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import Polygon

from doublecover.graphs import CELL, CRACK, TRANSIT
from doublecover.routing import PlanningProblem, RoutingResult, allocate
from doublecover.routing.realise import _cell_variants, _crack_variants, has_work

__all__ = [
    "CmsSegment",
    "Component",
    "Cycle",
    "EdgeTable",
    "HcmrCandidates",
    "Hierarchy",
    "TourCoster",
    "back_propagate",
    "containment_hierarchy",
    "cyclic_merging_search",
    "disjoint_cycle_basis",
    "hcmr_tours",
    "hierarchical_components",
    "plan_hcmr",
]

Triple = tuple[int, int, int]


# ---------------------------------------------------------------------------
# edge table


@dataclass(frozen=True)
class EdgeTable:
    """G_sim edges indexed 0..E-1 in ``id`` order (bit i of a cycle = edge i).

    Attributes
    ----------
    triples : tuple of (u, v, key)
    ids : tuple of int
        G_sim ``id`` of each edge.
    kinds : tuple of str
    pos : dict of int to (2,) float array
        Node positions [m].
    index : dict of (u, v, key) to int
        Both orientations of every edge.
    """

    triples: tuple[Triple, ...]
    ids: tuple[int, ...]
    kinds: tuple[str, ...]
    pos: dict[int, np.ndarray]
    index: dict[Triple, int]
    #: Memo of :func:`_nodes_of`: CMS asks for the same merged sets over and over.
    node_memo: dict[int, frozenset[int]] = field(default_factory=dict, compare=False,
                                                 repr=False)
    #: Memo of :func:`merge_is_valid` by (cycle, merged set).
    merge_memo: dict[tuple[int, int], bool] = field(default_factory=dict, compare=False,
                                                    repr=False)

    @classmethod
    def of(cls, sim: nx.MultiGraph) -> EdgeTable:
        rows = sorted(sim.edges(keys=True, data=True), key=lambda t: t[3]["id"])
        triples = tuple((int(u), int(v), int(k)) for u, v, k, _ in rows)
        index: dict[Triple, int] = {}
        for i, (u, v, k) in enumerate(triples):
            index[(u, v, k)] = i
            index[(v, u, k)] = i
        pos = {int(n): np.asarray(sim.nodes[n]["pos"], dtype=float) for n in sim.nodes}
        return cls(triples, tuple(int(d["id"]) for *_, d in rows),
                   tuple(d["kind"] for *_, d in rows), pos, index)

    def __len__(self) -> int:
        return len(self.triples)

    def ends(self, i: int) -> tuple[int, int]:
        u, v, _ = self.triples[i]
        return u, v

    def other(self, i: int, node: int) -> int:
        u, v, _ = self.triples[i]
        return v if node == u else u


def _bits(mask: int) -> list[int]:
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


def _nodes_of(table: EdgeTable, mask: int) -> frozenset[int]:
    """Vertices of an edge set (memoised per table)."""
    hit = table.node_memo.get(mask)
    if hit is not None:
        return hit
    out: set[int] = set()
    for i in _bits(mask):
        out.update(table.ends(i))
    frozen = frozenset(out)
    table.node_memo[mask] = frozen
    return frozen


# ---------------------------------------------------------------------------
# 1. disjoint cycle basis


@dataclass(frozen=True)
class Cycle:
    """A simple cycle of the work graph.

    Attributes
    ----------
    mask : int
        Bit set of edge indices (see :class:`EdgeTable`).
    edges : frozenset of int
        Edge indices.
    nodes : frozenset of int
    cells : frozenset of int
        Indices of its cell edges (its Reeb cells).
    """

    mask: int
    edges: frozenset[int]
    nodes: frozenset[int]
    cells: frozenset[int]


def _make_cycle(table: EdgeTable, mask: int) -> Cycle:
    edges = frozenset(_bits(mask))
    return Cycle(mask, edges, frozenset(_nodes_of(table, mask)),
                 frozenset(i for i in edges if table.kinds[i] == CELL))


def _simple_cycles_of_even(table: EdgeTable, mask: int) -> list[int]:
    """Split an even edge set (all degrees even) into edge-disjoint simple cycles."""
    adj: dict[int, list[int]] = {}
    for i in _bits(mask):
        u, v = table.ends(i)
        adj.setdefault(u, []).append(i)
        adj.setdefault(v, []).append(i)
    left = set(_bits(mask))
    out = []
    while left:
        start_edge = min(left)
        u, _ = table.ends(start_edge)
        path_nodes = [u]
        path_edges: list[int] = []
        where = {u: 0}
        node, edge = u, None
        while True:
            nxt = next(i for i in adj[node] if i in left and i != edge and i not in path_edges)
            path_edges.append(nxt)
            node = table.other(nxt, node)
            edge = nxt
            if node in where:
                k = where[node]
                cyc = path_edges[k:]
                m = 0
                for i in cyc:
                    m |= 1 << i
                    left.discard(i)
                out.append(m)
                break
            where[node] = len(path_nodes)
            path_nodes.append(node)
    return out


def _is_simple_cycle(table: EdgeTable, mask: int) -> bool:
    deg: dict[int, int] = {}
    for i in _bits(mask):
        u, v = table.ends(i)
        deg[u] = deg.get(u, 0) + 1
        deg[v] = deg.get(v, 0) + 1
    if not deg or any(d != 2 for d in deg.values()):
        return False
    return len(_simple_cycles_of_even(table, mask)) == 1


def _rank(masks: Sequence[int]) -> int:
    """Rank over GF(2) of a set of bit vectors."""
    pivots: dict[int, int] = {}
    r = 0
    for m in masks:
        while m:
            hb = m.bit_length() - 1
            if hb in pivots:
                m ^= pivots[hb]
            else:
                pivots[hb] = m
                r += 1
                break
    return r


def _leftmost(table: EdgeTable, nodes: Sequence[int] | set[int] | frozenset[int]) -> int:
    return min(nodes, key=lambda n: (float(table.pos[n][0]), float(table.pos[n][1]), n))


def disjoint_cycle_basis(sim: nx.MultiGraph, *, table: EdgeTable | None = None
                         ) -> tuple[Cycle, ...]:
    """A cycle basis of the work graph in which no cycle's cells lie in another's.

    Parameters
    ----------
    sim : networkx.MultiGraph
        G_sim; its transit edges are left out (see the module docstring).
    table : EdgeTable, optional
        Edge indexing to use (built from ``sim`` when omitted).

    Returns
    -------
    tuple of Cycle
        ``|E_w| - |V_w| + c`` cycles of the work graph W (c = its number of
        components), sorted by leftmost vertex; for any two, the cell set of
        one is not a subset of the other's unless it is empty.

    Examples
    --------
    Two cells around a hole and a crack path through it: the basis is the
    two "faces" above and below the crack, not the outer ring.

    >>> import networkx as nx, numpy as np
    >>> g = nx.MultiGraph()
    >>> for n, p in enumerate([(0, 0), (2, 0), (1, 0)]):
    ...     g.add_node(n, pos=np.array(p, float))
    >>> g.add_edge(0, 1, id=0, kind="cell"); g.add_edge(0, 1, id=1, kind="cell")
    0
    1
    >>> g.add_edge(0, 2, id=2, kind="crack"); g.add_edge(2, 1, id=3, kind="crack")
    0
    0
    >>> sorted(sorted(c.edges) for c in disjoint_cycle_basis(g))
    [[0, 2, 3], [1, 2, 3]]
    """
    table = EdgeTable.of(sim) if table is None else table
    work = [i for i in range(len(table)) if table.kinds[i] != TRANSIT]
    adj: dict[int, list[int]] = {}
    for i in work:
        u, v = table.ends(i)
        adj.setdefault(u, []).append(i)
        adj.setdefault(v, []).append(i)
    # BFS spanning forest from the leftmost vertex of each component.
    parent_edge: dict[int, int | None] = {}
    depth: dict[int, int] = {}
    tree: set[int] = set()
    for root in sorted(adj, key=lambda n: (float(table.pos[n][0]), float(table.pos[n][1]), n)):
        if root in parent_edge:
            continue
        parent_edge[root] = None
        depth[root] = 0
        queue = [root]
        while queue:
            n = queue.pop(0)
            for i in sorted(adj[n]):
                m = table.other(i, n)
                if m not in parent_edge:
                    parent_edge[m] = i
                    depth[m] = depth[n] + 1
                    tree.add(i)
                    queue.append(m)

    def tree_path(a: int, b: int) -> int:
        mask = 0
        while a != b:
            if depth[a] < depth[b]:
                a, b = b, a
            pe = parent_edge[a]
            assert pe is not None
            mask ^= 1 << pe
            a = table.other(pe, a)
        return mask

    basis = []
    for i in work:
        if i in tree:
            continue
        u, v = table.ends(i)
        basis.append((1 << i) | tree_path(u, v))
    basis = _reduce_basis(table, basis)
    cycles = [_make_cycle(table, m) for m in basis]
    cycles.sort(key=lambda c: (tuple(table.pos[_leftmost(table, c.nodes)]), min(c.edges)))
    return tuple(cycles)


def _reduce_basis(table: EdgeTable, basis: list[int]) -> list[int]:
    """Iterated symmetric differences until no cycle's cells lie in another's."""
    cell_mask = 0
    for i in range(len(table)):
        if table.kinds[i] == CELL:
            cell_mask |= 1 << i
    n = len(basis)
    for _ in range(10 * n * n + 10):  # the potential drops each pass; this is a safety net
        changed = False
        for j in range(n):
            for i in range(n):
                if i == j:
                    continue
                bi, bj = basis[i], basis[j]
                ci, cj = bi & cell_mask, bj & cell_mask
                if ci & ~cj:
                    continue  # cells(C_i) not within cells(C_j)
                cand = bi ^ bj
                if ci:
                    # cells(C_j xor C_i) = cells(C_j) - cells(C_i): strictly fewer.
                    pieces = _simple_cycles_of_even(table, cand)
                elif cand.bit_count() < bj.bit_count():
                    # A cell-less cycle shortens C_j without touching its cells.
                    pieces = _simple_cycles_of_even(table, cand)
                else:
                    continue
                others = basis[:j] + basis[j + 1:]
                pieces.sort(key=lambda m: ((m & cell_mask).bit_count(), m.bit_count(), m))
                for p in pieces:
                    if len(pieces) == 1 or _rank([*others, p]) == n:
                        if not ci and not (p & cell_mask == cj and p.bit_count() < bj.bit_count()):
                            continue
                        basis[j] = p
                        changed = True
                        break
        if not changed:
            break
    return basis


# ---------------------------------------------------------------------------
# 2. containment hierarchy


@dataclass(frozen=True)
class Hierarchy:
    """Containment of the basis cycles' polygons.

    Attributes
    ----------
    depth : tuple of int
        Number of cycle polygons containing each cycle (0 = outermost).
    parent : tuple of int or None
        The smallest cycle containing each cycle.
    levels : tuple of tuple of int
        Cycle indices by depth, outer levels first.
    polygons : tuple of Polygon
        The cycle polygons [m].
    """

    depth: tuple[int, ...]
    parent: tuple[int | None, ...]
    levels: tuple[tuple[int, ...], ...]
    polygons: tuple[Polygon, ...]


def _edge_path(problem: PlanningProblem, table: EdgeTable, i: int, start: int) -> np.ndarray:
    """Drawing of edge i from node ``start``: cells through their centroid."""
    u, v, k = table.triples[i]
    data = problem.graphs.sim[u][v][k]
    a, b = table.pos[start], table.pos[table.other(i, start)]
    if data["kind"] == CELL:
        c = problem.decomposition.cells[data["cell"]].polygon.centroid
        return np.vstack([a, [c.x, c.y], b])
    geom = np.asarray(data.get("geometry", np.vstack([a, b])), dtype=float)
    if np.linalg.norm(geom[0] - a) > np.linalg.norm(geom[-1] - a):
        geom = geom[::-1]
    return geom


def cycle_polygon(problem: PlanningProblem, table: EdgeTable, cycle: Cycle) -> Polygon:
    """The region enclosed by a cycle's drawing (its union of faces if it self-crosses)."""
    adj: dict[int, list[int]] = {}
    for i in cycle.edges:
        u, v = table.ends(i)
        adj.setdefault(u, []).append(i)
        adj.setdefault(v, []).append(i)
    start = _leftmost(table, cycle.nodes)
    pts = [table.pos[start][None, :]]
    node, prev = start, None
    for _ in range(len(cycle.edges)):
        i = next(e for e in adj[node] if e != prev) if prev is not None else min(adj[node])
        path = _edge_path(problem, table, i, node)
        pts.append(path[1:])
        node, prev = table.other(i, node), i
    ring = np.vstack(pts)
    if len(ring) < 4:
        return Polygon()
    poly = shapely.make_valid(Polygon(ring))
    parts = [p for p in shapely.get_parts(poly) if isinstance(p, Polygon)]
    return shapely.union_all(parts) if parts else Polygon()


def containment_hierarchy(problem: PlanningProblem, cycles: Sequence[Cycle], *,
                          table: EdgeTable | None = None) -> Hierarchy:
    """Depth of every cycle in the containment order of the cycle polygons.

    A cycle A contains B when B's polygon lies in A's (up to 1e-6 m) and is
    smaller; containment of a zero-area drawing is tested on its vertices.

    Parameters
    ----------
    problem : PlanningProblem
    cycles : sequence of Cycle
    table : EdgeTable, optional

    Returns
    -------
    Hierarchy
    """
    table = EdgeTable.of(problem.graphs.sim) if table is None else table
    polys = [cycle_polygon(problem, table, c) for c in cycles]
    areas = [float(p.area) for p in polys]
    grown = [p.buffer(1e-6) if not p.is_empty else p for p in polys]
    for g in grown:
        shapely.prepare(g)
    n = len(cycles)
    contains = [[False] * n for _ in range(n)]
    for a in range(n):
        if areas[a] <= 0:
            continue
        for b in range(n):
            if a == b or areas[b] >= areas[a]:
                continue
            if polys[b].is_empty or areas[b] <= 0:
                pts = shapely.points(np.array([table.pos[x] for x in cycles[b].nodes]))
                contains[a][b] = bool(np.all(shapely.covers(grown[a], pts)))
            else:
                contains[a][b] = bool(grown[a].covers(polys[b]))
    depth = tuple(sum(contains[a][b] for a in range(n)) for b in range(n))
    parent: list[int | None] = []
    for b in range(n):
        outer = [a for a in range(n) if contains[a][b]]
        parent.append(min(outer, key=lambda a: areas[a]) if outer else None)
    n_levels = max(depth, default=-1) + 1
    levels = tuple(tuple(c for c in range(n) if depth[c] == d) for d in range(n_levels))
    return Hierarchy(depth, tuple(parent), levels, tuple(polys))


# ---------------------------------------------------------------------------
# 3. hierarchical decomposition


@dataclass(frozen=True)
class CmsSegment:
    """A unit of CMS: one basis cycle or one bridge edge.

    Attributes
    ----------
    kind : str
        ``"cycle"`` or ``"bridge"``.
    ref : int
        Cycle index (into the basis) or edge index.
    mask : int
        Edge bit set (the cycle's edges, or the bridge).
    nodes : frozenset of int
    x : float
        Abscissa of its centroid [m], the sweep order key.
    """

    kind: str
    ref: int
    mask: int
    nodes: frozenset[int]
    x: float
    y: float


@dataclass(frozen=True)
class Component:
    """A connected component of one hierarchy level.

    Attributes
    ----------
    level : int
    segments : tuple of CmsSegment
    edges : frozenset of int
        The edges this component owns (each edge is owned by one component).
    """

    level: int
    segments: tuple[CmsSegment, ...]
    edges: frozenset[int]


def _bridges(table: EdgeTable) -> set[int]:
    """Work-graph bridges (multigraph semantics) plus the transit edges."""
    g = nx.Graph()
    mult: dict[tuple[int, int], int] = {}
    for i in range(len(table)):
        if table.kinds[i] == TRANSIT:
            continue
        u, v = table.ends(i)
        key = (min(u, v), max(u, v))
        mult[key] = mult.get(key, 0) + 1
        if u != v:
            g.add_edge(*key)
    simple_bridges = {tuple(sorted(e)) for e in nx.bridges(g)} if g.number_of_edges() else set()
    out = set()
    for i in range(len(table)):
        u, v = table.ends(i)
        key = (min(u, v), max(u, v))
        if table.kinds[i] == TRANSIT or (key in simple_bridges and mult[key] == 1):
            out.add(i)
    return out


def hierarchical_components(problem: PlanningProblem, cycles: Sequence[Cycle],
                            hierarchy: Hierarchy, *, table: EdgeTable | None = None
                            ) -> tuple[Component, ...]:
    """Per level, the level's edges plus adjacent bridges, split into components.

    Parameters
    ----------
    problem : PlanningProblem
    cycles : sequence of Cycle
    hierarchy : Hierarchy
    table : EdgeTable, optional

    Returns
    -------
    tuple of Component
        Outer levels first; within a level by leftmost vertex.  Every edge of
        G_sim is owned by exactly one component.
    """
    table = EdgeTable.of(problem.graphs.sim) if table is None else table
    n_e = len(table)
    bridges = _bridges(table)
    level_of: dict[int, int] = {}
    for c, cyc in enumerate(cycles):
        for i in cyc.edges:
            level_of[i] = min(level_of.get(i, 10**9), hierarchy.depth[c])
    node_level: dict[int, int] = {}
    for i, lv in level_of.items():
        for n in table.ends(i):
            node_level[n] = min(node_level.get(n, 10**9), lv)
    # Bridges join the outermost level they touch, through chains of bridges.
    pending = sorted(bridges - set(level_of))
    while pending:
        progress = False
        rest = []
        for i in pending:
            touching = [node_level[n] for n in table.ends(i) if n in node_level]
            if touching:
                level_of[i] = min(touching)
                for n in table.ends(i):
                    node_level[n] = min(node_level.get(n, 10**9), level_of[i])
                progress = True
            else:
                rest.append(i)
        if not progress:
            level_of[rest[0]] = 0
            for n in table.ends(rest[0]):
                node_level[n] = min(node_level.get(n, 10**9), 0)
            rest = rest[1:]
        pending = rest
    missing = [i for i in range(n_e) if i not in level_of]
    for i in missing:  # a work edge in no basis cycle and not a bridge cannot happen
        level_of[i] = 0
        bridges.add(i)
    comps: list[Component] = []
    n_levels = max(level_of.values(), default=0) + 1
    for lv in range(n_levels):
        own = [i for i in range(n_e) if level_of[i] == lv]
        if not own:
            continue
        uf = nx.utils.UnionFind()
        for i in own:
            uf.union(("e", i), ("n", table.ends(i)[0]), ("n", table.ends(i)[1]))
        groups: dict[Any, list[int]] = {}
        for i in own:
            groups.setdefault(uf[("e", i)], []).append(i)
        for edges in groups.values():
            eset = frozenset(edges)
            segs = []
            for c, cyc in enumerate(cycles):
                if hierarchy.depth[c] == lv and cyc.edges & eset:
                    segs.append(_segment(table, "cycle", c, cyc.mask))
            for i in sorted(eset & bridges):
                segs.append(_segment(table, "bridge", i, 1 << i))
            comps.append(Component(lv, tuple(segs), eset))
    comps.sort(key=lambda c: (c.level, min(float(table.pos[x][0]) for s in c.segments
                                           for x in s.nodes)))
    return tuple(comps)


def _segment(table: EdgeTable, kind: str, ref: int, mask: int) -> CmsSegment:
    nodes = frozenset(_nodes_of(table, mask))
    xy = np.array([table.pos[n] for n in nodes])
    return CmsSegment(kind, ref, mask, nodes, float(xy[:, 0].mean()), float(xy[:, 1].mean()))


# ---------------------------------------------------------------------------
# 4. cyclic merging search


@dataclass(frozen=True)
class CmsResult:
    """Admissible segment sequences of one component.

    Attributes
    ----------
    sequences : tuple of tuple of int
        Orders of the component's segments (indices into its ``segments``).
    expansions : int
        DFS expansions spent.
    relaxed : bool
        True when no admissible sequence was found within the budget and a
        greedy adjacency order (Theorem 1 (ii) not enforced) stands in.
    """

    sequences: tuple[tuple[int, ...], ...]
    expansions: int
    relaxed: bool


def _is_simple_path(table: EdgeTable, mask: int) -> tuple[bool, set[int]]:
    """Whether an edge set is one simple path; and its vertices."""
    deg: dict[int, int] = {}
    for i in _bits(mask):
        u, v = table.ends(i)
        if u == v:
            return False, set()
        deg[u] = deg.get(u, 0) + 1
        deg[v] = deg.get(v, 0) + 1
    nodes = set(deg)
    if any(d > 2 for d in deg.values()) or len(nodes) != mask.bit_count() + 1:
        return False, nodes
    # len(V) = len(E) + 1 with max degree 2 and no cycle <=> one path; check connectivity.
    ends = [n for n, d in deg.items() if d == 1]
    return len(ends) == 2, nodes


def merge_is_valid(table: EdgeTable, cycle_mask: int, merged: int) -> bool:
    """Theorem 1 (ii): a cycle merges with the merged cycle set iff they meet in a simple path.

    ``merged`` is the xor of the visited cycles' edge sets.  A single common
    vertex counts as a (trivial) simple path.

    >>> import networkx as nx, numpy as np
    >>> g = nx.MultiGraph()
    >>> for n in range(4):
    ...     g.add_node(n, pos=np.array([n, 0.0]))
    >>> for i, (u, v) in enumerate([(0, 1), (1, 2), (2, 0), (1, 3), (3, 2)]):
    ...     _ = g.add_edge(u, v, id=i, kind="cell")
    >>> t = EdgeTable.of(g)
    >>> merge_is_valid(t, 0b11010, 0b00111)  # share edge (1, 2)
    True
    """
    key = (cycle_mask, merged)
    hit = table.merge_memo.get(key)
    if hit is not None:
        return hit
    shared_e = cycle_mask & merged
    shared_v = _nodes_of(table, cycle_mask) & _nodes_of(table, merged)
    if not shared_e:
        valid = len(shared_v) == 1
    else:
        ok, path_nodes = _is_simple_path(table, shared_e)
        valid = ok and shared_v == path_nodes
    table.merge_memo[key] = valid
    return valid


def _cell_nodes(table: EdgeTable, mask: int) -> set[int]:
    out: set[int] = set()
    for i in _bits(mask):
        if table.kinds[i] == CELL:
            out.update(table.ends(i))
    return out


def cyclic_merging_search(table: EdgeTable, component: Component, *,
                          rng: np.random.Generator | None = None, n_restarts: int = 8,
                          max_expansions: int = 4000, max_per_component: int = 24,
                          jitter: float = 0.5) -> CmsResult:
    """Algorithm 1: admissible sequences of a component's cycles and bridges.

    Parameters
    ----------
    table : EdgeTable
    component : Component
    rng : numpy.random.Generator, optional
        Perturbs the child order of the restarts after the first.
    n_restarts : int
        DFS runs.  The first, in sweep order, enumerates admissible
        sequences until ``max_per_component`` are found (all of them on a
        small component); each jittered restart keeps its first one.
    max_per_component : int
        Cap of the first run.
    max_expansions : int
        DFS expansions per run.
    jitter : float
        Child-order noise of the restarts, in units of the typical segment
        spacing.

    Returns
    -------
    CmsResult
        Distinct sequences, the deterministic sweep-order one first.
    """
    rng = np.random.default_rng(rng)
    segs = component.segments
    n = len(segs)
    if n == 0:
        return CmsResult((), 0, False)
    bridges = [k for k, s in enumerate(segs) if s.kind == "bridge"]
    pool = bridges or list(range(n))
    first = min(pool, key=lambda k: (min(float(table.pos[x][0]) for x in segs[k].nodes),
                                     segs[k].y, k))
    xs = np.array([s.x for s in segs])
    scale = float(np.std(xs)) / max(1.0, np.sqrt(n)) if n > 1 else 1.0
    cells_at = [_cell_nodes(table, s.mask) if s.kind == "cycle" else set() for s in segs]

    def admissible(k: int, merged: int, vis_nodes: set[int], bridge_nodes: set[int],
                   cyc_cells: set[int]) -> bool:
        s = segs[k]
        touch = s.nodes & vis_nodes
        if not touch:
            return False
        if s.kind == "cycle":
            m_nodes = _nodes_of(table, merged) if merged else frozenset()
            if s.nodes & m_nodes:
                return merge_is_valid(table, s.mask, merged)
            # Entered from bridges only: at a vertex carrying one of its cells (Thm 1 (iii)).
            return bool(touch & bridge_nodes & cells_at[k])
        # A bridge attaches to the merged cycles only where a cell edge is (Thm 1 (iii)).
        if touch & bridge_nodes:
            return True
        return bool(touch & cyc_cells)

    found: list[tuple[int, ...]] = []
    total = 0
    dead: set[int] = set()
    for run in range(max(1, n_restarts)):
        noise = np.zeros(n) if run == 0 else rng.normal(0.0, jitter * scale, n)
        order_key = xs + noise
        budget = [max_expansions]
        result: list[tuple[int, ...]] = []
        # The sweep-order run enumerates up to max_per_component sequences;
        # the jittered restarts keep their first one each.
        want = max_per_component if run == 0 else 1

        def dfs(seq: list[int], visited: int, merged: int, vis_nodes: set[int],
                bridge_nodes: set[int], cyc_cells: set[int], result: list = result,
                budget: list = budget, want: int = want,
                order_key: np.ndarray = order_key) -> bool:
            if len(seq) == n:
                result.append(tuple(seq))
                return True
            if visited in dead or budget[0] <= 0 or len(result) >= want:
                return False
            budget[0] -= 1
            last = segs[seq[-1]]
            cand = [k for k in range(n) if not visited >> k & 1]
            # Sweep order: ahead of the last segment first, nearest first.
            # Segments touching the last one first (the tour walks on from it),
            # then sweep order: ahead of the last segment first, nearest first.
            cand.sort(key=lambda k: (not segs[k].nodes & last.nodes, order_key[k] < last.x,
                                     abs(order_key[k] - last.x), abs(segs[k].y - last.y), k))
            any_ok = False
            for k in cand:
                if len(result) >= want:
                    return True
                if not admissible(k, merged, vis_nodes, bridge_nodes, cyc_cells):
                    continue
                s = segs[k]
                cyc = s.kind == "cycle"
                seq.append(k)
                any_ok |= dfs(seq, visited | (1 << k), merged ^ s.mask if cyc else merged,
                              vis_nodes | s.nodes,
                              bridge_nodes if cyc else bridge_nodes | s.nodes,
                              cyc_cells | cells_at[k] if cyc else cyc_cells)
                seq.pop()
            if not any_ok and budget[0] > 0:
                dead.add(visited)  # fully explored without completion: exact pruning
            return any_ok

        s0 = segs[first]
        c0 = s0.kind == "cycle"
        dfs([first], 1 << first, s0.mask if c0 else 0, set(s0.nodes),
            set() if c0 else set(s0.nodes), set(cells_at[first]))
        total += max_expansions - budget[0]
        for r in result:
            if r not in found:
                found.append(r)
    if found:
        return CmsResult(tuple(found), total, False)
    return CmsResult((_greedy_order(segs, first),), total, True)


def _greedy_order(segs: Sequence[CmsSegment], first: int) -> tuple[int, ...]:
    """Adjacency-only sweep order (the relaxed fallback)."""
    seq = [first]
    vis = set(segs[first].nodes)
    left = set(range(len(segs))) - {first}
    while left:
        adj = [k for k in left if segs[k].nodes & vis] or list(left)
        k = min(adj, key=lambda k: (segs[k].x, segs[k].y, k))
        seq.append(k)
        vis |= segs[k].nodes
        left.discard(k)
    return tuple(seq)


# ---------------------------------------------------------------------------
# 5. back propagation


def back_propagate(problem: PlanningProblem, table: EdgeTable,
                   sequence: Sequence[CmsSegment], *, mode: str = "switch",
                   continuity=None, continuity_first: bool = False,
                   orientation: Sequence[int] | None = None,
                   rng: np.random.Generator | None = None) -> list[Triple]:
    """Algorithm 2: expand a segment sequence into an Eulerian circuit of G_sim.

    Parameters
    ----------
    problem : PlanningProblem
    table : EdgeTable
    sequence : sequence of CmsSegment
        Every segment of every component, in visiting order.
    mode : {"switch", "finish"}
        ``"switch"`` leaves the current cycle at its first vertex shared with
        the next segment (CYCLETONEXTSEGMENT, the paper's rule); ``"finish"``
        completes the current segment first where it can.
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

    Returns
    -------
    list of (u, v, key)
        An Eulerian circuit (Hierholzer splicing guarantees it).
    """
    n_e = len(table)
    seg_of: list[list[int]] = [[] for _ in range(n_e)]
    for p, s in enumerate(sequence):
        for i in _bits(s.mask):
            seg_of[i].append(p)
    for i in range(n_e):
        if not seg_of[i]:
            seg_of[i].append(len(sequence))
    inc: dict[int, list[int]] = {}
    for i in range(n_e):
        u, v = table.ends(i)
        inc.setdefault(u, []).append(i)
        if v != u:
            inc.setdefault(v, []).append(i)
    mid = {i: 0.5 * (table.pos[table.ends(i)[0]] + table.pos[table.ends(i)[1]])
           for i in range(n_e)}
    used = [False] * n_e
    is_bridge_seg = [s.kind == "bridge" for s in sequence]
    # Preferred edge of each cycle at each of its vertices, for its orientation.
    prefer: list[dict[int, int]] = []
    for p, s in enumerate(sequence):
        o = 1 if orientation is None else int(orientation[p])
        prefer.append(_cycle_successors(table, s.mask, o) if s.kind == "cycle" else {})

    def choose(v: int, e_in: int | None, cur: int) -> tuple[int, int] | None:
        best = None
        best_key: tuple[Any, ...] | None = None
        for f in inc.get(v, ()):
            if used[f]:
                continue
            sf = seg_of[f]
            internal_next = cur in sf and (cur + 1) in sf
            if mode == "switch":
                if internal_next:
                    tier, new = 0, cur + 1
                elif (cur + 1) in sf:
                    tier, new = 1, cur + 1
                elif cur in sf:
                    tier, new = 2, cur
                else:
                    tier, new = _ahead(sf, cur)
            else:
                if cur in sf and internal_next:
                    tier, new = 0, cur
                elif cur in sf:
                    tier, new = 1, cur
                elif (cur + 1) in sf:
                    tier, new = 2, cur + 1
                else:
                    tier, new = _ahead(sf, cur)
            bridge_rule = 0
            cont = 0
            dist = 0.0
            if e_in is not None:
                from_bridge = cur < len(sequence) and is_bridge_seg[cur]
                if from_bridge and table.kinds[f] != CELL and table.kinds[e_in] != TRANSIT:
                    bridge_rule = 1  # Theorem 1 (iii): bridges attach to cell edges
                if (continuity is not None and table.kinds[f] != TRANSIT
                        and table.kinds[e_in] != TRANSIT
                        and not continuity(table.ids[e_in], table.ids[f])):
                    cont = 1
                dist = float(np.linalg.norm(mid[f] - mid[e_in]))
                if rng is not None:
                    dist *= float(rng.uniform(0.5, 1.5))
            orient = 0 if new >= len(prefer) or prefer[new].get(v, f) == f else 1
            key = ((tier, cont, bridge_rule, orient, dist, f) if continuity_first
                   else (tier, bridge_rule, cont, orient, dist, f))
            if best_key is None or key < best_key:
                best_key, best = key, (f, new)
        return best

    start = sequence[0].nodes if sequence else frozenset(table.pos)
    v0 = _leftmost(table, start)
    stack: list[tuple[int, int | None, int]] = [(v0, None, 0)]
    circuit: list[tuple[int, int]] = []  # (edge, node it ends at) in reverse
    while stack:
        v, e_in, cur = stack[-1]
        pick = choose(v, e_in, cur)
        if pick is None:
            stack.pop()
            if e_in is not None:
                circuit.append((e_in, v))
            continue
        f, new = pick
        used[f] = True
        stack.append((table.other(f, v), f, new))
    circuit.reverse()
    out = []
    for i, end in circuit:
        u, v, k = table.triples[i]
        out.append((u, v, k) if v == end else (v, u, k))
    return out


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


def _ahead(sf: list[int], cur: int) -> tuple[int, int]:
    ahead = [p for p in sf if p > cur + 1]
    if ahead:
        return 3 + (min(ahead) - cur), min(ahead)
    # Left behind by an earlier segment: pick it up (Hierholzer would anyway).
    return 3, max(sf)


# ---------------------------------------------------------------------------
# fast cost-only realisation


class TourCoster:
    """Realised lengths of many tours at once, equal to :func:`allocate` with N = 1.

    The tour realisation (:func:`doublecover.routing.realise.realise_tour`)
    chooses per work item the variant minimising the closed sum of joint
    lengths by a cyclic Viterbi; the single-robot split then drops the
    longest joint.  This class runs the same Viterbi, with the same tie
    breaking, vectorised over a batch of tours, on the same variants.  It
    prices joints as straight lines, so it is exact for a convex workspace
    (``tests/test_hcmr.py`` checks the equality).

    Parameters
    ----------
    problem : PlanningProblem
    """

    def __init__(self, problem: PlanningProblem) -> None:
        sim = problem.graphs.sim
        self.table = EdgeTable.of(sim)
        t = self.table
        nv = 8  # at most eight sweeps per cell (decomposition.sweeps)
        n_e = len(t)
        self.is_item = np.array([has_work(sim[u][v][k], problem.decomposition)
                                 for u, v, k in t.triples])
        starts = np.full((n_e, nv, 2), np.nan)
        ends = np.full((n_e, nv, 2), np.nan)
        hop_sum = np.zeros((n_e, nv))
        hop_max = np.zeros((n_e, nv))
        work = 0.0
        for i in range(n_e):
            if not self.is_item[i]:
                continue
            u, v, k = t.triples[i]
            data = sim[u][v][k]
            if data["kind"] == CELL:
                var = _cell_variants(problem.decomposition.cells[data["cell"]], data["id"])
            elif data["kind"] == CRACK:
                var = _crack_variants(problem.crack_graph, data["crack"], data["id"])
            else:
                raise ValueError(f"unexpected edge kind {data['kind']!r}")
            work += sum(w.length for w in var[0].works)
            for j, vr in enumerate(var):
                starts[i, j] = vr.start
                ends[i, j] = vr.end
                hl = [h.length for h in vr.hops]
                hop_sum[i, j] = sum(hl)
                hop_max[i, j] = max(hl, default=0.0)
        self.work = work
        self.hop_sum = hop_sum
        self.hop_max = hop_max
        d = np.linalg.norm(ends[:, None, :, None, :] - starts[None, :, None, :, :], axis=-1)
        self.dist = np.where(np.isnan(d), np.inf, d)  # (E, E, V, V): end of a -> start of b
        # What the realiser's Viterbi minimises: joints plus the entered item's inner hops.
        self.step = self.dist + hop_sum[None, :, None, :]
        self.n_var = nv

    def items(self, tours: Sequence[Sequence[Triple]]) -> tuple[np.ndarray, np.ndarray]:
        """Item edge indices (T, m) and transit-after flags (T, m) of tours."""
        idx = self.table.index
        rows, flags = [], []
        for tour in tours:
            it: list[int] = []
            tr: list[bool] = []
            pending_front = False
            for tri in tour:
                i = idx[tri]
                if self.is_item[i]:
                    it.append(i)
                    tr.append(False)
                elif it:
                    tr[-1] = True
                else:
                    pending_front = True
            if pending_front:
                tr[-1] = True
            rows.append(it)
            flags.append(tr)
        return np.array(rows, dtype=int), np.array(flags, dtype=bool)

    def evaluate(self, tours: Sequence[Sequence[Triple]]) -> dict[str, np.ndarray]:
        """``closed`` chain length, ``single`` robot length, ``connection`` length [m]."""
        items, transit = self.items(tours)
        return self.evaluate_items(items, transit)

    def evaluate_items(self, items: np.ndarray, transit: np.ndarray | None = None
                       ) -> dict[str, np.ndarray]:
        """As :meth:`evaluate`, from item arrays (T, m)."""
        T, m = items.shape
        V = self.n_var
        D = self.step
        ar = np.arange(V)
        cost = np.full((T, V, V), np.inf)  # [t, s0, v]
        first_ok = np.isfinite(self.dist[items[:, 0], items[:, 0], 0, :])  # padded variants: inf
        cost[:, ar, ar] = np.where(first_ok, self.hop_sum[items[:, 0]], np.inf)
        backs = []
        for k in range(1, m):
            d = D[items[:, k - 1], items[:, k]]  # (T, Va, Vb)
            tot = cost[:, :, :, None] + d[:, None, :, :]  # (T, S, Va, Vb)
            b = np.argmin(tot, axis=2)  # (T, S, Vb)
            backs.append(b)
            cost = np.take_along_axis(tot, b[:, :, None, :], axis=2)[:, :, 0, :]
        dclose = self.dist[items[:, m - 1], items[:, 0]]  # (T, Vlast, Vfirst)
        close = cost + np.transpose(dclose, (0, 2, 1))  # [t, s0, v] + d(v -> s0)
        last = np.argmin(close, axis=2)  # (T, S)
        val = np.take_along_axis(close, last[:, :, None], axis=2)[:, :, 0]
        best = np.full(T, np.inf)
        s_best = np.zeros(T, dtype=int)
        for s0 in range(V):  # sequential, strict improvement: same ties as _best_variants
            better = val[:, s0] < best - 1e-12
            best = np.where(better, val[:, s0], best)
            s_best = np.where(better, s0, s_best)
        rows = np.arange(T)
        choice = np.empty((T, m), dtype=int)
        choice[:, m - 1] = last[rows, s_best]
        for k in range(m - 1, 0, -1):
            choice[:, k - 1] = backs[k - 1][rows, s_best, choice[:, k]]
        nxt = np.roll(np.arange(m), -1)
        joints = self.dist[items, items[:, nxt], choice, choice[:, nxt]]  # (T, m)
        hs = self.hop_sum[items, choice]
        hm = self.hop_max[items, choice]
        closed = self.work + hs.sum(axis=1) + joints.sum(axis=1)
        single = closed - np.maximum(joints.max(axis=1), hm.max(axis=1))
        if transit is None:
            transit = np.zeros_like(items, dtype=bool)
        connection = np.where(transit, 0.0, joints).sum(axis=1)
        return {"closed": closed, "single": single, "connection": connection}


# ---------------------------------------------------------------------------
# 6. the candidate set and the planner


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


def hcmr_tours(problem: PlanningProblem, *, rng: np.random.Generator | int | None = None,
               n_restarts: int = 8, max_expansions: int = 4000, max_sequences: int = 48,
               modes: Sequence[str] = ("switch", "finish"), n_orientations: int = 2,
               n_random_expansions: int = 2,
               continuity=None) -> HcmrCandidates:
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
    modes : sequence of str
        Back-propagation modes (see :func:`back_propagate`); each runs with
        the bridge rule first and with continuity first.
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
    sim = problem.graphs.sim
    table = EdgeTable.of(sim)
    cycles = disjoint_cycle_basis(sim, table=table)
    hier = containment_hierarchy(problem, cycles, table=table)
    comps = hierarchical_components(problem, cycles, hier, table=table)
    results = [cyclic_merging_search(table, c, rng=rng, n_restarts=n_restarts,
                                     max_expansions=max_expansions) for c in comps]
    # Global sequences: the base and one-component variations (no product blow-up).
    choice_sets: list[tuple[int, ...]] = [tuple(0 for _ in comps)]
    for ci, res in enumerate(results):
        for a in range(1, len(res.sequences)):
            alt = [0] * len(comps)
            alt[ci] = a
            choice_sets.append(tuple(alt))
    n_combos = float(np.prod([float(len(r.sequences)) for r in results]))
    while len(choice_sets) < min(max_sequences, n_combos):
        pick = tuple(int(rng.integers(len(r.sequences))) for r in results)
        if pick not in choice_sets:
            choice_sets.append(pick)
    choice_sets = choice_sets[:max_sequences]
    tours: list[tuple[Triple, ...]] = []
    seen = set()
    for ch in choice_sets:
        seq: list[CmsSegment] = []
        for comp, res, a in zip(comps, results, ch, strict=True):
            seq.extend(comp.segments[k] for k in res.sequences[a])
        n_seq = len(seq)
        orients: list[list[int]] = [[1] * n_seq, [-1] * n_seq]
        orients += [list(rng.choice([-1, 1], n_seq)) for _ in range(n_orientations)]
        runs: list[tuple[str, bool, list[int], np.random.Generator | None]] = [
            (mode, cf, o, None) for o in orients for mode in modes for cf in (False, True)]
        runs += [(modes[k % len(modes)], bool(k % 2), orients[k % len(orients)], rng)
                 for k in range(n_random_expansions)]
        if ch != choice_sets[0]:
            runs = runs[: max(4, len(runs) // 4)]  # variations get a lighter expansion
        for mode, cf, o, r in runs:
            tour = tuple(back_propagate(problem, table, seq, mode=mode, continuity=continuity,
                                        continuity_first=cf, orientation=o, rng=r))
            if tour not in seen:
                seen.add(tour)
                tours.append(tour)
    stats = {
        "n_cycles": len(cycles),
        "n_levels": len(hier.levels),
        "n_components": len(comps),
        "n_bridges": sum(s.kind == "bridge" for c in comps for s in c.segments),
        "cms_sequences": [len(r.sequences) for r in results],
        "cms_expansions": int(sum(r.expansions for r in results)),
        "cms_relaxed_components": int(sum(r.relaxed for r in results)),
        "n_global_sequences": len(choice_sets),
    }
    return HcmrCandidates(tuple(tours), stats)


def plan_hcmr(problem: PlanningProblem, rng: np.random.Generator, *,
              max_allocations: int = 8, restrict_to_bounded: bool = True,
              merge_cells: bool = True, **search: Any) -> RoutingResult:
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
    **search
        Passed to :func:`hcmr_tours`.

    Returns
    -------
    RoutingResult
        ``info`` holds ``n_candidates``, ``n_morse_bounded``,
        ``objective_m``, ``chosen_morse_bounded``, the chosen tour's
        ``morse_max_excess`` and the search statistics.
    """
    from doublecover.routing.morse import MorseModel, morse_report

    model = MorseModel(problem)
    cands = hcmr_tours(problem, rng=rng, continuity=model.continuous, **search)
    tours = list(cands.tours)
    coster = TourCoster(problem)
    ev = coster.evaluate(tours)
    reports = [morse_report(problem, t, model=model, connection_length=float(c))
               for t, c in zip(tours, ev["connection"], strict=True)]
    bounded = [i for i, r in enumerate(reports) if r.bounded]
    pool = bounded if (bounded and restrict_to_bounded) else list(range(len(tours)))
    pool.sort(key=lambda i: (float(ev["single"][i]), i))
    best = None
    for i in pool[:max_allocations]:
        alloc = allocate(problem, tours[i], merge_cells=merge_cells, regulated=True)
        if best is None or alloc.split.objective < best[1].split.objective - 1e-12:
            best = (i, alloc)
    assert best is not None
    i, alloc = best
    info = {
        "n_tours": len(pool[:max_allocations]),
        "n_candidates": len(tours),
        "n_morse_bounded": len(bounded),
        "objective_m": float(alloc.split.objective),
        "chosen_morse_bounded": bool(reports[i].bounded),
        "morse_max_excess": float(reports[i].max_excess),
        "chosen_connection_m": float(alloc.chain.connection_lengths().sum()),
        **cands.stats,
    }
    return RoutingResult(alloc.split.robots, alloc.split.connection_length, info=info)
