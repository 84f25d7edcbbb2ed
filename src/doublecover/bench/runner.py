"""The sweep runner behind every ``doublecover bench`` suite.

A sweep is a list of :class:`RunSpec` (map x planner x team size x seed).
:func:`run_sweep` executes the runs that are not finished yet, on local
processes (``jobs`` workers, ``ProcessPoolExecutor``), in this process
(``jobs == 1``) or on a Dask distributed cluster (``scheduler`` address),
with a tqdm progress bar.  Each finished run is appended to the CSV at once
and flushed, so an interrupted sweep keeps every finished row; with
``resume=True`` the runs already in the CSV (status ``ok``) are skipped.  At
the end the CSV is rewritten sorted by run key, so the same sweep gives the
same file whatever the execution order; timing and memory columns
(:data:`TIMING_COLUMNS`) are the only ones that differ between executions.

Map references
--------------
``shared:<path>``
    A shared real map, ``<path>`` relative to ``shared/data/crackmaps``,
    loaded with :func:`doublecover.cracks.io.load_crack_map` into the paper's
    4.7 m x 4.5 m site (the 6.10 m x 5.79 m canvas scaled uniformly to fit,
    about 1.54 mm per pixel).  Planning time includes the crack extraction.
``gen:<distribution>:<density>:<seed>:<k>``
    A k x k mosaic of generated paper-sized tiles
    (:func:`doublecover.cracks.generator.generate_crack_network`, tile (i, j)
    seeded with ``[seed, i, j]``), area k^2 times the paper's at constant
    crack density.  Planning time starts from the polylines in memory.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import threading
import time
import tracemalloc
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from doublecover.scenario import PAPER_WORKSPACE, Scenario

#: Stages whose times get their own column; anything else goes to ``time_other_s``.
STAGES = ("extract", "crack_graph", "decomposition", "graphs", "routing")

KEY_COLUMNS = ["key", "map", "label", "distribution", "density", "area_factor", "planner",
               "n_robots", "seed"]
METRIC_COLUMNS = [
    "status", "error", "total_path_length_m", "task_time_s", "sensor_coverage",
    "filling_coverage", "conflicts", "conflicts_exploration", "connection_length_m",
    "exploration_length_m", "exploration_to_ideal",
    "lower_bound_path_m", "lower_bound_time_s", "path_to_lower_bound", "time_to_lower_bound",
    "service_length_m", "crack_length_m", "free_area_m2", "workspace_area_m2",
    "n_crack_edges", "n_cells", "min_robot_time_s", "max_robot_path_m",
]
#: Columns that depend on the machine and the moment, not on the inputs.
TIMING_COLUMNS = (["planning_time_s"] + [f"time_{s}_s" for s in STAGES]
                  + ["time_other_s", "peak_mem_mb", "wall_s"])
COLUMNS = KEY_COLUMNS + METRIC_COLUMNS + TIMING_COLUMNS

#: The default planner set: the paper's four and the practitioner's lawnmower,
#: the baseline every planner must beat (DESIGN stage 10).
PAPER_PLANNERS = ("hcmr", "g-mscc", "s-mscc", "mgreedy", "lawnmower")


# ----------------------------------------------------------------- planners

def bench_planners() -> dict[str, Any]:
    """Every planner the bench can run: the registry plus the two baselines.

    The baselines live in :mod:`doublecover.routing.baselines`; until they
    are registered under ``s-mscc`` and ``mgreedy`` the bench adds them here.
    An unregistered ``doublecover.routing.hcmr.plan_hcmr`` can be asked for
    by name (``--planners hcmr``) but is not in the default set
    (:func:`paper_planners`) until it is registered.
    """
    from doublecover.routing import get_planner, planner_names
    from doublecover.routing.baselines import plan_mgreedy, plan_smscc

    out: dict[str, Any] = {n: get_planner(n) for n in planner_names()}
    out.setdefault("s-mscc", plan_smscc)
    out.setdefault("mgreedy", plan_mgreedy)
    if "hcmr" not in out:
        try:
            from doublecover.routing.hcmr import plan_hcmr
        except ImportError:
            pass
        else:
            out["hcmr"] = plan_hcmr
    return out


def _registered(name: str) -> bool:
    from doublecover.routing import planner_names

    return name in planner_names()


def paper_planners() -> list[str]:
    """The default planners that are available: the paper's four and the lawnmower.

    HCMR only once it is registered.
    """
    avail = bench_planners()
    return [p for p in PAPER_PLANNERS if p in avail and (p != "hcmr" or _registered(p))]


# ----------------------------------------------------------------- specs

@dataclass(frozen=True)
class RunSpec:
    """One benchmark run.

    Attributes
    ----------
    map_ref : str
        ``shared:...`` or ``gen:...`` (module docstring).
    label : str
        Short map name for reports (``U80``, ``myCrack5_80_1``, ``gen-u100-x25``).
    planner : str
    n_robots : int
    seed : int
        Seed of the planner's generator.
    measure_memory : bool
        Also plan a second time under tracemalloc and report the peak.
    plan_dir : str or None
        Write the plan's JSON there (for figures).
    paper_conditions : bool
        Prepare and realise in the paper's published setting
        (:func:`doublecover.pipeline.prepare`).
    """

    map_ref: str
    label: str
    planner: str
    n_robots: int
    seed: int = 0
    measure_memory: bool = False
    plan_dir: str | None = None
    paper_conditions: bool = False

    @property
    def key(self) -> str:
        """Unique, sortable identity of the run."""
        paper = "|paper" if self.paper_conditions else ""
        return f"{self.map_ref}|{self.planner}|N{self.n_robots}|s{self.seed}{paper}"

    def plan_path(self) -> Path | None:
        if self.plan_dir is None:
            return None
        return Path(self.plan_dir) / f"{self.label}-{self.planner}-N{self.n_robots}.json"


def map_facts(map_ref: str) -> dict[str, Any]:
    """Distribution, density label and area factor of a map reference."""
    kind, _, rest = map_ref.partition(":")
    if kind == "shared":
        from doublecover.bench.data import map_label

        dist, dens = map_label(Path(rest))
        return {"distribution": dist, "density": dens, "area_factor": 1}
    if kind == "gen":
        g_dist, g_dens, _seed, k = rest.split(":")
        return {"distribution": g_dist, "density": int(float(g_dens)),
                "area_factor": int(k) ** 2}
    raise ValueError(f"unknown map reference {map_ref!r}")


# ----------------------------------------------------------------- loading

_CACHE: dict[str, tuple[Any, Any, dict[str, float]]] = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 3


def load_map(map_ref: str) -> tuple[Scenario, dict[str, float]]:
    """The scenario (N = 3) of a map reference and the extraction time [s]."""
    kind, _, rest = map_ref.partition(":")
    if kind == "shared":
        from doublecover.bench.data import crackmaps_dir

        return load_map_file(crackmaps_dir() / rest, workspace=PAPER_WORKSPACE)
    if kind == "gen":
        return _mosaic(*rest.split(":")), {}
    raise ValueError(f"unknown map reference {map_ref!r}")


def load_map_file(path: str | Path, *, workspace: tuple[float, float] | None = None
                  ) -> tuple[Scenario, dict[str, float]]:
    """The scenario (N = 3) of a crack map file and the extraction time [s].

    ``workspace`` is a rectangle ``(l, w)`` [m]; None keeps
    :func:`~doublecover.cracks.io.load_crack_map`'s default.
    """
    from doublecover.cracks.io import load_crack_map

    p = Path(path)
    ws = None if workspace is None else Scenario.rectangle(*workspace)
    t0 = time.perf_counter()
    cracks, ws = load_crack_map(p, workspace=ws)
    extract = time.perf_counter() - t0
    return Scenario(workspace=ws, cracks=cracks, name=p.stem), {"extract": extract}


def _mosaic(dist: str, dens: str, seed: str, k_text: str) -> Scenario:
    from doublecover.cracks.generator import generate_crack_network
    from doublecover.scenario import CrackNetwork

    k = int(k_text)
    lx, ly = PAPER_WORKSPACE
    tile = Scenario.rectangle(lx, ly)
    polylines: list[np.ndarray] = []
    for i in range(k):
        for j in range(k):
            net = generate_crack_network(tile, density=float(dens), distribution=dist,  # type: ignore[arg-type]
                                         rng=np.random.default_rng([int(seed), i, j]))
            # The generator keeps a margin inside its tile, so tiles never touch.
            polylines += [p + np.array([i * lx, j * ly]) for p in net.polylines]
    return Scenario(workspace=Scenario.rectangle(k * lx, k * ly),
                    cracks=CrackNetwork(tuple(polylines)), name=f"gen-{dist}-{dens}-x{k * k}")


def _prepared(map_ref: str, paper_conditions: bool = False
              ) -> tuple[Any, Any, dict[str, float]]:
    """(scenario, Prepared, extract timings), cached per process for the last few maps."""
    from doublecover.pipeline import prepare

    key = f"{map_ref}|paper" if paper_conditions else map_ref
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
    if hit is not None:
        return hit
    sc, extra = load_map(map_ref)
    value = (sc, prepare(sc, paper_conditions=paper_conditions), extra)
    with _CACHE_LOCK:
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
    return value


def _plan(scenario: Scenario, prepared: Any, planner: str, seed: int,
          extra: dict[str, float]) -> Any:
    """:func:`doublecover.pipeline.plan` for any bench planner (registered or not)."""
    from doublecover.metrics import evaluate
    from doublecover.pipeline import plan
    from doublecover.routing import planner_names
    from doublecover.trajectory import Plan

    if planner in planner_names():
        return plan(scenario, planner=planner, seed=seed, extra_timings=extra, prepared=prepared)
    if scenario.sweep_angle != 0.0:  # pragma: no cover - bench scenarios sweep along x
        raise ValueError("unregistered planners are benchmarked with sweep_angle = 0 only")
    run = bench_planners()[planner]
    problem = prepared.problem
    t0 = time.perf_counter()
    result = run(problem, np.random.default_rng(seed))
    timings = {**extra, **prepared.timings, "routing": time.perf_counter() - t0}
    out = Plan(planner=planner, scenario=scenario, robots=result.robots,
               connection_length=result.connection_length, timings=timings,
               info=result.info, seed=seed)
    return out.with_metrics(evaluate(out, service_length=problem.crack_graph.service_length,
                                     free_area=float(problem.decomposition.to_sense.area),
                                     timings=timings))


def execute_run(spec: RunSpec) -> dict[str, Any]:
    """Run one benchmark and return its CSV row (never raises for a planner failure)."""
    from doublecover.pipeline import Prepared, prepare

    row: dict[str, Any] = {c: "" for c in COLUMNS}
    row.update(key=spec.key, map=spec.map_ref, label=spec.label, planner=spec.planner,
               n_robots=spec.n_robots, seed=spec.seed, **map_facts(spec.map_ref))
    t_start = time.perf_counter()
    try:
        if spec.measure_memory:
            # Scaling runs time the whole pipeline from the polylines, uncached.
            sc, extra = load_map(spec.map_ref)
            sc = sc.replace(team=dataclasses.replace(sc.team, n_robots=spec.n_robots))
            paper = spec.paper_conditions
            prep = prepare(sc, paper_conditions=paper)
            result = _plan(sc, prep, spec.planner, spec.seed, extra)
            tracemalloc.start()
            try:
                _plan(sc, prepare(sc, paper_conditions=paper), spec.planner, spec.seed, extra)
                row["peak_mem_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
            finally:
                tracemalloc.stop()
        else:
            sc, prep, extra = _prepared(spec.map_ref, spec.paper_conditions)
            team = dataclasses.replace(sc.team, n_robots=spec.n_robots)
            sc = sc.replace(team=team)
            prep = Prepared(dataclasses.replace(
                prep.problem, scenario=prep.problem.scenario.replace(team=team)), prep.timings)
            result = _plan(sc, prep, spec.planner, spec.seed, extra)
        m = result.metrics
        row.update({k: m[k] for k in METRIC_COLUMNS if k in m})
        row["status"] = "ok"
        row["workspace_area_m2"] = float(sc.workspace.area)
        row["n_cells"] = len(prep.problem.decomposition.cells)
        row["n_crack_edges"] = len(prep.problem.crack_graph.edges)
        row["min_robot_time_s"] = min(r["time_s"] for r in m["robots"])
        row["max_robot_path_m"] = max(r["path_length_m"] for r in m["robots"])
        stages = m["planning_time_by_stage"]
        row["planning_time_s"] = m["planning_time_s"]
        for s in STAGES:
            row[f"time_{s}_s"] = stages.get(s, 0.0)
        row["time_other_s"] = sum(v for k, v in stages.items() if k not in STAGES)
        path = spec.plan_path()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            result.write_json(path)
    except Exception as exc:  # noqa: BLE001 - one failed run must not end a sweep
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    row["wall_s"] = time.perf_counter() - t_start
    return row


# ----------------------------------------------------------------- CSV

def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, (np.floating, np.integer)):
        return _cell(v.item())
    return str(v)


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a results CSV (empty when the file does not exist)."""
    p = Path(path)
    if not p.exists() or p.stat().st_size == 0:
        return []
    with p.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def failure_summary(rows: Sequence[dict[str, str]]) -> str | None:
    """One line on the rows whose status is not ``ok``; None when every run succeeded.

    >>> failure_summary([{"key": "a", "status": "ok", "error": ""}]) is None
    True
    >>> failure_summary([{"key": "a", "status": "ok", "error": ""},
    ...                  {"key": "b", "status": "error", "error": "ValueError: no map"}])
    '1 of 2 runs failed (first: b: ValueError: no map)'
    """
    failed = [r for r in rows if r.get("status") != "ok"]
    if not failed:
        return None
    first = failed[0]
    return (f"{len(failed)} of {len(rows)} runs failed "
            f"(first: {first.get('key', '?')}: {first.get('error') or 'no error message'})")


