"""Sensors against analytic geometry."""

import math

import numpy as np
import pytest

from hetnav.config import CameraConfig, LidarConfig, SimConfig
from hetnav.geometry import (
    back_project,
    invert_transform,
    pose2d_to_transform,
    project,
    transform_points,
)
from hetnav.sim import NavEnv
from hetnav.types import Label, Pose2D
from hetnav.worldgen.spec import Obstacle

SIGMA = LidarConfig().sigma_m


def test_lidar_box_at_known_distance(make_room):
    box = Obstacle("box", 3.0, 0.0, 0.0, 0.5, 0.5, 1.0)
    with NavEnv(make_room(obstacles=(box,))) as env:
        env.reset(seed=1)
        scan = env.scan()
        ang = scan.angles
        # beams that hit the box's front face x = 2.75 (|y| <= 0.25)
        hit_face = np.abs(2.75 * np.tan(ang)) < 0.24
        hit_face &= np.abs(ang) < math.pi / 2
        expected = 2.75 / np.cos(ang[hit_face])
        err = scan.ranges[hit_face] - expected
        assert hit_face.sum() >= 9
        assert np.all(np.abs(err) < 5 * SIGMA)
        # the noise is really there and has the configured spread
        many = np.concatenate([env.scan().ranges[hit_face] - expected for _ in range(40)])
        assert np.std(many) == pytest.approx(SIGMA, rel=0.25)
        # noise-free scan: exact to float precision
        exact = env.scan(noise=False).ranges[hit_face]
        assert np.allclose(exact, expected, atol=1e-4)
        # backwards: the wall at x = -5
        back = np.abs(wrap := np.abs(ang)) > math.pi - 0.05
        assert np.allclose(
            env.scan(noise=False).ranges[back], 5.0 / np.cos(math.pi - wrap[back]), atol=1e-3
        )


def test_lidar_no_return_is_inf_and_too_close_is_minus_inf(make_room):
    cfg = SimConfig(lidar=LidarConfig(range_max_m=3.0, sigma_m=0.0))
    box = Obstacle("box", 0.3, 0.0, 0.0, 0.2, 0.2, 1.0)  # near face 0.2 m: below range_min 0.12? no
    with NavEnv(make_room(obstacles=(box,)), cfg) as env:
        env.reset(seed=0, options={"start": Pose2D(0.0, 2.0, 0.0)})
        scan = env.scan()
        assert np.isposinf(scan.ranges).sum() > 0  # the far walls lie beyond 3 m
        env.reset(seed=0, options={"start": Pose2D(0.1, 0.0, 0.0)})  # robot overlapping box
        assert not np.isnan(env.scan().ranges).any()
    cfg2 = SimConfig(lidar=LidarConfig(range_min_m=0.5, sigma_m=0.0))
    with NavEnv(make_room(), cfg2) as env:
        env.reset(options={"start": Pose2D(4.7, 0.0, 0.0)})
        r = env.scan().ranges
        assert np.isneginf(r[180])  # 0.3 m to the wall, under range_min


def test_lidar_dropout_rate(make_room):
    cfg = SimConfig(lidar=LidarConfig(dropout=0.1))
    with NavEnv(make_room(), cfg) as env:
        env.reset(seed=3)
        frac = np.mean([np.isinf(env.scan().ranges).mean() for _ in range(30)])
        assert frac == pytest.approx(0.1, abs=0.02)


