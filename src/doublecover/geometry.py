"""Small geometric facts shared by the stages: buffer resolution, polyline length, distances."""

from __future__ import annotations

import functools
import math

import numpy as np
import shapely

#: Segments per quarter circle of every buffer the planner builds (footprints,
#: A_c, coverage checks): polygonal circles lose at most r (1 - cos(pi/64))
#: ~ 1.2e-3 r, which the lanes' margin absorbs.
QUAD_SEGS = 16


def polyline_length(xy: np.ndarray) -> float:
    """Length of a (K, 2) polyline [m] (0 for K < 2).

    Examples
    --------
    >>> polyline_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]))
    6.0
    """
    a = np.asarray(xy, dtype=float)
    if len(a) < 2:
        return 0.0
    if len(a) <= 3:
        # Lanes, straight hops and connections: numpy's call overhead is most
        # of the cost.  Bit for bit the expression below (sqrt(dx*dx + dy*dy)
        # per piece; the reduction adds the second piece to the first).
        pts = a.tolist()
        total = 0.0
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
            dx, dy = x1 - x0, y1 - y0
            total += math.sqrt(dx * dx + dy * dy)
        return total
    return float(np.linalg.norm(np.diff(a, axis=0), axis=1).sum())


@functools.lru_cache(maxsize=64)
def is_convex(polygon: shapely.Geometry) -> bool:
    """Whether a polygon is its own convex hull (kept for the last few polygons asked).

    Examples
    --------
    >>> from shapely.geometry import Polygon, box
    >>> is_convex(box(0, 0, 2, 1)), is_convex(Polygon([(0, 0), (2, 0), (2, 2), (1, 1), (0, 2)]))
    (True, False)
    """
    return bool(polygon.equals(polygon.convex_hull))


def distance_matrix(p: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    """(M, K) Euclidean distances between the points ``p`` (M, 2) and ``q`` (K, 2) [m].

    ``q`` defaults to ``p``.  Bit for bit ``np.linalg.norm(p[:, None] - q[None],
    axis=2)`` (the same ``sqrt(dx * dx + dy * dy)``), about ten times faster:
    numpy's reduction over an axis of length 2 is what costs.

    Examples
    --------
    >>> distance_matrix(np.array([[0.0, 0.0], [3.0, 4.0]])).tolist()
    [[0.0, 5.0], [5.0, 0.0]]
    """
    p = np.asarray(p, dtype=float)
    q = p if q is None else np.asarray(q, dtype=float)
    dx = p[:, None, 0] - q[None, :, 0]
    dy = p[:, None, 1] - q[None, :, 1]
    return np.sqrt(dx * dx + dy * dy)
