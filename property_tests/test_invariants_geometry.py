"""Camera projection (paper Eq. 5) and back-projection (Eq. 6) invert each other, for any
pinhole camera (independent focal lengths, any principal point), and the obstacle-pixel
back-projection of the point-cloud stage lands every point on its pixel's ray."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from hetnav.geometry import (
    back_project,
    invert_transform,
    make_transform,
    project,
    rot_x,
    rot_y,
    rot_z,
    transform_points,
)
from hetnav.perception.pointcloud import back_project_pixels
from property_tests.strategies import camera_intrinsics, seeds

slopes = st.floats(-2.0, 2.0)
depths = st.floats(0.05, 50.0)


@given(camera_intrinsics(), slopes, slopes, depths)
def test_projecting_then_back_projecting_gives_the_point(K, sx, sy, z):
    p = np.array([[sx * z, sy * z, z]])
    back = back_project(project(p, K), p[:, 2], K)
    np.testing.assert_allclose(back, p, rtol=1e-12, atol=1e-12 * z)


@given(camera_intrinsics(), st.floats(0.0, 1.0), st.floats(0.0, 1.0), depths)
def test_back_projecting_then_projecting_gives_the_pixel(K, fu, fv, z):
    uv = np.array([[fu * (K.width - 1), fv * (K.height - 1)]])
    pts = back_project(uv, np.array([z]), K)
    assert pts[0, 2] == z
    np.testing.assert_allclose(project(pts, K), uv, rtol=0, atol=1e-9)


@given(camera_intrinsics(), seeds)
def test_back_projected_obstacle_pixels_lie_on_their_rays(K, seed):
    """Every masked pixel with a valid depth becomes one point, which the inverse camera
    pose and Eq. 5 take back to that pixel at that depth."""
    rng = np.random.default_rng(seed)
    h, w = min(K.height, 12), min(K.width, 16)
    depth = rng.uniform(0.1, 20.0, (h, w))
    depth[rng.random((h, w)) < 0.2] = 0.0
    depth[rng.random((h, w)) < 0.1] = np.nan
    mask = rng.random((h, w)) < 0.7
    a, b, c = rng.uniform(-np.pi, np.pi, 3)
    T = make_transform(rot_z(a) @ rot_y(b) @ rot_x(c), rng.uniform(-5.0, 5.0, 3))
    pts = back_project_pixels(depth, mask, K, T)
    v, u = np.nonzero(mask & (depth > 0) & np.isfinite(depth))
    assert pts.shape == (len(v), 3)
    cam = transform_points(invert_transform(T), pts)
    np.testing.assert_allclose(cam[:, 2], depth[v, u], rtol=1e-9)
    np.testing.assert_allclose(project(cam, K), np.stack([u, v], -1), rtol=0, atol=1e-6)
