"""The values of stages 3-5: :class:`Cell` (an edge of G_w) and :class:`Decomposition`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from shapely.geometry import MultiPolygon, Polygon

#: Lane layouts: one family of parallel lanes over the whole site, cut into
#: the cells (the default), or every cell laned on its own (the paper's).
SITE, PER_CELL = "site", "cell"


@dataclass(frozen=True)
class Cell:
    """One monotone cell of A_w, an edge of the Reeb graph G_w.

    Attributes
    ----------
    id : int
        Index in :attr:`Decomposition.cells`.
    polygon : shapely.Polygon
        The cell, monotone along x (every slice x = const meets it in one
        interval); cells tile A_w.
    left, right : int
        Reeb vertices (indices into :attr:`Decomposition.reeb_pos`) at the
        cell's left (x_min) and right (x_max) ends.
    lanes : tuple of (2, 2) float arrays [m]
        Boustrophedon lanes ordered by x, each ``[[x, y_bottom], [x, y_top]]``
        and inside the cell; every point of A_w lies within r of some lane
        of some cell (a cell may have none: it is then only passed through).
    """

    id: int
    polygon: Polygon
    left: int
    right: int
    lanes: tuple[np.ndarray, ...]
    #: What is computed once per cell: its sweeps, and the slices and vertex abscissae
    #: their hops use (:mod:`doublecover.decomposition.sweeps`).
    memo: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def x_min(self) -> float:
        """Left end of the cell [m]."""
        return float(self.polygon.bounds[0])

    @property
    def x_max(self) -> float:
        """Right end of the cell [m]."""
        return float(self.polygon.bounds[2])


@dataclass(frozen=True)
class Decomposition:
    """The explored / sensed regions, the cells and the Reeb graph.

    Attributes
    ----------
    sensed : Polygon or MultiPolygon
        A_c, the crack edges dilated by r, clipped to W.
    free : Polygon or MultiPolygon
        A_w = W minus A_c (may be empty), snapped to a 1e-6 m grid; the cells
        tile exactly this geometry.
    cells : tuple of Cell
    reeb_pos : (n_w, 2) float array [m]
        Position of each Reeb vertex (its critical point).
    r : float
        Sensing radius [m] the decomposition was built for (NaN if unknown).
    layout : str
        ``"site"`` (one lane family over W) or ``"cell"`` (lanes per cell).
    lane_spacing : float
        Distance between neighbouring lanes of the site layout [m] (NaN for
        the per-cell layout, whose spacing varies by cell).
    target : Polygon or MultiPolygon or None
        What the lanes must sense when it is more than A_w: on a site with
        obstacles, S minus A_c (S = W minus the uninflated obstacles), while
        the cells tile the centre space's A_w.  None: A_w itself.
    """

    sensed: Polygon | MultiPolygon
    free: Polygon | MultiPolygon
    cells: tuple[Cell, ...]
    reeb_pos: np.ndarray
    r: float = field(default=math.nan)
    layout: str = SITE
    lane_spacing: float = field(default=math.nan)
    target: Polygon | MultiPolygon | None = None

    @property
    def to_sense(self) -> Polygon | MultiPolygon:
        """What the lanes sense: :attr:`target`, or A_w."""
        return self.free if self.target is None else self.target

    @property
    def n_reeb_vertices(self) -> int:
        """Number of Reeb vertices n_w."""
        return int(self.reeb_pos.shape[0])

    @property
    def lane_length(self) -> float:
        """Total length of every cell's lanes [m]."""
        return float(sum(ln[1, 1] - ln[0, 1] for c in self.cells for ln in c.lanes))

    def reeb_edges(self) -> list[tuple[int, int, int]]:
        """Edges of G_w as ``(left vertex, right vertex, cell id)``, one per cell.

        Examples
        --------
        >>> from shapely.geometry import box
        >>> from doublecover.decomposition import decompose
        >>> d = decompose(box(0, 0, 2, 1), [], r=0.25)
        >>> d.reeb_edges()
        [(0, 1, 0)]
        """
        return [(c.left, c.right, c.id) for c in self.cells]

    def cyclomatic_number(self) -> int:
        """First Betti number of G_w: edges - vertices + connected components.

        For a Morse decomposition this equals the number of holes of A_w.
        """
        g = nx.MultiGraph()
        g.add_nodes_from(range(self.n_reeb_vertices))
        g.add_edges_from((a, b) for a, b, _ in self.reeb_edges())
        return len(self.cells) - self.n_reeb_vertices + nx.number_connected_components(g)
