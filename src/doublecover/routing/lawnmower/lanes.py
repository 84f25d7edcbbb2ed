"""Step 2 of the lawnmower: a strip's boustrophedon lanes and the check of its coverage.

A strip's lanes cover what its robot's own service does not sense
(:func:`strip_lanes`); :func:`_uncovered` measures what a finished strip
route misses, with exact shapely geometry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from doublecover.decomposition import H_MAX_FRACTION, MAX_BISECT, QUAD_SEGS, R_MARGIN
from doublecover.decomposition.lanes import R_CHECK, reach_lanes
from doublecover.trajectory import Segment

__all__ = ["service_footprints", "strip_lanes"]

#: Service footprint the lanes are laid against, as a fraction of r: inside
#: the metric's polygonal r-buffer (which loses ~1.2e-3 r) with a margin.
NEED_FRACTION = 1.0 - 0.5 * R_MARGIN
#: Footprint that may excuse a sliver of ``need`` (still inside the metric's).
SLIVER_FRACTION = 1.0 - 0.3 * R_MARGIN
#: Pieces of ``need`` below this area [m^2] are checked as possible slivers.
SLIVER_AREA = 1e-4
#: Relative area a band may leave uncovered before it is bisected.
COVER_RTOL = 1e-9


def _footprint(lanes: Sequence[np.ndarray], radius: float) -> shapely.Geometry:
    geoms = [LineString(ln) if ln[1, 1] > ln[0, 1] else Point(ln[0]) for ln in lanes]
    if not geoms:
        return Polygon()
    return shapely.union_all(shapely.buffer(np.array(geoms, dtype=object), radius,
                                            quad_segs=QUAD_SEGS))


def _site_spans(workspace: Polygon, x: float, lo: float, hi: float) -> list[tuple[float, float]]:
    """The parts of the vertical segment ``x, [lo, hi]`` inside W, as y-intervals."""
    if lo == hi:
        if workspace.covers(Point(x, lo)):
            return [(lo, lo)]
        # A point lane off W: the nearest point of W's slice (the band check decides).
        _, y0, _, y1 = workspace.bounds
        cut = workspace.intersection(LineString([(x, y0 - 1.0), (x, y1 + 1.0)]))
        spans = [(g.bounds[1], g.bounds[3]) for g in shapely.get_parts(cut) if not g.is_empty]
        if not spans:
            return []
        b0, b1 = min(spans, key=lambda sp: max(sp[0] - lo, lo - sp[1], 0.0))
        y = min(max(lo, b0), b1)
        return [(y, y)]
    seg = LineString([(x, lo), (x, hi)])
    if workspace.covers(seg):
        return [(lo, hi)]
    inter = workspace.intersection(seg)
    return sorted((g.bounds[1], g.bounds[3]) for g in shapely.get_parts(inter)
                  if not g.is_empty)


def _band_lanes(need: shapely.Geometry, x0: float, x1: float, *, r: float, workspace: Polygon,
                excuse: Callable[[Polygon], bool], depth: int = 0) -> list[np.ndarray]:
    """Lane pieces on the centre line of band [x0, x1] covering ``need`` inside it."""
    _, ylo, _, yhi = need.bounds
    part = shapely.clip_by_rect(need, x0, ylo - 1.0, x1, yhi + 1.0)
    comps = [p for p in shapely.get_parts(part) if isinstance(p, Polygon) and p.area > 0.0]
    comps = [c for c in comps if not (c.area < SLIVER_AREA and excuse(c))]
    if not comps:
        return []
    r_eff = (1.0 - R_MARGIN) * r
    h = 0.5 * (x1 - x0)
    xc = 0.5 * (x0 + x1)
    s = math.sqrt(max(r_eff * r_eff - h * h, 0.0))
    lanes: list[np.ndarray] = []
    clipped = False
    for c in sorted(comps, key=lambda c: c.bounds[1]):
        _, cy0, _, cy1 = c.bounds
        lo, hi = cy0 + s, cy1 - s
        if lo > hi:
            lo = hi = 0.5 * (cy0 + cy1)
        spans = _site_spans(workspace, xc, lo, hi)
        clipped = clipped or spans != [(lo, hi)]
        lanes += [np.array([[xc, a], [xc, b]]) for a, b in spans]
    if clipped and depth < MAX_BISECT:
        target = shapely.union_all(comps)
        rest = target.difference(_footprint(lanes, r_eff))
        if rest.area > COVER_RTOL * max(target.area, 1e-12):
            return [ln for a, b in ((x0, xc), (xc, x1))
                    for ln in _band_lanes(need, a, b, r=r, workspace=workspace, excuse=excuse,
                                          depth=depth + 1)]
    # Pieces of one lane that overlap are one lane.
    merged: list[np.ndarray] = []
    for ln in sorted(lanes, key=lambda ln: (ln[0, 1], ln[1, 1])):
        if merged and ln[0, 1] <= merged[-1][1, 1]:
            merged[-1][1, 1] = max(merged[-1][1, 1], ln[1, 1])
        else:
            merged.append(ln.copy())
    return merged


def service_footprints(service: Sequence[np.ndarray], r: float) -> tuple[np.ndarray, np.ndarray]:
    """Per service segment, what it surely senses and what may excuse a sliver.

    Returns two object arrays of polygons: the segments dilated by
    ``NEED_FRACTION * r`` and by ``SLIVER_FRACTION * r`` (both inside the
    metric's polygonal r-buffer).
    """
    lines = np.array([LineString(s) if np.any(s[0] != s[-1]) else Point(s[0]) for s in service],
                     dtype=object)
    return (shapely.buffer(lines, NEED_FRACTION * r, quad_segs=QUAD_SEGS),
            shapely.buffer(lines, SLIVER_FRACTION * r, quad_segs=QUAD_SEGS))


def strip_lanes(strip: Polygon | MultiPolygon, sensed: shapely.Geometry,
                reach: shapely.Geometry, *, r: float, workspace: Polygon,
                h_max: float | None = None, sensing: shapely.Geometry | None = None
                ) -> list[np.ndarray]:
    """Boustrophedon lane pieces that, with the robot's service, sense the whole strip.

    Parameters
    ----------
    strip : shapely.Polygon or MultiPolygon
        The strip of W [m].
    sensed : shapely geometry
        What the robot's service segments surely sense (the union of the
        first footprints of :func:`service_footprints`; empty without cracks).
    reach : shapely geometry
        The union of the second footprints: a sliver of the strip left
        between the ``sensed`` polygons needs no lane if ``reach`` covers it.
    r : float
        Sensing radius [m].
    workspace : shapely.Polygon
        W; lanes stay inside it.
    h_max : float, optional
        Largest lane half-spacing [m], default ``0.95 r``.
    sensing : shapely geometry, optional
        The strip of S on a site with obstacles (W minus the obstacles;
        ``strip`` and ``workspace`` are then parts of the centre space):
        what the lanes in W leave of it, the obstacles' clearance rings,
        gets lanes beside it (:func:`~doublecover.decomposition.lanes.reach_lanes`).

    Returns
    -------
    list of (2, 2) float arrays
        ``[[x, y_lo], [x, y_hi]]`` (``y_lo == y_hi`` for a point), by x then y.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> site = box(0, 0, 1, 2)
    >>> lanes = strip_lanes(site, Polygon(), Polygon(), r=0.3, workspace=site)
    >>> [np.round(ln[:, 1], 3).tolist() for ln in lanes]
    [[0.163, 1.837], [0.163, 1.837]]
    >>> sensed, reach = map(shapely.union_all,
    ...                     service_footprints([np.array([[0.25, 0.0], [0.25, 2.0]])], 0.3))
    >>> [float(ln[0, 0]) for ln in strip_lanes(site, sensed, reach, r=0.3, workspace=site)]
    [0.75]
    """
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    if strip.is_empty:
        return []
    need = strip.difference(sensed) if not sensed.is_empty else strip
    if need.is_empty or need.area <= 0.0:
        return []
    shapely.prepare(reach)

    def excuse(c: Polygon) -> bool:
        if reach.is_empty:
            return False
        return bool(c.difference(reach).area <= COVER_RTOL * max(c.area, 1e-12))

    x0, _, x1, _ = strip.bounds
    n = max(1, math.ceil((x1 - x0) / (2.0 * h_max) - 1e-12))
    edges = np.linspace(x0, x1, n + 1)
    out: list[np.ndarray] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        out += _band_lanes(need, float(a), float(b), r=r, workspace=workspace, excuse=excuse)
    if sensing is not None and not sensing.is_empty:
        target = sensing.difference(sensed) if not sensed.is_empty else sensing
        rest = target.difference(_footprint(out, R_CHECK * r)) if out else target
        for piece in shapely.get_parts(rest):
            if isinstance(piece, Polygon) and piece.area > COVER_RTOL * max(target.area, 1e-12):
                out += reach_lanes(workspace, piece, r=r, h=h_max)
    return out


def _uncovered(strip: shapely.Geometry, segments: Sequence[Segment], r: float) -> float:
    """Area of the strip its own robot's r-footprint misses [m^2] (the exact check)."""
    if strip.is_empty:
        return 0.0
    if not segments:
        return float(strip.area)
    xy = np.vstack([segments[0].xy] + [s.xy[1:] for s in segments[1:]])
    path = LineString(xy) if len(np.unique(xy, axis=0)) > 1 else Point(xy[0])
    return float(strip.difference(path.buffer(r, quad_segs=QUAD_SEGS)).area)
