"""The benchmark runner and suites: same CSV everywhere, resume, interruption, reports."""

from __future__ import annotations

import csv
import math

import pytest

from doublecover.bench import suites
from doublecover.bench.runner import (
    COLUMNS,
    TIMING_COLUMNS,
    RunSpec,
    comparable,
    read_rows,
    run_sweep,
)
from doublecover.cli import main
from doublecover.errors import InvalidScenarioError

PLANNERS = ("g-mscc", "mgreedy", "s-mscc")


def tiny_specs() -> list[RunSpec]:
    """Six quick runs: two generated density-50 maps x three planners."""
    return [RunSpec(f"gen:uniform:50:{seed}:1", f"tiny{seed}", pl, 3, seed=seed)
            for seed in (0, 1) for pl in PLANNERS]


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    path = tmp_path_factory.mktemp("local") / "r.csv"
    rep = run_sweep(tiny_specs(), path, jobs=1, progress=False)
    assert rep.executed == 6 and rep.failed == 0
    return rep.rows


def test_rows_are_complete_and_sorted(local_rows):
    assert [r["key"] for r in local_rows] == sorted(r["key"] for r in local_rows)
    assert all(set(r) == set(COLUMNS) for r in local_rows)
    assert all(r["status"] == "ok" for r in local_rows)
    for r in local_rows:
        assert float(r["sensor_coverage"]) >= 0.99
        assert float(r["filling_coverage"]) >= 0.999


def test_process_pool_gives_the_same_csv(local_rows, tmp_path):
    rep = run_sweep(tiny_specs(), tmp_path / "p.csv", jobs=2, progress=False)
    assert comparable(rep.rows) == comparable(local_rows)


