"""Raster crack maps: images, MATLAB skeletons and .npy masks to a crack network (DESIGN stage 1).

Raster maps (``.png``, ``.jpg``, ``.jpeg``, ``.mat``, ``.npy``) go through

1. a binary crack mask: grey images are thresholded half-way between their
   darkest and lightest value and the *minority* side is the crack, so both
   dark-on-light and light-on-dark maps work; an alpha channel that is not
   fully opaque is composited onto white first; for ``.mat`` and ``.npy``
   files every non-zero entry is crack (``.npy`` masks are memory-mapped);
2. masks that are not crack drawings are refused within a second or two
   (:func:`check_crack_mask`, one run-length labelling,
   :func:`doublecover.cracks.pixels.components`): more than
   :data:`~doublecover.scenario.MAX_IMAGE_PIXELS` pixels (or
   :data:`MAX_LARGE_IMAGE_PIXELS` for ``.npy`` masks and with
   ``large_image``), more than :data:`~doublecover.scenario.MAX_CRACK_FRACTION`
   of them crack, more connected components than
   :data:`~doublecover.scenario.MAX_COMPONENTS_PER_SIDE` per image side;
3. thinning with :func:`skimage.morphology.skeletonize`, component by
   component on their boxes, or in overlapping tiles for large masks
   (:mod:`doublecover.cracks.tiles`; the shared PNGs draw anti-aliased ~5 px
   lines, the ``.mat`` files are already 1-2 px thin), then the skeleton's
   length is checked (at most :data:`~doublecover.scenario.MAX_SKELETON_SIDES`
   image sides, growing with the area beyond
   :data:`SKELETON_DENSITY_FROM_SIDE` px: noise images and photographs,
   whose tracing would take minutes and gigabytes, are refused);
4. the pixel graph of the skeleton (8-connected, junction clusters reduced
   to their minimum spanning tree: :func:`doublecover.cracks.pixels.skeleton_graph`,
   the graph of :func:`skan.csr.skeleton_to_csgraph` built from the pixel
   list), traced into paths between junctions and ends by
   :mod:`doublecover.cracks.skeleton` (numba kernels cached on disk, so the
   cold first call stays near the warm one; ``skan.Skeleton``'s jitclass is
   not cached and costs ~2 s of compilation per process);
5. spur pruning: a branch from a junction to a free end shorter than
   ``min_spur`` is removed (repeatedly, never emptying a junction), as is any
   connected fragment shorter than ``min_spur``;
6. pixel centres (row, col) to metres, y up: ``x = x0 + (col + 0.5) s``,
   ``y = y0 + (H - row - 0.5) s``.

The placement follows the scale rules of :mod:`doublecover.cracks.io`
(:func:`frame_for`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Polygon, box

from doublecover.cracks.pixels import Components, components, skeleton_graph
from doublecover.cracks.skeleton import contract_junction_clusters, prune_spurs, trace_paths
from doublecover.cracks.tiles import skeleton_pixels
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

__all__ = ["check_crack_mask", "frame_for", "raster_to_network", "read_raster_mask",
           "read_image_grey", "RasterFrame", "DEFAULT_MIN_SPUR",
           "MAX_LARGE_IMAGE_PIXELS"]

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg"}
_MAT_SUFFIXES = {".mat"}
_NPY_SUFFIXES = {".npy"}

#: Largest mask for large-image extraction [pixels], 40,000 x 40,000: ``.npy``
#: masks (memory-mapped, read tile by tile) and, with ``large_image=True``
#: (CLI ``--large-image``), PNG/JPG images, which are decoded once (about one
#: byte per pixel) and then thinned tile by tile.  The density guards of
#: :func:`check_crack_mask` still refuse noise and photographs.
MAX_LARGE_IMAGE_PIXELS = 1_600_000_000
#: Image side [px] from which the skeleton-length guard scales with the area.
SKELETON_DENSITY_FROM_SIDE = 4096
_TOO_LARGE_HINT = "downscale it and give --scale, or use --large-image for a large crack mask"

#: Default spur / fragment length [m]: the default robot's filling radius a
#: (the CLI passes the configured ``robot.a``).
DEFAULT_MIN_SPUR = RobotParams().a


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


def read_raster_mask(path: Path, *, large_image: bool = False) -> np.ndarray:
    """The crack mask (non-zero = crack) of an image, ``.mat`` or ``.npy`` file, shape (H, W).

    Images and ``.mat`` arrays come as a bool array in memory; a ``.npy``
    file (bool or uint8, non-zero = crack) as a read-only memmap, so that
    :func:`raster_to_network` reads it tile by tile.  ``large_image`` raises
    the pixel limit of PNG/JPG images to :data:`MAX_LARGE_IMAGE_PIXELS`.
    """
    suffix = path.suffix.lower()
    if suffix in _MAT_SUFFIXES:
        return _read_mat(path) != 0
    if suffix in _NPY_SUFFIXES:
        return _read_npy(path)
    limit = MAX_LARGE_IMAGE_PIXELS if large_image else MAX_IMAGE_PIXELS
    return _image_mask(read_image_grey(path, limit), path.name)


def _read_npy(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    if arr.ndim != 2 or arr.dtype not in (np.bool_, np.uint8):
        raise InvalidScenarioError(
            f"{path.name}: a .npy crack mask must be a 2-D bool or uint8 array, got "
            f"{arr.dtype} of shape {arr.shape}")
    _check_pixels(arr.shape[0], arr.shape[1], path.name, MAX_LARGE_IMAGE_PIXELS)
    return arr


def read_image_grey(path: Path, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """The image as uint8 grey levels, or as bool (True = white) for a 1-bit image."""
    from PIL import Image, UnidentifiedImageError

    # Pillow's decompression-bomb guard (a warning from 89 M pixels, an error
    # from 179 M) is replaced by the explicit pixel limit.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with _pillow_limit(max_pixels), Image.open(path) as im:
                _check_pixels(im.size[1], im.size[0], path.name, max_pixels)
                im.load()
                flat = _flatten_alpha(im)
                # 1-bit and grey images as they are: no converted copy of a large image.
                grey = np.asarray(flat if flat.mode in ("1", "L") else flat.convert("L"))
    except FileNotFoundError:
        raise InvalidScenarioError(f"cannot read crack map {path}: no such file") from None
    except Image.DecompressionBombError:
        raise InvalidScenarioError(
            f"{path.name} is too large: more than the limit of {max_pixels:,} pixels for "
            f"crack maps ({_TOO_LARGE_HINT})") from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise InvalidScenarioError(f"cannot read crack map {path}: {exc}") from None
    return grey


@contextmanager
def _pillow_limit(max_pixels: int) -> Iterator[None]:
    """Raise Pillow's own bomb limit to ``max_pixels`` while a large image is read."""
    from PIL import Image

    old = Image.MAX_IMAGE_PIXELS
    if max_pixels <= MAX_IMAGE_PIXELS or old is None:
        yield
        return
    Image.MAX_IMAGE_PIXELS = max(old, max_pixels)
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = old


