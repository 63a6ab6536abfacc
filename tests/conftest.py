"""Shared fixtures: small hand-built worlds with known geometry, and hypothesis profiles."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from hetnav.types import Pose2D
from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

settings.register_profile("dev", max_examples=30, deadline=None)
settings.register_profile(
    "ci",
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def room(
    size_m: float = 10.0,
    obstacles: tuple[Obstacle, ...] = (),
    *,
    start: Pose2D | None = None,
    goal: Pose2D | None = None,
    thickness: float = 0.2,
    height: float = 2.5,
) -> WorldSpec:
    """A square room ``[-size/2, size/2]^2`` (inner faces) with four walls."""
    h = size_m / 2
    t = thickness
    walls = (
        Wall(-h - t, -h - t / 2, h + t, -h - t / 2, t, height),
        Wall(-h - t, h + t / 2, h + t, h + t / 2, t, height),
        Wall(-h - t / 2, -h, -h - t / 2, h, t, height),
        Wall(h + t / 2, -h, h + t / 2, h, t, height),
    )
    return WorldSpec(
        name="test-room",
        generator=GeneratorInfo("hand", 0, {}),
        extent=Extent(-h - t - 0.1, -h - t - 0.1, h + t + 0.1, h + t + 0.1),
        walls=walls,
        obstacles=tuple(obstacles),
        start=start or Pose2D(0.0, 0.0, 0.0),
        goal=goal or Pose2D(h - 1.0, h - 1.0, 0.0),
    )


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"external data folder {SHARED_DATA} is absent (see shared/data/SOURCES.md)")
    return SHARED_DATA


@pytest.fixture
def make_room():
    """Factory for :func:`room` worlds."""
    return room
