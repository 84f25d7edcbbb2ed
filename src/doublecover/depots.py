"""Depots: where the robots leave from (``team.depots``) and how they are checked.

A depot is a pose ``(x, y, heading)`` [m, m, rad]; a team has one per robot
or one shared by all (:class:`doublecover.scenario.TeamParams`).  This
module parses the YAML/JSON forms and validates a depot against the ground
it stands on (:func:`check_depots`), the one hook every caller uses: today
against the workspace, with obstacles against the free space.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from doublecover.errors import InvalidScenarioError

Pose = tuple[float, float, float]

_WHAT = "team.depots ([x, y, heading], or one such pose per robot)"


def fmt_xy(p: np.ndarray) -> str:
    """``(4.900, 1.200)``; far-off points in short exponent form."""
    if np.all(np.abs(p) < 1e6):
        return f"({p[0]:.3f}, {p[1]:.3f})"
    return f"({p[0]:.4g}, {p[1]:.4g})"


def depot_rows(value: Any) -> np.ndarray:
    """A (K >= 1, 3) float array of finite poses, else a one-line error."""
    try:
        poses = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidScenarioError(f"{_WHAT} must be a list of 3-number rows") from None
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
        raise InvalidScenarioError(f"{_WHAT} must be a list of 3-number rows")
    if not np.all(np.isfinite(poses)):
        raise InvalidScenarioError(f"{_WHAT} must hold only finite numbers")
    return poses


def parse_depots(value: Any) -> tuple[Pose, ...]:
    """The poses of a ``team.depots`` entry: one ``[x, y, heading]`` (shared) or a list.

    >>> parse_depots([1, 2, 0.5])
    ((1.0, 2.0, 0.5),)
    >>> parse_depots([[1, 2, 0], [3, 4, 0]])
    ((1.0, 2.0, 0.0), (3.0, 4.0, 0.0))
    """
    rows = value
    if isinstance(value, (list, tuple)) and value and not any(
            isinstance(v, (list, tuple)) for v in value):
        rows = [value]  # one shared pose
    if not isinstance(rows, (list, tuple)) or any(
            isinstance(v, bool) or (isinstance(v, (list, tuple))
                                    and any(isinstance(x, (bool, str)) for x in v))
            for v in rows):
        raise InvalidScenarioError(f"{_WHAT} must be a list of 3-number rows")
    return tuple((float(x), float(y), float(h)) for x, y, h in depot_rows(rows))


def check_depots(poses: np.ndarray, free: Polygon, *, shared: bool = False,
                 label: str = "depot", where: str = "the site") -> None:
    """Refuse a depot whose position lies outside the free space ``free``.

    The one place where depots are validated against the ground they stand
    on: the scenario calls it with the workspace; the obstacle stage calls it
    with the workspace less the inflated obstacles (and its own ``where``,
    e.g. ``"the free space (inside an obstacle)"``).

    Raises
    ------
    InvalidScenarioError
        Naming the depot: ``depot 1 at (9.000, 1.000) is outside the site``.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> check_depots(np.array([[9.0, 1.0, 0.0]]), box(0, 0, 4, 4), shared=True)
    Traceback (most recent call last):
    ...
    doublecover.errors.InvalidScenarioError: the shared depot at (9.000, 1.000) is outside the site
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    tol = 1e-9 * max(1.0, math.sqrt(max(free.area, 0.0)))
    inside = shapely.contains_xy(free.buffer(tol), poses[:, 0], poses[:, 1])
    if not inside.all():
        k = int(np.argmin(inside))
        name = f"the shared {label}" if shared else f"{label} {k}"
        raise InvalidScenarioError(f"{name} at {fmt_xy(poses[k, :2])} is outside {where}")


__all__ = ["Pose", "check_depots", "depot_rows", "fmt_xy", "parse_depots"]
