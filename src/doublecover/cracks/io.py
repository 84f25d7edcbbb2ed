"""Reading crack maps: raster images, MATLAB skeletons and GeoJSON (DESIGN stage 1).

:func:`load_crack_map` checks the shared settings and dispatches on the
file's suffix:

- raster maps (``.png``, ``.jpg``, ``.jpeg``, ``.mat``, ``.npy``) to
  :mod:`doublecover.cracks.raster` (the crack mask, the guards against images
  that are not crack maps, thinning and placement in the world), which traces
  the skeleton with :mod:`doublecover.cracks.skeleton` (paths between
  junctions and ends, junction clusters, spur pruning);
- GeoJSON (``.geojson``, ``.json``) to :mod:`doublecover.cracks.geojson`.

Scale rules (``s`` in m/px, canvas ``W x H`` px):

- ``scale`` only: the workspace is the canvas, ``[0, W s] x [0, H s]``;
- ``workspace`` only: the canvas is fitted uniformly into the workspace's
  bounding box, ``s = min(l / W, w / H)``, and centred in it;
- both: both as given, the canvas's lower-left corner at the world origin;
- neither: the workspace is the paper's ``PAPER_WORKSPACE`` rectangle and the
  canvas is fitted into it (about 1.54 mm/px for the shared 3048 x 2896 maps).

GeoJSON (``.geojson``, ``.json``) holds LineStrings / MultiLineStrings in
metres (a FeatureCollection, a Feature or a bare geometry); ``scale`` is
ignored and the workspace defaults to ``PAPER_WORKSPACE``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shapely import affinity
from shapely.geometry import Polygon, box

from doublecover.cracks.geojson import read_geojson_cracks, read_geojson_site
from doublecover.cracks.raster import (
    _IMAGE_SUFFIXES,
    _MAT_SUFFIXES,
    _NPY_SUFFIXES,
    DEFAULT_MIN_SPUR,
    MAX_LARGE_IMAGE_PIXELS,
    RasterFrame,
    check_crack_mask,
    raster_to_network,
    read_raster_mask,
)
from doublecover.cracks.raster import frame_for as frame_for
from doublecover.errors import InvalidScenarioError
from doublecover.scenario import PAPER_WORKSPACE, CrackNetwork

__all__ = ["check_crack_mask", "load_crack_map", "load_site_map", "SiteMap", "mask_obstacles",
           "raster_to_network", "read_raster_mask",
           "RasterFrame", "DEFAULT_MIN_SPUR"]

_GEOJSON_SUFFIXES = {".geojson", ".json"}


def load_crack_map(
    path: str | Path,
    *,
    workspace: Polygon | None = None,
    scale: float | None = None,
    min_spur: float = DEFAULT_MIN_SPUR,
    large_image: bool = False,
    progress: bool = False,
) -> tuple[CrackNetwork, Polygon]:
    """Read a crack map and place it in the world.

    Parameters
    ----------
    path : str or Path
        ``.png`` / ``.jpg`` / ``.jpeg`` image, ``.mat`` skeleton (array
        ``crackGen`` or else the only 2-D numeric array), or ``.geojson`` /
        ``.json`` LineStrings in metres, or ``.npy`` crack mask (2-D bool or
        uint8, non-zero = crack; memory-mapped and thinned tile by tile, up to
        :data:`~doublecover.cracks.raster.MAX_LARGE_IMAGE_PIXELS` pixels).
    workspace : shapely.Polygon, optional
        The workspace W [m]; see the module docstring for the defaults.
    scale : float, optional
        Metres per pixel for raster maps (> 0); ignored for GeoJSON.
    min_spur : float
        Spurs (junction-to-tip branches) and isolated fragments shorter than
        this are dropped from raster maps [m]; the design prunes at the
        robot's filling radius ``a``, which is the default's value.
    large_image : bool
        Accept PNG/JPG images up to
        :data:`~doublecover.cracks.raster.MAX_LARGE_IMAGE_PIXELS` pixels
        instead of :data:`~doublecover.scenario.MAX_IMAGE_PIXELS` (decoded
        once, then thinned in tiles; the guards against noise still apply).
    progress : bool
        Show a progress bar over the tiles of a large mask (stderr).

    Returns
    -------
    cracks : CrackNetwork
        One polyline per skeleton path (junction/end to junction/end).
    workspace : shapely.Polygon

    Raises
    ------
    InvalidScenarioError
        Unreadable file, unknown suffix, empty map, non-finite coordinates,
        non-positive scale, a GeoJSON geometry that is not a line, or a raster
        that is too large or not a crack mask (:func:`check_crack_mask`).

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> fc = {"type": "LineString", "coordinates": [[0.5, 0.5], [1.5, 0.5]]}
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.geojson"
    >>> _ = p.write_text(json.dumps(fc))
    >>> net, ws = load_crack_map(p)
    >>> round(net.length, 3), ws.bounds
    (1.0, (0.0, 0.0, 4.7, 4.5))
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if scale is not None and not (isinstance(scale, (int, float)) and math.isfinite(scale)
                                  and scale > 0):
        raise InvalidScenarioError(f"scale must be a positive number of m/px, got {scale}")
    if workspace is not None:
        _check_workspace(workspace)
    if suffix in _GEOJSON_SUFFIXES:
        net = read_geojson_cracks(p)
        return net, workspace if workspace is not None else box(0.0, 0.0, *PAPER_WORKSPACE)
    if suffix not in _IMAGE_SUFFIXES | _MAT_SUFFIXES | _NPY_SUFFIXES:
        raise InvalidScenarioError(
            f"unknown crack map type '{p.suffix}' for {p.name} "
            "(expected .png, .jpg, .jpeg, .mat, .npy, .geojson or .json)")
    mask = read_raster_mask(p, large_image=large_image)
    large = large_image or suffix in _NPY_SUFFIXES
    net, ws = raster_to_network(mask, workspace=workspace, scale=scale, min_spur=min_spur,
                                skeletonized=False, name=p.name, progress=progress,
                                max_pixels=MAX_LARGE_IMAGE_PIXELS if large else None)
    return net, ws


