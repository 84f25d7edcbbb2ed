"""Fuzz benchmark: every planner on generated maps, every plan through the invariant checker.

Usage::

    python benchmarks/bench_fuzz.py --maps 2000 --jobs 2 --out benchmarks/results/fuzz-DATE.md
    python benchmarks/bench_fuzz.py --maps 150 --jobs 2        # the reduced sweep
    python benchmarks/bench_fuzz.py --repro wavy 7 hcmr        # one run, in process, traceback

Maps.  Map ``i`` of a sweep is, for ``i % 100 == 99``, the ``large`` family
(seed ``i // 100``), and otherwise the regular family ``REGULAR[j % 10]`` with
seed ``j // 10`` (``j`` counting the regular maps).  A map is a pure function
of its family and seed (:func:`make_map`): a numpy Generator seeded with
``(family id, seed)`` draws the site (a rectangle with sides 1-10 m, or one
time in five an L-shaped polygon), the team size N = 1-6, and the cracks:

- ``straight``: 1-25 straight segments (2 points, sometimes 3-6 collinear-ish points);
- ``wavy``: random walks with bounded (sometimes twice the robot's kappa_max)
  turning, and sine polylines;
- ``branching``: Y junctions (three arms from a point, or two of them as one
  polyline), T junctions (a branch starting inside a trunk segment or on a
  trunk vertex);
- ``crossing``: chords across the site, bundles through one common point,
  and crossings at a shared vertex;
- ``boundary``: pieces of the site's edge offset inwards by 1-3 cm (round
  corners, whole rings, a wobbling offset) and stubs ending 1-3 cm from it;
- ``pieces``: 1-300 cracks 1 cm long, scattered or end to end in chains;
- ``clusters``: random segments in small disks, stars, small hash grids;
- ``parallel``: pairs of straight, tilted or curved cracks 1-5 cm apart;
- ``gen-uniform`` / ``gen-gaussian``: :func:`doublecover.cracks.generator.generate_crack_network`;
- ``large``: 500-3,000 short cracks (5 % of them 1 cm) on a 4-10 m site.

Runs.  Every map is planned by every registered planner
(:func:`doublecover.routing.planner_names`; ``scc`` only on maps with N = 1)
with ``doublecover.pipeline.plan(scenario, planner=name, seed=0)``, and each
plan is checked with ``tests/checkers.py``'s :func:`check_plan` (reasons 1-8;
``--determinism`` adds reason 9, planning twice).  Outcomes: ``ok``;
``rejected`` (an :class:`~doublecover.errors.InvalidScenarioError`, a clean
refusal of input the library documents as invalid); ``check`` (the plan
breaks an invariant); ``error`` (any other exception); ``timeout`` (the run
exceeded ``--timeout`` seconds, ``--timeout-large`` for the large family;
the worker is killed and replaced); ``crash`` (the worker died).

Workers.  ``--jobs`` worker processes (forked, one thread each), each taking
a whole map at a time and running its planners one after the other; the
parent waits for each run with its own deadline, so a hang costs one worker
for ``--timeout`` seconds and nothing else.  A worker prepares a map once
(stages 2-6, :func:`doublecover.pipeline.prepare`) and passes it to every
planner (``plan(..., prepared=...)``, the benchmarks' documented way of
comparing planners); ``--fresh`` plans every run from the scenario instead.
Wall and CPU time are recorded per run (the first run of a map includes the
preparation).  The exit code is 1 when any run failed, 2 when the sweep was
stopped (SIGTERM or Ctrl-C: the report then covers the runs finished so
far), else 0.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import math  # noqa: E402
import multiprocessing as mp  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from multiprocessing.connection import wait  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import shapely  # noqa: E402
from shapely.geometry import LineString, Point, Polygon, box  # noqa: E402
from shapely.ops import substring  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from doublecover.errors import InvalidScenarioError  # noqa: E402
from doublecover.scenario import CrackNetwork, Scenario, TeamParams  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
#: Planners that plan for one robot only.
SINGLE_ROBOT = {"scc"}
#: Margin of ordinary cracks from the site's edge [m].
MARGIN = 0.05
#: Every this many maps, one of the large family.
LARGE_EVERY = 100

Polylines = list[np.ndarray]


# ---------------------------------------------------------------------------
# sites and geometry helpers


def draw_site(rng: np.random.Generator, lo: float = 1.0, hi: float = 10.0) -> Polygon:
    """A rectangle with sides in [lo, hi] m, or (one time in five) an L-shaped polygon."""
    L, W = (float(v) for v in np.round(rng.uniform(lo, hi, 2), 3))
    if rng.random() < 0.2:
        cx = float(np.round(L * rng.uniform(0.3, 0.7), 3))
        cy = float(np.round(W * rng.uniform(0.3, 0.7), 3))
        return Polygon([(0, 0), (L, 0), (L, W - cy), (L - cx, W - cy), (L - cx, W), (0, W)])
    return box(0.0, 0.0, L, W)


def _inset(ws: Polygon, margin: float) -> Polygon:
    inner = ws.buffer(-margin, join_style="mitre")
    if inner.geom_type != "Polygon" or inner.is_empty:
        inner = ws.buffer(-0.2 * min(margin, _size(ws)), join_style="mitre")
    return inner


def _size(ws: Polygon) -> float:
    minx, miny, maxx, maxy = ws.bounds
    return min(maxx - minx, maxy - miny)


def _point(rng: np.random.Generator, region: Polygon) -> np.ndarray:
    minx, miny, maxx, maxy = region.bounds
    for _ in range(1000):
        p = rng.uniform((minx, miny), (maxx, maxy))
        if region.contains(Point(p)):
            return p
    return np.array(region.representative_point().coords[0])


def _fits(region: Polygon, xy: np.ndarray) -> bool:
    return len(xy) >= 2 and bool(region.covers(LineString(xy)))


def _unit(theta: float) -> np.ndarray:
    return np.array([math.cos(theta), math.sin(theta)])


def _clip(region: Polygon, xy: np.ndarray) -> np.ndarray:
    """The longest prefix of ``xy`` whose polyline stays in ``region``."""
    k = 2
    while k <= len(xy) and _fits(region, xy[:k]):
        k += 1
    return xy[:k - 1]


def _keep(region: Polygon, out: Polylines, xy: np.ndarray) -> None:
    xy = np.asarray(xy, dtype=float)
    if _fits(region, xy) and LineString(xy).length > 0:
        out.append(xy)


# ---------------------------------------------------------------------------
# families: (rng, site) -> polylines [m]


def fam_straight(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    for _ in range(int(rng.integers(1, 26))):
        p = _point(rng, region)
        d = _unit(rng.uniform(0, 2 * math.pi))
        length = rng.uniform(0.05, 0.6 * _size(ws))
        for _ in range(6):
            k = 2 if rng.random() < 0.7 else int(rng.integers(3, 7))
            t = np.sort(np.concatenate(([0.0, 1.0], rng.uniform(0, 1, k - 2))))
            xy = p + np.outer(t * length, d)
            if _fits(region, xy):
                out.append(xy)
                break
            length *= 0.5
    return out


def _walk(rng: np.random.Generator, region: Polygon, p0: np.ndarray, *, n: int, step: float,
          kappa: float) -> np.ndarray:
    turn = np.clip(rng.normal(0, 0.5 * kappa * step, n), -kappa * step, kappa * step)
    turn[0] = 0.0
    theta = rng.uniform(0, 2 * math.pi) + np.cumsum(turn)
    xy = p0 + np.vstack(([0.0, 0.0], np.cumsum(step * np.column_stack(
        (np.cos(theta), np.sin(theta))), axis=0)))
    return _clip(region, xy)


def fam_wavy(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    for _ in range(int(rng.integers(1, 13))):
        p = _point(rng, region)
        if rng.random() < 0.7:
            kappa = 8.0 * (2.0 if rng.random() < 0.2 else rng.uniform(0.2, 1.0))
            xy = _walk(rng, region, p, n=int(rng.integers(5, 120)),
                       step=rng.uniform(0.01, 0.05), kappa=kappa)
        else:
            amp, lam = rng.uniform(0.01, 0.2), rng.uniform(0.1, 1.0)
            s = np.linspace(0, rng.uniform(0.2, 0.8 * _size(ws)), int(rng.integers(10, 150)))
            th = rng.uniform(0, 2 * math.pi)
            d, nrm = _unit(th), _unit(th + 0.5 * math.pi)
            xy = _clip(region, p + np.outer(s, d) + np.outer(amp * np.sin(2 * math.pi * s / lam),
                                                            nrm))
        _keep(region, out, xy)
    return out


def fam_branching(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    scale = min(1.0, 0.4 * _size(ws))
    for _ in range(int(rng.integers(1, 7))):
        p = _point(rng, region)
        th = rng.uniform(0, 2 * math.pi)
        kind = rng.choice(["Y", "Y2", "T", "Tv"])
        if kind in ("Y", "Y2"):
            angles = th + np.array([0.0, 2 * math.pi / 3, 4 * math.pi / 3]) \
                + np.concatenate(([0.0], rng.uniform(-0.5, 0.5, 2)))
            arms = [np.array([p, p + rng.uniform(0.05, scale) * _unit(a)]) for a in angles]
            if kind == "Y2":  # two arms as one polyline through the junction
                arms = [np.vstack((arms[0][::-1], arms[1][1:])), arms[2]]
            group = arms
        else:
            n = int(rng.integers(2, 6))
            trunk = p + np.outer(np.linspace(0, rng.uniform(0.1, 2 * scale), n), _unit(th))
            trunk[1:-1] += rng.normal(0, 0.01, (n - 2, 2))
            if kind == "T" or n == 2:  # branch from inside a trunk segment
                k = int(rng.integers(0, n - 1))
                q = trunk[k] + rng.uniform(0.1, 0.9) * (trunk[k + 1] - trunk[k])
            else:  # from a trunk vertex
                q = trunk[int(rng.integers(1, n - 1))]
            side = rng.choice([-1.0, 1.0])
            b = q + rng.uniform(0.05, scale) * _unit(th + side * (0.5 * math.pi
                                                                   + rng.uniform(-0.5, 0.5)))
            group = [trunk, np.array([q, b])]
        if all(_fits(region, g) for g in group):
            out += group
    return out


def fam_crossing(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    ring = region.exterior
    kind = rng.choice(["chords", "bundle", "vertex"])
    if kind == "chords":
        for _ in range(int(rng.integers(2, 13))):
            a, b = (np.array(ring.interpolate(t, normalized=True).coords[0])
                    for t in rng.uniform(0, 1, 2))
            if np.linalg.norm(b - a) < 0.05 or ring.distance(Point(0.5 * (a + b))) < 1e-3:
                continue  # too short, or along the site's edge
            piece = LineString([a, b]).intersection(region)
            for g in shapely.get_parts(piece):
                if g.geom_type == "LineString" and g.length > 0.02:
                    out.append(np.asarray(g.coords))
    else:
        c = _point(rng, _inset(ws, min(0.3, 0.25 * _size(ws))))
        k = int(rng.integers(2, 7))
        for th in rng.uniform(0, math.pi, k):
            d = _unit(th)
            lo, hi = rng.uniform(0.02, 0.8, 2) * min(1.0, _size(ws))
            xy = np.array([c - lo * d, c, c + hi * d]) if kind == "vertex" else \
                np.array([c - lo * d, c + hi * d])
            _keep(region, out, xy)
    return out


def _ring(ws: Polygon, d: float):
    return ws.buffer(-d, join_style="mitre").exterior


def fam_boundary(rng: np.random.Generator, ws: Polygon) -> Polylines:
    out: Polylines = []
    for _ in range(int(rng.integers(1, 9))):
        d = float(rng.uniform(0.01, 0.03))
        ring = _ring(ws, d)
        kind = rng.choice(["piece", "piece", "wobble", "ring", "stub"])
        if kind == "ring":
            xy = np.asarray(ring.coords)
        elif kind == "stub":
            s = rng.uniform(0, ws.exterior.length)
            e = np.array(ws.exterior.interpolate(s).coords[0])
            q = np.array(ring.interpolate(ring.project(Point(e))).coords[0])
            inward = (q - e) / max(np.linalg.norm(q - e), 1e-12)
            xy = np.array([q, q + rng.uniform(0.05, 0.5) * inward])
        else:
            s0 = rng.uniform(0, ring.length)
            s1 = s0 + rng.uniform(0.05, min(ring.length - 0.05, 4.0))
            ss = np.linspace(s0, s1, max(2, int((s1 - s0) / rng.uniform(0.02, 0.2))))
            if kind == "wobble":
                inner, outer = _ring(ws, 0.03), _ring(ws, 0.01)
                pts = []
                for s in ss % ring.length:
                    p = outer.interpolate(outer.project(ring.interpolate(s)))
                    q = inner.interpolate(inner.project(p))
                    w = rng.uniform(0, 1)
                    pts.append((1 - w) * np.array(p.coords[0]) + w * np.array(q.coords[0]))
                xy = np.array(pts)
            else:
                pieces = substring(ring, s0, min(s1, ring.length))
                xy = np.asarray(pieces.coords)
        _keep(ws, out, xy)
    return _disjoint(out)


def _disjoint(lines: Polylines) -> Polylines:
    """Drop polylines that touch an earlier one (boundary pieces of equal offset may overlap)."""
    keep: Polylines = []
    for xy in lines:
        g = LineString(xy)
        if not any(g.intersects(LineString(k)) for k in keep):
            keep.append(xy)
    return keep


def fam_pieces(rng: np.random.Generator, ws: Polygon, n: int | None = None) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    n = int(min(300, rng.geometric(1 / 40))) if n is None else n
    while len(out) < n:
        p = _point(rng, region)
        th = rng.uniform(0, 2 * math.pi)
        if rng.random() < 0.15:  # a chain of 1 cm pieces, end to end
            for _ in range(int(rng.integers(2, 12))):
                q = p + 0.01 * _unit(th + rng.normal(0, 0.3))
                _keep(region, out, np.array([p, q]))
                p = q
        elif rng.random() < 0.2:  # 1 cm long, three points
            mid = p + 0.005 * _unit(th) + rng.normal(0, 0.001, 2)
            _keep(region, out, np.array([p, mid, p + 0.01 * _unit(th)]))
        else:
            _keep(region, out, np.array([p, p + 0.01 * _unit(th)]))
    return out[:n]


def fam_clusters(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    for _ in range(int(rng.integers(1, 5))):
        R = float(rng.uniform(0.03, 0.3))
        c = _point(rng, _inset(ws, MARGIN + R) if _size(ws) > 2 * (MARGIN + R) + 0.1 else region)
        kind = rng.choice(["random", "random", "star", "grid"])
        if kind == "random":
            for _ in range(int(rng.integers(5, 41))):
                a, b = c + R * np.sqrt(rng.uniform(0, 1, (2, 1))) * np.array(
                    [_unit(t) for t in rng.uniform(0, 2 * math.pi, 2)])
                _keep(region, out, np.array([a, b]))
        elif kind == "star":
            for t in np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 13)))):
                _keep(region, out, np.array([c, c + R * rng.uniform(0.2, 1) * _unit(t)]))
        else:
            gap = float(rng.uniform(0.01, 0.05))
            k = int(rng.integers(2, 6))
            offs = (np.arange(k) - 0.5 * (k - 1)) * gap
            half = 0.5 * (k + 1) * gap
            th = rng.uniform(0, math.pi)
            u, v = _unit(th), _unit(th + 0.5 * math.pi)
            for o in offs:
                _keep(region, out, np.array([c + o * v - half * u, c + o * v + half * u]))
                _keep(region, out, np.array([c + o * u - half * v, c + o * u + half * v]))
    return out


def fam_parallel(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    for _ in range(int(rng.integers(1, 7))):
        p = _point(rng, region)
        th = rng.uniform(0, 2 * math.pi)
        gap = float(rng.uniform(0.01, 0.05))
        length = rng.uniform(0.1, min(3.0, 0.8 * _size(ws)))
        u, v = _unit(th), _unit(th + 0.5 * math.pi)
        kind = rng.choice(["straight", "tilted", "curved"])
        if kind == "curved":
            s = np.linspace(0, length, int(rng.integers(5, 60)))
            base = p + np.outer(s, u) + np.outer(rng.uniform(0.02, 0.3) * np.sin(
                s / length * math.pi * rng.uniform(0.5, 3)), v)
            other = LineString(base).offset_curve(gap * rng.choice([-1.0, 1.0]))
            if other.geom_type != "LineString" or other.is_empty:
                continue
            pair = [base, np.asarray(other.coords)]
        else:
            base = np.array([p, p + length * u])
            q = p + gap * v + rng.uniform(-0.1, 0.1) * length * u
            tilt = rng.uniform(-1, 1) * (gap / length if kind == "tilted" else 0.0)
            pair = [base, np.array([q, q + length * _unit(th + tilt)])]
        if all(_fits(region, xy) for xy in pair):
            out += pair
    return out


def _fam_generator(distribution: str) -> Callable[[np.random.Generator, Polygon], Polylines]:
    def fam(rng: np.random.Generator, ws: Polygon) -> Polylines:
        from doublecover.cracks.generator import DATASET_SIGMA, generate_crack_network

        sigma = DATASET_SIGMA[int(rng.choice(sorted(DATASET_SIGMA)))]
        net = generate_crack_network(ws, density=float(rng.uniform(20, 100)),
                                     distribution=distribution,  # type: ignore[arg-type]
                                     rng=int(rng.integers(0, 2**32)), sigma=sigma)
        return list(net.polylines)
    fam.__name__ = f"fam_gen_{distribution}"
    return fam


def fam_large(rng: np.random.Generator, ws: Polygon) -> Polylines:
    region, out = _inset(ws, MARGIN), []
    n = int(rng.integers(500, 3001))
    tiny = fam_pieces(rng, ws, n=n // 20)
    while len(out) < n - len(tiny):
        p = _point(rng, region)
        _keep(region, out, np.array([p, p + rng.uniform(0.05, 0.3)
                                     * _unit(rng.uniform(0, 2 * math.pi))]))
    return out + tiny


REGULAR: dict[str, Callable[[np.random.Generator, Polygon], Polylines]] = {
    "straight": fam_straight, "wavy": fam_wavy, "branching": fam_branching,
    "crossing": fam_crossing, "boundary": fam_boundary, "pieces": fam_pieces,
    "clusters": fam_clusters, "parallel": fam_parallel,
    "gen-uniform": _fam_generator("uniform"), "gen-gaussian": _fam_generator("gaussian"),
}
FAMILIES: dict[str, Callable[[np.random.Generator, Polygon], Polylines]] = {
    **REGULAR, "large": fam_large}
#: Fixed ids seeding each family's generator (independent of the order above).
FAMILY_ID = {name: k for k, name in enumerate(
    ["straight", "wavy", "branching", "crossing", "boundary", "pieces", "clusters", "parallel",
     "gen-uniform", "gen-gaussian", "large"])}


@dataclass(frozen=True)
class FuzzMap:
    family: str
    seed: int
    workspace: Polygon
    polylines: tuple[np.ndarray, ...]
    n_robots: int

    def scenario(self) -> Scenario:
        """The map as a Scenario (raises InvalidScenarioError on input the library refuses)."""
        return Scenario(workspace=self.workspace, cracks=CrackNetwork(self.polylines),
                        team=TeamParams(n_robots=self.n_robots),
                        name=f"fuzz-{self.family}-{self.seed}")


def make_map(family: str, seed: int) -> FuzzMap:
    """Map ``seed`` of ``family``: a pure function of the two."""
    rng = np.random.default_rng([FAMILY_ID[family], seed])
    ws = draw_site(rng, 4.0, 10.0) if family == "large" else draw_site(rng)
    n = int(rng.integers(1, 7))
    polylines: Polylines = []
    for _ in range(20):  # a family may draw nothing that fits: draw again
        polylines = FAMILIES[family](rng, ws)
        if polylines:
            break
    return FuzzMap(family, seed, ws, tuple(np.asarray(p, dtype=float) for p in polylines), n)


def sweep(n_maps: int) -> list[tuple[str, int]]:
    """(family, seed) of the first ``n_maps`` maps of a sweep."""
    names, out, j = list(REGULAR), [], 0
    for i in range(n_maps):
        if i % LARGE_EVERY == LARGE_EVERY - 1:
            out.append(("large", i // LARGE_EVERY))
        else:
            out.append((names[j % len(names)], j // len(names)))
            j += 1
    return out


def planners_for(n_robots: int) -> list[str]:
    from doublecover.routing import planner_names

    return [p for p in planner_names() if n_robots == 1 or p not in SINGLE_ROBOT]


# ---------------------------------------------------------------------------
# one run (in a worker)


@dataclass
class Run:
    family: str
    seed: int
    planner: str
    status: str = "ok"          # ok | rejected | check | error | timeout | crash
    message: str = ""
    where: str = ""             # stage of a rejection / the raising frame of an error
    wall_s: float = 0.0
    cpu_s: float = 0.0
    n_cracks: int = 0
    n_robots: int = 0
    site: str = ""
    extra: dict = field(default_factory=dict)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


def _raising_frame(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in tb if "doublecover" in f.filename and "bench_fuzz" not in f.filename]
    f = (ours or tb)[-1] if (ours or tb) else None
    return f"{Path(f.filename).name}:{f.lineno} in {f.name}" if f else ""


_CACHE: dict[tuple[str, int], tuple[FuzzMap, object]] = {}


def run_one(family: str, seed: int, planner: str, *, determinism: bool = False,
            fresh: bool = False) -> Run:
    """Plan map (family, seed) with ``planner`` and check the plan."""
    from checkers import check_plan
    from doublecover.pipeline import plan, prepare

    t0, c0 = time.perf_counter(), time.process_time()
    run = Run(family, seed, planner)
    stage = "map"
    try:
        key = (family, seed)
        if key not in _CACHE:
            _CACHE.clear()
            m = make_map(family, seed)
            _CACHE[key] = (m, None)
        m, prep = _CACHE[key]
        run.n_cracks, run.n_robots = len(m.polylines), m.n_robots
        minx, miny, maxx, maxy = m.workspace.bounds
        shape = "L" if len(m.workspace.exterior.coords) > 5 else "rect"
        run.site = f"{shape} {maxx - minx:.2f} x {maxy - miny:.2f}"
        stage = "scenario"
        sc = m.scenario()
        stage = "prepare"
        if not fresh and prep is None:
            prep = prepare(sc)
            _CACHE[key] = (m, prep)
        stage = "plan"
        p = plan(sc, planner=planner, seed=0, prepared=None if fresh else prep)  # type: ignore
        stage = "check"
        replan = (lambda: plan(sc, planner=planner, seed=0)) if determinism else None
        reasons = check_plan(p, seed_replan=replan)
        run.extra = {"routing_s": p.metrics.get("planning_time_by_stage", {}).get("routing")}
        if reasons:
            run.status, run.message = "check", reasons[0]
            run.extra["reasons"] = reasons
    except InvalidScenarioError as exc:
        run.status, run.message, run.where = "rejected", _first_line(exc), stage
    except Exception as exc:  # noqa: BLE001 - every other exception is a finding
        run.status, run.message = "error", _first_line(exc)
        run.where = f"{stage}: {_raising_frame(exc)}"
        run.extra = {"traceback": traceback.format_exc(limit=-6)}
    run.wall_s, run.cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return run


def _worker(conn, mem_gb: float, determinism: bool, fresh: bool) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the sweep
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if mem_gb > 0:
        lim = int(mem_gb * 1024**3)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    while True:
        task = conn.recv()
        if task is None:
            return
        conn.send(run_one(*task, determinism=determinism, fresh=fresh))


# ---------------------------------------------------------------------------
# the pool: one map per worker at a time, a deadline per run


class _Worker:
    def __init__(self, ctx, args) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, args.mem_gb, args.determinism,
                                                      args.fresh), daemon=True)
        self.proc.start()
        child.close()
        self.queue: list[tuple[str, int, str]] = []
        self.task: tuple[str, int, str] | None = None
        self.deadline = math.inf
        self.started = 0.0
        self.c0 = 0.0

    def send(self, task: tuple[str, int, str], timeout: float) -> None:
        self.task, self.started = task, time.perf_counter()
        self.deadline = self.started + timeout
        self.conn.send(task)

    def stop(self) -> None:
        if self.proc.is_alive():
            with contextlib.suppress(OSError):
                self.conn.send(None)
            self.proc.join(5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()


def _describe(run: Run) -> None:
    """Fill in the map's size for a run whose worker gave no result."""
    with contextlib.suppress(Exception):
        m = make_map(run.family, run.seed)
        minx, miny, maxx, maxy = m.workspace.bounds
        shape = "L" if len(m.workspace.exterior.coords) > 5 else "rect"
        run.n_cracks, run.n_robots = len(m.polylines), m.n_robots
        run.site = f"{shape} {maxx - minx:.2f} x {maxy - miny:.2f}"


