"""Shortest free paths in a polygon with holes: a visibility graph built once per polygon.

:class:`FreeSpace` holds the polygon's vertices, which pairs of them see each
other (the segment between them stays in the polygon, :data:`TOL`) and
the all-pairs shortest distances between vertices.  A query between two
points is then a straight line when they see each other (the fast path), and
otherwise the best ``p -> vertex -> ... -> vertex -> q`` route, found with
one min-plus product; no graph is rebuilt per query.  :meth:`FreeSpace.of`
keeps the last few polygons' visibility graphs, so every stage that asks for
free paths in the same centre space shares one.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from shapely.geometry import LineString, MultiPolygon, Polygon

from doublecover.errors import InfeasiblePlanError

#: Tolerance [m] within which a segment counts as inside the polygon: the
#: Reeb vertices of A_w are snapped to a 1e-6 m grid, so a critical point on
#: an inflated obstacle may lie up to 0.71e-6 m inside it (the invariant
#: checker allows 1e-6 m).
TOL = 8e-7
#: How many polygons' visibility graphs :meth:`FreeSpace.of` keeps.
CACHE_SIZE = 8
#: Points whose vertex distances one free space remembers before forgetting all.
MEMO_POINTS = 20_000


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
        # Bounding boxes of the holes when the outer ring is convex (the prefilter
        # of :meth:`_visible`); None otherwise.
        self.hole_boxes: np.ndarray | None = None
        if isinstance(polygon, Polygon):
            outer = Polygon(polygon.exterior)
            if outer.equals(outer.convex_hull):
                self.hole_boxes = np.array([Polygon(r).bounds for r in polygon.interiors],
                                           dtype=float).reshape(-1, 4)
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
        out = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        if m < 2 or self.convex:
            return out
        keys = [(float(x), float(y)) for x, y in pts]
        i, j = np.triu_indices(m, 1)
        ok = self._visible(pts, keys, i, j) | (out[i, j] == 0)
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

    def _visible(self, pts: np.ndarray, keys: list[tuple[float, float]], i: np.ndarray,
                 j: np.ndarray) -> np.ndarray:
        """For each pair (i, j), whether the two points see each other.

        With a convex outer ring only a segment whose bounding box meets a
        hole's (or with an end outside the polygon) can be blocked: the
        exact test runs on those alone.
        """
        seen = np.ones(len(i), dtype=bool)
        if self.hole_boxes is None:
            todo = np.arange(len(i))
        else:
            inside = shapely.contains_xy(self.grown, pts[:, 0], pts[:, 1])
            lo = np.minimum(pts[i], pts[j])
            hi = np.maximum(pts[i], pts[j])
            hb = self.hole_boxes
            meets = np.zeros(len(i), dtype=bool)
            for start in range(0, len(hb), 64):
                b = hb[start:start + 64]
                meets |= np.any((lo[:, None, 0] <= b[None, :, 2])
                                & (hi[:, None, 0] >= b[None, :, 0])
                                & (lo[:, None, 1] <= b[None, :, 3])
                                & (hi[:, None, 1] >= b[None, :, 1]), axis=1)
            todo = np.flatnonzero(meets | ~inside[i] | ~inside[j])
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
