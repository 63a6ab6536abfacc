"""The floor contact (hetnav.fusion.measurements, "Floor contact"): obstacle points the depth put
on the floor behind where their object meets it are dropped, and nothing else is."""

from __future__ import annotations

import numpy as np

from hetnav.config import CameraConfig, FusionConfig, LidarConfig
from hetnav.fusion.measurements import behind_floor_contact, camera_objects
from hetnav.geometry import pose2d_to_transform, transform_points
from hetnav.perception.pointcloud import back_project
from hetnav.types import Pose2D

CAM = CameraConfig(width=256, height=128)
LIDAR = LidarConfig()
POSE = Pose2D(0.5, -0.2, 0.1)


def _rays(pose: Pose2D):
    """Camera centre, world directions (optical depth 1 per unit) of every pixel centre, and
    the camera's transform."""
    T = pose2d_to_transform(pose.as_array()) @ CAM.T_base_camera
    v, u = np.mgrid[0 : CAM.height, 0 : CAM.width]
    px = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64)
    o = T[:3, 3]
    return o, transform_points(T, back_project(px, np.ones(len(px)), CAM.intrinsics)) - o, T


def _box(lo, hi, pose: Pose2D = POSE):
    """Ground-truth depth and instances of an axis-aligned box ``lo``..``hi`` (world), by the
    slab method, and each pixel's floor depth (where its ray meets ``z = 0``)."""
    o, d, T = _rays(pose)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - o) / d
        t2 = (np.asarray(hi) - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (near <= far) & (near > 0)
    shape = (CAM.height, CAM.width)
    depth = np.where(hit, near, 0.0).reshape(shape)
    inst = np.where(hit, 0, -1).reshape(shape)
    with np.errstate(divide="ignore"):
        floor = np.where(d[:, 2] < 0, o[2] / -d[:, 2], np.inf).reshape(shape)
    return depth, inst, floor, T


def _objects(depth, inst, T, on: bool):
    cfg = FusionConfig(min_neighbors=0, floor_contact=on)
    return camera_objects(depth, inst, CAM.intrinsics, T, POSE, LIDAR.T_base_lidar, cfg)


LOW_BOX = ((2.0, -0.5, 0.0), (2.6, 0.3, 0.15))  # a low box on the floor, 1.4 m ahead


def test_ground_truth_depth_of_a_box_on_the_floor_loses_nothing():
    depth, inst, _, T = _box(*LOW_BOX)
    assert (inst == 0).sum() > 500  # its front and top faces
    (off,) = _objects(depth, inst, T, on=False)
    (on,) = _objects(depth, inst, T, on=True)
    assert np.array_equal(off.cloud, on.cloud)


def test_a_box_the_depth_put_on_the_floor_keeps_its_contact_line_only():
    depth, inst, floor, T = _box(*LOW_BOX)
    smeared = np.where(inst == 0, floor, 0.0)  # the net gives the box the floor's depth
    (off,) = _objects(smeared, inst, T, on=False)
    (on,) = _objects(smeared, inst, T, on=True)
    # without the contact the box spreads over the floor far behind it
    assert off.cloud[:, 0].max() > LOW_BOX[1][0] + 0.5
    # with it, what is left is its front edge on the floor, where the box is
    assert len(on.cloud) and on.cloud[:, 0].max() < LOW_BOX[0][0] + 0.10
    assert on.cloud[:, 0].min() > LOW_BOX[0][0] - 0.10
    # the outline is still the whole mask's
    assert np.array_equal(on.edge_dirs, off.edge_dirs)


def test_points_above_the_floor_band_or_in_front_of_the_contact_stay():
    depth, inst, _, T = _box(*LOW_BOX)
    v, u = np.nonzero(inst == 0)
    ids = np.zeros(len(v), dtype=np.int64)
    for scale, dropped in ((1.0, False), (0.8, False), (1.5, True)):
        # the truth, or a depth that errs nearer (which lifts the points), drops nothing; one
        # that errs farther puts the box's base under the floor behind its contact
        pts = transform_points(
            T, back_project(np.stack([u, v], -1), depth[v, u] * scale, CAM.intrinsics)
        )
        assert behind_floor_contact(u, v, ids, pts, CAM.intrinsics, T, 0.05).any() == dropped
    # a floating slab: nothing while its points stay above the band, however far the depth
    # puts them; a depth so far that it puts them under the floor loses those
    slab, sinst, _, _ = _box((2.0, -0.5, 0.30), (2.6, 0.3, 0.40))
    v, u = np.nonzero(sinst == 0)
    ids = np.zeros(len(v), np.int64)
    for scale, dropped in ((1.0, False), (1.5, False), (3.0, True)):
        pts = transform_points(
            T, back_project(np.stack([u, v], -1), slab[v, u] * scale, CAM.intrinsics)
        )
        got = behind_floor_contact(u, v, ids, pts, CAM.intrinsics, T, 0.05)
        assert got.any() == dropped and (pts[got, 2] < 0.05).all()
        if dropped:  # (all but those in the rows next to the column's lowest)
            assert got[pts[:, 2] < 0.0].mean() > 0.9
