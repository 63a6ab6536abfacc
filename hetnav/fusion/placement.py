"""One obstacle placement, fused and measured (``hetnav eval placement``).

The unit of ``hetnav eval fusion`` and of the error-versus-distance properties in
``property_tests/``: an obstacle of a kind and size at a distance and offset in front of the
robot in one of the evaluation's worlds, perceived for a few frames with a depth source
(ground truth, the calibrated noise model or the trained Monodepth) and ground-truth or
trained segmentation, then fused. A failing property prints the command that reruns its
example here (:meth:`hetnav.fusion.evaluate.Placement.command`).
"""

from __future__ import annotations

import argparse
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.bench.common import BenchResult, Row
from hetnav.fusion.evaluate import (
    FRAMES,
    KIND_DIMS,
    SOURCES,
    WORLDS,
    Placement,
    _depth_source,
    run_placement,
    world_by_name,
)

__all__ = ["SEGMENTATIONS", "add_arguments", "measure", "run"]

SEGMENTATIONS = ("ground_truth", "trained")


@lru_cache(maxsize=8)
def _world(name: str, worlds_dir: str):
    from hetnav.config import FusionConfig
    from hetnav.fusion.measurements import StaticMapFilter
    from hetnav.worldgen.groundtruth import occupancy_grid

    spec = world_by_name(name, Path(worlds_dir))
    c = FusionConfig()
    static = StaticMapFilter(
        occupancy_grid(spec, 0.05, (0.30, 0.30)), c.static_tolerance_m, c.static_tolerance_per_m
    )
    return spec, static


@lru_cache(maxsize=4)
def _source(name: str):
    from hetnav.errors import UsageError

    ds = _depth_source(name)
    if ds is None:
        raise UsageError(f"--source {name}: no trained depth model is installed")
    return ds


@lru_cache(maxsize=1)
def _segmenter():
    from hetnav.perception.segmentation import Segmenter

    return Segmenter.load()


def measure(
    pl: Placement,
    source: str = "ground_truth",
    *,
    segmentation: str = "ground_truth",
    seed: int = 0,
    frames: int = FRAMES,
    worlds_dir: str | Path | None = None,
) -> dict[str, Any]:
    """The sample of one placement (the keys of :func:`hetnav.fusion.evaluate.run_placement`);
    the world, the static-map filter and the nets are built once per process."""
    from hetnav.config import FusionConfig
    from hetnav.sim import NavEnv
    from hetnav.worldgen.canonical import worlds_folder

    spec, static = _world(pl.world, str(worlds_folder(worlds_dir)))
    depth_fn, sigma_fn = _source(source)
    seg = _segmenter() if segmentation == "trained" else None
    rng = np.random.default_rng([seed, SOURCES.index(source)])
    return run_placement(
        NavEnv, spec, pl, source, depth_fn, sigma_fn, FusionConfig(), static, frames, rng, seg
    )


# -- hetnav eval placement -------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", default="hall-5", help=f"one of {', '.join(WORLDS)}")
    p.add_argument("--worlds", default=None, help="folder of the canonical worlds")
    p.add_argument("--kind", default="box", help=f"one of {', '.join(KIND_DIMS)}")
    p.add_argument("--distance", type=float, default=2.0, help="near face ahead [m]")
    p.add_argument("--lateral", type=float, default=0.0, help="centre's offset left [m]")
    p.add_argument("--yaw", type=float, default=0.0, help="[rad]")
    p.add_argument("--size", default=None, help="length,width,height,z_min [m]")
    p.add_argument("--texture-seed", type=int, default=None)
    p.add_argument("--source", default="ground_truth", help=f"one of {', '.join(SOURCES)}")
    p.add_argument(
        "--segmentation", default="ground_truth", help=f"one of {', '.join(SEGMENTATIONS)}"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=FRAMES, help="frames fused")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1, as the property tests and suite workers run)",
    )


def placement_from_args(args: argparse.Namespace) -> Placement:
    from hetnav.errors import UsageError

    if args.kind not in KIND_DIMS:
        raise UsageError(f"--kind: unknown kind {args.kind!r} (known: {', '.join(KIND_DIMS)})")
    for name in ("distance", "lateral", "yaw"):
        v = getattr(args, name)
        if not math.isfinite(v):
            raise UsageError(f"--{name}: must be a finite number, got {v}")
    if not 0.3 <= args.distance <= 12.0:
        raise UsageError(f"--distance: must be in [0.3, 12] m, got {args.distance}")
    size = None
    if args.size is not None:
        try:
            size = tuple(float(v) for v in args.size.split(","))
        except ValueError:
            raise UsageError(f"--size: expected four numbers a,b,c,d, got {args.size!r}") from None
        if len(size) != 4 or not all(math.isfinite(v) for v in size):
            raise UsageError(f"--size: expected four finite numbers, got {args.size!r}")
        if min(size[:3]) <= 0 or size[3] < 0:
            raise UsageError(f"--size: length, width and height > 0 and z_min >= 0: {args.size}")
    if args.source not in SOURCES:
        raise UsageError(f"--source: unknown {args.source!r} (known: {', '.join(SOURCES)})")
    if args.segmentation not in SEGMENTATIONS:
        raise UsageError(
            f"--segmentation: unknown {args.segmentation!r} (known: {', '.join(SEGMENTATIONS)})"
        )
    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    return Placement(
        args.world, args.kind, args.distance, args.lateral, args.yaw, size, args.texture_seed
    )


#: the figures of a sample, as printed and written to --json
FIGURES = (
    ("gt_near_m", "true near-surface range", "m"),
    ("camera_err_m", "camera-only range error", "m"),
    ("lidar_err_m", "LiDAR-only range error", "m"),
    ("fused_err_m", "fused range error", "m"),
    ("beams_on", "beams on the obstacle", "beams"),
    ("fused_sigma_m", "fused track sigma", "m"),
    ("camera_only_sigma_m", "camera-only track sigma", "m"),
)
FLAGS = (
    "in_plane",
    "resolvable",
    "camera_detected",
    "lidar_detected",
    "fused_detected",
    "fused_lidar_support",
    "fused_camera_only",
    "fused_equals_camera_only",
    "lidar_track_on_body",
)


def run(args: argparse.Namespace) -> BenchResult:
    import torch

    pl = placement_from_args(args)
    before = torch.get_num_threads()
    torch.set_num_threads(args.threads)  # the nets' outputs depend on it in the last bits
    try:
        s = measure(
            pl,
            args.source,
            segmentation=args.segmentation,
            seed=args.seed,
            frames=args.frames,
            worlds_dir=args.worlds,
        )
    finally:
        torch.set_num_threads(before)
    res = BenchResult("placement")
    for key, label, unit in FIGURES:
        res.rows.append(Row(label, float(s[key]), unit))
        res.figures[key] = float(s[key])
    for key in FLAGS:
        res.figures[key] = bool(s[key])
    res.notes.append("flags: " + ", ".join(f"{k} {'yes' if s[k] else 'no'}" for k in FLAGS))
    res.notes.append(pl.command(args.source, segmentation=args.segmentation, seed=args.seed))
    return res
