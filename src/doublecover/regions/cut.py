"""Cutting a large site into regions balanced on nominal work (see :mod:`doublecover.regions`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Polygon, box

from doublecover.errors import InvalidScenarioError
from doublecover.pipeline import to_planning_frame
from doublecover.routing.baselines import MIN_PIECE, clip_cracks
from doublecover.scenario import CrackNetwork, RobotParams, Scenario

#: Default nominal work per region [s] (``region_work``) on large sites: about one
#: paper-sized tile at density 100 (~800 s: 15 m of cracks, 21 m^2); HCMR plans
#: it in ~1 s.
REGION_WORK_S = 800.0
#: Default work per region [s] on sites of less than :data:`COMPACT_SITE_WORK_S`:
#: twice as large, for each border costs length.  On the 9 x 9 mosaic (N = 3,
#: 2026-12-22) HCMR's plan in 1,600 s regions is 0.2 % shorter than the site
#: planned whole, in 800 s regions 3.5 % longer, for 1.3x the planning time
#: (6.7 s against 5.2 s; whole 21 s).  On the 1,000x site they would cost 1.25x
#: the CPU, hence the smaller regions there.
COMPACT_REGION_WORK_S = 1600.0
#: Sites with less work than this [s] (about 50 paper tiles) get
#: :data:`COMPACT_REGION_WORK_S` regions by default.
COMPACT_SITE_WORK_S = 40_000.0
#: ``auto`` cuts only sites of at least this many regions' work (~2,400 s): every
#: map of the paper's size (the densest shared map ~800 s) is planned whole.
AUTO_MIN_REGIONS = 3.0
#: A cut line may miss the balanced one by this share of one region's work
#: when that lets it cross fewer cracks.
BALANCE_WINDOW = 0.05
#: Candidate cut lines per leaf of the cell being cut (at least 400, at most
#: :data:`MAX_CANDIDATES`).
CANDIDATES_PER_LEAF = 40
MAX_CANDIDATES = 40_000
#: Cut lines lie on whole millimetres (decimals of a metre).
CUT_DECIMALS = 3
#: Least crack length [m] a cut must leave on each side (ten times the shortest
#: piece :func:`~doublecover.routing.baselines.clip_cracks` keeps).
MIN_SIDE_CRACK_M = 10 * MIN_PIECE


def nominal_work(area: float | np.ndarray, crack_length: float | np.ndarray,
                 robot: RobotParams) -> np.ndarray:
    """Nominal work of a piece of site [s] (module docstring).

    >>> float(nominal_work(21.15, 14.97, RobotParams()).round(1))
    797.4
    """
    a = np.asarray(area, dtype=float)
    length = np.asarray(crack_length, dtype=float)
    band = 2.0 * robot.r
    return length / robot.v_s + np.maximum(0.0, a - band * length) / (band * robot.v_e)


@dataclass(frozen=True)
class Region:
    """One region of a cut site.

    Attributes
    ----------
    polygon : shapely.Polygon
        The region in world coordinates [m]; the regions tile W.
    cracks : tuple of (K, 2) float arrays [m]
        The crack pieces inside it.
    work : float
        Nominal work estimate [s].
    robots : int
        Robots that plan it together (>= 1).
    group : int
        Regions of one group (consecutive, one robot each when there are
        several) are driven in order by the same robot.
    """

    polygon: Polygon
    cracks: tuple[np.ndarray, ...]
    work: float
    robots: int = 1
    group: int = 0


@dataclass(frozen=True)
class _Segments:
    """Crack segments in the planning frame: ends (M, 2, 2) [m] and lengths (M,) [m]."""

    ends: np.ndarray
    length: np.ndarray

    def split(self, axis: int, c: float) -> tuple[_Segments, _Segments]:
        """The segments below and above the line ``x[axis] = c``, crossing ones cut there."""
        s0, s1 = self.ends[:, 0, axis], self.ends[:, 1, axis]
        lo = np.minimum(s0, s1) < c
        hi = np.maximum(s0, s1) > c
        cross = lo & hi
        t = (c - s0[cross]) / (s1[cross] - s0[cross])
        at = self.ends[cross, 0] + t[:, None] * (self.ends[cross, 1] - self.ends[cross, 0])
        first = np.stack([self.ends[cross, 0], at], axis=1)
        second = np.stack([at, self.ends[cross, 1]], axis=1)
        below = s0[cross] < c
        parts_lo = np.where(below[:, None, None], first, second)
        parts_hi = np.where(below[:, None, None], second, first)
        keep_lo, keep_hi = lo & ~cross, ~lo & ~cross
        return (_Segments.of(np.concatenate([self.ends[keep_lo], parts_lo])),
                _Segments.of(np.concatenate([self.ends[keep_hi], parts_hi])))

    @staticmethod
    def of(ends: np.ndarray) -> _Segments:
        return _Segments(ends, np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1))

    def length_below(self, axis: int, cand: np.ndarray) -> np.ndarray:
        """Crack length below each line ``x[axis] = c`` of ``cand``, exactly [m].

        A segment spanning ``[a, b]`` on the axis adds ``L (c - a) / (b - a)``
        clipped to ``[0, L]``: sums over sorted starts and ends.
        """
        xs = self.ends[:, :, axis]
        a, b = xs.min(axis=1), xs.max(axis=1)
        flat = b - a <= 1e-12
        d = np.where(flat, 0.0, self.length / np.where(flat, 1.0, b - a))

        def below(key: np.ndarray, w: np.ndarray, side: str) -> np.ndarray:
            o = np.argsort(key)
            cum = np.concatenate([[0.0], np.cumsum(w[o])])
            return cum[np.searchsorted(key[o], cand, side=side)]  # type: ignore[call-overload]

        done = below(b, self.length, "right")
        slope = below(a, d, "left") - below(b, d, "right")
        offset = below(a, d * a, "left") - below(b, d * a, "right")
        return done + cand * slope - offset


def _segments(cracks: CrackNetwork) -> _Segments:
    return _Segments.of(np.concatenate([np.stack([p[:-1], p[1:]], axis=1)
                                        for p in cracks.polylines]))


def auto_regions(scenario: Scenario, region_work: float | None = None) -> int:
    """The number of regions ``auto`` cuts ``scenario`` into (1: planned whole).

    One per ``region_work`` [s] of work (default :func:`default_region_work`),
    none below :data:`AUTO_MIN_REGIONS` x max(``region_work``,
    :data:`REGION_WORK_S`): paper-sized maps stay whole.

    >>> from doublecover.cracks.generator import demo_scenario
    >>> auto_regions(demo_scenario()), auto_regions(demo_scenario(), region_work=100.0)
    (1, 1)
    """
    work = site_work(scenario)
    if region_work is None:
        region_work = default_region_work(work)
    if not (math.isfinite(region_work) and region_work > 0):
        raise InvalidScenarioError(f"--region-work must be > 0 s, got {region_work!r}")
    if work < AUTO_MIN_REGIONS * max(region_work, REGION_WORK_S):
        return 1
    return math.ceil(work / region_work)


def site_work(scenario: Scenario) -> float:
    """The site's nominal work [s] (:func:`nominal_work` of its area and cracks)."""
    return float(nominal_work(scenario.workspace.area, scenario.cracks.length, scenario.robot))


