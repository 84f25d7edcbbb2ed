"""Tour realisation (DESIGN stage 7): an Eulerian tour of G_sim as one closed trajectory.

Cell edges become boustrophedon lanes, crack edges service segments (robot
centre on the simplified path, nozzle on the crack) and transit edges free
travel.  Where one edge's geometry does not end where the next begins, a
straight *connection* is inserted; its total length is the tour's measurable
discontinuity.  For a given edge order, every cell's sweep direction and
start corner and every crack edge's direction are chosen by an exact cyclic
dynamic programme that minimises the total joint length.

The result is a :class:`Chain`: work segments (lanes, service edges)
alternating with joints (hops between lanes, connections, transits), closed
into a cycle, which :mod:`doublecover.routing.split` cuts into robot paths.
"""

from __future__ import annotations

from typing import Any

import networkx as nx
import numba
import numpy as np
from shapely import STRtree, union_all
from shapely.geometry import Polygon

from doublecover.cracks.graph import CrackGraph
from doublecover.decomposition import (
    SITE,
    Cell,
    Decomposition,
    cell_lanes,
    clip_lanes,
    footprint,
    sweeps,
)
from doublecover.graphs import CELL, CRACK, TRANSIT, free_path
from doublecover.routing.chain import (
    CONNECTION,
    HOP,
    TRANSIT_JOINT,
    Chain,
    Tour,
)
from doublecover.routing.chain import Variant as _Variant
from doublecover.routing.polish import MAX_ITEMS, or_opt_items, polish_works
from doublecover.trajectory import Mode, Segment


def _cell_variants(cell: Cell, edge_id: int) -> list[_Variant]:
    """The sweeps of a cell (direction x first and last lane's orientation)."""
    out = []
    for sw in sweeps(cell):
        works = tuple(Segment(Mode.EXPLORE, lane, edge=edge_id) for lane in sw.lanes)
        hops = tuple(Segment(Mode.EXPLORE, h, edge=edge_id) for h in sw.hops)
        out.append(_Variant(sw.start, sw.end, works, hops))
    return out


def _crack_variants(crack_graph: CrackGraph, k: int, edge_id: int) -> list[_Variant]:
    e = crack_graph.edges[k]
    fwd = Segment(Mode.SERVICE, crack_graph.nodes[[e.u, e.v]], crack=e.crack, edge=edge_id)
    bwd = fwd.reversed()
    return [_Variant(s.xy[0], s.xy[-1], (s,), ()) for s in (fwd, bwd)]


def has_work(data: dict, decomposition: Decomposition) -> bool:
    """False for transit edges and for cells left without lanes of their own."""
    if data["kind"] == TRANSIT:
        return False
    return data["kind"] != CELL or bool(decomposition.cells[data["cell"]].lanes)


def item_variants(data: dict, *, decomposition: Decomposition, crack_graph: CrackGraph,
                  cache: dict | None = None) -> list[_Variant]:
    """The realisation variants of one cell or crack edge of G_sim (memoised in ``cache``)."""
    key = ("variants", data["id"])
    if cache is not None and key in cache:
        return cache[key]
    if data["kind"] == CELL:
        out = _cell_variants(decomposition.cells[data["cell"]], data["id"])
    elif data["kind"] == CRACK:
        out = _crack_variants(crack_graph, data["crack"], data["id"])
    else:
        raise ValueError(f"edge kind {data['kind']!r} has no realisation variants")
    if cache is not None:
        cache[key] = out
    return out


