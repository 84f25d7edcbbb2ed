"""CLUSTEREDGES (paper IV, Algorithm 3, Fig. 6a): group consecutive filling edges.

A *component* is a maximal run of service segments of one robot's path that
join head to tail.  It carries the skeleton path ``pi'`` the robot body
follows (the service segments' centre polylines, concatenated) and the crack
``b' = union of b(e)`` the nozzle traces (their crack intervals, concatenated
in driving order).

Two practical splits are added to the paper's definition, both reported in
:attr:`EdgeCluster.split_reason`: a component is cut where consecutive crack
intervals do not meet (gap above ``join_tol``), and where the skeleton turns
by more than ``max_turn``.  At such a sharp vertex no body pose inside the
band keeps the rigidly offset nozzle on the crack continuously (the body
would have to jump), so the robot re-aligns there (ALIGNMPC) and continues.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from doublecover.trajectory import Mode, RobotPath, Segment


@dataclass(frozen=True)
class Polyline:
    """An arc-length parametrised polyline with local projection.

    Attributes
    ----------
    xy : (K, 2) float array [m]
        Vertices, K >= 2, no repeated consecutive points.
    s : (K,) float array [m]
        Cumulative arc length at each vertex, ``s[0] = 0``.
    """

    xy: np.ndarray
    s: np.ndarray

    @classmethod
    def from_points(cls, xy: np.ndarray) -> Polyline:
        """Build from points, dropping repeated consecutive ones."""
        pts = np.asarray(xy, dtype=float)
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("a polyline needs two distinct points")
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return cls(pts, s)

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.s[-1])

    def point(self, sigma: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length ``sigma``; beyond the ends the end pieces are extended."""
        sig = np.asarray(sigma, dtype=float)
        i = np.clip(np.searchsorted(self.s, sig, side="right") - 1, 0, len(self.s) - 2)
        a, b = self.xy[i], self.xy[i + 1]
        t = (sig - self.s[i]) / (self.s[i + 1] - self.s[i])
        return a + (b - a) * t[..., None]

    def tangent(self, sigma: float | np.ndarray) -> np.ndarray:
        """Unit tangent(s) of the piece holding ``sigma``."""
        sig = np.asarray(sigma, dtype=float)
        i = np.clip(np.searchsorted(self.s, sig, side="right") - 1, 0, len(self.s) - 2)
        d = self.xy[i + 1] - self.xy[i]
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def piece(self, sigma: float) -> int:
        """Index of the piece holding ``sigma`` (clamped to the end pieces)."""
        return int(np.clip(np.searchsorted(self.s, sigma, side="right") - 1, 0, len(self.s) - 2))

    def project(self, p: np.ndarray, lo: float = -math.inf, hi: float = math.inf,
                *, extend: bool = False) -> tuple[float, float]:
        """Nearest point on the part ``lo <= sigma <= hi``: returns (sigma, distance).

        With ``extend`` the first and last pieces continue as rays, so points
        beyond the ends project to sigma < 0 or sigma > length.
        """
        n_pieces = len(self.s) - 1
        i0 = min(n_pieces - 1, max(0, int(np.searchsorted(self.s, lo, side="right")) - 1))
        ih = min(n_pieces - 1, max(i0, int(np.searchsorted(self.s, hi, side="right")) - 1))
        a, b = self.xy[i0:ih + 1], self.xy[i0 + 1:ih + 2]
        d = b - a
        ln2 = np.einsum("ij,ij->i", d, d)
        t = np.einsum("ij,ij->i", np.asarray(p, dtype=float) - a, d) / ln2
        tmin = np.zeros_like(t)
        tmax = np.ones_like(t)
        if extend:
            if i0 == 0:
                tmin[0] = -np.inf
            if ih == n_pieces - 1:
                tmax[-1] = np.inf
        t = np.clip(t, tmin, tmax)
        foot = a + d * t[:, None]
        dist = np.linalg.norm(foot - p, axis=1)
        k = int(np.argmin(dist))
        sigma = float(self.s[i0 + k] + t[k] * math.sqrt(ln2[k]))
        if not extend:
            sigma = min(max(sigma, lo), hi)
        return sigma, float(dist[k])

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Distance of each point (N, 2) to the polyline, (N,) [m]."""
        pts = np.atleast_2d(np.asarray(pts, dtype=float))
        a, b = self.xy[:-1], self.xy[1:]
        d = b - a
        ln2 = np.einsum("ij,ij->i", d, d)
        best = np.full(len(pts), np.inf)
        # Chunk over pieces to bound memory on long cracks.
        for j0 in range(0, len(a), 256):
            aa, dd, ll = a[j0:j0 + 256], d[j0:j0 + 256], ln2[j0:j0 + 256]
            rel = pts[:, None, :] - aa[None]
            t = np.clip(np.einsum("nkj,kj->nk", rel, dd) / ll, 0.0, 1.0)
            foot = aa[None] + dd[None] * t[..., None]
            best = np.minimum(best, np.linalg.norm(foot - pts[:, None, :], axis=2).min(axis=1))
        return best


@dataclass(frozen=True)
class EdgeCluster:
    """One CLUSTEREDGES component: body skeleton path and the crack it services.

    Attributes
    ----------
    body : Polyline
        The skeleton path ``pi'`` of the robot centre (straight pieces = edges).
    crack : Polyline
        The crack ``b'`` the nozzle traces, in driving order.
    edge_breaks : (E + 1,) float array [m]
        Crack arc length where each edge's interval ``b(e)`` starts, plus the end.
    edges : tuple of int or None
        The G_sim edge id of each service segment.
    segments : tuple of int
        Index, in the robot's segment list, of each service segment.
    split_reason : str
        Why the component ends: ``"mode"`` (a non-filling edge follows or the
        path ends, the paper's rule), ``"gap"`` or ``"turn"``.
    """

    body: Polyline
    crack: Polyline
    edge_breaks: np.ndarray
    edges: tuple[int | None, ...]
    segments: tuple[int, ...]
    split_reason: str = "mode"

    @property
    def n_edges(self) -> int:
        """Number of filling edges in the component."""
        return len(self.segments)

    def edge_at(self, sigma: float) -> int:
        """Index (within the component) of the edge whose interval holds ``sigma``."""
        return int(np.clip(np.searchsorted(self.edge_breaks, sigma, side="right") - 1,
                           0, self.n_edges - 1))

    def progress(self, sigma: float, edge: int) -> float:
        """PROGRESS: normalised arc length ``s`` of the nozzle along edge ``edge``'s interval."""
        a, b = self.edge_breaks[edge], self.edge_breaks[edge + 1]
        return float((sigma - a) / max(b - a, 1e-12))


def _turn(prev: np.ndarray, nxt: np.ndarray) -> float:
    """Deviation angle between two direction vectors [rad]."""
    c = float(np.dot(prev, nxt) / (np.linalg.norm(prev) * np.linalg.norm(nxt)))
    return math.acos(min(1.0, max(-1.0, c)))


def _segment_crack(seg: Segment) -> np.ndarray:
    return seg.xy if seg.crack is None or len(seg.crack) < 2 else seg.crack


def cluster_edges(path: RobotPath, *, join_tol: float = 0.01,
                  max_turn: float = math.radians(50.0)) -> tuple[EdgeCluster, ...]:
    """CLUSTEREDGES: the filling components of one robot's path, in driving order.

    Parameters
    ----------
    path : RobotPath
        One robot's trajectory.
    join_tol : float
        Service segments whose body paths, or crack intervals, are further
        apart than this [m] do not join head to tail.
    max_turn : float
        Largest deviation angle [rad] of the skeleton (and of the crack at an
        interval joint) inside one component; sharper vertices split it.

    Returns
    -------
    tuple of EdgeCluster

    Examples
    --------
    >>> segs = (Segment(Mode.SERVICE, [(0, 0), (1, 0)], crack=[(0, 0), (1, 0.02)]),
    ...         Segment(Mode.SERVICE, [(1, 0), (2, 0.1)], crack=[(1, 0.02), (2, 0.1)]),
    ...         Segment(Mode.TRANSIT, [(2, 0.1), (2, 1)]),
    ...         Segment(Mode.SERVICE, [(2, 1), (1, 1)], crack=[(2, 1), (1, 1)]))
    >>> [c.n_edges for c in cluster_edges(RobotPath(segs))]
    [2, 1]
    """
    groups: list[tuple[list[int], str]] = []
    current: list[int] = []
    segs = path.segments
    for i, seg in enumerate(segs):
        if seg.mode is not Mode.SERVICE or seg.length <= 0:
            if current and seg.length > 0:
                groups.append((current, "mode"))
                current = []
            continue
        if current:
            prev = segs[current[-1]]
            reason = ""
            pc, cc = _segment_crack(prev), _segment_crack(seg)
            if (np.linalg.norm(prev.xy[-1] - seg.xy[0]) > join_tol
                    or np.linalg.norm(pc[-1] - cc[0]) > join_tol):
                reason = "gap"
            elif (_turn(prev.xy[-1] - prev.xy[-2], seg.xy[1] - seg.xy[0]) > max_turn
                  or _turn(pc[-1] - pc[-2], cc[1] - cc[0]) > max_turn):
                reason = "turn"
            if reason:
                groups.append((current, reason))
                current = []
        current.append(i)
    if current:
        groups.append((current, "mode"))

    out = []
    for idx, reason in groups:
        body_pts = [segs[idx[0]].xy[:1]]
        crack_pts = [_segment_crack(segs[idx[0]])[:1]]
        for i in idx:
            body_pts.append(segs[i].xy[1:])
            crack_pts.append(_segment_crack(segs[i])[1:])
        body = Polyline.from_points(np.vstack(body_pts))
        # Interval starts: the arc length at which each segment's crack begins.
        breaks = [0.0]
        total = 0.0
        prev_end = _segment_crack(segs[idx[0]])[0]
        for i in idx:
            c = _segment_crack(segs[i])
            total += float(np.linalg.norm(c[0] - prev_end))
            total += float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())
            breaks.append(total)
            prev_end = c[-1]
        crack = Polyline.from_points(np.vstack(crack_pts))
        brk = np.asarray(breaks) * (crack.length / max(breaks[-1], 1e-12))
        out.append(EdgeCluster(body, crack, brk, tuple(segs[i].edge for i in idx), tuple(idx),
                               reason))
    return tuple(out)