def default_region_work(work: float) -> float:
    """The default work per region [s] for a site of ``work`` [s] of work.

    >>> default_region_work(8_000.0), default_region_work(80_000.0)
    (1600.0, 800.0)
    """
    return COMPACT_REGION_WORK_S if work < COMPACT_SITE_WORK_S else REGION_WORK_S


def cut_site(scenario: Scenario, k: int) -> list[Region]:
    """Cut ``scenario``'s site into about ``k`` regions and share out its robots.

    Recursive bisection (module docstring): the leaves' robots add up to N
    and their order is depth first, so each group's regions are consecutive.
    Fewer regions come back where no admissible cut exists (every candidate
    line would leave a side without cracks or in pieces).
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InvalidScenarioError(f"the number of regions must be a whole number >= 1, got {k!r}")
    n = scenario.team.n_robots
    if k == 1:
        return [Region(scenario.workspace, scenario.cracks.polylines, site_work(scenario), n, 0)]
    frame = to_planning_frame(scenario)
    leaves: list[_Leaf] = []
    _bisect(frame.workspace, frame.workspace.bounds, _segments(frame.cracks), n, int(k),
            frame.robot, leaves)
    polylines = scenario.cracks.polylines
    tree = shapely.STRtree([LineString(p) for p in polylines])
    out = []
    for leaf in leaves:
        piece = box(*leaf.cell)
        if scenario.sweep_angle != 0.0:
            piece = affinity.rotate(piece, scenario.sweep_angle, origin=(0, 0), use_radians=True)
        poly = scenario.workspace.intersection(piece)
        near = np.sort(tree.query(poly, predicate="intersects"))
        pieces = tuple(clip_cracks([polylines[i] for i in near], poly))
        length = sum(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in pieces)
        out.append(Region(poly, pieces, float(nominal_work(poly.area, length, scenario.robot)),
                          leaf.robots, leaf.group))
    return out


@dataclass(frozen=True)
class _Leaf:
    cell: tuple[float, float, float, float]
    robots: int
    group: int


def _bisect(ws: Polygon, cell: tuple[float, float, float, float], segs: _Segments, n: int,
            k: int, robot: RobotParams, out: list[_Leaf], group: int | None = None) -> None:
    """Append the leaves of ``cell`` (``n`` robots, meant for ``k`` regions) to ``out``.

    Cells with several robots are cut in the ratio of their robots (n // 2 :
    n - n // 2), their regions following in proportion; a cell with one
    robot is cut into its ``k`` regions, all of that robot's group.  A cell
    meant for one region is a leaf, with all its robots.
    """
    if n == 1 and group is None:
        group = len({leaf.group for leaf in out})
    if k <= 1:
        out.append(_Leaf(cell, n, len({leaf.group for leaf in out}) if group is None else group))
        return
    if n > 1:
        n1 = n // 2
        frac = n1 / n
        k1 = min(k - 1, max(1, round(k * frac)))
    else:
        n1, k1 = 1, k // 2
        frac = k1 / k
    x0, y0, x1, y1 = cell
    first = 0 if (x1 - x0) >= (y1 - y0) else 1
    for axis in (first, 1 - first):
        c = _cut_line(ws, cell, segs, axis, frac, k, robot)
        if c is not None:
            lo = (x0, y0, c, y1) if axis == 0 else (x0, y0, x1, c)
            hi = (c, y0, x1, y1) if axis == 0 else (x0, c, x1, y1)
            n2 = n - n1 if n > 1 else 1
            below, above = segs.split(axis, c)
            _bisect(ws, lo, below, n1, k1, robot, out, group)
            _bisect(ws, hi, above, n2, k - k1, robot, out, group)
            return
    out.append(_Leaf(cell, n, len({leaf.group for leaf in out}) if group is None else group))


def _cut_line(ws: Polygon, cell: tuple[float, float, float, float], segs: _Segments, axis: int,
              frac: float, k: int, robot: RobotParams) -> float | None:
    """The coordinate of the best admissible cut of ``cell`` across ``axis``, or None."""
    lo, hi = cell[axis], cell[axis + 2]
    m = int(min(MAX_CANDIDATES, max(400, CANDIDATES_PER_LEAF * k)))
    # Whole millimetres: A_w is snapped to a 1e-6 m grid, which then keeps
    # the region's border exactly where it is.
    cand = np.unique(np.round(lo + (hi - lo) * (np.arange(1, m) / m), CUT_DECIMALS))
    cand = cand[(cand > lo) & (cand < hi)]
    if not len(cand):
        return None
    area_lo, area_all = _area_below(ws, cell, axis, cand)
    xs = segs.ends[:, :, axis]
    smin, smax = xs.min(axis=1), xs.max(axis=1)
    len_lo = segs.length_below(axis, cand)
    len_all = float(segs.length.sum())
    w_lo = nominal_work(area_lo, len_lo, robot)
    w_hi = nominal_work(area_all - area_lo, len_all - len_lo, robot)
    total = w_lo + w_hi
    miss = np.abs(w_lo - frac * total) / np.maximum(total / k, 1e-12)
    crossings = (np.searchsorted(np.sort(smin), cand, side="left")
                 - np.searchsorted(np.sort(smax), cand, side="right"))
    # Both sides must hold cracks.  len_lo sums the segments in another order than
    # len_all: a line just past every crack gave len_lo = len_all - 1 ulp, and a
    # region with no crack piece at all (which no scenario may be).
    eps = max(MIN_SIDE_CRACK_M, 1e-9 * len_all)
    both = (len_lo > eps) & (len_lo < len_all - eps)
    window = both & (miss <= miss[both].min() + BALANCE_WINDOW) if both.any() else both
    rank = np.lexsort((miss, np.where(window, crossings, np.iinfo(np.int64).max)))
    for i in rank[: 8]:
        if not both[i]:
            break
        c = float(cand[i])
        if _connected_sides(ws, cell, axis, c):
            return c
    return None


def _area_below(ws: Polygon, cell: tuple[float, float, float, float], axis: int,
                cand: np.ndarray) -> tuple[np.ndarray, float]:
    """area(W cap cell below each candidate line) and area(W cap cell) [m^2]."""
    x0, y0, x1, y1 = cell
    whole = shapely.intersection(ws, box(*cell))
    if abs(whole.area - box(*cell).area) <= 1e-12 * max(1.0, whole.area):
        other = (y1 - y0) if axis == 0 else (x1 - x0)
        return (cand - cell[axis]) * other, float(whole.area)
    boxes = (shapely.box(x0, y0, cand, y1) if axis == 0 else shapely.box(x0, y0, x1, cand))
    return shapely.area(shapely.intersection(whole, boxes)), float(whole.area)


def _connected_sides(ws: Polygon, cell: tuple[float, float, float, float], axis: int,
                     c: float) -> bool:
    x0, y0, x1, y1 = cell
    sides = ((x0, y0, c, y1), (c, y0, x1, y1)) if axis == 0 else ((x0, y0, x1, c), (x0, c, x1, y1))
    return all(isinstance(p := ws.intersection(box(*s)), Polygon) and not p.is_empty
               for s in sides)
