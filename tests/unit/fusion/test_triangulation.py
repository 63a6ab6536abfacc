"""Motion stereo for camera-only obstacles (hetnav.fusion.triangulation): vertical edges, and
horizontal rims, which range what a forward-moving camera has straight ahead."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hetnav.config import CameraConfig, FusionConfig, LidarConfig
from hetnav.fusion.fuser import HeterogeneousFusion, complementary_correct
from hetnav.fusion.measurements import CameraObject, RimRays, camera_objects, polar_from
from hetnav.fusion.triangulation import (
    OutlineCorrector,
    RimTriangulator,
    outline_scale,
    triangulate_rays,
)
from hetnav.geometry import pose2d_to_transform, transform_points
from hetnav.perception.pointcloud import back_project
from hetnav.types import LaserScan, OccupancyGrid, Pose2D


def _rays_to(point, origins, noise_rad=0.0, rng=None):
    d = np.asarray(point) - np.asarray(origins)
    ang = np.arctan2(d[:, 1], d[:, 0])
    if noise_rad:
        ang = ang + rng.normal(0.0, noise_rad, len(ang))
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def test_rays_from_a_moving_camera_meet_at_the_edge():
    origins = np.column_stack([np.linspace(0.0, 0.6, 7), np.zeros(7)])
    edge = np.array([2.0, 0.5])
    est = triangulate_rays(origins, _rays_to(edge, origins), 0.004)
    assert est is not None and est.rays == 7
    assert np.allclose(est.xy, edge, atol=1e-9)
    assert est.chi2 == pytest.approx(0.0, abs=1e-12)


def test_the_covariance_says_how_much_the_baseline_is_worth():
    rng = np.random.default_rng(3)
    origins = np.column_stack([np.linspace(0.0, 0.6, 7), np.zeros(7)])
    wide = np.array([2.0, 0.8])  # far off the direction of travel: much parallax
    ahead = np.array([2.0, 0.05])  # nearly straight ahead: the rays barely turn
    s_wide = triangulate_rays(origins, _rays_to(wide, origins), 0.004).sigma_along(origins[-1])
    s_ahead = triangulate_rays(origins, _rays_to(ahead, origins), 0.004).sigma_along(origins[-1])
    assert s_ahead > 5 * s_wide
    # the stated sigma is the spread of the estimate under that bearing noise
    errs = []
    for _ in range(300):
        e = triangulate_rays(origins, _rays_to(wide, origins, 0.004, rng), 0.004)
        if e is not None:
            errs.append(np.linalg.norm(e.xy - origins[-1]) - np.linalg.norm(wide - origins[-1]))
    assert len(errs) > 250
    assert np.std(errs) == pytest.approx(s_wide, rel=0.25)


def test_too_few_parallel_or_disagreeing_rays_give_nothing():
    origins = np.column_stack([np.linspace(0.0, 0.6, 7), np.zeros(7)])
    edge = np.array([2.0, 0.5])
    assert triangulate_rays(origins[:2], _rays_to(edge, origins[:2]), 0.004) is None
    # all from one place: no baseline at all
    same = np.zeros((5, 2))
    assert triangulate_rays(same, _rays_to(edge, same), 0.004) is None
    # half the rays point at another place: they do not meet
    dirs = _rays_to(edge, origins)
    dirs[4:] = _rays_to(np.array([3.0, 1.5]), origins[4:])
    assert triangulate_rays(origins, dirs, 0.004) is None
    # the rays meet behind the cameras
    assert triangulate_rays(origins, -_rays_to(edge, origins), 0.004) is None


def test_the_outline_scale_takes_the_cloud_onto_the_triangulated_edges():
    o, oz = np.array([0.2, 0.0]), 0.5
    yy, zz = np.meshgrid(np.linspace(-0.4, 0.4, 21), np.linspace(0.4, 0.5, 3))
    # a box's front: its middle 0.1 m nearer than its edges, which the net gets right in
    # relative depth, but all of it 2.1 times too far
    x = 1.5 - 0.1 * (1.0 - np.abs(yy.ravel()) / 0.4)
    truth = np.column_stack([x, yy.ravel(), zz.ravel()])
    far = complementary_correct(truth, o, oz, 2.1, 0.0)
    origins = np.column_stack([np.linspace(-0.4, 0.2, 7), np.zeros(7)])
    edges = [
        triangulate_rays(origins, _rays_to(np.array([1.5, y]), origins), 0.004) for y in (0.4, -0.4)
    ]
    # (the cloud's range at an edge is over a band of bearings next to it, a little nearer)
    s = outline_scale(far, o, edges)
    assert s == pytest.approx(1 / 2.1, rel=0.02)
    # the shape survives: the middle stays in front of the line between the edges
    back = complementary_correct(far, o, oz, s, 0.0)
    assert np.abs(back - truth).max() < 0.03
    mid = np.abs(truth[:, 1]) < 0.05
    assert (back[mid, 0] < 1.5 - 0.05).all()
    assert outline_scale(far, o, edges[:1]) == pytest.approx(1 / 2.1, rel=0.02)
    assert outline_scale(far, o, []) is None


def _slab_object(
    cam_xy, slab_x=1.5, half_w=0.4, z=(0.45, 0.52), scale=2.0, plane=0.3, lidar_xy=None
):
    """A floating slab the depth source puts ``scale`` times too far along the rays, with
    the edge rays of its true ends, like :func:`camera_objects` gives them."""
    ys = np.arange(-half_w, half_w + 1e-9, 0.04)
    zs = np.arange(z[0], z[1] + 1e-9, 0.02)
    yy, zz = np.meshgrid(ys, zs)
    truth = np.column_stack([np.full(yy.size, slab_x), yy.ravel(), zz.ravel()])
    cloud = complementary_correct(truth, np.asarray(cam_xy), 0.5, scale, 0.0)
    roi = np.abs(cloud[:, 2] - plane) <= 0.12
    ends = np.array([[slab_x, half_w], [slab_x, -half_w]])  # left (bearing +), right
    c = cloud[roi] if roi.any() else cloud
    return CameraObject(
        cloud=cloud,
        roi=roi,
        z=polar_from(
            np.asarray(cam_xy) if lidar_xy is None else np.asarray(lidar_xy),
            0.0,
            c[:, :2].mean(axis=0)[None],
        )[0],
        in_plane=bool(roi.any()),
        depth_m=float(np.median(cloud[:, 0])),
        camera_xy=np.asarray(cam_xy, float),
        camera_z=0.5,
        instance=0,
        edge_dirs=_rays_to(ends, np.tile(cam_xy, (2, 1))),
        edge_ok=np.array([True, True]),
        edge_sigma_rad=1.0 / 256.0,
    ), truth


def test_the_corrector_puts_a_slab_the_net_put_too_far_back_where_it_is():
    corr = OutlineCorrector(15, 0.15, 0.30, 0.0, miss_limit=6)
    seen = []
    for k in range(8):
        x = 0.1 * k
        obj, truth = _slab_object((0.2 + x, 0.0))
        (out,) = corr.correct([obj], np.array([x + 0.2, 0.0]), 0.0, 0.3, 0.12, 0.02)
        seen.append(out)
    assert not seen[0].triangulated  # one view: nothing to triangulate yet
    last = seen[-1]
    assert last.triangulated and last.sigma_m < 0.1
    assert np.abs(last.cloud[:, 0] - 1.5).max() < 0.05
    # lifted back out of the scan plane the far depth smeared it into
    assert seen[0].in_plane and not last.in_plane
    assert last.cloud[:, 2].min() > 0.44


def test_a_thin_slab_before_a_tall_crate_keeps_its_own_outline():
    """hall-0 seed 83: a thin overhang at the camera's height seen against a tall crate that
    shares its bearings. Followed by bearing alone, the crate took the slab's outline from
    frame to frame and the slab never gathered rays; the elevations keep them apart."""
    corr = OutlineCorrector(15, 0.15, 0.30, 0.0, miss_limit=6)
    triangulated = []
    for k in range(8):
        x = 0.1 * k
        cam = np.array([0.2 + x, 0.0])
        slab, _ = _slab_object(cam, z=(0.52, 0.60))
        g = np.arange(-0.6, 0.6 + 1e-9, 0.05)
        crate = np.array([[3.5, y, z] for y in g for z in np.arange(0.0, 1.2 + 1e-9, 0.05)])
        crate_obj = replace(
            slab,
            cloud=crate,
            roi=np.abs(crate[:, 2] - 0.3) <= 0.12,
            z=polar_from(cam, 0.0, crate[:, :2].mean(axis=0)[None])[0],
            in_plane=True,
            instance=1,
            edge_dirs=_rays_to(np.array([[3.5, 0.6], [3.5, -0.6]]), np.tile(cam, (2, 1))),
        )
        out = corr.correct([crate_obj, slab], cam, 0.0, 0.3, 0.12, 0.02)
        triangulated.append(out[1].triangulated)
    # each outline holds its own object's rays of every frame: the slab is ranged from its
    # third view on (taken by the crate, its rays were mixed with the crate's and dropped)
    assert [len(ol.tri._rays[0]) for ol in corr.outlines] == [8, 8]
    assert triangulated == [False, False] + [True] * 6
    assert np.abs(out[1].cloud[:, 0] - 1.5).max() < 0.05


def _wall_scan(x_m, lidar, pose_x):
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    r = np.full(lidar.beams, np.inf)
    front = np.abs(ang) < 0.6  # the wall within the map
    r[front] = (x_m - pose_x - lidar.x_m) / np.cos(ang[front])
    return LaserScan(
        r, lidar.angle_min, lidar.angle_increment, lidar.range_min_m, lidar.range_max_m
    )


@pytest.mark.parametrize("triangulate", [False, True])
def test_a_floating_slab_put_at_the_walls_depth_is_found_only_by_motion_stereo(triangulate):
    """The failure of stop 20's overhang collisions, reduced: the net puts a slab floating
    at the camera's height at the depth of the mapped wall behind it, which smears the cloud
    down into the scan plane, where the map explains the returns."""
    from hetnav.fusion.measurements import StaticMapFilter

    lidar = LidarConfig(sigma_m=0.0)
    occ = np.zeros((120, 200), bool)
    occ[:, 120:124] = True  # a wall at x = 3.0-3.2 m across the whole map
    grid = OccupancyGrid.from_occupancy(occ, 0.05, Pose2D(-3.0, -3.0, 0.0))
    static = StaticMapFilter(grid, 0.15)
    cfg = FusionConfig(drop_mapped=True, triangulate=triangulate)
    fusion = HeterogeneousFusion(cfg, lidar, lambda r: 0.05 * r, static)
    for k in range(8):
        x = 0.1 * k
        # the camera (0.2 m ahead of the base) sees the slab at 2.13x its range: at the wall
        scale = (3.0 - 0.2 - x) / (1.5 - 0.2 - x)
        obj, _ = _slab_object((0.2 + x, 0.0), scale=scale, lidar_xy=(x + lidar.x_m, 0.0))
        out = fusion.update(0.2 * k, Pose2D(x, 0.0, 0.0), _wall_scan(3.0, lidar, x), [obj])
    if not triangulate:
        assert out.tracks == ()  # taken for the wall: the robot would drive into it
        return
    (t,) = out.tracks
    assert t.camera_only
    assert abs(t.xy[0] - 1.5) < 0.05
    assert np.abs(t.footprint[:, 0] - 1.5).max() < 0.05


def test_a_triangulated_object_the_lidar_sees_is_fused_as_measured():
    """A box front the scan plane crosses: motion stereo hands it on as the net measured
    it, and the competitive fusion puts it where the LiDAR says."""
    lidar = LidarConfig(sigma_m=0.0)
    fusion = HeterogeneousFusion(FusionConfig(triangulate=True), lidar, lambda r: 0.05 * r)
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams)
    for k in range(8):
        x = 0.1 * k
        obj, _ = _slab_object((0.2 + x, 0.0), z=(0.02, 0.5), scale=1.1, lidar_xy=(x, 0.0))
        r = np.full(lidar.beams, np.inf)
        hit = (np.abs((1.5 - x) * np.tan(ang)) <= 0.4) & (np.abs(ang) < math.pi / 2)
        r[hit] = (1.5 - x) / np.cos(ang[hit])
        scan = LaserScan(
            r, lidar.angle_min, lidar.angle_increment, lidar.range_min_m, lidar.range_max_m
        )
        out = fusion.update(0.2 * k, Pose2D(x, 0.0, 0.0), scan, [obj])
    (t,) = out.tracks
    assert t.lidar and t.camera
    assert abs(t.xy[0] - 1.5) < 0.02
    # it was triangulated, and handed on as measured because the scan has returns there
    pose, origin = Pose2D(x, 0.0, 0.0), np.array([x, 0.0])
    (c,) = fusion.outlines.correct([obj], origin, 0.0, 0.3, 0.12, 0.02)
    assert c.triangulated and c.measured is obj
    polar, _ = fusion._returns(scan, pose, origin)
    assert fusion._lidar_measured([c], polar, origin, 0.0, scan)[0] is obj
    # with the returns from a wall behind it instead, the corrected object stands
    r[hit] = (3.0 - x) / np.cos(ang[hit])
    behind = LaserScan(
        r, lidar.angle_min, lidar.angle_increment, lidar.range_min_m, lidar.range_max_m
    )
    polar, _ = fusion._returns(behind, pose, origin)
    assert fusion._lidar_measured([c], polar, origin, 0.0, behind)[0] is c


def test_camera_objects_give_the_outline_edges_and_which_to_trust():
    cam = CameraConfig(width=128, height=64)
    K = cam.intrinsics
    pose = Pose2D(1.0, 2.0, 0.3)
    T_wc = pose2d_to_transform(pose.as_array()) @ cam.T_base_camera
    depth = np.full((64, 128), 2.0)
    inst = np.full((64, 128), -1)
    inst[20:40, 30:50] = 0  # well inside the image
    inst[20:40, 0:10] = 1  # cut by the left border
    inst[20:40, 80:90] = 2
    inst[20:40, 90:100] = 3  # touching object 2 on its right
    objs = camera_objects(
        depth, inst, K, T_wc, pose, LidarConfig().T_base_lidar, FusionConfig(min_neighbors=0)
    )
    by = {o.instance: o for o in objs}
    assert by[0].edge_ok.tolist() == [True, True]
    assert by[1].edge_ok.tolist() == [False, True]
    assert by[2].edge_ok.tolist() == [True, False]
    assert by[3].edge_ok.tolist() == [False, True]
    # the left edge ray runs through the outer boundary of column 30, in the world frame
    want = pose.theta - math.atan((29.5 - K.cx) / K.fx)
    d = by[0].edge_dirs
    assert math.atan2(d[0, 1], d[0, 0]) == pytest.approx(want, abs=1e-9)
    want_r = pose.theta - math.atan((49.5 - K.cx) / K.fx)
    assert math.atan2(d[1, 1], d[1, 0]) == pytest.approx(want_r, abs=1e-9)
    assert by[0].edge_sigma_rad == pytest.approx(1.0 / K.fx)


def test_an_edge_against_what_lies_behind_is_the_objects_own():
    """hall-0 seed 83: a thin overhang seen against crates that the segmentation also calls
    obstacles. Where the crate runs on above and below the overhang's end (a T-junction),
    the crate is behind it and the end is the overhang's; an obstacle that stops at the
    object's end may hide it, and the end is not trusted."""
    cam = CameraConfig(width=128, height=64)
    pose = Pose2D(0.0, 0.0, 0.0)
    T_wc = pose2d_to_transform(pose.as_array()) @ cam.T_base_camera
    depth = np.full((64, 128), 2.0)
    inst = np.full((64, 128), -1)
    inst[10:50, 10:40] = 0  # a crate ...
    inst[28:32, 20:50] = 1  # ... behind a strip whose left end lies on it
    inst[20:45, 60:70] = 2  # a post that stops where the next strip appears: it may hide it
    inst[28:32, 70:90] = 3
    inst[28:32, 100:110] = 4  # a strip whose right end lies on the top of a box below it
    inst[30:50, 111:120] = 5  # beside it, a box that does not reach its end column
    inst[32:50, 95:111] = 6  # under it, a box that holds its end column: not box 5's vouch
    objs = camera_objects(
        depth,
        inst,
        cam.intrinsics,
        T_wc,
        pose,
        LidarConfig().T_base_lidar,
        FusionConfig(min_neighbors=0),
    )
    by = {o.instance: o for o in objs}
    assert by[1].edge_ok.tolist() == [True, True]  # the crate passes behind its left end
    assert by[3].edge_ok.tolist() == [False, True]  # the post stops at the strip's end
    # box 5 beside its right end stops there; box 6 below the end is another obstacle and
    # does not make box 5 pass behind
    assert by[4].edge_ok.tolist() == [True, False]


