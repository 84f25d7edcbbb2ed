"""Reading crack maps: raster images, MATLAB skeletons and GeoJSON (DESIGN stage 1).

Raster maps (``.png``, ``.jpg``, ``.jpeg``, ``.mat``) go through

1. a binary crack mask: grey images are thresholded half-way between their
   darkest and lightest value and the *minority* side is the crack, so both
   dark-on-light and light-on-dark maps work; an alpha channel is composited
   onto white first; for ``.mat`` files every non-zero entry is crack;
2. :func:`skimage.morphology.skeletonize` (the shared PNGs draw anti-aliased
   ~5 px lines, the ``.mat`` files are already 1-2 px thin);
3. the pixel graph of the skeleton from :func:`skan.csr.skeleton_to_csgraph`
   (8-connected, junction clusters reduced to their minimum spanning tree),
   traced here into paths between junctions and ends.  ``skan.Skeleton``
   builds the same paths, but its numba ``jitclass`` and path walker are not
   cached on disk and cost ~2 s of JIT compilation on the first call of each
   process; the pixel-graph kernels are cached, and tracing ~10^4 pixels in
   Python takes ~20 ms, so the cold first call stays near the warm one;
   before tracing, masks that are not crack drawings are refused within a
   second or two (:func:`check_crack_mask`, then the skeleton's length):
   more than :data:`~doublecover.scenario.MAX_IMAGE_PIXELS` pixels, more
   than :data:`~doublecover.scenario.MAX_CRACK_FRACTION` of them crack, more
   connected components than
   :data:`~doublecover.scenario.MAX_COMPONENTS_PER_SIDE` per image side, or
   a skeleton longer than :data:`~doublecover.scenario.MAX_SKELETON_SIDES`
   image sides (noise images and photographs, whose tracing would take
   minutes and gigabytes);
4. spur pruning: a branch from a junction to a free end shorter than
   ``min_spur`` is removed (repeatedly, never emptying a junction), as is any
   connected fragment shorter than ``min_spur``;
5. pixel centres (row, col) to metres, y up: ``x = x0 + (col + 0.5) s``,
   ``y = y0 + (H - row - 0.5) s``.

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

import json
import math
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Polygon, box

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import (
    MAX_COMPONENTS_PER_SIDE,
    MAX_CRACK_FRACTION,
    MAX_IMAGE_PIXELS,
    MAX_SKELETON_SIDES,
    MIN_COMPONENT_LIMIT,
    PAPER_WORKSPACE,
    CrackNetwork,
    RobotParams,
)

__all__ = ["check_crack_mask", "load_crack_map", "raster_to_network", "read_raster_mask",
           "RasterFrame"]

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg"}
_MAT_SUFFIXES = {".mat"}
_GEOJSON_SUFFIXES = {".geojson", ".json"}

#: Default spur / fragment length [m]: the default robot's filling radius a
#: (the CLI passes the configured ``robot.a``).
DEFAULT_MIN_SPUR = RobotParams().a
#: Deepest nesting of GeoJSON objects (FeatureCollection > Feature > geometry).
_MAX_GEOJSON_DEPTH = 8


@dataclass(frozen=True)
class RasterFrame:
    """Placement of a ``W x H`` px canvas in the world.

    Attributes
    ----------
    scale : float
        Metres per pixel.
    origin : (2,) float array [m]
        World position of the canvas's lower-left corner.
    workspace : shapely.Polygon
        The workspace that goes with the map.
    """

    scale: float
    origin: np.ndarray
    workspace: Polygon

    def to_world(self, rows: np.ndarray, cols: np.ndarray, height_px: int) -> np.ndarray:
        """Pixel centres (row, col) to world ``(x, y)`` [m], row 0 at the top."""
        x = self.origin[0] + (np.asarray(cols, float) + 0.5) * self.scale
        y = self.origin[1] + (height_px - np.asarray(rows, float) - 0.5) * self.scale
        return np.column_stack((x, y))


def load_crack_map(
    path: str | Path,
    *,
    workspace: Polygon | None = None,
    scale: float | None = None,
    min_spur: float = DEFAULT_MIN_SPUR,
) -> tuple[CrackNetwork, Polygon]:
    """Read a crack map and place it in the world.

    Parameters
    ----------
    path : str or Path
        ``.png`` / ``.jpg`` / ``.jpeg`` image, ``.mat`` skeleton (array
        ``crackGen`` or else the only 2-D numeric array), or ``.geojson`` /
        ``.json`` LineStrings in metres.
    workspace : shapely.Polygon, optional
        The workspace W [m]; see the module docstring for the defaults.
    scale : float, optional
        Metres per pixel for raster maps (> 0); ignored for GeoJSON.
    min_spur : float
        Spurs (junction-to-tip branches) and isolated fragments shorter than
        this are dropped from raster maps [m]; the design prunes at the
        robot's filling radius ``a``, which is the default's value.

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
        net = _read_geojson(p)
        return net, workspace if workspace is not None else box(0.0, 0.0, *PAPER_WORKSPACE)
    if suffix not in _IMAGE_SUFFIXES | _MAT_SUFFIXES:
        raise InvalidScenarioError(
            f"unknown crack map type '{p.suffix}' for {p.name} "
            "(expected .png, .jpg, .jpeg, .mat, .geojson or .json)")
    mask = read_raster_mask(p)
    net, ws = raster_to_network(mask, workspace=workspace, scale=scale, min_spur=min_spur,
                                skeletonized=False, name=p.name)
    return net, ws


