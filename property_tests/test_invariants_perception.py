"""The point-cloud filters of Fig. 5: 4 cm gridding (voxel means) and the radius outlier
filter."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from hetnav.perception.pointcloud import GRID_M, radius_outlier_mask, voxel_downsample
from property_tests.strategies import point_clouds, seeds


@given(point_clouds())
@example(np.array([[-0.2, 0.0, 0.0]] * 3))  # their float mean, -0.20000000000000004, is a cell down
def test_gridding_reduces_keeps_each_mean_in_its_cell_and_is_idempotent(pts):
    g = voxel_downsample(pts)
    assert len(g) <= len(pts)
    # one output per occupied cell, in increasing cell order, each the mean of its points
    cells, inverse = np.unique(np.floor(pts / GRID_M).astype(np.int64), axis=0, return_inverse=True)
    assert g.shape == cells.shape
    sums = np.zeros(cells.shape)
    np.add.at(sums, inverse.ravel(), pts)
    means = sums / np.bincount(inverse.ravel())[:, None]
    np.testing.assert_allclose(g, means, rtol=0, atol=1e-12 * (1 + np.abs(pts).max()))
    np.testing.assert_array_equal(np.floor(g / GRID_M).astype(np.int64), cells)
    np.testing.assert_array_equal(voxel_downsample(g), g)


@given(point_clouds(), st.floats(0.02, 0.3), st.floats(0.0, 0.2), st.integers(0, 20))
def test_radius_filter_is_monotone_in_its_radius(pts, r, dr, k):
    """A larger radius keeps a superset; each mask is 'more than k others strictly within'."""
    small = radius_outlier_mask(pts, r, k)
    large = radius_outlier_mask(pts, r + dr, k)
    assert not (small & ~large).any(), np.flatnonzero(small & ~large)
    d = pts[None, :, :] - pts[:, None, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    np.fill_diagonal(d2, np.inf)
    for radius, got in ((r, small), (r + dr, large)):
        np.testing.assert_array_equal(got, (d2 < radius * radius).sum(axis=1) > k)


@given(
    point_clouds(max_points=50),
    st.floats(0.0, 1.0),
    seeds,
    st.integers(0, 2),
    st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_gridding_drops_non_finite_points(pts, share, seed, axis, value):
    """Rows with a nan or inf are left out, all of them too (an empty cloud, no error)."""
    bad = np.random.default_rng(seed).random(len(pts)) < share
    dirty = pts.copy()
    dirty[bad, axis] = value
    np.testing.assert_array_equal(voxel_downsample(dirty), voxel_downsample(pts[~bad]))
