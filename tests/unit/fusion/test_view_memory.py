"""What a track keeps of an obstacle that leaves the camera's view (hetnav.fusion.fuser:
in_camera_view, below_camera_view, FusionConfig.keep_below_view and recovery_keeps_unseen,
HeterogeneousFusion.forget_in_view)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.config import CameraConfig, FusionConfig, LidarConfig
from hetnav.fusion.fuser import HeterogeneousFusion, below_camera_view, in_camera_view
from hetnav.fusion.measurements import CameraObject, lidar_origin
from hetnav.geometry import pose2d_to_transform
from hetnav.types import LaserScan, Pose2D

CAM = CameraConfig(width=512, height=256, hfov_deg=90.0, x_m=0.2, height_m=0.5)


def _T(pose: Pose2D) -> np.ndarray:
    return pose2d_to_transform(pose.as_array()) @ CAM.T_base_camera


def test_the_frustum_is_the_field_of_view_in_both_directions():
    T = _T(Pose2D(0.0, 0.0, 0.0))  # camera centre at (0.2, 0, 0.5), looking along +x
    tv = 0.5  # tan of the vertical half-angle: tan(45 deg) * 256 / 512
    pts = np.array(
        [
            [2.2, 0.0, 0.5],  # straight ahead
            [2.2, 1.9, 0.5],  # 43.5 deg to the left: inside
            [2.2, 2.1, 0.5],  # 46.4 deg: outside
            [1.2, 0.0, 0.5 - 0.95 * tv],  # just above the bottom edge
            [1.2, 0.0, 0.5 - 1.05 * tv],  # just below it
            [0.8, 0.0, 0.07],  # a chair's base 0.6 m ahead of the camera: below the image
            [-1.0, 0.0, 0.5],  # behind the camera
        ]
    )
    assert in_camera_view(pts, T, CAM).tolist() == [True, True, False, True, False, False, False]
    # below the image: in front and within the horizontal field of view, under its bottom edge
    assert below_camera_view(pts, T, CAM).tolist() == [
        False,
        False,
        False,
        False,
        True,
        True,
        False,
    ]
    # the floor comes into view 1.0 m ahead of the camera (0.5 m up, half-angle atan 0.5)
    floor = np.array([[0.2 + 0.98, 0.0, 0.0], [0.2 + 1.02, 0.0, 0.0]])
    assert in_camera_view(floor, T, CAM).tolist() == [False, True]
    # turned by 90 degrees the camera looks along +y
    T2 = _T(Pose2D(0.0, 0.0, math.pi / 2))
    assert in_camera_view(np.array([[0.0, 3.0, 0.5], [3.0, 0.0, 0.5]]), T2, CAM).tolist() == [
        True,
        False,
    ]
    assert in_camera_view(np.zeros((0, 3)), T, CAM).shape == (0,)
    assert below_camera_view(np.zeros((0, 3)), T, CAM).shape == (0,)


def _object(cloud: np.ndarray, pose: Pose2D) -> CameraObject:
    """The cloud as the camera object of a robot at ``pose``."""
    T = _T(pose)
    origin = lidar_origin(pose, LidarConfig().T_base_lidar)
    return CameraObject.from_cloud(
        cloud, T[:2, 3], T[2, 3], origin, pose.theta, plane_z=0.3, roi_half_m=0.12
    )


def _no_returns(lidar: LidarConfig) -> LaserScan:
    return LaserScan(
        np.full(lidar.beams, np.inf), lidar.angle_min, lidar.angle_increment, 0.12, 12.0
    )


def _chair(x: float) -> tuple[np.ndarray, np.ndarray]:
    """A low base (0.02-0.08 m) and a seat (0.42-0.48 m) of a chair-like object at ``x``,
    out of the scan plane (no returns), so that the tracks are the camera's alone."""
    g = np.arange(-0.25, 0.25 + 1e-9, 0.05)
    base = np.array([[x + a, b, z] for a in g for b in g for z in (0.02, 0.05, 0.08)])
    seat = base + [0.0, 0.0, 0.40]
    return base, seat