def _check_workspace(ws: Any) -> None:
    if not isinstance(ws, Polygon) or ws.is_empty or not ws.is_valid or ws.area <= 0:
        raise InvalidScenarioError("the workspace must be a valid polygon with positive area")


# --------------------------------------------------------------------------- raster input


def read_raster_mask(path: Path) -> np.ndarray:
    """The boolean crack mask (True = crack) of an image or ``.mat`` file, shape (H, W)."""
    if path.suffix.lower() in _MAT_SUFFIXES:
        return _read_mat(path) != 0
    return _image_mask(_read_image_grey(path), path.name)


def _read_image_grey(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    # Pillow's decompression-bomb guard (a warning from 89 M pixels, an error
    # from 179 M) is replaced by the explicit MAX_IMAGE_PIXELS.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                _check_pixels(im.size[1], im.size[0], path.name)
                im.load()
                if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P"
                                                      and "transparency" in im.info):
                    rgba = im.convert("RGBA")
                    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
                    im2 = Image.alpha_composite(white, rgba)
                else:
                    im2 = im
                grey = np.asarray(im2.convert("L"), dtype=np.uint8)
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except Image.DecompressionBombError:
        raise InvalidScenarioError(
            f"{path.name} is too large: more than the limit of {MAX_IMAGE_PIXELS:,} pixels for "
            "crack maps (downscale it and give --scale)") from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    return grey


def _check_pixels(h_px: int, w_px: int, name: str) -> None:
    if h_px * w_px > MAX_IMAGE_PIXELS:
        raise InvalidScenarioError(
            f"{name} is too large: {w_px} x {h_px} = {w_px * h_px:,} pixels, more than the "
            f"limit of {MAX_IMAGE_PIXELS:,} for crack maps (downscale it and give --scale)")