def realise_tour(tour: Tour, sim: nx.MultiGraph, *, decomposition: Decomposition,
                 crack_graph: CrackGraph, workspace: Polygon | None = None,
                 cache: dict | None = None, merge_cells: bool = True,
                 as_traversed: bool = False, polish: bool = False) -> Chain:
    """Realise an Eulerian tour of G_sim as a closed :class:`Chain`.

    Parameters
    ----------
    tour : sequence of (u, v, key)
        A closed walk of G_sim using every edge once.
    sim : networkx.MultiGraph
        G_sim (see :mod:`doublecover.graphs` for its schema).
    decomposition, crack_graph
        Where the cell and crack geometries live.
    workspace : shapely.Polygon, optional
        When given and not convex, joints follow free paths inside it
        (the choice of variants still prices them as straight lines).
    cache : dict, optional
        Memo of the edges' variants, kept across calls on one problem
        (:attr:`PlanningProblem.cache`): building cell sweeps dominates the
        cost of a realisation otherwise.  With ``polish``, the polished
        chain is kept by the chain it polished.
    merge_cells : bool
        Sweep a run of consecutive cells that the tour enters across their
        shared critical slice, in one x-direction (a continuous attachment,
        paper III-B), as one region: the union of x-adjacent monotone cells
        is monotone, and one set of lanes over it saves the lane each cell
        would add at the shared border (per-cell layout) or joins its lanes
        by hops instead of connections (site layout).  A run is merged only
        when its lanes cover everything the cells' own lanes covered, and the
        merged realisation is kept only when its closed length is shorter.
        False realises every cell on its own.  (Joining the lanes of cells
        stacked in y across the crack dilation between them, as a lawnmower
        would, was tried and never paid on the Table I maps: crossing the
        dilation costs more than the hops it saves.)

    Returns
    -------
    Chain
        Every cell's lanes and every crack edge exactly once, with the
        variant choices that minimise the total joint length.
    """
    entries: list[tuple[int, tuple[int, int], dict]] = []  # (tour index, (u, v), data)
    transit_at: list[int] = []
    for t, (u, v, key) in enumerate(tour):
        data = sim[u][v][key]
        if data["kind"] == TRANSIT or not has_work(data, decomposition):
            # A cell whose lanes were shared away is only passed through.
            transit_at.append(t)
            continue
        entries.append((t, (u, v), data))
    singles = [[e] for e in entries]
    plain = _realise_groups(singles, transit_at, sim, decomposition, crack_graph, workspace,
                            cache, as_traversed, polish)
    best = plain
    runs = _cell_runs(entries, decomposition, cache) if merge_cells else singles
    if len(runs) < len(singles):
        merged = _realise_groups(runs, transit_at, sim, decomposition, crack_graph, workspace,
                                 cache, as_traversed, polish)
        # Merging constrains the variants of a run; keep it only where it pays.
        if merged.length < plain.length - 1e-9:
            best = merged
    if not polish:
        return best
    if cache is None:
        return polish_works(best, workspace)
    # Different tours often realise to the same chain (HCMR's nine on U100: seven).
    memo = ("polish", best.signature())
    if memo not in cache:
        cache[memo] = polish_works(best, workspace)
    return cache[memo]


def _realise_groups(groups: list[list[tuple[int, tuple[int, int], dict]]], transit_at: list[int],
                    sim: nx.MultiGraph, decomposition: Decomposition, crack_graph: CrackGraph,
                    workspace: Polygon | None, cache: dict | None, as_traversed: bool,
                    polish: bool = False) -> Chain:
    """The chain of work items (a group of several cells: one merged sweep if it pays)."""
    items: list[list[_Variant]] = []
    position: list[int] = []  # tour index of the last edge of each work item
    for group in groups:
        run = (_run_variants([e[2] for e in group], decomposition, workspace, cache)
               if len(group) > 1 else None)
        if run is not None:
            items.append(run)
            position.append(group[-1][0])
            continue
        for e in group:
            cands = item_variants(e[2], decomposition=decomposition,
                                  crack_graph=crack_graph, cache=cache)
            if as_traversed:
                cands = [_as_traversed(cands, e[1], e[2], decomposition, crack_graph, sim)]
            items.append(cands)
            position.append(e[0])
    if not items:
        raise ValueError("the tour has no cell or crack edge")
    # Item i's joint gap runs (cyclically) from its tour position to the next item's.
    transit_after = [False] * len(items)
    for t in transit_at:
        i = int(np.searchsorted(position, t)) - 1  # -1: before the first item, i.e. the last gap
        transit_after[i] = True
    choice = _best_variants(items)
    if polish and 3 < len(items) <= MAX_ITEMS:
        order = or_opt_items(items, choice)
        if order != list(range(len(items))):
            succ = {k: order[(i + 1) % len(order)] for i, k in enumerate(order)}
            # A transit joint stays one only where its two items are still neighbours.
            transit_after = [transit_after[k] and succ[k] == (k + 1) % len(items) for k in order]
            items = [items[k] for k in order]
            choice = _best_variants(items)
    works: list[Segment] = []
    joints: list[Segment] = []
    kinds: list[str] = []
    m = len(items)
    convex = workspace is None or workspace.equals(workspace.convex_hull)
    for i, (cands, c) in enumerate(zip(items, choice, strict=True)):
        var = cands[c]
        for w, h in zip(var.works, (*var.hops, None), strict=True):
            works.append(w)
            if h is not None:
                joints.append(h)
                kinds.append(HOP)
        nxt = items[(i + 1) % m][choice[(i + 1) % m]]
        kind = TRANSIT_JOINT if transit_after[i] else CONNECTION
        path = (np.vstack([var.end, nxt.start]) if convex
                else free_path(var.end, nxt.start, workspace))
        joints.append(Segment(Mode.TRANSIT, path))
        kinds.append(kind)
    return Chain(tuple(works), tuple(joints), tuple(kinds))


