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


def _roles(prob):
    """Edge data of the hole map by role: the left, lower, upper, right cells, crack, transit."""
    sim = prob.graphs.sim
    cells, out = [], {}
    for u, v, k, d in sim.edges(keys=True, data=True):
        if d["kind"] == "cell":
            c = prob.decomposition.cells[d["cell"]].polygon.centroid
            cells.append(((c.x, c.y), (u, v, k)))
        else:
            out[d["kind"]] = (u, v, k)
    cells.sort()
    (left, (lo, up), right) = cells[0][1], sorted(cells[1:3], key=lambda c: c[0][1]), cells[3][1]
    out.update(left=left, lower=lo[1], upper=up[1], right=right)
    return out


def _walk(prob, edges, start):
    """Orient a list of (u, v, key) edges into a walk from ``start``."""
    node, out = start, []
    for u, v, k in edges:
        assert node in (u, v)
        nxt = v if node == u else u
        out.append((node, nxt, k))
        node = nxt
    assert node == start
    return out


def test_fig3_through_the_crack_is_bounded_past_the_saddle_is_not(hole_problem):
    """Paper Fig. 2d / 3: around a hole, go from one side cell to the other through the crack.

    Left cell, lower cell, crack back, upper cell, right cell, transit home:
    every attachment continuous.  Lower cell straight into the upper cell
    meets only at the saddle point: one discontinuity, excess 1/2.
    """
    prob = hole_problem
    r = _roles(prob)
    sim = prob.graphs.sim
    start = min(sim.nodes, key=lambda n: sim.nodes[n]["pos"][0])
    ids = {role: sim[u][v][k]["id"] for role, (u, v, k) in r.items()}
    through = _walk(prob, [r[x] for x in ("left", "lower", "crack", "upper", "right", "transit")],
                    start)
    saddle = _walk(prob, [r[x] for x in ("left", "lower", "upper", "crack", "right", "transit")],
                   start)
    m = MorseModel(prob)
    good, bad = morse_report(prob, through, model=m), morse_report(prob, saddle, model=m)
    assert good.bounded and good.discontinuities == () and good.max_excess == pytest.approx(0.0)
    assert not bad.bounded
    assert bad.discontinuities == ((ids["lower"], ids["upper"]),)
    assert bad.max_excess == pytest.approx(0.5)
    assert good.n_attachments == bad.n_attachments == 4  # five work edges, one transit
    # HCMR picks a Morse-bounded tour on this map.
    from doublecover.routing.hcmr import plan_hcmr

    assert plan_hcmr(prob, np.random.default_rng(0)).info["chosen_morse_bounded"]


def _expected_excess(prob, tour, m):
    """For disc cells: the most discontinuous attachments in one sub-path, over two."""
    sim = prob.graphs.sim
    kinds = [sim[u][v][k]["kind"] for u, v, k in tour]
    ids = [sim[u][v][k]["id"] for u, v, k in tour]
    n = len(tour)
    pairs = [(i, (i + 1) % n) for i in range(n) if "transit" not in (kinds[i], kinds[(i + 1) % n])]
    disc = {i for i, j in pairs if not m.continuous(ids[i], ids[j])}
    if "transit" not in kinds:
        # A cyclic sub-path holds at most n - 1 of the n attachments: leave out a continuous one.
        return len(pairs), 0.5 * (len(disc) - (len(disc) == n))
    worst, run = 0, 0
    start = kinds.index("transit")
    for step in range(1, n + 1):
        i = (start + step) % n
        if kinds[i] == "transit":
            run = 0
        elif (i - 1) % n in disc:
            run += 1
        worst = max(worst, run)
    return len(pairs), 0.5 * worst


@pytest.mark.parametrize("seed", range(8))
def test_excess_counts_discontinuities_on_small_instances(seed):
    """TC - MB of the worst sub-path is half its discontinuities (disc cells, Lemma 1)."""
    prob = small_problem(seed, "uniform")
    if prob is None:
        pytest.skip("instance too large")
    m = MorseModel(prob)
    if any(c.tc != 0.5 for c in m.cells.values()):
        pytest.skip("a manifold cell with holes")
    for t in list(eulerian_circuits(prob.graphs.sim, limit=50)):
        rep = morse_report(prob, t, model=m)
        n_att, excess = _expected_excess(prob, t, m)
        assert rep.n_attachments == n_att
        assert rep.max_excess == pytest.approx(excess, abs=1e-12)
        assert rep.bounded == (excess == 0)
