"""A report people look at: one self-contained HTML file per plan.

``doublecover report PLAN.json --out report.html`` writes a page that opens
offline (no scripts, no fonts, no links off the page except to the plan's
own files): the plan picture (a PNG embedded as base64), a metrics table
(plan.json's own facts, and metrics.json beside it when present), a
per-robot table, a timeline of each robot's modes (an inline SVG), the
scenario's parameters and depots, and links to ``schedule.csv`` and
``plan.geojson`` beside the plan when they exist.

Timeline: a segment of plan.json may carry ``t0`` and ``t1`` (nominal
seconds; waits are segments of mode ``wait`` and zero length); where they
are absent, each segment starts when the previous one ends and lasts its
nominal duration (length over its speed: v_s in service, v_e otherwise).

The page is built with the standard library only (:mod:`html` for
escaping, :class:`string.Template`, :mod:`base64`); matplotlib draws the
picture.  The same plan gives the same bytes.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any

from doublecover.trajectory import Mode, Plan, read_plan_json

#: Colours of the timeline's modes; any other mode is drawn in :data:`OTHER_COLOR`.
MODE_COLORS = {"explore": "#4c72b0", "service": "#d62728", "transit": "#9e9e9e",
               "connection": "#ff9f1c", "wait": "#f2d44e"}
OTHER_COLOR = "#cccccc"
#: Files beside plan.json that the report links to when they exist.
LINKED_FILES = ("schedule.csv", "plan.geojson", "metrics.json", "plan.png")

#: Geometry of the timeline SVG [px].
ROW_HEIGHT = 22
ROW_GAP = 6
LABEL_WIDTH = 80
PLOT_WIDTH = 820


@dataclass(frozen=True)
class Span:
    """One piece of a robot's timeline.

    Attributes
    ----------
    mode : str
        ``explore``, ``service``, ``transit``, ``connection``, ``wait``, ...
    t0, t1 : float
        Start and end [s], nominal time.
    length : float
        Path length of the segment [m].
    """

    mode: str
    t0: float
    t1: float
    length: float


# ---------------------------------------------------------------- reading

def _known_modes_only(data: Mapping[str, Any]) -> dict[str, Any]:
    """The plan with segments of modes :class:`Mode` does not know (and zero-length
    ones, such as waits) left out: what the picture is drawn from."""
    known = {m.value for m in Mode}
    robots = []
    for r in data.get("robots") or []:
        if not isinstance(r, dict):
            robots.append(r)
            continue
        segs = [s for s in r.get("segments") or []
                if not isinstance(s, dict) or (s.get("mode") in known and not _is_point(s))]
        robots.append({**r, "segments": segs})
    return {**data, "robots": robots}


def _is_point(seg: Mapping[str, Any]) -> bool:
    xy = seg.get("xy")
    return isinstance(xy, list) and len(xy) >= 1 and all(p == xy[0] for p in xy)


def load_report_inputs(plan_path: str | Path) -> tuple[dict[str, Any], Plan,
                                                       dict[str, Any] | None, str | None]:
    """(raw plan.json, the Plan, metrics.json beside it or None, a note on a bad one)."""
    raw = read_plan_json(plan_path)
    plan = Plan.from_dict(_known_modes_only(raw))
    metrics_path = Path(plan_path).with_name("metrics.json")
    if not metrics_path.exists():
        return raw, plan, None, None
    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return raw, plan, None, f"metrics.json beside the plan is unreadable ({type(exc).__name__})"
    if not isinstance(metrics, dict):
        return raw, plan, None, "metrics.json beside the plan is not a mapping"
    return raw, plan, metrics, None


# ---------------------------------------------------------------- timeline

def timeline(raw: Mapping[str, Any], plan: Plan) -> list[list[Span]]:
    """Each robot's spans in nominal time, from ``t0`` / ``t1`` where the segments
    carry them, otherwise from their durations laid end to end.

    Examples
    --------
    >>> import doublecover as dc
    >>> p = dc.plan(dc.demo_scenario(n_robots=2), planner="g-mscc")
    >>> rows = timeline(p.to_dict(), p)
    >>> len(rows), [round(r[-1].t1, 6) == round(x.duration(p.scenario.robot), 6)
    ...             for r, x in zip(rows, p.robots)]
    (2, [True, True])
    """
    robot = plan.scenario.robot
    rows: list[list[Span]] = []
    for r in raw.get("robots") or []:
        spans: list[Span] = []
        clock = 0.0
        for s in r.get("segments") or []:
            mode = str(s.get("mode", "?"))
            length = _polyline_length(s.get("xy") or [])
            if _finite(s.get("t0")) and _finite(s.get("t1")):
                t0, t1 = float(s["t0"]), float(s["t1"])
            else:
                speed = s.get("speed")
                if not _finite(speed) or float(speed) <= 0:
                    speed = robot.v_s if mode == Mode.SERVICE.value else robot.v_e
                t0, t1 = clock, clock + length / float(speed)
            spans.append(Span(mode, t0, t1, length))
            clock = t1
        rows.append(spans)
    return rows


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _polyline_length(xy: Sequence[Sequence[float]]) -> float:
    return float(sum(math.dist(a, b) for a, b in zip(xy, xy[1:], strict=False)))


def timeline_svg(rows: Sequence[Sequence[Span]]) -> str:
    """The timeline as an inline SVG: one ``<g class="timeline-row">`` per robot,
    one ``<rect>`` per span (``data-mode``, ``data-t0``, ``data-t1``, a tooltip)."""
    from doublecover.plotting.palette import robot_color

    end = max((s.t1 for row in rows for s in row), default=0.0)
    scale = PLOT_WIDTH / end if end > 0 else 0.0
    height = len(rows) * (ROW_HEIGHT + ROW_GAP) + 34
    width = LABEL_WIDTH + PLOT_WIDTH + 10
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="timeline" width="{width}" '
           f'height="{height}" viewBox="0 0 {width} {height}" role="img" '
           f'aria-label="per-robot timeline of modes">']
    for i, row in enumerate(rows):
        y = i * (ROW_HEIGHT + ROW_GAP) + 4
        out.append(f'<g class="timeline-row" data-robot="{i}">')
        out.append(f'<rect x="0" y="{y + 5}" width="12" height="12" '
                   f'fill="{_css_color(robot_color(i))}"/>')
        out.append(f'<text x="18" y="{y + 15}" font-size="12">robot {i + 1}</text>')
        for s in row:
            x0 = LABEL_WIDTH + s.t0 * scale
            w = max((s.t1 - s.t0) * scale, 0.0)
            tip = html.escape(f"robot {i + 1}: {s.mode} {s.t0:.1f}-{s.t1:.1f} s, "
                              f"{s.length:.2f} m")
            if s.mode == "wait" and w < 1.0:
                w = 1.0  # a wait of no width still shows
            out.append(f'<rect x="{x0:.2f}" y="{y}" width="{w:.2f}" height="{ROW_HEIGHT}" '
                       f'fill="{MODE_COLORS.get(s.mode, OTHER_COLOR)}" '
                       f'data-mode="{html.escape(s.mode)}" data-t0="{s.t0!r}" '
                       f'data-t1="{s.t1!r}"><title>{tip}</title></rect>')
        out.append("</g>")
    out.append(_time_axis(end, scale, len(rows) * (ROW_HEIGHT + ROW_GAP) + 4))
    out.append("</svg>")
    return "\n".join(out)


def _time_axis(end: float, scale: float, y: float) -> str:
    """Ticks every 1, 2 or 5 x 10^k seconds, about eight of them."""
    parts = [f'<g class="axis"><line x1="{LABEL_WIDTH}" y1="{y}" '
             f'x2="{LABEL_WIDTH + PLOT_WIDTH}" y2="{y}" stroke="#444"/>']
    if end > 0:
        raw = end / 8
        mag = 10 ** math.floor(math.log10(raw))
        step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
        k = 0
        while k * step <= end * (1 + 1e-9):
            x = LABEL_WIDTH + k * step * scale
            parts.append(f'<line x1="{x:.2f}" y1="{y}" x2="{x:.2f}" y2="{y + 4}" stroke="#444"/>'
                         f'<text x="{x:.2f}" y="{y + 16}" font-size="10" '
                         f'text-anchor="middle">{k * step:g}</text>')
            k += 1
    parts.append(f'<text x="{LABEL_WIDTH + PLOT_WIDTH}" y="{y + 28}" font-size="10" '
                 'text-anchor="end">time [s]</text></g>')
    return "".join(parts)


def _css_color(name: str) -> str:
    """A matplotlib colour name as ``#rrggbb``."""
    from matplotlib.colors import to_hex

    return to_hex(name)


