"""The RBPF SLAM on synthetic worlds: resampling, the scan matcher, a closed loop,
determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import ndimage

from hetnav.config import OdometryNoiseConfig, SlamConfig
from hetnav.geometry import se2_between
from hetnav.mapping.metrics import ate_rmse, cell_agreement
from hetnav.mapping.slam import RbpfSlam, run_slam
from hetnav.mapping.synthetic import drive, room_segments, scan_at
from hetnav.types import OccupancyGrid, Pose2D

#: a 12 m x 10 m room with a 4 m x 4 m block in the middle and two boxes
BOXES = ((4.0, 3.0, 8.0, 7.0), (1.0, 8.0, 1.6, 8.6), (10.2, 1.0, 11.0, 1.5))
SEGS = room_segments(12.0, 10.0, boxes=BOXES)


def loop_poses(laps: float = 1.25, step_m: float = 0.1) -> np.ndarray:
    """A path round the block (a rounded rectangle 2 m off it), ``laps`` times."""
    cx, cy, hw, hh, r = 6.0, 5.0, 3.5, 3.5, 1.0
    pts = []
    for a in np.linspace(0, 2 * np.pi, 400, endpoint=False):
        # a superellipse-like rounded rectangle
        c, s = math.cos(a), math.sin(a)
        x = cx + np.sign(c) * (hw - r + r * abs(c) ** 0.3) * min(1.0, abs(c) * 4)
        y = cy + np.sign(s) * (hh - r + r * abs(s) ** 0.3) * min(1.0, abs(s) * 4)
        pts.append((x, y))
    pts = np.array(pts)
    seg = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    s_acc = np.concatenate([[0], np.cumsum(seg)])
    total = s_acc[-1]
    s_q = np.arange(0, laps * total, step_m) % total
    x = np.interp(s_q, s_acc, np.append(pts[:, 0], pts[0, 0]))
    y = np.interp(s_q, s_acc, np.append(pts[:, 1], pts[0, 1]))
    th = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    return np.stack([x, y, th], -1)


def test_the_matcher_pulls_a_pose_back() -> None:
    """One particle, a map from exact scans; a new scan whose odometry is 0.15 m and 6 deg
    off is matched back to within 2 cm and 0.3 deg."""
    cfg = SlamConfig(particles=1, linear_update_m=0.0, angular_update_rad=0.0)
    cfg = replace(cfg, noise_xy_per_m=0, noise_xy_per_rad=0, noise_th_per_m=0, noise_th_per_rad=0)
    slam = RbpfSlam(cfg, rng=np.random.default_rng(0), initial_pose=Pose2D(2.0, 1.5, 0.3))
    for p in ([2.0, 1.5, 0.3], [2.5, 1.6, 0.4], [3.0, 1.6, 0.5]):
        slam.process(np.array(p), scan_at(SEGS, np.array(p), beams=360))
    truth = np.array([3.4, 1.7, 0.45])
    odo = truth + np.array([0.12, -0.09, math.radians(6.0)])
    slam.process(odo, scan_at(SEGS, truth, beams=360))
    e = se2_between(truth, slam.poses[0])
    assert math.hypot(e[0], e[1]) < 0.02 and abs(math.degrees(e[2])) < 0.3


@pytest.fixture(scope="module")
def loop_run():
    truth = loop_poses()
    noise = OdometryNoiseConfig(alpha1=0.05, alpha2=0.05, alpha3=0.05, alpha4=0.01)
    log = drive(SEGS, truth, np.random.default_rng(5), noise=noise, sigma_m=0.01, beams=360)
    cfg = SlamConfig(particles=8, linear_update_m=0.3, angular_update_rad=0.2)
    res = run_slam(log, cfg, rng=np.random.default_rng(1), initial_pose=Pose2D(*truth[0]))
    return truth, log, cfg, res


def test_a_short_simulated_loop_closes(loop_run) -> None:
    truth, log, _, res = loop_run
    odo_ate = ate_rmse(log.odometry, truth)
    slam_ate = ate_rmse(res.poses, truth)
    assert odo_ate > 0.3  # the odometry alone drifts
    assert slam_ate < 0.05
    # at every update, the lap's end (back at the start) included, the estimate is within
    # 3 cm and 1 deg of the truth: the loop closes
    e = se2_between(truth[res.updated], res.poses[res.updated])
    assert np.hypot(e[:, 0], e[:, 1]).max() < 0.03
    assert np.abs(e[:, 2]).max() < math.radians(1.0)
    assert res.updated.sum() < len(log)  # thresholds skip scans between updates


def test_the_map_of_the_loop_matches_the_room(loop_run) -> None:
    _, _, _, res = loop_run
    res_m = 0.05
    h, w = 220, 260
    iy, ix = np.indices((h, w))
    g = OccupancyGrid(np.zeros((h, w), dtype=np.float32), res_m, Pose2D(-0.5, -0.5))
    c = g.cell_to_world(np.stack([ix, iy], -1))
    x, y = c[..., 0], c[..., 1]
    # the room's walls and the boxes as solid 10 cm thick bodies: a cell is free when its
    # centre is in the room and outside every box, occupied when within 10 cm of that
    free = (x > 0) & (x < 12) & (y > 0) & (y < 10)
    for x0, y0, x1, y1 in BOXES:
        free &= ~((x > x0) & (x < x1) & (y > y0) & (y < y1))
    near = ndimage.distance_transform_edt(~free) * res_m <= 0.1
    occ = near & ~free
    truth = OccupancyGrid.from_occupancy(occ, res_m, Pose2D(-0.5, -0.5), known=occ | free)
    agree, n = cell_agreement(res.grid, truth)
    assert n > 20_000 and agree > 0.98


def test_same_seed_same_result_bit_for_bit(loop_run) -> None:
    truth, log, cfg, res = loop_run
    short = log.subset(80)
    a = run_slam(short, cfg, rng=np.random.default_rng(1), initial_pose=Pose2D(*truth[0]))
    b = run_slam(short, cfg, rng=np.random.default_rng(1), initial_pose=Pose2D(*truth[0]))
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.grid.log_odds, b.grid.log_odds)
    c = run_slam(short, cfg, rng=np.random.default_rng(2), initial_pose=Pose2D(*truth[0]))
    assert not np.array_equal(a.poses, c.poses)


def test_parallel_matching_gives_the_same_result(loop_run) -> None:
    truth, log, cfg, _ = loop_run
    short = log.subset(60)
    a = run_slam(short, cfg, rng=np.random.default_rng(1), initial_pose=Pose2D(*truth[0]))
    b = run_slam(
        short, replace(cfg, parallel=True), rng=np.random.default_rng(1),
        initial_pose=Pose2D(*truth[0]),
    )  # fmt: skip
    np.testing.assert_array_equal(a.poses, b.poses)


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="tile_cells"):
        SlamConfig(tile_cells=48)
    with pytest.raises(ValueError, match="particles"):
        SlamConfig(particles=0)