def test_dask_gives_the_same_csv(local_rows, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        rep = run_sweep(tiny_specs(), tmp_path / "d.csv", scheduler=cluster.scheduler_address,
                        progress=False)
    assert rep.executed == 6
    assert comparable(rep.rows) == comparable(local_rows)
    # Timing columns exist but are excluded from the comparison.
    assert all(r["planning_time_s"] for r in rep.rows)
    assert "planning_time_s" in TIMING_COLUMNS


def test_interrupted_sweep_keeps_rows_and_resume_skips_them(local_rows, tmp_path):
    path = tmp_path / "i.csv"
    seen = []

    def stop_after_two(row):
        seen.append(row["key"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(tiny_specs(), path, jobs=1, progress=False, on_row=stop_after_two)
    kept = read_rows(path)
    assert [r["key"] for r in kept] == sorted(seen)
    with pytest.raises(InvalidScenarioError, match="--resume"):
        run_sweep(tiny_specs(), path, jobs=1, progress=False)
    rep = run_sweep(tiny_specs(), path, jobs=1, progress=False, resume=True)
    assert (rep.executed, rep.skipped) == (4, 2)
    assert comparable(rep.rows) == comparable(local_rows)
    again = run_sweep(tiny_specs(), path, jobs=1, progress=False, resume=True)
    assert (again.executed, again.skipped) == (0, 6)


def test_rows_written_before_the_sweep_ends(tmp_path):
    path = tmp_path / "w.csv"
    counts = []
    run_sweep(tiny_specs()[:3], path, jobs=1, progress=False,
              on_row=lambda _row: counts.append(len(read_rows(path))))
    assert counts == [1, 2, 3]


def test_failed_run_is_recorded_not_fatal(tmp_path):
    specs = [RunSpec("gen:uniform:50:0:1", "bad", "scc", 3)]  # scc refuses N = 3
    rep = run_sweep(specs, tmp_path / "f.csv", jobs=1, progress=False)
    assert rep.failed == 1 and rep.rows[0]["status"] == "error"
    assert "single-robot" in rep.rows[0]["error"]


def test_density_summary_and_reductions():
    rows = []
    for dens, base in ((50, 100.0), (100, 200.0)):
        for k, (pl, factor) in enumerate((("hcmr", 0.8), ("g-mscc", 1.0), ("mgreedy", 1.1))):
            for j, jitter in enumerate((-1.0, 1.0)):
                rows.append({"status": "ok", "distribution": "uniform", "density": dens,
                             "planner": pl, "n_robots": 3, "key": f"{dens}{k}{j}",
                             "total_path_length_m": base * factor + jitter,
                             "task_time_s": 10 * base * factor + jitter,
                             "sensor_coverage": 1.0, "filling_coverage": 1.0})
    rows.append({"status": "ok", "distribution": "uniform", "density": 50, "planner": "hcmr",
                 "n_robots": 1, "key": "single", "total_path_length_m": 70.0,
                 "task_time_s": 2400.0, "sensor_coverage": 1.0, "filling_coverage": 1.0})
    summary = suites.density_summary(rows, team=3)
    cell = next(s for s in summary if s["planner"] == "hcmr" and s["density"] == 50
                and s["n_robots"] == 3)
    assert (cell["path_mean"], cell["path_std"], cell["n_maps"]) == (80.0, 1.0, 2)
    single = next(s for s in summary if s["n_robots"] == 1)
    assert single["time_norm_mean"] == 800.0
    red = suites.reductions(summary, "hcmr")["uniform"]
    assert red["path"]["mean"] == pytest.approx(0.2)
    assert red["time"]["mean"] == pytest.approx(0.2)
    assert {b for _, _, b in red["path"]["per_density"]} == {"g-mscc"}


def test_fit_exponents_recovers_a_power_law():
    rows = [{"planner": "p", "status": "ok", "area_factor": a, "planning_time_s": 0.5 * a**1.5,
             "peak_mem_mb": 3.0 * a, "time_routing_s": 0.1 * a**2} for a in (1, 4, 9, 16, 25)]
    fit = suites.fit_exponents(rows)["p"]
    assert fit["time_exponent"] == pytest.approx(1.5)
    assert fit["memory_exponent"] == pytest.approx(1.0)
    assert fit["routing_exponent"] == pytest.approx(2.0)


def test_cli_scaling_tiny(tmp_path):
    out = tmp_path / "s"
    assert main(["bench", "scaling", "--out", str(out), "--factors", "1", "2",
                 "--planners", "mgreedy", "--jobs", "1", "--no-progress"]) == 0
    rows = read_rows(out / "scaling.csv")
    assert [r["area_factor"] for r in rows] == ["1", "4"]
    assert all(float(r["peak_mem_mb"]) > 0 for r in rows)
    fit = list(csv.DictReader((out / "scaling-fit.csv").open()))
    assert fit[0]["planner"] == "mgreedy" and math.isfinite(float(fit[0]["time_exponent"]))
    assert (out / "scaling.png").stat().st_size > 0
    # A second call without --resume or --force refuses to mix results.
    assert main(["bench", "scaling", "--out", str(out), "--factors", "1",
                 "--planners", "mgreedy", "--jobs", "1", "--no-progress"]) == 2
    assert main(["bench", "scaling", "--out", str(out), "--factors", "1", "2",
                 "--planners", "mgreedy", "--jobs", "1", "--no-progress", "--resume"]) == 0


def test_cli_rejects_unknown_planner(tmp_path, capsys):
    assert main(["bench", "scaling", "--out", str(tmp_path), "--planners", "nope"]) == 2
    assert "unknown planner 'nope'" in capsys.readouterr().err


@pytest.mark.shared_data
def test_cli_table1_two_maps(crackmaps_dir, tmp_path):
    out = tmp_path / "t"
    assert main(["bench", "table1", "--out", str(out), "--maps", "U80", "G100",
                 "--planners", "g-mscc", "mgreedy", "s-mscc", "--jobs", "2",
                 "--no-progress"]) == 0
    rows = read_rows(out / "table1.csv")
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    md = (out / "table1.md").read_text()
    assert "| G-mSCC (paper) | 95 | 96 |" in md  # U80 and G100 path lengths of Table I
    assert "S-mSCC (ours)" in md and "1.54 mm per pixel" in md
    assert (out / "fig8.png").stat().st_size > 0


@pytest.mark.shared_data
def test_cli_density_tiny(crackmaps_dir, tmp_path):
    out = tmp_path / "d"
    assert main(["bench", "density", "--out", str(out), "--densities", "35",
                 "--max-per-category", "1", "--planners", "g-mscc", "mgreedy",
                 "--jobs", "1", "--no-progress"]) == 0
    rows = read_rows(out / "density.csv")
    # 2 distributions x 1 map x 2 team sizes x 2 planners
    assert len(rows) == 8 and {r["n_robots"] for r in rows} == {"1", "3"}
    assert (out / "density.png").stat().st_size > 0
    assert "Reductions" in (out / "density.md").read_text()