def _as_traversed(cands: list[_Variant], uv: tuple[int, int], data: dict,
                  decomposition: Decomposition, crack_graph: CrackGraph, sim: nx.MultiGraph
                  ) -> _Variant:
    """The variant a tour yields unregulated: its traversal direction, fixed start corner."""
    u, _ = uv
    if data["kind"] == CELL:
        cell = decomposition.cells[data["cell"]]
        rightwards = u == cell.left
        first = cell.lanes[0] if rightwards else cell.lanes[-1]
        fitting = [c for c in cands if np.array_equal(c.start, first[0])
                   and c.works[0].xy[0, 0] == first[0, 0]
                   and (len(cell.lanes) == 1
                        or (c.works[-1].xy[0, 0] > c.works[0].xy[0, 0]) == rightwards)]
        return min(fitting or cands, key=lambda c: c.inner)
    e = crack_graph.edges[data["crack"]]
    pos_u = sim.nodes[u]["pos"]
    forward = np.linalg.norm(crack_graph.nodes[e.u] - pos_u) <= np.linalg.norm(
        crack_graph.nodes[e.v] - pos_u)
    return cands[0] if forward else cands[1]


def _adjacent(a: Cell, b: Cell, cache: dict | None) -> bool:
    """True when cells a and b share a piece of a critical slice (not just a point)."""
    key = ("adjacent", a.id, b.id)
    if cache is not None and key in cache:
        return bool(cache[key])
    shared = a.polygon.boundary.intersection(b.polygon.boundary).length > 1e-6
    if cache is not None:
        cache[key] = shared
    return shared


def _cell_runs(entries: list[tuple[int, tuple[int, int], dict]], decomposition: Decomposition,
               cache: dict | None) -> list[list[tuple[int, tuple[int, int], dict]]]:
    """Group consecutive tour edges into runs of x-adjacent cells swept one way."""
    groups: list[list[tuple[int, tuple[int, int], dict]]] = []
    direction = 0  # +1 rightwards, -1 leftwards, 0 no run yet
    for entry in entries:
        t, (u, v), data = entry
        if groups:
            pt, (pu, pv), pdata = groups[-1][-1]
            step = 0
            if (data["kind"] == CELL and pdata["kind"] == CELL and t == pt + 1 and pv == u):
                a = decomposition.cells[pdata["cell"]]
                b = decomposition.cells[data["cell"]]
                if a.right == pv == b.left and _adjacent(a, b, cache):
                    step = 1
                elif a.left == pv == b.right and _adjacent(a, b, cache):
                    step = -1
            if step and (direction in (0, step)):
                groups[-1].append(entry)
                direction = step
                continue
        groups.append([entry])
        direction = 0
    return groups


def _other_footprints(decomposition: Decomposition, exclude: set[int], near: Any,
                      cache: dict | None) -> Any:
    """Union of the r-footprints of the lanes of cells not in ``exclude`` that meet ``near``."""
    key = ("footprints",)
    if cache is not None and key in cache:
        geoms, owner, tree = cache[key]
    else:
        r = float(decomposition.r)
        pairs = [(c.id, footprint(ln, r))
                 for c in decomposition.cells for ln in c.lanes]
        owner = [p[0] for p in pairs]
        geoms = [p[1] for p in pairs]
        tree = STRtree(geoms)
        if cache is not None:
            cache[key] = (geoms, owner, tree)
    hits = [int(i) for i in tree.query(near) if owner[int(i)] not in exclude]
    return union_all([geoms[i] for i in hits])


