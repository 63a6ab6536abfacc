"""Free-space carving of camera clouds by the scan (hetnav.fusion.fuser.carve_free_space)."""

from __future__ import annotations

import math

import numpy as np

from hetnav.config import FusionConfig, LidarConfig
from hetnav.fusion.fuser import (
    HeterogeneousFusion,
    carve_free_space,
    clamp_before,
    trim_behind,
)
from hetnav.fusion.measurements import CameraObject, polar_from
from hetnav.types import LaserScan, Pose2D


def _scan(range_m: float) -> LaserScan:
    n = 360
    return LaserScan(np.full(n, range_m, np.float32), -math.pi, 2 * math.pi / n, 0.12, 12.0)


def test_points_in_front_of_the_return_in_the_plane_are_dropped():
    scan = _scan(3.0)
    cloud = np.array(
        [
            [2.0, 0.0, 0.30],  # in the plane, 1 m in front of the wall: the beam crossed it
            [2.95, 0.0, 0.30],  # within the margin of the return: kept
            [3.2, 0.0, 0.30],  # behind the return: kept (the LiDAR cannot see there)
            [2.0, 0.0, 0.50],  # above the ROI: the LiDAR says nothing
            [2.0, 0.0, 0.05],  # below it
        ]
    )
    out = carve_free_space(cloud, scan, np.zeros(2), 0.0, 0.30, 0.12, 0.10)
    assert out.tolist() == cloud[1:].tolist()


def test_beams_without_a_return_carve_nothing():
    scan = _scan(float("inf"))
    cloud = np.array([[2.0, 0.5, 0.30], [1.0, -0.5, 0.25]])
    out = carve_free_space(cloud, scan, np.zeros(2), 0.3, 0.30, 0.12, 0.10)
    assert np.array_equal(out, cloud)
    assert carve_free_space(np.zeros((0, 3)), scan, np.zeros(2), 0.0, 0.3, 0.12, 0.1).shape == (
        0,
        3,
    )


def test_trim_behind_keeps_what_lies_within_the_depth_behind_the_scan():
    cam = np.array([0.2, 0.0])
    lidar_pts = np.array([[2.0, 0.1], [2.2, -0.1]])  # the farthest 2.0022 m from the camera
    cloud = np.array([[2.0, 0.0, 0.3], [3.1, 0.0, 0.5], [3.3, 0.0, 0.5], [1.0, 0.0, 0.1]])
    out = trim_behind(cloud, cam, lidar_pts, 1.0)
    assert out.tolist() == cloud[[0, 1, 3]].tolist()
    assert trim_behind(cloud, cam, np.zeros((0, 2)), 1.0).tolist() == cloud.tolist()


def test_clamp_before_moves_points_back_along_their_rays_to_the_bound():
    cam = np.array([0.2, 0.0])
    lidar_pts = np.array([[2.2, 0.0], [2.4, 0.3]])  # the nearest 2.0 m from the camera
    cloud = np.array(
        [
            [1.2, 0.0, 0.45],  # 1.0 m from the camera: 0.6 m in front of the bound at 1.6 m
            [1.4, 0.4, 0.10],  # 0.4 m off axis, range 1.26 m
            [2.0, 0.0, 0.30],  # behind the bound: kept as it is
            [3.5, 0.1, 0.70],
        ]
    )
    out = clamp_before(cloud, cam, 0.5, lidar_pts, 0.4)
    assert out[2:].tolist() == cloud[2:].tolist()
    r = np.hypot(*(out[:, :2] - cam).T)
    assert np.allclose(r[:2], 1.6)
    # along the same rays from the camera centre (0.2, 0, 0.5): same bearing and elevation
    for p, q in zip(cloud[:2], out[:2], strict=True):
        d0, d1 = p - [0.2, 0.0, 0.5], q - [0.2, 0.0, 0.5]
        assert np.allclose(np.cross(d0, d1), 0.0, atol=1e-12) and d0 @ d1 > 0
    assert np.isclose(out[0, 2], 0.5 + 1.6 * (0.45 - 0.5))
    # nothing to clamp against, or a bound behind the camera: the cloud as it came
    assert clamp_before(cloud, cam, 0.5, np.zeros((0, 2)), 0.4).tolist() == cloud.tolist()
    assert clamp_before(cloud, cam, 0.5, lidar_pts, 2.5).tolist() == cloud.tolist()


def test_a_smear_before_what_the_scan_measured_stops_short_of_the_robot():
    """willow-0 seed 63: an office chair whose column the scan sees at 1.8 m, and whose seat
    the trained depth put up to 0.8 m nearer the camera than the column after the
    correction; the footprint then closed the passage beside the chair."""
    lidar = LidarConfig(sigma_m=0.0)
    cam = np.array([0.2, 0.0])
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    r = np.full(lidar.beams, np.inf)
    hit = (np.abs(2.0 * np.tan(ang)) <= 0.03) & (np.abs(ang) < math.pi / 2)
    r[hit] = 2.0 / np.cos(ang[hit])  # the column: 6 cm wide at x = 2 m
    scan = LaserScan(r, lidar.angle_min, lidar.angle_increment, 0.12, 12.0)
    ys = np.arange(-0.25, 0.25 + 1e-9, 0.04)
    column = np.array([[2.0, y, z] for y in (-0.02, 0.0, 0.02) for z in (0.22, 0.30, 0.38)])
    # the seat's rays, put from 0.6 to 1.3 m in front of the column by the depth
    seat = np.array([[x, y, 0.45] for x in (0.9, 1.1, 1.3, 1.5, 1.7) for y in ys])
    cloud = np.concatenate([column, seat])
    reach = {}
    for depth in (0.0, 0.4):
        fusion = HeterogeneousFusion(
            FusionConfig(depth_before_lidar_m=depth), lidar, lambda r: 0.3 * r
        )
        (t,) = fusion.update(0.0, Pose2D(0, 0, 0), scan, [_object(cloud, cam)]).tracks
        assert t.lidar and t.camera
        reach[depth] = float(np.hypot(*(t.footprint - cam).T).min())  # range from the camera
        # the seat keeps its bearings: as wide as it came
        assert np.ptp(t.footprint[:, 1]) >= 0.4
    assert reach[0.0] < 0.8  # off: the footprint reaches 1 m in front of the column (1.8 m)
    assert 1.39 <= reach[0.4] <= 1.41  # on: 0.4 m in front of it


