"""Seeded sites with obstacles: L-, U-shaped and rectangular sites, columns and islands.

:func:`generate_holey_site` draws a site shape, ``n_obstacles`` obstacles
(rotated rectangles and octagonal columns, some placed on the site's
boundary so that they touch or cut into it, overlapping ones merged by the
scenario), a crack network from :func:`generate_crack_network`, and
optionally a pair of close parallel cracks with an obstacle between them.
The cracks are clipped to where the robot can service them
(:func:`doublecover.sites.crack_clip_zone`) here, so the scenario is built
without warnings; placements that would cut the centre space into pieces are
drawn again.  Same seed, same site.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from doublecover.cracks.generator import generate_crack_network
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork, RobotParams, Scenario, TeamParams
from doublecover.sites import check_obstacles, crack_clip_zone, site_geometry

#: Site shapes :func:`generate_holey_site` draws.
SITE_KINDS = ("rect", "L", "U")
#: Attempts at an obstacle layout that leaves the centre space in one piece.
MAX_TRIES = 50


def site_shape(kind: str, length: float, width: float) -> Polygon:
    """The site polygon of ``kind`` in ``[0, length] x [0, width]`` [m].

    ``"L"`` lacks the top-right 45 % x 45 % corner, ``"U"`` a slot 30 % wide
    and 55 % deep in the middle of its top side.

    >>> round(site_shape("L", 4.0, 4.0).area, 2)
    12.76
    """
    if kind == "rect":
        return box(0.0, 0.0, length, width)
    if kind == "L":
        return Polygon([(0, 0), (length, 0), (length, 0.55 * width), (0.55 * length, 0.55 * width),
                        (0.55 * length, width), (0, width)])
    if kind == "U":
        a, b, d = 0.35 * length, 0.65 * length, 0.45 * width
        return Polygon([(0, 0), (length, 0), (length, width), (b, width), (b, d), (a, d),
                        (a, width), (0, width)])
    raise InvalidScenarioError(f"site kind must be one of {', '.join(SITE_KINDS)}, got {kind!r}")


def _obstacle(gen: np.random.Generator, site: Polygon, touching: bool) -> Polygon:
    """One obstacle: a rotated rectangle or an octagonal column, inside or on the boundary."""
    if touching:
        ring = site.exterior
        c = np.asarray(ring.interpolate(gen.uniform(0, ring.length)).coords[0])
    else:
        minx, miny, maxx, maxy = site.bounds
        while True:
            c = gen.uniform([minx, miny], [maxx, maxy])
            if site.contains(Point(c)):
                break
    if gen.uniform() < 0.35:
        rad = gen.uniform(0.08, 0.22)
        return Point(c).buffer(rad, quad_segs=2)
    w, h = gen.uniform(0.15, 0.7), gen.uniform(0.15, 0.5)
    rect = box(c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2)
    return affinity.rotate(rect, float(gen.uniform(0, 180)), origin=(c[0], c[1]))


def _close_pair(gen: np.random.Generator, site: Polygon, robot: RobotParams
                ) -> tuple[Polygon, list[np.ndarray]] | None:
    """A thin obstacle with two parallel cracks just outside its clip zone, or None."""
    c_reach = (robot.centre_clearance / math.cos(math.pi / 16) + robot.a) / math.cos(math.pi / 16)
    for _ in range(MAX_TRIES):
        minx, miny, maxx, maxy = site.bounds
        c = gen.uniform([minx + 0.8, miny + 0.8], [maxx - 0.8, maxy - 0.8])
        ang = float(gen.uniform(0, 180))
        half_w, half_l = gen.uniform(0.05, 0.12), gen.uniform(0.4, 0.7)
        ob = affinity.rotate(box(c[0] - half_w, c[1] - half_l, c[0] + half_w, c[1] + half_l),
                             ang, origin=(c[0], c[1]))
        off = half_w + c_reach + gen.uniform(0.02, 0.06)
        lines = [affinity.rotate(LineString([(c[0] + s * off, c[1] - half_l - 0.2),
                                             (c[0] + s * off, c[1] + half_l + 0.2)]),
                                 ang, origin=(c[0], c[1])) for s in (-1.0, 1.0)]
        if site.buffer(-0.05).contains(ob) and all(site.buffer(-0.05).contains(ln)
                                                   for ln in lines):
            return ob, [np.asarray(shapely.segmentize(ln, 0.05).coords) for ln in lines]
    return None


def _clipped(polylines: Sequence[np.ndarray], zone: shapely.Geometry, a: float
             ) -> list[np.ndarray]:
    """The cracks minus the clip zone, pieces shorter than ``2 a`` dropped."""
    out = []
    for pl in polylines:
        rest = LineString(pl).difference(zone) if not zone.is_empty else LineString(pl)
        for g in shapely.get_parts(shapely.line_merge(rest) if rest.geom_type
                                   == "MultiLineString" else rest):
            if isinstance(g, LineString) and g.length >= 2 * a:
                out.append(np.asarray(g.coords))
    return out


def generate_holey_site(
    kind: str = "rect",
    *,
    n_obstacles: int = 3,
    size: tuple[float, float] = (4.7, 4.5),
    density: float = 50.0,
    rng: np.random.Generator | int | None = None,
    touching: float = 0.3,
    close_cracks: bool = False,
    robot: RobotParams | None = None,
    team: TeamParams | None = None,
) -> Scenario:
    """A seeded site with obstacles and cracks.

    Parameters
    ----------
    kind : {"rect", "L", "U"}
        Site shape (:func:`site_shape`).
    n_obstacles : int
        Obstacles drawn (overlapping ones are merged by the scenario).
    size : (float, float)
        Bounding box of the site [m].
    density : float
        Crack density label of :func:`generate_crack_network`.
    rng : numpy Generator, int or None
        Same seed, same site.
    touching : float
        Probability that an obstacle sits on the site's boundary.
    close_cracks : bool
        Add a thin obstacle between two close parallel cracks.
    robot, team : optional
        Robot and team parameters (default: the paper's, N = 3).

    Raises
    ------
    InvalidScenarioError
        Bad settings, or no obstacle layout that keeps the centre space
        in one piece within :data:`MAX_TRIES` draws.

    Examples
    --------
    >>> sc = generate_holey_site("L", n_obstacles=4, rng=3)
    >>> len(sc.obstacles), sc.sensing_region.area < sc.workspace.area
    (4, True)
    """
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, int) or n_obstacles < 0:
        raise InvalidScenarioError(f"the number of obstacles must be >= 0, got {n_obstacles!r}")
    robot = RobotParams() if robot is None else robot
    team = TeamParams() if team is None else team
    gen = np.random.default_rng(rng)
    site = site_shape(kind, *size)
    cracks = list(generate_crack_network(site, density=density, distribution="uniform",
                                         rng=gen, kappa_max=robot.kappa_max).polylines)
    fixed: list[Polygon] = []
    if close_cracks:
        pair = _close_pair(gen, site, robot)
        if pair is not None:
            fixed.append(pair[0])
            cracks += pair[1]
    for _ in range(MAX_TRIES):
        obstacles = fixed + [_obstacle(gen, site, bool(gen.uniform() < touching))
                             for _ in range(n_obstacles)]
        try:
            merged = check_obstacles(site, obstacles)
            geom = site_geometry(site, merged, clearance=robot.centre_clearance, r=robot.r)
        except InvalidScenarioError:
            continue
        kept = _clipped(cracks, crack_clip_zone(merged, robot.centre_clearance, robot.a),
                        robot.a)
        grown = geom.centre_space.buffer(1e-9)
        kept = [pl for pl in kept if grown.covers(LineString(pl))]
        if kept:
            return Scenario(workspace=site, cracks=CrackNetwork(tuple(kept)), robot=robot,
                            team=team, obstacles=tuple(obstacles),
                            name=f"holey-{kind}-k{n_obstacles}")
    raise InvalidScenarioError(
        f"no layout of {n_obstacles} obstacles on the {kind} site keeps the centre space in "
        f"one piece with cracks to service ({MAX_TRIES} draws)")
