"""Small double-coverage instances for the exhaustive HCMR tests.

A few short cracks (uniform or Gaussian around the centre) in a small
workspace with the paper's robot, so that G_sim has at most ~14 edges and
all its Eulerian circuits can be enumerated.
"""

from __future__ import annotations

import numpy as np

from doublecover.errors import DoubleCoverError
from doublecover.pipeline import prepare
from doublecover.routing import PlanningProblem
from doublecover.scenario import CrackNetwork, Scenario, TeamParams

MAX_EDGES = 14


def small_scenario(seed: int, distribution: str) -> Scenario:
    """A random small scenario: 1-3 short cracks in a ~1.5 m x 1.2 m workspace."""
    rng = np.random.default_rng(seed)
    w, h = float(rng.uniform(1.0, 1.8)), float(rng.uniform(0.8, 1.4))
    polys = []
    for _ in range(int(rng.integers(1, 4))):
        if distribution == "uniform":
            p0 = rng.uniform([0.1, 0.1], [w - 0.1, h - 0.1])
        else:
            p0 = rng.normal([w / 2, h / 2], [0.15 * w, 0.15 * h])
        pts = [p0]
        ang = rng.uniform(0, 2 * np.pi)
        for _ in range(int(rng.integers(1, 4))):
            ang += rng.normal(0, 0.5)
            step = rng.uniform(0.1, 0.3)
            pts.append(pts[-1] + step * np.array([np.cos(ang), np.sin(ang)]))
        xy = np.clip(np.array(pts), [0.02, 0.02], [w - 0.02, h - 0.02])
        if np.linalg.norm(np.diff(xy, axis=0), axis=1).min() > 1e-3:
            polys.append(xy)
    if not polys:
        polys = [np.array([[w / 3, h / 2], [w / 2, h / 2]])]
    return Scenario(workspace=Scenario.rectangle(w, h), cracks=CrackNetwork(tuple(polys)),
                    team=TeamParams(n_robots=1), name=f"small-{distribution}-{seed}")


def small_problem(seed: int, distribution: str, *, max_edges: int = MAX_EDGES
                  ) -> PlanningProblem | None:
    """The prepared problem of :func:`small_scenario`, or None if invalid or too big."""
    try:
        prob = prepare(small_scenario(seed, distribution)).problem
    except DoubleCoverError:
        return None
    if prob.graphs.sim.number_of_edges() > max_edges:
        return None
    return prob


def orbit(tour: list[tuple[int, int, int]]) -> list[list[tuple[int, int, int]]]:
    """Every rotation of a circuit in both directions.

    The realiser's variant choice ignores the hop lengths inside cells, so
    its realised length can depend (by ~0.01 %) on where a circuit starts
    and which way it runs; the exhaustive minimum is taken over the whole
    orbit so that it is a true lower bound for any tour HCMR can return.
    """
    rev = [(v, u, k) for u, v, k in reversed(tour)]
    return [t[i:] + t[:i] for t in (tour, rev) for i in range(len(t))]
