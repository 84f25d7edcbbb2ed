"""Crack map loading: synthetic images, .mat, GeoJSON round trips and the real maps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from PIL import Image
from shapely.geometry import box

from doublecover.cracks.io import load_crack_map
from doublecover.errors import InvalidScenarioError
from shared_maps import crackmap_paths


def _canvas(h: int = 200, w: int = 300) -> np.ndarray:
    img = np.full((h, w), 255, np.uint8)
    img[48:53, 20:221] = 0  # horizontal crack, rows 48-52 (centre 50), cols 20-220
    return img


def test_png_scale_and_y_flip(tmp_path: Path) -> None:
    p = tmp_path / "c.png"
    Image.fromarray(_canvas()).save(p)
    net, ws = load_crack_map(p, scale=0.01, min_spur=0.0)
    assert ws.bounds == pytest.approx((0, 0, 3.0, 2.0))
    pts = np.vstack(net.polylines)
    # Row 50 of 200 from the top -> y = (200 - 50 - 0.5) * 0.01.
    assert np.median(pts[:, 1]) == pytest.approx(1.495, abs=0.011)
    assert net.length == pytest.approx(2.0, abs=0.08)


@pytest.mark.parametrize("mode", ["L", "RGB", "RGBA", "invert", "jpg"])
def test_image_modes(tmp_path: Path, mode: str) -> None:
    img = _canvas()
    arr = 255 - img if mode == "invert" else img
    suffix = ".jpg" if mode == "jpg" else ".png"
    pil = Image.fromarray(arr)
    if mode in ("RGB", "RGBA", "jpg"):
        pil = pil.convert("RGB" if mode != "RGBA" else "RGBA")
    p = tmp_path / f"c{suffix}"
    pil.save(p, quality=90) if suffix == ".jpg" else pil.save(p)
    net, _ = load_crack_map(p, scale=0.01)
    assert len(net.polylines) == 1
    assert net.length == pytest.approx(2.0, abs=0.08)


def test_fit_into_workspace(tmp_path: Path) -> None:
    p = tmp_path / "c.png"
    Image.fromarray(_canvas()).save(p)
    net, ws = load_crack_map(p)  # default: fitted into the paper's 4.7 x 4.5 m site
    s = min(4.7 / 300, 4.5 / 200)
    assert ws.bounds == (0.0, 0.0, 4.7, 4.5)
    assert net.length == pytest.approx(200 * s, rel=0.04)
    ws2 = box(1.0, 1.0, 4.0, 3.0)
    net2, out = load_crack_map(p, workspace=ws2)
    pts = np.vstack(net2.polylines)
    assert out is ws2
    assert pts[:, 0].min() > 1.0 and pts[:, 0].max() < 4.0  # centred canvas
    assert np.mean(pts[:, 0]) == pytest.approx(1.0 + (20 + 220) / 2 / 300 * 3 + 0.005, abs=0.02)


def test_mat_and_spur_pruning(tmp_path: Path) -> None:
    arr = np.zeros((100, 200), np.uint8)
    arr[50, 10:190] = 1
    arr[51:55, 100] = 2  # a 4 px spur: pruned at min_spur = 0.05 m with 0.01 m/px
    p = tmp_path / "m.mat"
    scipy.io.savemat(p, {"crackGen": arr})
    net, ws = load_crack_map(p, scale=0.01, min_spur=0.05)
    assert len(net.polylines) == 1 and net.length == pytest.approx(1.79, abs=0.01)
    net2, _ = load_crack_map(p, scale=0.01, min_spur=0.0)
    assert net2.length > net.length
    q = tmp_path / "other.mat"
    scipy.io.savemat(q, {"skel": arr})
    assert load_crack_map(q, scale=0.01)[0].length == pytest.approx(net.length)


def test_geojson_round_trip(tmp_path: Path) -> None:
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {
            "type": "LineString", "coordinates": [[0.5, 0.5], [1.5, 0.5], [1.5, 2.0]]}},
        {"type": "Feature", "properties": {}, "geometry": {
            "type": "MultiLineString", "coordinates": [[[2, 2], [3, 3]], [[3, 1], [4, 1]]]}}]}
    p = tmp_path / "c.geojson"
    p.write_text(json.dumps(fc))
    net, ws = load_crack_map(p, scale=123.0)  # scale ignored for GeoJSON
    assert ws.bounds == (0.0, 0.0, 4.7, 4.5)
    assert len(net.polylines) == 3
    assert np.array_equal(net.polylines[0], [[0.5, 0.5], [1.5, 0.5], [1.5, 2.0]])
    assert net.length == pytest.approx(2.5 + 2**0.5 + 1.0)


@pytest.mark.parametrize(("content", "match"), [
    ({"type": "Point", "coordinates": [1, 1]}, "is a Point"),
    ({"type": "LineString", "coordinates": [[0, 0], [float("nan"), 1]]}, "NaN"),
])
def test_geojson_errors(tmp_path: Path, content: dict, match: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(content))
    with pytest.raises(InvalidScenarioError, match=match):
        load_crack_map(p)


def test_raster_errors(tmp_path: Path) -> None:
    blank = tmp_path / "blank.png"
    Image.fromarray(np.full((50, 50), 255, np.uint8)).save(blank)
    with pytest.raises(InvalidScenarioError, match="empty map"):
        load_crack_map(blank)
    with pytest.raises(InvalidScenarioError, match="no such file"):
        load_crack_map(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    with pytest.raises(InvalidScenarioError, match="cannot read"):
        load_crack_map(junk)
    with pytest.raises(InvalidScenarioError, match="unknown crack map type"):
        load_crack_map(tmp_path / "map.tiff")
    good = tmp_path / "good.png"
    Image.fromarray(_canvas()).save(good)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidScenarioError, match="scale"):
            load_crack_map(good, scale=bad)
    z = tmp_path / "z.mat"
    scipy.io.savemat(z, {"crackGen": np.zeros((20, 20))})
    with pytest.raises(InvalidScenarioError, match="empty map"):
        load_crack_map(z)


@pytest.mark.shared_data
def test_real_maps_load(crackmaps_dir: Path) -> None:
    paths = crackmap_paths()
    assert len(paths) == 80
    for p in paths[::4]:  # every 4th map keeps this fast; the benchmark loads all
        net, ws = load_crack_map(p)
        assert ws.bounds == (0.0, 0.0, 4.7, 4.5)
        pts = np.vstack(net.polylines)
        assert pts.min() >= 0 and pts[:, 0].max() <= 4.7 and pts[:, 1].max() <= 4.5
        assert 0.4 < net.length < 20.0, p.name


@pytest.mark.shared_data
def test_real_density100_mat_length(crackmaps_dir: Path) -> None:
    # README: ~4,900 skeleton pixels, ~9.8 m at 2 mm/px by pixel count; the
    # 8-connected polyline length is longer by the diagonal steps (~1.15x).
    p = crackmaps_dir / "gaussian" / "Gaussian1" / "myCrackGauss_s10_100.mat"
    net, ws = load_crack_map(p, scale=0.002)
    assert ws.bounds == pytest.approx((0, 0, 6.096, 5.792))
    assert 9.5 < net.length < 12.5
