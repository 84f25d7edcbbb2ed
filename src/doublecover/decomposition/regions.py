"""Stage 3: A_c (the service paths dilated by r) and A_w = W minus A_c."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from doublecover.errors import InvalidScenarioError
from doublecover.geometry import QUAD_SEGS

#: Grid [m] that A_w is snapped to before critical points are searched.
GRID = 1e-6


def polygonal_part(geom: shapely.Geometry) -> Polygon | MultiPolygon:
    """The polygonal part of ``geom`` (lines and points left by overlays dropped)."""
    parts = [q for p in shapely.get_parts(geom) for q in shapely.get_parts(p)
             if isinstance(q, Polygon) and not q.is_empty]
    if not parts:
        return Polygon()
    if len(parts) == 1:
        return parts[0]
    return MultiPolygon(parts)


def check_inputs(workspace: Polygon, service_lines: Sequence[np.ndarray], r: float
                 ) -> list[np.ndarray]:
    """The service lines as float arrays; named errors for a bad workspace, radius or line."""
    if not isinstance(workspace, Polygon) or workspace.is_empty:
        raise InvalidScenarioError("workspace must be a non-empty shapely Polygon")
    if not workspace.is_valid:
        raise InvalidScenarioError(
            f"workspace polygon is invalid: {shapely.is_valid_reason(workspace)}")
    if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
        raise InvalidScenarioError(f"sensing radius r must be a positive number, got {r!r}")
    lines = []
    for i, line in enumerate(service_lines):
        a = np.asarray(line, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
            raise InvalidScenarioError(
                f"service line {i} must be a (K, 2) array with K >= 1, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidScenarioError(f"service line {i} has NaN or infinite coordinates")
        lines.append(a)
    return lines


def sensed_region(workspace: Polygon, lines: Sequence[np.ndarray], r: float
                  ) -> Polygon | MultiPolygon:
    """A_c: every service line dilated by r (round caps), clipped to W."""
    if not lines:
        return Polygon()
    geoms = [LineString(a) if len(np.unique(a, axis=0)) > 1 else Point(a[0]) for a in lines]
    dilated = shapely.buffer(np.array(geoms, dtype=object), r, quad_segs=QUAD_SEGS)
    return polygonal_part(shapely.intersection(shapely.union_all(dilated), workspace))


def free_region(workspace: Polygon, sensed: Polygon | MultiPolygon) -> Polygon | MultiPolygon:
    """A_w = W minus A_c, snapped to :data:`GRID`.

    Snapping removes the near-coincident vertices and needle slivers that the
    overlay of many polygonal arcs leaves, which would otherwise each become
    a critical point.  The second call drops the grid from the geometry's
    precision model, or every later buffer / overlay on A_w or its cells
    would snap to it.
    """
    raw = workspace.difference(sensed) if not sensed.is_empty else workspace
    with np.errstate(divide="ignore", invalid="ignore"):
        # GEOS's snapping reports harmless divisions (grid size 0 drops the
        # precision model again) through numpy's floating-point flags.
        return polygonal_part(shapely.set_precision(shapely.set_precision(raw, GRID), 0.0))
