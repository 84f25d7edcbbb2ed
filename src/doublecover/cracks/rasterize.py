"""Drawing crack polylines into a boolean mask: synthetic raster maps for tests and benchmarks.

The inverse of :mod:`doublecover.cracks.raster`: polylines in pixel
coordinates ``(row, col)`` are drawn as strokes ``2 * radius + 1`` px wide
(:func:`skimage.draw.line` along each segment, repeated at every offset of a
digital disk), into a new array or into ``out`` (for example a writable
:func:`numpy.lib.format.open_memmap` of a mask larger than memory should
hold).  Memory beyond ``out``: one segment's pixels at a time.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["draw_crack_mask"]


def draw_crack_mask(polylines: Iterable[np.ndarray], shape: tuple[int, int], *,
                    radius: int = 2, out: np.ndarray | None = None) -> np.ndarray:
    """Draw polylines ``(K, 2)`` of ``(row, col)`` pixel coordinates as crack strokes.

    Parameters
    ----------
    polylines : iterable of (K, 2) float arrays [px]
        Pixel positions ``(row, col)``; parts outside the canvas are clipped.
    shape : (H, W)
        Canvas size [px].
    radius : int
        Stroke half-width [px] >= 0 (0 draws 8-connected 1 px lines).
    out : (H, W) bool array, optional
        Drawn into in place (and returned) instead of a new array.

    Returns
    -------
    (H, W) bool array, True on the strokes.

    Examples
    --------
    >>> m = draw_crack_mask([np.array([[2.0, 1.0], [2.0, 8.0]])], (5, 10), radius=1)
    >>> m.sum(axis=1).tolist()
    [0, 10, 10, 10, 0]
    """
    from skimage.draw import line

    h, w = shape
    mask = np.zeros(shape, dtype=bool) if out is None else out
    rr, cc = np.mgrid[-radius:radius + 1, -radius:radius + 1]
    disk = rr ** 2 + cc ** 2 <= radius ** 2 + radius  # a round digital disk
    offsets = np.column_stack((rr[disk], cc[disk]))
    for pl in polylines:
        pts = np.rint(np.asarray(pl, dtype=float)).astype(np.int64)
        for (r0, c0), (r1, c1) in zip(pts[:-1].tolist(), pts[1:].tolist(), strict=True):
            lr, lc = line(r0, c0, r1, c1)
            for dr, dc in offsets.tolist():
                r, c = lr + dr, lc + dc
                ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
                mask[r[ok], c[ok]] = True
    return mask
