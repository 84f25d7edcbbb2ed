"""The balanced split partitions the tour, keeps paths continuous and balances time."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from doublecover.routing.realise import CONNECTION, HOP, Chain
from doublecover.routing.split import _best_cuts, split_chain
from doublecover.scenario import RobotParams
from doublecover.trajectory import Mode, Segment

ROBOT = RobotParams()


def random_chain(seed: int, n: int) -> Chain:
    rng = np.random.default_rng(seed)
    works = []
    for _ in range(n):
        p = rng.uniform(0, 4, 2)
        q = p + rng.uniform(-1, 1, 2)
        mode = Mode.SERVICE if rng.random() < 0.3 else Mode.EXPLORE
        works.append(Segment(mode, np.vstack([p, q]),
                             crack=np.vstack([p, q]) if mode is Mode.SERVICE else None))
    joints = tuple(Segment(Mode.TRANSIT, np.vstack([a.xy[-1], b.xy[0]]))
                   for a, b in zip(works, works[1:] + works[:1], strict=True))
    kinds = tuple(CONNECTION if rng.random() < 0.5 else HOP for _ in range(n))
    return Chain(tuple(works), joints, kinds)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40), k=st.integers(1, 6))
def test_split_partitions_the_tour(seed: int, n: int, k: int) -> None:
    chain = random_chain(seed, n)
    split = split_chain(chain, n_robots=k, robot=ROBOT, alpha=0.1)
    assert len(split.robots) == k
    ids = {id(w): i for i, w in enumerate(chain.works)}
    seen = [ids[id(s)] for p in split.robots for s in p.segments if id(s) in ids]
    # Every work segment exactly once ...
    assert sorted(seen) == list(range(n))
    # ... and each robot's works are a contiguous run of the cycle.
    for p in split.robots:
        run = [ids[id(s)] for s in p.segments if id(s) in ids]
        for a, b in itertools.pairwise(run):
            assert b == (a + 1) % n
    # Paths are continuous.
    for p in split.robots:
        for a, b in itertools.pairwise(p.segments):
            np.testing.assert_allclose(a.xy[-1], b.xy[0], atol=1e-12)
    # The reported objective is the plan's.
    total = sum(p.length for p in split.robots)
    makespan = max(p.duration(ROBOT) for p in split.robots)
    assert abs(split.objective - (total + 0.1 * makespan)) < 1e-6


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(4, 40), k=st.integers(2, 4))
def test_split_beats_the_naive_equal_time_split(seed: int, n: int, k: int) -> None:
    chain = random_chain(seed, n)
    wt, jt = chain.durations(ROBOT)
    unit = wt + jt
    total_len = chain.length
    jl = np.array([j.length for j in chain.joints])
    # Naive: cut where cumulative time first passes j/k of the total.
    cum = np.cumsum(unit)
    naive = sorted({int(np.searchsorted(cum, unit.sum() * j / k)) % n for j in range(k)})
    # Long segments can make naive cuts coincide: the naive split then uses
    # fewer robots, which no k-cut split needs to lose to (an extra cut drops
    # one more joint and splits a part), so the comparison holds all the same.
    assert 1 <= len(naive) <= k

    def objective(cuts: list[int]) -> float:
        times = []
        for j, a in enumerate(cuts):
            b = cuts[j + 1] if j + 1 < len(cuts) else cuts[0] + n
            times.append(sum(wt[i % n] for i in range(a + 1, b + 1))
                         + sum(jt[i % n] for i in range(a + 1, b)))
        return total_len - float(jl[cuts].sum()) + 0.1 * max(times)

    ours = _best_cuts(wt, jt, np.array([w.length for w in chain.works]), jl, k=k, alpha=0.1)
    assert objective(ours) <= objective(naive) + 1e-9


def test_split_is_near_optimal_on_small_chains() -> None:
    """Against brute force over all cut sets: the local search is a heuristic,
    so allow a small gap but require the optimum on most instances."""
    rng = np.random.default_rng(0)
    gaps = []
    for _ in range(150):
        n = int(rng.integers(3, 10))
        k = int(rng.integers(2, min(4, n) + 1))
        wt = rng.uniform(1, 20, n)
        jt = rng.uniform(0, 5, n) * (rng.random(n) < 0.6)
        wl, jl = wt * 0.1, jt * 0.1
        total = wl.sum() + jl.sum()

        def obj(c, n=n, k=k, wt=wt, jt=jt, jl=jl, total=total) -> float:
            c = sorted(c)
            times = []
            for j in range(k):
                a, b = c[j], (c[j + 1] if j + 1 < k else c[0] + n)
                times.append(sum(wt[i % n] for i in range(a + 1, b + 1))
                             + sum(jt[i % n] for i in range(a + 1, b)))
            return total - sum(jl[x] for x in c) + 0.1 * max(times)

        best = min(obj(c) for c in itertools.combinations(range(n), k))
        got = obj(_best_cuts(wt, jt, wl, jl, k=k, alpha=0.1))
        gaps.append((got - best) / best)
    gaps_arr = np.array(gaps)
    assert gaps_arr.min() >= -1e-12  # never better than the optimum: the brute force is right
    assert (gaps_arr <= 1e-9).mean() >= 0.97
    assert gaps_arr.max() <= 0.05


def test_single_robot_drops_the_longest_joint() -> None:
    chain = random_chain(3, 12)
    split = split_chain(chain, n_robots=1, robot=ROBOT, alpha=0.0)
    jl = [j.length for j in chain.joints]
    assert split.cuts == (int(np.argmax(jl)),)
    assert abs(split.robots[0].length - (chain.length - max(jl))) < 1e-9


def test_more_robots_than_work_leaves_robots_idle() -> None:
    chain = random_chain(5, 2)
    split = split_chain(chain, n_robots=4, robot=ROBOT, alpha=0.1)
    assert sum(1 for p in split.robots if p.segments) == 2
    assert sum(1 for p in split.robots if not p.segments) == 2


def test_start_positions_get_an_approach() -> None:
    chain = random_chain(7, 10)
    starts = np.array([[0.0, 0.0], [4.0, 4.0]])
    split = split_chain(chain, n_robots=2, robot=ROBOT, alpha=0.1, start_positions=starts)
    for p, s in zip(split.robots, starts, strict=True):
        np.testing.assert_allclose(p.segments[0].xy[0], s)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 30), which=st.integers(0, 2))
def test_chain_signature_is_its_content(seed: int, n: int, which: int) -> None:
    """Equal chains sign alike (the split memo of ``allocate`` relies on it); a moved
    point, another edge id or another joint kind signs differently."""
    a, b = random_chain(seed, n), random_chain(seed, n)
    assert a is not b and a.signature() == b.signature()
    k = seed % n
    w = a.works[k]
    if which == 0:
        xy = w.xy.copy()
        xy[-1, 0] += 1e-9
        changed = Segment(w.mode, xy, crack=w.crack, edge=w.edge)
        c = Chain(a.works[:k] + (changed,) + a.works[k + 1:], a.joints, a.joint_kinds)
    elif which == 1:
        changed = Segment(w.mode, w.xy, crack=w.crack, edge=(w.edge or 0) + 1)
        c = Chain(a.works[:k] + (changed,) + a.works[k + 1:], a.joints, a.joint_kinds)
    else:
        kinds = list(a.joint_kinds)
        kinds[k] = HOP if kinds[k] == CONNECTION else CONNECTION
        c = Chain(a.works, a.joints, tuple(kinds))
    assert c.signature() != a.signature()
