"""The one robot palette: robot ``i`` has the same colour in every picture.

Used by :mod:`~doublecover.plotting.plan` and :mod:`~doublecover.plotting.simulation`.

Examples
--------
>>> robot_color(0), robot_color(len(ROBOT_COLORS))
('tab:blue', 'tab:blue')
"""

from __future__ import annotations

#: Robot colours in order, cycled for larger teams (matplotlib's tab colours, no red:
#: red is the filled crack and the service path).
ROBOT_COLORS = ("tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown",
                "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def robot_color(i: int) -> str:
    """Colour of robot ``i`` (0-based), cycling through :data:`ROBOT_COLORS`."""
    return ROBOT_COLORS[i % len(ROBOT_COLORS)]
