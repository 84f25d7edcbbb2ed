"""GeoJSON crack maps and sites, in metres (DESIGN stage 1, "Sites").

A FeatureCollection, a Feature or a bare geometry; every line of at least
two finite ``(x, y)`` positions is one crack polyline.  Features may carry
``properties.role``: ``site`` (a Polygon; its interior rings are obstacles),
``obstacle`` and ``no_go`` (Polygons or MultiPolygons, both obstacles to the
planner) or ``crack`` (the default for lines).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork

__all__ = ["read_geojson_cracks", "read_geojson_site", "GeoSite"]

#: Deepest nesting of GeoJSON objects (FeatureCollection > Feature > geometry).
_MAX_GEOJSON_DEPTH = 8


@dataclass(frozen=True)
class GeoSite:
    """What a GeoJSON map holds: cracks, and optionally the site and its obstacles.

    Attributes
    ----------
    cracks : CrackNetwork
    site : shapely.Polygon or None
        The ``role: site`` polygon's outer ring (its interior rings are
        obstacles), None when the file has none.
    obstacles : tuple of shapely.Polygon
        ``role: obstacle`` and ``role: no_go`` polygons and the site's holes.
    """

    cracks: CrackNetwork
    site: Polygon | None = None
    obstacles: tuple[Polygon, ...] = ()


#: Roles a feature may carry in ``properties.role``.
ROLES = ("site", "obstacle", "no_go", "crack")


def _load_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidScenarioError(f"{path.name} is not valid JSON: {exc}") from None
    except RecursionError:
        raise InvalidScenarioError(
            f"{path.name} is nested too deeply to be GeoJSON (a FeatureCollection of "
            "Features holding LineStrings needs 3 levels)") from None


def read_geojson_cracks(path: Path) -> CrackNetwork:
    """The cracks of a GeoJSON map (refusing one that also holds a site or obstacles)."""
    site = read_geojson_site(path)
    if site.site is not None or site.obstacles:
        raise InvalidScenarioError(
            f"{path.name} holds a site or obstacles as well as cracks: read it with "
            "doublecover.cracks.io.load_site_map")
    return site.cracks


def read_geojson_site(path: Path) -> GeoSite:
    """Cracks, site and obstacles of a GeoJSON file (see :class:`GeoSite`).

    Each Feature's ``properties.role`` is ``site``, ``obstacle``, ``no_go``
    or ``crack``; lines default to ``crack``, polygons need a role.
    """
    data = _load_json(path)
    polylines: list[np.ndarray] = []
    sites: list[Polygon] = []
    obstacles: list[Polygon] = []
    for k, (geom, role) in enumerate(_geometries(data, path.name)):
        gtype = geom.get("type")
        if gtype in ("Polygon", "MultiPolygon"):
            polys = _polygons(geom, k, path.name, role)
            if role == "site":
                sites += polys
            else:
                obstacles += polys
            continue
        if role not in (None, "crack"):
            raise InvalidScenarioError(
                f"{path.name}: geometry {k} is a {gtype} with role {role!r}; a {role} must be "
                "a Polygon or MultiPolygon")
        polylines += _lines(geom, k, path.name)
    if len(sites) > 1:
        raise InvalidScenarioError(f"{path.name}: {len(sites)} site polygons; a map has one site")
    site = None
    if sites:
        site = Polygon(sites[0].exterior)
        obstacles = [Polygon(ring) for ring in sites[0].interiors] + obstacles
    if not polylines:
        raise InvalidScenarioError(f"empty map: {path.name} holds no LineString")
    return GeoSite(CrackNetwork(tuple(polylines)), site, tuple(obstacles))


def _polygons(geom: dict[str, Any], k: int, name: str, role: str | None) -> list[Polygon]:
    """The polygons of a Polygon / MultiPolygon geometry that has a polygon role."""
    gtype = geom.get("type")
    if role not in ("site", "obstacle", "no_go"):
        raise InvalidScenarioError(
            f"{name}: geometry {k} is a {gtype} "
            + ("without properties.role" if role is None else f"with role {role!r}")
            + " (a polygon is the 'site', an 'obstacle' or a 'no_go' zone)")
    coords: Any = geom.get("coordinates")
    polys = [coords] if gtype == "Polygon" else coords
    out = []
    try:
        for rings in polys:
            xy = [np.array([list(c)[:2] for c in ring], dtype=np.float64) for ring in rings]
            if not xy or any(r.ndim != 2 or r.shape[1] != 2 or len(r) < 3 for r in xy):
                raise ValueError
            if not all(np.all(np.isfinite(r)) for r in xy):
                raise InvalidScenarioError(
                    f"{name}: geometry {k} has a NaN or infinite coordinate")
            out.append(Polygon(xy[0], xy[1:]))
    except (TypeError, ValueError, IndexError):
        raise InvalidScenarioError(
            f"{name}: geometry {k} ({gtype}) has malformed coordinates") from None
    for p in out:
        if not p.is_valid or p.area <= 0:
            raise InvalidScenarioError(
                f"{name}: geometry {k} ({role}) is not a valid polygon with area")
    return out


def _lines(geom: dict[str, Any], k: int, name: str) -> list[np.ndarray]:
    """The polylines of a LineString / MultiLineString geometry."""
    gtype = geom.get("type")
    coords: Any = geom.get("coordinates")
    if gtype == "LineString":
        parts = [coords]
    elif gtype == "MultiLineString":
        if not isinstance(coords, list):
            raise InvalidScenarioError(
                f"{name}: geometry {k} (MultiLineString) needs a list of lines as "
                "'coordinates'")
        parts = coords
    else:
        raise InvalidScenarioError(
            f"{name}: geometry {k} is a {gtype}; only LineString and MultiLineString "
            "describe cracks (and Polygons with a role: site, obstacle, no_go)")
    out = []
    for part in parts:
        try:
            xy = np.array([list(c)[:2] for c in part], dtype=np.float64)
        except (TypeError, ValueError, IndexError):
            raise InvalidScenarioError(
                f"{name}: geometry {k} has malformed coordinates") from None
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
            raise InvalidScenarioError(
                f"{name}: geometry {k} needs at least two (x, y) positions")
        if not np.all(np.isfinite(xy)):
            raise InvalidScenarioError(
                f"{name}: geometry {k} has a NaN or infinite coordinate")
        out.append(xy)
    return out


def _geometries(data: Any, name: str, depth: int = 0, role: str | None = None
                ) -> Iterator[tuple[dict[str, Any], str | None]]:
    if not isinstance(data, dict) or "type" not in data:
        raise InvalidScenarioError(f"{name}: not a GeoJSON object (no 'type')")
    if depth > _MAX_GEOJSON_DEPTH:
        raise InvalidScenarioError(
            f"{name}: GeoJSON objects nested more than {_MAX_GEOJSON_DEPTH} deep")
    kind = data["type"]
    if kind == "FeatureCollection":
        features = data.get("features")
        if features is None:
            features = []
        if not isinstance(features, list):
            raise InvalidScenarioError(
                f"{name}: 'features' of a FeatureCollection must be a list, "
                f"got {type(features).__name__}")
        for feat in features:
            yield from _geometries(feat, name, depth + 1)
    elif kind == "Feature":
        geom = data.get("geometry")
        if geom is None:
            raise InvalidScenarioError(f"{name}: a Feature has no geometry")
        props = data.get("properties")
        got = props.get("role") if isinstance(props, dict) else None
        if got is not None and got not in ROLES:
            raise InvalidScenarioError(
                f"{name}: unknown feature role {got!r} (allowed: {', '.join(ROLES)})")
        yield from _geometries(geom, name, depth + 1, got)
    else:
        yield data, role