# ---------------------------------------------------------------- tables

def plan_facts(raw: Mapping[str, Any]) -> dict[str, Any]:
    """What plan.json itself says: planner, seed, team size, total path length,
    task time and connection length (sums and maxima of its robots)."""
    robots = [r for r in raw.get("robots") or [] if isinstance(r, dict)]
    lengths = [float(r.get("path_length_m", 0.0)) for r in robots]
    times = [float(r.get("time_s", 0.0)) for r in robots]
    return {"planner": raw.get("planner"), "seed": raw.get("seed"), "n_robots": len(robots),
            "total_path_length_m": float(sum(lengths)),
            "task_time_s": float(max(times, default=0.0)),
            "connection_length_m": float(raw.get("connection_length_m", 0.0))}


def _fmt(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return html.escape(str(value).lower() if isinstance(value, bool) else "-")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return html.escape(str(value))
        return f"{value:.4f}" if abs(value) < 10 else f"{value:.2f}"
    return html.escape(str(value))


def _value_attr(value: Any) -> str:
    return html.escape(json.dumps(value, sort_keys=True), quote=True)


def metrics_table(facts: Mapping[str, Any], metrics: Mapping[str, Any] | None) -> str:
    """Rows ``<tr data-key=... data-source=plan|metrics data-value=JSON>``: plan.json's
    facts first, then every scalar of metrics.json (nested mappings one row per key)."""
    rows = []
    for k, v in facts.items():
        rows.append(_row(k, v, "plan.json"))
    for k, v in sorted((metrics or {}).items()):
        if k == "robots":
            continue
        if isinstance(v, Mapping):
            for kk, vv in sorted(v.items()):
                rows.append(_row(f"{k}.{kk}", vv, "metrics.json"))
        elif not isinstance(v, list):
            rows.append(_row(k, v, "metrics.json"))
    return ('<table class="metrics"><thead><tr><th>metric</th><th>value</th><th>from</th>'
            "</tr></thead><tbody>\n" + "\n".join(rows) + "\n</tbody></table>")


def _row(key: str, value: Any, source: str) -> str:
    return (f'<tr data-key="{html.escape(key)}" data-source="{source}" '
            f'data-value="{_value_attr(value)}"><th>{html.escape(key)}</th>'
            f"<td>{_fmt(value)}</td><td>{source}</td></tr>")


def robots_table(raw: Mapping[str, Any], rows: Sequence[Sequence[Span]]) -> str:
    """One row per robot: path length and time (plan.json), length and time per mode."""
    from doublecover.plotting.palette import robot_color

    modes = sorted({s.mode for row in rows for s in row},
                   key=lambda m: (list(MODE_COLORS).index(m) if m in MODE_COLORS else 99, m))
    head = "".join(f"<th>{html.escape(m)} [m / s]</th>" for m in modes)
    body = []
    for i, (r, row) in enumerate(zip(raw.get("robots") or [], rows, strict=False)):
        cells = []
        for m in modes:
            length = sum(s.length for s in row if s.mode == m)
            dur = sum(s.t1 - s.t0 for s in row if s.mode == m)
            cells.append(f"<td>{length:.2f} / {dur:.1f}</td>")
        swatch = f'<span class="swatch" style="background:{_css_color(robot_color(i))}"></span>'
        body.append(f'<tr data-robot="{i}"><th>{swatch}robot {i + 1}</th>'
                    f'<td data-value="{_value_attr(r.get("path_length_m"))}">'
                    f'{_fmt(r.get("path_length_m"))}</td>'
                    f'<td data-value="{_value_attr(r.get("time_s"))}">{_fmt(r.get("time_s"))}'
                    f"</td><td>{len(r.get('segments') or [])}</td>{''.join(cells)}</tr>")
    return ('<table class="robots"><thead><tr><th>robot</th><th>path [m]</th><th>time [s]</th>'
            f"<th>segments</th>{head}</tr></thead><tbody>\n" + "\n".join(body)
            + "\n</tbody></table>")


def scenario_table(plan: Plan) -> str:
    """The site, the cracks, the robot's parameters and the team (depots included)."""
    sc = plan.scenario
    minx, miny, maxx, maxy = sc.workspace.bounds
    items: list[tuple[str, Any]] = [
        ("name", sc.name), ("site", f"{maxx - minx:.3g} m x {maxy - miny:.3g} m, "
                                    f"{sc.workspace.area:.4g} m^2"),
        ("cracks", f"{len(sc.cracks.polylines)} polylines, {sc.cracks.length:.3f} m"),
        ("sweep angle [deg]", math.degrees(sc.sweep_angle)),
        *((f"robot.{k}", v) for k, v in vars(sc.robot).items()),
        ("team.n_robots", sc.team.n_robots), ("team.alpha", sc.team.alpha),
    ]
    depots = sc.depot_poses()
    if depots is not None:
        shared = sc.team.depots is not None and len(sc.team.depots) == 1
        items.append(("depots", "one shared" if shared else "one per robot"))
        for i, (x, y, h) in enumerate(depots[:1] if shared else depots):
            items.append((f"depot {i}" if not shared else "depot",
                          f"({x:.3f}, {y:.3f}), heading {math.degrees(h):.1f} deg"))
        items.append(("return to depot", sc.returns))
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in items)
    return f'<table class="scenario"><tbody>\n{rows}\n</tbody></table>'


