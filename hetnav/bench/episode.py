"""Closed-loop speed: the real-time factor of whole episodes per sensor configuration, where
the time goes, and how close it is to the renderer's own floor.

Each configuration runs the same episode (world, seed, new obstacles) to its end, ``--repeat``
times (the episode is the same each time, bit for bit; only the wall time varies with the
machine's other load): ``lidar``, then ``fusion`` with the shipped segmentation and depth nets
at 512x256 and at 256x128 (camera at 5 Hz), and ``fusion_256x128_plain``, the same without
the depth net's mirrored post-processing (``EpisodeConfig.depth_post_process``), to show its
cost in the same run; ``--configs`` picks some of them. The figure is the median run's; the
spread of the repeats is reported beside it. The real-time factor is simulated seconds per
wall second of the control loop (from the first step to the last: sensing, localization,
perception, costmap, planning, control, simulation). Setting up (loading the nets, the
initial map from the cache, the roadmap, building the scene) is reported apart.

Torch runs ``--threads`` intra-op threads, by default one, as in suites and evals, so the nets'
outputs are the ones those runs get; the depth net then runs on a second thread beside
segmentation (``hetnav.episode._net_pool``). Its stage ``depth`` is what the loop waited for it
after segmentation; ``depth_net`` is the net's own time on its thread, overlapping
segmentation (so the stages add up to more than the loop). With more threads the nets run one
after the other, each on all of them (their outputs then differ from the suites' in the last
bits). On 2 cores one thread side by side is faster at 512x256, where the two nets take about
as long (1.72x against 1.52x with 2 threads, one run after the other on 2026-12-21), and no
faster at 256x128, where the depth net's mirrored pair takes about twice the segmentation's
time (2.86x against 2.95x).

The reference is the renderer itself, in the same run: the RTF of a loop that did nothing
but render the camera frames (``floor = simulated time / render time``); ``of_floor`` is the
share of that floor the whole loop reaches.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hetnav.bench.common import BenchResult, Row

__all__ = ["add_arguments", "run"]

#: stages outside the loop
SETUP_STAGES = ("map", "initial_plan")
#: stages that run beside the loop's own thread (their time is not the loop's)
OVERLAPPING = ("depth_net",)
#: the issue's targets: simulated seconds per wall second
TARGETS = {"lidar": 50.0, "fusion_512x256": 2.0, "fusion_256x128": 5.0}
#: what each configuration runs (``EpisodeConfig`` fields besides the map)
CONFIGS: dict[str, dict] = {
    "lidar": {"sensors": "lidar"},
    "fusion_512x256": {"sensors": "fusion"},
    "fusion_256x128": {"sensors": "fusion", "camera_width": 256, "camera_height": 128},
    "fusion_256x128_plain": {
        "sensors": "fusion",
        "camera_width": 256,
        "camera_height": 128,
        "depth_post_process": False,
    },
}
TARGETS["fusion_256x128_plain"] = TARGETS["fusion_256x128"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", default=None, help="world file (default worlds/corridor-3.json)")
    p.add_argument("--seed", type=int, default=1, help="episode seed (default 1)")
    p.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    p.add_argument(
        "--map", default="slam", choices=("slam", "ground_truth"), help="initial map (slam)"
    )
    p.add_argument(
        "--repeat", type=int, default=3, help="runs per configuration; the median counts (3)"
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (1, as suites and evals run: the depth net then runs "
        "beside segmentation; more runs the nets one after the other, each on that many)",
    )
    p.add_argument(
        "--configs",
        default=",".join(CONFIGS),
        help=f"comma-separated configurations to run (default all: {', '.join(CONFIGS)})",
    )


def _episodes(spec, cfg, args: argparse.Namespace, models: dict) -> list:
    """``--repeat`` runs of one configuration with ``--threads`` torch intra-op threads (by
    default one, as in suites and evals: the same nets' outputs, and the depth net beside
    segmentation on the other core, ``hetnav.episode._net_pool``); the caller's thread count
    is restored after."""
    import torch

    from hetnav.episode import run_episode

    before = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        return [
            run_episode(spec, cfg, args.seed, cache_dir=args.cache, models=models)
            for _ in range(args.repeat)
        ]
    finally:
        torch.set_num_threads(before)


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.config import EpisodeConfig
    from hetnav.episode import _load_models
    from hetnav.errors import UsageError
    from hetnav.worldgen.canonical import worlds_dir as canonical_worlds
    from hetnav.worldgen.spec import WorldSpec

    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.repeat < 1:
        raise UsageError(f"--repeat: must be >= 1, got {args.repeat}")
    if not 1 <= args.threads <= 256:
        raise UsageError(f"--threads: must be in [1, 256], got {args.threads}")
    names = [c.strip() for c in args.configs.split(",") if c.strip()]
    unknown = [c for c in names if c not in CONFIGS]
    if not names or unknown:
        what = f"unknown configuration {unknown[0]!r}" if unknown else "none given"
        raise UsageError(f"--configs: {what} (known: {', '.join(CONFIGS)})")
    world = Path(args.world) if args.world else canonical_worlds() / "corridor-3.json"
    spec = WorldSpec.load(world)
    runs = {name: EpisodeConfig(map=args.map, **CONFIGS[name]) for name in names}
    models = (
        _load_models(EpisodeConfig(), None) if any(c.uses_camera for c in runs.values()) else {}
    )
    res = BenchResult("episode")
    figures: dict = {"world": spec.name, "seed": args.seed, "torch_threads": args.threads}
    for name, cfg in runs.items():
        logs = _episodes(spec, cfg, args, models)
        logs.sort(key=lambda lg: lg.loop_wall_s)
        log = logs[(len(logs) - 1) // 2]  # the median run (the slower middle one when even)
        sim_s = max(log.time_s, 1e-9)
        rtf = sim_s / max(log.loop_wall_s, 1e-9)
        rtfs = [sim_s / max(lg.loop_wall_s, 1e-9) for lg in logs]
        render = log.timings_ms.get("sim_render", {})
        render_s = render.get("total_ms", 0.0) / 1e3
        floor = sim_s / render_s if render_s > 0 else float("inf")
        res.rows.append(
            Row(
                f"rtf {name}",
                rtf,
                "x real time",
                TARGETS[name],
                lower_is_better=False,
                note=f"{log.outcome}, {sim_s:.1f} s simulated in {log.loop_wall_s:.2f} s; "
                f"median of {len(logs)} (range {min(rtfs):.1f}-{max(rtfs):.1f})"
                + (f"; renderer floor {floor:.1f}x" if render_s > 0 else ""),
            )
        )
        figures[f"rtf_{name}"] = rtf
        figures[f"rtf_{name}_min"] = min(rtfs)
        figures[f"rtf_{name}_max"] = max(rtfs)
        figures[f"outcome_{name}"] = log.outcome
        figures[f"sim_s_{name}"] = sim_s
        figures[f"loop_wall_s_{name}"] = log.loop_wall_s
        figures[f"setup_wall_s_{name}"] = log.wall_s - log.loop_wall_s
        if render_s > 0:
            figures[f"render_floor_rtf_{name}"] = floor
            figures[f"of_floor_{name}"] = rtf / floor
        loop_ms = 1e3 * log.loop_wall_s
        for stage, t in sorted(log.timings_ms.items()):
            if stage in SETUP_STAGES:
                continue
            per_s = t["total_ms"] / sim_s  # wall ms per simulated second
            figures[f"stage_ms.{name}.{stage}"] = per_s
            figures[f"stage_per_call_ms.{name}.{stage}"] = t["per_call_ms"]
            res.rows.append(
                Row(
                    f"  {name} {stage}",
                    per_s,
                    "ms per sim s",
                    note=f"{t['calls']} calls, {t['per_call_ms']:.2f} ms each, "
                    + (
                        "on its own thread, beside segmentation"
                        if stage in OVERLAPPING
                        else f"{100 * t['total_ms'] / max(loop_ms, 1e-9):.0f} % of the loop"
                    ),
                )
            )
        accounted = sum(
            t["total_ms"]
            for k, t in log.timings_ms.items()
            if k not in SETUP_STAGES and k not in OVERLAPPING
        )
        figures[f"unaccounted_ms_{name}"] = (loop_ms - accounted) / sim_s
    res.figures = figures
    res.notes.append(
        f"world {spec.name}, seed {args.seed}, map {args.map}, {args.repeat} runs per "
        "configuration (the median run's figures); stage times are wall "
        "milliseconds per simulated second of the loop; the loop's RTF excludes setting up "
        "(nets, map, roadmap, scene); "
        + (
            "one torch thread (as suites run), the depth net beside segmentation"
            if args.threads == 1
            else f"{args.threads} torch threads, the nets one after the other"
        )
    )
    return res
