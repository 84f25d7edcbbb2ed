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
    _assert_continuous_and_priced(split)


def _assert_continuous_and_priced(split, alpha: float = 0.1) -> None:
    """Every robot path is continuous and the reported objective is the plan's."""
    for p in split.robots:
        for a, b in itertools.pairwise(p.segments):
            np.testing.assert_allclose(a.xy[-1], b.xy[0], atol=1e-12)
    total = sum(p.length for p in split.robots)
    makespan = max(p.duration(ROBOT) for p in split.robots)
    assert abs(split.objective - (total + alpha * makespan)) < 1e-6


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


def test_chain_signature_tells_where_points_belong() -> None:
    """The same stream of points, cut into segments elsewhere, signs differently."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    q = np.array([[9.0, 9.0], [9.0, 9.0]])

    def chain(cut: int) -> Chain:
        a = Segment(Mode.EXPLORE, pts[:cut], edge=1)
        b = Segment(Mode.EXPLORE, pts[cut:], edge=1)
        join = Segment(Mode.TRANSIT, q)
        return Chain((a, b), (join, join), (CONNECTION, CONNECTION))

    assert chain(2).signature() != chain(3).signature()
    assert chain(2).signature() == chain(2).signature()


def _descend_reference(cuts, seg_time, gain3, alpha, n):
    """The cut descent as numpy vectors (the code before the kernel)."""
    k = len(cuts)
    cuts = cuts.copy()
    for _ in range(50):
        improved = False
        for j in range(k):
            prev = cuts[j - 1] - (n if j == 0 else 0)
            nxt = cuts[j + 1] if j + 1 < k else cuts[0] + n
            cand = np.arange(prev + 1, nxt)
            if len(cand) <= 1:
                continue
            others = [i for i in range(k) if i not in (j, (j - 1) % k)]
            fixed = 0.0
            if others:
                nx_ = np.append(cuts[1:], cuts[0] + n)
                fixed = float(seg_time(cuts[others], nx_[others]).max())
            t_prev = seg_time(np.full(len(cand), prev), cand)
            t_next = seg_time(cand, np.full(len(cand), nxt))
            obj = -gain3[cand % n] + alpha * np.maximum(np.maximum(t_prev, t_next), fixed)
            cur = int(np.flatnonzero(cand == cuts[j])[0])
            best = int(np.argmin(obj))
            if obj[best] < obj[cur] - 1e-12:
                cuts[j] = cand[best]
                improved = True
                cuts = cuts - (cuts[0] // n) * n
        if not improved:
            break
    return cuts


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 60), k=st.integers(1, 6),
       lattice=st.booleans(), legs=st.booleans())
def test_cut_descent_kernel_moves_as_the_numpy_statement(seed, n, k, lattice, legs) -> None:
    """The numba cut descent ends at the cuts of the numpy statement, bit for bit
    (ties on a lattice, depot legs or none, starts anywhere in [0, n))."""
    from doublecover.routing.split import _descend

    k = min(k, n)
    rng = np.random.default_rng(seed)
    unit = rng.uniform(0, 5, n)
    jt = rng.uniform(0, 2, n)
    gain = rng.uniform(-1, 2, n)
    app, back = (rng.uniform(0, 3, n), rng.uniform(0, 3, n)) if legs else (np.zeros(n),) * 2
    if lattice:
        unit, jt, gain, app, back = (np.round(x) for x in (unit, jt, gain, app, back))
    S = np.concatenate([[0.0], np.cumsum(np.tile(unit, 4))])
    jt3, app3, back3, gain3 = (np.tile(x, 4) for x in (jt, app, back, gain))

    def seg_time(a, b):
        a_, b_ = np.asarray(a) + n, np.asarray(b) + n
        return S[b_ + 1] - S[a_ + 1] - jt3[b_] + app3[a_] + back3[b_]

    start = np.sort(rng.choice(n, size=k, replace=False)).astype(np.int64)
    alpha = float(rng.uniform(0.01, 1.0))
    got = _descend(start, S, jt3, app3, back3, gain3, alpha, n)
    want = _descend_reference(start, seg_time, gain3, alpha, n)
    assert got.tolist() == want.tolist()


def _lane_chain(seed: int, n: int) -> Chain:
    """Vertical lanes (edge ids 0..n-1) and crack edges in a cycle, as the realiser makes them."""
    rng = np.random.default_rng(seed)
    works = []
    for i in range(n):
        x, y0 = float(rng.uniform(0, 4)), float(rng.uniform(0, 1))
        y1 = y0 + float(rng.uniform(0.05, 4.0))
        if rng.random() < 0.25:
            p = np.array([x, y0])
            q = p + rng.uniform(-1, 1, 2)
            works.append(Segment(Mode.SERVICE, np.vstack([p, q]), crack=np.vstack([p, q]), edge=i))
        else:
            xy = np.array([[x, y0], [x, y1]])
            works.append(Segment(Mode.EXPLORE, xy if rng.random() < 0.5 else xy[::-1], edge=i))
    joints = tuple(Segment(Mode.TRANSIT, np.vstack([a.xy[-1], b.xy[0]]))
                   for a, b in zip(works, works[1:] + works[:1], strict=True))
    return Chain(tuple(works), joints, tuple(CONNECTION for _ in range(n)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 30), k=st.integers(1, 5),
       piece=st.sampled_from([0.1, 0.5, 1.0]), polish=st.booleans())
def test_split_inside_lanes_drives_every_lane_once(seed, n, k, piece, polish) -> None:
    """On a chain with lanes cut into pieces, the robots' explore segments tile each
    lane exactly once (pieces a robot drives in a row are one segment again), every
    crack edge is driven once, paths are continuous and the objective is the plan's."""
    from doublecover.routing.chain import join_pieces

    chain = _lane_chain(seed, n)
    fine = chain.subdivided(piece)
    assert all(w.length <= piece + 1e-12 for w in fine.works if w.mode is Mode.EXPLORE)
    # Joined again, the pieces are the chain's works, bit for bit.
    whole, joints, _ = join_pieces(fine.works, fine.joints[:-1], fine.joint_kinds[:-1])
    assert [w.xy.tolist() for w in whole] == [w.xy.tolist() for w in chain.works]
    assert [j.xy.tolist() for j in joints] == [j.xy.tolist() for j in chain.joints[:-1]]
    assert int(fine.piece_joints().sum()) == len(fine) - len(chain)
    split = split_chain(fine, n_robots=k, robot=ROBOT, alpha=0.1, polish=polish)
    segs = [s for p in split.robots for s in p.segments]
    for i, w in enumerate(chain.works):
        mine = [s for s in segs if s.edge == i and s.mode is w.mode]
        if w.mode is Mode.SERVICE:
            assert len(mine) == 1
            continue
        lo, hi = sorted(w.xy[:, 1])
        spans = sorted(sorted(s.xy[:, 1]) for s in mine)
        assert all(s.xy[0, 0] == s.xy[1, 0] == w.xy[0, 0] for s in mine)
        assert spans[0][0] == lo and spans[-1][1] == hi
        for (_, b), (a, _) in itertools.pairwise(spans):
            assert a == b  # contiguous, no overlap
        # Pieces in a row are joined: a run per robot, one more where a path wraps around.
        assert len(mine) <= k + 1
    _assert_continuous_and_priced(split)