def _flatten_alpha(im: Any) -> Any:
    """Composite an image with transparency onto white (opaque images as they are)."""
    from PIL import Image

    if not (im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info)):
        return im
    if im.mode in ("RGBA", "LA") and im.getchannel("A").getextrema() == (255, 255):
        return im  # fully opaque: compositing would change nothing
    rgba = im.convert("RGBA")
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
    return Image.alpha_composite(white, rgba)


def _check_pixels(h_px: int, w_px: int, name: str, max_pixels: int = MAX_IMAGE_PIXELS) -> None:
    if h_px * w_px > max_pixels:
        raise InvalidScenarioError(
            f"{name} is too large: {w_px} x {h_px} = {w_px * h_px:,} pixels, more than the "
            f"limit of {max_pixels:,} for crack maps ({_TOO_LARGE_HINT})")


def check_crack_mask(mask: np.ndarray, name: str, *, max_pixels: int = MAX_IMAGE_PIXELS) -> None:
    """Refuse a boolean raster (H, W) that is too large or too unlike a crack map.

    A crack map is a few thin curves: a small share of the pixels in few
    connected components.  Noise images, photographs and speckle have a
    large share or thousands of components, and tracing them would take
    minutes and gigabytes.  Takes a second or two on the largest accepted
    image.  :func:`raster_to_network` calls it before thinning, and checks
    the skeleton's length (:data:`~doublecover.scenario.MAX_SKELETON_SIDES`)
    before tracing.

    ``mask`` may be a bool or uint8 (non-zero = crack) array or memmap;
    ``max_pixels`` defaults to :data:`~doublecover.scenario.MAX_IMAGE_PIXELS`
    (:data:`MAX_LARGE_IMAGE_PIXELS` for large masks read tile by tile).

    Raises
    ------
    InvalidScenarioError
        Naming the measured value and the limit
        (``max_pixels``,
        :data:`~doublecover.scenario.MAX_CRACK_FRACTION`,
        :data:`~doublecover.scenario.MAX_COMPONENTS_PER_SIDE`).
    """
    _checked_components(mask, name, max_pixels)


