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
from doublecover.trajectory import Mode, Segment

__all__ = ["CONNECTION", "HOP", "TRANSIT_JOINT", "Chain", "Tour", "Variant", "join_pieces"]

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
        segs = (*self.works, *self.joints)
        # One line per segment fixes how the stream of coordinates below splits.
        head = "\n".join(f"{seg.mode.value}|{seg.edge}|{seg.wait!r}|{len(seg.xy)}|"
                         f"{-1 if seg.crack is None else len(seg.crack)}" for seg in segs)
        h = hashlib.sha256(head.encode())
        h.update(b"#" + "|".join(self.joint_kinds).encode() + b"#")
        arrays = [seg.xy for seg in segs] + [seg.crack for seg in segs if seg.crack is not None]
        if arrays:  # every one (K, 2) float (Segment makes them so)
            h.update(np.concatenate(arrays).tobytes())
        return h.digest()

    def durations(self, robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        """Nominal durations of works and joints, two (n,) arrays [s]."""
        return (np.array([s.duration(robot) for s in self.works]),
                np.array([s.duration(robot) for s in self.joints]))

    def subdivided(self, piece: float) -> Chain:
        """The chain with every lane longer than ``piece`` [m] cut into equal pieces.

        The pieces of a lane are joined by zero-length hops, so the split
        (:func:`doublecover.routing.split.split_chain`) may cut inside a lane:
        the robots' shares then move by pieces instead of whole lanes.  The
        lane's own end points are kept exactly; :func:`join_pieces` makes one
        work again of the pieces a robot drives in a row.

        >>> lane = Segment(Mode.EXPLORE, np.array([[1.0, 0.0], [1.0, 2.0]]), edge=4)
        >>> back = Segment(Mode.TRANSIT, np.array([[1.0, 2.0], [1.0, 0.0]]))
        >>> fine = Chain((lane,), (back,), (CONNECTION,)).subdivided(0.75)
        >>> [w.xy[:, 1].round(3).tolist() for w in fine.works]
        [[0.0, 0.667], [0.667, 1.333], [1.333, 2.0]]
        >>> fine.joint_kinds
        ('hop', 'hop', 'connection')
        """
        works: list[Segment] = []
        joints: list[Segment] = []
        kinds: list[str] = []
        for w, j, kind in zip(self.works, self.joints, self.joint_kinds, strict=True):
            if w.mode is Mode.EXPLORE and len(w.xy) == 2 and w.length > piece:
                m = int(np.ceil(w.length / piece))
                pts = w.xy[0] + np.linspace(0.0, 1.0, m + 1)[:, None] * (w.xy[1] - w.xy[0])
                pts[0], pts[-1] = w.xy[0], w.xy[1]
                for i in range(m):
                    works.append(Segment(Mode.EXPLORE, pts[i:i + 2], edge=w.edge))
                    if i + 1 < m:
                        joints.append(Segment(Mode.EXPLORE, pts[[i + 1, i + 1]], edge=w.edge))
                        kinds.append(HOP)
            else:
                works.append(w)
            joints.append(j)
            kinds.append(kind)
        return Chain(tuple(works), tuple(joints), tuple(kinds))

    def piece_joints(self) -> np.ndarray:
        """(n,) bool: which joints join two pieces of one lane (:meth:`subdivided`)."""
        n = len(self)
        return np.array([_is_piece_joint(self.works[i], self.joints[i], self.joint_kinds[i],
                                         self.works[(i + 1) % n]) for i in range(n)], dtype=bool)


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


def join_pieces(works: Sequence[Segment], joints: Sequence[Segment], kinds: Sequence[str]
                ) -> tuple[list[Segment], list[Segment], list[str]]:
    """An open path (``joints[i]`` after ``works[i]``) with the pieces of each lane
    driven in a row as one work again (:meth:`Chain.subdivided`).

    Two consecutive works are pieces of one lane when the joint between them is a
    zero-length hop, both are straight explore segments of the same edge on one
    vertical line in one direction, and the first ends where the second starts.

    >>> a = Segment(Mode.EXPLORE, np.array([[1.0, 0.0], [1.0, 0.5]]), edge=2)
    >>> b = Segment(Mode.EXPLORE, np.array([[1.0, 0.5], [1.0, 2.0]]), edge=2)
    >>> hop = Segment(Mode.EXPLORE, np.array([[1.0, 0.5], [1.0, 0.5]]), edge=2)
    >>> works, joints, kinds = join_pieces([a, b], [hop], [HOP])
    >>> [w.xy.tolist() for w in works], joints
    ([[[1.0, 0.0], [1.0, 2.0]]], [])
    """
    out_w, out_j, out_k = list(works[:1]), [], []
    for w, j, kind in zip(works[1:], joints, kinds, strict=True):
        if _is_piece_joint(out_w[-1], j, kind, w):
            out_w[-1] = Segment(Mode.EXPLORE, np.vstack([out_w[-1].xy[0], w.xy[1]]), edge=w.edge)
        else:
            out_w.append(w)
            out_j.append(j)
            out_k.append(kind)
    return out_w, out_j, out_k


def _is_piece_joint(a: Segment, joint: Segment, kind: str, b: Segment) -> bool:
    return kind == HOP and joint.length == 0.0 and _continues(a, b)


def _continues(a: Segment, b: Segment) -> bool:
    """Whether ``b`` goes on straight from ``a`` along one lane (see :func:`join_pieces`)."""
    if not (a.mode is b.mode is Mode.EXPLORE and len(a.xy) == len(b.xy) == 2
            and a.edge is not None and a.edge == b.edge):
        return False
    (ax0, ay0), (ax1, ay1) = a.xy.tolist()
    (bx0, by0), (bx1, by1) = b.xy.tolist()
    return (ax0 == ax1 == bx0 == bx1 and ay1 == by0
            and ((ay0 < ay1 and by0 < by1) or (ay0 > ay1 and by0 > by1)))