def test_depth_of_a_facing_wall_is_the_plane_distance(make_room):
    """A fronto-parallel wall has constant depth along the optical axis."""
    with NavEnv(make_room(size_m=10.0)) as env:
        env.reset(options={"start": Pose2D(2.0, 0.0, 0.0)})
        fr = env.render()
        wall = fr.labels == Label.WALL
        # camera 0.2 m ahead of base; wall's inner face at x = 5
        expected = 5.0 - 2.0 - CameraConfig().x_m
        d = fr.depth[wall]
        central = wall.copy()
        central[:, :200] = False
        central[:, 312:] = False
        assert np.allclose(fr.depth[central], expected, atol=0.01)
        assert d.max() < math.hypot(expected, 5.0) + 0.05  # side walls are farther
        floor = fr.labels == Label.ROAD
        # floor depth at row v: z = h * f / (v - cy) for a level camera at height h
        rows = np.nonzero(floor.any(axis=1))[0]
        v = rows[-1]
        col = fr.depth[v, 256]
        K = fr.intrinsics
        assert col == pytest.approx(0.5 * K.fy / (v - K.cy), rel=0.01)


def test_back_projected_pixels_land_on_the_geometry(make_room):
    """Eq. 6 with the rendered depth gives 3D points on the box's front face."""
    box = Obstacle("box", 2.5, 0.3, 0.0, 0.4, 0.6, 0.8)
    with NavEnv(make_room(obstacles=(box,))) as env:
        env.reset()
        fr = env.render()
        v, u = np.nonzero(fr.instances == 0)
        pts_cam = back_project(np.stack([u, v], -1), fr.depth[v, u], fr.intrinsics)
        T_world_cam = pose2d_to_transform(env.pose.as_array()) @ env.config.camera.T_base_camera
        pts = transform_points(T_world_cam, pts_cam)
        # visible faces: front x = 2.3 (and maybe top z = 0.8)
        on_front = np.abs(pts[:, 0] - 2.3) < 0.01
        on_top = np.abs(pts[:, 2] - 0.8) < 0.01
        assert (on_front | on_top).mean() > 0.97
        assert np.all((pts[:, 1] > 0.0 - 0.01) & (pts[:, 1] < 0.6 + 0.01))
        # and the box's projected corners bound its pixels
        corners = np.array([[2.3, 0.0, 0.0], [2.3, 0.6, 0.8]])
        uv = project(transform_points(invert_transform(T_world_cam), corners), fr.intrinsics)
        assert u.min() == pytest.approx(uv[:, 0].min(), abs=1.0)
        assert u.max() == pytest.approx(uv[:, 0].max(), abs=1.0)
        assert v.max() == pytest.approx(uv[:, 1].max(), abs=1.0)


@pytest.mark.parametrize("kind", ["person", "chair", "table", "box", "low", "overhang", "slab"])
def test_labels_of_each_obstacle_kind(make_room, kind):
    dims = {
        "person": (0.3, 0.5, 1.7, 0.0),
        "chair": (0.6, 0.6, 0.95, 0.0),
        "table": (1.0, 0.7, 0.75, 0.0),
        "box": (0.5, 0.5, 0.6, 0.0),
        "low": (0.6, 0.6, 0.15, 0.0),
        "overhang": (0.4, 1.0, 0.1, 0.4),
        "slab": (0.5, 0.8, 0.2, 0.7),
    }[kind]
    L, W, H, z0 = dims
    o = Obstacle(kind, 2.0, 0.0, 0.0, L, W, H, z0)
    with NavEnv(make_room(obstacles=(o,))) as env:
        env.reset()
        fr = env.render()
        assert (fr.labels == Label.OBSTACLE).sum() > 300
        assert np.array_equal(fr.labels == Label.OBSTACLE, fr.instances == 0)
        assert fr.labels[-1, 256] == Label.ROAD  # floor just ahead of the robot
        assert fr.labels[-1, 0] == Label.ROAD
        # the far wall fills the band above the horizon, wherever the obstacle is not
        band = fr.labels[40:100]
        assert (band[band != Label.OBSTACLE] == Label.WALL).all()
        # depth of obstacle pixels: between the near face and the far side
        d = fr.depth[fr.instances == 0]
        assert d.min() > 2.0 - L / 2 - 0.2 - 0.05
        assert d.max() < 2.0 + L / 2 + 0.5


