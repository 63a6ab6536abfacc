"""AMCL in closed loop in the simulator: tracking (on the map from ground truth and from
SLAM), global localization and kidnapping in a small world, and the eval / bench commands.

The world: a 9 x 7 m room with four boxes placed without symmetry, so that global
localization has one answer. Each test runs in seconds.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hetnav.cli import main
from hetnav.config import AmclConfig
from hetnav.localization.episode import (
    lidar_band_grid,
    run_global,
    run_kidnap,
    run_tracking,
    slam_map,
)
from hetnav.metrics import rmse
from hetnav.types import Pose2D
from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

#: the sim runs' settings, as ``hetnav eval localization``, with fewer particles
TRIAL_CONFIG = AmclConfig(
    max_particles=8000,
    sigma_hit=0.6,
    recovery_alpha_slow=0.001,
    recovery_alpha_fast=0.3,
    recovery_reset=False,
)


def small_world() -> WorldSpec:
    w, h, t = 9.0, 7.0, 0.2
    walls = (
        Wall(-t, -t / 2, w + t, -t / 2, t, 2.5),
        Wall(-t, h + t / 2, w + t, h + t / 2, t, 2.5),
        Wall(-t / 2, 0.0, -t / 2, h, t, 2.5),
        Wall(w + t / 2, 0.0, w + t / 2, h, t, 2.5),
    )
    boxes = (
        Obstacle("box", 1.8, 1.5, 0.0, 0.8, 0.5, 0.6),
        Obstacle("box", 6.5, 5.2, 0.4, 1.2, 0.4, 0.6),
        Obstacle("box", 3.5, 5.0, 0.0, 0.5, 0.5, 0.6),
        Obstacle("box", 7.2, 1.6, 0.0, 0.6, 1.2, 0.6),
    )
    return WorldSpec(
        name="amcl-room",
        generator=GeneratorInfo("hand", 0, {}),
        extent=Extent(-0.4, -0.4, w + 0.4, h + 0.4),
        walls=walls,
        obstacles=boxes,
        start=Pose2D(0.8, 3.5, 0.0),
        goal=Pose2D(8.2, 3.4, 0.0),
    )


@pytest.fixture(scope="module")
def world():
    spec = small_world()
    return spec, lidar_band_grid(spec)


def test_tracking_on_the_map_from_ground_truth(world):
    spec, grid = world
    tr = run_tracking(spec, grid, AmclConfig(), 0, initial_std=(0.1, math.radians(3)))
    assert len(tr.xy_error_m) >= 20 and tr.collisions == 0
    assert rmse(tr.xy_error_m) <= 0.05
    assert math.degrees(rmse(tr.yaw_error_rad)) <= 1.0
    assert not tr.lost.any()


def test_same_seed_same_episode(world):
    spec, grid = world
    one = run_tracking(spec, grid, AmclConfig(), 3)
    two = run_tracking(spec, grid, AmclConfig(), 3)
    assert np.array_equal(one.estimate, two.estimate)
    assert np.array_equal(one.truth, two.truth)


def test_tracking_on_the_map_from_slam(world):
    spec, _ = world
    grid, log = slam_map(spec, 0)
    assert len(log) > 50
    tr = run_tracking(spec, grid, AmclConfig(), 1, initial_std=(0.1, math.radians(3)))
    assert rmse(tr.xy_error_m) <= 0.05
    assert math.degrees(rmse(tr.yaw_error_rad)) <= 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_global_localization_converges_within_20_updates(world, seed):
    spec, grid = world
    tr = run_global(spec, grid, TRIAL_CONFIG, seed, n_updates=20)
    assert len(tr.xy_error_m) == 20
    assert tr.converged(19), (tr.xy_error_m[-1], math.degrees(tr.yaw_error_rad[-1]))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_kidnapped_robot_is_found_within_30_updates(world, seed):
    spec, grid = world
    tr = run_kidnap(spec, grid, TRIAL_CONFIG, seed, after_updates=30, min_jump_m=4.0)
    k = tr.kidnap_update
    assert tr.converged(k - 1)  # tracked before the jump
    assert tr.xy_error_m[k] >= 3.0  # the jump was not noticed at once
    assert tr.converged(k + 29)


def test_eval_command_writes_exactly_the_issue_figures(world, tmp_path, capsys):
    spec, _ = world
    path = tmp_path / "room.json"
    spec.save(path)
    cfg = tmp_path / "amcl.toml"
    cfg.write_text(
        "max_particles = 4000\nsigma_hit = 0.6\nrecovery_alpha_slow = 0.001\n"
        "recovery_alpha_fast = 0.3\nrecovery_reset = false\n"
    )
    out = tmp_path / "f.json"
    rc = main(
        [
            "eval",
            "localization",
            "--worlds",
            str(path),
            "--trial-worlds",
            str(path),
            "--trials",
            "1",
            "--no-slam",
            "--no-intel",
            "--config",
            str(cfg),
            "--json",
            str(out),
            "--out",
            str(tmp_path),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0 and "Wilson 95%" in text
    figures = json.loads(out.read_text())
    assert set(figures) == {
        "tracking_rmse_m",
        "tracking_rmse_deg",
        "tracking_every_step_rmse_m",
        "tracking_every_step_rmse_deg",
        "global_success_rate",
        "kidnap_success_rate",
        "intel_mean_error_m",
    }
    assert figures["tracking_rmse_m"] <= 0.05 and figures["intel_mean_error_m"] is None


def test_bench_command_writes_the_update_figure(tmp_path, capsys):
    out = tmp_path / "b.json"
    rc = main(
        ["bench", "localization", "--repeat", "3", "--json", str(out), "--out", str(tmp_path)]
    )
    assert rc == 0 and "plain-numpy sensor (reference)" in capsys.readouterr().out
    figures = json.loads(out.read_text())
    assert set(figures) == {"update_5000x60_ms"} and figures["update_5000x60_ms"] > 0
