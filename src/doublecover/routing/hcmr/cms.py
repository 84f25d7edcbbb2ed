"""HCMR stage 4: cyclic merging search (paper Algorithm 1).

The search is a depth-first search over orders of a component's segments.
It keeps an explicit stack (:class:`_Frame`), never Python recursion: a
component of a dense map has thousands of segments and the DFS goes as deep
as the component is large.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from doublecover.graphs import CELL
from doublecover.routing.hcmr.basis import CmsSegment, Component, EdgeTable, _bits, _nodes_of

__all__ = ["CmsResult", "MergeCache", "cyclic_merging_search", "merge_is_valid"]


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


class MergeCache:
    """Memo of the merge tests of one search (owned by one :func:`cyclic_merging_search`).

    CMS asks for the vertices of the same merged sets, and whether the same
    cycle merges with them, over and over; the table itself stays immutable.
    """

    def __init__(self, table: EdgeTable) -> None:
        self.table = table
        self._nodes: dict[int, frozenset[int]] = {}
        self._valid: dict[tuple[int, int], bool] = {}

    def nodes(self, mask: int) -> frozenset[int]:
        """Vertices of an edge set."""
        hit = self._nodes.get(mask)
        if hit is None:
            hit = self._nodes[mask] = _nodes_of(self.table, mask)
        return hit

    def merge_is_valid(self, cycle_mask: int, merged: int) -> bool:
        """:func:`merge_is_valid`, memoised."""
        key = (cycle_mask, merged)
        hit = self._valid.get(key)
        if hit is None:
            hit = self._valid[key] = _merge_test(self.table, cycle_mask, merged,
                                                 self.nodes(cycle_mask), self.nodes(merged))
        return hit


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


def _merge_test(table: EdgeTable, cycle_mask: int, merged: int, cycle_nodes: frozenset[int],
                merged_nodes: frozenset[int]) -> bool:
    shared_e = cycle_mask & merged
    shared_v = cycle_nodes & merged_nodes
    if not shared_e:
        return len(shared_v) == 1
    ok, path_nodes = _is_simple_path(table, shared_e)
    return ok and shared_v == path_nodes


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
    return _merge_test(table, cycle_mask, merged, _nodes_of(table, cycle_mask),
                       _nodes_of(table, merged))


def _cell_nodes(table: EdgeTable, mask: int) -> frozenset[int]:
    out: set[int] = set()
    for i in _bits(mask):
        if table.kinds[i] == CELL:
            out.update(table.ends(i))
    return frozenset(out)


@dataclass
class _Frame:
    """One expanded DFS node: its partial sequence's state and candidates tried so far.

    ``visited`` is a bit set of segment indices, ``merged`` the xor of the
    visited cycles' edge sets.
    """

    visited: int
    merged: int
    cand: list[int]
    pos: int = 0
    any_ok: bool = False


class _Search:
    """The DFS over one component, on an explicit stack.

    The vertex sets of the partial sequence are kept as counters, updated
    when a segment is pushed and undone when it is popped, so memory stays
    linear in the component however deep the search goes.

    Attributes
    ----------
    segs : sequence of CmsSegment
    cells_at : list of frozenset
        Vertices of each cycle's cell edges (empty for bridges).
    cache : MergeCache
    dead : set of int
        Visited sets known not to complete (kept across restarts: exact pruning).
    budget : int
        Expansions left in the current run.
    want : int
        Sequences the current run stops at.
    found : list of tuple of int
        Complete sequences of the current run.
    """

    def __init__(self, table: EdgeTable, segs: Sequence[CmsSegment]) -> None:
        self.segs = segs
        self.cells_at = [_cell_nodes(table, s.mask) if s.kind == "cycle" else frozenset()
                         for s in segs]
        self.cache = MergeCache(table)
        self.dead: set[int] = set()
        self.budget = 0
        self.want = 1
        self.found: list[tuple[int, ...]] = []
        segs_at: dict[int, list[int]] = {}
        for k, sg in enumerate(segs):
            for x in sg.nodes:
                segs_at.setdefault(x, []).append(k)
        # Per segment, once: the segments sharing a vertex with it and how many
        # vertices they share (a push adds that many incidences to each), and
        # the vertices it adds to the bridge or cell counters.  The DFS then
        # walks these short lists instead of every segment at every vertex.
        self._nbr: list[tuple[tuple[int, int], ...]] = []
        for sg in segs:
            shared: dict[int, int] = {}
            for x in sg.nodes:
                for j in segs_at[x]:
                    shared[j] = shared.get(j, 0) + 1
            self._nbr.append(tuple(shared.items()))
        self._adj = [frozenset(j for j, _ in nb) for nb in self._nbr]
        self._is_bridge = [s.kind == "bridge" for s in segs]
        self._cycle_masks = [s.mask if s.kind == "cycle" else 0 for s in segs]
        self._ys = [s.y for s in segs]
        self._counted = [tuple(s.nodes) if s.kind == "bridge" else tuple(self.cells_at[k])
                         for k, s in enumerate(segs)]
        self._valid: dict[tuple[int, int], bool] = {}  # (cycle segment, merged) -> merge test
        self._touch = [0] * len(segs)  # incidences of each segment with visited vertices
        self._frontier: set[int] = set()  # unvisited segments sharing a visited vertex
        self._visited: set[int] = set()
        self._bridge_nodes: dict[int, int] = {}  # vertex -> visited bridges at it
        self._cell_nodes: dict[int, int] = {}  # vertex -> visited cycles' cells at it
        self._ranks: dict[int, list[int]] = {}  # last segment -> successor ranks (this run)

    def unreachable(self, first: int) -> bool:
        """Whether some segment can never be admitted after ``first``, so no run can complete.

        A closure over-approximates what any DFS could ever visit: from ``first``, add
        every segment that would be admissible against *all* segments added so far
        (a bridge: one of its vertices on an added bridge or an added cycle's cell; a
        cycle: a vertex on an added cycle, or a cell vertex on an added bridge).  Each
        rule of :meth:`admissible` implies its closure rule, and the closure rules only
        grow with the set, so a segment the closure never adds is never admissible.
        A worklist over shared vertices keeps it linear in the component.
        """
        segs, is_bridge, cells_at = self.segs, self._is_bridge, self.cells_at
        added = [False] * len(segs)
        bridge_at: set[int] = set()  # vertices of added bridges
        cell_at: set[int] = set()  # cell vertices of added cycles
        cycle_at: set[int] = set()  # vertices of added cycles

        def admit(k: int) -> None:
            added[k] = True
            if is_bridge[k]:
                bridge_at.update(segs[k].nodes)
            else:
                cell_at.update(cells_at[k])
                cycle_at.update(segs[k].nodes)

        admit(first)
        todo = [first]
        while todo:
            for j in self._adj[todo.pop()]:
                if added[j]:
                    continue
                nodes = segs[j].nodes
                if (any(x in bridge_at or x in cell_at for x in nodes) if is_bridge[j]
                        else not nodes.isdisjoint(cycle_at)
                        or not cells_at[j].isdisjoint(bridge_at)):
                    admit(j)
                    todo.append(j)
        return not all(added)

    def _update(self, k: int, step: int) -> None:
        touch, visited, frontier = self._touch, self._visited, self._frontier
        if step > 0:
            visited.add(k)
            frontier.discard(k)
        else:
            visited.discard(k)
        for j, c in self._nbr[k]:
            t = touch[j] = touch[j] + step * c
            if j not in visited:
                if t > 0:
                    frontier.add(j)
                else:
                    frontier.discard(j)
        counts = self._bridge_nodes if self._is_bridge[k] else self._cell_nodes
        for x in self._counted[k]:
            c = counts.get(x, 0) + step
            if c:
                counts[x] = c
            else:
                del counts[x]

    def admissible(self, k: int, merged: int) -> bool:
        """Theorem 1 (ii)-(iii): may segment k (in the frontier) follow the visited ones?"""
        s = self.segs[k]
        if not self._is_bridge[k]:
            if merged and not s.nodes.isdisjoint(self.cache.nodes(merged)):
                key = (k, merged)
                hit = self._valid.get(key)
                if hit is None:
                    hit = self._valid[key] = _merge_test(
                        self.cache.table, s.mask, merged, self.cache.nodes(s.mask),
                        self.cache.nodes(merged))
                return hit
            # Entered from bridges only: at a vertex carrying one of its cells (Thm 1 (iii)).
            bridges = self._bridge_nodes
            return any(x in bridges for x in self.cells_at[k])
        # A bridge attaches to the merged cycles only where a cell edge is (Thm 1 (iii)).
        bridges, cells = self._bridge_nodes, self._cell_nodes
        return any(x in bridges or x in cells for x in s.nodes)

    def expand(self, visited: int, merged: int, seq: list[int],
               order_key: list[float]) -> bool | _Frame:
        """Enter a DFS node: a finished answer (bool), or a frame to explore."""
        segs = self.segs
        if len(seq) == len(segs):
            self.found.append(tuple(seq))
            return True
        if visited in self.dead or self.budget <= 0 or len(self.found) >= self.want:
            return False
        self.budget -= 1
        last = seq[-1]
        rank = self._ranks.get(last)
        if rank is None:
            rank = self._ranks[last] = self._rank_after(last, order_key)
        # Only segments touching the visited ones can be admissible.
        return _Frame(visited, merged, sorted(self._frontier, key=rank.__getitem__))

    def _rank_after(self, last: int, order_key: list[float]) -> list[int]:
        """Rank of every segment as a successor of ``last``: those touching it first (the
        tour walks on from it), then sweep order: ahead of ``last`` first, nearest first
        (k breaks ties).  The children of a DFS node are its frontier in this order."""
        adj, lx, ly, ys = self._adj[last], self.segs[last].x, self.segs[last].y, self._ys
        keys = sorted((k not in adj, order_key[k] < lx, abs(order_key[k] - lx),
                       abs(ys[k] - ly), k) for k in range(len(self.segs)))
        rank = [0] * len(keys)
        for r, t in enumerate(keys):
            rank[t[4]] = r
        return rank

    def _push(self, k: int, seq: list[int]) -> None:
        seq.append(k)
        self._update(k, +1)

    def _pop(self, seq: list[int]) -> None:
        self._update(seq.pop(), -1)

    def run(self, first: int, order_key: np.ndarray) -> None:
        """One DFS from segment ``first``."""
        keys = [float(v) for v in order_key]
        self._ranks = {}
        seq: list[int] = []
        self._push(first, seq)
        s0 = self.segs[first]
        top = self.expand(1 << first, s0.mask if s0.kind == "cycle" else 0, seq, keys)
        stack = [top] if isinstance(top, _Frame) else []
        n_last = len(self.segs) - 1
        # Constant through the run: the found list, the dead sets, each segment's
        # mask (0 for bridges: they leave the merged cycle set as it is).
        found, want, dead, masks = self.found, self.want, self.dead, self._cycle_masks
        admissible, expand, push, pop = self.admissible, self.expand, self._push, self._pop
        while stack:
            frame = stack[-1]
            cand, pos, n_cand, merged = frame.cand, frame.pos, len(frame.cand), frame.merged
            short = len(seq) < n_last  # the same for every child of this frame
            pushed = False
            while pos < n_cand:
                if len(found) >= want:
                    frame.any_ok = True  # enough found: unwind without marking dead
                    pos = n_cand
                    break
                if short and self.budget <= 0:
                    # Out of budget, a child could only complete if it were the last
                    # segment: the remaining children all fail, and nothing is marked.
                    pos = n_cand
                    break
                k = cand[pos]
                pos += 1
                visited = frame.visited | (1 << k)
                if short and visited in dead:
                    continue  # a known dead end: expand would fail without looking
                if not admissible(k, merged):
                    continue
                push(k, seq)
                sub = expand(visited, merged ^ masks[k], seq, keys)
                if isinstance(sub, _Frame):
                    stack.append(sub)
                    pushed = True
                    break
                frame.any_ok |= sub
                pop(seq)
            frame.pos = pos
            if pushed:
                continue
            stack.pop()
            if not frame.any_ok and self.budget > 0:
                dead.add(frame.visited)  # explored without completion: exact pruning
            if stack:
                stack[-1].any_ok |= frame.any_ok
                pop(seq)
        self._pop(seq)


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
    search = _Search(table, segs)
    # A segment no run can ever admit makes every run fail after its whole budget (5 of
    # 6 failing components of a dense map): skip the runs, not their draws from rng.
    hopeless = search.unreachable(first)
    found: list[tuple[int, ...]] = []
    total = 0
    for run in range(max(1, n_restarts)):
        noise = np.zeros(n) if run == 0 else rng.normal(0.0, jitter * scale, n)
        if hopeless:
            continue
        search.budget = max_expansions
        # The sweep-order run enumerates up to max_per_component sequences;
        # the jittered restarts keep their first one each.
        search.want = max_per_component if run == 0 else 1
        search.found = []
        search.run(first, xs + noise)
        total += max_expansions - search.budget
        for r in search.found:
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
