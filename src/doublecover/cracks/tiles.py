"""Thinning a crack mask into skeleton pixels, whole or in overlapping tiles (DESIGN stage 1).

Step 2 of :mod:`doublecover.cracks.raster`.  The result is the sorted list
of raveled skeleton pixel indices ``row * W + col``, from which
:func:`doublecover.cracks.pixels.skeleton_graph` builds the pixel graph.

Whole masks (up to :data:`TILE_FROM_PIXELS` pixels)
    :func:`skimage.morphology.skeletonize` runs on the bounding box of each
    8-connected component, the component isolated in it.  Zhang-Suen
    thinning decides every pixel from its 8 neighbours, which are the
    pixel's own component or background, so thinning components one by one
    gives exactly the skeleton of the whole image while scanning only their
    boxes (about half the image for the densest shared map) instead of the
    whole canvas in every pass.

Large masks, tile by tile
    The canvas is cut into ``tile x tile`` px cores; each core is thinned
    with a ``margin`` px border of its surroundings read from the mask
    (which may be a read-only :func:`numpy.load` memmap, so the mask never
    has to be in memory), and only the core's skeleton pixels are kept.
    The cores tile the canvas, so the kept pixels form one skeleton, stitched
    across tile borders by construction; the pixel graph and the tracing
    then run on it exactly as on an untiled skeleton.  A thinning pass
    changes a pixel only from its 8 neighbours, so the crop's border can
    influence pixels at most one pixel further per pass: where the thinning
    converges within ``margin`` passes (strokes narrower than about
    ``margin`` px: the shared maps draw ~5 px lines, the default margin is
    :data:`TILE_MARGIN` = 64 px), the tiled skeleton equals the untiled one
    (tests compare them on random drawings crossing tile borders and
    corners).  Memory: one crop at a time plus the skeleton pixels.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from doublecover.cracks.pixels import label_runs

__all__ = ["TILE", "TILE_FROM_PIXELS", "TILE_MARGIN", "skeleton_pixels", "tile_grid"]

#: Core size of a tile [px].
TILE = 2048
#: Border of surroundings thinned with each tile and then dropped [px].
TILE_MARGIN = 64
#: Masks with more pixels are thinned tile by tile.
TILE_FROM_PIXELS = 40_000_000


def tile_grid(shape: tuple[int, int], tile: int) -> Iterator[tuple[int, int, int, int]]:
    """Half-open cores ``(row0, row1, col0, col1)`` of ``tile`` px covering ``shape``, row-major.

    Examples
    --------
    >>> list(tile_grid((3, 5), 3))
    [(0, 3, 0, 3), (0, 3, 3, 5)]
    """
    h, w = shape
    for r0 in range(0, h, tile):
        for c0 in range(0, w, tile):
            yield r0, min(r0 + tile, h), c0, min(c0 + tile, w)


def skeleton_pixels(mask: np.ndarray, *, skeletonized: bool = False, tile: int | None = None,
                    margin: int = TILE_MARGIN, progress: bool = False) -> np.ndarray:
    """Sorted raveled indices of the skeleton pixels of a crack mask (H, W).

    Parameters
    ----------
    mask : (H, W) bool or uint8 array
        Crack pixels are non-zero; a :func:`numpy.load` memmap is read tile
        by tile.
    skeletonized : bool
        The mask is already a 1 px skeleton: its pixels are taken as they are.
    tile : int, optional
        Core size of the tiles [px]; default: whole-mask thinning up to
        :data:`TILE_FROM_PIXELS` pixels, tiles of :data:`TILE` px above.
    margin : int
        Surroundings thinned with each tile [px] (see the module docstring).
    progress : bool
        Show a progress bar (tqdm, on stderr) over the tiles.

    Returns
    -------
    (n,) int64 array, strictly increasing.

    Examples
    --------
    >>> m = np.zeros((7, 9), dtype=bool); m[2:5, 1:8] = True
    >>> (skeleton_pixels(m) // 9).tolist(), (skeleton_pixels(m) % 9).tolist()
    ([3, 3, 3, 3, 3], [2, 3, 4, 5, 6])
    """
    h, w = mask.shape
    if skeletonized and not isinstance(mask, np.memmap):
        return np.flatnonzero(mask).astype(np.int64)
    if tile is None:
        tile = TILE if h * w > TILE_FROM_PIXELS else max(h, w)
    if tile >= max(h, w):
        return _by_component(np.asarray(mask), skeletonized)
    return _by_tile(mask, tile, margin, skeletonized, progress)


def _by_component(mask: np.ndarray, skeletonized: bool) -> np.ndarray:
    from skimage.morphology import skeletonize

    if skeletonized:
        return np.flatnonzero(mask).astype(np.int64)
    width = mask.shape[1]
    n, boxes, labels = label_runs(mask, labels=True)
    assert labels is not None
    parts: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    for k in range(n):
        r0, r1, c0, c1 = (int(v) for v in boxes[k])
        crop = labels[r0:r1, c0:c1] == k + 1
        rr, cc = np.nonzero(skeletonize(crop) if crop.size > 1 else crop)
        parts.append((rr + r0).astype(np.int64) * width + (cc + c0))
    return np.sort(np.concatenate(parts))


def _by_tile(mask: np.ndarray, tile: int, margin: int, skeletonized: bool,
             progress: bool) -> np.ndarray:
    from skimage.morphology import skeletonize
    from tqdm import tqdm

    h, w = mask.shape
    cores = list(tile_grid((h, w), tile))
    parts: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    for r0, r1, c0, c1 in tqdm(cores, desc="thinning tiles", unit="tile", disable=not progress,
                               leave=False):
        if skeletonized:
            core = np.asarray(mask[r0:r1, c0:c1]) != 0
            rr, cc = np.nonzero(core)
        else:
            m0, m1 = max(0, r0 - margin), min(h, r1 + margin)
            n0, n1 = max(0, c0 - margin), min(w, c1 + margin)
            crop = np.asarray(mask[m0:m1, n0:n1]) != 0
            if not crop.any():
                continue
            sk = skeletonize(crop)[r0 - m0:r1 - m0, c0 - n0:c1 - n0]
            rr, cc = np.nonzero(sk)
        parts.append((rr + r0).astype(np.int64) * w + (cc + c0))
    # Tiles come row-major, pixels inside a tile row-major: a sort gives raster order.
    return np.sort(np.concatenate(parts))
