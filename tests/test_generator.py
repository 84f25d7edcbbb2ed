"""The synthetic crack generator: determinism, containment, curvature, statistics."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from doublecover.cracks.generator import DATASET_SIGMA, generate_crack_network, target_length
from doublecover.cracks.graph import build_crack_graph
from doublecover.errors import InvalidScenarioError

WS = box(0.0, 0.0, 4.7, 4.5)


def _turning_curvature(xy: np.ndarray) -> np.ndarray:
    d = np.diff(xy, axis=0)
    h = np.hypot(d[:, 0], d[:, 1])
    ang = np.abs(np.angle(np.exp(1j * np.diff(np.arctan2(d[:, 1], d[:, 0])))))
    return ang / np.minimum(h[1:], h[:-1])


@pytest.mark.parametrize("dist", ["uniform", "gaussian"])
def test_deterministic_inside_and_smooth(dist: str) -> None:
    a = generate_crack_network(WS, density=90, distribution=dist, rng=3)
    b = generate_crack_network(WS, density=90, distribution=dist, rng=3)
    c = generate_crack_network(WS, density=90, distribution=dist, rng=4)
    assert len(a.polylines) == len(b.polylines)
    assert all(np.array_equal(p, q) for p, q in zip(a.polylines, b.polylines, strict=True))
    assert not all(np.array_equal(p, q) for p, q in zip(a.polylines, c.polylines, strict=False))
    inner = WS.buffer(-0.049)
    for pl in a.polylines:
        assert shapely.contains_xy(inner, pl[:, 0], pl[:, 1]).all()
        if len(pl) > 2:
            assert _turning_curvature(pl).max() <= 8.0
    g = build_crack_graph(a, a=0.069, kappa_max=8.0)
    assert not g.curvature_violations


def test_length_monotone_in_density_and_scales() -> None:
    lengths = [generate_crack_network(WS, density=d, distribution="uniform", rng=0).length
               for d in (10, 35, 50, 80, 100, 130)]
    assert all(x < y for x, y in zip(lengths, lengths[1:], strict=False))
    assert lengths[-2] == pytest.approx(target_length(WS, 100, "uniform"))
    small = box(0, 0, 2.35, 2.25)
    net = generate_crack_network(small, density=100, distribution="gaussian", rng=1)
    assert net.length == pytest.approx(target_length(WS, 100, "gaussian") / 2, rel=1e-6)


def test_general_polygon_and_kappa() -> None:
    ws = Polygon([(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)])
    net = generate_crack_network(ws, density=80, distribution="uniform", rng=5, kappa_max=3.0)
    inner = ws.buffer(-0.019)
    for pl in net.polylines:
        assert shapely.contains_xy(inner, pl[:, 0], pl[:, 1]).all()
        if len(pl) > 2:
            assert _turning_curvature(pl).max() <= 3.0


def test_bad_arguments() -> None:
    for kw in ({"density": -1}, {"density": float("nan")}, {"distribution": "poisson"},
               {"sigma": 0.0}, {"kappa_max": 0.0}):
        args = {"density": 50, "distribution": "uniform", "rng": 0} | kw
        with pytest.raises(InvalidScenarioError):
            generate_crack_network(WS, **args)  # type: ignore[arg-type]


def _stats(dist: str, density: float, sigma: float | None, seeds: range) -> dict[str, float]:
    rows = []
    for s in seeds:
        net = generate_crack_network(WS, density=density, distribution=dist, rng=s, sigma=sigma)
        g = build_crack_graph(net, a=0.069, kappa_max=8.0)
        h = nx.MultiGraph()
        h.add_edges_from((e.u, e.v) for e in g.edges)
        deg = g.degrees()
        pts = np.vstack(g.branches)
        rows.append((net.length, nx.number_connected_components(h), len(g.junctions()),
                     sum(1 for i in g.endpoints if deg[i] == 1), pts[:, 0].std() / 4.7))
    m = np.mean(rows, axis=0)
    return dict(zip(("length", "components", "junctions", "ends", "spread"), m, strict=True))


# Real-map means per label (module docstring of doublecover.cracks.generator).
REAL = {
    ("uniform", 65): dict(length=6.66, components=2.2, junctions=2.5, ends=7.2, spread=0.23),
    ("uniform", 100): dict(length=14.97, components=7.8, junctions=3.2, ends=19.0, spread=0.23),
    ("gaussian", 65): dict(length=5.09, components=1.7, junctions=5.7, ends=7.7, spread=0.07),
    ("gaussian", 100): dict(length=8.90, components=1.5, junctions=22.3, ends=14.5, spread=0.07),
}


@pytest.mark.parametrize(("dist", "density"), sorted(REAL))
def test_statistics_match_real_maps(dist: str, density: int) -> None:
    got = _stats(dist, density, DATASET_SIGMA[10] if dist == "gaussian" else None, range(6))
    real = REAL[(dist, density)]
    assert got["length"] == pytest.approx(real["length"], rel=0.01)
    # Bands: the generator is a statistical model, not a copy of the maps.
    assert real["ends"] / 1.6 <= got["ends"] <= real["ends"] * 1.6
    assert real["components"] / 2.5 <= got["components"] <= real["components"] * 2.5
    assert real["junctions"] / 2.5 - 1 <= got["junctions"] <= real["junctions"] * 2.5 + 1
    assert real["spread"] / 2 <= got["spread"] <= real["spread"] * 2


@pytest.mark.parametrize("seed", range(4))
def test_gaussian_cracks_on_an_l_shaped_site_whose_middle_is_outside(seed: int) -> None:
    """The middle of an L's bounds lies in its notch: a narrow Gaussian centred there
    placed no seed ('could not place a crack seed', 9 of 198 fuzz maps); it is now
    centred at the nearest point of the site, and every crack lies inside it."""
    site = box(0, 0, 6, 6).difference(box(2, 2, 6, 6))
    net = generate_crack_network(site, density=60, distribution="gaussian", rng=seed,
                                 sigma=0.02)
    assert net.polylines
    grown = site.buffer(1e-9)
    assert all(shapely.contains_xy(grown, p[:, 0], p[:, 1]).all() for p in net.polylines)
