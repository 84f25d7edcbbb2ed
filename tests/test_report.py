"""``doublecover report``: one self-contained HTML page, checked by parsing it.

The page is parsed with the standard library's :mod:`html.parser`; where a
headless Chromium or Firefox is installed, it is also opened and its DOM
read back (skipped otherwise, with that reason).
"""

from __future__ import annotations

import base64
import json
import math
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import yaml

from doublecover.cli import main


class Page(HTMLParser):
    """The parts of the report the tests look at."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.rows: list[dict[str, str | None]] = []   # timeline rows
        self.rects: list[tuple[int, dict[str, str | None]]] = []  # (row, rect attributes)
        self.metrics: dict[tuple[str, str], str] = {}  # (key, source) -> JSON value
        self.links: list[str] = []
        self._row: int | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "g" and a.get("class") == "timeline-row":
            self._row = int(a["data-robot"] or -1)
            self.rows.append(a)
        elif tag == "rect" and self._row is not None and "data-mode" in a:
            self.rects.append((self._row, a))
        elif tag == "tr" and "data-key" in a:
            self.metrics[(a["data-key"] or "", a["data-source"] or "")] = a["data-value"] or ""
        elif tag == "a" and a.get("class") == "file":
            self.links.append(a["href"] or "")

    def handle_endtag(self, tag: str) -> None:
        if tag == "g":
            self._row = None


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A plan with depots and return, written by ``doublecover plan``, and a schedule beside it."""
    tmp = tmp_path_factory.mktemp("report")
    sc = {"workspace": [3.0, 2.5], "name": "report-test",
          "cracks": [[[0.5, 0.5], [1.2, 0.9], [2.0, 0.8]], [[2.2, 1.8], [2.6, 2.2]]],
          "team": {"n_robots": 3, "depots": [[0.1, 0.1, 0.0], [2.9, 0.1, 0.0], [1.5, 2.4, 0.0]],
                   "return": True}}
    (tmp / "sc.yaml").write_text(yaml.safe_dump(sc))
    assert main(["plan", str(tmp / "sc.yaml"), "--planner", "hcmr", "--out",
                 str(tmp / "plan")]) == 0
    (tmp / "plan" / "schedule.csv").write_text("robot,t,x,y,heading,mode,nozzle,speed\n")
    return tmp / "plan" / "plan.json"


