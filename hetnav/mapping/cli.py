"""``hetnav map``: build maps by SLAM (in simulation or from a log) and score trajectories.

* ``hetnav map build WORLD.json -o OUT.yaml``: drive a coverage tour of a world in the
  simulator, run SLAM on its scans and odometry, write the map (map_server YAML + PGM), a PNG
  with the SLAM and ground-truth trajectories, and the trajectory; print ATE and cell
  agreement against the world's ground truth.
* ``hetnav map from-log LOG -o OUT.yaml [--relations R]``: SLAM on a CARMEN log or a JSON
  scan set; writes the map, its PNG, the trajectory and, with relations, the metric.
* ``hetnav map evaluate TRAJ --relations R [--json F]``: the Kuemmerle et al. 2009 relation
  metric of a trajectory (a ``t x y theta`` file or a JSON scan set's poses).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError

__all__ = ["register"]


def _out_yaml(text: str) -> Path:
    p = Path(text)
    if p.suffix.lower() not in (".yaml", ".yml"):
        raise UsageError(f"-o: expected a .yaml map file name, got {text!r}")
    if p.exists() and p.is_dir():
        raise UsageError(f"-o: {p} is a directory; give the map's YAML file name")
    return p


def _write_json(path: str | None, figures: dict[str, Any]) -> None:
    if path:
        from hetnav.fileio import atomic_json

        atomic_json(path, figures)


def _slam_config(args: argparse.Namespace, base):
    from hetnav.config import SlamConfig, load_toml

    cfg = load_toml(args.config, SlamConfig) if args.config else base
    over: dict[str, Any] = {}
    if args.particles is not None:
        if args.particles < 1:
            raise UsageError(f"--particles: must be >= 1, got {args.particles}")
        over["particles"] = args.particles
    for name, key in (
        ("linear_update", "linear_update_m"),
        ("angular_update", "angular_update_rad"),
    ):
        v = getattr(args, name)
        if v is not None:
            if not (math.isfinite(v) and v >= 0):
                raise UsageError(f"--{name.replace('_', '-')}: must be >= 0, got {v}")
            over[key] = v
    if args.parallel:
        over["parallel"] = True
    return replace(cfg, **over)


def _add_slam_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, metavar="OUT.yaml", help="map to write")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--particles", type=int, help="particles (default: the SLAM config's)")
    p.add_argument("--linear-update", type=float, metavar="M", help="update every M metres")
    p.add_argument("--angular-update", type=float, metavar="RAD", help="or every RAD turned")
    p.add_argument("--config", metavar="SLAM.toml", help="SlamConfig keys (TOML, top level)")
    p.add_argument("--parallel", action="store_true", help="match particles on all cores")
    p.add_argument("--json", metavar="FILE", help="write the figures as flat JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def register(sub) -> None:
    p = sub.add_parser(
        "map",
        help="build maps by SLAM and score trajectories",
        description="Build maps by SLAM (in simulation or from a log) and score trajectories.",
    )
    msub = p.add_subparsers(dest="map_command", metavar="COMMAND", parser_class=type(p))
    msub.required = True

    b = msub.add_parser(
        "build",
        help="explore a world in simulation and build its map by SLAM",
        description="Drive a coverage tour of WORLD in the simulator and map it by SLAM.",
    )
    b.add_argument("world", metavar="WORLD.json", help="world file")
    _add_slam_options(b)
    b.set_defaults(func=_build)

    f = msub.add_parser(
        "from-log",
        help="run SLAM on a CARMEN log or a JSON scan set",
        description="Run SLAM on a laser log; write the map, its PNG and the trajectory.",
    )
    f.add_argument("log", metavar="LOG", help="CARMEN log (FLASER/ODOM) or JSON scan set")
    f.add_argument("--relations", metavar="FILE", help="ground-truth relations to score with")
    f.add_argument("--angle-min-deg", type=float, default=-90.0, help="first beam [deg]")
    f.add_argument("--fov-deg", type=float, default=180.0, help="field of view of the beams")
    f.add_argument(
        "--range-max", type=float, default=80.0, help="readings at or above mean no return [m]"
    )
    _add_slam_options(f)
    f.set_defaults(func=_from_log)

    e = msub.add_parser(
        "evaluate",
        help="score a trajectory with ground-truth relations (Kuemmerle et al. 2009)",
        description="Mean and std of the translational and rotational relation errors.",
    )
    e.add_argument("trajectory", metavar="TRAJ", help="'t x y theta' file or JSON scan set")
    e.add_argument("--relations", required=True, metavar="FILE", help="relations file")
    e.add_argument("--json", metavar="FILE", help="write the figures as flat JSON")
    e.set_defaults(func=_evaluate)


def _print_relations(summary: dict[str, Any]) -> None:
    print(
        f"relations {summary['relations']}: translation {summary['trans_mean_m']:.4f} +- "
        f"{summary['trans_std_m']:.4f} m, rotation {summary['rot_mean_deg']:.3f} +- "
        f"{summary['rot_std_deg']:.3f} deg"
    )


def _evaluate(args: argparse.Namespace) -> int:
    from hetnav.mapping.logs import read_relations, read_trajectory
    from hetnav.mapping.metrics import relation_errors

    stamps, poses = read_trajectory(args.trajectory)
    rels = read_relations(args.relations)
    summary = relation_errors(stamps, poses, rels).summary()
    if summary["relations"] == 0:
        raise UsageError(
            f"{args.relations}: no relation has both ends among the {len(stamps)} poses of "
            f"{args.trajectory}"
        )
    _print_relations(summary)
    _write_json(args.json, summary)
    return 0


def _write_outputs(out: Path, result, trajectories: dict, title: str) -> list[Path]:
    from hetnav.mapping.logs import write_trajectory
    from hetnav.mapping.mapio import write_map
    from hetnav.mapping.plot import save_map_png

    y = write_map(result.grid, out)
    png = save_map_png(result.grid, out.with_suffix(".png"), trajectories=trajectories, title=title)
    traj = out.with_name(out.stem + ".trajectory.txt")
    write_trajectory(traj, result.stamps, result.poses)
    return [y, y.with_suffix(".pgm"), png, traj]


def _from_log(args: argparse.Namespace) -> int:
    import numpy as np

    from hetnav.config import SlamConfig
    from hetnav.mapping.logs import LaserGeometry, read_log, read_relations
    from hetnav.mapping.metrics import relation_errors
    from hetnav.mapping.slam import run_slam
    from hetnav.rng import stream

    out = _out_yaml(args.output)
    if not (0 < args.fov_deg <= 360):
        raise UsageError(f"--fov-deg: must be in (0, 360], got {args.fov_deg}")
    if not args.range_max > 0:
        raise UsageError(f"--range-max: must be > 0, got {args.range_max}")
    cfg = _slam_config(args, SlamConfig())
    rels = read_relations(args.relations) if args.relations else None
    geo = LaserGeometry(args.angle_min_deg, args.fov_deg, 0.0, args.range_max)
    log = read_log(args.log, geo)
    res = run_slam(log, cfg, rng=stream(args.seed, "particles"), progress=not args.no_progress)
    figures: dict[str, Any] = {
        "scans": len(log),
        "updates": int(res.updated.sum()),
        "seconds": res.seconds,
        "particles": cfg.particles,
        "resamples": res.resamples,
        "peak_map_mb": res.peak_map_bytes / 2**20,
    }
    title = f"{Path(args.log).name}: {cfg.particles} particles, {res.seconds:.1f} s"
    if rels is not None:
        summary = relation_errors(res.stamps, res.poses, rels).summary()
        figures.update(summary)
        title += (
            f"; {summary['relations']} relations {summary['trans_mean_m']:.3f} m, "
            f"{summary['rot_mean_deg']:.2f} deg"
        )
    trajectories = {"SLAM": res.poses, "odometry (raw)": np.asarray(log.odometry)}
    written = _write_outputs(out, res, trajectories, title)
    print(
        f"{len(log)} scans, {figures['updates']} updates, {cfg.particles} particles: "
        f"{res.seconds:.1f} s, {res.resamples} resamplings, "
        f"peak map {figures['peak_map_mb']:.0f} MB"
    )
    if rels is not None:
        _print_relations(figures)
    print("wrote " + ", ".join(str(p) for p in written))
    _write_json(args.json, figures)
    return 0


def _build(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from hetnav.mapping.evaluate_sim import score_map
    from hetnav.mapping.explore import SIM_SLAM, explore_and_map
    from hetnav.worldgen.spec import WorldSpec

    out = _out_yaml(args.output)
    cfg = _slam_config(args, SIM_SLAM)
    spec = WorldSpec.load(args.world)
    ex, res = explore_and_map(spec, slam_config=cfg, seed=args.seed, progress=not args.no_progress)
    sc = score_map(spec, ex, res, cfg)
    figures = {
        **asdict(sc),
        "scans": len(ex.log),
        "updates": int(res.updated.sum()),
        "seconds": res.seconds,
    }
    agree, n_cells = sc.cell_agreement, sc.cells_compared
    title = f"{spec.name}: ATE {sc.ate_rmse_m:.3f} m, cells agree {100 * agree:.2f} % (aligned)"
    written = _write_outputs(out, res, {"SLAM": res.poses, "ground truth": ex.truth}, title)
    print(
        f"{spec.name}: {len(ex.log)} scans, {figures['updates']} updates, SLAM {res.seconds:.1f} s;"
        f" ATE {sc.ate_rmse_m:.4f} m (odometry {sc.odometry_ate_rmse_m:.3f} m), "
        f"cell agreement {100 * agree:.2f} % of {n_cells} cells aligned, "
        f"{100 * sc.cell_agreement_world_frame:.2f} % in the world frame"
    )
    print("wrote " + ", ".join(str(p) for p in written))
    _write_json(args.json, figures)
    return 0
