"""The AMCL filter: update triggers, determinism, initialisation, recovery, lost signal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.config import AmclConfig
from hetnav.errors import LocalizationLost
from hetnav.geometry import se2_between, se2_compose
from hetnav.localization import Amcl
from hetnav.mapping.synthetic import scan_at
from hetnav.types import Pose2D

START = Pose2D(3.2, 2.6, 0.4)


def _scan(room, pose: Pose2D, seed: int = 0):
    return scan_at(room[0], pose.as_array(), sigma_m=0.01, rng=np.random.default_rng(seed))


def test_updates_only_after_enough_motion(room):
    amcl = Amcl(room[1], AmclConfig(), rng=np.random.default_rng(0))
    amcl.initialize(START)
    odom = Pose2D(0.0, 0.0, 0.0)
    scan = _scan(room, START)
    assert amcl.update(odom, scan)  # the first scan always updates
    assert not amcl.update(odom, scan)
    assert not amcl.update(Pose2D(0.2, 0.0, 0.0), scan)  # 0.2 m < update_min_d
    assert amcl.update(Pose2D(0.26, 0.0, 0.0), scan)
    assert amcl.update(Pose2D(0.26, 0.0, 0.21), scan)  # turned > update_min_a
    assert amcl.n_updates == 3


def test_tracks_a_drive_through_the_room(room):
    start = Pose2D(1.5, 2.5, 0.1)
    amcl = Amcl(room[1], AmclConfig(), rng=np.random.default_rng(0))
    amcl.initialize(start)
    truth = start.as_array()
    errors = []
    for k in range(40):  # 4 m along the free middle of the room
        truth = se2_compose(truth, np.array([0.1, 0.0, -0.005]))
        odom = se2_between(start.as_array(), truth)  # exact odometry, its frame at the start
        amcl.update(Pose2D.from_array(odom), _scan(room, Pose2D.from_array(truth), k))
        e = amcl.pose_at(Pose2D.from_array(odom))  # carried by odometry between updates
        errors.append(math.hypot(e.x - truth[0], e.y - truth[1]))
    assert max(errors) < 0.05


def test_same_seed_same_filter(room):
    out = []
    for _ in range(2):
        amcl = Amcl(room[1], AmclConfig(), rng=np.random.default_rng(5))
        amcl.initialize(START)
        amcl.update(Pose2D(0, 0, 0), _scan(room, START))
        amcl.update(Pose2D(0.3, 0, 0), _scan(room, START, 1))
        out.append((amcl.particles, amcl.weights))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


def test_initial_gaussian_has_the_given_covariance(room):
    amcl = Amcl(room[1], AmclConfig(max_particles=20000), rng=np.random.default_rng(0))
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.01]])
    amcl.initialize(START, cov)
    p = amcl.particles
    assert p.shape == (20000, 3)
    assert np.cov(p.T) == pytest.approx(cov, abs=4e-3)
    assert amcl.weights.sum() == pytest.approx(1.0)


def test_global_localization_starts_lost_and_on_free_cells(room):
    _, grid = room
    amcl = Amcl(grid, AmclConfig(), rng=np.random.default_rng(0))
    amcl.initialize_global()
    cells = grid.world_to_cell(amcl.particles[:, :2])
    assert np.all(grid.in_bounds(cells))
    assert np.all(grid.trinary()[cells[:, 1], cells[:, 0]] == 0)
    with pytest.raises(LocalizationLost):
        amcl.pose()


def test_global_localization_converges_in_the_room(room):
    cfg = AmclConfig(max_particles=10000, sigma_hit=0.4)
    amcl = Amcl(room[1], cfg, rng=np.random.default_rng(0))
    amcl.initialize_global()
    truth = START.as_array()
    for k in range(15):
        odom = Pose2D(0.3 * k, 0.0, 0.0)
        truth_k = truth + np.array([0.3 * k * math.cos(truth[2]), 0.3 * k * math.sin(truth[2]), 0])
        amcl.update(odom, _scan(room, Pose2D.from_array(truth_k), k))
    est = amcl.pose()
    assert math.hypot(est.x - truth_k[0], est.y - truth_k[1]) < 0.25


def test_a_kidnapped_robot_is_found_again_by_injection(room):
    """Augmented MCL: turning on the spot, then moved across the room without the odometry
    noticing; the injection probability rises, the filter relocalizes and injection stops."""
    cfg = AmclConfig(recovery_alpha_slow=0.001, recovery_alpha_fast=0.3, recovery_reset=False)
    amcl = Amcl(room[1], cfg, rng=np.random.default_rng(0))
    amcl.initialize(START)
    injection = []
    for k in range(34):
        where = START if k < 12 else Pose2D(6.5, 1.0, -2.0)
        truth = Pose2D(where.x, where.y, where.theta + 0.3 * k)
        amcl.update(Pose2D(0.0, 0.0, 0.3 * k), _scan(room, truth, k))
        injection.append(amcl.last_injection_probability)
        if k == 11:
            assert max(injection) == 0.0
    assert max(injection) > 0.5
    est = amcl.pose()
    assert math.hypot(est.x - truth.x, est.y - truth.y) < 0.15
    assert injection[-1] == 0.0


def test_no_particles_is_an_error(room):
    amcl = Amcl(room[1], AmclConfig(), rng=np.random.default_rng(0))
    with pytest.raises(LocalizationLost):
        amcl.update(Pose2D(0, 0, 0), _scan(room, START))


def test_a_map_without_free_cells_is_refused():
    from hetnav.errors import MapFormatError
    from hetnav.types import OccupancyGrid

    grid = OccupancyGrid.from_occupancy(np.ones((10, 10), dtype=bool), 0.05)
    with pytest.raises(MapFormatError, match="no free cell"):
        Amcl(grid, AmclConfig(), rng=np.random.default_rng(0))
