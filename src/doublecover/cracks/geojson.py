"""GeoJSON crack maps: LineStrings and MultiLineStrings in metres (DESIGN stage 1).

A FeatureCollection, a Feature or a bare geometry; every line of at least
two finite ``(x, y)`` positions is one crack polyline.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import CrackNetwork

__all__: list[str] = []

#: Deepest nesting of GeoJSON objects (FeatureCollection > Feature > geometry).
_MAX_GEOJSON_DEPTH = 8


def _read_geojson(path: Path) -> CrackNetwork:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidScenarioError(f"{path.name} is not valid JSON: {exc}") from None
    except RecursionError:
        raise InvalidScenarioError(
            f"{path.name} is nested too deeply to be GeoJSON (a FeatureCollection of "
            "Features holding LineStrings needs 3 levels)") from None
    polylines: list[np.ndarray] = []
    for k, geom in enumerate(_geometries(data, path.name)):
        gtype = geom.get("type")
        coords: Any = geom.get("coordinates")
        if gtype == "LineString":
            parts = [coords]
        elif gtype == "MultiLineString":
            if not isinstance(coords, list):
                raise InvalidScenarioError(
                    f"{path.name}: geometry {k} (MultiLineString) needs a list of lines as "
                    "'coordinates'")
            parts = coords
        else:
            raise InvalidScenarioError(
                f"{path.name}: geometry {k} is a {gtype}; only LineString and MultiLineString "
                "describe cracks")
        for part in parts:
            try:
                xy = np.array([list(c)[:2] for c in part], dtype=np.float64)
            except (TypeError, ValueError, IndexError):
                raise InvalidScenarioError(
                    f"{path.name}: geometry {k} has malformed coordinates") from None
            if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
                raise InvalidScenarioError(
                    f"{path.name}: geometry {k} needs at least two (x, y) positions")
            if not np.all(np.isfinite(xy)):
                raise InvalidScenarioError(
                    f"{path.name}: geometry {k} has a NaN or infinite coordinate")
            polylines.append(xy)
    if not polylines:
        raise InvalidScenarioError(f"empty map: {path.name} holds no LineString")
    return CrackNetwork(tuple(polylines))


def _geometries(data: Any, name: str, depth: int = 0) -> Iterator[dict[str, Any]]:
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
        yield from _geometries(geom, name, depth + 1)
    else:
        yield data
