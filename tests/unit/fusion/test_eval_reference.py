"""The reference cloud of ``hetnav eval fusion``'s Chamfer figures: the obstacle's pixels at
ground-truth depth, gridded and not radius-filtered, so a thin part seen from afar stays in
it (the radius filter would remove it)."""

from types import SimpleNamespace

import numpy as np

from hetnav.fusion.evaluate import chamfer_m, ground_truth_cloud
from hetnav.geometry import back_project
from hetnav.perception.pointcloud import filter_cloud, voxel_downsample
from hetnav.types import CameraIntrinsics


def _frame(depth: np.ndarray) -> SimpleNamespace:
    h, w = depth.shape
    return SimpleNamespace(
        depth=depth,
        intrinsics=CameraIntrinsics.from_fov(w, h, 70.0),
        T_world_camera=np.eye(4),
    )


def test_a_thin_leg_far_away_stays_in_the_reference_the_radius_filter_would_drop_it():
    # a 2-pixel-wide, 60-pixel-tall strip 3 m away: about 5 cm wide and 1 m tall
    depth = np.zeros((128, 256), np.float32)
    mask = np.zeros(depth.shape, bool)
    mask[30:90, 120:122] = True
    depth[mask] = 3.0
    fr = _frame(depth)
    ref = ground_truth_cloud(fr, mask, 0.04)
    v, u = np.nonzero(mask)
    pts = back_project(np.stack([u, v], axis=-1), depth[v, u], fr.intrinsics)
    assert np.array_equal(ref, voxel_downsample(pts, 0.04))
    assert len(ref) >= 20  # a column of cells, about 1 m / 4 cm
    assert len(filter_cloud(pts, 0.04, 0.12, 15)) == 0  # each cell has under 16 neighbours
    # pixels outside the mask, without depth or not finite do not count
    depth[0, 0] = 1.0
    depth[31, 120] = 0.0
    depth[32, 120] = np.inf
    ok = mask & (depth > 0) & np.isfinite(depth)
    v, u = np.nonzero(ok)
    kept = back_project(np.stack([u, v], axis=-1), depth[v, u], fr.intrinsics)
    assert ok.sum() == mask.sum() - 2
    assert np.array_equal(ground_truth_cloud(fr, mask, 0.04), voxel_downsample(kept, 0.04))
    assert ground_truth_cloud(fr, np.zeros_like(mask), 0.04).shape == (0, 3)


def test_chamfer_is_symmetric_zero_on_itself_and_the_mean_of_the_two_directions():
    rng = np.random.default_rng(0)
    a = rng.random((50, 3))
    b = a[:20] + [0.0, 0.0, 0.1]
    assert chamfer_m(a, a) == 0.0
    assert chamfer_m(a, b) == chamfer_m(b, a)
    # b -> a: every point 0.1 away at most; a -> b: further for the points b does not cover
    assert 0.0 < chamfer_m(a, b) < 1.0
    assert np.isnan(chamfer_m(a, np.zeros((0, 3))))
