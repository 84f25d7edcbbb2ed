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
    corners; strokes up to ~51 px wide agree with the default margin, ~81 px
    ones do not).  So each tile checks the depth of its strokes first: where
    a pixel lies deeper than ``margin / 4`` inside a stroke, the tile's margin
    is doubled until none does.  Memory: one crop at a time plus the
    skeleton pixels.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from doublecover.cracks.pixels import Components, components
from doublecover.parallel import map_largest_first

__all__ = ["TILE", "TILE_FROM_PIXELS", "TILE_MARGIN", "disjoint_boxes", "skeleton_pixels",
           "tile_grid"]

#: Core size of a tile [px].
TILE = 2048
#: Border of surroundings thinned with each tile and then dropped [px].
TILE_MARGIN = 64
#: Masks with more pixels are thinned tile by tile.
TILE_FROM_PIXELS = 40_000_000
#: Components' boxes of at least this many pixels in all are thinned on all cores.
THREADED_PIXELS = 1_000_000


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
                    margin: int = TILE_MARGIN, progress: bool = False,
                    components: Components | None = None) -> np.ndarray:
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
    components : Components, optional
        The components of ``mask`` when already known (whole-mask thinning).

    Returns
    -------
    (n,) int64 array, strictly increasing.

    Examples
    --------
    >>> m = np.zeros((7, 9), dtype=bool); m[2:5, 1:8] = True
    >>> rows, cols = np.divmod(skeleton_pixels(m), 9)
    >>> rows.tolist(), cols.tolist()
    ([2, 3, 3, 3, 3, 3], [6, 1, 2, 3, 4, 5])
    """
    h, w = mask.shape
    if skeletonized and not isinstance(mask, np.memmap):
        return np.flatnonzero(mask).astype(np.int64)
    if tile is None:
        tile = TILE if h * w > TILE_FROM_PIXELS else max(h, w)
    if tile >= max(h, w):
        return _by_component(np.asarray(mask), skeletonized, components)
    return _by_tile(mask, tile, margin, skeletonized, progress)


def _by_component(mask: np.ndarray, skeletonized: bool, comps: Components | None
                  ) -> np.ndarray:
    from skimage.morphology import skeletonize

    if skeletonized:
        return np.flatnonzero(mask).astype(np.int64)
    width = mask.shape[1]
    if comps is None:
        comps = components(mask)
    crops = list(comps.crops())
    # scikit-image thins without the GIL: the crops on all cores.
    sizes = [c[2].size for c in crops]
    skeletons = map_largest_first(lambda c: skeletonize(c[2]), crops, sizes,
                                  threaded=sum(sizes) >= THREADED_PIXELS)
    parts: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    for (r0, c0, _), skeleton in zip(crops, skeletons, strict=True):
        rr, cc = np.nonzero(skeleton)
        parts.append((rr + r0).astype(np.int64) * width + (cc + c0))
    return np.sort(np.concatenate(parts))


def disjoint_boxes(boxes: np.ndarray) -> np.ndarray:
    """Merge half-open boxes ``(row0, row1, col0, col1)`` sharing a pixel until none do.

    Each merged box is the bounding box of a group of components; no pixel
    of another group lies in it (a component whose box met it would have
    been merged), so a crop of the mask to it holds whole components only.

    Examples
    --------
    >>> disjoint_boxes(np.array([[0, 2, 0, 2], [1, 3, 1, 3], [5, 6, 5, 6]])).tolist()
    [[0, 3, 0, 3], [5, 6, 5, 6]]
    """
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    out = np.asarray(boxes, dtype=np.int64).reshape(-1, 4)
    while len(out) > 1:
        # Closed pixel ranges, a quarter pixel wider: boxes meet iff they share a pixel.
        geoms = shapely.box(out[:, 2] - 0.25, out[:, 0] - 0.25, out[:, 3] - 0.75,
                            out[:, 1] - 0.75)
        left, right = shapely.STRtree(geoms).query(geoms, predicate="intersects")
        if np.all(left == right):
            break
        adj = coo_matrix((np.ones(len(left)), (left, right)), shape=(len(out), len(out)))
        n, group = connected_components(adj, directed=False)
        merged = np.empty((n, 4), dtype=np.int64)
        merged[:, 0] = np.full(n, np.iinfo(np.int64).max)
        merged[:, 2] = merged[:, 0]
        merged[:, 1] = merged[:, 3] = -1
        np.minimum.at(merged[:, 0], group, out[:, 0])
        np.maximum.at(merged[:, 1], group, out[:, 1])
        np.minimum.at(merged[:, 2], group, out[:, 2])
        np.maximum.at(merged[:, 3], group, out[:, 3])
        out = merged
    return out


def _by_tile(mask: np.ndarray, tile: int, margin: int, skeletonized: bool,
             progress: bool) -> np.ndarray:
    from tqdm import tqdm

    h, w = mask.shape
    cores = list(tile_grid((h, w), tile))
    parts: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    for r0, r1, c0, c1 in tqdm(cores, desc="thinning tiles", unit="tile", disable=not progress,
                               leave=False):
        if skeletonized:
            rr, cc = np.nonzero(np.asarray(mask[r0:r1, c0:c1]) != 0)
        else:
            rr, cc = _thin_tile(mask, (r0, r1, c0, c1), margin)
        parts.append((rr + r0).astype(np.int64) * w + (cc + c0))
    # Tiles come row-major, pixels inside a tile row-major: a sort gives raster order.
    return np.sort(np.concatenate(parts))


def _thin_tile(mask: np.ndarray, core: tuple[int, int, int, int], margin: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Skeleton pixels (row, col) of one core, relative to it, thinned with its surroundings.

    Strokes deeper than a quarter of the margin (chessboard distance to the
    background, measured by two 1-D minimum filters) would need more thinning
    passes than the margin absorbs: the margin is doubled until none is.
    """
    from skimage.morphology import skeletonize

    h, w = mask.shape
    r0, r1, c0, c1 = core
    while True:
        m0, m1 = max(0, r0 - margin), min(h, r1 + margin)
        n0, n1 = max(0, c0 - margin), min(w, c1 + margin)
        crop = np.asarray(mask[m0:m1, n0:n1]) != 0
        if not crop.any():
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        whole = m0 == 0 and n0 == 0 and m1 == h and n1 == w
        if whole or not _has_deep_pixels(crop, margin // 4):
            break
        margin *= 2
    sk = skeletonize(crop)[r0 - m0:r1 - m0, c0 - n0:c1 - n0]
    rr, cc = np.nonzero(sk)
    return rr, cc


def _has_deep_pixels(crop: np.ndarray, depth: int) -> bool:
    """Whether a crack pixel of ``crop`` is more than ``depth`` px (chessboard) from background.

    Such a pixel is the centre of a solid square of side ``2 depth + 1``,
    which holds a whole aligned block of side ``depth // 2``: blocks first
    (cheap, and enough to clear thin cracks), then two 1-D minimum filters.
    """
    from scipy.ndimage import minimum_filter1d

    b = max(1, depth // 2)
    hc, wc = crop.shape[0] // b * b, crop.shape[1] // b * b
    if not crop[:hc, :wc].reshape(hc // b, b, wc // b, b).all(axis=(1, 3)).any():
        return False
    size = 2 * depth + 1
    eroded = minimum_filter1d(crop.view(np.uint8), size, axis=0, mode="constant")
    return bool(minimum_filter1d(eroded, size, axis=1, mode="constant").any())
