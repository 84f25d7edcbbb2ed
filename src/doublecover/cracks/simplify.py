"""Optimal min-# polyline simplification under a distance tolerance (Imai-Iri).

A crack branch ``xy`` is replaced by the sub-sequence of its vertices with the
fewest nodes such that every point of the branch lies within ``tol`` of the
simplified path, each original sub-polyline ``xy[i..j]`` being covered by the
single segment ``xy[i] xy[j]`` that replaces it (the one-to-one edge/interval
correspondence of paper IV).

Validity of a shortcut ``i -> j``
---------------------------------
The shortcut is *valid* iff every vertex ``xy[k]``, ``i < k < j``, lies within
``tol`` of the segment ``S = [xy[i], xy[j]]``.

* Checking vertices is exact for the whole polyline piece: the distance to a
  convex set (the segment) is a convex function, so on each polyline edge it
  takes its maximum at one of the edge's end vertices.
* The symmetric condition (every point of ``S`` within ``tol`` of the
  polyline piece ``P``) then holds automatically.  Proof: let ``pi`` be the
  nearest-point projection onto ``S``; it is continuous because ``S`` is
  convex.  ``P`` is a continuous curve from ``xy[i]`` to ``xy[j]``, so
  ``pi(P)`` is a connected subset of ``S`` containing both ends of ``S``,
  i.e. all of ``S``.  For any ``q`` in ``S`` pick ``c`` in ``P`` with
  ``pi(c) = q``; then ``|c - q| = dist(c, S) <= tol``.  Hence the Hausdorff
  distance between ``P`` and ``S`` is at most ``tol``.

Fast exact validity (Chan-Chin wedges)
--------------------------------------
``dist(p, S) = max(dist(p, ray from xy[i] through xy[j]),
dist(p, ray from xy[j] through xy[i]))``, so validity splits into a forward
and a backward condition.  A vertex ``p_k`` at distance ``d_k > tol`` from
``xy[i]`` is within ``tol`` of the ray from ``xy[i]`` with heading ``theta``
iff ``theta`` lies in the arc ``theta_k +- asin(tol / d_k)`` (vertices with
``d_k <= tol`` constrain nothing).  A scan from ``i`` keeps the running
intersection of these arcs and so tells, for every ``j`` in turn, whether the
forward condition holds; the intersection only shrinks, so the scan stops as
soon as it is empty.  The backward condition is the same scan from ``j``
towards ``i``.  The fewest-edge path from ``0`` to ``K - 1`` in the DAG of
valid shortcuts is a dynamic programme in vertex order, run inside the
backward scans (numba kernels; O(sum of reaches) work).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numba
import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.parallel import map_largest_first

__all__ = ["candidate_vertices", "min_node_cover", "min_node_covers", "point_segment_distance",
           "shortcut_is_valid"]

#: Polylines with at least this many vertices in all are simplified on several
#: threads (:func:`min_node_covers`); below it a thread pool costs more than it saves.
THREADED_VERTICES = 2000



def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points ``p`` (M, 2) to the segment ``[a, b]`` [same unit as input]."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    ab = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    ap = p - a
    den = float(ab @ ab)
    t = np.zeros(len(p)) if den == 0.0 else np.clip(ap @ ab / den, 0.0, 1.0)
    # The nearest point; exactly an end where the projection is clipped, so
    # that a vertex at distance tol from an end is not pushed over tol by
    # rounding (the wedge kernels measure it from that end).
    near = np.asarray(a, dtype=float) + t[:, None] * ab
    near[t == 1.0] = np.asarray(b, dtype=float)
    return np.asarray(np.hypot(*(p - near).T))


def shortcut_is_valid(xy: np.ndarray, i: int, j: int, tol: float) -> bool:
    """Direct O(j - i) check that every vertex between ``i`` and ``j`` is within ``tol``."""
    if j - i <= 1:
        return True
    return bool(np.all(point_segment_distance(xy[i + 1:j], xy[i], xy[j]) <= tol))


@numba.njit(cache=True, inline="always")
def _heading(xy: np.ndarray, a: int, b: int, ref: float, have_ref: bool
             ) -> tuple[float, float, float]:  # pragma: no cover
    """Distance, heading and heading relative to ``ref`` of ``xy[b]`` seen from ``xy[a]``."""
    dx = xy[b, 0] - xy[a, 0]
    dy = xy[b, 1] - xy[a, 1]
    theta = math.atan2(dy, dx)
    rel = (theta - ref + math.pi) % (2.0 * math.pi) - math.pi if have_ref else 0.0
    return math.hypot(dx, dy), theta, rel


@numba.njit(cache=True, inline="always")
def _narrow(theta: float, rel: float, d: float, tol: float, ref: float, have_ref: bool,
            lo: float, hi: float) -> tuple[float, bool, float, float]:  # pragma: no cover
    """Intersect the running heading arc with the arc of a vertex at distance ``d > tol``.

    Headings are kept relative to the first constraining vertex (``ref``),
    so the arcs never wrap.
    """
    if not have_ref:
        ref, have_ref, rel = theta, True, 0.0
    half = math.asin(tol / d)
    return ref, have_ref, max(lo, rel - half), min(hi, rel + half)


@numba.njit(cache=True, nogil=True)
def _forward_rows(xy: np.ndarray, tol: float, cand: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """CSR rows ``i -> [j, ...]`` (ascending) of shortcuts meeting the forward condition.

    Only candidate vertices (``cand``) start or end shortcuts, but every
    vertex in between constrains them.

    One scan per ``i`` keeps the running intersection of the vertices'
    admissible heading arcs and stops when it empties: O(sum of reaches).
    """
    k_total = xy.shape[0]
    indptr = np.zeros(k_total + 1, dtype=np.int64)
    cap = max(16, 8 * k_total)
    cols = np.empty(cap, dtype=np.int64)
    n = 0
    for i in range(k_total):
        if not cand[i]:
            indptr[i + 1] = n
            continue
        lo = -np.inf
        hi = np.inf
        ref = 0.0
        have_ref = False
        for j in range(i + 1, k_total):
            d, theta, rel = _heading(xy, i, j, ref, have_ref)
            ok = (not have_ref) or (d > 0.0 and lo <= rel <= hi)
            if ok and cand[j]:
                if n == cap:
                    grown = np.empty(2 * cap, dtype=np.int64)
                    grown[:cap] = cols
                    cols = grown
                    cap *= 2
                cols[n] = j
                n += 1
            if d > tol:
                ref, have_ref, lo, hi = _narrow(theta, rel, d, tol, ref, have_ref, lo, hi)
                if lo > hi:
                    break
        indptr[i + 1] = n
    return indptr, cols[:n]


@numba.njit(cache=True, nogil=True)
def _fewest_hops(xy: np.ndarray, tol: float, indptr: np.ndarray, cols: np.ndarray,
                 cand: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Parent of each vertex on a fewest-edge path from 0 over valid shortcuts.

    Vertices are settled in order; for each ``j`` a backward wedge scan from
    ``xy[j]`` lists the ``i`` meeting the backward condition, and a binary
    search in the forward rows confirms the forward one.
    """
    k_total = xy.shape[0]
    big = np.iinfo(np.int64).max // 2
    hops = np.full(k_total, big, dtype=np.int64)
    parent = np.full(k_total, -1, dtype=np.int64)
    hops[0] = 0
    for j in range(1, k_total):
        if not cand[j]:
            continue
        lo = -np.inf
        hi = np.inf
        ref = 0.0
        have_ref = False
        best = big
        best_i = -1
        for i in range(j - 1, -1, -1):
            d, theta, rel = _heading(xy, j, i, ref, have_ref)
            ok = (not have_ref) or (d > 0.0 and lo <= rel <= hi)
            if ok and cand[i] and hops[i] + 1 <= best:
                a = indptr[i]
                b = indptr[i + 1]
                # Is j in the forward row of i?
                while a < b:
                    mid = (a + b) // 2
                    if cols[mid] < j:
                        a = mid + 1
                    else:
                        b = mid
                if a < indptr[i + 1] and cols[a] == j:
                    # Ties go to the smallest i (the scan runs downwards).
                    best = hops[i] + 1
                    best_i = i
            if d > tol:
                ref, have_ref, lo, hi = _narrow(theta, rel, d, tol, ref, have_ref, lo, hi)
                if lo > hi:
                    break
        hops[j] = best
        parent[j] = best_i
    return parent


