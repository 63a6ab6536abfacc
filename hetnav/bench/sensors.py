"""Sensor speed: LiDAR scans, camera frames and environment steps, against raw PyBullet calls.

The reference is PyBullet itself in the same run: a bare ``rayTestBatch`` of the same rays and
a bare ``getCameraImage`` of the same view, so the ratio shows what hetnav's wrappers (noise,
REP-117 handling, depth linearisation, labels, the eye-plane check) add on top.
"""

from __future__ import annotations

import argparse

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", help="world file (default: the office generator, seed 1)")
    p.add_argument("--repeat", type=int, default=30, help="timed repetitions per measure")


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.config import CameraConfig, SimConfig
    from hetnav.sim import NavEnv
    from hetnav.sim.client import p
    from hetnav.sim.sensors import RAY_THREADS
    from hetnav.worldgen import WorldSpec, generate

    if args.repeat < 1:
        from hetnav.errors import UsageError

        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    spec = WorldSpec.load(args.world) if args.world else generate("office", 1)
    res = BenchResult("sensors")
    rep = args.repeat

    with NavEnv(spec, SimConfig(render_camera=False)) as env:
        env.reset(seed=0)
        scan_ms = time_ms(env.scan, repeat=rep * 5)
        pose = env.pose
        cfg = env.config.lidar
        ang = cfg.angle_min + cfg.angle_increment * np.arange(cfg.beams) + pose.theta
        froms = [[pose.x, pose.y, cfg.height_m]] * cfg.beams
        tos = np.stack(
            [
                pose.x + cfg.range_max_m * np.cos(ang),
                pose.y + cfg.range_max_m * np.sin(ang),
                np.full(cfg.beams, cfg.height_m),
            ],
            -1,
        ).tolist()
        raw_scan_ms = time_ms(
            lambda: env.client.call(p.rayTestBatch, froms, tos, numThreads=RAY_THREADS),
            repeat=rep * 5,
        )
        # environment steps with LiDAR every step and no camera (a LiDAR-only run)
        n = 200
        import time

        t0 = time.perf_counter()
        for k in range(n):
            env.step((0.2, 0.3 * np.sin(k / 10)))
        steps_per_s = n / (time.perf_counter() - t0)
        body = env.body
        kin_ms = time_ms(lambda: body.clearance(env.pose), repeat=rep * 10)

    res.rows += [
        Row("360-beam scan", scan_ms, "ms", 2.0, note="machine reference: rayTestBatch 1.2 ms"),
        Row(
            "raw rayTestBatch, same rays",
            raw_scan_ms,
            "ms",
            note=f"reference (PyBullet, {RAY_THREADS} threads like the scan)",
        ),
        Row("scan / raw ratio", scan_ms / raw_scan_ms, "x"),
        Row(
            "env steps (LiDAR each step, no camera)", steps_per_s, "steps/s", lower_is_better=False
        ),
        Row("body clearance check", kin_ms, "ms"),
    ]
    res.figures.update(
        scan_360_ms=scan_ms,
        raw_ray_test_batch_ms=raw_scan_ms,
        steps_per_s=steps_per_s,
        clearance_ms=kin_ms,
    )

    for (w, h), target, ref in (((256, 128), 20.0, 17.0), ((512, 256), 80.0, 68.0)):
        cam = CameraConfig(width=w, height=h)
        with NavEnv(spec, SimConfig(camera=cam)) as env:
            env.reset(seed=0)
            frame_ms = time_ms(env.render, repeat=rep)
            camera = env.camera
            T = camera.T_world_camera(env.pose)
            eye, fwd, down = T[:3, 3], T[:3, 2], T[:3, 1]
            view = env.client.call(
                p.computeViewMatrix, eye.tolist(), (eye + fwd).tolist(), (-down).tolist()
            )
            raw_ms = time_ms(
                lambda view=view, camera=camera, cam=cam, env=env: env.client.call(
                    p.getCameraImage,
                    cam.width,
                    cam.height,
                    viewMatrix=view,
                    projectionMatrix=camera._proj,
                    renderer=p.ER_TINY_RENDERER,
                ),
                repeat=rep,
            )
        key = f"frame_{w}x{h}_ms"
        res.rows += [
            Row(
                f"{w}x{h} RGB + depth + labels",
                frame_ms,
                "ms",
                target,
                note=f"machine reference: {ref:g} ms",
            ),
            Row(f"raw getCameraImage {w}x{h}", raw_ms, "ms", note="reference (PyBullet)"),
            Row(f"{w}x{h} frame / raw ratio", frame_ms / raw_ms, "x"),
        ]
        res.figures[key] = frame_ms
        res.figures[f"raw_camera_{w}x{h}_ms"] = raw_ms
    res.notes.append(
        f"world: {spec.name} ({spec.description}); {len(spec.walls)} walls, "
        f"{len(spec.obstacles)} obstacles"
    )
    return res
