"""Tracing a crack skeleton's pixel graph into crack paths (DESIGN stage 1).

Steps 3 and 4 of :mod:`doublecover.cracks.raster`: the paths between
junctions and ends of the 8-connected pixel graph, junction clusters where
skeleton lines cross contracted to one junction, then short spurs and
fragments pruned.  Paths are lists of pixel indices into ``pix``, an
``(n, 2)`` float array of (row, col) pixel positions.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numba
import numpy as np

__all__ = ["contract_junction_clusters", "prune_spurs", "trace_paths"]


def trace_paths(indptr: np.ndarray, indices: np.ndarray, n: int) -> list[list[int]]:
    """Paths of a pixel graph between nodes of degree != 2, then isolated cycles.

    Paths start at the nodes of degree != 2 in index order, along each of
    their untraced edges in neighbour order, then at the first untraced
    neighbour of each degree-2 node (cycles); a walk stops at a node of
    degree != 2, back at its start, or at an edge already traced.
    """
    nodes, starts = _trace_kernel(np.asarray(indptr, dtype=np.int64),
                                  np.asarray(indices, dtype=np.int64), n)
    flat = nodes.tolist()
    bounds = starts.tolist()
    return [flat[bounds[k]:bounds[k + 1]] for k in range(len(bounds) - 1)]


@numba.njit(cache=True)
def _slot(indptr: np.ndarray, indices: np.ndarray, u: int, v: int) -> int:  # pragma: no cover
    for k in range(indptr[u], indptr[u + 1]):
        if indices[k] == v:
            return k
    return -1


@numba.njit(cache=True)
def _trace_kernel(indptr: np.ndarray, indices: np.ndarray, n: int
                  ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """All paths as one node array and path offsets (``starts[k]:starts[k + 1]``)."""
    nnz = indptr[n]
    seen = np.zeros(nnz, dtype=np.bool_)
    nodes = np.empty(nnz + n + 1, dtype=np.int64)
    starts = np.empty(nnz + 2, dtype=np.int64)
    n_nodes = 0
    n_paths = 0
    for phase in range(2):
        for node in range(n):
            deg = indptr[node + 1] - indptr[node]
            if (phase == 0) == (deg == 2):
                continue
            last = indptr[node + 1] if phase == 0 else indptr[node] + 1
            for k0 in range(indptr[node], last):
                if seen[k0]:
                    continue
                starts[n_paths] = n_nodes
                n_paths += 1
                prev = node
                cur = indices[k0]
                seen[k0] = True
                seen[_slot(indptr, indices, cur, prev)] = True
                nodes[n_nodes] = node
                n_nodes += 1
                while True:
                    nodes[n_nodes] = cur
                    n_nodes += 1
                    if indptr[cur + 1] - indptr[cur] != 2 or cur == node:
                        break
                    a = indices[indptr[cur]]
                    b = indices[indptr[cur] + 1]
                    step = b if a == prev else a
                    k = _slot(indptr, indices, cur, step)
                    if seen[k]:
                        break
                    seen[k] = True
                    seen[_slot(indptr, indices, step, cur)] = True
                    prev = cur
                    cur = step
    starts[n_paths] = n_nodes
    return nodes[:n_nodes], starts[:n_paths + 1]


def contract_junction_clusters(paths: list[list[int]], pix: np.ndarray,
                                max_px: float = 3.0) -> tuple[list[list[int]], np.ndarray]:
    """Merge junctions joined by paths of at most ``max_px`` px into one node.

    Where two skeleton lines cross, the 8-connected skeleton has a small
    cluster of junction pixels linked by 1-2 px paths; one crossing should
    be one junction (at the cluster's centroid), not several.
    """
    deg: dict[int, int] = {}
    for p in paths:
        for end in (p[0], p[-1]):
            deg[end] = deg.get(end, 0) + 1
    parent: dict[int, int] = {}
    find = _finder(parent)

    short = [deg[p[0]] >= 3 and deg[p[-1]] >= 3 and _path_length(pix, p) <= max_px
             for p in paths]
    for p, sh in zip(paths, short, strict=True):
        if sh:
            parent[find(p[0])] = find(p[-1])
    members: dict[int, list[int]] = {}
    for node in list(parent):
        members.setdefault(find(node), []).append(node)
    # Directions from each cluster's centroid to the paths leaving it; a
    # cluster is contracted only if no two of them coincide (which would make
    # two cracks overlap along a pixel-long segment) and no pixel-scale loop
    # would be left behind.
    leaving: dict[int, list[np.ndarray]] = {}
    loops: set[int] = set()
    for p, sh in zip(paths, short, strict=True):
        if sh:
            continue
        r0, r1 = find(p[0]), find(p[-1])
        if len(members.get(r0, ())) > 1:
            leaving.setdefault(r0, []).append(pix[p[1]])
        if len(members.get(r1, ())) > 1:
            leaving.setdefault(r1, []).append(pix[p[-2]])
        if r0 == r1 and len(members.get(r0, ())) > 1 and \
                _path_length(pix, p) <= 4 * max_px:
            loops.add(r0)
    new_id: dict[int, int] = {}
    extra: list[np.ndarray] = []
    for root in sorted(members, key=lambda r: min(members[r])):
        group = members[root]
        if len(group) < 2 or root in loops:
            continue
        centre = pix[group].mean(axis=0)
        dirs = np.array(leaving.get(root, [])) - centre
        if len(dirs) and np.any(np.hypot(dirs[:, 0], dirs[:, 1]) < 1e-9):
            continue
        unit = dirs / np.hypot(dirs[:, 0], dirs[:, 1])[:, None] if len(dirs) else dirs
        cos = unit @ unit.T
        np.fill_diagonal(cos, -1.0)
        if len(dirs) and cos.max() > 1.0 - 1e-9:
            continue
        nid = len(pix) + len(extra)
        extra.append(centre)
        for node in group:
            new_id[node] = nid
    if not extra:
        return paths, pix
    out = []
    for p, sh in zip(paths, short, strict=True):
        if sh and p[0] in new_id:
            continue  # inside a contracted cluster
        q = list(p)
        q[0] = new_id.get(q[0], q[0])
        q[-1] = new_id.get(q[-1], q[-1])
        out.append(q)
    return out, np.vstack((pix, np.array(extra)))


def _path_length(pix: np.ndarray, path: list[int]) -> float:
    d = np.diff(pix[path], axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def prune_spurs(paths: list[list[int]], pix: np.ndarray, min_len_px: float) -> list[list[int]]:
    """Remove short spurs and fragments, merging degree-2 chains after each round."""
    paths = [p for p in paths if len(p) >= 2]
    while True:
        deg: dict[int, int] = {}
        for p in paths:
            for end in (p[0], p[-1]):
                deg[end] = deg.get(end, 0) + 1
        lengths = [_path_length(pix, p) for p in paths]
        # Short tip branches, grouped by their junction.
        tips: dict[int, list[int]] = {}
        for k, p in enumerate(paths):
            if lengths[k] >= min_len_px or p[0] == p[-1]:
                continue
            d0, d1 = deg[p[0]], deg[p[-1]]
            if d0 >= 3 and d1 == 1:
                tips.setdefault(p[0], []).append(k)
            elif d1 >= 3 and d0 == 1:
                tips.setdefault(p[-1], []).append(k)
        drop: set[int] = set()
        for junction, ks in tips.items():
            ks = sorted(ks, key=lambda k: (lengths[k], k))
            # Never leave the junction as a free end: keep the longest tips.
            keep = max(0, 2 - (deg[junction] - len(ks)))
            drop.update(ks[:len(ks) - keep])
        merged = _merge_chains([p for k, p in enumerate(paths) if k not in drop])
        if not drop and len(merged) == len(paths):
            break
        paths = merged
    return [p for p in _drop_short_components(paths, pix, min_len_px)]


def _merge_chains(paths: list[list[int]]) -> list[list[int]]:
    """Join paths that meet at a node of degree exactly 2."""
    incident: dict[int, list[int]] = {}
    for k, p in enumerate(paths):
        for end in (p[0], p[-1]):
            incident.setdefault(end, []).append(k)
    used = [False] * len(paths)
    out: list[list[int]] = []

    def extend(chain: list[int]) -> None:
        while True:
            end = chain[-1]
            inc = incident[end]
            if len(inc) != 2 or end == chain[0]:
                return
            others = [k for k in inc if not used[k]]
            if not others:
                return
            k = others[0]
            used[k] = True
            p = paths[k]
            chain.extend(p[1:] if p[0] == end else p[::-1][1:])

    for k, p in enumerate(paths):
        if used[k]:
            continue
        used[k] = True
        chain = list(p)
        extend(chain)
        chain.reverse()
        extend(chain)
        out.append(chain)
    return out


def _finder(parent: dict[int, int]) -> Callable[[int], int]:
    """Union-find root lookup with path halving over ``parent`` (union: ``parent[a] = b``)."""

    def find(x: int) -> int:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    return find


def _drop_short_components(paths: list[list[int]], pix: np.ndarray,
                           min_len_px: float) -> Iterator[list[int]]:
    parent: dict[int, int] = {}
    find = _finder(parent)

    for p in paths:
        ra, rb = find(p[0]), find(p[-1])
        if ra != rb:
            parent[ra] = rb
    total: dict[int, float] = {}
    for p in paths:
        r = find(p[0])
        total[r] = total.get(r, 0.0) + _path_length(pix, p)
    for p in paths:
        if total[find(p[0])] >= min_len_px:
            yield p

