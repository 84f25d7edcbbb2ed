"""Step 3 of the lawnmower: a strip's crack edges as the fewest crack trails."""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx

from doublecover.graphs import CRACK, match_odd_vertices
from doublecover.routing import PlanningProblem
from doublecover.routing.lawnmower.pieces import Piece
from doublecover.trajectory import Mode, Segment

__all__ = ["crack_trails"]


def crack_trails(problem: PlanningProblem, edges: Sequence[int]) -> list[Piece]:
    """The crack edges ``edges`` (indices into G_c) as the fewest trails.

    Odd-degree vertices are paired by a minimum-weight perfect matching on
    free-path lengths; each component's Euler circuit of the crack edges plus
    the matched pairs is cut at those pairs.  A component without odd
    vertices is one closed trail.  Every edge appears in exactly one trail,
    once, as its service segment (``edge`` = its G_sim id).
    """
    if not edges:
        return []
    cg = problem.crack_graph
    sim_id = _sim_crack_ids(problem)
    g = nx.MultiGraph()
    for k in edges:
        e = cg.edges[k]
        for n in (e.u, e.v):
            g.add_node(n, pos=cg.nodes[n])
        g.add_edge(e.u, e.v, key=k, kind=CRACK)
    for i, (u, v, _) in enumerate(match_odd_vertices(g, problem.workspace)):
        g.add_edge(u, v, key=-1 - i, kind="transit")
    out: list[Piece] = []
    for comp in sorted((sorted(c) for c in nx.connected_components(g)), key=lambda c: c[0]):
        circuit = list(nx.eulerian_circuit(g.subgraph(comp), source=comp[0], keys=True))
        cuts = [i for i, (_, _, k) in enumerate(circuit) if k < 0]
        if cuts:
            circuit = circuit[cuts[0] + 1:] + circuit[:cuts[0] + 1]
        trail: list[Segment] = []
        for u, v, k in circuit:
            if k < 0:
                if trail:
                    out.append(Piece(tuple(trail)))
                trail = []
                continue
            e = cg.edges[k]
            seg = Segment(Mode.SERVICE, cg.nodes[[e.u, e.v]], crack=e.crack, edge=sim_id[k])
            trail.append(seg if (u, v) == (e.u, e.v) else seg.reversed())
        if trail:
            out.append(Piece(tuple(trail), closed=not cuts))
    return out


def _sim_crack_ids(problem: PlanningProblem) -> dict[int, int]:
    key = "lawnmower:sim_crack_ids"
    if key not in problem.cache:
        problem.cache[key] = {d["crack"]: d["id"] for _, _, d in
                              problem.graphs.sim.edges(data=True) if d["kind"] == CRACK}
    return problem.cache[key]
