"""Shared fixtures: where the real crack maps live, and skipping without them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    """``$DOUBLECOVER_SHARED`` or ``../shared`` beside the repository root."""
    env = os.environ.get("DOUBLECOVER_SHARED")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared")
    for c in candidates:
        if (c / "data" / "crackmaps").is_dir():
            return c
    return None


def crackmap_paths() -> list[Path]:
    """Every shared real crack map, uniform then gaussian; empty without the data."""
    base = shared_dir()
    if base is None:
        return []
    root = base / "data" / "crackmaps"
    return sorted((root / "uniform").glob("*.png")) + sorted((root / "gaussian").rglob("*.mat"))


@pytest.fixture(scope="session")
def crackmaps_dir() -> Path:
    base = shared_dir()
    if base is None:
        pytest.skip("real crack maps not found: set DOUBLECOVER_SHARED "
                    "or put shared/ beside the repo")
    return base / "data" / "crackmaps"
