"""Raster extraction internals: run labelling, pixel graph, thinning, tiles (DESIGN stage 1).

Oracles: :func:`scipy.ndimage.label` for the components,
:func:`skimage.morphology.skeletonize` on the whole image for the thinning,
:func:`skan.csr.skeleton_to_csgraph` for the pixel graph, and the untiled
extraction for the tiled one.  The crack-drawing strategy lives here, as it
draws pixels rather than the metric networks of ``strategies.py``.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage
from skan.csr import skeleton_to_csgraph
from skimage.morphology import skeletonize

from doublecover.cracks import tiles
from doublecover.cracks.pixels import components, label_runs, skeleton_graph
from doublecover.cracks.raster import raster_to_network
from doublecover.cracks.rasterize import draw_crack_mask
from doublecover.cracks.tiles import disjoint_boxes, skeleton_pixels
from doublecover.scenario import MAX_CRACK_FRACTION

EIGHT = np.ones((3, 3), dtype=bool)


@st.composite
def random_masks(draw: st.DrawFn, max_side: int = 48) -> np.ndarray:
    h = draw(st.integers(1, max_side))
    w = draw(st.integers(1, max_side))
    density = draw(st.floats(0.02, 0.8))
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).random((h, w)) < density


@st.composite
def crack_drawings(draw: st.DrawFn, tile: int) -> tuple[np.ndarray, int]:
    """A mask a few thousand px wide with cracks crossing tile borders and corners."""
    h = draw(st.integers(3 * tile // 2, 5 * tile))
    w = draw(st.integers(3 * tile // 2, 6 * tile))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    corners = [np.array([r, c], float) for r in range(tile, h, tile) for c in range(tile, w, tile)]
    lines = []
    for _ in range(draw(st.integers(1, 8))):
        k = int(rng.integers(2, 7))
        pts = rng.uniform([0, 0], [h - 1, w - 1], size=(k, 2))
        if corners and rng.random() < 0.5:  # through a tile corner
            pts[k // 2] = corners[int(rng.integers(len(corners)))]
        lines.append(pts)
    radius = draw(st.integers(0, 4))
    mask = draw_crack_mask(lines, (h, w), radius=radius)
    # A crack map, not a blot: the reader refuses masks denser than this.
    assume(mask.mean() <= MAX_CRACK_FRACTION)
    return mask, radius


@settings(max_examples=150, deadline=None)
@given(mask=random_masks())
def test_run_labelling_matches_scipy(mask: np.ndarray) -> None:
    ref, n_ref = ndimage.label(mask, structure=EIGHT)
    n, boxes, labels = label_runs(mask, labels=True)
    assert n == n_ref
    assert labels is not None and np.array_equal(labels > 0, mask)
    # The same partition, and components numbered by their first pixel.
    assert len(set(zip(ref[mask].tolist(), labels[mask].tolist(), strict=True))) == n
    first = labels.ravel()[np.flatnonzero(mask)]
    assert np.array_equal(np.unique(first, return_index=True)[1], np.sort(
        np.unique(first, return_index=True)[1]))
    for k, sl in enumerate(ndimage.find_objects(labels)):
        assert boxes[k].tolist() == [sl[0].start, sl[0].stop, sl[1].start, sl[1].stop]
    crops = list(components(mask).crops())
    assert sum(int(c.sum()) for _, _, c in crops) == int(mask.sum())
    for k, (r0, c0, crop) in enumerate(crops):
        assert np.array_equal(crop, labels[r0:r0 + crop.shape[0], c0:c0 + crop.shape[1]] == k + 1)


@settings(max_examples=150, deadline=None)
@given(mask=random_masks())
def test_pixel_graph_matches_skan(mask: np.ndarray) -> None:
    if mask.sum() < 2:
        return
    ref, _ = skeleton_to_csgraph(mask)
    got = skeleton_graph(np.flatnonzero(mask), mask.shape)
    assert np.array_equal(got.indptr, ref.indptr)
    assert np.array_equal(got.indices, ref.indices)
    assert np.array_equal(got.data, ref.data)


@pytest.mark.parametrize("threaded_pixels", [0, 10**12], ids=["threads", "serial"])
@settings(max_examples=100, deadline=None)
@given(mask=random_masks(64))
def test_thinning_by_component_is_whole_image_thinning(mask: np.ndarray,
                                                       threaded_pixels: int) -> None:
    # THREADED_PIXELS = 0: the components are thinned on a thread pool (>= 2 cores).
    with mock.patch.object(tiles, "THREADED_PIXELS", threaded_pixels):
        got = skeleton_pixels(mask)
    assert np.array_equal(got, np.flatnonzero(skeletonize(mask)))


def test_disjoint_boxes_share_no_pixel() -> None:
    rng = np.random.default_rng(3)
    r0, c0 = rng.integers(0, 90, (2, 60))
    boxes = np.column_stack((r0, r0 + rng.integers(1, 12, 60), c0, c0 + rng.integers(1, 12, 60)))
    out = disjoint_boxes(boxes)
    cover = np.zeros((110, 110), dtype=int)
    for a, b, c, d in out.tolist():
        cover[a:b, c:d] += 1
    assert cover.max() == 1
    for a, b, c, d in boxes.tolist():  # every input box lies in one merged box
        assert sum(a >= o[0] and b <= o[1] and c >= o[2] and d <= o[3] for o in out.tolist()) == 1


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data(), tile=st.sampled_from([200, 256, 384]))
def test_tiled_extraction_equals_untiled(data: st.DataObject, tile: int) -> None:
    mask, _ = data.draw(crack_drawings(tile))
    whole = skeleton_pixels(mask)
    assert np.array_equal(whole, np.flatnonzero(skeletonize(mask)))
    assert np.array_equal(skeleton_pixels(mask, tile=tile), whole)
    net_w, _ = raster_to_network(mask, scale=0.002, min_spur=0.02)
    net_t, _ = raster_to_network(mask, scale=0.002, min_spur=0.02, tile=tile)
    assert len(net_t.polylines) == len(net_w.polylines)
    for a, b in zip(net_t.polylines, net_w.polylines, strict=True):
        assert np.array_equal(a, b)


def test_tiles_widen_their_margin_for_thick_strokes() -> None:
    # 81 px strokes need more thinning passes than the default 64 px margin
    # absorbs; the depth check widens it, so the tiles still agree.
    rng = np.random.default_rng(1)
    mask = draw_crack_mask([rng.uniform([0, 0], [1200, 1500], (3, 2)) for _ in range(3)],
                           (1200, 1500), radius=40)
    assert np.array_equal(skeleton_pixels(mask, tile=300), np.flatnonzero(skeletonize(mask)))


def test_tiled_extraction_reads_a_memmap(tmp_path) -> None:
    path = tmp_path / "mask.npy"
    mm = np.lib.format.open_memmap(path, mode="w+", dtype=np.bool_, shape=(1500, 2100))
    draw_crack_mask([np.array([[10.0, 5.0], [1490.0, 2090.0]]),
                     np.array([[1400.0, 30.0], [512.0, 1024.0], [20.0, 2000.0]])],
                    mm.shape, radius=3, out=mm)
    mm.flush()
    ro = np.load(path, mmap_mode="r")
    tiled = skeleton_pixels(ro, tile=512)
    assert np.array_equal(tiled, np.flatnonzero(skeletonize(np.array(ro))))
    net, ws = raster_to_network(ro, scale=0.002)
    assert ws.bounds == pytest.approx((0.0, 0.0, 4.2, 3.0))
    assert len(net.polylines) == 4  # two strokes crossing once


def test_npy_noise_is_still_refused(tmp_path) -> None:
    from doublecover.cracks.io import load_crack_map
    from doublecover.errors import InvalidScenarioError

    path = tmp_path / "noise.npy"
    np.save(path, np.random.default_rng(0).random((3000, 3000)) < 0.05)
    with pytest.raises(InvalidScenarioError, match="does not look like a crack map"):
        load_crack_map(path, scale=0.002)
    np.save(path, np.zeros((4, 5, 6), dtype=bool))
    with pytest.raises(InvalidScenarioError, match="2-D bool or uint8"):
        load_crack_map(path, scale=0.002)


def test_large_image_flag_and_the_limit_message(tmp_path, capsys) -> None:
    from PIL import Image

    from doublecover.cli import main

    mask = draw_crack_mask([np.array([[100.0, 50.0], [400.0, 900.0]])], (500, 1000), radius=2)
    png = tmp_path / "m.png"
    Image.fromarray(~mask).save(png)
    code = main(["plan", str(png), "--robots", "1", "--planner", "g-mscc", "--large-image",
                 "--scale", "0.004", "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "plan.json").exists()
    big = tmp_path / "big.png"
    Image.new("1", (13_000, 12_000), 1).save(big)
    assert main(["plan", str(big), "--robots", "1", "--out", str(tmp_path / "o2")]) == 2
    assert "--large-image" in capsys.readouterr().err


@settings(max_examples=80, deadline=None)
@given(mask=random_masks(60), depth=st.integers(1, 6), blob=st.integers(0, 20))
def test_deep_pixel_check_is_the_chessboard_distance(mask: np.ndarray, depth: int,
                                                     blob: int) -> None:
    from doublecover.cracks.tiles import _has_deep_pixels

    mask = mask.copy()
    mask[:blob, :blob] = True  # a solid block, so that deep pixels occur
    dist = ndimage.distance_transform_cdt(np.pad(mask, 1), metric="chessboard")
    assert _has_deep_pixels(mask, depth) == bool((dist > depth).any())
