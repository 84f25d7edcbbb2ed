"""Morse boundedness checker: the operational reading of paper Lemma 1."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from doublecover.pipeline import prepare
from doublecover.routing.hcmr import TourCoster
from doublecover.routing.morse import MorseModel, morse_report
from doublecover.routing.tours import eulerian_circuits
from doublecover.scenario import CrackNetwork, Scenario
from hcmr_instances import small_problem


@pytest.fixture(scope="module")
def hole_problem():
    """One short crack in the middle: cells left, above, below, right of its dilation."""
    sc = Scenario(workspace=box(0, 0, 2.0, 1.5),
                  cracks=CrackNetwork((np.array([[0.8, 0.75], [1.2, 0.75]]),)))
    return prepare(sc).problem


def test_cells_are_discs(hole_problem):
    m = MorseModel(hole_problem)
    assert all(c.tc == 0.5 for c in m.cells.values())


def test_saddle_point_attachment_is_discontinuous(hole_problem):
    """Two cells that only meet at the split point (paper Fig. 2d) are not glued."""
    prob = hole_problem
    sim = prob.graphs.sim
    m = MorseModel(prob)
    dec = prob.decomposition
    cells = {d["cell"]: d["id"] for _, _, d in sim.edges(data=True) if d["kind"] == "cell"}
    # The two cells right of the split vertex share their left Reeb vertex.
    by_left: dict[int, list[int]] = {}
    for c in dec.cells:
        by_left.setdefault(c.left, []).append(c.id)
    pair = next(v for v in by_left.values() if len(v) == 2)
    a, b = (cells[c] for c in pair)
    assert not m.continuous(a, b)
    # The left cell borders both: continuous.
    left = next(c.id for c in dec.cells if c.right == dec.cells[pair[0]].left)
    assert m.continuous(cells[left], a) and m.continuous(cells[left], b)


def test_report_formula_and_symmetry(hole_problem):
    prob = hole_problem
    m = MorseModel(prob)
    coster = TourCoster(prob)
    tours = list(eulerian_circuits(prob.graphs.sim))
    ev = coster.evaluate(tours)
    reps = [morse_report(prob, t, model=m, connection_length=c)
            for t, c in zip(tours, ev["connection"], strict=True)]
    for t, rep in zip(tours, reps, strict=True):
        # Disc cells: TC - MB over the worst interval = (#discontinuities in it) / 2.
        assert rep.bounded == (not rep.discontinuities)
        if rep.discontinuities:
            assert rep.max_excess >= 0.5
        rev = [(v, u, k) for u, v, k in reversed(t)]
        assert morse_report(prob, rev, model=m).bounded == rep.bounded
    assert any(r.bounded for r in reps)
    # On this map the geometry agrees with the theory: bounded tours connect less.
    bounded = [r.connection_length for r in reps if r.bounded]
    unbounded = [r.connection_length for r in reps if not r.bounded]
    if unbounded:
        assert min(bounded) <= min(unbounded)


@pytest.mark.parametrize("seed", range(8))
def test_reports_on_small_instances(seed):
    prob = small_problem(seed, "uniform")
    if prob is None:
        pytest.skip("instance too large")
    m = MorseModel(prob)
    for t in list(eulerian_circuits(prob.graphs.sim, limit=50)):
        rep = morse_report(prob, t, model=m)
        assert rep.n_attachments >= 0
        assert rep.bounded == (rep.max_excess <= 1e-12)
