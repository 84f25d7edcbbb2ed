"""Pixel-level kernels of raster crack extraction (DESIGN stage 1).

- :func:`label_runs`: 8-connected components of a boolean mask by runs (a
  row-by-row union-find over the runs of crack pixels, numba): their number
  and bounding boxes, optionally the label image, in one pass over the mask
  and memory proportional to the number of runs;
- :func:`skeleton_graph`: the 8-connected pixel graph of a skeleton given as
  sorted raveled pixel indices, with junction clusters reduced to their
  minimum spanning tree.  It is the graph of
  :func:`skan.csr.skeleton_to_csgraph` (same node numbering, raster order;
  same sorted neighbour lists; the same :func:`scipy.sparse.csgraph.minimum_spanning_tree`
  over the junction pixels), built from the pixel list alone, so it needs no
  image-sized index array and works on skeletons stitched from tiles.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numba
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

__all__ = ["Components", "components", "label_runs", "skeleton_graph"]

# Neighbour offsets (drow, dcol) in ascending raveled order.
_OFFSETS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)],
                    dtype=np.int64)


@numba.njit(cache=True)
def _find(parent: np.ndarray, x: int) -> int:  # pragma: no cover
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@numba.njit(cache=True)
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray
                                     ]:  # pragma: no cover
    """Runs of True per row: row, first col, end col (half-open), and row offsets."""
    h, w = mask.shape
    n = 0
    for r in range(h):
        prev = False
        for c in range(w):
            cur = mask[r, c]
            if cur and not prev:
                n += 1
            prev = cur
    run_r = np.empty(n, np.int64)
    run_c0 = np.empty(n, np.int64)
    run_c1 = np.empty(n, np.int64)
    row_start = np.empty(h + 1, np.int64)
    k = 0
    for r in range(h):
        row_start[r] = k
        prev = False
        for c in range(w):
            cur = mask[r, c]
            if cur and not prev:
                run_r[k] = r
                run_c0[k] = c
            elif prev and not cur:
                run_c1[k] = c
                k += 1
            prev = cur
        if prev:
            run_c1[k] = w
            k += 1
    row_start[h] = k
    return run_r, run_c0, run_c1, row_start


@numba.njit(cache=True)
def _label_runs(mask: np.ndarray, labels: np.ndarray, want_labels: bool
                ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
                           ]:  # pragma: no cover
    """Components of ``mask`` by runs: their number, boxes (n, 4) = (r0, r1, c0, c1),
    half-open, and the runs (row, col0, col1) with their component."""
    h, w = mask.shape
    run_r, run_c0, run_c1, row_start = _runs(mask)
    n_runs = len(run_r)
    parent = np.arange(n_runs)
    for r in range(1, h):
        p = row_start[r - 1]
        prev_hi = row_start[r]
        for k in range(row_start[r], row_start[r + 1]):
            c0 = run_c0[k]
            c1 = run_c1[k]
            # Previous-row runs touching [c0 - 1, c1] (8-connectivity).
            while p < prev_hi and run_c1[p] < c0:
                p += 1
            q = p
            while q < prev_hi and run_c0[q] <= c1:
                a = _find(parent, q)
                b = _find(parent, k)
                if a < b:
                    parent[b] = a
                elif b < a:
                    parent[a] = b
                q += 1
    comp = np.full(n_runs, -1, np.int64)
    n = 0
    for k in range(n_runs):
        root = _find(parent, k)
        if comp[root] < 0:
            comp[root] = n
            n += 1
        comp[k] = comp[root]
    boxes = np.empty((n, 4), np.int64)
    boxes[:, 0] = h
    boxes[:, 1] = 0
    boxes[:, 2] = w
    boxes[:, 3] = 0
    for k in range(n_runs):
        i = comp[k]
        boxes[i, 0] = min(boxes[i, 0], run_r[k])
        boxes[i, 1] = max(boxes[i, 1], run_r[k] + 1)
        boxes[i, 2] = min(boxes[i, 2], run_c0[k])
        boxes[i, 3] = max(boxes[i, 3], run_c1[k])
        if want_labels:
            for cc in range(run_c0[k], run_c1[k]):
                labels[run_r[k], cc] = i + 1
    return n, boxes, comp, run_r, run_c0, run_c1


@numba.njit(cache=True)
def _fill(crop: np.ndarray, run_r: np.ndarray, run_c0: np.ndarray, run_c1: np.ndarray,
          order: np.ndarray, lo: int, hi: int, r0: int, c0: int) -> None:  # pragma: no cover
    for t in range(lo, hi):
        k = order[t]
        for c in range(run_c0[k], run_c1[k]):
            crop[run_r[k] - r0, c - c0] = True


@dataclass(frozen=True)
class Components:
    """The 8-connected components of a mask, as runs of crack pixels.

    Attributes
    ----------
    n : int
        Number of components.
    boxes : (n, 4) int array [px]
        Half-open bounding boxes ``(row0, row1, col0, col1)``.
    runs : (m, 3) int array [px]
        ``(row, col0, col1)`` of every run of crack pixels (half-open).
    comp : (m,) int array
        Component of every run.
    """

    n: int
    boxes: np.ndarray
    runs: np.ndarray
    comp: np.ndarray

    def crops(self) -> Iterator[tuple[int, int, np.ndarray]]:
        """``(row0, col0, crop)`` per component: its box with only its own pixels set."""
        order = np.argsort(self.comp, kind="stable")
        ends = np.searchsorted(self.comp[order], np.arange(self.n + 1))
        rr, c0s, c1s = (np.ascontiguousarray(self.runs[:, i]) for i in range(3))
        for k in range(self.n):
            r0, r1, c0, c1 = (int(v) for v in self.boxes[k])
            crop = np.zeros((r1 - r0, c1 - c0), dtype=bool)
            _fill(crop, rr, c0s, c1s, order, int(ends[k]), int(ends[k + 1]), r0, c0)
            yield r0, c0, crop


def components(mask: np.ndarray) -> Components:
    """The 8-connected components of a bool or uint8 mask (H, W) (non-zero = crack)."""
    n, boxes, comp, run_r, run_c0, run_c1 = _label_runs(mask, np.zeros((0, 0), np.int32), False)
    return Components(n=int(n), boxes=boxes, runs=np.column_stack((run_r, run_c0, run_c1)),
                      comp=comp)


def label_runs(mask: np.ndarray, *, labels: bool = False
               ) -> tuple[int, np.ndarray, np.ndarray | None]:
    """8-connected components of a boolean mask (H, W).

    Returns
    -------
    n : int
        Number of components (as :func:`scipy.ndimage.label` with a 3 x 3
        structure counts them).
    boxes : (n, 4) int array [px]
        Half-open bounding boxes ``(row0, row1, col0, col1)``, components
        numbered in raster order of their first pixel.
    label_image : (H, W) int32 array or None
        ``1 + component`` on crack pixels, 0 elsewhere (only with ``labels``).

    Examples
    --------
    >>> m = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 0, 0]], dtype=bool)
    >>> n, boxes, _ = label_runs(m)
    >>> n, boxes.tolist()
    (2, [[0, 2, 0, 2], [0, 2, 3, 4]])
    """
    if mask.dtype not in (np.bool_, np.uint8):
        mask = np.asarray(mask, dtype=bool)
    out = np.zeros(mask.shape if labels else (0, 0), dtype=np.int32)
    n, boxes = _label_runs(mask, out, labels)[:2]
    return int(n), boxes, (out if labels else None)


def skeleton_graph(lin: np.ndarray, shape: tuple[int, int]) -> sparse.csr_matrix:
    """The pixel graph of a skeleton, junction clusters reduced to their MST.

    Parameters
    ----------
    lin : (n,) int array
        Strictly increasing raveled indices ``row * W + col`` of the skeleton
        pixels; node ``i`` of the graph is pixel ``lin[i]``.
    shape : (H, W)
        The image's shape.

    Returns
    -------
    scipy.sparse.csr_matrix, (n, n)
        Symmetric, weights 1 (side neighbours) and sqrt(2) (diagonal), sorted
        indices; equal to :func:`skan.csr.skeleton_to_csgraph`'s graph.
    """
    lin = np.asarray(lin, dtype=np.int64)
    n = len(lin)
    width = int(shape[1])
    rows, cols = np.divmod(lin, width)
    nb_r = rows[:, None] + _OFFSETS[None, :, 0]
    nb_c = cols[:, None] + _OFFSETS[None, :, 1]
    inside = (nb_r >= 0) & (nb_r < shape[0]) & (nb_c >= 0) & (nb_c < width)
    target = nb_r * width + nb_c
    pos = np.searchsorted(lin, target)
    pos_c = np.minimum(pos, max(n - 1, 0))
    hit = inside & (lin[pos_c] == target) if n else inside
    counts = hit.sum(axis=1)
    indptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    indices = pos_c[hit]
    diag = (_OFFSETS[:, 0] != 0) & (_OFFSETS[:, 1] != 0)
    data = np.where(np.broadcast_to(diag, hit.shape)[hit], math.sqrt(2.0), 1.0)
    graph = sparse.csr_matrix((data, indices, indptr), shape=(n, n))
    return _mst_junctions(graph, counts)


def _mst_junctions(graph: sparse.csr_matrix, degree: np.ndarray) -> sparse.csr_matrix:
    """Drop the edges among junction pixels (degree >= 3) outside their MST."""
    junction = degree >= 3
    src = np.repeat(np.arange(graph.shape[0]), np.diff(graph.indptr))
    jj = junction[src] & junction[graph.indices]
    if not jj.any():
        return graph
    sub = sparse.csr_matrix((graph.data[jj], (src[jj], graph.indices[jj])), shape=graph.shape)
    mst = csgraph.minimum_spanning_tree(sub)
    tree = (mst + mst.T).tocoo()
    n = graph.shape[0]
    keep_pairs = np.unique(tree.row.astype(np.int64) * n + tree.col)
    key = src[jj].astype(np.int64) * n + graph.indices[jj]
    drop = np.zeros(len(graph.indices), dtype=bool)
    drop[np.flatnonzero(jj)[~np.isin(key, keep_pairs)]] = True
    if not drop.any():
        return graph
    keep = ~drop
    counts = np.bincount(src[keep], minlength=n)
    indptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    return sparse.csr_matrix((graph.data[keep], graph.indices[keep], indptr), shape=graph.shape)