def entry_pose(cluster: EdgeCluster, sigma: float, D: float, phi: float,
               theta_near: float = 0.0, *, body_from: float = 0.0) -> np.ndarray:
    """The body pose that puts the nozzle on the crack at ``sigma`` with the body on the skeleton.

    The nozzle trails the body: the body stands on the skeleton (extended as
    a ray beyond its end), ahead of the crack point, at exactly the nozzle
    offset ``D`` from it.  This defines the entry heading ``theta_e*`` of
    ALIGNMPC; the angle is returned as the equivalent nearest ``theta_near``.

    Parameters
    ----------
    cluster : EdgeCluster
    sigma : float
        Crack arc length where the nozzle enters [m].
    D, phi : float
        Nozzle offset [m] and mounting angle [rad].
    theta_near : float
        The returned yaw is ``theta_e* + 2 pi k`` closest to this [rad].
    body_from : float
        Skeleton arc length to start the search from [m].

    Returns
    -------
    (3,) float array
        ``(x, y, theta_e*)``.
    """
    c = cluster.crack.point(sigma)
    body = cluster.body
    s0, _ = body.project(c)
    s0 = max(s0, body_from)
    # Walk forward from the crack point's foot to the first point at distance D;
    # the last piece continues as a ray, so such a point always exists.
    found = None
    n_pieces = len(body.s) - 1
    for j in range(body.piece(s0), n_pieces):
        a = body.point(max(s0, float(body.s[j])))
        dn = body.xy[j + 1] - body.xy[j]
        dn = dn / np.linalg.norm(dn)
        room = math.inf if j == n_pieces - 1 else float(body.s[j + 1]) - max(s0, float(body.s[j]))
        w = a - c
        bq = float(np.dot(w, dn))
        disc = bq * bq - (float(np.dot(w, w)) - D * D)
        if disc >= 0:
            t = -bq + math.sqrt(disc)
            if 0 <= t <= room:
                found = a + t * dn
                break
    if found is None:  # the crack strays further than D from the skeleton
        found = body.point(s0) + D * body.tangent(s0)
    v = c - found
    theta = math.atan2(v[1], v[0]) - phi
    theta += 2 * math.pi * round((theta_near - theta) / (2 * math.pi))
    return np.array([found[0], found[1], theta])
