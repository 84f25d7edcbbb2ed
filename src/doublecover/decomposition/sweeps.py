"""Boustrophedon sweeps of one cell: its lanes in x order joined by hops inside it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from doublecover.decomposition.types import Cell
from doublecover.geometry import polyline_length


def _abscissae(cell: Cell, p: np.ndarray, q: np.ndarray) -> list[float]:
    """Where a hop from ``p`` to ``q`` gets a point: just before and after each vertex abscissa.

    Between consecutive vertex abscissae a monotone cell is a trapezoid
    (convex).  The hop gets a point just before and just after every vertex
    abscissa it passes, each on the straight hop clamped to the cell's slice
    there: consecutive points then lie in one trapezoid, so every piece of the
    polyline is inside the cell, also where a vertical edge changes the slice
    at that abscissa.  A hop that starts or ends on a vertex abscissa (a lane
    along a vertical wall, as beside an obstacle's clearance ring) gets the
    point just inside it too.  In driving order.
    """
    lo_x, hi_x = sorted((float(p[0]), float(q[0])))
    xs = cell.memo.get("vertex_x")
    if xs is None:
        xs = cell.memo["vertex_x"] = np.unique(np.asarray(cell.polygon.exterior.coords)[:, 0])
    xs = xs[(xs >= lo_x) & (xs <= hi_x)]
    step = 1e-9 * max(1.0, abs(hi_x))
    right = p[0] < q[0]
    out = []
    for x in xs if right else xs[::-1]:
        for xx in ((x - step, x + step) if right else (x + step, x - step)):
            if lo_x < xx < hi_x:  # p's and q's own abscissae are on the slice already
                out.append(float(xx))
    return out


def _slices(cell: Cell, xs: list[float]) -> dict[float, tuple[float, float] | None]:
    """The cell's slices at ``xs``, each cut from the polygon once per cell.

    As :func:`~doublecover.decomposition.lanes.slice_of`: the y-interval of
    the cell on the line x = const, None where the line misses it.

    The four hops between two lanes (both orientations of each) pass the
    same abscissae; the ones not seen before are cut in one vectorised call.
    """
    memo = cell.memo.setdefault("slices", {})
    todo = sorted({x for x in xs if x not in memo})
    if todo:
        poly = cell.polygon
        _, ymin, _, ymax = poly.bounds
        pts = np.empty((len(todo), 2, 2))
        pts[:, :, 0] = np.asarray(todo)[:, None]
        pts[:, 0, 1], pts[:, 1, 1] = ymin - 1.0, ymax + 1.0
        cuts = shapely.intersection(poly, shapely.linestrings(pts))
        empty = shapely.is_empty(cuts)
        bounds = shapely.bounds(cuts)
        for x, e, b in zip(todo, empty, bounds, strict=True):
            memo[x] = None if e else (float(b[1]), float(b[3]))
    return memo


def _hop(p: np.ndarray, q: np.ndarray, xs: list[float],
         slices: dict[float, tuple[float, float] | None]) -> np.ndarray:
    """The hop from ``p`` to ``q`` through points at ``xs`` (:func:`_abscissae`), each on
    the straight hop clamped to the cell's slice there."""
    out = [p]
    for xx in xs:
        sl = slices[xx]
        if sl is None:
            continue
        t = (xx - p[0]) / (q[0] - p[0])
        y = p[1] + t * (q[1] - p[1])
        out.append(np.array([xx, min(max(y, sl[0]), sl[1])]))
    return np.vstack([*out, q])


def cell_hops(cell: Cell, pairs: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """:func:`cell_hop` of every ``(p, q)`` in ``pairs``, the straight ones tested at once."""
    if not pairs:
        return []
    shapely.prepare(cell.polygon)
    starts = np.array([p for p, _ in pairs], dtype=float)
    ends = np.array([q for _, q in pairs], dtype=float)
    same = np.all(starts == ends, axis=1)
    geoms = np.empty(len(pairs), dtype=object)
    if np.any(~same):
        geoms[~same] = shapely.linestrings(np.stack([starts[~same], ends[~same]], axis=1))
    if np.any(same):
        geoms[same] = shapely.points(starts[same])
    # Most hops are straight: the covers test spares them the slice walk.
    inside = shapely.covers(cell.polygon, geoms)
    walks = {int(k): _abscissae(cell, *pairs[k]) for k in np.flatnonzero(~inside)}
    slices = _slices(cell, [x for xs in walks.values() for x in xs])
    return [np.vstack(pq) if ok else _hop(*pq, walks[k], slices)
            for k, (pq, ok) in enumerate(zip(pairs, inside, strict=True))]


def cell_hop(cell: Cell, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The hop from lane end ``p`` to the next lane's start ``q``, inside the cell, (K, 2) [m]."""
    return cell_hops(cell, [(p, q)])[0]


@dataclass(frozen=True)
class Sweep:
    """One way to drive all lanes of a cell: their order and directions.

    Attributes
    ----------
    lanes : tuple of (2, 2) float arrays [m]
        The cell's lanes in driving order, each oriented as driven.
    hops : tuple of (K, 2) float arrays [m]
        ``len(lanes) - 1`` hops inside the cell, from each lane's end to the
        next lane's start.
    """

    lanes: tuple[np.ndarray, ...]
    hops: tuple[np.ndarray, ...]

    @property
    def start(self) -> np.ndarray:
        return self.lanes[0][0]

    @property
    def end(self) -> np.ndarray:
        return self.lanes[-1][-1]

    @property
    def hop_length(self) -> float:
        """Length of the hops [m]."""
        return float(sum(polyline_length(h) for h in self.hops))

    def path(self) -> np.ndarray:
        """The whole sweep as one (K, 2) polyline [m], repeated points dropped."""
        if not self.lanes:
            return np.zeros((0, 2))
        parts = [self.lanes[0]]
        for hop, lane in zip(self.hops, self.lanes[1:], strict=True):
            parts += [hop[1:-1], lane]
        path = np.vstack(parts)
        keep = np.concatenate([[True], np.any(np.diff(path, axis=0) != 0.0, axis=1)])
        return path[keep]


def sweeps(cell: Cell) -> list[Sweep]:
    """The distinct sweeps of a cell: direction x first lane's x last lane's orientation.

    The lanes are driven in x order (or reversed); each lane's orientation
    (up or down) is chosen by an exact dynamic programme minimising the
    hops, given the first and the last lane's.  With lanes of similar height
    that is the classic alternation; a lane shrunk to a point or a short
    piece next to a wall does not flip the rest of the sweep.

    Returns
    -------
    list of Sweep
        Up to eight (four for one lane), without duplicates; empty for a
        cell without lanes.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> from doublecover.decomposition import decompose
    >>> d = decompose(box(0, 0, 1, 2), [], r=0.3)
    >>> [round(sw.hop_length, 3) for sw in sweeps(d.cells[0])]
    [1.746, 0.5, 0.5, 1.746, 1.746, 0.5, 0.5, 1.746]
    """
    hit = cell.memo.get("sweeps")
    if hit is None:
        hit = cell.memo["sweeps"] = _sweeps(cell)
    return list(hit)


def _sweeps(cell: Cell) -> list[Sweep]:
    lanes = list(cell.lanes)
    if not lanes:
        return []
    n = len(lanes)
    # hop[k][a][b]: from lane k's end in orientation a to lane k+1's start in b,
    # for the left-to-right order; the right-to-left hops are their reverses.
    ends = [(ln, ln[::-1]) for ln in lanes]  # orientation 0 = up, 1 = down
    flat = cell_hops(cell, [(ends[k][a][-1], ends[k + 1][b][0])
                            for k in range(n - 1) for a in (0, 1) for b in (0, 1)])
    hop = [[[flat[4 * k + 2 * a + b] for b in (0, 1)] for a in (0, 1)] for k in range(n - 1)]
    lengths = [[[polyline_length(h) for h in row] for row in pair] for pair in hop]
    out: list[Sweep] = []
    seen: set[tuple[float, ...]] = set()
    for reverse in (False, True):
        for first in (0, 1):
            for last in ((0, 1) if n > 1 else (first,)):
                dirs = _orientations(lengths, n, first, last, reverse)
                order = range(n - 1, -1, -1) if reverse else range(n)
                driven = [ends[k][d] for k, d in zip(order, dirs, strict=True)]
                if reverse:
                    # Hop from lane k+1 (orientation d) to lane k (orientation e)
                    # is the reverse of k's end in (1 - e) to k+1's start in (1 - d).
                    ks = list(order)
                    hops = tuple(hop[ks[i + 1]][1 - dirs[i + 1]][1 - dirs[i]][::-1]
                                 for i in range(n - 1))
                else:
                    hops = tuple(hop[i][dirs[i]][dirs[i + 1]] for i in range(n - 1))
                sw = Sweep(tuple(driven), hops)
                key = (*sw.start.tolist(), *sw.end.tolist(), round(sw.hop_length, 12))
                if key not in seen:
                    seen.add(key)
                    out.append(sw)
    return out


def _orientations(lengths: list, n: int, first: int, last: int, reverse: bool) -> list[int]:
    """Lane orientations (in driving order) minimising the hops, with fixed first and last.

    ``lengths[k][a][b]`` is the length of the hop from lane k's end in
    orientation a to lane k + 1's start in b (x order).
    """
    def cost(i: int, a: int, b: int) -> float:
        # Driving step i -> i+1 in driving order, orientations a then b.
        if reverse:
            k = n - 2 - i  # hop between lanes k and k+1 of the x order, driven k+1 -> k
            return lengths[k][1 - b][1 - a]
        return lengths[i][a][b]

    best = [0.0 if d == first else np.inf for d in (0, 1)]
    back: list[list[int]] = []
    for i in range(n - 1):
        new, arg = [np.inf, np.inf], [0, 0]
        for b in (0, 1):
            for a in (0, 1):
                c = best[a] + cost(i, a, b)
                if c < new[b]:
                    new[b], arg[b] = c, a
        best = new
        back.append(arg)
    dirs = [last]
    for arg in reversed(back):
        dirs.append(arg[dirs[-1]])
    return dirs[::-1]


def best_sweep(cell: Cell) -> Sweep | None:
    """The sweep of the cell with the shortest hops (None without lanes)."""
    options = sweeps(cell)
    return min(options, key=lambda sw: sw.hop_length) if options else None


def _matching(cell: Cell, reverse: bool, start_top: bool) -> Sweep:
    """The shortest sweep driving the lanes left to right (or reversed) from the given end."""
    first = cell.lanes[-1] if reverse else cell.lanes[0]
    start = first[1] if start_top else first[0]
    options = [sw for sw in sweeps(cell)
               if np.array_equal(sw.start, start) and sw.lanes[0][0, 0] == first[0, 0]
               and (len(cell.lanes) == 1 or (sw.lanes[-1][0, 0] > sw.lanes[0][0, 0]) != reverse)]
    return min(options, key=lambda sw: sw.hop_length)


def cell_sweep(cell: Cell, *, reverse: bool = False, start_top: bool = True) -> np.ndarray:
    """The shortest sweep of a cell that starts with its first (or last) lane from a given end.

    Parameters
    ----------
    cell : Cell
    reverse : bool
        Sweep right to left instead of left to right.
    start_top : bool
        Drive the first lane downward (start at its top) instead of upward.

    Returns
    -------
    (K, 2) float array [m]
        Lanes in x order, each oriented to keep the hops between them
        shortest; hops are straight unless the cell boundary forces a bend.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> from doublecover.decomposition import decompose
    >>> d = decompose(box(0, 0, 1, 2), [], r=0.3)
    >>> cell_sweep(d.cells[0], reverse=False, start_top=True).round(3).tolist()[:3]
    [[0.25, 1.836], [0.25, 0.164], [0.75, 0.164]]
    """
    if not cell.lanes:
        return np.zeros((0, 2))
    return _matching(cell, reverse, start_top).path()


def sweep_length(cell: Cell, *, reverse: bool | None = None, start_top: bool | None = None
                 ) -> float:
    """Length [m] of a sweep of the cell: the shortest, or :func:`cell_sweep`'s for a variant.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> from doublecover.decomposition import decompose
    >>> d = decompose(box(0, 0, 1, 2), [], r=0.3)
    >>> round(sweep_length(d.cells[0]), 3)
    3.846
    """
    if not cell.lanes:
        return 0.0
    if reverse is None and start_top is None:
        sw = best_sweep(cell)
        assert sw is not None
        return float(sum(polyline_length(ln) for ln in sw.lanes)) + sw.hop_length
    return polyline_length(cell_sweep(cell, reverse=bool(reverse), start_top=bool(start_top)))