def test_a_smear_behind_what_the_scan_measured_leaves_the_footprint():
    """A box the scan sees at 2 m, whose cloud the depth smears 2 m back along the rays (the
    failure of corridor-5 seed 25: a chair's footprint reaching across the corridor)."""
    lidar = LidarConfig(sigma_m=0.0)
    ys = np.arange(-0.2, 0.2 + 1e-9, 0.04)
    zs = np.arange(0.02, 0.6, 0.04)
    yy, zz = np.meshgrid(ys, zs)
    face = np.column_stack([np.full(yy.size, 2.0), yy.ravel(), zz.ravel()])
    cam = np.array([0.2, 0.0])
    # the same rays, 1.1 to 2.2 times as far: a smear from 2.2 m to 4.2 m
    smear = np.concatenate(
        [cam.tolist() + [0.5] + (face - [0.2, 0.0, 0.5]) * s for s in (1.1, 1.4, 1.7, 2.0, 2.2)]
    )
    cloud = np.concatenate([face, smear])
    m = np.abs(cloud[:, 2] - 0.3) <= 0.12
    obj = CameraObject(
        cloud=cloud,
        roi=m,
        z=polar_from(np.zeros(2), 0.0, cloud[m, :2].mean(axis=0)[None])[0],
        in_plane=True,
        depth_m=2.0,
        camera_xy=cam,
        camera_z=0.5,
        instance=0,
    )
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    r = np.full(lidar.beams, np.inf)
    hit = (np.abs(2.0 * np.tan(ang)) <= 0.2) & (np.abs(ang) < math.pi / 2)
    r[hit] = 2.0 / np.cos(ang[hit])
    scan = LaserScan(r, lidar.angle_min, lidar.angle_increment, 0.12, 12.0)
    reach = {}
    for depth in (0.0, 1.0):
        fusion = HeterogeneousFusion(
            FusionConfig(depth_behind_lidar_m=depth), lidar, lambda r: 0.3 * r
        )
        (t,) = fusion.update(0.0, Pose2D(0, 0, 0), scan, [obj]).tracks
        assert t.lidar and t.camera
        reach[depth] = float(t.footprint[:, 0].max())
    assert reach[0.0] > 3.5  # off: the footprint runs 1.9 m behind the box's face
    assert 2.0 <= reach[1.0] <= 3.0 + 0.05  # on: no further than 1 m behind the scan (range 1.8 m)


def _object(cloud: np.ndarray, cam: np.ndarray) -> CameraObject:
    """The cloud as a camera object seen from ``cam`` (0.5 m up), the robot at the origin."""
    return CameraObject.from_cloud(cloud, cam, 0.5, np.zeros(2), 0.0, plane_z=0.3, roi_half_m=0.12)


def test_carving_trims_a_cloud_but_never_erases_the_object():
    """office-4 seed 118: a slab at 0.35-0.40 m that the depth put at 0.06-0.17 m, inside the
    ROI, with the beams passing under it to the wall behind. Carving every point of it had
    emptied its track's cloud, the footprint vanished, and the robot drove into it; now such
    a cloud stays as it came, while one that the beams cross only in part is still trimmed."""
    lidar = LidarConfig(sigma_m=0.0)
    cam = np.array([0.2, 0.0])
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    wall = np.where(np.abs(ang) < math.pi / 2, 4.0 / np.cos(ang), np.inf)
    scan = LaserScan(wall, lidar.angle_min, lidar.angle_increment, 0.12, 12.0)
    ys = np.arange(-0.3, 0.3 + 1e-9, 0.04)
    slab = np.column_stack([np.full(len(ys), 1.5), ys, np.full(len(ys), 0.20)])
    cfg = FusionConfig(carve_margin_m=0.10)
    above = slab + [0.0, 0.0, 0.3]  # the same, 0.3 m higher: above the ROI
    for cloud in (slab, np.concatenate([slab, above])):
        fusion = HeterogeneousFusion(cfg, lidar, lambda r: 0.3 * r)
        frame = fusion.update(0.0, Pose2D(0, 0, 0), scan, [_object(cloud, cam)])
        (t,) = [t for t in frame.tracks if t.camera]  # the wall makes LiDAR tracks of its own
        assert not t.lidar
        # all of the slab when the beams crossed all of it; else only the part above the ROI
        want = slab if len(cloud) == len(slab) else above
        assert t.cloud.tolist() == want.tolist()
        assert len(t.footprint) == len(want)
    # the carving itself still drops them all: the rule is the track's
    assert len(carve_free_space(slab, scan, np.zeros(2), 0.0, 0.30, 0.12, 0.10)) == 0
