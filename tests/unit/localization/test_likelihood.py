"""The likelihood-field sensor model: beam selection, the numba kernel against the numpy
reference, and a preference for the true pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.config import AmclConfig
from hetnav.localization.likelihood import LikelihoodField, select_beams
from hetnav.mapping.synthetic import scan_at
from hetnav.types import LaserScan, Pose2D

TRUE_POSE = np.array([3.2, 2.6, 0.4])


def test_select_beams_subsamples_as_amcl_and_drops_beams_without_a_return():
    cfg = AmclConfig()  # max_beams 60
    r = np.full(360, 3.0, dtype=np.float32)
    assert len(select_beams(LaserScan(r, -math.pi, math.pi / 180, 0.12, 12.0), cfg)) == 60
    r180 = np.full(180, 3.0, dtype=np.float32)
    b = select_beams(LaserScan(r180, -math.pi / 2, math.pi / 180, 0.0, 80.0), cfg)
    assert len(b) == 60  # step (180 - 1) // 59 = 3
    assert b.bearings_rad[1] - b.bearings_rad[0] == pytest.approx(3 * math.pi / 180)
    r = np.array([1.0, np.inf, -np.inf, np.nan, 12.0, 0.05, 2.0], dtype=np.float32)
    b = select_beams(LaserScan(r, 0.0, 0.1, 0.12, 12.0), AmclConfig(max_beams=60))
    assert b.ranges_m.tolist() == [1.0, 2.0]
    assert b.bearings_rad == pytest.approx([0.0, 0.6])
    # laser_max_range below the scan's range_max cuts beams and sets the z_rand scale
    b = select_beams(LaserScan(r, 0.0, 0.1, 0.12, 12.0), AmclConfig(laser_max_range=1.5))
    assert b.ranges_m.tolist() == [1.0] and b.range_max_m == 1.5


def test_numba_kernel_equals_the_numpy_reference(room):
    seg, grid = room
    field = LikelihoodField(grid, AmclConfig())
    beams = select_beams(scan_at(seg, TRUE_POSE), AmclConfig())
    rng = np.random.default_rng(0)
    # particles everywhere, some with beams ending off the map
    p = np.column_stack(
        [rng.uniform(-3, 11, 3000), rng.uniform(-3, 9, 3000), rng.uniform(-np.pi, np.pi, 3000)]
    )
    before = p.copy()
    fast = field.log_likelihood(p, beams)
    ref = field.log_likelihood_numpy(p, beams)
    assert np.array_equal(p, before)  # inputs are not modified
    # float32 table against float64 formula
    assert fast == pytest.approx(ref, abs=1e-4 * len(beams))
    laser = Pose2D(0.2, -0.1, 0.3)
    assert field.log_likelihood(p, beams, laser) == pytest.approx(
        field.log_likelihood_numpy(p, beams, laser), abs=1e-4 * len(beams)
    )


def test_a_beam_off_the_map_counts_as_the_capped_distance(room):
    _, grid = room
    cfg = AmclConfig()
    field = LikelihoodField(grid, cfg)
    beams = select_beams(LaserScan(np.array([50.0], np.float32), 0.0, 0.1, 0.0, 200.0), cfg)
    ll = field.log_likelihood(np.array([[4.0, 3.0, 0.0]]), beams)
    expected = math.log(
        cfg.z_hit * math.exp(-(cfg.laser_likelihood_max_dist**2) / (2 * cfg.sigma_hit**2))
        + cfg.z_rand / 100.0
    )
    assert ll[0] == pytest.approx(expected, rel=1e-6)


def test_the_distance_field_is_capped_and_zero_on_obstacles(room):
    _, grid = room
    field = LikelihoodField(grid, AmclConfig(laser_likelihood_max_dist=1.0))
    d = field.distance_m
    assert d.max() == pytest.approx(1.0)
    assert np.all(d[grid.occupied()] == 0)
    assert not d.flags.writeable


@pytest.mark.parametrize("shift", [(0.1, 0, 0), (0, -0.1, 0), (0.25, 0.25, 0), (0, 0, 0.05)])
def test_the_sensor_model_prefers_the_true_pose(room, shift):
    seg, grid = room
    cfg = AmclConfig()
    field = LikelihoodField(grid, cfg)
    scan = scan_at(seg, TRUE_POSE, sigma_m=0.01, rng=np.random.default_rng(3))
    beams = select_beams(scan, cfg)
    poses = np.stack([TRUE_POSE, TRUE_POSE + np.array(shift)])
    ll = field.log_likelihood(poses, beams)
    assert ll[0] > ll[1]


def test_the_true_pose_is_the_best_over_a_neighbourhood(room):
    seg, grid = room
    cfg = AmclConfig()
    field = LikelihoodField(grid, cfg)
    beams = select_beams(scan_at(seg, TRUE_POSE), cfg)
    g = np.linspace(-0.3, 0.3, 13)
    dx, dy, dth = np.meshgrid(g, g, np.radians(np.linspace(-6, 6, 7)), indexing="ij")
    poses = TRUE_POSE + np.column_stack([dx.ravel(), dy.ravel(), dth.ravel()])
    best = poses[int(np.argmax(field.log_likelihood(poses, beams)))]
    assert np.hypot(*(best[:2] - TRUE_POSE[:2])) <= 0.05 * math.sqrt(2) + 1e-9  # a map cell
    assert abs(best[2] - TRUE_POSE[2]) <= math.radians(2.0)