def comparable(rows: Iterable[dict[str, str]]) -> list[dict[str, str]]:
    """Rows without the timing columns: what must agree between executions."""
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def _finalise(path: Path) -> list[dict[str, str]]:
    """Rewrite the CSV sorted by key, one row per key (the last ``ok`` one wins)."""
    rows = read_rows(path)
    best: dict[str, dict[str, str]] = {}
    for r in rows:
        if r["key"] not in best or r["status"] == "ok" or best[r["key"]]["status"] != "ok":
            best[r["key"]] = r
    out = [best[k] for k in sorted(best)]
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in out:
            w.writerow({c: r.get(c, "") for c in COLUMNS})
    os.replace(tmp, path)
    return out


# ----------------------------------------------------------------- sweep

@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    rows : list of dict
        Every row of the final CSV, sorted by key.
    executed : int
        Runs executed by this call.
    skipped : int
        Runs skipped because the CSV already held them (``resume``).
    failed : int
        Executed runs whose status is ``error``.
    """

    rows: list[dict[str, str]]
    executed: int
    skipped: int
    failed: int


def run_sweep(specs: Sequence[RunSpec], csv_path: str | Path, *, jobs: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = True,
              desc: str = "runs", on_row: Callable[[dict[str, Any]], None] | None = None
              ) -> SweepReport:
    """Execute ``specs``, appending one CSV row per finished run.

    Parameters
    ----------
    specs : sequence of RunSpec
    csv_path : str or Path
        Results file; created with a header when missing.
    jobs : int, optional
        Local worker processes (default ``os.cpu_count()``); 1 runs in this
        process.  Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``).
    resume : bool
        Skip runs whose key already has an ``ok`` row; otherwise an existing
        non-empty CSV is an error.
    progress : bool
        Show a tqdm progress bar (on stderr).
    desc : str
        Progress-bar label.
    on_row : callable, optional
        Called with each new row after it is written.

    Returns
    -------
    SweepReport
    """
    from tqdm import tqdm

    from doublecover.errors import InvalidScenarioError

    path = Path(csv_path)
    existing = read_rows(path)
    if existing and not resume:
        raise InvalidScenarioError(
            f"{path} already holds {len(existing)} results; pass --resume to continue that "
            "sweep or --force to start again")
    done = {r["key"] for r in existing if r.get("status") == "ok"}
    seen: set[str] = set()
    todo = []
    for s in specs:
        if s.key not in done and s.key not in seen:
            todo.append(s)
            seen.add(s.key)
    skipped = len({s.key for s in specs} & done)
    path.parent.mkdir(parents=True, exist_ok=True)
    new_file = not path.exists() or path.stat().st_size == 0
    executed = failed = 0
    with path.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
            fh.flush()
        bar = tqdm(total=len(todo), desc=desc, unit="run", disable=not progress, leave=True)
        try:
            for row in _execute(todo, jobs=jobs, scheduler=scheduler):
                writer.writerow({c: _cell(row.get(c, "")) for c in COLUMNS})
                fh.flush()
                executed += 1
                failed += row["status"] != "ok"
                bar.update(1)
                if row["status"] != "ok":
                    bar.write(f"run {row['key']} failed: {row['error']}")
                if on_row is not None:
                    on_row(row)
        finally:
            bar.close()
    rows = _finalise(path)
    return SweepReport(rows, executed, skipped, failed)


def _execute(todo: Sequence[RunSpec], *, jobs: int | None, scheduler: str | None
             ) -> Iterable[dict[str, Any]]:
    """Rows as runs finish, from this process, a process pool or a Dask cluster."""
    if not todo:
        return
    if scheduler is not None:
        from distributed import Client, as_completed

        client = Client(scheduler)
        try:
            futures = [client.submit(execute_run, s, pure=False) for s in todo]
            try:
                for fut in as_completed(futures):
                    yield fut.result()
            finally:
                client.cancel(futures)
        finally:
            client.close()
        return
    n = jobs if jobs is not None else (os.cpu_count() or 1)
    if n <= 1:
        for s in todo:
            yield execute_run(s)
        return
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import as_completed as cf_completed

    pool = ProcessPoolExecutor(max_workers=min(n, len(todo)))
    try:
        futs = [pool.submit(execute_run, s) for s in todo]
        for f in cf_completed(futs):
            yield f.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
