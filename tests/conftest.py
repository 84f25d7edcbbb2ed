"""Shared fixtures: where the real crack maps live, and skipping without them.

Helpers that test modules import live in their own modules
(``shared_maps``, ``strategies``, ``checkers``), never here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from shared_maps import SKIP_REASON, shared_dir


@pytest.fixture(scope="session")
def crackmaps_dir() -> Path:
    base = shared_dir()
    if base is None:
        pytest.skip(SKIP_REASON)
    return base / "data" / "crackmaps"
