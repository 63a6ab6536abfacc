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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hetnav.bench.common import BenchResult, Row
from hetnav.worldgen.canonical import worlds_dir

__all__ = ["DEFAULT_WORLDS", "MapScores", "add_arguments", "run", "score_map"]

#: the canonical worlds scored by default (``worlds/README.md``)
DEFAULT_WORLDS = ("office-3", "corridor-3")
ATE_TARGET_M = 0.05
AGREEMENT_TARGET = 0.98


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
    return worlds_dir() / f"{name}.json"


@dataclass(frozen=True)
class MapScores:
    """How a SLAM run in simulation did against ground truth (see the module's docstring)."""

    ate_rmse_m: float  # over every scan, after rigid alignment
    ate_rmse_unaligned_m: float
    odometry_ate_rmse_m: float
    cell_agreement: float  # the map moved by the ATE's alignment
    cell_agreement_world_frame: float
    cell_agreement_true_trajectory: float
    cells_compared: int


def score_map(spec, ex, res, config) -> MapScores:
    """Score the SLAM result ``res`` of the exploration ``ex`` of world ``spec`` (SLAM run
    with ``config``): trajectory errors and cell agreement with the LiDAR-plane ground truth."""
    from hetnav.geometry import se2_compose
    from hetnav.mapping.explore import lidar_band
    from hetnav.mapping.metrics import ate_rmse, cell_agreement, rigid_alignment
    from hetnav.mapping.slam import map_from_scans
    from hetnav.worldgen.groundtruth import occupancy_grid

    truth = occupancy_grid(spec, res.grid.resolution, lidar_band())
    agree_world, n_cells = cell_agreement(res.grid, truth)
    upd = np.flatnonzero(res.updated)
    scans = [ex.log.scan(i) for i in upd]

    def agreement(poses: np.ndarray) -> float:
        grid = map_from_scans(scans, poses[upd], config, lidar_pose=ex.lidar_pose)
        return cell_agreement(grid, truth)[0]

    moved = se2_compose(rigid_alignment(res.poses, ex.truth), res.poses)
    return MapScores(
        ate_rmse_m=ate_rmse(res.poses, ex.truth),
        ate_rmse_unaligned_m=ate_rmse(res.poses, ex.truth, align=False),
        odometry_ate_rmse_m=ate_rmse(ex.log.odometry, ex.truth),
        cell_agreement=agreement(moved),
        cell_agreement_world_frame=agree_world,
        cell_agreement_true_trajectory=agreement(ex.truth),
        cells_compared=n_cells,
    )


def run(args: argparse.Namespace) -> BenchResult:
    from dataclasses import replace

    from hetnav.errors import UsageError
    from hetnav.mapping.explore import SIM_SLAM, explore_and_map
    from hetnav.mapping.metrics import ate_rmse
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
        sc = score_map(spec, ex, res, cfg)
        ate, n_cells = sc.ate_rmse_m, sc.cells_compared
        agree, agree_aligned = sc.cell_agreement_world_frame, sc.cell_agreement
        agree_truth = sc.cell_agreement_true_trajectory
        ates.append(ate)
        agrees.append(agree_aligned)
        key = spec.name
        result.rows += [
            Row(f"{key}: ATE RMSE", ate, "m", ATE_TARGET_M, note=f"{len(ex.log)} scans"),
            Row(f"{key}:   unaligned", sc.ate_rmse_unaligned_m, "m"),
            Row(
                f"{key}:   at the {int(res.updated.sum())} updates",
                ate_rmse(res.poses[res.updated], ex.truth[res.updated]),
                "m",
            ),
            Row(f"{key}:   raw odometry", sc.odometry_ate_rmse_m, "m"),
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