# -- rims ----------------------------------------------------------------------------------

CAM = CameraConfig(width=256, height=128)
LIDAR = LidarConfig()


def _render(pose: Pose2D, x: float, y: tuple[float, float], z: tuple[float, float], scale=1.0):
    """Depth and instances of the front face ``x = const`` of a box, as the camera at
    ``pose`` sees it; the depth ``scale`` times too far (a net that errs in scale)."""
    K = CAM.intrinsics
    T = pose2d_to_transform(pose.as_array()) @ CAM.T_base_camera
    v, u = np.mgrid[0 : CAM.height, 0 : CAM.width]
    px = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64)  # pixel centres
    o = T[:3, 3]
    d = transform_points(T, back_project(px, np.ones(len(px)), K)) - o  # z_cam = 1 per unit t
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x - o[0]) / d[:, 0]
    hit = o + t[:, None] * d
    face = (t > 0) & (hit[:, 1] >= y[0]) & (hit[:, 1] <= y[1])
    face &= (hit[:, 2] >= z[0]) & (hit[:, 2] <= z[1])
    inst = np.where(face, 0, -1).reshape(CAM.height, CAM.width)
    depth = np.where(face, t * scale, 0.0).reshape(CAM.height, CAM.width)
    return depth, inst, T


def _objects(pose, *box, scale=1.0):
    depth, inst, T = _render(pose, *box, scale=scale)
    cfg = FusionConfig()
    return camera_objects(depth, inst, CAM.intrinsics, T, pose, LIDAR.T_base_lidar, cfg)


