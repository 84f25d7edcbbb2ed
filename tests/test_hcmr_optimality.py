"""Acceptance: HCMR's best tour is optimal under a fixed sweep direction, checked exhaustively.

Small instances (G_sim <= 14 edges, both crack distributions, hundreds of
seeds): every Eulerian circuit is enumerated and realised (single robot,
the batch coster, equal to ``allocate`` with N = 1 by ``test_hcmr.py``);
HCMR's plan must reach the minimum.  The paper's theorem is under test:
instances where it does not are kept in
``tests/fixtures/hcmr/counterexamples.json`` (regenerate with
``python benchmarks/bench_hcmr.py optimality``) and run as strict xfails,
so that a change that fixes one shows up as an XPASS.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from doublecover.pipeline import prepare
from doublecover.routing import Conditions
from doublecover.routing.hcmr import TourCoster, plan_hcmr
from doublecover.routing.tours import eulerian_circuits
from doublecover.scenario import Scenario
from hcmr_instances import orbit, small_problem

FIXTURE = Path(__file__).parent / "fixtures" / "hcmr" / "counterexamples.json"
DATA = json.loads(FIXTURE.read_text())
KNOWN = {(c["distribution"], c["seed"]): c for c in DATA["counterexamples"]}
REL_TOL = DATA["rel_tol"]


def _gap(prob) -> tuple[float, float, float]:
    # The theorem is about tours under a fixed realisation: no polish reordering.
    prob = dataclasses.replace(prob, conditions=Conditions(polish=False))
    tours = [t for c in eulerian_circuits(prob.graphs.sim) for t in orbit(c)]
    single = TourCoster(prob).evaluate(tours)["single"]
    res = plan_hcmr(prob, np.random.default_rng(0), merge_cells=False,
                    include_scc_tour=False)  # the regulated set only: Theorem 1
    hcmr = float(sum(r.length for r in res.robots))
    opt = float(single.min())
    return hcmr, opt, (hcmr - opt) / opt


def _cases():
    out = []
    for dist in ("uniform", "gaussian"):
        for seed in range(DATA["seeds"]):
            if (dist, seed) in KNOWN:
                c = KNOWN[(dist, seed)]
                out.append(pytest.param(dist, seed, id=f"{dist}-{seed}", marks=pytest.mark.xfail(
                    strict=True, reason=f"known counterexample, gap {c['gap']:.2%}")))
            else:
                out.append(pytest.param(dist, seed, id=f"{dist}-{seed}"))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("dist", "seed"), _cases())
def test_hcmr_is_optimal(dist, seed):
    if (dist, seed) in KNOWN:
        # Counterexamples run from their saved scenario, independent of the generator.
        prob = prepare(Scenario.from_dict(KNOWN[(dist, seed)]["scenario"])).problem
    else:
        prob = small_problem(seed, dist)
        if prob is None:
            pytest.skip("instance invalid or G_sim has more than 14 edges")
    hcmr, opt, gap = _gap(prob)
    assert hcmr >= opt * (1 - 1e-9)  # nothing beats the exhaustive minimum
    assert gap <= REL_TOL, f"HCMR {hcmr:.4f} m vs optimum {opt:.4f} m (gap {gap:.2%})"


@pytest.mark.parametrize("key", sorted(KNOWN)[:3], ids=lambda k: f"{k[0]}-{k[1]}")
def test_counterexample_fixture_reproduces(key):
    """The saved gap is what the current code measures (fast, not slow)."""
    c = KNOWN[key]
    prob = prepare(Scenario.from_dict(c["scenario"])).problem
    _, opt, gap = _gap(prob)
    assert opt == pytest.approx(c["optimum_length_m"], rel=1e-9)
    assert gap == pytest.approx(c["gap"], rel=1e-6, abs=1e-9)
