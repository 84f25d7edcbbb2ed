"""``doublecover bench`` fails when a run of its sweep fails (CI relies on it)."""

from __future__ import annotations

from doublecover.bench import EXIT_RUNS_FAILED
from doublecover.bench import data as bench_data
from doublecover.cli import main
from doublecover.errors import InvalidScenarioError


def test_a_sweep_whose_runs_all_error_exits_non_zero(tmp_path, monkeypatch, capsys) -> None:
    def missing():
        raise InvalidScenarioError("the shared crack maps were not found")

    # As on a clone without ../shared: every Table I run becomes an error row.
    monkeypatch.setattr(bench_data, "crackmaps_dir", missing)
    code = main(["bench", "table1", "--out", str(tmp_path / "t1"), "--maps", "U80",
                 "--planners", "g-mscc", "mgreedy", "--jobs", "1", "--no-progress"])
    assert code == EXIT_RUNS_FAILED != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1  # --no-progress: only the summary
    assert err[0].startswith("doublecover bench: error: 2 of 2 runs failed (first: ")
    assert "crack maps were not found" in err[0]
    assert (tmp_path / "t1" / "table1.md").exists()  # the reports are still written
    # A sweep without errors exits 0: test_bench.test_cli_table1_two_maps.