def _drive(corrector, box, scale, xs):
    out = []
    for x in xs:
        (obj,) = _objects(Pose2D(x, 0.0, 0.0), *box, scale=scale)
        (o,) = corrector.correct([obj], np.array([x, 0.0]), 0.0, LIDAR.height_m, 0.12, 0.02)
        out.append(o)
    return out


# a board as wide as the view, straight ahead at x = 2.5 m, across the camera's height
BOARD = (2.5, (-4.0, 4.0), (0.40, 0.62))


def test_camera_objects_give_the_rims_the_object_owns():
    (obj,) = _objects(Pose2D(0.0, 0.0, 0.0), *BOARD)
    bottom, top = obj.rims
    cam_z = CAM.T_base_camera[2, 3]
    rho = 2.5 - CAM.x_m
    # every column's rim ray rises (falls) to the board's edge at its range
    ranges = rho / bottom.dirs[:, 0]
    assert np.allclose(bottom.slopes * ranges, 0.40 - cam_z, atol=0.5 * rho / 128 * 2)
    assert np.allclose(top.slopes * rho / top.dirs[:, 0], 0.62 - cam_z, atol=0.5 * rho / 64)
    assert (bottom.slopes < 0).all() and (top.slopes > 0).all()
    # cut by the image's bottom row: no bottom rim of its own
    (low,) = _objects(Pose2D(0.0, 0.0, 0.0), 1.0, (-0.3, 0.3), (0.0, 0.3))
    assert low.rims[0] is None and low.rims[1] is not None
    # a chair's seat on its post, one segment: the lower outline is no one rim
    pose = Pose2D(0.0, 0.0, 0.0)
    seat = _render(pose, 2.0, (-0.25, 0.25), (0.30, 0.38))
    post = _render(pose, 2.0, (-0.03, 0.03), (0.05, 0.30))
    depth, inst = np.maximum(seat[0], post[0]), np.maximum(seat[1], post[1])
    (chair,) = camera_objects(
        depth, inst, CAM.intrinsics, seat[2], pose, LIDAR.T_base_lidar, FusionConfig()
    )
    assert chair.rims[0] is None and chair.rims[1] is not None


