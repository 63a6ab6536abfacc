"""SLAM in simulation: explore the canonical office and corridor worlds, map them, and score
the trajectory (ATE RMSE) and the map (cell agreement) against ground truth.

For each world: the coverage tour of :mod:`hetnav.mapping.explore` is driven in the
simulator (LiDAR every step, the simulator's wheel-odometry noise), SLAM runs on the scans
and odometry (:data:`~hetnav.mapping.explore.SIM_SLAM`, 30 particles), starting from the
world's known start pose so that its map frame is the world frame. ATE RMSE is over the poses
of every scan after rigid alignment (Sturm et al. 2012; without alignment beside it). Cell
agreement is the share of the cells that the ground-truth grid of the LiDAR's scan plane
(:func:`~hetnav.worldgen.groundtruth.occupancy_grid`, band ``(0.30, 0.30)`` m) and the SLAM
map (map_server thresholds) both call known on which they agree, once the map is moved by the
same rigid alignment as the ATE (the map rebuilt from the SLAM trajectory so moved: rebuilt
unmoved it is the SLAM map cell for cell). A SLAM map's frame is its own, anchored at the
start; in a long corridor the map takes on a heading drift of a fraction of a degree that
shifts far walls by a cell while the map itself stays straight, which the alignment takes out
as it does for the ATE. Beside it, informative only, the agreement in the world frame (drift
included) and of the map built from the true trajectory (what the sensor model and the
ground-truth rasterisation allow). Headline figures: the worst world's (largest ATE, smallest
agreement).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hetnav.bench.common import BenchResult, Row

__all__ = ["DEFAULT_WORLDS", "add_arguments", "run"]

#: the canonical worlds scored by default (``worlds/README.md``)
DEFAULT_WORLDS = ("office-3", "corridor-3")
ATE_TARGET_M = 0.05
AGREEMENT_TARGET = 0.98


def _worlds_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "worlds"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--worlds",
        nargs="+",
        default=list(DEFAULT_WORLDS),
        metavar="WORLD",
        help="world names in worlds/ or world files (default: office-3 corridor-3)",
    )
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--particles", type=int, default=30, help="particles")
    parser.add_argument("--png-dir", metavar="DIR", help="draw each map with both trajectories")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _world_path(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".json" or p.exists():
        return p
    return _worlds_dir() / f"{name}.json"


def run(args: argparse.Namespace) -> BenchResult:
    from dataclasses import replace

    from hetnav.errors import UsageError
    from hetnav.geometry import se2_compose
    from hetnav.mapping.explore import SIM_SLAM, explore_and_map, lidar_band
    from hetnav.mapping.metrics import ate_rmse, cell_agreement, rigid_alignment
    from hetnav.mapping.slam import map_from_scans
    from hetnav.worldgen.groundtruth import occupancy_grid
    from hetnav.worldgen.spec import WorldSpec

    if args.particles < 1:
        raise UsageError(f"--particles must be >= 1, got {args.particles}")
    cfg = replace(SIM_SLAM, particles=args.particles)
    result = BenchResult("mapping")
    ates, agrees = [], []
    for name in args.worlds:
        spec = WorldSpec.load(_world_path(name))
        ex, res = explore_and_map(
            spec, slam_config=cfg, seed=args.seed, progress=not args.no_progress
        )
        truth = occupancy_grid(spec, res.grid.resolution, lidar_band())
        agree, n_cells = cell_agreement(res.grid, truth)
        ate = ate_rmse(res.poses, ex.truth)
        ates.append(ate)
        upd = np.flatnonzero(res.updated)
        scans = [ex.log.scan(i) for i in upd]
        aligned = se2_compose(rigid_alignment(res.poses, ex.truth), res.poses)
        agree_aligned, _ = cell_agreement(
            map_from_scans(scans, aligned[upd], cfg, lidar_pose=ex.lidar_pose), truth
        )
        agrees.append(agree_aligned)
        agree_truth, _ = cell_agreement(
            map_from_scans(scans, ex.truth[upd], cfg, lidar_pose=ex.lidar_pose), truth
        )
        key = spec.name
        result.rows += [
            Row(f"{key}: ATE RMSE", ate, "m", ATE_TARGET_M, note=f"{len(ex.log)} scans"),
            Row(f"{key}:   unaligned", ate_rmse(res.poses, ex.truth, align=False), "m"),
            Row(
                f"{key}:   at the {int(res.updated.sum())} updates",
                ate_rmse(res.poses[res.updated], ex.truth[res.updated]),
                "m",
            ),
            Row(f"{key}:   raw odometry", ate_rmse(ex.log.odometry, ex.truth), "m"),
            Row(
                f"{key}: cell agreement",
                agree_aligned,
                "",
                AGREEMENT_TARGET,
                lower_is_better=False,
                note=f"{n_cells} cells known in both; map moved by the ATE alignment",
            ),
            Row(f"{key}:   in the world frame", agree, "", note="info: includes drift"),
            Row(f"{key}:   map of the true trajectory", agree_truth, "", note="info"),
            Row(f"{key}: SLAM time", res.seconds, "s", note=f"{cfg.particles} particles"),
        ]
        result.figures[f"{key}_ate_rmse_m"] = ate
        result.figures[f"{key}_cell_agreement"] = agree_aligned
        result.figures[f"{key}_cell_agreement_world_frame"] = agree
        result.figures[f"{key}_cell_agreement_true_trajectory"] = agree_truth
        if args.png_dir:
            from hetnav.mapping.plot import save_map_png

            out = Path(args.png_dir) / f"{key}.png"
            save_map_png(
                res.grid,
                out,
                trajectories={"SLAM": res.poses, "ground truth": ex.truth},
                title=f"{key}: ATE {ate:.3f} m, cells agree {100 * agree_aligned:.2f} % (aligned)",
            )
            result.notes.append(f"{key} map: {out}")
    result.figures["ate_rmse_m"] = max(ates)
    result.figures["cell_agreement"] = min(agrees)
    result.notes.append(
        f"worlds {', '.join(args.worlds)}; seed {args.seed}; ATE over every scan, aligned"
    )
    return result