def check_crack_mask(mask: np.ndarray, name: str) -> None:
    """Refuse a boolean raster (H, W) that is too large or too unlike a crack map.

    A crack map is a few thin curves: a small share of the pixels in few
    connected components.  Noise images, photographs and speckle have a
    large share or thousands of components, and tracing them would take
    minutes and gigabytes.  Takes a second or two on the largest accepted
    image.  :func:`raster_to_network` calls it before thinning, and checks
    the skeleton's length (:data:`~doublecover.scenario.MAX_SKELETON_SIDES`)
    before tracing.

    Raises
    ------
    InvalidScenarioError
        Naming the measured value and the limit
        (:data:`~doublecover.scenario.MAX_IMAGE_PIXELS`,
        :data:`~doublecover.scenario.MAX_CRACK_FRACTION`,
        :data:`~doublecover.scenario.MAX_COMPONENTS_PER_SIDE`).
    """
    from scipy import ndimage

    h_px, w_px = mask.shape
    _check_pixels(h_px, w_px, name)
    share = np.count_nonzero(mask) / mask.size
    if share > MAX_CRACK_FRACTION:
        raise InvalidScenarioError(
            f"{name} does not look like a crack map: {100 * share:.0f} % of its pixels are "
            f"crack, more than the limit of {100 * MAX_CRACK_FRACTION:.0f} % "
            "(noise or a photograph?)")
    # A central window first: labelling a large noise image takes seconds,
    # its middle alone already has far too many components.
    win = 2048
    r0, c0 = max(0, (h_px - win) // 2), max(0, (w_px - win) // 2)
    centre = mask[r0:r0 + win, c0:c0 + win]
    for part in ((centre, mask) if centre.size < mask.size else (mask,)):
        limit = max(MIN_COMPONENT_LIMIT, int(MAX_COMPONENTS_PER_SIDE * math.sqrt(part.size)))
        _, n = ndimage.label(part, structure=np.ones((3, 3), dtype=bool))
        if n > limit:
            where = (f"{part.shape[1]} x {part.shape[0]} px image" if part is mask
                     else f"central {part.shape[1]} x {part.shape[0]} px")
            raise InvalidScenarioError(
                f"{name} does not look like a crack map: {n:,} separate crack-pixel blobs "
                f"in its {where}, more than the limit of {limit:,} (noise or a photograph?)")


def _check_skeleton(skel: np.ndarray, name: str) -> None:
    """Refuse a skeleton longer than ``MAX_SKELETON_SIDES`` image sides ``sqrt(H W)``."""
    sides = float(np.count_nonzero(skel)) / math.sqrt(skel.size)
    if sides > MAX_SKELETON_SIDES:
        raise InvalidScenarioError(
            f"{name} does not look like a crack map: its thinned cracks are {sides:.0f} image "
            f"sides long, more than the limit of {MAX_SKELETON_SIDES:.0f} "
            "(noise, a photograph or texture?)")


def _image_mask(grey: np.ndarray, name: str) -> np.ndarray:
    lo, hi = int(grey.min()), int(grey.max())
    if hi - lo < 16:
        raise InvalidScenarioError(f"empty map: {name} has no crack pixels (uniform image)")
    dark = grey < (lo + hi) / 2.0
    n_dark = int(dark.sum())
    # Cracks are the minority class: dark-on-light or light-on-dark.
    return dark if n_dark <= dark.size - n_dark else ~dark


def _read_mat(path: Path) -> np.ndarray:
    import scipy.io

    try:
        for var, shape, _ in scipy.io.whosmat(path):
            if len(shape) == 2:
                _check_pixels(int(shape[0]), int(shape[1]), f"{path.name}:{var}")
        data = scipy.io.loadmat(path)
    except InvalidScenarioError:
        raise
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError ...
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    if "crackGen" in data:
        arr = np.asarray(data["crackGen"])
        if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
            raise InvalidScenarioError(f"{path.name}: 'crackGen' is not a 2-D numeric array")
        return arr
    arrays = [(k, v) for k, v in data.items() if not k.startswith("__")
              and isinstance(v, np.ndarray) and v.ndim == 2 and min(v.shape) > 1
              and (np.issubdtype(v.dtype, np.number) or v.dtype == bool)]
    if len(arrays) != 1:
        names = ", ".join(k for k, _ in arrays) or "none"
        raise InvalidScenarioError(
            f"{path.name}: no 'crackGen' array and not exactly one 2-D numeric array ({names})")
    return np.asarray(arrays[0][1])


def frame_for(shape: tuple[int, int], *, workspace: Polygon | None,
              scale: float | None) -> RasterFrame:
    """Apply the scale rules of the module docstring to a canvas of ``shape = (H, W)`` px."""
    h_px, w_px = shape
    if workspace is None and scale is not None:
        ws = box(0.0, 0.0, w_px * scale, h_px * scale)
        return RasterFrame(scale=float(scale), origin=np.zeros(2), workspace=ws)
    if workspace is not None and scale is not None:
        return RasterFrame(scale=float(scale), origin=np.zeros(2), workspace=workspace)
    ws = workspace if workspace is not None else box(0.0, 0.0, *PAPER_WORKSPACE)
    minx, miny, maxx, maxy = ws.bounds
    length, width = maxx - minx, maxy - miny
    s = min(length / w_px, width / h_px)
    origin = np.array([minx + (length - w_px * s) / 2.0, miny + (width - h_px * s) / 2.0])
    return RasterFrame(scale=float(s), origin=origin, workspace=ws)


def raster_to_network(
    mask: np.ndarray,
    *,
    workspace: Polygon | None = None,
    scale: float | None = None,
    min_spur: float = DEFAULT_MIN_SPUR,
    skeletonized: bool = False,
    name: str = "map",
) -> tuple[CrackNetwork, Polygon]:
    """Turn a boolean crack mask (H, W) into a crack network in metres.

    Parameters are those of :func:`load_crack_map`; ``skeletonized=True``
    skips the thinning step for masks that are already 1 px skeletons.
    """
    from skan.csr import skeleton_to_csgraph
    from skimage.morphology import skeletonize

    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise InvalidScenarioError(f"{name}: a crack raster must be 2-D, got shape {mask.shape}")
    if not mask.any():
        raise InvalidScenarioError(f"empty map: {name} has no crack pixels")
    check_crack_mask(mask, name)
    frame = frame_for(mask.shape, workspace=workspace, scale=scale)
    skel = mask if skeletonized else skeletonize(mask)
    _check_skeleton(skel, name)
    if int(skel.sum()) < 2:
        raise InvalidScenarioError(f"empty map: {name} has no crack longer than one pixel")
    graph, coords = skeleton_to_csgraph(skel)
    rows = np.asarray(coords[0])
    cols = np.asarray(coords[1])
    paths = _trace_paths(graph.indptr, graph.indices, len(rows))
    pix = np.column_stack((rows, cols)).astype(float)
    paths, pix = _contract_junction_clusters(paths, pix)
    paths = _prune(paths, pix, min_spur / frame.scale)
    if not paths:
        raise InvalidScenarioError(
            f"empty map: {name} has no crack longer than min_spur = {min_spur} m")
    polylines = tuple(frame.to_world(pix[p, 0], pix[p, 1], mask.shape[0]) for p in paths)
    return CrackNetwork(polylines), frame.workspace


def _trace_paths(indptr: np.ndarray, indices: np.ndarray, n: int) -> list[list[int]]:
    """Paths of a pixel graph between nodes of degree != 2, then isolated cycles."""
    deg = np.diff(indptr)
    nbrs = [indices[indptr[i]:indptr[i + 1]].tolist() for i in range(n)]
    visited: set[tuple[int, int]] = set()
    paths: list[list[int]] = []

    def walk(start: int, nxt: int) -> list[int]:
        path = [start]
        prev, cur = start, nxt
        visited.add((min(prev, cur), max(prev, cur)))
        while True:
            path.append(cur)
            if deg[cur] != 2 or cur == start:
                return path
            a, b = nbrs[cur]
            step = b if a == prev else a
            key = (min(cur, step), max(cur, step))
            if key in visited:
                return path
            visited.add(key)
            prev, cur = cur, step

    for node in np.flatnonzero(deg != 2).tolist():
        for nb in nbrs[node]:
            if (min(node, nb), max(node, nb)) not in visited:
                paths.append(walk(node, nb))
    for node in np.flatnonzero(deg == 2).tolist():
        nb = nbrs[node][0]
        if (min(node, nb), max(node, nb)) not in visited:
            paths.append(walk(node, nb))
    return paths


def _contract_junction_clusters(paths: list[list[int]], pix: np.ndarray,
                                max_px: float = 3.0) -> tuple[list[list[int]], np.ndarray]:
    """Merge junctions joined by paths of at most ``max_px`` px into one node.

    Where two skeleton lines cross, the 8-connected skeleton has a small
    cluster of junction pixels linked by 1-2 px paths; one crossing should
    be one junction (at the cluster's centroid), not several.
    """
    deg: dict[int, int] = {}
    for p in paths:
        for end in (p[0], p[-1]):
            deg[end] = deg.get(end, 0) + 1
    parent: dict[int, int] = {}
    find = _finder(parent)

    short = [deg[p[0]] >= 3 and deg[p[-1]] >= 3 and _path_length(pix, p) <= max_px
             for p in paths]
    for p, sh in zip(paths, short, strict=True):
        if sh:
            parent[find(p[0])] = find(p[-1])
    members: dict[int, list[int]] = {}
    for node in list(parent):
        members.setdefault(find(node), []).append(node)
    # Directions from each cluster's centroid to the paths leaving it; a
    # cluster is contracted only if no two of them coincide (which would make
    # two cracks overlap along a pixel-long segment) and no pixel-scale loop
    # would be left behind.
    leaving: dict[int, list[np.ndarray]] = {}
    loops: set[int] = set()
    for p, sh in zip(paths, short, strict=True):
        if sh:
            continue
        r0, r1 = find(p[0]), find(p[-1])
        if len(members.get(r0, ())) > 1:
            leaving.setdefault(r0, []).append(pix[p[1]])
        if len(members.get(r1, ())) > 1:
            leaving.setdefault(r1, []).append(pix[p[-2]])
        if r0 == r1 and len(members.get(r0, ())) > 1 and \
                _path_length(pix, p) <= 4 * max_px:
            loops.add(r0)
    new_id: dict[int, int] = {}
    extra: list[np.ndarray] = []
    for root in sorted(members, key=lambda r: min(members[r])):
        group = members[root]
        if len(group) < 2 or root in loops:
            continue
        centre = pix[group].mean(axis=0)
        dirs = np.array(leaving.get(root, [])) - centre
        if len(dirs) and np.any(np.hypot(dirs[:, 0], dirs[:, 1]) < 1e-9):
            continue
        unit = dirs / np.hypot(dirs[:, 0], dirs[:, 1])[:, None] if len(dirs) else dirs
        cos = unit @ unit.T
        np.fill_diagonal(cos, -1.0)
        if len(dirs) and cos.max() > 1.0 - 1e-9:
            continue
        nid = len(pix) + len(extra)
        extra.append(centre)
        for node in group:
            new_id[node] = nid
    if not extra:
        return paths, pix
    out = []
    for p, sh in zip(paths, short, strict=True):
        if sh and p[0] in new_id:
            continue  # inside a contracted cluster
        q = list(p)
        q[0] = new_id.get(q[0], q[0])
        q[-1] = new_id.get(q[-1], q[-1])
        out.append(q)
    return out, np.vstack((pix, np.array(extra)))


def _path_length(pix: np.ndarray, path: list[int]) -> float:
    d = np.diff(pix[path], axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def _prune(paths: list[list[int]], pix: np.ndarray, min_len_px: float) -> list[list[int]]:
    """Remove short spurs and fragments, merging degree-2 chains after each round."""
    paths = [p for p in paths if len(p) >= 2]
    while True:
        deg: dict[int, int] = {}
        for p in paths:
            for end in (p[0], p[-1]):
                deg[end] = deg.get(end, 0) + 1
        lengths = [_path_length(pix, p) for p in paths]
        # Short tip branches, grouped by their junction.
        tips: dict[int, list[int]] = {}
        for k, p in enumerate(paths):
            if lengths[k] >= min_len_px or p[0] == p[-1]:
                continue
            d0, d1 = deg[p[0]], deg[p[-1]]
            if d0 >= 3 and d1 == 1:
                tips.setdefault(p[0], []).append(k)
            elif d1 >= 3 and d0 == 1:
                tips.setdefault(p[-1], []).append(k)
        drop: set[int] = set()
        for junction, ks in tips.items():
            ks = sorted(ks, key=lambda k: (lengths[k], k))
            # Never leave the junction as a free end: keep the longest tips.
            keep = max(0, 2 - (deg[junction] - len(ks)))
            drop.update(ks[:len(ks) - keep])
        merged = _merge_chains([p for k, p in enumerate(paths) if k not in drop])
        if not drop and len(merged) == len(paths):
            break
        paths = merged
    return [p for p in _drop_short_components(paths, pix, min_len_px)]


def _merge_chains(paths: list[list[int]]) -> list[list[int]]:
    """Join paths that meet at a node of degree exactly 2."""
    incident: dict[int, list[int]] = {}
    for k, p in enumerate(paths):
        for end in (p[0], p[-1]):
            incident.setdefault(end, []).append(k)
    used = [False] * len(paths)
    out: list[list[int]] = []

    def extend(chain: list[int]) -> None:
        while True:
            end = chain[-1]
            inc = incident[end]
            if len(inc) != 2 or end == chain[0]:
                return
            others = [k for k in inc if not used[k]]
            if not others:
                return
            k = others[0]
            used[k] = True
            p = paths[k]
            chain.extend(p[1:] if p[0] == end else p[::-1][1:])

    for k, p in enumerate(paths):
        if used[k]:
            continue
        used[k] = True
        chain = list(p)
        extend(chain)
        chain.reverse()
        extend(chain)
        out.append(chain)
    return out


def _finder(parent: dict[int, int]) -> Callable[[int], int]:
    """Union-find root lookup with path halving over ``parent`` (union: ``parent[a] = b``)."""

    def find(x: int) -> int:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    return find


def _drop_short_components(paths: list[list[int]], pix: np.ndarray,
                           min_len_px: float) -> Iterator[list[int]]:
    parent: dict[int, int] = {}
    find = _finder(parent)

    for p in paths:
        ra, rb = find(p[0]), find(p[-1])
        if ra != rb:
            parent[ra] = rb
    total: dict[int, float] = {}
    for p in paths:
        r = find(p[0])
        total[r] = total.get(r, 0.0) + _path_length(pix, p)
    for p in paths:
        if total[find(p[0])] >= min_len_px:
            yield p


# --------------------------------------------------------------------------- GeoJSON input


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
