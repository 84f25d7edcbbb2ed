"""Shortest free paths in a polygon with holes: a visibility graph built once per polygon.

:class:`FreeSpace` holds the polygon's vertices, which pairs of them see each
other (the segment between them stays in the polygon, :data:`TOL`) and
the all-pairs shortest distances between vertices.  A query between two
points is then a straight line when they see each other (the fast path), and
otherwise the best ``p -> vertex -> ... -> vertex -> q`` route, found with
one min-plus product; no graph is rebuilt per query.  Visibility between many
points is first screened against the polygon's *obstacles* (its convex hull
less the polygon: the holes and the pockets of a non-convex outer ring) by a
numba kernel: a segment between two points of the polygon that keeps clear of
every obstacle edge stays in the hull and out of the obstacles, so it is
visible; only the segments that come near an obstacle go to shapely's exact
``covers`` test.  :meth:`FreeSpace.of`
keeps the last few polygons' visibility graphs, so every stage that asks for
free paths in the same centre space shares one.
"""

from __future__ import annotations

from collections import OrderedDict

import numba
import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from shapely.geometry import LineString, MultiPolygon, Polygon

from doublecover.errors import InfeasiblePlanError
from doublecover.geometry import distance_matrix

#: Tolerance [m] within which a segment counts as inside the polygon: the
#: Reeb vertices of A_w are snapped to a 1e-6 m grid, so a critical point on
#: an inflated obstacle may lie up to 0.71e-6 m inside it (the invariant
#: checker allows 1e-6 m).
TOL = 8e-7
#: How many polygons' visibility graphs :meth:`FreeSpace.of` keeps.
CACHE_SIZE = 8
#: Points whose vertex distances one free space remembers before forgetting all.
MEMO_POINTS = 20_000
#: A segment closer than this to an obstacle edge [m] goes to the exact test
#: (more than :data:`TOL`, so a segment that leaves the hull within the
#: buffer is never passed as visible by the screen).
SCREEN_TOL = 4 * TOL


@numba.njit(cache=True)
def _seg_dist2(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
               dx: float, dy: float) -> float:
    """Squared distance between the segments a-b and c-d (0 when they cross)."""
    # Proper or touching crossing: orientations of each segment's ends about the other.
    o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((o1 > 0 and o2 < 0) or (o1 < 0 and o2 > 0)) and ((o3 > 0 and o4 < 0)
                                                         or (o3 < 0 and o4 > 0)):
        return 0.0
    best = np.inf
    for px, py, qx, qy, rx, ry in ((ax, ay, cx, cy, dx, dy), (bx, by, cx, cy, dx, dy),
                                   (cx, cy, ax, ay, bx, by), (dx, dy, ax, ay, bx, by)):
        ux, uy = rx - qx, ry - qy
        L = ux * ux + uy * uy
        t = 0.0 if L == 0.0 else ((px - qx) * ux + (py - qy) * uy) / L
        t = min(1.0, max(0.0, t))
        ex, ey = qx + t * ux - px, qy + t * uy - py
        best = min(best, ex * ex + ey * ey)
    return best


@numba.njit(cache=True)
def _near_obstacle(pts: np.ndarray, i: np.ndarray, j: np.ndarray, edges: np.ndarray,
                   rings: np.ndarray, boxes: np.ndarray, tol: float) -> np.ndarray:
    """For each pair (i, j), whether the segment comes within ``tol`` of an edge.

    ``edges[rings[r]:rings[r + 1]]`` are ring ``r``'s edges, ``boxes[r]`` its
    bounding box (x0, y0, x1, y1).
    """
    out = np.zeros(len(i), dtype=np.bool_)
    tol2 = tol * tol
    for k in range(len(i)):
        ax, ay = pts[i[k], 0], pts[i[k], 1]
        bx, by = pts[j[k], 0], pts[j[k], 1]
        lox, hix = min(ax, bx) - tol, max(ax, bx) + tol
        loy, hiy = min(ay, by) - tol, max(ay, by) + tol
        for r in range(len(boxes)):
            if boxes[r, 2] < lox or boxes[r, 0] > hix or boxes[r, 3] < loy or boxes[r, 1] > hiy:
                continue
            for e in range(rings[r], rings[r + 1]):
                cx, cy, dx, dy = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
                if (max(cx, dx) < lox or min(cx, dx) > hix or max(cy, dy) < loy
                        or min(cy, dy) > hiy):
                    continue
                if _seg_dist2(ax, ay, bx, by, cx, cy, dx, dy) <= tol2:
                    out[k] = True
                    break
            if out[k]:
                break
    return out


