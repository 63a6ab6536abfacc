"""Point-cloud filters and fusion speed, against Open3D in the same run.

* gridding (4 cm) + radius filter (more than 15 neighbours within 12 cm) of a 50k-point
  obstacle cloud: the back-projected obstacle pixels of a rendered frame (noise-model depth),
  timed for hetnav and for Open3D's legacy ``voxel_down_sample`` + ``remove_radius_outlier``
  (the reference; optional, the ``open3d`` extra);
* one 512x256 frame of the fusion pipeline, nets excluded: back-projection, filters, the
  camera objects and the EKF update.
"""

from __future__ import annotations

import argparse

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeat", type=int, default=20, help="timed repetitions per measure")
    p.add_argument("--points", type=int, default=50_000, help="size of the filtered cloud")


def _scene():
    from hetnav.types import Pose2D
    from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

    obstacles = (
        Obstacle("person", 1.4, 0.3, 0.2, 0.3, 0.5, 1.7, 0.0, (0.2, 0.3, 0.7)),
        Obstacle("chair", 2.2, -0.6, 0.9, 0.62, 0.62, 0.95, 0.0, (0.7, 0.2, 0.2)),
        Obstacle("box", 1.6, -0.3, 0.3, 0.6, 0.6, 0.8, 0.0, (0.8, 0.6, 0.2)),
        Obstacle("table", 2.8, 0.9, 0.0, 1.0, 0.7, 0.74, 0.0, (0.5, 0.35, 0.2)),
    )
    walls = (
        Wall(-1, -3, 8, -3, 0.2, 2.5),
        Wall(-1, 3, 8, 3, 0.2, 2.5),
        Wall(8, -3, 8, 3, 0.2, 2.5),
        Wall(-1, -3, -1, 3, 0.2, 2.5),
    )
    return WorldSpec(
        name="bench-fusion",
        generator=GeneratorInfo("hand", 0, {}),
        extent=Extent(-1.5, -3.5, 8.5, 3.5),
        walls=walls,
        obstacles=obstacles,
        start=Pose2D(0, 0, 0),
        goal=Pose2D(6, 0, 0),
    )


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.config import FusionConfig
    from hetnav.errors import UsageError
    from hetnav.fusion import HeterogeneousFusion, camera_objects
    from hetnav.perception.depth_noise import DepthNoiseModel
    from hetnav.perception.pointcloud import (
        back_project_pixels,
        radius_outlier_mask,
        voxel_downsample,
    )
    from hetnav.sim import NavEnv

    if args.repeat < 1 or args.points < 100:
        raise UsageError("--repeat must be >= 1 and --points >= 100")
    res = BenchResult("fusion")
    rng = np.random.default_rng(0)
    noise = DepthNoiseModel.load()  # calibrated to the shipped Monodepth
    cfg = FusionConfig()
    with NavEnv(_scene()) as env:
        env.reset(seed=0)
        fr = env.render()
        depth = noise.apply(fr.depth, fr.instances, rng)
        lidar = env.config.lidar
        scan = env.scan()
        pose = env.pose
    pts = back_project_pixels(depth, fr.instances >= 0, fr.intrinsics, fr.T_world_camera)
    if len(pts) < args.points:  # repeat the frame's points, jittered, to reach the size
        k = int(np.ceil(args.points / len(pts)))
        pts = np.concatenate([pts + rng.normal(0, 0.005, pts.shape) for _ in range(k)])
    pts = pts[rng.permutation(len(pts))[: args.points]]

    def ours():
        g = voxel_downsample(pts, cfg.grid_m)
        return g[radius_outlier_mask(g, cfg.radius_m, cfg.min_neighbors)]

    ours_ms = time_ms(ours, repeat=args.repeat)
    n_out = len(ours())
    res.rows.append(
        Row(
            f"grid + radius filter, {len(pts)} points (hetnav)",
            ours_ms,
            "ms",
            note=f"{n_out} points kept",
        )
    )
    res.figures["grid_radius_ms"] = ours_ms
    try:
        import open3d as o3d
    except ImportError as exc:
        res.notes.append(
            f"Open3D not installed ({exc}); install the `open3d` extra (needs "
            "Debian's libusb-1.0-0) for the reference timing and ratio"
        )
        res.figures["grid_radius_ratio_vs_open3d"] = None
    else:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))

        def ref():
            q = pc.voxel_down_sample(cfg.grid_m)
            return q.remove_radius_outlier(nb_points=cfg.min_neighbors + 1, radius=cfg.radius_m)

        ref_ms = time_ms(ref, repeat=args.repeat)
        ratio = ours_ms / ref_ms
        res.rows += [
            Row(
                "grid + radius filter (Open3D legacy, reference)",
                ref_ms,
                "ms",
                note=f"{len(ref()[0].points)} points kept; anchored at min - voxel/2",
            ),
            Row("hetnav / Open3D", ratio, "x", 1.0),
        ]
        res.figures.update(grid_radius_ratio_vs_open3d=ratio, open3d_grid_radius_ms=ref_ms)

    inst = fr.instances

    def frame():
        fusion = HeterogeneousFusion(cfg, lidar, noise.sigma_m)
        objs = camera_objects(
            depth, inst, fr.intrinsics, fr.T_world_camera, pose, lidar.T_base_lidar, cfg
        )
        return fusion.update(0.0, pose, scan, objs)

    frame_ms = time_ms(frame, repeat=args.repeat)
    n_tracks = len(frame().tracks)
    n_pix = int((inst >= 0).sum())
    res.rows.append(
        Row(
            "512x256 frame: clouds + filters + fusion (no nets)",
            frame_ms,
            "ms",
            10.0,
            note=f"{n_pix} obstacle pixels, {n_tracks} tracks",
        )
    )
    res.figures["frame_ms"] = frame_ms
    return res
