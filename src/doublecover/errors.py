"""The error hierarchy: every failure the user can cause or meet is one of these.

The CLI turns each into a one-line message and a non-zero exit code; the
library raises them with concrete messages ("crack 3 leaves the workspace at
(4.90, 1.20)") rather than generic ones.
"""

from __future__ import annotations


class DoubleCoverError(Exception):
    """Base class of every error raised on purpose by doublecover."""


class InvalidScenarioError(DoubleCoverError, ValueError):
    """The input (scenario, crack map, parameters, file) is unusable as given."""


class InfeasiblePlanError(DoubleCoverError):
    """A valid scenario for which no plan satisfying the invariants was found."""


class SolverError(DoubleCoverError):
    """A numerical solver (MPC, matching) failed in a way that cannot be recovered."""


class ObstacleWarning(UserWarning):
    """Input that was planned after a repair: a crack clipped where it meets an obstacle."""