def _checked_components(mask: np.ndarray, name: str, max_pixels: int) -> Components:
    """:func:`check_crack_mask`, returning the whole mask's components."""
    h_px, w_px = mask.shape
    _check_pixels(h_px, w_px, name, max_pixels)
    share = _count_nonzero(mask) / mask.size
    if share > MAX_CRACK_FRACTION:
        raise InvalidScenarioError(
            f"{name} does not look like a crack map: {100 * share:.0f} % of its pixels are "
            f"crack, more than the limit of {100 * MAX_CRACK_FRACTION:.0f} % "
            "(noise or a photograph?)")
    # A central window first: labelling a large noise image takes seconds,
    # its middle alone already has far too many components.
    win = 4096
    r0, c0 = max(0, (h_px - win) // 2), max(0, (w_px - win) // 2)
    centre = mask[r0:r0 + win, c0:c0 + win]
    for part in ((centre, mask) if centre.size < mask.size else (mask,)):
        limit = max(MIN_COMPONENT_LIMIT, int(MAX_COMPONENTS_PER_SIDE * math.sqrt(part.size)))
        comps = components(part)
        n = comps.n
        if n > limit:
            where = (f"{part.shape[1]} x {part.shape[0]} px image" if part is mask
                     else f"central {part.shape[1]} x {part.shape[0]} px")
            raise InvalidScenarioError(
                f"{name} does not look like a crack map: {n:,} separate crack-pixel blobs "
                f"in its {where}, more than the limit of {limit:,} (noise or a photograph?)")
    return comps


def _count_nonzero(mask: np.ndarray, rows: int = 4096) -> int:
    """Crack pixels of a mask, a strip of rows at a time (a memmap is never loaded whole)."""
    return sum(int(np.count_nonzero(mask[r:r + rows])) for r in range(0, mask.shape[0], rows))


def _check_skeleton(n_pixels: int, shape: tuple[int, int], name: str) -> None:
    """Refuse a skeleton longer than ``MAX_SKELETON_SIDES`` image sides ``sqrt(H W)``.

    Beyond :data:`SKELETON_DENSITY_FROM_SIDE` px a side the limit grows
    with the area rather than the side: a large map of the same crack
    density as a small one has a skeleton as many sides long as its side is
    long (a 20,000 px mosaic of U100-like tiles: ~24 sides), while noise
    thins to a hundred times that density.
    """
    side = math.sqrt(shape[0] * shape[1])
    limit = MAX_SKELETON_SIDES * max(1.0, side / SKELETON_DENSITY_FROM_SIDE)
    sides = float(n_pixels) / side
    if sides > limit:
        raise InvalidScenarioError(
            f"{name} does not look like a crack map: its thinned cracks are {sides:.0f} image "
            f"sides long, more than the limit of {limit:.0f} "
            "(noise, a photograph or texture?)")


def _image_mask(grey: np.ndarray, name: str) -> np.ndarray:
    if grey.dtype == np.bool_:  # a 1-bit image, True = white
        n_white = int(np.count_nonzero(grey))
        if n_white in (0, grey.size):
            raise InvalidScenarioError(f"empty map: {name} has no crack pixels (uniform image)")
        return np.logical_not(grey) if grey.size - n_white <= n_white else grey
    lo, hi = int(grey.min()), int(grey.max())
    if hi - lo < 16:
        raise InvalidScenarioError(f"empty map: {name} has no crack pixels (uniform image)")
    dark = grey < (lo + hi) / 2.0
    n_dark = int(np.count_nonzero(dark))
    # Cracks are the minority class: dark-on-light or light-on-dark (in place:
    # a large image's mask is not copied).
    return dark if n_dark <= dark.size - n_dark else np.logical_not(dark, out=dark)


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
    """Apply the scale rules of :mod:`doublecover.cracks.io` to a ``shape = (H, W)`` px canvas."""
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
    max_pixels: int | None = None,
    progress: bool = False,
    tile: int | None = None,
) -> tuple[CrackNetwork, Polygon]:
    """Turn a crack mask (H, W) into a crack network in metres.

    Parameters are those of :func:`load_crack_map`; ``skeletonized=True``
    skips the thinning step for masks that are already 1 px skeletons.
    ``mask`` is a bool or uint8 array (non-zero = crack), possibly a
    memmap; masks over :data:`~doublecover.cracks.tiles.TILE_FROM_PIXELS`
    are thinned tile by tile (``progress`` shows a bar over the tiles).
    ``max_pixels`` defaults to :data:`~doublecover.scenario.MAX_IMAGE_PIXELS`
    for arrays and :data:`MAX_LARGE_IMAGE_PIXELS` for memmaps; ``tile``
    forces tiles of that many px (:func:`~doublecover.cracks.tiles.skeleton_pixels`).
    """
    if not isinstance(mask, np.memmap) or mask.dtype not in (np.bool_, np.uint8):
        mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise InvalidScenarioError(f"{name}: a crack raster must be 2-D, got shape {mask.shape}")
    if max_pixels is None:
        max_pixels = MAX_LARGE_IMAGE_PIXELS if isinstance(mask, np.memmap) else MAX_IMAGE_PIXELS
    if _count_nonzero(mask) == 0:
        raise InvalidScenarioError(f"empty map: {name} has no crack pixels")
    comps = _checked_components(mask, name, max_pixels)
    frame = frame_for(mask.shape, workspace=workspace, scale=scale)
    lin = skeleton_pixels(mask, skeletonized=skeletonized, progress=progress,
                          components=comps, tile=tile)
    _check_skeleton(len(lin), mask.shape, name)
    if len(lin) < 2:
        raise InvalidScenarioError(f"empty map: {name} has no crack longer than one pixel")
    graph = skeleton_graph(lin, mask.shape)
    rows, cols = np.divmod(lin, mask.shape[1])
    paths = trace_paths(graph.indptr, graph.indices, len(rows))
    pix = np.column_stack((rows, cols)).astype(float)
    paths, pix = contract_junction_clusters(paths, pix)
    paths = prune_spurs(paths, pix, min_spur / frame.scale)
    if not paths:
        raise InvalidScenarioError(
            f"empty map: {name} has no crack longer than min_spur = {min_spur} m")
    polylines = tuple(frame.to_world(pix[p, 0], pix[p, 1], mask.shape[0]) for p in paths)
    return CrackNetwork(polylines), frame.workspace