def test_the_report_holds_picture_timeline_metrics_and_links(planned: Path, tmp_path: Path,
                                                              capsys) -> None:
    out = tmp_path / "elsewhere" / "report.html"
    assert main(["report", str(planned), "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    page = parse(out)
    plan = json.loads(planned.read_text())
    metrics = json.loads(planned.with_name("metrics.json").read_text())
    # The picture is embedded: a PNG in a data URL.
    imgs = [a for t, a in page.tags if t == "img"]
    assert len(imgs) == 1
    src = imgs[0]["src"] or ""
    assert src.startswith("data:image/png;base64,")
    png = base64.b64decode(src.split(",", 1)[1])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    # One timeline row per robot, one bar per segment, ending at the robot's time.
    assert [int(r["data-robot"] or -1) for r in page.rows] == list(range(len(plan["robots"])))
    for i, r in enumerate(plan["robots"]):
        bars = [a for row, a in page.rects if row == i]
        assert [b["data-mode"] for b in bars] == [s["mode"] for s in r["segments"]]
        t0 = [float(b["data-t0"] or "nan") for b in bars]
        t1 = [float(b["data-t1"] or "nan") for b in bars]
        assert t0[0] == 0.0 and np.allclose(t0[1:], t1[:-1])
        assert math.isclose(t1[-1], r["time_s"], rel_tol=1e-9)
    # Metrics: plan.json's facts and every scalar of metrics.json, with their values.
    rows = {k: json.loads(v) for k, v in page.metrics.items()}
    assert rows[("total_path_length_m", "plan.json")] == pytest.approx(
        sum(r["path_length_m"] for r in plan["robots"]), rel=1e-12)
    assert rows[("task_time_s", "plan.json")] == max(r["time_s"] for r in plan["robots"])
    assert rows[("planner", "plan.json")] == plan["planner"] == "hcmr"
    for key, value in metrics.items():
        if isinstance(value, dict):
            for k, v in value.items():
                assert rows[(f"{key}.{k}", "metrics.json")] == v
        elif not isinstance(value, list):
            assert rows[(key, "metrics.json")] == value
    # Links to the files beside the plan, relative to the report, and nothing off the page.
    assert sorted(page.links) == sorted(
        Path(os.path.relpath(planned.with_name(n), out.parent)).as_posix()
        for n in ("schedule.csv", "plan.geojson", "metrics.json", "plan.png"))
    assert all((out.parent / h).resolve().exists() for h in page.links)
    assert not [t for t, _ in page.tags if t in ("script", "link", "iframe", "object")]
    refs = [v for _, a in page.tags for k, v in a.items() if k in ("src", "href") and v]
    assert not [v for v in refs if v.startswith(("http:", "https:", "//"))]
    # The depots are in the scenario table.
    text = out.read_text()
    assert "(2.900, 0.100), heading 0.0 deg" in text and "return to depot" in text


def test_same_plan_same_report_and_no_overwrite_without_force(planned: Path, tmp_path: Path,
                                                               capsys) -> None:
    out = tmp_path / "r.html"
    assert main(["report", str(planned), "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main(["report", str(planned), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already exists; pass --force" in err
    assert out.read_bytes() == first
    assert main(["report", str(planned), "--out", str(out), "--force"]) == 0
    assert out.read_bytes() == first


def test_the_timeline_uses_t0_t1_and_shows_waits(planned: Path, tmp_path: Path) -> None:
    """The schedule's contract: segments may carry t0 / t1, waits are zero-length
    segments of mode ``wait``."""
    plan = json.loads(planned.read_text())
    segs = plan["robots"][0]["segments"]
    clock = 0.0
    timed = []
    for k, s in enumerate(segs):
        if k == 1:  # a 7.5 s wait before the second segment
            p = s["xy"][0]
            timed.append({"mode": "wait", "speed": 0.0, "edge": None, "crack": None,
                          "xy": [p, p], "t0": clock, "t1": clock + 7.5})
            clock += 7.5
        if s["mode"] == "wait":  # the plan's own deconfliction waits: kept as they last
            duration = s["t1"] - s["t0"]
        else:
            duration = float(np.linalg.norm(np.diff(np.array(s["xy"]), axis=0),
                                            axis=1).sum()) / s["speed"]
        timed.append({**s, "t0": clock, "t1": clock + duration})
        clock += duration
    plan["robots"][0]["segments"] = timed
    folder = tmp_path / "timed"
    folder.mkdir()
    (folder / "plan.json").write_text(json.dumps(plan))
    assert main(["report", str(folder / "plan.json")]) == 0
    page = parse(folder / "report.html")
    bars = [a for row, a in page.rects if row == 0]
    waits = [b for b in bars if b["data-mode"] == "wait"]
    own = sum(1 for s in segs if s["mode"] == "wait")
    assert len(waits) == 1 + own
    assert any(float(w["data-t1"] or 0) - float(w["data-t0"] or 0) == pytest.approx(7.5)
               for w in waits)
    assert float(bars[-1]["data-t1"] or 0) == pytest.approx(clock)
    assert len(page.rows) == 3
    # No metrics.json beside it: only plan.json's facts; no files to link.
    assert {src for _, src in page.metrics} == {"plan.json"}
    assert page.links == []


@pytest.mark.parametrize(("content", "words"), [
    (None, "no such file"),
    ("{not json", "is not valid JSON"),
    ("[1, 2]", "is not a doublecover plan"),
    ('{"format": "other"}', "not a doublecover plan"),
    ('{"format": "doublecover-plan/1", "scenario": {}}', "the scenario has no"),
])
def test_bad_plans_are_one_line_errors(tmp_path: Path, capsys, content: str | None,
                                       words: str) -> None:
    path = tmp_path / "plan.json"
    if content is not None:
        path.write_text(content)
    assert main(["report", str(path), "--out", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "r.html").exists()


BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def _browser() -> str | None:
    return next((b for b in map(shutil.which, BROWSERS) if b), None)


@pytest.mark.skipif(_browser() is None, reason="no headless Chromium installed")
def test_a_headless_browser_opens_the_report(planned: Path, tmp_path: Path) -> None:
    out = tmp_path / "report.html"
    assert main(["report", str(planned), "--out", str(out)]) == 0
    exe = _browser()
    assert exe is not None
    flags = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--user-data-dir=" + str(tmp_path / "profile")]
    dom = subprocess.run([*flags, "--dump-dom", out.as_uri()], capture_output=True, text=True,
                         timeout=180, check=True).stdout
    page = Page()
    page.feed(dom)
    # What the browser built from the file: the same rows, bars and picture.
    assert len(page.rows) == 3
    assert len(page.rects) == len(parse(out).rects) > 0
    assert any(t == "img" and (a.get("src") or "").startswith("data:image/png") for t, a in
               page.tags)
    shot = tmp_path / "shot.png"
    subprocess.run([*flags, f"--screenshot={shot}", "--window-size=1000,1600", out.as_uri()],
                   capture_output=True, timeout=180, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
