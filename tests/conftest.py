"""Shared fixtures: small hand-built worlds with known geometry, and hypothesis profiles."""

from __future__ import annotations

from pathlib import Path

import pytest

from hetnav.testing import load_hypothesis_profile
from hetnav.types import Pose2D
from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

load_hypothesis_profile("dev")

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


@pytest.fixture(scope="session")
def map_cache(tmp_path_factory) -> Path:
    """One SLAM map cache for the whole run (tests never write to the user's own)."""
    return tmp_path_factory.mktemp("hetnav-maps")


@pytest.fixture
def make_room():
    """Factory for :func:`room` worlds."""
    return room


@pytest.fixture
def cli(capsys):
    """Run ``hetnav ARGV...`` in-process: returns ``(exit code, stdout, stderr)``."""
    from hetnav.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        rc = main(list(argv))
        out, err = capsys.readouterr()
        return rc, out, err

    return run
