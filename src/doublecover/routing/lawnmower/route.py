"""Step 4 of the lawnmower: one strip's route, its pieces ordered and joined.

:func:`_plan_strip` lays out the strip's lanes, orders them with its crack
trails (:func:`order_pieces`), enters closed trails where it costs least and
joins the pieces by hops (between neighbouring lanes) and transit moves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from doublecover.decomposition import H_MAX_FRACTION
from doublecover.freespace import FreeSpace
from doublecover.geometry import distance_matrix
from doublecover.graphs import free_path, polyline_length
from doublecover.routing import PlanningProblem
from doublecover.routing.baselines import vertical_strip
from doublecover.routing.chain import CONNECTION, HOP, Chain
from doublecover.routing.lawnmower.lanes import strip_lanes
from doublecover.routing.lawnmower.pieces import Piece, _lane_piece
from doublecover.routing.ordering import order_ends
from doublecover.trajectory import Mode, Segment

__all__ = ["StripPlan", "order_pieces"]


def order_pieces(pieces: Sequence[Piece], D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Order and direction of the pieces minimising the total connection length.

    Starts: the given order (each piece turned to the nearer end) and the
    nearest-neighbour chains from up to
    :data:`~doublecover.routing.ordering.NN_STARTS` pieces, either way
    round; each is improved by 2-opt and or-opt, and the shortest is kept.

    Parameters
    ----------
    pieces : sequence of Piece
        In their initial order (boustrophedon lanes, then crack trails).
    D : (2P, 2P) float array [m]
        ``D[p, q]`` is the length of the move from endpoint ``p`` to endpoint
        ``q``; piece ``i`` starts at endpoint ``2 i`` and ends at ``2 i + 1``
        when driven forward.

    Returns
    -------
    order : (P,) int array
    reverse : (P,) int array
        1 where the piece is driven backwards.

    Examples
    --------
    >>> lanes = [_lane_piece(x, 0.0, 1.0) for x in (0.0, 2.0, 1.0)]
    >>> ends = np.array([p for pc in lanes for p in (pc.start, pc.end)])
    >>> D = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    >>> order, rev = order_pieces(lanes, D)
    >>> [float(lanes[i].lane_x) for i in order]
    [0.0, 1.0, 2.0]
    """
    return order_ends(D)


