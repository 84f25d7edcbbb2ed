"""Stages 3-5: regions A_c / A_w, boustrophedon (Morse) decomposition, lanes.

A_c is the union of the crack-graph edges dilated by r (sensed while
servicing); A_w = W minus A_c is what is left to explore.  A_w is cut into
cells that are monotone along x (slice lines parallel to y, swept along x)
between critical slices; the Reeb graph G_w has the critical points as
vertices and the cells as edges.  Each cell is covered by boustrophedon
lanes parallel to y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import MultiPolygon, Polygon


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
        Boustrophedon lanes ordered by x, each ``[[x, y_bottom], [x, y_top]]``;
        every point of the cell lies within r of some lane.
    """

    id: int
    polygon: Polygon
    left: int
    right: int
    lanes: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Decomposition:
    """The explored / sensed regions, the cells and the Reeb graph.

    Attributes
    ----------
    sensed : Polygon or MultiPolygon
        A_c, the crack edges dilated by r, clipped to W.
    free : Polygon or MultiPolygon
        A_w = W minus A_c (may be empty).
    cells : tuple of Cell
    reeb_pos : (n_w, 2) float array [m]
        Position of each Reeb vertex (its critical point).
    """

    sensed: Polygon | MultiPolygon
    free: Polygon | MultiPolygon
    cells: tuple[Cell, ...]
    reeb_pos: np.ndarray