def test_low_obstacle_invisible_to_lidar_visible_to_camera(make_room):
    low = Obstacle("low", 2.0, 0.0, 0.0, 0.6, 0.6, 0.15)
    tall = Obstacle("box", 2.0, 0.0, 0.0, 0.6, 0.6, 0.8)
    with NavEnv(make_room(obstacles=(low,))) as env:
        env.reset()
        r = env.scan(noise=False).ranges
        assert r[180] == pytest.approx(5.0, abs=1e-3)  # beam passes over it to the wall
        assert (env.render().labels == Label.OBSTACLE).sum() > 500
    with NavEnv(make_room(obstacles=(tall,))) as env:
        env.reset()
        assert env.scan(noise=False).ranges[180] == pytest.approx(1.7, abs=1e-3)


def test_overhang_above_scan_plane_hits_the_body(make_room):
    shelf = Obstacle("overhang", 2.0, 0.0, 0.0, 0.4, 1.0, 0.1, 0.40)
    cfg = SimConfig(render_camera=False)
    with NavEnv(make_room(obstacles=(shelf,)), cfg) as env:
        env.reset()
        assert env.scan(noise=False).ranges[180] == pytest.approx(5.0, abs=1e-3)
        collided = False
        for _ in range(60):
            _, _, term, _, info = env.step((0.5, 0.0))
            if info["collision"]:
                collided = True
                break
        assert collided
        assert env.pose.x == pytest.approx(2.0 - 0.2 - 0.25, abs=0.06)


def test_stereo_pair_disparity_matches_depth(make_room):
    """The right camera sees the same wall point shifted by f * b / z pixels."""
    with NavEnv(make_room(), SimConfig()) as env:
        env.reset(options={"start": Pose2D(1.0, 0.0, 0.0)})
        pair = env.render_stereo()
        z = pair.left.depth[20:60, 200:300].mean()
        f = pair.left.intrinsics.fx
        disparity = f * pair.baseline / z
        # find the shift that best aligns a row band of the two images
        L = pair.left.rgb[20:60].astype(float).mean(axis=2)
        R = pair.right.rgb[20:60].astype(float).mean(axis=2)
        errs = [np.abs(L[:, 100 + d : 400 + d] - R[:, 100:400]).mean() for d in range(0, 30)]
        assert int(np.argmin(errs)) == pytest.approx(disparity, abs=1.0)


@pytest.mark.parametrize(("width", "height"), [(512, 256), (256, 128), (64, 48)])
def test_principal_point_matches_the_renderer(make_room, width, height):
    """An edge a hair above / left of the optical axis starts exactly at (cx, cy)."""
    for eps, first_row, first_col in ((1e-3, 0, 0), (-1e-3, 1, 1)):
        o = Obstacle("box", 3.5, -1.5 + eps / 2, 0.0, 0.6, 3.0 + eps, 0.5 + eps)
        cfg = SimConfig(camera=CameraConfig(width=width, height=height))
        with NavEnv(make_room(obstacles=(o,)), cfg) as env:
            env.reset()
            fr = env.render()
            m = fr.instances == 0
            K = fr.intrinsics
            assert np.nonzero(m.any(axis=1))[0].min() == K.cy + first_row
            assert np.nonzero(m.any(axis=0))[0].min() == K.cx + first_col


def test_a_vertex_on_the_eye_plane_does_not_hang_the_renderer(make_room):
    """PyBullet's tiny renderer loops forever on a vertex at depth 0; the camera nudges its
    eye off that plane. The box's near face lies exactly on the camera's plane (x = 0.2)."""
    box = Obstacle("box", 0.3, -1.0, 0.0, 0.2, 0.2, 1.0)
    with NavEnv(make_room(obstacles=(box,))) as env:
        env.reset()
        fr = env.render()
        shift = fr.T_world_camera[0, 3] - (env.pose.x + env.config.camera.x_m)
        assert shift != 0.0 and abs(shift) <= 2e-3
        assert (fr.labels == Label.WALL).any()
