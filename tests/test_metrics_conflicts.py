"""metrics.conflicts: the STRtree-filtered count equals the count over every pair of pieces."""

from __future__ import annotations

import itertools

from hypothesis import given, settings
from hypothesis import strategies as st

from doublecover.metrics import conflicts, count_crossings
from doublecover.trajectory import Mode, RobotPath, Segment
from strategies import small_polylines

# Waits stand at one point: they cross nothing and cannot be drawn as polylines.
MODES = [m for m in Mode if m is not Mode.WAIT]


def _every_pair(robots, modes):
    def parts(p):
        if modes is None:
            return [p.xy()] if p.segments else []
        return [s.xy for s in p.segments if s.mode in modes]

    pieces = [parts(p) for p in robots]
    return sum(count_crossings(a, b) for i, j in itertools.combinations(range(len(robots)), 2)
               for a in pieces[i] for b in pieces[j])


@st.composite
def teams(draw):
    robots = []
    for _ in range(draw(st.integers(1, 4))):
        segs, last = [], None
        for xy in draw(st.lists(small_polylines(5), max_size=4)):
            if last is not None:
                xy = xy - xy[0] + last  # segments of a robot join end to start
            segs.append(Segment(draw(st.sampled_from(MODES)), xy))
            last = xy[-1]
        robots.append(RobotPath(tuple(segs)))
    return tuple(robots)


@settings(max_examples=150, deadline=None)
@given(robots=teams(), modes=st.sampled_from([None, (Mode.EXPLORE,), tuple(MODES),
                                              (Mode.SERVICE, Mode.TRANSIT)]))
def test_conflicts_equal_the_count_over_every_pair(robots, modes):
    assert conflicts(robots, modes=modes) == _every_pair(robots, modes)
