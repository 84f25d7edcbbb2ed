"""Work pieces of the lawnmower: lane pieces and crack trails, drivable either way."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from doublecover.trajectory import Mode, Segment

__all__ = ["Piece"]


@dataclass(frozen=True)
class Piece:
    """A unit of work a robot can drive in either direction.

    Attributes
    ----------
    segments : tuple of Segment
        Driven forward: a lane (one explore segment) or a crack trail (service
        segments joined end to start).
    lane_x : float
        Abscissa of a lane piece [m]; NaN for a crack trail.
    closed : bool
        A crack circuit: it may be entered (and left) at any of its vertices.
    """

    segments: tuple[Segment, ...]
    lane_x: float = math.nan
    closed: bool = False

    @property
    def start(self) -> np.ndarray:
        return self.segments[0].xy[0]

    @property
    def end(self) -> np.ndarray:
        return self.segments[-1].xy[-1]

    @property
    def is_lane(self) -> bool:
        return not math.isnan(self.lane_x)

    def entry(self, reverse: bool) -> np.ndarray:
        """Where the piece is entered when driven forward or backward."""
        return self.end if reverse else self.start

    def exit(self, reverse: bool) -> np.ndarray:
        return self.start if reverse else self.end

    def driven(self, reverse: bool) -> tuple[Segment, ...]:
        """The segments in driving order."""
        if not reverse:
            return self.segments
        return tuple(s.reversed() for s in self.segments[::-1])

    def rotated(self, k: int) -> Piece:
        """A closed trail entered at the start of its ``k``-th segment."""
        return Piece(self.segments[k:] + self.segments[:k], self.lane_x, self.closed)


def _lane_piece(x: float, lo: float, hi: float) -> Piece:
    return Piece((Segment(Mode.EXPLORE, np.array([[x, lo], [x, hi]])),), lane_x=float(x))
