import math

import numpy as np
import pytest

from hetnav.config import FusionConfig, LidarConfig
from hetnav.fusion.ekf import RangeBearingEKF
from hetnav.fusion.fuser import HeterogeneousFusion, complementary_correct
from hetnav.fusion.measurements import CameraObject, polar_from
from hetnav.types import LaserScan, Pose2D


def test_bearing_residual_is_wrapped():
    f = RangeBearingEKF(np.array([-3.0, 0.01]), 0.5)
    before = f.xy.copy()
    # a bearing of -pi + 0.003 is the same direction as pi - 0.003
    f.update(np.array([3.0, -math.pi + 0.003]), np.diag([0.01, 0.001]), np.zeros(2), 0.0)
    assert np.linalg.norm(f.xy - before) < 0.05


def _wall_cloud(x_m: float, half_w: float = 0.3) -> np.ndarray:
    ys = np.arange(-half_w, half_w + 1e-9, 0.04)
    zs = np.arange(0.02, 1.0, 0.04)
    yy, zz = np.meshgrid(ys, zs)
    return np.column_stack([np.full(yy.size, x_m), yy.ravel(), zz.ravel()])


def _object(cloud, camera_xy=(0.2, 0.0), camera_z=0.5, plane=0.3, roi=0.12):
    m = np.abs(cloud[:, 2] - plane) <= roi
    c = cloud[m, :2].mean(axis=0) if m.any() else cloud[:, :2].mean(axis=0)
    return CameraObject(
        cloud=cloud,
        roi=m,
        z=polar_from(np.zeros(2), 0.0, c[None])[0],
        in_plane=bool(m.any()),
        depth_m=float(c[0]),
        camera_xy=np.asarray(camera_xy, float),
        camera_z=camera_z,
        instance=0,
    )


def _scan_of_wall(x_m: float, half_w: float, lidar: LidarConfig) -> LaserScan:
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    r = np.full(lidar.beams, np.inf)
    hit = (np.abs(x_m * np.tan(ang)) <= half_w) & (np.abs(ang) < math.pi / 2)
    r[hit] = x_m / np.cos(ang[hit])
    return LaserScan(
        r, lidar.angle_min, lidar.angle_increment, lidar.range_min_m, lidar.range_max_m
    )


def test_complementary_fusion_moves_a_shifted_cloud_back_onto_ground_truth():
    lidar = LidarConfig(sigma_m=0.0)
    truth = _wall_cloud(3.0)
    # the camera sees it 12 % too far: monocular depth errs along the rays
    cam = complementary_correct(truth, np.array([0.2, 0.0]), 0.5, 1.12, 0.0)
    fusion = HeterogeneousFusion(FusionConfig(), lidar, lambda r: 0.1 * r)
    out = fusion.update(0.0, Pose2D(0, 0, 0), _scan_of_wall(3.0, 0.3, lidar), [_object(cam)])
    (t,) = out.tracks
    assert t.lidar and t.camera
    before = np.abs(cam[:, 0] - 3.0).mean()
    after = np.abs(t.cloud[:, 0] - 3.0).mean()
    assert before > 0.3
    assert after < 0.01
    # toward the LiDAR, never away: every point's range shrank
    r_cam = np.hypot(cam[:, 0] - 0.2, cam[:, 1])
    r_fix = np.hypot(t.cloud[:, 0] - 0.2, t.cloud[:, 1])
    assert (r_fix <= r_cam + 1e-9).all()


def test_fused_estimate_lies_between_lidar_and_camera_with_smaller_variance():
    lidar = LidarConfig(sigma_m=0.0)
    truth = _wall_cloud(2.0, 0.25)
    cam = complementary_correct(truth, np.array([0.2, 0.0]), 0.5, 0.9, 0.0)
    sigma_c = 0.2
    fusion = HeterogeneousFusion(FusionConfig(init_sigma_m=100.0), lidar, lambda r: sigma_c)
    out = fusion.update(0.0, Pose2D(0, 0, 0), _scan_of_wall(2.0, 0.25, lidar), [_object(cam)])
    (t,) = out.tracks
    cam_x = _object(cam).z[0]
    assert min(cam_x, 2.0) - 1e-9 <= t.xy[0] <= max(cam_x, 2.0) + 1e-9
    assert t.cov[0, 0] < min(sigma_c**2, FusionConfig().lidar_sigma_m ** 2 + 0.01**2)


