"""``hetnav run WORLD.json``: one closed-loop episode, its log, its picture and a summary."""

from __future__ import annotations

import argparse
from pathlib import Path

from hetnav.config import (
    DEPTH_SOURCES,
    LOCALIZATION_MODES,
    MAP_SOURCES,
    SEGMENTATION_SOURCES,
    SENSOR_CONFIGS,
    EpisodeConfig,
)
from hetnav.errors import UsageError
from hetnav.faults import parse_fault_items

__all__ = ["add_episode_arguments", "episode_config", "parse_size", "register"]


def parse_size(text: str, name: str = "camera") -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)``; a bad value raises :class:`UsageError`."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--{name}: expected WIDTHxHEIGHT such as 512x256, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise UsageError(f"--{name}: sizes must be in [16, 4096], got {text!r}")
    return w, h


def add_episode_arguments(p: argparse.ArgumentParser) -> None:
    """The options that choose an episode's stack (shared with ``hetnav bench episode``)."""
    p.add_argument("--map", choices=MAP_SOURCES, default="slam", help="initial map (default slam)")
    p.add_argument(
        "--localization", choices=LOCALIZATION_MODES, default="amcl", help="default amcl"
    )
    p.add_argument(
        "--seg",
        choices=SEGMENTATION_SOURCES,
        default="trained",
        help="segmentation: the shipped net or ground-truth labels (default trained)",
    )
    p.add_argument(
        "--depth",
        choices=DEPTH_SOURCES,
        default="trained",
        help="depth: the shipped Monodepth, the noise model or ground truth (default trained)",
    )
    p.add_argument("--obstacles", type=int, default=2, metavar="N", help="new obstacles (2)")
    p.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    p.add_argument(
        "--fault",
        action="append",
        metavar="NAME=VALUE",
        help="inject a fault (repeatable), e.g. camera_drop_p=0.2, lidar_nan_p=0.1, "
        "kidnap_at_s=10 with kidnap_dx_m=2: the fields of hetnav.faults.FaultConfig",
    )


def episode_config(args: argparse.Namespace, sensors: str, camera: str) -> EpisodeConfig:
    w, h = parse_size(camera)
    if args.obstacles < 0 or args.obstacles > 20:
        raise UsageError(f"--obstacles: must be in [0, 20], got {args.obstacles}")
    return EpisodeConfig(
        sensors=sensors,
        map=args.map,
        localization=args.localization,
        segmentation=args.seg,
        depth=args.depth,
        camera_width=w,
        camera_height=h,
        new_obstacles=args.obstacles,
        faults=parse_fault_items(getattr(args, "fault", None)),
    )


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="run one closed-loop episode", description=__doc__.splitlines()[0]
    )
    p.add_argument("world", metavar="WORLD.json", help="world spec")
    p.add_argument("--config", choices=SENSOR_CONFIGS, default="fusion", help="default fusion")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--camera", default="512x256", metavar="WxH", help="camera size (512x256)")
    add_episode_arguments(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        help="where episode.json and episode.png go (default reports/runs/WORLD-CONFIG-SEED)",
    )
    p.set_defaults(func=run)

    b = sub.add_parser(
        "baseline",
        help="closed-loop regression baselines (tests/regression)",
        description="closed-loop regression baselines (tests/regression)",
    )
    bsub = b.add_subparsers(dest="baseline_command", metavar="COMMAND", parser_class=type(b))
    bsub.required = True
    u = bsub.add_parser(
        "update",
        help="rerun the regression episodes and rewrite the baselines (on purpose, never in CI)",
    )
    u.add_argument("--file", metavar="JSON", help="baseline file (default the tests' own)")
    u.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    u.set_defaults(func=_baseline_update)


def _baseline_update(args: argparse.Namespace) -> int:
    from hetnav.bench.common import preflight
    from hetnav.regression import BASELINE_FILE, update_baselines

    path = Path(args.file) if args.file else BASELINE_FILE
    preflight(path)
    out = update_baselines(path, cache=args.cache)
    for name, figs in out["episodes"].items():
        print(f"{name}: {figs['outcome']}, path {figs['path_length_m']:.2f} m")
    for name, r in out["rates"].items():
        print(f"{name}: {r['successes']}/{r['trials']} successes")
    print(f"wrote {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    from hetnav.bench.common import preflight
    from hetnav.episode import run_episode
    from hetnav.report.episodeplot import plot_episode
    from hetnav.worldgen.spec import WorldSpec

    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    cfg = episode_config(args, args.config, args.camera)
    spec = WorldSpec.load(args.world)
    out = (
        Path(args.out)
        if args.out
        else Path("reports/runs") / f"{spec.name}-{cfg.sensors}-{args.seed}"
    )
    preflight(out)
    log = run_episode(spec, cfg, args.seed, cache_dir=args.cache, progress=True)
    js = log.save(out / "episode.json")
    png = plot_episode(log, out / "episode.png")
    print(log.summary_line())
    if log.stand_ins:
        print("stand-ins: " + "; ".join(log.stand_ins))
    for n in log.notes:
        print(f"note: {n}")
    print(f"wrote {js} and {png} ({log.time_s / max(log.wall_s, 1e-9):.1f}x real time)")
    return 0
