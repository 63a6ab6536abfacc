"""Exploration and SLAM in the simulator: a small room is toured, mapped and scored."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hetnav.cli import main
from hetnav.mapping.explore import SIM_SLAM, coverage_tour, explore_and_map, lidar_band
from hetnav.mapping.mapio import read_map
from hetnav.mapping.metrics import ate_rmse, cell_agreement
from hetnav.worldgen import generate
from hetnav.worldgen.groundtruth import occupancy_grid


@pytest.fixture(scope="module")
def small_world():
    """A 7 m x 6 m office floor with two rooms and a piece of furniture."""
    return generate("office", 1, width_m=7.0, height_m=6.0, furniture=1)


@pytest.fixture(scope="module")
def mapped(small_world):
    cfg = replace(SIM_SLAM, particles=8)
    return explore_and_map(small_world, slam_config=cfg, seed=0)


def test_the_tour_covers_the_free_space_and_comes_home(small_world) -> None:
    tour = coverage_tour(small_world)
    start = np.array([small_world.start.x, small_world.start.y])
    assert np.linalg.norm(tour[0] - start) < 0.05 and np.linalg.norm(tour[-1] - start) < 0.05
    # every free cell is within 3.5 m of the tour (well inside the 12 m LiDAR range)
    g = occupancy_grid(small_world, 0.1, (0.0, 0.6))
    iy, ix = np.nonzero(g.log_odds < 0)
    cells = g.cell_to_world(np.stack([ix, iy], -1))
    d = np.min(np.linalg.norm(cells[:, None, :] - tour[None, ::5, :], axis=2), axis=1)
    assert d.max() < 3.5


def test_slam_trajectory_and_map_match_ground_truth(small_world, mapped) -> None:
    ex, res = mapped
    assert ex.collisions == 0
    assert len(ex.log) == len(ex.truth) > 100
    assert ate_rmse(ex.log.odometry, ex.truth) > ate_rmse(res.poses, ex.truth)
    assert ate_rmse(res.poses, ex.truth) < 0.05
    truth = occupancy_grid(small_world, res.grid.resolution, lidar_band())
    agree, n = cell_agreement(res.grid, truth)
    assert n > 5000 and agree > 0.98


def test_map_build_cli_writes_map_png_and_figures(small_world, tmp_path: Path, capsys) -> None:
    world = tmp_path / "room.json"
    small_world.save(world)
    out = tmp_path / "room_map.yaml"
    rc = main(["map", "build", str(world), "-o", str(out), "--particles", "4", "--no-progress",
               "--json", str(tmp_path / "f.json")])  # fmt: skip
    assert rc == 0
    grid, _ = read_map(out)
    assert (grid.trinary() == 1).sum() > 200
    assert out.with_suffix(".png").stat().st_size > 1000
    assert out.with_name("room_map.trajectory.txt").exists()
    fig = json.loads((tmp_path / "f.json").read_text())
    assert fig["ate_rmse_m"] < 0.1 and fig["cell_agreement"] > 0.95
    assert "cell agreement" in capsys.readouterr().out
