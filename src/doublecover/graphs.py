"""Stage 6: the global graphs G_aug and G_sim (paper III-A, DESIGN stage 6).

G_c (cracks) and G_w (Reeb graph of A_w) are joined: every crack vertex of
V_m that sits at a critical point of its own dilation is *linked* to that
Reeb vertex, and linked pairs are contracted (paper Fig. 2b: crack edge
(n1, n2) becomes (c2, n2)).  Odd-degree vertices are then paired by a
minimum-weight perfect matching on length-weighted free-space distances
(straight lines in a convex workspace, visibility-graph shortest paths
otherwise), and each matched pair gets a ``transit`` edge.  The result is
connected and Eulerian by construction.

Attribute schema (plain ``networkx.MultiGraph``; do not subclass)
------------------------------------------------------------------
Nodes (ints; Reeb vertices are ``0 .. n_w - 1``, crack node ``i`` of G_c is
``n_w + i``):

``pos``
    (2,) float array [m], the vertex position.
``kind``
    ``"reeb"`` or ``"crack"``.

Edges:

``id``
    int, unique within the graph, stable for a given input.
``kind``
    ``"cell"`` (a Reeb cell to sweep), ``"crack"`` (a crack edge to
    service), ``"link"`` (G_aug only: crack vertex to Reeb vertex) or
    ``"transit"`` (a matching edge: travel without work).
``length``
    float [m]: sweep length of a cell, service-path length of a crack edge,
    free-path length of a link or transit edge.
``cell``
    int, index into :attr:`Decomposition.cells` (cell edges only).
``crack``
    int, index into :attr:`CrackGraph.edges` (crack edges only).
``geometry``
    (K, 2) float array [m], nominal geometry from ``pos[u]`` towards
    ``pos[v]`` in the order the edge was added (links and transits: the
    free path; cells: the Reeb edge between the two critical points;
    cracks: the service segment).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import Polygon

from doublecover.cracks.graph import CrackGraph
from doublecover.decomposition import Decomposition
from doublecover.errors import InfeasiblePlanError
from doublecover.freespace import FreeSpace
from doublecover.geometry import distance_matrix

CELL, CRACK, LINK, TRANSIT = "cell", "crack", "link", "transit"


@dataclass(frozen=True)
class GlobalGraphs:
    """G_aug and G_sim for one scenario.

    Attributes
    ----------
    aug : networkx.MultiGraph
        G_c disjoint-union G_w plus link and transit edges.
    sim : networkx.MultiGraph
        G_aug with every link contracted; connected and Eulerian.
    links : tuple of (int, int)
        The contracted (crack node, Reeb node) pairs, G_aug node ids.
    node_of : dict of int to int
        G_aug node -> G_sim node.
    n_reeb : int
        Number of Reeb vertices (G_aug nodes ``0 .. n_reeb - 1``).
    """

    aug: nx.MultiGraph
    sim: nx.MultiGraph
    links: tuple[tuple[int, int], ...]
    node_of: dict[int, int]
    n_reeb: int


def free_path(p: np.ndarray, q: np.ndarray, workspace: Polygon) -> np.ndarray:
    """Shortest path from ``p`` to ``q`` inside ``workspace``, as a (K, 2) polyline [m].

    A straight line when it stays in the workspace (always, for a convex
    one); otherwise the shortest path in the visibility graph of the
    workspace's vertices, built once per workspace
    (:class:`doublecover.freespace.FreeSpace`).

    >>> from shapely.geometry import box
    >>> free_path(np.array([0.0, 0.0]), np.array([1.0, 1.0]), box(0, 0, 2, 2)).tolist()
    [[0.0, 0.0], [1.0, 1.0]]
    """
    return FreeSpace.of(workspace).path(np.asarray(p, dtype=float), np.asarray(q, dtype=float))


def polyline_length(xy: np.ndarray) -> float:
    """Arc length of a (K, 2) polyline [m]."""
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def build_global_graphs(decomposition: Decomposition, crack_graph: CrackGraph, *,
                        workspace: Polygon, r: float) -> GlobalGraphs:
    """Join G_w and G_c into G_aug, contract links into G_sim, make it Eulerian.

    Parameters
    ----------
    decomposition : Decomposition
        Cells and Reeb vertices of A_w.
    crack_graph : CrackGraph
        G_c.
    workspace : shapely.Polygon
        W, for free-space transit paths.
    r : float
        Sensing radius [m]; a critical point of a crack's dilation lies
        about ``r`` from the crack.

    Returns
    -------
    GlobalGraphs
    """
    from doublecover.decomposition import sweep_length

    n_w = len(decomposition.reeb_pos)
    aug = nx.MultiGraph()
    for i, pos in enumerate(decomposition.reeb_pos):
        aug.add_node(i, pos=np.asarray(pos, dtype=float), kind="reeb")
    for i, pos in enumerate(crack_graph.nodes):
        aug.add_node(n_w + i, pos=np.asarray(pos, dtype=float), kind="crack")
    next_id = 0
    for cell in decomposition.cells:
        geom = np.vstack([decomposition.reeb_pos[cell.left], decomposition.reeb_pos[cell.right]])
        aug.add_edge(cell.left, cell.right, id=next_id, kind=CELL, cell=cell.id,
                     length=sweep_length(cell), geometry=geom)
        next_id += 1
    for k, e in enumerate(crack_graph.edges):
        geom = np.vstack([crack_graph.nodes[e.u], crack_graph.nodes[e.v]])
        aug.add_edge(n_w + e.u, n_w + e.v, id=next_id, kind=CRACK, crack=k,
                     length=polyline_length(geom), geometry=geom)
        next_id += 1

    links = _links(decomposition, crack_graph, r=r)
    for c_node, reeb in links:
        geom = np.vstack([aug.nodes[c_node]["pos"], aug.nodes[reeb]["pos"]])
        aug.add_edge(c_node, reeb, id=next_id, kind=LINK, length=polyline_length(geom),
                     geometry=geom)
        next_id += 1

    # Contract links: every G_aug node maps to a G_sim representative.
    uf = nx.utils.UnionFind(list(aug.nodes))
    for c_node, reeb in links:
        uf.union(reeb, c_node)
    node_of: dict[int, int] = {}
    for group in uf.to_sets():
        rep = min(group)  # Reeb ids come first, so a linked group is named by its Reeb vertex
        for n in group:
            node_of[n] = rep
    sim = nx.MultiGraph()
    for n in sorted(set(node_of.values())):
        sim.add_node(n, **aug.nodes[n])
    for u, v, data in sorted(aug.edges(data=True), key=lambda t: t[2]["id"]):
        if data["kind"] != LINK:
            sim.add_edge(node_of[u], node_of[v], **data)
    # Isolated vertices (e.g. a Reeb vertex of nothing) carry no work.
    sim.remove_nodes_from([n for n in list(sim.nodes) if sim.degree(n) == 0])
    if sim.number_of_edges() == 0:
        raise InfeasiblePlanError("nothing to cover: no cells and no crack edges")

    bridges = _connect_components(sim, workspace)
    transits = bridges + match_odd_vertices(sim, workspace, extra=[(u, v) for u, v, _ in bridges])
    for u, v, geom in transits:
        data = dict(id=next_id, kind=TRANSIT, length=polyline_length(geom), geometry=geom)
        sim.add_edge(u, v, **data)
        aug.add_edge(u, v, **data)
        next_id += 1

    if not nx.is_connected(sim) or not nx.is_eulerian(sim):
        raise InfeasiblePlanError("internal error: G_sim is not connected and Eulerian")
    return GlobalGraphs(aug=aug, sim=sim, links=tuple(links), node_of=node_of, n_reeb=n_w)


def _links(decomposition: Decomposition, crack_graph: CrackGraph, *, r: float
           ) -> list[tuple[int, int]]:
    """(crack node, Reeb node) pairs: each crack vertex of V_m and its critical point.

    A Reeb vertex on the boundary of a crack component's dilation (within
    ``r`` of the component, up to a small tolerance) is the critical point
    of that component nearest to some vertex of V_m; each vertex of V_m is
    linked to at most one Reeb vertex (its nearest such), so no two Reeb
    vertices are merged through one crack vertex.  A crack component with no
    critical point on its boundary is linked from its V_m vertex nearest to
    any Reeb vertex, so that the joined graph stays connected where it can.
    """
    n_w = len(decomposition.reeb_pos)
    if n_w == 0 or not crack_graph.edges:
        return []
    gc = nx.Graph()
    gc.add_nodes_from(range(len(crack_graph.nodes)))
    gc.add_edges_from((e.u, e.v) for e in crack_graph.edges)
    reeb = np.asarray(decomposition.reeb_pos, dtype=float)
    reeb_pts = shapely.points(reeb)
    tol = 1e-3 * r + 1e-6
    best: dict[int, tuple[float, int]] = {}  # crack node -> (distance, reeb vertex)
    components = sorted((sorted(c) for c in nx.connected_components(gc)), key=lambda c: c[0])
    for comp in components:
        vm = [n for n in comp if n in crack_graph.endpoints] or comp
        comp_set = set(comp)
        lines = shapely.multilinestrings(
            [crack_graph.nodes[[e.u, e.v]] for e in crack_graph.edges if e.u in comp_set])
        near = np.flatnonzero(shapely.distance(reeb_pts, lines) <= r + tol)
        vm_xy = crack_graph.nodes[vm]
        if len(near) == 0:
            dd = distance_matrix(vm_xy, reeb)
            a, b = np.unravel_index(int(np.argmin(dd)), dd.shape)
            best[vm[int(a)]] = (float(dd[a, b]), int(b))
            continue
        for j in near.tolist():
            d = np.linalg.norm(vm_xy - reeb[j], axis=1)
            i = int(np.argmin(d))
            if vm[i] not in best or d[i] < best[vm[i]][0]:
                best[vm[i]] = (float(d[i]), int(j))
    # One crack node per Reeb vertex as well: keep the nearest.
    by_reeb: dict[int, tuple[float, int]] = {}
    for c_node, (d, j) in best.items():
        if j not in by_reeb or d < by_reeb[j][0]:
            by_reeb[j] = (d, c_node)
    return sorted((n_w + c_node, j) for j, (_, c_node) in by_reeb.items())


def _connect_components(sim: nx.MultiGraph, workspace: Polygon
                        ) -> list[tuple[int, int, np.ndarray]]:
    """Transit edges joining the components of ``sim`` along a minimum spanning tree.

    The tree is over components, weighted by the least distance between their
    vertices: Kruskal on the Delaunay edges between vertices of different
    components (with the vertices of one component joined at no cost), which
    contain a Euclidean minimum spanning tree, so O(n log n) in the vertices.
    """
    comps = [sorted(c) for c in nx.connected_components(sim)]
    if len(comps) <= 1:
        return []
    comps.sort(key=lambda c: c[0])
    nodes = [n for c in comps for n in c]
    label = np.repeat(np.arange(len(comps)), [len(c) for c in comps])
    pts = np.array([sim.nodes[n]["pos"] for n in nodes], dtype=float)
    i, j = spanning_candidates(pts)
    keep = label[i] != label[j]
    i, j = i[keep], j[keep]
    dist = np.linalg.norm(pts[i] - pts[j], axis=1)
    uf = nx.utils.UnionFind(range(len(comps)))
    picked: list[tuple[int, int, int, int]] = []
    for k in np.lexsort((j, i, dist)).tolist():
        a, b = int(label[i[k]]), int(label[j[k]])
        if uf[a] != uf[b]:
            uf.union(a, b)
            u, v = (int(i[k]), int(j[k])) if a < b else (int(j[k]), int(i[k]))
            picked.append((min(a, b), max(a, b), u, v))
            if len(picked) == len(comps) - 1:
                break
    out = []
    for _, _, u, v in sorted(picked):
        out.append((nodes[u], nodes[v], free_path(pts[u], pts[v], workspace)))
    return out


def spanning_candidates(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i < j, among which a Euclidean minimum spanning tree of ``pts`` lies.

    The edges of a Delaunay triangulation, plus zero-length pairs of
    coincident points (each point to the first at its position); points on
    one line (no triangulation) give the pairs consecutive along it.

    >>> i, j = spanning_candidates(np.array([[0.0, 0], [2, 0], [1, 0]]))
    >>> sorted(zip(i.tolist(), j.tolist()))
    [(0, 2), (1, 2)]
    """
    from scipy.spatial import Delaunay, QhullError

    uniq, first, inv = np.unique(pts, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    rep = first  # uniq[k] is pts[first[k]]
    pairs = [np.flatnonzero(rep[inv] != np.arange(len(pts)))]
    dup_i, dup_j = rep[inv[pairs[0]]], pairs[0]
    if len(uniq) < 2:
        a, b = dup_i, dup_j
    else:
        try:
            if len(uniq) < 3:
                raise QhullError("fewer than three points")
            tri = Delaunay(uniq)
            s = tri.simplices
            # Points Qhull left out (within its tolerance of another) join their nearest vertex.
            e = np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]], tri.coplanar[:, [0, 2]]])
        except QhullError:  # collinear: the spanning tree joins neighbours along the line
            axis = uniq[-1] - uniq[0]
            order = np.argsort(uniq @ axis, kind="stable")
            e = np.column_stack([order[:-1], order[1:]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        a = np.concatenate([rep[e[:, 0]], dup_i])
        b = np.concatenate([rep[e[:, 1]], dup_j])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return lo.astype(np.int64), hi.astype(np.int64)


#: Up to this many odd vertices the matching runs on the complete graph.
EXACT_MATCHING_MAX = 80
#: Beyond it, each odd vertex offers only its nearest neighbours.
MATCHING_NEIGHBOURS = 12


def match_odd_vertices(sim: nx.MultiGraph, workspace: Polygon,
                        extra: list[tuple[int, int]] | None = None
                        ) -> list[tuple[int, int, np.ndarray]]:
    """Minimum-weight perfect matching of odd vertices on free-space path lengths.

    With more than :data:`EXACT_MATCHING_MAX` odd vertices in a convex
    workspace the candidate pairs are restricted to each vertex's
    :data:`MATCHING_NEIGHBOURS` nearest (doubling until the matching is
    perfect) and matched by :func:`euclidean_matching`'s sparse blossom.  A
    minimum Euclidean matching uses short pairs, and on random point sets
    the restricted matching equals the complete one (tested).
    """
    degree = dict(sim.degree())
    for u, v in extra or []:
        degree[u] += 1
        degree[v] += 1
    odd = sorted(n for n, d in degree.items() if d % 2 == 1)
    if not odd:
        return []
    convex = workspace.equals(workspace.convex_hull)
    pos = {n: np.asarray(sim.nodes[n]["pos"], dtype=float) for n in odd}
    paths: dict[tuple[int, int], np.ndarray] = {}
    if convex:
        pts = np.array([pos[n] for n in odd])
        matching = euclidean_matching(pts)
        pairs = [(odd[i], odd[j]) for i, j in matching]
    else:
        # Free-path (not Euclidean) distances: around holes and reflex corners.
        space = FreeSpace.of(workspace)
        dist = space.distances(np.array([pos[n] for n in odd]))
        pairs = [(odd[i], odd[j]) for i, j in distance_matching(dist)]
        for pr in pairs:
            lo, hi = min(pr), max(pr)
            paths[(lo, hi)] = space.path(pos[lo], pos[hi])
    out = []
    for u, v in sorted(tuple(sorted(p)) for p in pairs):
        geom = paths.get((u, v))
        if geom is None:
            geom = np.vstack([pos[u], pos[v]])
        out.append((u, v, geom))
    return out


def euclidean_matching(pts: np.ndarray, *, exact_max: int = EXACT_MATCHING_MAX,
                       neighbours: int = MATCHING_NEIGHBOURS) -> list[tuple[int, int]]:
    """Minimum-weight perfect matching of an even number of points by distance.

    Up to ``exact_max`` points: networkx's blossom algorithm on the complete
    graph.  Beyond: the candidate pairs are each point's ``neighbours``
    nearest, and the matching is PyMatching's sparse blossom (C++, near
    linear on such graphs) on that graph, pairing points at least as well as
    the minimum perfect matching of the candidate graph (a pair may be joined
    through other points; its straight segment is no longer than that path).
    networkx's blossom, pure Python and about cubic, took 10 s for 500
    points; PyMatching takes 0.06 s.

    >>> sorted(euclidean_matching(np.array([[0.0, 0], [5, 0], [0.1, 0], [5.1, 0]])))
    [(0, 2), (1, 3)]
    """
    n = len(pts)
    if n % 2:
        raise ValueError("a perfect matching needs an even number of points")
    if n == 0:
        return []
    from scipy.spatial import cKDTree

    pts = np.asarray(pts, dtype=float)
    tree = cKDTree(pts)
    if n <= exact_max:
        dist, idx = tree.query(pts, k=n)
        g = nx.Graph()
        g.add_nodes_from(range(n))
        for i in range(n):
            for d, j in zip(dist[i, 1:], idx[i, 1:], strict=True):
                g.add_edge(i, int(j), weight=float(d))
        matching = nx.min_weight_matching(g, weight="weight")
        return [(int(min(p)), int(max(p))) for p in matching]

    def candidates(k: int) -> tuple[np.ndarray, np.ndarray]:
        _, idx = tree.query(pts, k=k + 1)
        e = _pairs(np.repeat(np.arange(n), k), idx[:, 1:].reshape(-1))
        return e, np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)

    return _sparse_matching(n, min(neighbours, n - 1), candidates)


def distance_matching(dist: np.ndarray, *, exact_max: int = EXACT_MATCHING_MAX,
                      neighbours: int = MATCHING_NEIGHBOURS) -> list[tuple[int, int]]:
    """Minimum-weight perfect matching of points given their distance matrix.

    ``dist`` is symmetric, ``inf`` where two points cannot reach each other
    (such pairs are never matched).  As :func:`euclidean_matching`: the
    complete graph up to ``exact_max`` points, beyond it each point's
    ``neighbours`` nearest by ``dist`` and PyMatching's sparse blossom; a
    pair joined through other points is no worse for a metric such as
    free-path length (the triangle inequality holds), so the matching is as
    good as the candidate graph's.

    >>> d = np.array([[0, 1, 5, 6], [1, 0, 6, 5], [5, 6, 0, 1], [6, 5, 1, 0]], dtype=float)
    >>> sorted(distance_matching(d))
    [(0, 1), (2, 3)]
    """
    n = len(dist)
    if n % 2:
        raise ValueError("a perfect matching needs an even number of points")
    if n == 0:
        return []
    if n <= exact_max:
        return _complete_matching(dist)
    finite = np.where(np.isfinite(dist), dist, np.inf)
    np.fill_diagonal(finite, np.inf)

    def candidates(k: int) -> tuple[np.ndarray, np.ndarray]:
        idx = np.argpartition(finite, k - 1, axis=1)[:, :k]
        i, j = np.repeat(np.arange(n), k), idx.reshape(-1)
        keep = np.isfinite(finite[i, j])
        e = _pairs(i[keep], j[keep])
        return e, dist[e[:, 0], e[:, 1]]

    return _sparse_matching(n, min(neighbours, n - 1), candidates)


def _complete_matching(dist: np.ndarray) -> list[tuple[int, int]]:
    """networkx's blossom on every finite pair of ``dist`` (small point sets)."""
    n = len(dist)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    for i in range(n):
        for j in range(i + 1, n):
            if np.isfinite(dist[i, j]):
                g.add_edge(i, j, weight=float(dist[i, j]))
    matching = nx.min_weight_matching(g, weight="weight")
    return sorted((int(min(p)), int(max(p))) for p in matching)


def _pairs(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Distinct unordered pairs (lower index first) of the index arrays, no loops."""
    e = np.unique(np.column_stack([np.minimum(i, j), np.maximum(i, j)]), axis=0)
    return e[e[:, 0] != e[:, 1]]


def _sparse_matching(n: int, k: int,
                     candidates: Callable[[int], tuple[np.ndarray, np.ndarray]]
                     ) -> list[tuple[int, int]]:
    """Perfect matching on the candidate graph of ``k`` neighbours per point (pairs and
    weights from ``candidates(k)``), doubling ``k`` until one exists."""
    import pymatching
    import scipy.sparse as sp

    while True:
        e, w = candidates(k)
        cols = np.arange(len(e))
        H = sp.csc_matrix((np.ones(2 * len(e), dtype=np.uint8),
                           (e.T.reshape(-1), np.concatenate([cols, cols]))), shape=(n, len(e)))
        matcher = pymatching.Matching.from_check_matrix(H, weights=w)
        try:
            pairs = matcher.decode_to_matched_dets_array(np.ones(n, dtype=np.uint8))
        except ValueError:  # a component of the candidate graph with an odd count
            pairs = np.full((0, 2), -1)
        if (len(pairs) * 2 == n and bool((pairs >= 0).all())) or k >= n - 1:
            return sorted((int(min(p)), int(max(p))) for p in pairs)
        k = min(2 * k, n - 1)


def tour_is_eulerian(sim: nx.MultiGraph, tour: list[tuple[int, int, int]]) -> bool:
    """True when ``tour`` (a list of (u, v, key)) is a closed walk using every edge once."""
    if len(tour) != sim.number_of_edges():
        return False
    seen = set()
    for i, (u, v, k) in enumerate(tour):
        if not sim.has_edge(u, v, k):
            return False
        edge_id = sim[u][v][k]["id"]
        if edge_id in seen:
            return False
        seen.add(edge_id)
        nxt = tour[(i + 1) % len(tour)]
        if v != nxt[0]:
            return False
    return True

