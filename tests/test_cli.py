"""The command line: files it writes, and a one-line error for every bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from doublecover.cli import main

METRIC_KEYS = {"planner", "n_robots", "total_path_length_m", "task_time_s", "sensor_coverage",
               "filling_coverage", "conflicts", "connection_length_m", "lower_bound_path_m",
               "lower_bound_time_s", "planning_time_s", "robots"}


def geojson(path: Path, lines: list) -> Path:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {},
         "geometry": {"type": "LineString", "coordinates": c}} for c in lines]}))
    return path


@pytest.fixture()
def small_map(tmp_path: Path) -> Path:
    return geojson(tmp_path / "map.geojson", [[[1, 1], [1.6, 1.4], [2.2, 1.3]],
                                              [[3, 3], [3.4, 3.5]]])


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_plan_writes_the_four_files(small_map: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code, stdout, _ = run(["plan", str(small_map), "--robots", "2", "--planner", "g-mscc",
                           "--out", str(out)], capsys)
    assert code == 0
    for name in ("plan.json", "metrics.json", "plan.png", "plan.geojson", "schedule.csv"):
        assert (out / name).stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) >= METRIC_KEYS
    assert m["n_robots"] == 2 and len(m["robots"]) == 2
    assert m["sensor_coverage"] >= 0.99 and m["sensor_coverage"] <= 1
    assert m["filling_coverage"] >= 0.999
    gj = json.loads((out / "plan.geojson").read_text())
    assert gj["type"] == "FeatureCollection"
    assert {f["properties"]["mode"] for f in gj["features"]} <= {"explore", "service", "transit",
                                                                "wait"}
    assert {f["properties"]["robot"] for f in gj["features"]} == {0, 1}
    assert "sensor coverage" in stdout


def test_plan_json_is_byte_identical_for_a_seed(small_map: Path, tmp_path: Path, capsys) -> None:
    for d in ("a", "b"):
        assert run(["plan", str(small_map), "--planner", "g-mscc", "--seed", "3",
                    "--out", str(tmp_path / d)], capsys)[0] == 0
    assert (tmp_path / "a/plan.json").read_bytes() == (tmp_path / "b/plan.json").read_bytes()


def test_outputs_are_not_overwritten_without_force(small_map: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert run(["plan", str(small_map), "--planner", "g-mscc", "--out", str(out)], capsys)[0] == 0
    before = (out / "plan.json").read_bytes()
    code, _, err = run(["plan", str(small_map), "--planner", "g-mscc", "--robots", "1",
                        "--out", str(out)], capsys)
    assert code != 0 and "--force" in err
    assert (out / "plan.json").read_bytes() == before
    code, _, _ = run(["plan", str(small_map), "--planner", "g-mscc", "--robots", "1",
                      "--out", str(out), "--force"], capsys)
    assert code == 0 and (out / "plan.json").read_bytes() != before


@pytest.mark.parametrize("name", ["plan.json", "schedule.csv", "plan.geojson", "metrics.json"])
def test_an_unwritable_output_file_is_a_one_line_error(small_map: Path, tmp_path: Path,
                                                       name: str, capsys) -> None:
    # The big files are written piece by piece; a path that cannot be opened fails
    # as plainly as the ones written whole.
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    code, _, err = run(["plan", str(small_map), "--planner", "g-mscc", "--out", str(out),
                        "--force"], capsys)
    assert code != 0
    assert err.strip().splitlines() == [f"doublecover: error: cannot write {out / name}: "
                                        "Is a directory"]


def test_show_and_generate(small_map: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert run(["plan", str(small_map), "--planner", "g-mscc", "--out", str(out)], capsys)[0] == 0
    code, stdout, _ = run(["show", str(out / "plan.json"), "--out", str(tmp_path / "s.png")],
                          capsys)
    assert code == 0 and (tmp_path / "s.png").exists() and "robot 1" in stdout
    for name in ("gen.geojson", "gen.yaml"):
        code, _, _ = run(["generate", "--density", "50", "--seed", "2",
                          "--out", str(tmp_path / name)], capsys)
        assert code == 0
        code, _, _ = run(["plan", str(tmp_path / name), "--planner", "g-mscc",
                          "--out", str(tmp_path / ("p-" + name))], capsys)
        assert code == 0


def bad_inputs(tmp: Path) -> list[tuple[list[str], str]]:
    """(argv, expected words in the error) for every bad input DESIGN names, and more."""
    empty = geojson(tmp / "empty.geojson", [])
    outside = geojson(tmp / "outside.geojson", [[[1, 1], [6, 1]]])
    nan = tmp / "nan.geojson"
    nan.write_text('{"type": "LineString", "coordinates": [[1, 1], [NaN, 2]]}')
    overlap = geojson(tmp / "overlap.geojson", [[[1, 1], [2, 1], [1.5, 1]]])
    good = geojson(tmp / "good.geojson", [[[1, 1], [2, 1.5]]])
    neg = tmp / "neg.yaml"
    neg.write_text("robot:\n  r: -0.2\n")
    big_a = tmp / "biga.yaml"
    big_a.write_text("robot:\n  a: 0.3\n")
    unknown = tmp / "unknown.yaml"
    unknown.write_text("robot:\n  speed: 1\n")
    notimg = tmp / "broken.png"
    notimg.write_bytes(b"not a png")
    badplan = tmp / "plan.json"
    badplan.write_text('{"format": "something else"}')
    out = str(tmp / "o")
    return [
        (["plan", str(tmp / "missing.png"), "--out", out], "no such file"),
        (["plan", str(notimg), "--out", out], "broken.png"),
        (["plan", str(tmp / "map.txt"), "--out", out], "map.txt"),
        (["plan", str(empty), "--out", out], "empty"),
        (["plan", str(outside), "--out", out], "leaves the workspace"),
        (["plan", str(nan), "--out", out], "finite"),
        (["plan", str(overlap), "--out", out], "overlap"),
        (["plan", str(good), "--config", str(neg), "--out", out], "robot.r must be positive"),
        (["plan", str(good), "--config", str(big_a), "--out", out], "smaller than"),
        (["plan", str(good), "--config", str(unknown), "--out", out], "unknown key"),
        (["plan", str(good), "--robots", "0", "--out", out], "at least one robot"),
        (["plan", str(good), "--robots", "2", "--planner", "scc", "--out", out], "single-robot"),
        (["plan", str(good), "--workspace", "-1", "2", "--out", out], "positive"),
        (["plan", str(good), "--scale", "-0.1", "--out", out], "scale"),
        (["plan", str(good), "--planner", "nope", "--out", out], "invalid choice"),
        (["show", str(badplan)], "not a doublecover plan"),
        (["show", str(tmp / "none.json")], "no such file"),
    ]


def test_every_bad_input_gets_a_one_line_error(tmp_path: Path, capsys) -> None:
    (tmp_path / "map.txt").write_text("x")
    for argv, words in bad_inputs(tmp_path):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own errors
            code = int(exc.code or 0)
        err = capsys.readouterr().err
        assert code != 0, argv
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1, (argv, err)
        assert "Traceback" not in err
        assert words.lower() in err.lower(), (argv, err)
        assert not (tmp_path / "o" / "plan.json").exists(), argv


def test_demo_writes_the_four_files(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    code, stdout, _ = run(["demo", "--out", str(out)], capsys)
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"plan.json", "metrics.json", "plan.png",
                                              "plan.geojson", "schedule.csv"}
    assert "demo" in stdout


@pytest.mark.slow
def test_simulate_writes_metrics_and_picture(tmp_path: Path, capsys) -> None:
    crack = geojson(tmp_path / "one.geojson", [[[1.0, 1.0], [1.4, 1.2], [1.8, 1.25]]])
    plan_dir = tmp_path / "plan"
    assert run(["plan", str(crack), "--robots", "1", "--planner", "scc",
                "--out", str(plan_dir)], capsys)[0] == 0
    sim = tmp_path / "sim"
    code, stdout, _ = run(["simulate", str(plan_dir / "plan.json"), "--out", str(sim),
                           "--no-animation"], capsys)
    assert code == 0 and "filling coverage" in stdout
    m = json.loads((sim / "sim_metrics.json").read_text())
    assert m["filling_coverage"] >= 0.99 and m["failed_solves"] == 0
    assert (sim / "simulation.png").stat().st_size > 0
    # A second run into the same folder is refused, not overwritten.
    code, _, err = run(["simulate", str(plan_dir / "plan.json"), "--out", str(sim)], capsys)
    assert code != 0 and "--force" in err


def test_plan_with_auto_sweep_angle(tmp_path) -> None:
    """--sweep-angle auto plans at one of the candidate angles and says which."""
    import math

    from doublecover.cracks.generator import demo_scenario
    from doublecover.pipeline import candidate_sweep_angles

    out = tmp_path / "auto"
    sc = demo_scenario(seed=1, n_robots=2)
    scen = tmp_path / "scen.json"
    scen.write_text(json.dumps(sc.to_dict()))
    assert main(["plan", str(scen), "--planner", "g-mscc", "--sweep-angle", "auto",
                 "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    tried = plan["info"]["sweep_angle_objectives_m"]
    chosen = plan["info"]["sweep_angle_deg"]
    assert len(tried) == len(candidate_sweep_angles(sc))
    assert tried[f"{chosen:.1f}"] == min(tried.values())
    assert math.isclose(math.degrees(plan["scenario"]["sweep_angle"]), chosen)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["sensor_coverage"] >= 0.999 and metrics["filling_coverage"] == 1.0
