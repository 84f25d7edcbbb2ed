"""Sites with obstacles: what the robot centre may use and what must be sensed.

A site is the workspace W with obstacles O_1 .. O_k (lamp posts, islands,
drains, columns; no-go zones are obstacles too).  The choices, fixed here for
every stage:

- **Sensed**: ``S = W minus the obstacles`` (uninflated) is what must be
  sensed; sensor coverage is measured on S.
- **Driven**: the robot centre stays in the *centre space*
  ``F = W minus the obstacles inflated by the clearance c``.  The outer wall
  is not shrunk (as without obstacles: lanes and service paths may touch
  W's boundary), so only obstacles are inflated.
- **Inflation**: overlapping obstacles are merged, then buffered by
  ``c / cos(pi / 16)`` with 4 segments per quarter circle, so that every
  point of the polygonal inflation's boundary is at least c from the
  obstacles (a polygonal circle of the plain radius c would cut the corners
  by up to 2 %).
- **Cracks**: the robot centre drives within ``a`` of a crack while
  servicing it, so the part of a crack closer than about ``c + a`` to an
  obstacle (:func:`crack_clip_zone`) cannot be serviced: it is clipped with a
  :class:`~doublecover.errors.ObstacleWarning`; a crack wholly inside an
  obstacle, or wholly within that distance of one, is an error.
- **Reachability**: F must be one piece.  When obstacles cut it into
  several, the largest is kept if nothing outside it needs the robot (no
  crack, and every point of S that it leaves unsensed is within r of it
  up to :data:`UNREACHABLE_FRACTION` of area(S)); otherwise the site is an
  error naming the piece that must be sensed but cannot be reached.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon

from doublecover.errors import InvalidScenarioError, ObstacleWarning

#: Segments per quarter circle of the obstacle inflation (few vertices keep
#: the Morse decomposition small; the radius is raised to make up for it).
INFLATE_QUAD_SEGS = 4
#: Radius factor so that the polygonal buffer's chords stay at least the radius away.
_CHORD = 1.0 / math.cos(math.pi / (4 * INFLATE_QUAD_SEGS))
#: Default clearance margin on top of half the body size D [m].
CLEARANCE_MARGIN = 0.02
#: Share of area(S) that pieces of the centre space cut off from the main one
#: may leave unsensed before the site is refused.
UNREACHABLE_FRACTION = 1e-3


def default_clearance(D: float) -> float:
    """The default robot clearance [m]: half the body size D plus :data:`CLEARANCE_MARGIN`.

    >>> round(default_clearance(0.186), 3)
    0.113
    """
    return 0.5 * D + CLEARANCE_MARGIN


def inflation_width(clearance: float) -> float:
    """Farthest the inflated obstacles reach beyond the obstacles [m].

    >>> round(inflation_width(0.1), 4)
    0.102
    """
    return max(clearance, 0.0) * _CHORD


def inflate(obstacles: shapely.Geometry, clearance: float) -> Polygon | MultiPolygon:
    """The obstacles grown so that every boundary point is at least ``clearance`` away [m]."""
    if obstacles.is_empty:
        return Polygon()
    if clearance <= 0:
        return _polygonal(obstacles)
    return _polygonal(obstacles.buffer(clearance * _CHORD, quad_segs=INFLATE_QUAD_SEGS))


def crack_clip_zone(obstacles: shapely.Geometry, clearance: float, a: float
                    ) -> Polygon | MultiPolygon:
    """Where a crack cannot be serviced: within about ``clearance + a`` of an obstacle.

    A service path lies within ``a`` of its crack, and the inflation's
    polygonal boundary is between ``c`` and ``c / cos(pi/16)`` away; a crack
    outside this zone therefore has a service path outside the inflation.
    """
    if obstacles.is_empty:
        return Polygon()
    reach = (max(clearance, 0.0) * _CHORD + a) * _CHORD * (1.0 + 1e-6)
    return _polygonal(obstacles.buffer(reach, quad_segs=INFLATE_QUAD_SEGS))


def _polygonal(geom: shapely.Geometry) -> Polygon | MultiPolygon:
    parts = [p for p in shapely.get_parts(geom) if isinstance(p, Polygon) and p.area > 0]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def _fmt(p: np.ndarray | Sequence[float]) -> str:
    return f"({float(p[0]):.3f}, {float(p[1]):.3f})"


@dataclass(frozen=True)
class SiteGeometry:
    """The derived geometry of a site with obstacles, in the scenario's frame.

    Attributes
    ----------
    obstacles : Polygon or MultiPolygon
        The obstacles merged and clipped to W (empty without obstacles).
    inflated : Polygon or MultiPolygon
        The obstacles inflated by the clearance.
    sensing : Polygon
        S = W minus the obstacles: what must be sensed.
    centre_space : Polygon
        F = W minus the inflated obstacles: where the robot centre may be.
    """

    obstacles: Polygon | MultiPolygon
    inflated: Polygon | MultiPolygon
    sensing: Polygon | MultiPolygon
    centre_space: Polygon


def check_obstacles(workspace: Polygon, obstacles: Sequence[Polygon]) -> Polygon | MultiPolygon:
    """The obstacles validated, clipped to W and merged.

    Raises
    ------
    InvalidScenarioError
        An obstacle that is not a valid polygon with area, or that lies
        outside the site.
    """
    parts = []
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, Polygon) or ob.is_empty:
            raise InvalidScenarioError(f"obstacle {i} must be a non-empty polygon")
        xy = shapely.get_coordinates(ob)
        if not np.all(np.isfinite(xy)):
            raise InvalidScenarioError(f"obstacle {i} has a non-finite coordinate")
        if not ob.is_valid or ob.area <= 0:
            raise InvalidScenarioError(
                f"obstacle {i} is not a valid polygon with area: {shapely.is_valid_reason(ob)}")
        inside = ob.intersection(workspace)
        if inside.area <= 1e-9 * ob.area:
            raise InvalidScenarioError(
                f"obstacle {i} at {_fmt(np.asarray(ob.representative_point().coords[0]))} "
                "lies outside the site")
        parts.append(inside)
    return _polygonal(shapely.union_all(parts)) if parts else Polygon()


def site_geometry(workspace: Polygon, obstacles: Polygon | MultiPolygon, *, clearance: float,
                  r: float) -> SiteGeometry:
    """S, F and the inflation of merged obstacles (see the module notes).

    Raises
    ------
    InvalidScenarioError
        When the obstacles leave no room for the robot centre, or cut the
        site into pieces that must be sensed but cannot be reached.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> g = site_geometry(box(0, 0, 4, 3), box(1, 1, 2, 2), clearance=0.1, r=0.25)
    >>> round(g.sensing.area, 3), len(g.centre_space.interiors)
    (11.0, 1)
    """
    if obstacles.is_empty:
        return SiteGeometry(obstacles, Polygon(), workspace, workspace)
    inflated = inflate(obstacles, clearance)
    sensing = _polygonal(workspace.difference(obstacles))
    pieces = sorted((p for p in shapely.get_parts(_polygonal(workspace.difference(inflated)))
                     if not p.is_empty), key=lambda p: (-p.area, p.bounds))
    if not pieces:
        raise InvalidScenarioError(
            f"the obstacles and the robot's clearance ({clearance:.3f} m) leave no room "
            "for the robot centre")
    main = pieces[0]
    if len(pieces) > 1:
        lost = sensing.difference(main.buffer(r * (1.0 - 1e-3), quad_segs=16))
        if lost.area > UNREACHABLE_FRACTION * sensing.area:
            worst = max(pieces[1:], key=lambda p: p.intersection(lost.buffer(1e-9)).area)
            raise InvalidScenarioError(
                f"the obstacles cut the site into {len(pieces)} pieces the robot centre cannot "
                f"pass between (clearance {clearance:.3f} m): the piece at "
                f"{_fmt(np.asarray(worst.representative_point().coords[0]))} "
                f"({worst.area:.3g} m^2) must be sensed but cannot be reached")
    return SiteGeometry(obstacles, inflated, sensing, main)


def clip_cracks(polylines: Sequence[np.ndarray], obstacles: Sequence[Polygon],
                zone: Polygon | MultiPolygon, centre_space: Polygon, *, clearance: float
                ) -> tuple[np.ndarray, ...]:
    """The cracks without their parts in ``zone``, warning once per clipped crack.

    Raises
    ------
    InvalidScenarioError
        A crack wholly inside an obstacle, or wholly in the zone, or in a
        piece of the centre space the robot cannot reach.
    """
    if zone.is_empty:
        return tuple(polylines)
    # The test zone is a hair smaller than the clip zone, so that cracks
    # already clipped (a scenario validated again) are not clipped twice.
    test = zone.buffer(-1e-7 * max(1.0, math.sqrt(zone.area)))
    shapely.prepare(test)
    out: list[np.ndarray] = []
    for i, pl in enumerate(polylines):
        line = LineString(pl)
        if not test.intersects(line):
            out.append(pl)
            continue
        dist = [float(ob.distance(line)) for ob in obstacles]
        obs = [k for k, d in enumerate(dist) if d < 1e-12]
        name = obs[0] if obs else int(np.argmin(dist)) if dist else 0
        inside_any = shapely.union_all([obstacles[k] for k in obs]) if obs else Polygon()
        if obs and inside_any.buffer(1e-9).covers(line):
            raise InvalidScenarioError(f"crack {i} lies wholly inside obstacle {name}")
        rest = line.difference(zone)
        pieces = [np.asarray(g.coords) for g in shapely.get_parts(shapely.line_merge(rest))
                  if isinstance(g, LineString) and g.length > 1e-9]
        if not pieces:
            raise InvalidScenarioError(
                f"crack {i} lies wholly within the robot's clearance ({clearance:.3f} m plus "
                f"the filling radius) of obstacle {name}: it cannot be serviced")
        dropped = line.length - sum(float(LineString(p).length) for p in pieces)
        warnings.warn(
            f"crack {i} crosses or nears obstacle {name}: {dropped:.3f} m of it within the "
            f"robot's clearance ({clearance:.3f} m plus the filling radius) are not serviced",
            ObstacleWarning, stacklevel=4)
        out += pieces
    grown = centre_space.buffer(1e-9)
    shapely.prepare(grown)
    off = [k for k, pl in enumerate(out) if not grown.covers(LineString(pl))]
    if off:
        p = out[off[0]][0]
        raise InvalidScenarioError(
            f"a crack at {_fmt(p)} lies in a part of the site the obstacles cut off: "
            "the robot centre cannot reach it")
    return tuple(out)
