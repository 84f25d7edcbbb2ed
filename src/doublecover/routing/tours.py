"""Eulerian tours of G_sim.

:func:`scc_tour` is the unregulated tour of the predecessor method SCC (the
paper's ref. [9]): Hierholzer's algorithm from the leftmost vertex, taking
edges in the graph's (deterministic) insertion order.
"""

from __future__ import annotations

from collections.abc import Iterator

import networkx as nx
import numpy as np


def start_vertex(sim: nx.MultiGraph) -> int:
    """The leftmost vertex of G_sim (lowest x, then lowest y, then id)."""
    return min(sim.nodes, key=lambda n: (float(sim.nodes[n]["pos"][0]),
                                         float(sim.nodes[n]["pos"][1]), n))


def scc_tour(sim: nx.MultiGraph, *, source: int | None = None) -> list[tuple[int, int, int]]:
    """An Eulerian circuit of ``sim`` by Hierholzer's algorithm, as (u, v, key) triples."""
    src = start_vertex(sim) if source is None else source
    return [(int(u), int(v), int(k)) for u, v, k in nx.eulerian_circuit(sim, source=src, keys=True)]


def random_tour(sim: nx.MultiGraph, rng: np.random.Generator) -> list[tuple[int, int, int]]:
    """A uniformly shuffled Hierholzer circuit (edge order randomised), for tests and baselines."""
    order = list(sim.edges(keys=True, data=True))
    perm = rng.permutation(len(order))
    g = nx.MultiGraph()
    g.add_nodes_from(sim.nodes(data=True))
    keymap = {}
    for i in perm:
        u, v, k, d = order[i]
        nk = g.add_edge(u, v, **d)
        keymap[(u, v, nk)] = k
        keymap[(v, u, nk)] = k
    src = int(rng.choice(sorted(g.nodes)))
    return [(int(u), int(v), int(keymap[(u, v, k)]))
            for u, v, k in nx.eulerian_circuit(g, source=src, keys=True)]


def eulerian_circuits(sim: nx.MultiGraph, *, limit: int | None = None
                      ) -> Iterator[list[tuple[int, int, int]]]:
    """Every Eulerian circuit of ``sim`` once, up to rotation and reversal.

    The circuits are enumerated by depth-first search with the first edge
    fixed (the edge with the smallest ``id``, driven from its stored ``u`` to
    ``v``): every closed Eulerian walk has exactly one rotation starting with
    that edge in that direction among it and its reversal.  For tests on
    small graphs (the count grows combinatorially, paper III-A).

    Parameters
    ----------
    sim : networkx.MultiGraph
        A connected Eulerian multigraph.
    limit : int, optional
        Stop after this many circuits.

    Yields
    ------
    list of (u, v, key)

    Examples
    --------
    Two pairs of parallel edges in a row (a "double path") have two:

    >>> g = nx.MultiGraph()
    >>> for i, (u, v) in enumerate([(0, 1), (0, 1), (1, 2), (1, 2)]):
    ...     _ = g.add_edge(u, v, id=i)
    >>> len(list(eulerian_circuits(g)))
    2
    """
    rows = sorted(sim.edges(keys=True, data=True), key=lambda t: t[3]["id"])
    if not rows:
        return
    n = len(rows)
    ends = [(int(u), int(v), int(k)) for u, v, k, _ in rows]
    inc: dict[int, list[int]] = {}
    for i, (u, v, _) in enumerate(ends):
        inc.setdefault(u, []).append(i)
        if v != u:
            inc.setdefault(v, []).append(i)
    used = [False] * n
    used[0] = True
    u0, v0, k0 = ends[0]
    path: list[tuple[int, int, int]] = [(u0, v0, k0)]
    taken: list[int] = [0]
    count = 0
    # Iterative DFS: stack of (vertex, next position in its incidence list).
    stack: list[list[int]] = [[v0, 0]]
    while stack:
        top = stack[-1]
        node = top[0]
        if len(path) == n:
            if node == u0:
                yield list(path)
                count += 1
                if limit is not None and count >= limit:
                    return
        else:
            edges = inc[node]
            pos = top[1]
            while pos < len(edges) and used[edges[pos]]:
                pos += 1
            if pos < len(edges):
                top[1] = pos + 1
                i = edges[pos]
                used[i] = True
                u, v, k = ends[i]
                nxt = v if node == u else u
                path.append((node, nxt, k))
                taken.append(i)
                stack.append([nxt, 0])
                continue
        stack.pop()
        if len(taken) > 1:
            used[taken.pop()] = False
            path.pop()
        else:
            return
