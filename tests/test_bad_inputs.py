"""Inputs found by fuzzing (issue 11): each gets one line on stderr, exit 2, and no --out folder.

Every bad file is made in ``tmp_path``; the guards answer before any
expensive stage, so these tests stay fast.  The families: raster maps that
are not crack maps, malformed GeoJSON, malformed scenario values, images
over the pixel limit, generator sizes, sizes that used to hang the planner,
misleading messages, output folders, spur pruning at ``robot.a``, warnings.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from doublecover.cli import main
from doublecover.scenario import (
    MAX_CRACK_FRACTION,
    MAX_IMAGE_PIXELS,
    MAX_ROBOTS,
    MAX_SITE_FOOTPRINTS,
)

SCENARIO = {"workspace": [4.7, 4.5], "cracks": [[[0.5, 0.5], [2.0, 2.0]]]}


def fails(argv: list[str], capsys: pytest.CaptureFixture[str], *words: str) -> str:
    """Run ``main(argv)``; assert exit 2, one stderr line holding ``words``, no traceback."""
    code = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (argv, code, err)
    assert len(lines) == 1, (argv, err)
    assert lines[0].startswith("doublecover: error: "), err
    assert "internal error" not in err and "Traceback" not in err
    for w in words:
        assert w.lower() in err.lower(), (w, err)
    return lines[0]


def plan_fails(path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], *words: str,
               extra: tuple[str, ...] = ()) -> str:
    """``plan path`` fails as :func:`fails` says, and leaves no output folder."""
    out = tmp_path / "out"
    line = fails(["plan", str(path), "--planner", "g-mscc", "--out", str(out), *extra],
                 capsys, *words)
    assert not out.exists(), line
    return line


def write_json(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data))
    return path


def write_png(path: Path, grey: np.ndarray) -> Path:
    Image.fromarray(grey.astype(np.uint8)).save(path)
    return path


def line_image(size: int = 200) -> np.ndarray:
    """A white canvas with one dark, 4 px wide diagonal-ish crack."""
    img = np.full((size, size), 255, np.uint8)
    for c in range(20, size - 20):
        r = size // 3 + c // 3
        img[r:r + 4, c] = 0
    return img


# ------------------------------------------------------------ rasters that are not crack maps

def test_noise_image_is_refused_before_tracing(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(0)
    half = write_png(tmp_path / "noise.png", (rng.random((600, 600)) < 0.5) * 255)
    line = plan_fails(half, tmp_path, capsys, "noise.png", "does not look like a crack map")
    assert f"{100 * MAX_CRACK_FRACTION:.0f} %" in line
    # Sparse noise: a small share of crack pixels, but thousands of blobs.
    speckle = write_png(tmp_path / "speckle.png", (rng.random((600, 600)) >= 0.05) * 255)
    plan_fails(speckle, tmp_path, capsys, "speckle.png", "blobs", "limit")


def test_texture_with_a_long_skeleton_is_refused(tmp_path: Path, capsys) -> None:
    # One component, 20 % crack pixels, but 80 image widths of thinned lines.
    img = np.full((400, 400), 255, np.uint8)
    img[::5, :] = 0
    img[:, 0] = 0
    plan_fails(write_png(tmp_path / "grid.png", img), tmp_path, capsys,
               "grid.png", "image sides long", "limit")


# ------------------------------------------------------------ malformed GeoJSON

def test_geojson_nested_5000_deep(tmp_path: Path, capsys) -> None:
    inner = json.dumps({"type": "LineString", "coordinates": [[0.5, 0.5], [1, 1]]})
    deep = tmp_path / "deep.geojson"
    deep.write_text('{"type": "Feature", "geometry": ' * 5000 + inner + "}" * 5000)
    plan_fails(deep, tmp_path, capsys, "deep.geojson", "nested too deeply")
    # Shallow enough for the JSON parser, still absurd for GeoJSON.
    d: dict = json.loads(inner)
    for _ in range(50):
        d = {"type": "Feature", "geometry": d}
    plan_fails(write_json(tmp_path / "nested.geojson", d), tmp_path, capsys, "nested more than")


@pytest.mark.parametrize(("data", "words"), [
    ({"type": "FeatureCollection", "features": 5}, ("'features'", "must be a list")),
    ({"type": "MultiLineString", "coordinates": 3}, ("multilinestring", "list of lines")),
    ({"type": "LineString", "coordinates": "ab"}, ("malformed coordinates",)),
])
def test_geojson_with_wrong_types(tmp_path: Path, capsys, data: dict, words: tuple) -> None:
    plan_fails(write_json(tmp_path / "bad.geojson", data), tmp_path, capsys, *words)


# ------------------------------------------------------------ malformed scenario values

@pytest.mark.parametrize(("change", "words"), [
    ({"start_poses": [[0, 0, 0], [1, 1], [2, 2, 2]]}, ("start_poses", "3-number rows")),
    ({"start_poses": [[0, 0, "x"], [1, 1, 0], [2, 2, 0]]}, ("start_poses", "finite numbers")),
    ({"sweep_angle": "abc"}, ("sweep_angle", "must be a number", "'abc'")),
    ({"workspace": [4.7, "wide"]}, ("workspace width", "must be a number")),
    ({"workspace": [[0, 0], [1, 1]]}, ("3 or more vertices",)),
    ({"cracks": 5}, ("'cracks' must be a list",)),
    ({"cracks": [[[0.5, 0.5], [1, 2, 3]]]}, ("crack 0", "2-number rows")),
    ({"cracks": [[[0.5, 0.5], [9.0, 1.0]]]}, ("crack 0 leaves the workspace at (9.000, 1.000)",)),
    ({"cracks": [[[0.5, 0.5], [1e300, 1.0]]]}, ("crack 0 leaves the workspace at (1e+300, 1)",)),
    ({"start_poses": [[1, 1, 0], [9, 1, 0], [2, 2, 0]]},
     ("start pose 1 at (9.000, 1.000) is outside the workspace",)),
])
def test_malformed_scenario_values(tmp_path: Path, capsys, change: dict, words: tuple) -> None:
    path = write_json(tmp_path / "sc.json", {**SCENARIO, **change})
    plan_fails(path, tmp_path, capsys, *words)
    yaml_path = tmp_path / "sc.yaml"
    yaml_path.write_text(path.read_text())  # JSON is YAML too
    plan_fails(yaml_path, tmp_path, capsys, *words)


def test_negative_seed_is_a_usage_error(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", SCENARIO)
    for argv in (["plan", str(path), "--out", str(tmp_path / "out"), "--seed", "-1"],
                 ["generate", "--seed", "-1", "--out", str(tmp_path / "g.geojson")]):
        with pytest.raises(SystemExit) as exc:  # argparse's own errors exit 2 directly
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
        assert "--seed" in err and "internal error" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "g.geojson").exists()


# ------------------------------------------------------------ images over the pixel limit

def test_decompression_bomb_png_is_refused_with_the_limit(tmp_path: Path, capsys) -> None:
    # Mode "1" keeps the 14,000 x 14,000 px file and its writing small; Pillow
    # itself refuses to open it (more than twice its 89 M pixel warning).
    big = tmp_path / "big.png"
    Image.new("1", (14_000, 14_000), 1).save(big)
    plan_fails(big, tmp_path, capsys, "big.png", "too large", f"{MAX_IMAGE_PIXELS:,}")
    # Between the explicit limit and Pillow's error: refused from the header.
    over = tmp_path / "over.png"
    Image.new("1", (13_000, 12_000), 1).save(over)
    plan_fails(over, tmp_path, capsys, "13000 x 12000", f"{MAX_IMAGE_PIXELS:,}")


def test_accepted_large_image_does_not_leak_pillows_warning(tmp_path: Path, capsys,
                                                            monkeypatch) -> None:
    # Pillow's warning threshold lowered below this small image stands for a
    # 12,000 px one (89 M < 144 M < MAX_IMAGE_PIXELS), without its cost.
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 30_000)
    path = write_png(tmp_path / "map.png", line_image(200))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["plan", str(path), "--robots", "1", "--planner", "g-mscc",
                     "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    assert not [w for w in caught if issubclass(w.category, Image.DecompressionBombWarning)]


# ------------------------------------------------------------ the generator

def test_generate_huge_density_is_refused(tmp_path: Path, capsys) -> None:
    out = tmp_path / "g.geojson"
    fails(["generate", "--density", "1e6", "--out", str(out)], capsys,
          "density 1e+06", "m of cracks", "limit")
    assert not out.exists()
    fails(["generate", "--workspace", "1e6", "1e6", "--out", str(out)], capsys,
          "workspace", "limit")
    assert not out.exists()


def test_generate_on_a_tiny_workspace_writes_no_empty_map(tmp_path: Path, capsys) -> None:
    out = tmp_path / "g.geojson"
    fails(["generate", "--workspace", "0.01", "0.01", "--out", str(out)], capsys,
          "no crack fits", "0.01 m x 0.01 m")
    assert not out.exists()


# ------------------------------------------------------------ sizes that used to hang

def test_huge_workspace_is_refused(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", SCENARIO)
    plan_fails(path, tmp_path, capsys, "workspace", "sensing footprints",
               f"{MAX_SITE_FOOTPRINTS:,}", extra=("--workspace", "1e6", "1e6"))


def test_huge_scale_is_refused(tmp_path: Path, capsys) -> None:
    path = write_png(tmp_path / "map.png", line_image(200))
    plan_fails(path, tmp_path, capsys, "workspace", f"{MAX_SITE_FOOTPRINTS:,}",
               extra=("--scale", "100"))


def test_too_long_cracks_are_refused(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", {"workspace": [200, 200],
                                             "cracks": [[[1, 1], [199, 199]] * 100]})
    plan_fails(path, tmp_path, capsys, "filling radii", "limit")


def test_huge_team_is_refused(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", SCENARIO)
    config = tmp_path / "team.yaml"
    config.write_text("team:\n  n_robots: 100000\n")
    plan_fails(path, tmp_path, capsys, "N = 100000", f"limit of {MAX_ROBOTS}",
               extra=("--config", str(config)))
    plan_fails(path, tmp_path, capsys, "N = 100000", extra=("--robots", "100000"))


# ------------------------------------------------------------ misleading messages

def test_empty_or_crackless_scenario_files(tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    plan_fails(empty, tmp_path, capsys, "empty.yaml is empty", "'cracks'")
    no_cracks = tmp_path / "nocracks.yaml"
    no_cracks.write_text("workspace: [4.7, 4.5]\n")
    line = plan_fails(no_cracks, tmp_path, capsys, "no 'cracks'")
    assert "unknown crack map type" not in line
    line = plan_fails(write_json(tmp_path / "nocracks.json", {"workspace": [4.7, 4.5]}),
                      tmp_path, capsys, "no 'cracks'")
    assert "GeoJSON" not in line
    plan_fails(write_json(tmp_path / "neither.json", {"name": "x"}), tmp_path, capsys,
               "neither a scenario", "nor GeoJSON")


def test_exponent_floats_in_yaml_are_numbers(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", SCENARIO)
    config = tmp_path / "robot.yaml"
    config.write_text("robot:\n  kappa_max: 1e-9\n  v_s: 3e-2\n")
    out = tmp_path / "ok"
    code = main(["plan", str(path), "--planner", "g-mscc", "--config", str(config),
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    plan = json.loads((out / "plan.json").read_text())
    assert plan["scenario"]["robot"]["kappa_max"] == 1e-9
    # A string that is not a number is still refused, by name.
    config.write_text("robot:\n  kappa_max: tight\n")
    plan_fails(path, tmp_path, capsys, "robot.kappa_max must be a number, got 'tight'",
               extra=("--config", str(config)))


@pytest.mark.parametrize("second", [[[0.5, 0.5], [2.0, 2.0]], [[1.0, 1.0], [3.0, 3.0]]],
                         ids=["duplicate", "overlapping"])
def test_duplicate_or_overlapping_cracks(tmp_path: Path, capsys, second: list) -> None:
    path = write_json(tmp_path / "sc.json", {**SCENARIO, "cracks": [SCENARIO["cracks"][0],
                                                                     second]})
    plan_fails(path, tmp_path, capsys, "cracks 0 and 1 overlap", "one crack only")


# ------------------------------------------------------------ output folders

def test_failed_runs_leave_no_output_folder(tmp_path: Path, capsys) -> None:
    out = tmp_path / "deep" / "out"
    bad = write_json(tmp_path / "bad.json", {**SCENARIO, "sweep_angle": "abc"})
    fails(["plan", str(bad), "--out", str(out)], capsys, "sweep_angle")
    assert not (tmp_path / "deep").exists()
    fails(["simulate", str(bad), "--out", str(out)], capsys, "not a doublecover plan")
    assert not (tmp_path / "deep").exists()
    # A folder that was there before is kept, and holds no new files.
    out.mkdir(parents=True)
    fails(["plan", str(bad), "--out", str(out)], capsys, "sweep_angle")
    assert out.is_dir() and not any(out.iterdir())


# ------------------------------------------------------------ spurs pruned at robot.a

def test_raster_spurs_are_pruned_at_the_configured_a(tmp_path: Path, capsys) -> None:
    # 200 px on the 4.5 m side: 2.25 cm/px; the spur is 5 px = ~11 cm long,
    # kept at the default a = 6.9 cm, pruned at a = 0.2 m.
    img = np.full((200, 200), 255, np.uint8)
    img[100:102, 20:180] = 0
    img[95:100, 100:102] = 0
    path = write_png(tmp_path / "spur.png", img)

    def n_cracks(*extra: str) -> int:
        out = tmp_path / f"out{len(extra)}"
        code = main(["plan", str(path), "--robots", "1", "--planner", "g-mscc",
                     "--out", str(out), *extra])
        assert code == 0, capsys.readouterr().err
        return len(json.loads((out / "plan.json").read_text())["scenario"]["cracks"])

    config = tmp_path / "a.yaml"
    config.write_text("robot:\n  a: 0.2\n  kappa_max: 2.0\n")  # kappa_max * a <= 0.6
    assert n_cracks() == 3
    assert n_cracks("--config", str(config)) == 1


# ------------------------------------------------------------ warnings

def test_many_robots_plot_without_a_layout_warning(tmp_path: Path, capsys) -> None:
    path = write_json(tmp_path / "sc.json", SCENARIO)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["plan", str(path), "--robots", "200", "--planner", "g-mscc",
                     "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    assert not [w for w in caught if "layout" in str(w.message).lower()]


# ------------------------------------------------------------ plan files and bench options

def test_show_refuses_a_plan_with_nan_coordinates(tmp_path: Path, capsys) -> None:
    # `show` used to plot such a plan and exit 0.
    assert main(["plan", str(write_json(tmp_path / "s.json", SCENARIO)), "--planner", "g-mscc",
                 "--out", str(tmp_path / "p")]) == 0
    capsys.readouterr()
    data = json.loads((tmp_path / "p" / "plan.json").read_text())
    data["robots"][0]["segments"][0]["xy"][0][1] = float("nan")
    bad = write_json(tmp_path / "bad.json", data)
    line = fails(["show", str(bad), "--out", str(tmp_path / "bad.png")], capsys, "not finite")
    assert "robot 1 of" in line
    assert not (tmp_path / "bad.png").exists()


def test_bench_planning_needs_a_repeat(capsys) -> None:
    fails(["bench", "planning", "--repeats", "0"], capsys, "--repeats", "at least 1")
