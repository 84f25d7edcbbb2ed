"""Hypothesis strategies for random crack networks, shared by every test module.

- :func:`smooth_polylines`: raw random smooth polylines inside a workspace;
- :func:`raw_networks`: several such polylines, crossing freely, plus
  branches that start on a vertex of an earlier polyline;
- :func:`generated_networks`: the calibrated generator with a drawn seed,
  density and placement distribution;
- :func:`crack_networks`: either of the two.

All are fast (tens of milliseconds per example).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

from doublecover.cracks.generator import DATASET_SIGMA, generate_crack_network
from doublecover.cracks.graph import COINCIDENT_RUN, COINCIDENT_TOL
from doublecover.scenario import PAPER_WORKSPACE, CrackNetwork

WORKSPACE: Polygon = box(0.0, 0.0, *PAPER_WORKSPACE)


def _clip_walk(xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    inside = np.all((xy >= lo) & (xy <= hi), axis=1)
    stop = len(xy) if inside.all() else int(np.argmin(inside))
    return xy[:stop]


@st.composite
def smooth_polylines(draw: st.DrawFn, workspace: Polygon = WORKSPACE, *,
                     kappa_max: float = 7.0, start: np.ndarray | None = None) -> np.ndarray:
    """One smooth polyline (K >= 3, 2) [m] inside ``workspace``'s bounds inset by 5 cm."""
    minx, miny, maxx, maxy = workspace.bounds
    lo, hi = np.array([minx + 0.05, miny + 0.05]), np.array([maxx - 0.05, maxy - 0.05])
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    p0 = rng.uniform(lo, hi) if start is None else np.asarray(start, float)
    n = draw(st.integers(4, 60))
    step = draw(st.floats(0.01, 0.08))
    turn = np.clip(rng.normal(0, 0.5 * kappa_max * step, n), -kappa_max * step, kappa_max * step)
    turn[0] = 0.0
    theta = rng.uniform(0, 2 * math.pi) + np.cumsum(turn)
    xy = p0 + np.concatenate(([[0.0, 0.0]], np.cumsum(
        step * np.column_stack((np.cos(theta), np.sin(theta))), axis=0)))
    xy = _clip_walk(xy, lo, hi)
    if len(xy) < 3:  # a short bent crack from p0, moved in so clipping cannot fold it
        q0 = np.clip(p0, lo, hi - [0.06, 0.01])
        xy = np.array([q0, q0 + [0.03, 0.01], q0 + [0.06, 0.0]])
    return xy


@st.composite
def raw_networks(draw: st.DrawFn, workspace: Polygon = WORKSPACE,
                 max_cracks: int = 5) -> CrackNetwork:
    """Random smooth polylines that cross, plus children starting on earlier ones."""
    n = draw(st.integers(1, max_cracks))
    cracks: list[np.ndarray] = []
    for _ in range(n):
        if cracks and draw(st.booleans()):
            parent = cracks[draw(st.integers(0, len(cracks) - 1))]
            if len(parent) >= 3:
                k = draw(st.integers(1, len(parent) - 2))
                child = draw(smooth_polylines(workspace, start=parent[k]))
                # Leave the parent at an angle so the child cannot run along it.
                d = parent[k + 1] - parent[k - 1]
                c = child[1] - child[0]
                cos = float(d @ c) / (np.linalg.norm(d) * np.linalg.norm(c))
                if abs(cos) < 0.9 and not any(_overlaps(child, c) for c in cracks):
                    cracks.append(child)
                continue
        cand = draw(smooth_polylines(workspace))
        if not any(_overlaps(cand, c) for c in cracks):
            cracks.append(cand)
    return CrackNetwork(tuple(cracks))


