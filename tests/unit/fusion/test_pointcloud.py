import numpy as np
import pytest

from hetnav.perception.pointcloud import (
    filter_cloud,
    radius_outlier_mask,
    voxel_downsample,
)


def test_gridding_means_by_hand():
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.01, 0.01], [0.05, 0.0, 0.0], [-0.01, 0, 0]])
    g = voxel_downsample(pts)
    assert np.allclose(g, [[-0.01, 0, 0], [0.02, 0.01, 0.01], [0.05, 0, 0]])


def test_radius_filter_counts_others_strictly_inside():
    ring = np.array(
        [
            [0.12 * np.cos(a), 0.12 * np.sin(a), 0.0]
            for a in np.linspace(0, 2 * np.pi, 17, endpoint=False)
        ]
    )
    centre = np.zeros((1, 3))
    assert radius_outlier_mask(np.vstack([centre, ring[:16] * 0.99999]))[0]
    assert not radius_outlier_mask(np.vstack([centre, ring[:15] * 0.99999]))[0]
    assert not radius_outlier_mask(np.vstack([centre, ring[:16]]))[0]  # exactly r: not within


def test_matches_open3d_point_for_point():
    o3d = pytest.importorskip("open3d", reason="open3d-cpu is an optional test dependency")
    rng = np.random.default_rng(4)
    for _ in range(3):
        pts = rng.random((4000, 3)) * 0.8
        # Open3D computes the cell in float32: keep clear of cell boundaries, where float32
        # and float64 may round a point into different cells
        frac = np.mod(pts / 0.04, 1.0)
        pts = pts[((frac > 1e-4) & (frac < 1 - 1e-4)).all(axis=1)]
        ours = voxel_downsample(pts)
        t = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts)).voxel_down_sample(0.04)
        theirs = t.point.positions.numpy()

        # pair the two outputs by cell (sorting by coordinates would be fragile)
        def by_cell(p):
            k = np.floor(p / 0.04).astype(np.int64)
            return p[np.lexsort(k.T[::-1])]

        a, b = by_cell(ours), by_cell(theirs)
        assert a.shape == b.shape and np.abs(a - b).max() < 1e-6
        keep = radius_outlier_mask(ours, 0.12, 15)
        legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(ours))
        _, idx = legacy.remove_radius_outlier(nb_points=16, radius=0.12)
        assert set(np.flatnonzero(keep)) == set(idx)
    # the legacy grid is anchored at the cloud's minimum minus half a voxel: different cells
    leg = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(0.04)
    assert len(leg.points) != len(ours) or not np.allclose(
        np.sort(np.asarray(leg.points), axis=0), np.sort(ours, axis=0)
    )


def test_filter_cloud_removes_isolated_points():
    rng = np.random.default_rng(0)
    blob = rng.normal(size=(3000, 3)) * 0.05
    far = np.array([[2.0, 2.0, 2.0]])
    out = filter_cloud(np.vstack([blob, far]))
    assert len(out) > 10
    assert np.linalg.norm(out - far, axis=1).min() > 1.0


def test_dense_and_sorted_gridding_agree_bit_for_bit(monkeypatch):
    # clouds spanning few cells are gridded on a dense index, wide ones by sorting: the two
    # must give the same means in the same order (the sums run in input order in both)
    import hetnav.perception.pointcloud as pc

    rng = np.random.default_rng(7)
    pts = np.vstack([rng.normal(0, 0.3, (3000, 3)), np.round(rng.normal(0, 0.2, (500, 3)), 2)])
    dense = voxel_downsample(pts)
    monkeypatch.setattr(pc, "DENSE_CELLS_MAX", 0)
    assert np.array_equal(voxel_downsample(pts), dense)


@pytest.mark.parametrize("need", [0, 3, 15, 40])
def test_radius_filter_equals_brute_force(need):
    rng = np.random.default_rng(need)
    # a dense blob, a sparse halo and points on the hash's cell boundaries
    pts = np.vstack(
        [
            rng.normal(0, 0.05, (400, 3)),
            rng.uniform(-0.6, 0.6, (300, 3)),
            np.round(rng.uniform(-0.5, 0.5, (200, 3)) / 0.12) * 0.12,
        ]
    )
    d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=-1)
    others = (d2 < 0.12**2).sum(axis=1) - 1
    assert np.array_equal(radius_outlier_mask(pts, 0.12, need), others > need)


def test_obstacle_pixels_are_a_stable_sort_of_nonzero():
    from hetnav.fusion.measurements import _obstacle_pixels

    rng = np.random.default_rng(1)
    inst = rng.integers(-1, 6, (40, 64)).astype(np.int32)
    depth = rng.uniform(0.0, 5.0, inst.shape).astype(np.float32)
    depth[rng.random(inst.shape) < 0.1] = np.nan
    depth[rng.random(inst.shape) < 0.1] = 0.0
    v, u = np.nonzero((inst >= 0) & (depth > 0) & np.isfinite(depth))
    order = np.argsort(inst[v, u], kind="stable")
    got = _obstacle_pixels(inst, depth)
    for a, b in zip(got, (v[order], u[order], inst[v, u][order]), strict=True):
        assert np.array_equal(a, b)
    assert all(len(a) == 0 for a in _obstacle_pixels(np.full((4, 4), -1), np.ones((4, 4))))
    with pytest.raises(ValueError, match="integers"):
        _obstacle_pixels(inst.astype(float), depth)
    with pytest.raises(ValueError, match="differ in shape"):
        _obstacle_pixels(inst, depth[:, 1:])
