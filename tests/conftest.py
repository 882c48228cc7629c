"""Shared fixtures: the real data in ../shared/data (skipped with a reason when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_path(*parts: str) -> Path:
    """A path under ../shared/data, or skip the test saying why."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared test data not available: {p} is missing")
    return p


def shared_bvh_files() -> list[Path]:
    """Every BVH under ../shared/data (empty when the folder is absent)."""
    return sorted(SHARED_DATA.rglob("*.bvh")) if SHARED_DATA.exists() else []


def shared_gltf_files() -> list[Path]:
    return sorted([*SHARED_DATA.rglob("*.glb"), *SHARED_DATA.rglob("*.gltf")]) if SHARED_DATA.exists() else []


@pytest.fixture
def bandai():
    """Callable: bandai('walk', 'sad') -> path of that Bandai clip."""

    def get(content: str, style: str) -> Path:
        return shared_path("bandai", f"dataset-1_{content}_{style}_001.bvh")

    return get
