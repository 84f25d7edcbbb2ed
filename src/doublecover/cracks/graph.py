"""The crack graph G_c (paper III-A, DESIGN stage 2).

The crack network is split into branches at junctions and ends (the vertex
set V_m); each branch is replaced by the path with the fewest nodes whose
a-dilation covers it (:func:`doublecover.cracks.simplify.min_node_cover`);
each edge keeps the crack interval b(e) it services.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doublecover.scenario import CrackNetwork


@dataclass(frozen=True)
class CrackEdge:
    """One edge e of G_c.

    Attributes
    ----------
    u, v : int
        End nodes (indices into :attr:`CrackGraph.nodes`).
    crack : (K, 2) float array [m]
        The crack interval b(e), oriented from the ``u`` end to the ``v`` end;
        its first point is ``nodes[u]`` and its last ``nodes[v]``.
    branch : int
        Index of the branch in :attr:`CrackGraph.branches` that holds b(e).
    """

    u: int
    v: int
    crack: np.ndarray
    branch: int


@dataclass(frozen=True)
class CrackGraph:
    """G_c = (V_c, E_c) with each edge's crack interval.

    Attributes
    ----------
    nodes : (n, 2) float array [m]
        Node positions; the robot centre services edge (u, v) along the
        straight segment ``nodes[u] -> nodes[v]``.
    edges : tuple of CrackEdge
    endpoints : frozenset of int
        V_m, the branch ends and junctions.
    branches : tuple of (K, 2) float arrays [m]
        The crack branches between nodes of V_m.
    curvature_violations : tuple of int
        Branches whose curvature exceeds ``kappa_max`` somewhere.
    """

    nodes: np.ndarray
    edges: tuple[CrackEdge, ...]
    endpoints: frozenset[int]
    branches: tuple[np.ndarray, ...]
    curvature_violations: tuple[int, ...] = ()

    @property
    def service_length(self) -> float:
        """Total length of the simplified service path [m]."""
        return float(sum(np.linalg.norm(self.nodes[e.v] - self.nodes[e.u]) for e in self.edges))


def build_crack_graph(cracks: CrackNetwork, *, a: float, kappa_max: float) -> CrackGraph:
    """Split ``cracks`` into branches and simplify each into a-covering edges."""
    raise NotImplementedError  # filled in by the cracks stage