def _obstacles(polygon: Polygon | MultiPolygon) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rings of the polygon's convex hull less the polygon, for :func:`_near_obstacle`.

    Returns (K, 4) edges (x0, y0, x1, y1) [m], the (R + 1,) ring offsets into
    them and the (R, 4) ring bounding boxes [m].
    """
    rest = polygon.convex_hull.difference(polygon)
    coords = [np.asarray(ring.coords, dtype=float) for part in shapely.get_parts(rest)
              if isinstance(part, Polygon) and not part.is_empty
              for ring in (part.exterior, *part.interiors)]
    edges = [np.hstack([c[:-1], c[1:]]) for c in coords]
    offsets = np.concatenate([[0], np.cumsum([len(e) for e in edges])]).astype(np.int64)
    boxes = np.array([[*c.min(axis=0), *c.max(axis=0)] for c in coords],
                     dtype=float).reshape(-1, 4)
    return (np.vstack(edges) if edges else np.zeros((0, 4))), offsets, boxes


class FreeSpace:
    """The visibility graph of one polygon (holes allowed), for shortest free paths.

    Parameters
    ----------
    polygon : shapely.Polygon or MultiPolygon
        The region the paths must stay in [m].

    Examples
    --------
    >>> from shapely.geometry import box
    >>> fs = FreeSpace(box(0, 0, 4, 2).difference(box(1.5, 0.5, 2.5, 2.0)))
    >>> round(fs.distance(np.array([1.0, 1.5]), np.array([3.0, 1.5])), 3)
    3.236
    """

    _cache: OrderedDict[bytes, FreeSpace] = OrderedDict()

    def __init__(self, polygon: Polygon | MultiPolygon) -> None:
        self.polygon = polygon
        self.grown = polygon.buffer(TOL)
        shapely.prepare(self.grown)
        self.convex = bool(polygon.equals(polygon.convex_hull))
        rings = [np.asarray(ring.coords)[:-1] for part in shapely.get_parts(polygon)
                 if isinstance(part, Polygon) for ring in (part.exterior, *part.interiors)]
        self.vertices = np.vstack(rings) if rings else np.zeros((0, 2))
        v = self.vertices
        n = len(v)
        i, j = np.triu_indices(n, 1)
        d = np.linalg.norm(v[i] - v[j], axis=1)
        ok = shapely.covers(self.grown, shapely.linestrings(np.stack([v[i], v[j]], axis=1)))
        graph = csr_matrix((d[ok], (i[ok], j[ok])), shape=(n, n))
        self.dist, self.pred = shortest_path(graph, directed=False, return_predecessors=True)
        self.obstacles = _obstacles(polygon)
        self._memo: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def of(cls, polygon: Polygon | MultiPolygon) -> FreeSpace:
        """The (cached) free space of ``polygon``."""
        key = shapely.to_wkb(polygon)
        fs = cls._cache.get(key)
        if fs is None:
            fs = cls(polygon)
            cls._cache[key] = fs
            while len(cls._cache) > CACHE_SIZE:
                cls._cache.popitem(last=False)
        else:
            cls._cache.move_to_end(key)
        return fs

    def sees(self, p: np.ndarray, q: np.ndarray) -> bool:
        """True when the segment p-q stays in the polygon."""
        return bool(np.allclose(p, q) or self.grown.covers(LineString([p, q])))

    def _reach(self, pts: np.ndarray) -> np.ndarray:
        """(M, V) distances from each point to each vertex it sees (inf otherwise)."""
        v = self.vertices
        m, n = len(pts), len(v)
        out = np.full((m, n), np.inf)
        if m == 0 or n == 0:
            return out
        a = np.repeat(np.arange(m), n)
        b = np.tile(np.arange(n), m)
        segs = shapely.linestrings(np.stack([pts[a], v[b]], axis=1))
        ok = shapely.covers(self.grown, segs) | np.all(pts[a] == v[b], axis=1)
        out[a[ok], b[ok]] = np.linalg.norm(pts[a[ok]] - v[b[ok]], axis=1)
        return out

    def path(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The shortest path from ``p`` to ``q`` in the polygon, a (K, 2) polyline [m].

        Raises
        ------
        InfeasiblePlanError
            When no path exists (a point outside the polygon or in another piece).
        """
        p = np.asarray(p, dtype=float)
        q = np.asarray(q, dtype=float)
        if self.sees(p, q):
            return np.vstack([p, q])
        rp, rq = self._reach(p[None, :])[0], self._reach(q[None, :])[0]
        total = rp[:, None] + self.dist + rq[None, :]
        k = int(np.argmin(total))
        a, b = divmod(k, len(self.vertices))
        if not np.isfinite(total[a, b]):
            raise InfeasiblePlanError(
                f"no free path from ({p[0]:.3f}, {p[1]:.3f}) to ({q[0]:.3f}, {q[1]:.3f})")
        chain = [b]
        while chain[-1] != a:
            chain.append(int(self.pred[a, chain[-1]]))
        return np.vstack([p, self.vertices[chain[::-1]], q])

    def distance(self, p: np.ndarray, q: np.ndarray) -> float:
        """Length of :meth:`path` [m]."""
        xy = self.path(p, q)
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())

    def distances(self, pts: np.ndarray) -> np.ndarray:
        """(M, M) free-path distances between points [m] (inf between unconnected ones).

        Straight where two points see each other; otherwise through the
        visibility graph (Euclidean distance is only a lower bound).  Each
        point's distances to the vertices are remembered: planners that ask again about the same
        points (the lawnmower's strips share crack trails) pay for new ones only.
        """
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        m = len(pts)
        out = distance_matrix(pts)
        if m < 2 or self.convex:
            return out
        keys = [(float(x), float(y)) for x, y in pts]
        i, j = np.triu_indices(m, 1)
        ok = self._visible(pts, i, j) | (out[i, j] == 0)
        if ok.all():
            return out
        bi, bj = i[~ok], j[~ok]
        need = np.unique(np.concatenate([bi, bj]))
        via, reach = self._rows(pts, keys, need)
        for start in range(0, len(bi), 4096):
            a, b = bi[start:start + 4096], bj[start:start + 4096]
            d = np.min(via[a] + reach[b], axis=1)
            out[a, b] = out[b, a] = d
        return out

    def _visible(self, pts: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """For each pair (i, j), whether the two points see each other.

        A segment with both ends in the polygon and clear of every obstacle
        edge by :data:`SCREEN_TOL` lies in the convex hull and outside every
        obstacle, so in the polygon: the exact test runs on the others alone.
        """
        seen = np.ones(len(i), dtype=bool)
        inside = shapely.contains_xy(self.grown, pts[:, 0], pts[:, 1])
        near = _near_obstacle(np.ascontiguousarray(pts), i.astype(np.int64),
                              j.astype(np.int64), *self.obstacles, SCREEN_TOL)
        todo = np.flatnonzero(near | ~inside[i] | ~inside[j])
        if len(todo):
            segs = shapely.linestrings(np.stack([pts[i[todo]], pts[j[todo]]], axis=1))
            seen[todo] = shapely.covers(self.grown, segs)
        return seen

    def _rows(self, pts: np.ndarray, keys: list[tuple[float, float]], need: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """(M, V) arrays: through-the-graph and direct distances to the vertices (rows ``need``)."""
        n = len(self.vertices)
        via = np.full((len(pts), n), np.inf)
        reach = np.full((len(pts), n), np.inf)
        if len(self._memo) > MEMO_POINTS:
            self._memo.clear()
        missing = [k for k in need.tolist() if keys[k] not in self._memo]
        if missing:
            r = self._reach(pts[missing])
            v = np.full_like(r, np.inf)
            for start in range(0, len(missing), 64):
                blk = r[start:start + 64]
                v[start:start + 64] = np.min(blk[:, :, None] + self.dist[None, :, :], axis=1)
            for t, k in enumerate(missing):
                self._memo[keys[k]] = (v[t], r[t])
        for k in need.tolist():
            via[k], reach[k] = self._memo[keys[k]]
        return via, reach