def candidate_vertices(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Boolean mask of the vertices that may become nodes: the ends, and vertices at
    least ``spacing`` of arc length after the previous candidate.

    With ``spacing = 0`` every vertex is a candidate.
    """
    k_total = len(xy)
    cand = np.zeros(k_total, dtype=bool)
    cand[0] = cand[-1] = True
    if spacing <= 0.0:
        cand[:] = True
        return cand
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    last = 0.0
    for k in range(1, k_total - 1):
        if s[k] - last >= spacing:
            cand[k] = True
            last = s[k]
    return cand


def min_node_cover(xy: np.ndarray, tol: float, *, candidates_per_tol: float = 12.0,
                   admissible: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                   ) -> np.ndarray:
    """Indices of the fewest vertices whose path covers the polyline within ``tol``.

    Parameters
    ----------
    xy : (K, 2) float array [m]
        The polyline, K >= 2.  A closed polyline (``xy[0] == xy[-1]``) is
        allowed.
    tol : float
        Covering radius [m], > 0 (for crack branches ``a`` times a safety
        factor just below 1).
    candidates_per_tol : float
        Dense polylines (skeleton pixels) have far more vertices than nodes
        could need: only vertices at least ``tol / candidates_per_tol`` of
        arc length apart are node candidates, while *every* vertex still
        constrains validity, so coverage stays exact and the node count is
        optimal over the candidates (over all vertices when they are
        sparser than that, as in the brute-force tests).  ``inf`` makes every
        vertex a candidate.  The default cuts the work on 1.5 mm skeleton
        pixels about fourfold.
    admissible : callable, optional
        ``admissible(p, q)`` with (M, 2) start and end points gives an (M,)
        bool array: which shortcut segments ``p -> q`` are allowed at all
        (the crack graph passes "inside the workspace W", so that the
        service path cannot cut a reflex corner of a non-convex site).  The
        polyline's own edges are always allowed, every vertex is then a
        candidate, and the node count is the minimum over the allowed
        shortcuts.

    Returns
    -------
    (m,) int array
        Strictly increasing indices, first 0 and last ``K - 1``, such that for
        consecutive indices ``i, j`` every vertex ``xy[i..j]`` is within
        ``tol`` of the segment ``xy[i] xy[j]``; ``m`` is the minimum possible.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [1.0, 0.01], [2.0, 0.0], [2.0, 1.0]])
    >>> min_node_cover(xy, 0.05).tolist()
    [0, 2, 3]
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise InvalidScenarioError(
            f"min_node_cover needs a (K >= 2, 2) array, got shape {xy.shape}")
    if not (math.isfinite(tol) and tol > 0):
        raise InvalidScenarioError(f"simplification tolerance must be positive, got {tol}")
    k_total = len(xy)
    if k_total == 2:
        return np.array([0, 1])
    cand = candidate_vertices(xy, tol / candidates_per_tol if admissible is None else 0.0)
    indptr, cols = _forward_rows(xy, tol, cand)
    if admissible is not None:
        rows = np.repeat(np.arange(k_total), np.diff(indptr))
        ok = np.asarray(admissible(xy[rows], xy[cols]), dtype=bool) | (cols == rows + 1)
        cols = cols[ok]
        indptr = np.concatenate(([0], np.cumsum(np.bincount(rows[ok], minlength=k_total))))
    parent = _fewest_hops(xy, tol, indptr, cols, cand)
    path = [k_total - 1]
    while path[-1] != 0:
        path.append(int(parent[path[-1]]))
    return np.array(path[::-1], dtype=int)


def min_node_covers(polylines: Sequence[np.ndarray], tol: float, *,
                    threaded_vertices: int = THREADED_VERTICES) -> list[np.ndarray]:
    """:func:`min_node_cover` of each polyline, on all cores when there is enough work.

    The wedge kernels release the GIL, so threads run them side by side (the
    U100 crack map's 16 branches: 58 -> 30 ms on two cores).  Each polyline's
    result is the one :func:`min_node_cover` gives; only where it is computed
    differs.  ``threaded_vertices``: fewest vertices in all worth a thread pool.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [1.0, 0.01], [2.0, 0.0], [2.0, 1.0]])
    >>> [c.tolist() for c in min_node_covers([xy, xy[:3]], 0.05)]
    [[0, 2, 3], [0, 2]]
    """
    sizes = [len(p) for p in polylines]
    return map_largest_first(lambda xy: min_node_cover(xy, tol), polylines, sizes,
                             threaded=sum(sizes) >= threaded_vertices)
