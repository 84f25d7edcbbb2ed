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
``d_k <= tol`` constrain nothing).  The running intersection of these arcs,
computed with cumulative max/min over ``k``, tells at once for every ``j``
whether the forward condition holds; the running intersection only shrinks,
so the scan from ``i`` stops as soon as it is empty.  The backward condition
is the same scan on the reversed polyline.  The set of valid shortcuts is
then the DAG whose fewest-edge path from ``0`` to ``K - 1`` (a dynamic
programme in vertex order) is the optimum.  Every original vertex is a
candidate node, so the result is the true optimum, not an approximation.
"""

from __future__ import annotations

import math

import numpy as np

from doublecover.errors import InvalidScenarioError

__all__ = ["min_node_cover", "shortcut_is_valid", "point_segment_distance"]

_BLOCK = 64
_DENSE_MAX = 6000


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points ``p`` (M, 2) to the segment ``[a, b]`` [same unit as input]."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    ab = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    ap = p - a
    den = float(ab @ ab)
    t = np.zeros(len(p)) if den == 0.0 else np.clip(ap @ ab / den, 0.0, 1.0)
    return np.asarray(np.hypot(*(ap - t[:, None] * ab).T))


def shortcut_is_valid(xy: np.ndarray, i: int, j: int, tol: float) -> bool:
    """Direct O(j - i) check that every vertex between ``i`` and ``j`` is within ``tol``."""
    if j - i <= 1:
        return True
    return bool(np.all(point_segment_distance(xy[i + 1:j], xy[i], xy[j]) <= tol))


def _forward_valid(xy: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """All pairs ``i < j`` satisfying the forward (ray-from-``xy[i]``) condition.

    Rows ``i`` are processed in blocks with 2-D arrays over a window of ``k``
    that doubles until every row's running arc intersection is empty.
    """
    k_total = len(xy)
    src_parts: list[np.ndarray] = []
    dst_parts: list[np.ndarray] = []
    for i0 in range(0, k_total - 1, _BLOCK):
        rows = np.arange(i0, min(i0 + _BLOCK, k_total - 1))
        width = 2 * _BLOCK
        while True:
            ks = np.arange(i0 + 1, min(k_total, i0 + 1 + width))
            d = xy[ks][None, :, :] - xy[rows][:, None, :]
            dist = np.hypot(d[..., 0], d[..., 1])
            theta = np.arctan2(d[..., 1], d[..., 0])
            ahead = ks[None, :] > rows[:, None]
            constraining = ahead & (dist > tol)
            has_ref = constraining.any(axis=1)
            ref = theta[np.arange(len(rows)), np.argmax(constraining, axis=1)] * has_ref
            rel = np.mod(theta - ref[:, None] + np.pi, 2 * np.pi) - np.pi
            half = np.arcsin(np.minimum(1.0, tol / np.maximum(dist, tol)))
            arc_lo = np.where(constraining, rel - half, -np.inf)
            arc_hi = np.where(constraining, rel + half, np.inf)
            cum_lo = np.maximum.accumulate(arc_lo, axis=1)
            cum_hi = np.minimum.accumulate(arc_hi, axis=1)
            # The condition for j involves k strictly between i and j: shift.
            pad = np.full((len(rows), 1), np.inf)
            before_lo = np.concatenate((-pad, cum_lo[:, :-1]), axis=1)
            before_hi = np.concatenate((pad, cum_hi[:, :-1]), axis=1)
            # A zero-length shortcut (closed branch) is valid iff no vertex so
            # far is farther than tol, i.e. the arcs are still unbounded.
            ok = ahead & (((dist > 0.0) & (rel >= before_lo) & (rel <= before_hi))
                          | ((dist == 0.0) & np.isneginf(before_lo)))
            still_open = cum_lo[:, -1] <= cum_hi[:, -1]
            if ks[-1] == k_total - 1 or not still_open.any():
                break
            width *= 2
        r_idx, c_idx = np.nonzero(ok)
        src_parts.append(rows[r_idx])
        dst_parts.append(ks[c_idx])
    return np.concatenate(src_parts), np.concatenate(dst_parts)


def min_node_cover(xy: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the fewest vertices whose path covers the polyline within ``tol``.

    Parameters
    ----------
    xy : (K, 2) float array [m]
        The polyline, K >= 2.  A closed polyline (``xy[0] == xy[-1]``) is
        allowed.
    tol : float
        Covering radius [m], > 0 (for crack branches ``a`` times a safety
        factor just below 1).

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
    fi, fj = _forward_valid(xy, tol)
    bi, bj = _forward_valid(xy[::-1].copy(), tol)
    # Keep the pairs valid in both directions; the reversed scan's pair
    # (r, s) is the original pair (K-1-s, K-1-r).
    bi, bj = k_total - 1 - bj, k_total - 1 - bi
    if k_total <= _DENSE_MAX:
        fwd_ok = np.zeros((k_total, k_total), dtype=bool)
        fwd_ok[fi, fj] = True
        keep = fwd_ok[bi, bj]
        src, dst = bi[keep], bj[keep]
    else:
        codes = np.intersect1d(fi * k_total + fj, bi * k_total + bj, assume_unique=True)
        src, dst = np.divmod(codes, k_total)
    order = np.lexsort((src, dst))
    src, dst = src[order], dst[order]
    bounds = np.searchsorted(dst, np.arange(k_total + 1))
    hops = np.full(k_total, np.iinfo(np.int64).max // 2, dtype=np.int64)
    parent = np.full(k_total, -1, dtype=np.int64)
    hops[0] = 0
    for j in range(1, k_total):
        preds = src[bounds[j]:bounds[j + 1]]
        best = int(np.argmin(hops[preds]))  # smallest i among ties: deterministic
        hops[j] = hops[preds[best]] + 1
        parent[j] = preds[best]
    path = [k_total - 1]
    while path[-1] != 0:
        path.append(int(parent[path[-1]]))
    return np.array(path[::-1], dtype=int)