def run_sweep(maps: list[tuple[str, int]], args, progress: Callable[[Run], None],
              results: list[Run]) -> bool:
    """Run every map's planners into ``results``; False when interrupted (Ctrl-C, SIGTERM)."""
    ctx = mp.get_context("fork")
    # The large maps first: their runs are long and one after the other on one worker.
    todo = collections.deque(sorted(maps, key=lambda m: m[0] != "large"))
    workers = [_Worker(ctx, args) for _ in range(max(1, min(args.jobs, len(maps))))]

    def timeout_of(family: str) -> float:
        return args.timeout_large if family == "large" else args.timeout

    def feed(w: _Worker) -> bool:
        while not w.queue and todo:
            family, seed = todo.popleft()
            try:
                n = make_map(family, seed).n_robots
            except Exception as exc:  # noqa: BLE001 - a map the benchmark cannot build
                results.append(Run(family, seed, "-", "error", _first_line(exc), "make_map"))
                continue
            w.queue = [(family, seed, p) for p in planners_for(n)]
        if not w.queue:
            return False
        task = w.queue.pop(0)
        w.send(task, timeout_of(task[0]))
        return True

    busy = [w for w in workers if feed(w)]
    try:
        while busy:
            now = time.perf_counter()
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy],
                         timeout=max(0.0, min(w.deadline for w in busy) - now))
            for w in list(busy):
                run: Run | None = None
                if w.conn in ready:
                    try:
                        run = w.conn.recv()
                    except (EOFError, OSError):
                        run = None
                if run is None and (w.proc.sentinel in ready or w.conn in ready
                                    or time.perf_counter() >= w.deadline):
                    family, seed, planner = w.task  # type: ignore[misc]
                    alive = w.proc.is_alive()
                    w.proc.kill()
                    w.proc.join()
                    if alive:
                        run = Run(family, seed, planner, "timeout",
                                  f"no result after {timeout_of(family):.0f} s", "")
                    else:
                        run = Run(family, seed, planner, "crash",
                                  f"worker died with exit code {w.proc.exitcode}", "")
                    run.wall_s = time.perf_counter() - w.started
                    _describe(run)
                    queue = w.queue
                    workers[workers.index(w)] = fresh_w = _Worker(ctx, args)
                    fresh_w.queue = queue
                    busy[busy.index(w)] = fresh_w
                    w = fresh_w
                if run is None:
                    continue
                results.append(run)
                progress(run)
                if not feed(w):
                    busy.remove(w)
    except KeyboardInterrupt:
        print("interrupted: reporting the runs done so far", flush=True)
        return False
    finally:
        for w in workers:
            w.stop()
    return True


