"""HCMR stages 1-3: edge table, disjoint cycle basis, containment hierarchy, components.

See :mod:`doublecover.routing.hcmr` for how the stages fit together.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import Polygon

from doublecover.graphs import CELL, TRANSIT
from doublecover.routing import PlanningProblem

__all__ = [
    "CmsSegment",
    "Component",
    "Cycle",
    "EdgeTable",
    "Hierarchy",
    "containment_hierarchy",
    "cycle_polygon",
    "disjoint_cycle_basis",
    "hierarchical_components",
]

Triple = tuple[int, int, int]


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
    """Vertices of an edge set."""
    out: set[int] = set()
    for i in _bits(mask):
        out.update(table.ends(i))
    return frozenset(out)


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
    basis = _fundamental_cycles(table, work)
    basis = _reduce_basis(table, basis)
    cycles = [_make_cycle(table, m) for m in basis]
    cycles.sort(key=lambda c: (tuple(table.pos[_leftmost(table, c.nodes)]), min(c.edges)))
    return tuple(cycles)


def _fundamental_cycles(table: EdgeTable, work: Sequence[int]) -> list[int]:
    """Fundamental cycles (bit sets) of a BFS spanning forest from each leftmost vertex."""
    adj: dict[int, list[int]] = {}
    for i in work:
        u, v = table.ends(i)
        adj.setdefault(u, []).append(i)
        adj.setdefault(v, []).append(i)
    parent_edge: dict[int, int | None] = {}
    depth: dict[int, int] = {}
    tree: set[int] = set()
    for root in sorted(adj, key=lambda n: (float(table.pos[n][0]), float(table.pos[n][1]), n)):
        if root in parent_edge:
            continue
        parent_edge[root] = None
        depth[root] = 0
        queue = deque([root])
        while queue:
            n = queue.popleft()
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
        if i not in tree:
            u, v = table.ends(i)
            basis.append((1 << i) | tree_path(u, v))
    return basis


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
    level_of = _edge_levels(table, cycles, hierarchy, bridges)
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


def _edge_levels(table: EdgeTable, cycles: Sequence[Cycle], hierarchy: Hierarchy,
                 bridges: set[int]) -> dict[int, int]:
    """Level of every cycle edge (its outermost cycle) and of every bridge (see the caller)."""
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
    return level_of


def _segment(table: EdgeTable, kind: str, ref: int, mask: int) -> CmsSegment:
    nodes = frozenset(_nodes_of(table, mask))
    xy = np.array([table.pos[n] for n in nodes])
    return CmsSegment(kind, ref, mask, nodes, float(xy[:, 0].mean()), float(xy[:, 1].mean()))


