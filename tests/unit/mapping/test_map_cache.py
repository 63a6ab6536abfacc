"""The per-world initial-map cache (hetnav.mapping.cache)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

import hetnav.mapping.explore as explore
from hetnav.config import SimConfig
from hetnav.errors import SimulationError
from hetnav.mapping.cache import initial_map, map_key
from hetnav.mapping.explore import SIM_SLAM
from hetnav.types import OccupancyGrid, Pose2D


@pytest.fixture
def fake_slam(monkeypatch):
    """explore_and_map replaced by a counter returning a fixed grid."""
    calls = []

    def fake(spec, **kw):
        calls.append(spec.name)
        lo = np.full((20, 30), -2.0, np.float32)
        lo[5, 7] = 3.0
        return None, SimpleNamespace(grid=OccupancyGrid(lo, 0.05, Pose2D(-1.0, -2.0, 0.0)))

    monkeypatch.setattr(explore, "explore_and_map", fake)
    return calls


def test_second_call_reads_the_cache_bit_for_bit(make_room, tmp_path, fake_slam):
    spec = make_room()
    a, ia = initial_map(spec, "slam", cache_dir=tmp_path)
    b, ib = initial_map(spec, "slam", cache_dir=tmp_path)
    assert fake_slam == ["test-room"]
    assert not ia.cached and ib.cached and ia.key == ib.key
    assert np.array_equal(a.log_odds, b.log_odds) and a.origin == b.origin
    assert a.resolution == b.resolution


def test_key_follows_the_world_and_the_settings(make_room):
    a, b = make_room(), make_room(size_m=9.0)
    sim = SimConfig(render_camera=False)
    assert map_key(a, sim, SIM_SLAM) != map_key(b, sim, SIM_SLAM)
    assert map_key(a, sim, SIM_SLAM) != map_key(a, sim, replace(SIM_SLAM, particles=7))
    assert map_key(a, sim, SIM_SLAM) == map_key(make_room(), sim, SIM_SLAM)


def test_a_corrupt_cache_file_is_rebuilt(make_room, tmp_path, fake_slam):
    spec = make_room()
    _, info = initial_map(spec, "slam", cache_dir=tmp_path)
    (tmp_path / f"{info.key}.npz").write_bytes(b"not a zip")
    _, again = initial_map(spec, "slam", cache_dir=tmp_path)
    assert not again.cached and len(fake_slam) == 2


def test_failed_exploration_falls_back_to_ground_truth_and_says_so(
    make_room, tmp_path, monkeypatch
):
    def stuck(spec, **kw):
        raise SimulationError("the exploring robot is stuck")

    monkeypatch.setattr(explore, "explore_and_map", stuck)
    grid, info = initial_map(make_room(), "slam", cache_dir=tmp_path)
    assert info.source == "ground_truth" and "stuck" in info.note
    assert grid.occupied().any()


def test_empty_map_is_all_free(make_room):
    grid, info = initial_map(make_room(), "empty")
    assert info.source == "empty" and not grid.occupied().any()
    assert (grid.trinary() == 0).all()
