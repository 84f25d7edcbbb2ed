"""The realised closed trajectory: work segments and the joints between them.

:class:`Chain` is what the realiser (:mod:`doublecover.routing.realise`)
builds, the polish (:mod:`doublecover.routing.polish`) reorders and the
split (:mod:`doublecover.routing.split`) cuts into robot paths.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from doublecover.scenario import RobotParams
from doublecover.trajectory import Segment

__all__ = ["CONNECTION", "HOP", "TRANSIT_JOINT", "Chain", "Tour", "Variant"]

#: Joint kinds: a hop between lanes of one cell (part of the sweep), a
#: connection (a discontinuity the tour forced), a transit (a matching
#: edge of G_sim, realised as a straight move).
HOP, CONNECTION, TRANSIT_JOINT = "hop", "connection", "transit"

Tour = Sequence[tuple[int, int, int]]


@dataclass(frozen=True)
class Chain:
    """A closed trajectory as alternating work segments and joints.

    Attributes
    ----------
    works : tuple of Segment
        Lanes (explore) and crack edges (service), in tour order.
    joints : tuple of Segment
        ``joints[k]`` (transit or explore mode, possibly of zero length) goes
        from the end of ``works[k]`` to the start of ``works[(k + 1) % n]``.
    joint_kinds : tuple of str
        ``"hop"``, ``"connection"`` or ``"transit"`` for each joint.
    """

    works: tuple[Segment, ...]
    joints: tuple[Segment, ...]
    joint_kinds: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.works)

    @property
    def length(self) -> float:
        """Length of the closed trajectory [m]."""
        return float(sum(s.length for s in self.works) + sum(s.length for s in self.joints))

    def connection_lengths(self) -> np.ndarray:
        """(n,) length of each joint that is a connection, 0 for other joints [m]."""
        return np.array([j.length if k == CONNECTION else 0.0
                         for j, k in zip(self.joints, self.joint_kinds, strict=True)])

    def signature(self) -> bytes:
        """SHA-256 of the chain's content (every segment's mode, edge, wait and points,
        every joint kind): equal chains have equal signatures, so work done on a chain
        (its split) can be kept by it."""
        h = hashlib.sha256()
        for seg in (*self.works, *self.joints):
            h.update(f"{seg.mode.value}|{seg.edge}|{seg.wait!r}|{len(seg.xy)}|".encode())
            h.update(np.ascontiguousarray(seg.xy, dtype=float).tobytes())
            if seg.crack is not None:
                h.update(b"c%d|" % len(seg.crack))
                h.update(np.ascontiguousarray(seg.crack, dtype=float).tobytes())
        h.update("|".join(self.joint_kinds).encode())
        return h.digest()

    def durations(self, robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        """Nominal durations of works and joints, two (n,) arrays [s]."""
        return (np.array([s.duration(robot) for s in self.works]),
                np.array([s.duration(robot) for s in self.joints]))


@dataclass(frozen=True)
class Variant:
    start: np.ndarray
    end: np.ndarray
    works: tuple[Segment, ...]
    hops: tuple[Segment, ...]  # len(works) - 1 hops inside the item

    @functools.cached_property
    def inner(self) -> float:
        """Length of the hops inside the item [m]; the works are alike in every variant."""
        return float(sum(h.length for h in self.hops))


