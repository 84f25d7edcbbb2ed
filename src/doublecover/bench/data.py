"""Where the shared real crack maps are, and how the paper's setup reads them.

The maps are never copied into the project: they are found through
``$DOUBLECOVER_SHARED`` (a folder holding ``data/crackmaps``) or as
``../shared`` beside the repository (or the current folder).
"""

from __future__ import annotations

import os
from pathlib import Path

from doublecover.errors import InvalidScenarioError


def shared_dir() -> Path | None:
    """The shared folder holding ``data/crackmaps``, or None when absent."""
    env = os.environ.get("DOUBLECOVER_SHARED")
    here = Path(__file__).resolve()
    candidates = [Path(env)] if env else []
    candidates += [here.parents[3].parent / "shared", Path.cwd().parent / "shared",
                   Path.cwd() / "shared"]
    for c in candidates:
        if (c / "data" / "crackmaps").is_dir():
            return c
    return None


def crackmaps_dir() -> Path:
    """``shared/data/crackmaps``; a clear error when it cannot be found."""
    base = shared_dir()
    if base is None:
        raise InvalidScenarioError(
            "the shared crack maps were not found: set DOUBLECOVER_SHARED to the folder "
            "holding data/crackmaps, or put shared/ beside the repository")
    return base / "data" / "crackmaps"


def all_maps() -> list[Path]:
    """Every shared map: the uniform PNGs, then the gaussian .mat files."""
    root = crackmaps_dir()
    return sorted((root / "uniform").glob("*.png")) + sorted((root / "gaussian").rglob("*.mat"))


def map_label(path: Path) -> tuple[str, int]:
    """(distribution, density) from a shared map's file name."""
    stem = path.stem
    parts = stem.split("_")
    if stem.startswith("myCrackGauss"):
        return "gaussian", int(parts[2])
    return "uniform", int(parts[1])
