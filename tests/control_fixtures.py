"""Hand-made plans with known geometry for the control tests and benchmark.

Not part of the library: ``tests/test_control_*.py`` import it directly (pytest
puts ``tests/`` on the path) and ``benchmarks/bench_control.py`` adds ``tests/``
to ``sys.path`` as the other benchmarks do.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from doublecover.scenario import CrackNetwork, Scenario, TeamParams
from doublecover.trajectory import Mode, Plan, RobotPath, Segment


def _wiggle(a: Any, b: Any, amp: float, n: int = 80) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    nrm = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    return a + t * d + amp * np.sin(np.pi * t) * nrm


def _seg(mode: Mode, pts: Any, crack: Any = None, edge: int | None = None) -> Segment:
    return Segment(mode, np.asarray(pts, dtype=float), crack, edge)


def _service_run(crack: np.ndarray, n_edges: int, first_edge: int = 0) -> list[Segment]:
    idx = np.linspace(0, len(crack) - 1, n_edges + 1).round().astype(int)
    return [Segment(Mode.SERVICE, crack[[idx[e], idx[e + 1]]], crack=crack[idx[e]:idx[e + 1] + 1],
                    edge=first_edge + e) for e in range(n_edges)]


def example_plan(kind: str = "team") -> Plan:
    """Small hand-made plans with known geometry.

    Parameters
    ----------
    kind : {"straight", "arc", "branch", "crossing", "team"}
        ``straight``: one 1 m crack 3 cm off its straight edge; ``arc``: a
        half circle of curvature ``kappa_max`` (8 1/m) on four 45-degree
        edges; ``branch``: a Y junction (two components, the first of two
        edges); ``crossing``: two robots exploring across each other's
        lane; ``team``: three robots, one of each crack, on a 3 m x 2 m
        site, with transits that cross.

    Returns
    -------
    Plan

    Examples
    --------
    >>> [len(p.segments) for p in example_plan("team").robots]
    [3, 6, 6]
    """
    def plan(w: float, h: float, cracks: list[np.ndarray], paths: list[list[Segment]]) -> Plan:
        sc = Scenario(Scenario.rectangle(w, h), CrackNetwork(tuple(cracks)),
                      team=TeamParams(n_robots=len(paths)), name=f"example-{kind}")
        return Plan("hand", sc, tuple(RobotPath(tuple(p)) for p in paths))

    def straight(o: np.ndarray) -> tuple[list[np.ndarray], list[Segment]]:
        x = np.linspace(0.0, 1.0, 101)
        crack = o + np.column_stack([x, 0.03 * np.sin(2 * np.pi * x)])
        segs = [_seg(Mode.TRANSIT, [o + (-0.3, -0.3), o]),
                _seg(Mode.SERVICE, [o, o + (1.0, 0.0)], crack=crack, edge=0),
                _seg(Mode.TRANSIT, [o + (1.0, 0.0), o + (1.3, 0.3)])]
        return [crack], segs

    def arc(o: np.ndarray, radius: float = 0.125) -> tuple[list[np.ndarray], list[Segment]]:
        ang = np.linspace(np.pi, 0.0, 201)
        crack = o + radius * np.column_stack([np.cos(ang), np.sin(ang)])
        segs = [_seg(Mode.TRANSIT, [o + (-0.7, -0.3), crack[0]]), *_service_run(crack, 4),
                _seg(Mode.TRANSIT, [crack[-1], o + (0.6, -0.3)])]
        return [crack], segs

    def branch(o: np.ndarray) -> tuple[list[np.ndarray], list[Segment]]:
        main = _wiggle(o, o + (0.5, 0.0), 0.02)
        b1 = _wiggle(o + (0.5, 0.0), o + (0.9, 0.3), -0.025)
        b2 = _wiggle(o + (0.5, 0.0), o + (0.9, -0.3), 0.03)
        segs = [_seg(Mode.TRANSIT, [o + (-0.3, -0.3), o]),
                _seg(Mode.SERVICE, [o, o + (0.5, 0.0)], crack=main, edge=0),
                _seg(Mode.SERVICE, [o + (0.5, 0.0), o + (0.9, 0.3)], crack=b1, edge=1),
                _seg(Mode.TRANSIT, [o + (0.9, 0.3), o + (1.2, 0.0), o + (0.9, -0.3)]),
                _seg(Mode.SERVICE, [o + (0.9, -0.3), o + (0.5, 0.0)], crack=b2[::-1], edge=2),
                _seg(Mode.TRANSIT, [o + (0.5, 0.0), o + (0.0, -0.3)])]
        return [main, b1, b2], segs

    if kind == "straight":
        c, s = straight(np.array([0.5, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "arc":
        c, s = arc(np.array([1.0, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "branch":
        c, s = branch(np.array([0.5, 0.5]))
        return plan(2.0, 1.0, c, [s])
    if kind == "crossing":
        crack = np.array([[0.2, 0.2], [0.4, 0.2]])
        return plan(2.0, 2.0, [crack], [[_seg(Mode.EXPLORE, [(0.2, 1.0), (1.8, 1.0)])],
                                        [_seg(Mode.EXPLORE, [(1.0, 0.2), (1.0, 1.8)])]])
    if kind == "team":
        c0, s0 = straight(np.array([0.6, 1.6]))
        c1, s1 = branch(np.array([1.6, 0.8]))
        c2, s2 = arc(np.array([0.9, 0.6]))
        return plan(3.0, 2.0, c0 + c1 + c2, [s0, s1, s2])
    raise ValueError(f"unknown example plan {kind!r} "
                     "(straight, arc, branch, crossing, team)")