def test_a_board_straight_ahead_is_ranged_by_its_rims_alone():
    """Its vertical edges are cut by the image's borders, so only the rims give a range."""
    xs = 0.1 * np.arange(10)
    plain = _drive(OutlineCorrector(15, 0.15, 0.30, 0.0, 6, rims=False), BOARD, 2.0, xs)
    assert not any(o.triangulated for o in plain)
    out = _drive(OutlineCorrector(15, 0.15, 0.30, 0.0, 6), BOARD, 2.0, xs)
    assert not out[0].triangulated
    last = out[-1]
    assert last.triangulated
    front = np.percentile(last.cloud[:, 0], 50)
    assert front == pytest.approx(2.5, abs=0.08)
    # measured far behind, the cloud was put back where the board is
    assert np.percentile(out[0].cloud[:, 0], 50) > 4.0


def test_a_box_on_the_floor_is_ranged_at_its_base():
    # the bottom rim is cut by the image bottom at first; from farther back it is seen
    rims = RimTriangulator(15, 1.0 / CAM.intrinsics.fy)
    for x in 0.1 * np.arange(8):
        (obj,) = _objects(Pose2D(x, 0.0, 0.0), 4.0, (-0.3, 0.3), (0.0, 0.5))
        rims.add(obj.camera_xy, obj.rims[0])
    assert rims.height_m == pytest.approx(-CAM.T_base_camera[2, 3], abs=0.03)
    # 0.7 m of baseline at 3-4 m, one pixel 1/128 rad: a few decimetres, and it says so
    e = rims.estimate
    sigma = e.sigma_along(obj.camera_xy)
    assert 0.05 < sigma < 0.5 and abs(e.xy[0] - 4.0) < 2 * sigma


