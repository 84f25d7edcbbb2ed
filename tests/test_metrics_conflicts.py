"""metrics: conflicts, filling and sensor coverage; the fast versions equal the direct ones."""

from __future__ import annotations

import itertools

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiLineString

import doublecover.metrics as metrics
from doublecover.metrics import (
    CRACK_SAMPLE_STEP,
    conflicts,
    count_crossings,
    filling_coverage,
    sensor_coverage,
)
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


def _filling_against_the_whole_path(robots, cracks, tol):
    """Every crack sample tested against the whole service path as one geometry."""
    service = [s.xy for p in robots for s in p.segments if s.mode is Mode.SERVICE]
    target = MultiLineString(service)
    total = hit = 0.0
    for line in cracks.geoms:
        xy = shapely.get_coordinates(shapely.segmentize(line, CRACK_SAMPLE_STEP))
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        w = np.zeros(len(xy))
        w[:-1] += seg / 2
        w[1:] += seg / 2
        total += w.sum()
        hit += w[shapely.dwithin(shapely.points(xy), target, tol * (1 + 1e-9))].sum()
    return hit / total


@settings(max_examples=100, deadline=None)
@given(robots=teams(), cracks=st.lists(small_polylines(4), min_size=1, max_size=4),
       tol=st.sampled_from([0.0, 0.02, 0.15, 0.5]))
def test_filling_coverage_equals_the_test_against_the_whole_path(robots, cracks, tol):
    geom = MultiLineString([c for c in cracks])
    has_service = any(s.mode is Mode.SERVICE for p in robots for s in p.segments)
    got = filling_coverage(robots, geom, tol)
    assert 0.0 <= got <= 1.0
    if has_service:
        assert got == _filling_against_the_whole_path(robots, geom, tol)
    else:
        assert got == 0.0


@settings(max_examples=60, deadline=None)
@given(service=st.lists(small_polylines(6), min_size=1, max_size=3),
       noise=st.sampled_from([0.0, 0.3, 0.9, 1.02, 2.0]), tol=st.sampled_from([0.01, 0.05, 0.2]),
       seed=st.integers(0, 2**16))
def test_filling_coverage_certified_segments_answer_as_every_sample(service, noise, tol, seed):
    """Cracks running along the service path within about ``noise * tol`` of it: most crack
    segments are certified without testing their samples, and the answer is unchanged,
    exactly, also where part of a crack strays beyond ``tol``."""
    rng = np.random.default_rng(seed)
    robots = (RobotPath(tuple(Segment(Mode.SERVICE, xy) for xy in service)),)
    cracks = []
    for xy in service:
        dense = shapely.get_coordinates(shapely.segmentize(shapely.linestrings(xy), 0.01))
        cracks.append(dense + rng.normal(0.0, noise * tol / 2, dense.shape))
    geom = MultiLineString(cracks)
    assert filling_coverage(robots, geom, tol) == _filling_against_the_whole_path(robots, geom, tol)


@settings(max_examples=60, deadline=None)
@given(robots=teams(), r=st.sampled_from([0.05, 0.2, 0.6]), chunk=st.integers(1, 5))
def test_sensor_coverage_in_pieces_is_the_whole_paths_area(robots, r, chunk):
    """Large plans buffer their paths in pieces of ``COVERAGE_CHUNK`` segments: the covered
    area is the whole paths' but for the polygonal arcs where the pieces meet."""
    if not any(p.segments for p in robots):
        return
    site = shapely.box(-1.0, -1.0, 2.0, 2.0)
    whole = sensor_coverage(robots, site, r)
    old = metrics.COVERAGE_CHUNK_ABOVE, metrics.COVERAGE_CHUNK
    metrics.COVERAGE_CHUNK_ABOVE, metrics.COVERAGE_CHUNK = 0, chunk
    try:
        pieces = sensor_coverage(robots, site, r)
    finally:
        metrics.COVERAGE_CHUNK_ABOVE, metrics.COVERAGE_CHUNK = old
    # The arcs are inscribed polygons of 16 segments a quarter: at a cut they can
    # differ from the whole path's by a sliver under r^2 (1 - cos(pi / 32)) each.
    assert abs(pieces - whole) <= 1e-2 * r * r / site.area * sum(len(p.xy()) for p in robots)
