"""Eulerian tours of G_sim.

:func:`scc_tour` is the unregulated tour of the predecessor method SCC (the
paper's ref. [9]): Hierholzer's algorithm from the leftmost vertex, taking
edges in the graph's (deterministic) insertion order.
"""

from __future__ import annotations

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
