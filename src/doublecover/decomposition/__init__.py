"""Stages 3-5: regions A_c / A_w, boustrophedon (Morse) decomposition, lanes.

A_c is the union of the crack-graph edges dilated by r (sensed while
servicing); A_w = W minus A_c is what is left to explore.  A_w is cut into
cells that are monotone along x (slice lines parallel to y, swept along x)
between critical slices; the Reeb graph G_w has the critical points as
vertices and the cells as edges.  The cells are covered by boustrophedon
lanes parallel to y, by default pieces of one lane family over the whole
site.

One module a step: :mod:`~doublecover.decomposition.regions` (A_c, A_w),
:mod:`~doublecover.decomposition.cells` (critical points, cells, Reeb
vertices), :mod:`~doublecover.decomposition.lanes` (site and per-cell lane
layouts, set-cover pruning), :mod:`~doublecover.decomposition.sweeps`
(a cell's boustrophedon path); :func:`decompose` runs them in order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from doublecover.decomposition.cells import boustrophedon_cells, reeb_vertices
from doublecover.decomposition.lanes import (
    H_MAX_FRACTION,
    MAX_BISECT,
    R_MARGIN,
    cell_lanes,
    clip_lanes,
    footprint,
    lane_geometry,
    lane_length,
    prune_shared,
    site_lanes,
)
from doublecover.decomposition.regions import GRID, check_inputs, free_region, sensed_region
from doublecover.decomposition.sweeps import (
    Sweep,
    best_sweep,
    cell_hop,
    cell_sweep,
    sweep_length,
    sweeps,
)
from doublecover.decomposition.types import PER_CELL, SITE, Cell, Decomposition
from doublecover.errors import InvalidScenarioError
from doublecover.geometry import QUAD_SEGS

__all__ = [
    "GRID",
    "H_MAX_FRACTION",
    "MAX_BISECT",
    "PER_CELL",
    "QUAD_SEGS",
    "R_MARGIN",
    "SITE",
    "Cell",
    "Decomposition",
    "Sweep",
    "best_sweep",
    "cell_hop",
    "cell_lanes",
    "cell_sweep",
    "clip_lanes",
    "decompose",
    "footprint",
    "lane_geometry",
    "lane_length",
    "site_lanes",
    "sweep_length",
    "sweeps",
]


def _checked_layout(r: float, h_max: float | None, layout: str) -> float:
    """The lane half-spacing (default ``0.95 r``); named errors for a bad one or layout."""
    if h_max is None:
        h_max = H_MAX_FRACTION * r
    if not (math.isfinite(h_max) and 0 < h_max < r):
        raise InvalidScenarioError(f"lane half-spacing h_max must be in (0, r), got {h_max!r}")
    if layout not in (SITE, PER_CELL):
        raise InvalidScenarioError(f"lane layout must be 'site' or 'cell', got {layout!r}")
    return float(h_max)


def _lanes(polys: list[Polygon], workspace: Polygon, to_sense: Polygon | MultiPolygon, *,
           r: float, h_max: float, layout: str, share_lanes: bool, beyond_cells: bool
           ) -> tuple[list[tuple[np.ndarray, ...]], float]:
    """Every cell's lanes in ``layout``, sensing ``to_sense``; and the site lanes' spacing."""
    if layout == SITE:
        lane_sets, spacing, _ = site_lanes(polys, to_sense, r=r, h_max=h_max,
                                           beyond_cells=beyond_cells)
        return lane_sets, spacing
    lane_sets = [clip_lanes(workspace, cell_lanes(p, r=r, h_max=h_max)) for p in polys]
    if share_lanes:
        lane_sets = prune_shared(lane_sets, to_sense, r=r)
    return lane_sets, math.nan


def decompose(
    workspace: Polygon,
    service_lines: Sequence[np.ndarray],
    *,
    r: float,
    h_max: float | None = None,
    layout: str = SITE,
    share_lanes: bool = True,
    sensing: Polygon | MultiPolygon | None = None,
) -> Decomposition:
    """Regions A_c, A_w, boustrophedon cells of A_w, their lanes and the Reeb graph.

    Parameters
    ----------
    workspace : shapely.Polygon
        W, any valid polygon (possibly non-convex, with holes) [m].
    service_lines : sequence of (K, 2) float arrays [m]
        Paths the robot centre drives while servicing (the simplified crack
        edges); each is dilated by ``r`` into A_c.
    r : float
        Sensing radius [m].
    h_max : float, optional
        Largest lane half-spacing [m], default ``0.95 * r``; must be < r.
    layout : {"site", "cell"}
        ``"site"``: one family of lanes over W, cut into the cells, pruned
        and trimmed by a set cover of A_w (:func:`site_lanes`).  ``"cell"``:
        every cell laned on its own (:func:`cell_lanes`), the paper's layout.
    share_lanes : bool
        With the per-cell layout: after every cell got lanes covering it,
        drop (longest first) each lane whose footprint adds nothing to the
        coverage of A_w, so that a cell may rely on a neighbour's lane.
        False keeps the classic per-cell lanes.  (The site layout always
        shares.)
    sensing : shapely.Polygon, optional
        S (W minus the obstacles) when ``workspace`` is the centre space F:
        cells and lanes stay in F, lanes sense S minus A_c (``target``).

    Returns
    -------
    Decomposition
        Cells sorted by (x_min, y), Reeb vertices sorted by (x, y).  Every
        point of A_w is within r of some lane; a cell may end with none.

    Raises
    ------
    InvalidScenarioError
        Invalid workspace, radius, lane spacing, layout or service lines.

    Examples
    --------
    A square hole in a rectangle splits A_w into four cells around a cycle:

    >>> import numpy as np
    >>> from shapely.geometry import box
    >>> d = decompose(box(0, 0, 4, 3), [np.array([[2.0, 1.5]])], r=0.5)
    >>> len(d.cells), d.n_reeb_vertices, d.cyclomatic_number()
    (4, 4, 1)
    """
    lines = check_inputs(workspace, service_lines, r)
    h_max = _checked_layout(r, h_max, layout)
    sensed = sensed_region(workspace, lines, r)
    free = free_region(workspace, sensed)
    target = (None if sensing is None or sensing.equals(workspace)
              else free_region(sensing, sensed_region(sensing, lines, r)))
    if free.is_empty:
        return Decomposition(sensed, free, (), np.zeros((0, 2)), float(r), layout,
                             2.0 * h_max if layout == SITE else math.nan, target)
    raw = boustrophedon_cells(free)
    eps = 1e-9 * max(1.0, float(np.abs(free.bounds).max()))
    reeb_pos, ends = reeb_vertices(raw, eps)
    polys = [poly for poly, _, _ in raw]
    lane_sets, spacing = _lanes(polys, workspace, free if target is None else target, r=r,
                                h_max=h_max, layout=layout, share_lanes=share_lanes,
                                beyond_cells=target is not None)
    cells = tuple(Cell(id=n, polygon=poly, left=lk, right=rk,
                       lanes=clip_lanes(workspace, lane_sets[n]))
                  for n, (poly, (lk, rk)) in enumerate(zip(polys, ends, strict=True)))
    return Decomposition(sensed, free, cells, reeb_pos, float(r), layout, spacing, target)