def test_no_baseline_or_no_single_height_gives_no_rim():
    sigma = 1.0 / CAM.intrinsics.fy
    (obj,) = _objects(Pose2D(0.0, 0.0, 0.0), *BOARD)
    still = RimTriangulator(15, sigma)
    for _ in range(8):  # standing still: every height fits the rays
        still.add(obj.camera_xy, obj.rims[0])
    assert still.estimate is None
    # a rim whose columns lie at unrelated heights (a chair's legs and seat) disagrees
    rng = np.random.default_rng(0)
    mixed = RimTriangulator(15, sigma)
    for k in range(8):
        o = np.array([0.1 * k, 0.0])
        b = np.linspace(-0.4, 0.4, 40)
        rho = (2.5 - o[0]) / np.cos(b)
        h = rng.choice([-0.45, -0.25], size=len(b))
        mixed.add(o, RimRays(np.stack([np.cos(b), np.sin(b)], axis=1), h / rho))
    assert mixed.estimate is None


def test_frames_from_where_the_camera_stood_still_do_not_range_a_rim():
    """``hetnav run worlds/corridor-5.json --seed 57`` (trained nets), t = 18.4-19.4 s: a
    box's base rim over 15 frames, the last 7 from one camera centre (the robot waited for a
    path). Those frames fit every height equally well, and let a rim 2 cm below the camera,
    0.12 m ahead, win with a sigma of 3 mm: the box's cloud went there and closed the
    corridor. Left out, the rim stays on the floor, at the box's 2.6 m."""
    data = np.load(Path(__file__).parent / "data" / "rim_stood_still.npz")
    rim = RimTriangulator(int(data["window"]), 1.0)
    rim.sigma_s = float(data["sigma_s"])
    n = sum(k.startswith("origin_") for k in data.files)
    ranges = []
    for k in range(n):
        o = data[f"origin_{k:02d}"]
        rim.add(o, RimRays(data[f"dirs_{k:02d}"], data[f"slopes_{k:02d}"]))
        if rim.estimate is not None:
            ranges.append(float(np.hypot(*(rim.estimate.xy - o))))
    origins = np.array([data[f"origin_{k:02d}"] for k in range(n)])
    assert (np.hypot(*(origins[-7:] - origins[-1]).T) < 1e-9).all()  # the robot stood still
    assert rim.height_m == pytest.approx(-CAM.T_base_camera[2, 3], abs=0.06)  # the floor
    assert min(ranges[-7:]) > 2.2