# ---------------------------------------------------------------- picture, links, page

def plan_png(plan: Plan, *, dpi: int = 110) -> bytes:
    """The plan picture (:func:`doublecover.plotting.plan.plot_plan`) as PNG bytes."""
    from matplotlib.figure import Figure

    from doublecover.plotting.plan import plot_plan

    fig = Figure(figsize=(7, 6.7))
    plot_plan(plan, fig.subplots())
    fig.tight_layout()
    buf = io.BytesIO()
    # No timestamp in the metadata: the same plan gives the same bytes.
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def file_links(plan_path: Path, report_path: Path) -> str:
    """Links, relative to the report, to the files of :data:`LINKED_FILES` beside the plan."""
    items = []
    for name in LINKED_FILES:
        f = plan_path.with_name(name)
        if f.exists():
            rel = Path(os.path.relpath(f.resolve(), report_path.resolve().parent)).as_posix()
            items.append(f'<li><a class="file" href="{html.escape(rel, quote=True)}">'
                         f"{html.escape(name)}</a></li>")
    if not items:
        return '<p class="nofiles">No schedule.csv or plan.geojson beside the plan.</p>'
    return '<ul class="files">' + "".join(items) + "</ul>"


def _legend() -> str:
    return "".join(f'<span class="key"><span class="swatch" style="background:{c}"></span>'
                   f"{m}</span>" for m, c in MODE_COLORS.items())