class _Moves:
    """Move lengths and geometries between points: straight, or free paths in a non-convex W."""

    def __init__(self, workspace: Polygon) -> None:
        self.workspace = workspace
        self.convex = bool(workspace.equals(workspace.convex_hull))
        self.grown = workspace.buffer(1e-9)
        shapely.prepare(self.grown)
        self.paths: dict[tuple[float, float, float, float], np.ndarray] = {}

    def path(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        if self.convex:
            return np.vstack([p, q])
        key = (float(p[0]), float(p[1]), float(q[0]), float(q[1]))
        if key not in self.paths:
            self.paths[key] = free_path(p, q, self.workspace)
        return self.paths[key]

    def matrix(self, pts: np.ndarray) -> np.ndarray:
        if self.convex or len(pts) < 2:
            return distance_matrix(pts)
        # Free-path lengths in one batch through the cached visibility graph.
        return FreeSpace.of(self.workspace).distances(pts)


@dataclass(frozen=True)
class StripPlan:
    """One strip's route.

    Attributes
    ----------
    x0, x1 : float
        Strip borders [m].
    segments : tuple of Segment
        The robot's path, joined end to start (no approach from a start pose).
    n_lanes : int
        Lane pieces driven.
    n_trails : int
        Crack trails serviced.
    duration : float
        Nominal time [s].
    connection_length : float
        Length of the transit connections [m] (hops between lanes excluded).
    length : float
        Path length [m].
    move_kinds : tuple of str or None
        Per segment: None for work (a lane piece or a service segment), the
        joint kind of a move between pieces otherwise (``"hop"`` between
        neighbouring lanes, ``"connection"`` for a transit).
    """

    x0: float
    x1: float
    segments: tuple[Segment, ...]
    n_lanes: int
    n_trails: int
    duration: float
    connection_length: float
    length: float
    move_kinds: tuple[str | None, ...] = ()

    def chain(self, moves: _Moves) -> Chain | None:
        """The route closed into a :class:`~doublecover.routing.chain.Chain` for the split.

        Works are its lane pieces and service segments, joints its moves
        (zero-length ones between contiguous works) and, last, the move from
        its end back to its start.  None for an empty route.
        """
        works: list[Segment] = []
        joints: list[Segment | None] = []
        kinds: list[str] = []
        for seg, kind in zip(self.segments, self.move_kinds, strict=True):
            if kind is None:
                if works and joints[-1] is None:  # contiguous works
                    p = works[-1].xy[-1]
                    joints[-1], kinds[-1] = Segment(Mode.TRANSIT, np.vstack([p, p])), CONNECTION
                works.append(seg)
                joints.append(None)
                kinds.append("")
            else:
                joints[-1], kinds[-1] = seg, kind
        if not works:
            return None
        back = Segment(Mode.TRANSIT, moves.path(works[-1].xy[-1], works[0].xy[0]))
        joints[-1], kinds[-1] = back, CONNECTION
        return Chain(tuple(works), tuple(j for j in joints if j is not None), tuple(kinds))


def _rotate_closed(pieces: list[Piece], reverse: list[bool], D_point: Callable[
        [np.ndarray, np.ndarray], float]) -> list[Piece]:
    """Enter every closed trail at the vertex nearest its neighbours in the route."""
    out = list(pieces)
    for t, pc in enumerate(out):
        if not pc.closed or len(pc.segments) < 2:
            continue
        prev = out[t - 1].exit(reverse[t - 1]) if t > 0 else None
        nxt = out[t + 1].entry(reverse[t + 1]) if t + 1 < len(out) else None
        if prev is None and nxt is None:
            continue
        best_k, best_c = 0, math.inf
        for k, seg in enumerate(pc.segments):
            v = seg.xy[0]
            c = ((D_point(prev, v) if prev is not None else 0.0)
                 + (D_point(v, nxt) if nxt is not None else 0.0))
            if c < best_c - 1e-12:
                best_k, best_c = k, c
        out[t] = pc.rotated(best_k)
    return out


def _plan_strip(problem: PlanningProblem, x0: float, x1: float, trails: list[Piece],
                footprints: tuple[shapely.Geometry, shapely.Geometry], moves: _Moves,
                vrp: bool = False) -> StripPlan:
    """One strip's route; ``vrp``: its order also improved by OR-Tools routing."""
    sc = problem.scenario
    robot = sc.robot
    strip = vertical_strip(sc.workspace, x0, x1)
    sensing = None if problem.sensing is None else vertical_strip(problem.sensing, x0, x1)
    lanes = strip_lanes(strip, *footprints, r=robot.r, workspace=sc.workspace, sensing=sensing)
    lane_pieces = _boustrophedon([_lane_piece(ln[0, 0], ln[0, 1], ln[1, 1]) for ln in lanes])
    pieces = lane_pieces + trails
    if not pieces:
        return StripPlan(x0, x1, (), 0, 0, 0.0, 0.0, 0.0)
    pts = np.array([p for pc in pieces for p in (pc.start, pc.end)])
    D = moves.matrix(pts)
    order, rev = order_pieces(pieces, D)
    if vrp:
        from doublecover.routing.vrp import improve_open

        order, rev = improve_open(D, order, rev)
    route = [pieces[i] for i in order]
    back = [bool(v) for v in rev]

    def d(p: np.ndarray, q: np.ndarray) -> float:
        return polyline_length(moves.path(p, q))

    route = _rotate_closed(route, back, d)
    spacing = 2.0 * H_MAX_FRACTION * robot.r * (1.0 + 1e-9)
    segs: list[Segment] = []
    kinds: list[str | None] = []
    conn = 0.0
    for t, pc in enumerate(route):
        if t > 0:
            p, q = segs[-1].xy[-1], pc.entry(back[t])
            if np.linalg.norm(q - p) > 0.0:
                prev = route[t - 1]
                hop = prev.is_lane and pc.is_lane and abs(prev.lane_x - pc.lane_x) <= spacing
                move = Segment(Mode.EXPLORE if hop else Mode.TRANSIT, moves.path(p, q))
                segs.append(move)
                kinds.append(HOP if hop else CONNECTION)
                if not hop:
                    conn += move.length
        driven = pc.driven(back[t])
        segs += driven
        kinds += [None] * len(driven)
    lengths = np.array([s.length for s in segs])
    slow = np.array([s.mode is Mode.SERVICE for s in segs])
    duration = lengths[~slow].sum() / robot.v_e + lengths[slow].sum() / robot.v_s
    return StripPlan(x0, x1, tuple(segs), len(lane_pieces), len(trails), float(duration),
                     float(conn), float(lengths.sum()), tuple(kinds))


def _boustrophedon(lanes: list[Piece]) -> list[Piece]:
    """Lanes by x, alternately up and down (pieces of one lane in driving order)."""
    out: list[Piece] = []
    xs = sorted({pc.lane_x for pc in lanes})
    for i, x in enumerate(xs):
        col = sorted((pc for pc in lanes if pc.lane_x == x), key=lambda pc: pc.start[1])
        if i % 2:
            col = [Piece(pc.driven(True), pc.lane_x) for pc in col[::-1]]
        out += col
    return out