def _run_variants(datas: list[dict], decomposition: Decomposition, workspace: Polygon | None,
                  cache: dict | None) -> list[_Variant] | None:
    """Variants of one sweep over the union of a run of cells.

    None when merging does not pay (no shorter lanes) or is not safe (the
    union's lanes would miss part of A_w that the cells' own lanes covered,
    which other cells may rely on since lanes are shared).
    """
    ids = tuple(sorted(d["cell"] for d in datas))
    key = ("run", ids, datas[0]["id"])  # the lanes are labelled with the first edge id
    if cache is not None and key in cache:
        return cache[key]
    cells = [decomposition.cells[i] for i in ids]
    merged = union_all([c.polygon for c in cells])
    out: list[_Variant] | None = None
    if decomposition.layout == SITE:
        # The cells' lanes already belong to one family: the run sweeps them
        # in x order, joined by hops inside the union instead of connections.
        if merged.geom_type == "Polygon" and any(c.lanes for c in cells):
            lanes = tuple(sorted((ln for c in cells for ln in c.lanes),
                                 key=lambda ln: float(ln[0, 0])))
            pseudo = Cell(id=cells[0].id, polygon=merged, left=cells[0].left,
                          right=cells[-1].right, lanes=lanes)
            out = _cell_variants(pseudo, datas[0]["id"])
    elif merged.geom_type == "Polygon":
        r = float(decomposition.r)
        lanes = cell_lanes(merged, r=r)
        if workspace is not None:
            lanes = clip_lanes(workspace, lanes)
        old = union_all([footprint(ln, r) for c in cells for ln in c.lanes])
        new = union_all([footprint(ln, r) for ln in lanes])
        # What only these cells' lanes covered (neighbours may lean on them).
        others = _other_footprints(decomposition, set(ids), old, cache)
        lost = old.intersection(decomposition.free).difference(others).difference(new).area
        own_length = sum(float(ln[1, 1] - ln[0, 1]) for c in cells for ln in c.lanes)
        run_length = sum(float(ln[1, 1] - ln[0, 1]) for ln in lanes)
        if lost <= 1e-7 * old.area and run_length < own_length:
            first = cells[0]
            pseudo = Cell(id=first.id, polygon=merged, left=first.left, right=cells[-1].right,
                          lanes=lanes)
            out = _cell_variants(pseudo, datas[0]["id"])
    if cache is not None:
        cache[key] = out
    return out


def _best_variants(items: list[list[_Variant]]) -> list[int]:
    """Exact cyclic Viterbi: variant per item minimising the closed trajectory's length.

    The cost of a choice is the sum of the joints between items plus each
    item's inner hops (which differ between a cell's start corners).  The
    variants are flattened into arrays for :func:`_viterbi`.
    """
    flat = [v for it in items for v in it]
    off = np.zeros(len(items) + 1, dtype=np.int64)
    off[1:] = np.cumsum([len(it) for it in items])
    starts = np.array([v.start for v in flat], dtype=float).reshape(-1, 2)
    ends = np.array([v.end for v in flat], dtype=float).reshape(-1, 2)
    inner = np.array([v.inner for v in flat], dtype=float)
    return _viterbi(starts, ends, inner, off).tolist()


@numba.njit(cache=True)
def _viterbi(S: np.ndarray, E: np.ndarray, inner: np.ndarray, off: np.ndarray) -> np.ndarray:
    """:func:`_best_variants` on item k's variants at rows ``off[k]:off[k + 1]``.

    For each start variant of the first item, a forward pass keeps the least
    cost of reaching each variant of the next item (ties: the lowest index,
    as ``np.argmin``), closed back to that start; the best closed total
    (better by more than 1e-12 m) wins.  The arithmetic is numpy's
    elementwise ``(cost + sqrt(dx * dx + dy * dy)) + inner``.
    """
    m = off.shape[0] - 1
    width = 0
    for k in range(m):
        width = max(width, off[k + 1] - off[k])
    back = np.zeros((m, width), dtype=np.int64)
    cost = np.empty(width)
    new = np.empty(width)
    best_total = np.inf
    best = np.zeros(m, dtype=np.int64)
    n0 = off[1] - off[0]
    for s0 in range(n0):
        for i in range(n0):
            cost[i] = np.inf
        cost[s0] = inner[s0]
        for k in range(1, m):
            lo_p, n_p = off[k - 1], off[k] - off[k - 1]
            lo, n = off[k], off[k + 1] - off[k]
            for j in range(n):
                arg, low = 0, np.inf
                for i in range(n_p):
                    dx = E[lo_p + i, 0] - S[lo + j, 0]
                    dy = E[lo_p + i, 1] - S[lo + j, 1]
                    t = (cost[i] + np.sqrt(dx * dx + dy * dy)) + inner[lo + j]
                    if i == 0 or t < low:
                        arg, low = i, t
                back[k, j] = arg
                new[j] = low
            for j in range(n):
                cost[j] = new[j]
        lo_l, n_l = off[m - 1], off[m] - off[m - 1]
        last, low = 0, np.inf
        for i in range(n_l):
            dx = E[lo_l + i, 0] - S[s0, 0]
            dy = E[lo_l + i, 1] - S[s0, 1]
            t = cost[i] + np.sqrt(dx * dx + dy * dy)
            if i == 0 or t < low:
                last, low = i, t
        if low < best_total - 1e-12:
            best_total = low
            best[m - 1] = last
            for k in range(m - 1, 0, -1):
                best[k - 1] = back[k, best[k]]
    return best