@pytest.mark.parametrize("z_band", [(0.02, 0.15), (0.45, 0.55)])
def test_obstacles_off_the_scan_plane_are_camera_only_with_the_camera_sigma(z_band):
    lidar = LidarConfig(sigma_m=0.0)
    cloud = _wall_cloud(2.0)
    cloud = cloud[(cloud[:, 2] >= z_band[0]) & (cloud[:, 2] <= z_band[1])]
    obj = _object(cloud)
    sigma_c = 0.15
    fused = HeterogeneousFusion(FusionConfig(init_sigma_m=1e3), lidar, lambda r: sigma_c)
    camera = HeterogeneousFusion(FusionConfig(init_sigma_m=1e3), lidar, lambda r: sigma_c)
    empty = LaserScan(
        np.full(lidar.beams, np.inf),
        lidar.angle_min,
        lidar.angle_increment,
        lidar.range_min_m,
        lidar.range_max_m,
    )
    a = fused.update(0.0, Pose2D(0, 0, 0), empty, [obj])
    b = camera.update(0.0, Pose2D(0, 0, 0), None, [obj])
    (ta,), (tb,) = a.tracks, b.tracks
    assert ta.camera_only and not ta.lidar
    assert np.allclose(ta.xy, tb.xy) and np.allclose(ta.cov, tb.cov)
    assert ta.cov[0, 0] == pytest.approx(sigma_c**2, rel=0.01)
    assert np.array_equal(ta.cloud, obj.cloud)  # no LiDAR, no correction


def test_scan_clusters_split_on_jumps_and_ignore_no_returns():
    from hetnav.fusion.measurements import cluster_scan

    lidar = LidarConfig(sigma_m=0.0)
    r = np.full(lidar.beams, np.inf)
    r[178:183] = 2.0  # a 5-beam object straight ahead
    r[190] = 3.0  # a single-beam leg
    r[200:203] = [4.0, 4.02, 5.5]  # a jump inside a run: two clusters
    scan = LaserScan(
        r, lidar.angle_min, lidar.angle_increment, lidar.range_min_m, lidar.range_max_m
    )
    cl = cluster_scan(scan, Pose2D(0, 0, 0), lidar.T_base_lidar, FusionConfig())
    sizes = sorted(len(c.points) for c in cl)
    assert sizes == [1, 1, 2, 5]
    five = next(c for c in cl if len(c.points) == 5)
    assert five.z[0] == pytest.approx(2.0, abs=1e-3) and abs(five.z[1]) < 1e-9
    assert five.near_range_m == pytest.approx(2.0)


def test_a_camera_object_the_map_explains_is_dropped_only_when_asked():
    from hetnav.fusion.measurements import StaticMapFilter
    from hetnav.types import OccupancyGrid

    lidar = LidarConfig(sigma_m=0.0)
    # the map holds a block whose face is at x = 3 m, where the scan sees it too
    occ = np.zeros((100, 200), bool)
    occ[40:60, 120:124] = True  # x 3.0-3.2 m, y -0.5-0.5 m on a 5 cm grid from (-3, -2.5)
    grid = OccupancyGrid.from_occupancy(occ, 0.05, Pose2D(-3.0, -2.5, 0.0))
    static = StaticMapFilter(grid, 0.15)
    scan = _scan_of_wall(3.0, 0.3, lidar)
    obj = _object(_wall_cloud(3.05))
    kept = HeterogeneousFusion(FusionConfig(), lidar, lambda r: 0.1, static)
    assert len(kept.update(0.0, Pose2D(0, 0, 0), scan, [obj]).tracks) == 1
    dropped = HeterogeneousFusion(FusionConfig(drop_mapped=True), lidar, lambda r: 0.1, static)
    assert dropped.update(0.0, Pose2D(0, 0, 0), scan, [obj]).tracks == ()
    # the camera sees something at 1.5 m in front of the mapped block: not the map's
    near = _object(_wall_cloud(1.5))
    assert len(dropped.update(0.2, Pose2D(0, 0, 0), scan, [near]).tracks) == 1


def _low_box(x_m: float, y_m: float, half: float) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, 0.04)
    xx, yy, zz = np.meshgrid(g, g, [0.04, 0.08])
    return np.column_stack([xx.ravel() + x_m, yy.ravel() + y_m, zz.ravel()])


def test_a_far_camera_object_does_not_take_over_a_near_camera_only_track():
    # hall-2 seed 44: the camera-only track of a low box 0.8 m ahead, its base gone below
    # the image, was taken over by a floor patch 3.9 m away on nearly the same bearing, and
    # the box's footprint went with it; at the patch's range the depth's sigma (0.6 m per
    # metre) reaches back over the box, at the box's own range it does not
    lidar = LidarConfig(sigma_m=0.0)
    fusion = HeterogeneousFusion(FusionConfig(), lidar, lambda r: 0.6 * r)
    box = _object(_low_box(1.0, 0.0, 0.2))
    for k in range(5):
        (box_track,) = fusion.update(0.2 * k, Pose2D(0, 0, 0), None, [box]).tracks
    assert box_track.camera_only
    patch = _object(_low_box(3.9, 0.25, 0.06))
    out = fusion.update(1.0, Pose2D(0, 0, 0), None, [patch])
    assert len(out.tracks) == 2
    kept = next(t for t in out.tracks if t.id == box_track.id)
    assert np.array_equal(kept.cloud, box.cloud)
    assert out.associations[0] != box_track.id
    # the same box seen again joins its track, and so does the patch, seen nearer than it is
    again = fusion.update(1.2, Pose2D(0, 0, 0), None, [box])
    assert again.associations[0] == box_track.id
    closer = _object(_low_box(2.4, 0.15, 0.06))
    nearer = fusion.update(1.4, Pose2D(0, 0, 0), None, [closer])
    assert nearer.associations[0] == out.associations[0]