@pytest.mark.parametrize("keep", [False, True])
def test_a_base_below_the_image_stays_in_the_footprint_only_with_the_option(keep):
    """Seen from 3 m the whole chair is in view; from 0.3-0.8 m its base is below the image's
    bottom edge, and the camera object holds the seat alone."""
    lidar = LidarConfig(sigma_m=0.0)
    fusion = HeterogeneousFusion(
        FusionConfig(keep_below_view=keep), lidar, lambda r: 0.3 * r, camera=CAM
    )
    base, seat = _chair(3.2)
    far, near = Pose2D(0.0, 0.0, 0.0), Pose2D(2.45, 0.0, 0.0)
    assert in_camera_view(base, _T(far), CAM).all()
    assert not in_camera_view(base, _T(near), CAM).any()
    assert in_camera_view(seat, _T(near), CAM).all()
    scan = _no_returns(lidar)
    fusion.update(0.0, far, scan, [_object(np.concatenate([base, seat]), far)])
    (t,) = fusion.update(0.2, near, scan, [_object(seat, near)]).tracks
    assert int((t.cloud[:, 2] < 0.2).sum()) == (len(base) if keep else 0)
    assert len(t.footprint) == len(seat) + (len(base) if keep else 0)  # all in the band
    # a second frame from the same place neither loses nor doubles the base
    (t,) = fusion.update(0.4, near, scan, [_object(seat, near)]).tracks
    assert int((t.cloud[:, 2] < 0.2).sum()) == (len(base) if keep else 0)


def test_what_leaves_the_image_sideways_is_not_kept():
    """Only what went below the image stays: a part the camera has turned away from is the
    last frame's business (with ``keep_below_view`` the cloud is otherwise replaced)."""
    lidar = LidarConfig(sigma_m=0.0)
    fusion = HeterogeneousFusion(
        FusionConfig(keep_below_view=True), lidar, lambda r: 0.3 * r, camera=CAM
    )
    base, seat = _chair(3.2)
    cloud = np.concatenate([base, seat])
    pose = Pose2D(0.0, 0.0, 0.0)
    scan = _no_returns(lidar)
    fusion.update(0.0, pose, scan, [_object(cloud, pose)])
    turned = Pose2D(0.0, 0.0, 0.785)  # 45 degrees to the left: half the chair leaves
    assert not in_camera_view(cloud, _T(turned), CAM).all()
    assert not below_camera_view(cloud, _T(turned), CAM).any()
    seen = cloud[in_camera_view(cloud, _T(turned), CAM)]
    (t,) = fusion.update(0.2, turned, scan, [_object(seen, turned)]).tracks
    assert t.cloud.tolist() == seen.tolist()


def test_a_recovery_forgets_what_the_camera_can_see_again_and_keeps_the_rest():
    lidar = LidarConfig(sigma_m=0.0)
    scan = _no_returns(lidar)
    base, seat = _chair(3.2)
    far, near = Pose2D(0.0, 0.0, 0.0), Pose2D(2.45, 0.0, 0.0)
    fusion = HeterogeneousFusion(
        FusionConfig(recovery_keeps_unseen=True), lidar, lambda r: 0.3 * r, camera=CAM
    )
    fusion.update(0.0, far, scan, [_object(np.concatenate([base, seat]), far)])
    fusion.forget_in_view(near)
    (t,) = fusion.tracks
    assert t.cloud.tolist() == base.tolist()  # the seat is in view: it comes back if it is there
    fusion.forget_in_view(far)  # from 3 m everything is in view: nothing is kept
    assert not fusion.tracks
    # without the option a recovery forgets every track
    off = HeterogeneousFusion(FusionConfig(), lidar, lambda r: 0.3 * r, camera=CAM)
    off.update(0.0, far, scan, [_object(np.concatenate([base, seat]), far)])
    off.forget_in_view(near)
    assert not off.tracks


@pytest.mark.parametrize("name", ["keep_below_view", "recovery_keeps_unseen"])
def test_the_options_need_the_camera(name):
    with pytest.raises(ValueError, match=name):
        HeterogeneousFusion(FusionConfig(**{name: True}), LidarConfig(), lambda r: r)