@pytest.mark.parametrize("rims", [False, True])
def test_a_board_straight_ahead_at_the_walls_depth_is_found_by_its_rims(rims):
    """hetnav run worlds/willow-0.json --seed 23, reduced: an overhang straight ahead, wider
    than the view, its underside within the ROI about the scan plane, that the net puts at
    the depth of the mapped wall behind it. Its vertical edges are cut by the image border,
    so only its rims range it; and against the map the triangulated range speaks with its own
    sigma (the net's, about 0.6 of the range, would take it for the wall until too late), and
    the wall's returns behind the smeared cloud's tail do not send it back to the net's depth."""
    from hetnav.fusion.measurements import StaticMapFilter

    lidar = LidarConfig(sigma_m=0.0)
    occ = np.zeros((120, 200), bool)
    occ[:, 120:124] = True  # a wall at x = 3.0-3.2 m across the whole map
    grid = OccupancyGrid.from_occupancy(occ, 0.05, Pose2D(-3.0, -3.0, 0.0))
    cfg = FusionConfig(drop_mapped=True, triangulate=True, triangulate_rims=rims)
    fusion = HeterogeneousFusion(cfg, lidar, lambda r: 0.6 * r, StaticMapFilter(grid, 0.15))
    board = (2.3, (-4.0, 4.0), (0.38, 0.56))
    seen = []
    for k in range(14):
        pose = Pose2D(0.1 * k, 0.0, 0.0)
        scale = (3.0 - CAM.x_m - pose.x) / (2.3 - CAM.x_m - pose.x)  # at the wall
        depth, inst, T = _render(pose, *board, scale=scale)
        # and smeared along its rays: its lower rows still farther, into the wall's
        # returns, as the net's depth of an object blends into what lies behind it
        rows = np.nonzero((inst >= 0).any(axis=1))[0]
        low = rows[len(rows) // 2 :]
        depth[low] *= 1.5
        objs = camera_objects(depth, inst, CAM.intrinsics, T, pose, lidar.T_base_lidar, cfg)
        out = fusion.update(0.2 * k, pose, _wall_scan(3.0, lidar, pose.x), objs)
        seen.append(out.tracks)
    if not rims:
        assert not any(seen)  # taken for the wall: the robot would drive into it
        return
    # from 1.1 m before the board on (the camera is 0.2 m ahead of the base), it is there
    assert all(len(t) == 1 and t[0].camera_only for t in seen[10:])
    assert np.median(seen[-1][0].footprint[:, 0]) == pytest.approx(2.3, abs=0.1)