PAGE = Template("""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="doublecover report">
<title>$title</title>
<style>
body { font-family: sans-serif; margin: 1.5em auto; max-width: 960px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.1em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 8px; text-align: left; }
td { font-variant-numeric: tabular-nums; }
.swatch { display: inline-block; width: 10px; height: 10px; margin-right: 4px; }
.key { margin-right: 1em; font-size: 0.85em; }
.note { color: #a33; }
img.plan { max-width: 100%; border: 1px solid #ddd; }
</style>
</head>
<body>
<h1>$title</h1>
<p class="summary">$summary</p>
$note
<h2>Plan</h2>
<img class="plan" alt="plan picture" src="data:image/png;base64,$png">
<h2>Timeline</h2>
<p class="legend">$legend</p>
$timeline
<h2>Metrics</h2>
$metrics
<h2>Robots</h2>
$robots
<h2>Scenario</h2>
$scenario
<h2>Files</h2>
$files
</body>
</html>
""")


def render_report(plan_path: str | Path, report_path: str | Path) -> str:
    """The HTML text of the report on ``plan_path``, links relative to ``report_path``.

    Raises
    ------
    InvalidScenarioError
        When plan.json is missing, unreadable or not a doublecover plan.
    """
    plan_path = Path(plan_path)
    raw, plan, metrics, note = load_report_inputs(plan_path)
    facts = plan_facts(raw)
    rows = timeline(raw, plan)
    makespan = max((s.t1 for row in rows for s in row), default=0.0)
    title = f"doublecover plan: {plan.scenario.name}"
    summary = (f"{facts['planner']}, N = {facts['n_robots']}, seed {facts['seed']}: path "
               f"{facts['total_path_length_m']:.2f} m, task time {facts['task_time_s']:.1f} s "
               f"(timeline ends at {makespan:.1f} s)")
    # The picture's title quotes the metrics when metrics.json has them.
    picture = (plan.with_metrics(metrics) if metrics and {"total_path_length_m", "task_time_s"}
               <= set(metrics) else plan)
    return PAGE.substitute(
        title=html.escape(title), summary=html.escape(summary),
        note=f'<p class="note">{html.escape(note)}</p>' if note else "",
        png=base64.b64encode(plan_png(picture)).decode("ascii"), legend=_legend(),
        timeline=timeline_svg(rows), metrics=metrics_table(facts, metrics),
        robots=robots_table(raw, rows), scenario=scenario_table(plan),
        files=file_links(plan_path, Path(report_path)))


__all__ = ["MODE_COLORS", "Span", "file_links", "load_report_inputs", "metrics_table",
           "plan_facts", "plan_png", "read_plan_json", "render_report", "robots_table",
           "scenario_table", "timeline", "timeline_svg"]