@dataclass(frozen=True)
class SiteMap:
    """A crack map placed in the world with its site and obstacles.

    Attributes
    ----------
    cracks : CrackNetwork
    workspace : shapely.Polygon
        The site W [m] (its holes moved to ``obstacles``).
    obstacles : tuple of shapely.Polygon
        Obstacles and no-go zones [m].
    """

    cracks: CrackNetwork
    workspace: Polygon
    obstacles: tuple[Polygon, ...] = ()


def load_site_map(
    path: str | Path,
    *,
    workspace: Polygon | None = None,
    scale: float | None = None,
    min_spur: float = DEFAULT_MIN_SPUR,
    obstacles_mask: str | Path | None = None,
    large_image: bool = False,
    progress: bool = False,
) -> SiteMap:
    """:func:`load_crack_map` (its ``large_image`` and ``progress`` too) plus the site's obstacles.

    GeoJSON FeatureCollections may carry a ``site`` polygon (used as W
    unless ``workspace`` is given) and ``obstacle`` / ``no_go`` polygons
    (:mod:`doublecover.cracks.geojson`).  A raster map may come with
    ``obstacles_mask``, an image of the same pixel size in the same frame
    whose non-zero pixels are obstacles.

    Raises
    ------
    InvalidScenarioError
        As :func:`load_crack_map`; an obstacle mask for a GeoJSON map, or
        one of another size, unreadable, or without any obstacle pixel.
    """
    p = Path(path)
    if p.suffix.lower() in _GEOJSON_SUFFIXES:
        if obstacles_mask is not None:
            raise InvalidScenarioError(
                "--obstacles takes a mask for an image map; a GeoJSON map gives its obstacles "
                "as features with role 'obstacle'")
        if workspace is not None:
            _check_workspace(workspace)
        geo = read_geojson_site(p)
        ws = workspace if workspace is not None else (
            geo.site if geo.site is not None else box(0.0, 0.0, *PAPER_WORKSPACE))
        return SiteMap(geo.cracks, ws, geo.obstacles)
    net, ws = load_crack_map(p, workspace=workspace, scale=scale, min_spur=min_spur,
                             large_image=large_image, progress=progress)
    if obstacles_mask is None:
        return SiteMap(net, ws)
    mask = read_raster_mask(p)
    frame = frame_for(mask.shape, workspace=workspace, scale=scale)
    return SiteMap(net, ws, mask_obstacles(Path(obstacles_mask), mask.shape, frame))


def mask_obstacles(path: Path, shape: tuple[int, ...], frame: RasterFrame
                   ) -> tuple[Polygon, ...]:
    """The obstacles of a mask image (non-zero pixels) in the crack map's frame [m]."""
    import numpy as np
    import shapely

    from doublecover.cracks.raster import read_image_grey

    if not path.exists():
        raise InvalidScenarioError(f"cannot read obstacle mask {path}: no such file")
    grey = np.asarray(read_image_grey(path))
    if grey.shape[:2] != tuple(shape[:2]):
        raise InvalidScenarioError(
            f"the obstacle mask {path.name} is {grey.shape[1]} x {grey.shape[0]} px, the crack "
            f"map {shape[1]} x {shape[0]} px: they must share one pixel frame")
    on = grey != 0
    if not on.any():
        raise InvalidScenarioError(f"the obstacle mask {path.name} has no obstacle pixel")
    # Pixel boxes in integer pixel units (exact unions), then scaled into the world.
    boxes = []
    height = on.shape[0]
    for row in np.flatnonzero(on.any(axis=1)):
        line = np.concatenate([[False], on[row], [False]])
        d = np.diff(line.astype(np.int8))
        y0 = float(height - row - 1)
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
            boxes.append(box(float(a), y0, float(b), y0 + 1.0))
    merged = shapely.simplify(shapely.union_all(boxes), 0.0)
    world = affinity.affine_transform(merged, [frame.scale, 0.0, 0.0, frame.scale,
                                               float(frame.origin[0]), float(frame.origin[1])])
    return tuple(g for g in shapely.get_parts(world) if isinstance(g, Polygon))


def _check_workspace(ws: Any) -> None:
    if not isinstance(ws, Polygon) or ws.is_empty or not ws.is_valid or ws.area <= 0:
        raise InvalidScenarioError("the workspace must be a valid polygon with positive area")