# ---------------------------------------------------------------------------
# report


FAILED = ("check", "error", "timeout", "crash")


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                             capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, text=True, capture_output=True).stdout.strip()
        return out + (" (uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "?"


def _machine() -> str:
    from doublecover.bench import machine_info

    m = machine_info()
    return (f"{m['host']}: {m['cpu']}, {m['cores']} logical CPUs, "
            f"{platform.system()} {platform.release()}, Python {m['python']}")


def _q(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    return float(np.quantile(values, q))


def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def report(results: list[Run], maps: list[tuple[str, int]], args, wall: float,
           load: tuple[float, float], complete: bool = True) -> str:
    from doublecover.routing import planner_names

    today = datetime.datetime.now(datetime.UTC)
    by_map: dict[tuple[str, int], list[Run]] = collections.defaultdict(list)
    for r in results:
        by_map[(r.family, r.seed)].append(r)
    n_status = collections.Counter(r.status for r in results)
    failures = [r for r in results if r.status in FAILED]
    lines = [
        f"# Fuzz benchmark ({today:%Y-%m-%d})", "",
        f"`python benchmarks/bench_fuzz.py {' '.join(args.argv)}` at {today:%Y-%m-%d %H:%M} UTC, "
        f"commit {args.commit}.", "",
        f"- machine: {_machine()}",
        f"- load average {load[0]:.2f} at the start, {load[1]:.2f} at the end "
        f"(the cores are shared with other jobs: wall times are inflated)",
        f"- {args.jobs} worker processes, one thread each; per-run timeout {args.timeout:.0f} s "
        f"({args.timeout_large:.0f} s for the large family)"
        + (f", address space {args.mem_gb:g} GiB per worker" if args.mem_gb > 0 else ""),
        f"- planners: {', '.join(planner_names())} (scc only on maps with N = 1); "
        f"seed 0; checker: tests/checkers.py `check_plan`, reasons 1-8"
        + (" and 9 (determinism)" if args.determinism else ""),
        "- " + ("every run planned from the scenario" if args.fresh else
                "each map prepared once per worker (stages 2-6) and shared by its planners"),
        "",
        "## Totals", "",
        ("" if complete else "**Interrupted**: the runs below are those finished before the "
         f"sweep was stopped; maps not (fully) planned: {_unfinished(results, maps)}.  "),
        f"{len(maps)} maps, {len(results)} runs: {n_status['ok']} ok, "
        f"{n_status['rejected']} clean rejections, {len(failures)} failures "
        f"({', '.join(f'{n_status[s]} {s}' for s in FAILED)}).  "
        f"Wall time {wall:.0f} s; CPU in the workers {sum(r.cpu_s for r in results):.0f} s.",
        "",
        "## Per family", "",
        "| family | maps | L-shaped | N range | cracks (median / max) | runs | ok | rejected "
        "| failed | wall per run median / max [s] | wall total [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for fam in FAMILIES:
        fmaps = [k for k in by_map if k[0] == fam]
        runs = [r for k in fmaps for r in by_map[k]]
        if not runs:
            continue
        first = [by_map[k][0] for k in fmaps]
        cracks = [r.n_cracks for r in first]
        ns = [r.n_robots for r in first if r.n_robots]
        walls = [r.wall_s for r in runs]
        st = collections.Counter(r.status for r in runs)
        lines.append(
            f"| {fam} | {len(fmaps)} | {sum(r.site.startswith('L') for r in first)} | "
            f"{min(ns, default=0)}-{max(ns, default=0)} | {int(np.median(cracks))} / {max(cracks)} "
            f"| {len(runs)} | {st['ok']} | {st['rejected']} | "
            f"{sum(st[s] for s in FAILED)} | {_q(walls, 0.5):.2f} / {max(walls):.1f} | "
            f"{sum(walls):.0f} |")
    lines += ["", "## Per planner", "",
              "| planner | runs | ok | rejected | failed | wall median / p95 / max [s] |",
              "|---|---|---|---|---|---|"]
    for p in planner_names():
        runs = [r for r in results if r.planner == p]
        if not runs:
            continue
        walls = [r.wall_s for r in runs]
        st = collections.Counter(r.status for r in runs)
        lines.append(f"| {p} | {len(runs)} | {st['ok']} | {st['rejected']} | "
                     f"{sum(st[s] for s in FAILED)} | {_q(walls, 0.5):.2f} / "
                     f"{_q(walls, 0.95):.2f} / {max(walls):.1f} |")
    lines += ["", f"## Failures ({len(failures)})", ""]
    if failures:
        lines += ["Reproduce one with `python benchmarks/bench_fuzz.py --repro FAMILY SEED "
                  "PLANNER` (in process, full traceback and every failed check).", "",
                  "| family | seed | planner | N | cracks | site | outcome | first line | where |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sorted(failures, key=lambda r: (r.family, r.seed, r.planner)):
            lines.append(f"| {r.family} | {r.seed} | {r.planner} | {r.n_robots} | {r.n_cracks} "
                         f"| {r.site} | {r.status} | {_md(r.message)[:300]} | {_md(r.where)} |")
        kinds = collections.Counter((r.status, _kind(r.message)) for r in failures)
        lines += ["", "Distinct failures:", ""]
        lines += [f"- {n} x {s}: `{_md(k)}`" for (s, k), n in kinds.most_common()]
    else:
        lines.append("None.")
    rejected = [r for r in results if r.status == "rejected"]
    lines += ["", f"## Clean rejections ({len(rejected)} runs)", ""]
    if rejected:
        kinds2 = collections.defaultdict(list)
        for r in rejected:
            kinds2[(r.where, _kind(r.message))].append(r)
        lines += ["| stage | message (numbers elided) | runs | maps "
                  "| example (family seed planner) |",
                  "|---|---|---|---|---|"]
        for (where, k), rs in sorted(kinds2.items(), key=lambda kv: -len(kv[1])):
            ex = rs[0]
            lines.append(f"| {where} | {_md(k)[:200]} | {len(rs)} | "
                         f"{len({(r.family, r.seed) for r in rs})} | "
                         f"{ex.family} {ex.seed} {ex.planner} |")
        split = [k for k, rs in by_map.items()
                 if {r.status for r in rs} & {"rejected"} and {r.status for r in rs} - {"rejected"}]
        lines += ["", f"Maps that some planners rejected and others planned: {len(split)}"
                  + (f" ({', '.join(f'{f} {s}' for f, s in split[:20])})" if split else "")]
    else:
        lines.append("None.")
    slow = sorted(results, key=lambda r: -r.wall_s)[:10]
    lines += ["", "## Slowest runs", "", "| family | seed | planner | N | cracks | site | outcome "
              "| wall [s] | CPU [s] |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r.family} | {r.seed} | {r.planner} | {r.n_robots} | {r.n_cracks} | {r.site} "
              f"| {r.status} | {r.wall_s:.1f} | {r.cpu_s:.1f} |" for r in slow]
    return "\n".join(lines) + "\n"


def _unfinished(results: list[Run], maps: list[tuple[str, int]]) -> str:
    """Maps not fully planned: those begun, one by one; those never begun, counted per family."""
    done = collections.Counter((r.family, r.seed) for r in results)
    partial, untouched = [], collections.Counter()
    for fam, seed in maps:
        if done[(fam, seed)] == 0:
            untouched[fam] += 1
            continue
        try:
            want = len(planners_for(make_map(fam, seed).n_robots))
        except Exception:  # noqa: BLE001 - counted as a make_map error already
            want = 1
        if done[(fam, seed)] < want:
            partial.append(f"{fam} {seed} ({done[(fam, seed)]} of {want} runs)")
    parts = partial + [f"{fam}: {k} maps not begun" for fam, k in sorted(untouched.items())]
    return ", ".join(parts) or "none"


def _kind(message: str) -> str:
    """A message with its numbers elided, to group alike failures."""
    import re

    return re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "#", message)[:200]


# ---------------------------------------------------------------------------
# command line


def repro(family: str, seed: int, planner: str) -> int:
    """Run one case in this process, from the scenario, with its full output."""
    from checkers import check_plan
    from doublecover.pipeline import plan

    m = make_map(family, seed)
    print(f"{family} {seed}: N = {m.n_robots}, {len(m.polylines)} cracks, "
          f"site {m.workspace.wkt[:200]}")
    sc = m.scenario()
    p = plan(sc, planner=planner, seed=0)
    reasons = check_plan(p, seed_replan=lambda: plan(sc, planner=planner, seed=0))
    print("\n".join(reasons) or "plan ok")
    return 1 if reasons else 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", type=int, default=150, help="maps in the sweep (issue: 2000)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per run")
    ap.add_argument("--timeout-large", type=float, default=900.0,
                    help="seconds per run of the large family")
    ap.add_argument("--mem-gb", type=float, default=6.0,
                    help="address-space limit per worker [GiB], 0: none")
    ap.add_argument("--determinism", action="store_true",
                    help="also check reason 9 (plans every run twice)")
    ap.add_argument("--fresh", action="store_true",
                    help="plan every run from the scenario (no shared preparation)")
    ap.add_argument("--families", help="comma-separated families to keep (default: all)")
    ap.add_argument("--out", type=Path, help="Markdown report (default: "
                    "benchmarks/results/fuzz-DATE.md)")
    ap.add_argument("--repro", nargs=3, metavar=("FAMILY", "SEED", "PLANNER"),
                    help="run one case in process and print every failed check")
    args = ap.parse_args(argv)
    args.argv = argv
    args.commit = _commit()  # of the code that runs, before anything is committed meanwhile
    if args.repro:
        fam, seed, planner = args.repro
        return repro(fam, int(seed), planner)
    maps = sweep(args.maps)
    if args.families:
        keep = set(args.families.split(","))
        maps = [m for m in maps if m[0] in keep]
    out = args.out or RESULTS / f"fuzz-{datetime.datetime.now(datetime.UTC):%Y-%m-%d}.md"
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    count = collections.Counter()

    def progress(r: Run) -> None:
        count[r.status] += 1
        if r.status in FAILED:
            print(f"FAIL {r.family} {r.seed} {r.planner}: {r.status}: {r.message[:200]}",
                  flush=True)
        n = sum(count.values())
        if n % 50 == 0:
            print(f"{n} runs, {time.perf_counter() - t0:.0f} s: {dict(count)}", flush=True)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    results: list[Run] = []
    complete = run_sweep(maps, args, progress, results)
    wall = time.perf_counter() - t0
    text = report(results, maps, args, wall, (load0, os.getloadavg()[0]), complete)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"{len(maps)} maps, {len(results)} runs, {dict(count)}; {wall:.0f} s -> {out}")
    if not complete:
        return 2
    return 1 if any(r.status in FAILED for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
