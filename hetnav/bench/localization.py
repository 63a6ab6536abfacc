"""Localization speed: one full AMCL update (motion, sensor, estimate, resample) with 5000
particles and 60 beams, against the same filter with the plain-numpy sensor model.

Scene: the canonical ``office-3`` world, its map from ground truth (LiDAR band, 5 cm), a
real simulated scan (360 beams, of which amcl's subsampling keeps 60) from the start, and
5000 particles about the start (0.5 m, 15 deg). Each timed update moves the odometry 0.3 m
forward or back, so every call is a full update; ``min_particles = max_particles = 5000``
keeps the count fixed. The sensor step alone is also timed at 5000 x 180 beams (a real
Intel scan) for comparison with the issue's reference figures measured on this machine
(plain numpy about 53 ms, numpy with lookup tables about 16 ms, numba about 2 ms).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "run"]

N_PARTICLES = 5000
TARGET_UPDATE_MS = 5.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeat", type=int, default=50, help="timed repetitions per measure")


def _filter(grid, config, start, numpy_sensor: bool):
    from hetnav.localization import Amcl

    a = Amcl(grid, config, rng=np.random.default_rng(0))
    a.initialize(start)
    if numpy_sensor:
        # the reference: the same filter, its sensor step the plain-numpy model
        a.field.log_likelihood = a.field.log_likelihood_numpy  # type: ignore[method-assign]
    return a


def _stepper(amcl, odom0, scan):
    from hetnav.types import Pose2D

    state = {"k": 0}

    def step() -> None:
        state["k"] += 1
        dx = 0.3 if state["k"] % 2 else 0.0
        amcl.update(Pose2D(odom0.x + dx, odom0.y, odom0.theta), scan)

    return step


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.config import AmclConfig, SimConfig
    from hetnav.errors import UsageError
    from hetnav.localization.episode import lidar_band_grid
    from hetnav.localization.likelihood import select_beams
    from hetnav.localization.resample import low_variance_indices
    from hetnav.sim import NavEnv
    from hetnav.types import LaserScan
    from hetnav.worldgen import WorldSpec

    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    rep = args.repeat
    from hetnav.worldgen.canonical import worlds_dir

    worlds = worlds_dir()
    spec = WorldSpec.load(worlds / "office-3.json")
    grid = lidar_band_grid(spec)
    with NavEnv(spec, SimConfig(render_camera=False)) as env:
        obs, info = env.reset(seed=0)
    scan, start, odom0 = obs["scan"], info["pose"], obs["odom"].pose
    cfg = AmclConfig(
        min_particles=N_PARTICLES, max_particles=N_PARTICLES, update_min_d=0.0, update_min_a=0.0
    )
    res = BenchResult("localization")

    fast = _filter(grid, cfg, start, numpy_sensor=False)
    ref = _filter(grid, cfg, start, numpy_sensor=True)
    t_fast = time_ms(_stepper(fast, odom0, scan), repeat=rep, warmup=3)
    t_ref = time_ms(_stepper(ref, odom0, scan), repeat=max(rep // 5, 3), warmup=1)
    beams = select_beams(scan, cfg)
    res.rows += [
        Row(
            f"full update, {N_PARTICLES} particles x {len(beams)} beams (numba sensor)",
            t_fast,
            "ms",
            TARGET_UPDATE_MS,
            note="motion + sensor + estimate + low-variance resample",
        ),
        Row("full update, plain-numpy sensor (reference)", t_ref, "ms"),
        Row("full update ratio numpy / numba", t_ref / t_fast, "x", lower_is_better=False),
    ]

    # the pieces of one update, on the numba filter's particles
    p = fast.particles
    from hetnav.localization.estimate import estimate_pose
    from hetnav.localization.motion import sample_diff_motion
    from hetnav.types import Pose2D

    rng = np.random.default_rng(1)
    b = Pose2D(odom0.x + 0.3, odom0.y, odom0.theta)
    w = np.full(len(p), 1.0 / len(p))
    alphas = (cfg.alpha1, cfg.alpha2, cfg.alpha3, cfg.alpha4)
    pieces = {
        "motion (diff model)": lambda: sample_diff_motion(p, odom0, b, alphas, rng),
        "sensor (numba, lookup table)": lambda: fast.field.log_likelihood(p, beams),
        "sensor (plain numpy)": lambda: fast.field.log_likelihood_numpy(p, beams),
        "estimate (clusters, circular mean)": lambda: estimate_pose(p, w, cfg),
        "low-variance resample": lambda: p[low_variance_indices(w, len(p), rng)],
    }
    for name, fn in pieces.items():
        reps = rep if "numpy" not in name else max(rep // 5, 3)
        res.rows.append(
            Row(f"  {name}, {N_PARTICLES} x {len(beams)}", time_ms(fn, repeat=reps), "ms")
        )

    # the sensor step at 180 beams (every beam of a 180-beam scan, as the Intel set)
    rng180 = np.random.default_rng(2)
    r180 = rng180.uniform(0.5, 8.0, 180).astype(np.float32)
    s180 = LaserScan(r180, -np.pi / 2, np.pi / 180, 0.0, 80.0)
    cfg180 = AmclConfig(max_beams=180)
    b180 = select_beams(s180, cfg180)
    t180 = time_ms(lambda: fast.field.log_likelihood(p, b180), repeat=rep)
    t180_np = time_ms(lambda: fast.field.log_likelihood_numpy(p, b180), repeat=max(rep // 5, 3))
    res.rows += [
        Row(
            f"sensor alone, {N_PARTICLES} x {len(b180)} beams, numba",
            t180,
            "ms",
            note="issue's reference here: numba about 2 ms",
        ),
        Row(
            f"sensor alone, {N_PARTICLES} x {len(b180)} beams, plain numpy",
            t180_np,
            "ms",
            note="issue's reference here: plain numpy about 53 ms",
        ),
        Row("sensor ratio numpy / numba, 180 beams", t180_np / t180, "x", lower_is_better=False),
    ]
    res.notes.append(
        f"{time.strftime('%H:%M:%S')}: medians of {rep} runs (numpy: of {max(rep // 5, 3)}); "
        "2 CPU cores shared with other jobs, so figures vary with the load"
    )
    res.figures["update_5000x60_ms"] = t_fast
    return res
