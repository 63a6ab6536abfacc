"""Mapping speed: one 360-beam ray-cast update of a 1000 x 1000 grid, and the Intel Research
Lab run (910 real scans, raw odometry, 30 particles) with its accuracy.

Ray cast: a 50 m x 50 m grid at 5 cm (1000 x 1000 cells), a 360-beam scan (range 12 m) taken
in a 40 m x 40 m synthetic room with boxes, :func:`hetnav.mapping.raycast.integrate_scan`
timed (median). The issue's reference figures for the same update on this machine: a numba
Bresenham about 0.1 ms, vectorised numpy about 0.65 ms.

Intel: ``run_slam`` on ``intel_gfs.raw_odometry.json`` (every scan an update: the set holds
exactly the scans at GMapping's update points), the compiled kernels warmed on a few scans
first; the time is the filter's (reading and map rendering excluded, shown apart). The run's
relation errors (Kuemmerle et al. 2009, the 90 relations with both ends among the scans) are
reported beside GMapping's own poses on the same relations.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "default_intel_dir", "run"]

#: the issue's reference figures for one 360-beam update of a 1000 x 1000 grid [ms]
NUMBA_REFERENCE_MS = 0.1
NUMPY_REFERENCE_MS = 0.65
RAYCAST_TARGET_MS = 1.0
INTEL_TARGET_S = 60.0


def default_intel_dir() -> Path:
    """``<repo>/../shared/data/slam/intel`` of a source checkout."""
    return Path(__file__).resolve().parents[2].parent / "shared" / "data" / "slam" / "intel"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--intel",
        default=str(default_intel_dir()),
        metavar="DIR",
        help="Intel Research Lab folder (default ../shared/data/slam/intel beside the checkout)",
    )
    parser.add_argument("--particles", type=int, default=30, help="particles for the Intel run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the Intel run")
    parser.add_argument("--repeat", type=int, default=200, help="timed ray-cast updates")
    parser.add_argument("--parallel", action="store_true", help="match particles on all cores")
    parser.add_argument("--skip-intel", action="store_true", help="ray casting only")
    parser.add_argument("--png", metavar="FILE", help="also draw the Intel map here")


def _raycast(result: BenchResult, repeat: int) -> None:
    from hetnav.config import InverseSensorModelConfig
    from hetnav.mapping.raycast import integrate_scan
    from hetnav.mapping.synthetic import room_segments, scan_at
    from hetnav.types import OccupancyGrid, Pose2D

    segs = room_segments(40.0, 40.0, boxes=((8, 8, 10, 30), (25, 5, 27, 25), (14, 31, 35, 33)))
    pose = np.array([18.0, 18.0, 0.3])
    scan = scan_at(
        segs, pose, beams=360, range_max=12.0, sigma_m=0.01, rng=np.random.default_rng(0)
    )
    grid = OccupancyGrid(np.zeros((1000, 1000), dtype=np.float32), 0.05, Pose2D(-5.0, -5.0))
    model = InverseSensorModelConfig()
    ms = time_ms(lambda: integrate_scan(grid, scan, pose, model), repeat=repeat, warmup=3)
    ret = np.isfinite(scan.ranges)
    n_ret = int(ret.sum())
    mean_r = float(scan.ranges[ret].mean())
    result.rows += [
        Row(
            "360-beam ray-cast update, 1000x1000 grid",
            ms,
            "ms",
            RAYCAST_TARGET_MS,
            note=f"{n_ret} returns, mean range {mean_r:.1f} m",
        ),
        Row("  vs numba reference (0.1 ms)", ms / NUMBA_REFERENCE_MS, "x", note="ratio"),
        Row("  vs numpy reference (0.65 ms)", ms / NUMPY_REFERENCE_MS, "x", note="ratio"),
    ]
    result.figures["raycast_360_ms"] = ms


def _intel(result: BenchResult, args: argparse.Namespace) -> None:
    from hetnav.config import SlamConfig
    from hetnav.mapping.logs import read_intel_json, read_relations, read_trajectory
    from hetnav.mapping.metrics import relation_errors
    from hetnav.mapping.slam import run_slam
    from hetnav.rng import stream

    folder = Path(args.intel)
    raw = folder / "intel_gfs.raw_odometry.json"
    if not raw.exists():
        result.notes.append(f"{raw} is absent: the Intel rows are skipped (see SOURCES.md)")
        result.figures["intel_910_s"] = None
        return
    t0 = time.perf_counter()
    log = read_intel_json(raw)
    rels = read_relations(folder / "intel.relations")
    read_s = time.perf_counter() - t0
    cfg = replace(
        SlamConfig(),
        particles=args.particles,
        linear_update_m=0.0,
        angular_update_rad=0.0,
        parallel=bool(args.parallel),
    )
    t0 = time.perf_counter()
    run_slam(log.subset(5), cfg, rng=stream(args.seed, "particles"))  # compile / load kernels
    warm_s = time.perf_counter() - t0
    res = run_slam(log, cfg, rng=stream(args.seed, "particles"))
    err = relation_errors(res.stamps, res.poses, rels).summary()
    s_gm, p_gm = read_trajectory(folder / "intel_corrected_log.gmapping_poses.json")
    gm = relation_errors(s_gm, p_gm, rels).summary()
    n = len(log)
    result.rows += [
        Row(
            f"Intel {n} scans, {cfg.particles} particles",
            res.seconds,
            "s",
            INTEL_TARGET_S,
            note=(
                f"matching {res.stats['match_s']:.1f} s, "
                f"map updates {res.stats['register_s']:.1f} s"
            ),
        ),
        Row("  vs target (60 s)", res.seconds / INTEL_TARGET_S, "x", note="ratio"),
        Row("  per scan", 1e3 * res.seconds / n, "ms"),
        Row("  reading the files", read_s, "s"),
        Row("  kernel warm-up (compile or cache load)", warm_s, "s", note="not in the run time"),
        Row("  map rendering (best particle)", res.stats["map_s"], "s"),
        Row("  peak particle-map memory", res.peak_map_bytes / 2**20, "MB"),
        Row(
            f"Intel translational error ({err['relations']} relations)",
            err["trans_mean_m"],
            "m",
            0.045,
            note=(
                f"+- {err['trans_std_m']:.3f}; GMapping "
                f"{gm['trans_mean_m']:.3f} +- {gm['trans_std_m']:.3f}"
            ),
        ),
        Row(
            "Intel rotational error",
            err["rot_mean_deg"],
            "deg",
            0.6,
            note=(
                f"+- {err['rot_std_deg']:.2f}; GMapping "
                f"{gm['rot_mean_deg']:.2f} +- {gm['rot_std_deg']:.2f}"
            ),
        ),
        Row("  translation vs GMapping", err["trans_mean_m"] / gm["trans_mean_m"], "x"),
        Row("  rotation vs GMapping", err["rot_mean_deg"] / gm["rot_mean_deg"], "x"),
    ]
    result.figures.update(
        intel_910_s=res.seconds,
        intel_trans_mean_m=err["trans_mean_m"],
        intel_trans_std_m=err["trans_std_m"],
        intel_rot_mean_deg=err["rot_mean_deg"],
        intel_rot_std_deg=err["rot_std_deg"],
        intel_relations=err["relations"],
        intel_peak_map_mb=res.peak_map_bytes / 2**20,
    )
    result.notes.append(
        f"Intel: {res.resamples} resamplings in {int(res.updated.sum())} updates; seed "
        f"{args.seed}; {'parallel' if cfg.parallel else 'one-thread'} matching"
    )
    if args.png:
        from hetnav.mapping.plot import save_map_png

        save_map_png(
            res.grid,
            args.png,
            trajectories={"SLAM": res.poses, "GMapping": p_gm},
            title=(
                f"Intel Research Lab, {cfg.particles} particles: "
                f"{err['trans_mean_m']:.3f} m, {err['rot_mean_deg']:.2f} deg "
                f"({err['relations']} relations)"
            ),
        )
        result.notes.append(f"Intel map: {args.png}")


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.errors import UsageError

    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    if args.particles < 1:
        raise UsageError(f"--particles must be >= 1, got {args.particles}")
    result = BenchResult("mapping")
    _raycast(result, args.repeat)
    if args.skip_intel:
        result.figures["intel_910_s"] = None
    else:
        _intel(result, args)
    return result
