"""Shared fixtures: where the real crack maps live, and skipping without them.

Helpers that test modules import live in their own modules
(``shared_maps``, ``strategies``, ``checkers``), never here.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from shared_maps import SKIP_REASON, shared_dir

# CI runs the property tests on Hypothesis's fixed example sequence, so a red run
# means a change broke something, not that this run drew a new rare example; a
# local ``python -m pytest`` keeps drawing fresh examples (and finds new bugs).
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def crackmaps_dir() -> Path:
    base = shared_dir()
    if base is None:
        pytest.skip(SKIP_REASON)
    return base / "data" / "crackmaps"
