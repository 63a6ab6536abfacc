"""Fixtures of the mapping tests: where the external reference data lives."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SHARED_DATA = REPO / ".." / "shared" / "data"


def _need(sub: str) -> Path:
    path = (SHARED_DATA / sub).resolve()
    if not path.exists():
        pytest.skip(f"external data {path} is absent (see shared/data/SOURCES.md)")
    return path


@pytest.fixture
def intel_dir() -> Path:
    """``shared/data/slam/intel`` (skips when absent)."""
    return _need("slam/intel")


@pytest.fixture
def willow_dir() -> Path:
    """``shared/data/maps/willow_garage`` (skips when absent)."""
    return _need("maps/willow_garage")