def test_cutting_inside_lanes_balances_an_odd_number_of_lanes() -> None:
    """Five 2 m lanes, two robots: cut only at joints one robot drives three lanes;
    with 0.5 m pieces the longer share is half a lane shorter, at no extra length."""
    works = tuple(Segment(Mode.EXPLORE, np.array([[0.4 * i, 0.0], [0.4 * i, 2.0]])[::(-1) ** i],
                          edge=i) for i in range(5))
    joints = tuple(Segment(Mode.TRANSIT, np.vstack([a.xy[-1], b.xy[0]]))
                   for a, b in zip(works, works[1:] + works[:1], strict=True))
    chain = Chain(works, joints, (HOP,) * 5)
    whole = split_chain(chain, n_robots=2, robot=ROBOT, alpha=1.0)
    fine = split_chain(chain.subdivided(0.5), n_robots=2, robot=ROBOT, alpha=1.0)
    span = [max(p.duration(ROBOT) for p in s.robots) for s in (whole, fine)]
    assert span[1] < span[0] - 0.5 * 2.0 / ROBOT.v_e + 1e-6
    assert fine.objective < whole.objective


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 30), k=st.integers(2, 5),
       piece=st.sampled_from([0.1, 0.5, 1.0]))
def test_cutting_inside_lanes_is_never_dearer_than_whole_lanes(seed, n, k, piece) -> None:
    """The search on a chain with lanes in pieces starts from the whole-lane optimum:
    without the polish (which reorders after the cut) its objective is never higher."""
    chain = _lane_chain(seed, n)
    whole = split_chain(chain, n_robots=k, robot=ROBOT, alpha=0.1)
    fine = split_chain(chain.subdivided(piece), n_robots=k, robot=ROBOT, alpha=0.1)
    assert fine.objective <= whole.objective + 1e-9