def _overlaps(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether ``p`` runs along ``q`` as the library refuses it (the same crack drawn
    twice: within ``COINCIDENT_TOL`` of ``q`` for more than ``COINCIDENT_RUN``)."""
    a, b = LineString(p), LineString(q)
    if a.intersection(b).length > 0:
        return True
    if a.distance(b) > COINCIDENT_TOL:
        return False
    halo = b.buffer(COINCIDENT_TOL, quad_segs=2)
    return bool(a.intersection(halo).length > COINCIDENT_RUN)


@st.composite
def generated_networks(draw: st.DrawFn, workspace: Polygon = WORKSPACE) -> CrackNetwork:
    """The calibrated generator, uniform or Gaussian placement, density 35-100."""
    dist = draw(st.sampled_from(["uniform", "gaussian"]))
    sigma = DATASET_SIGMA[draw(st.sampled_from(sorted(DATASET_SIGMA)))]
    return generate_crack_network(
        workspace, density=draw(st.floats(35.0, 100.0)), distribution=dist,
        rng=draw(st.integers(0, 2**32 - 1)), sigma=sigma)


def crack_networks(workspace: Polygon = WORKSPACE) -> st.SearchStrategy[CrackNetwork]:
    """Raw random polylines or generated maps."""
    return st.one_of(raw_networks(workspace), generated_networks(workspace))


@st.composite
def small_polylines(draw: st.DrawFn, max_points: int = 9) -> np.ndarray:
    """Short random (possibly jagged, possibly closed) polylines for exact checks."""
    k = draw(st.integers(2, max_points))
    pts = draw(st.lists(st.tuples(st.integers(-20, 20), st.integers(-20, 20)),
                        min_size=k, max_size=k))
    xy = np.array(pts, dtype=float) / 10.0
    keep = np.ones(len(xy), bool)
    keep[1:] = np.any(np.diff(xy, axis=0) != 0, axis=1)
    xy = xy[keep]
    if len(xy) < 2:
        xy = np.array([[0.0, 0.0], [1.0, 0.0]])
    return xy


@st.composite
def mosaic_sites(draw: st.DrawFn, *, tile: float = 1.5) -> tuple[Polygon, CrackNetwork]:
    """A site of 2 x 2 to 3 x 3 generated ``tile``-metre tiles at low density, plus
    up to two straight cracks running across the whole site (so region borders
    must cut some cracks)."""
    kx, ky = draw(st.integers(2, 3)), draw(st.integers(2, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    density = draw(st.floats(35.0, 60.0))
    polylines: list[np.ndarray] = []
    for i in range(kx):
        for j in range(ky):
            net = generate_crack_network(box(0.0, 0.0, tile, tile), density=density,
                                         distribution="uniform",
                                         rng=np.random.default_rng([seed, i, j]))
            polylines += [p + np.array([i * tile, j * tile]) for p in net.polylines]
    for _ in range(draw(st.integers(0, 2))):
        y0, y1 = (draw(st.floats(0.1, ky * tile - 0.1)) for _ in range(2))
        line = np.array([[0.05, y0], [kx * tile - 0.05, y1]])
        if not any(_overlaps(line, p) for p in polylines):  # not the same crack twice
            polylines.append(line)
    return box(0.0, 0.0, kx * tile, ky * tile), CrackNetwork(tuple(polylines))


@st.composite
def holey_sites(draw: st.DrawFn, *, max_obstacles: int = 10, n_robots: int | None = None):
    """A generated site with obstacles (:func:`doublecover.cracks.holey.generate_holey_site`):
    rectangle, L or U, 1 to ``max_obstacles`` obstacles, some on the boundary, and
    sometimes a thin obstacle between two close cracks."""
    from doublecover.cracks.holey import SITE_KINDS, generate_holey_site
    from doublecover.scenario import TeamParams

    kind = draw(st.sampled_from(SITE_KINDS))
    k = draw(st.integers(1, max_obstacles))
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 3)) if n_robots is None else n_robots
    return generate_holey_site(kind, n_obstacles=k, rng=seed, density=40.0,
                               touching=draw(st.sampled_from([0.0, 0.3, 1.0])),
                               close_cracks=draw(st.booleans()), team=TeamParams(n_robots=n))


def _inside_prefix(xy: np.ndarray, region: Polygon) -> np.ndarray:
    """The longest prefix of ``xy`` whose every segment lies in ``region``."""
    import shapely

    segs = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
    ok = shapely.covers(region, segs)
    stop = len(ok) if ok.all() else int(np.argmin(ok))
    return xy[:stop + 1]


@st.composite
def l_shaped_sites(draw: st.DrawFn, *, max_cracks: int = 4) -> tuple[Polygon, CrackNetwork]:
    """An L-shaped site (sides 1.5-5 m, the notch 30-70 % of each) and its cracks.

    The cracks are random smooth walks cut where they would leave the site
    (inset by 3 cm), and often a crack round the reflex corner 1-3 cm from it
    (the boundary family of ``benchmarks/bench_fuzz.py``), or a straight crack
    across the corner's two axes: the places where lanes, hops, joints and
    simplified service paths may cut the corner.
    """
    w, h = draw(st.floats(1.5, 5.0)), draw(st.floats(1.5, 5.0))
    cx, cy = w * draw(st.floats(0.3, 0.7)), h * draw(st.floats(0.3, 0.7))
    corner = np.array([w - cx, h - cy])
    site = Polygon([(0, 0), (w, 0), (w, h - cy), tuple(corner), (w - cx, h), (0, h)])
    inner = site.buffer(-0.03, join_style="mitre")
    cracks: list[np.ndarray] = []
    kind = draw(st.sampled_from(["arc", "arc", "cross", "none"]))
    if kind == "arc":  # the corner's free directions are the angles in (pi/2, 2 pi)
        r = draw(st.floats(0.01, 0.03))
        t0 = draw(st.floats(math.pi / 2 + 0.05, 1.5 * math.pi))
        t = np.linspace(t0, min(t0 + draw(st.floats(0.5, 4.0)), 2 * math.pi - 0.05), 12)
        cracks.append(corner + r * np.column_stack((np.cos(t), np.sin(t))))
    elif kind == "cross":  # from under the notch to the left of it, e short of the corner
        d, e = draw(st.floats(0.05, 0.5)), draw(st.floats(0.01, 0.05))
        cracks.append(np.array([corner + [d, -d - e], corner + [-d - e, d]]))
    for _ in range(draw(st.integers(0 if cracks else 1, max_cracks))):
        xy = _inside_prefix(draw(smooth_polylines(site)), inner)
        line = LineString(xy) if len(xy) >= 2 else None
        if line is not None and line.length > 0.02 and not any(_overlaps(xy, c)
                                                               for c in cracks):
            cracks.append(xy)
    if not cracks:  # every walk started outside: one short crack near the corner
        cracks.append(np.array([corner - [0.3, 0.3], corner - [0.2, 0.3]]))
    return site, CrackNetwork(tuple(cracks))
