"""Closed-loop episodes on the canonical worlds, per sensor configuration (``hetnav eval
episodes``).

Episode ``k`` of ``--episodes N`` (``k`` from ``--first``, 0 by default) runs in canonical
world ``k mod W`` (``worlds/``, sorted) with seed ``k``; its two new obstacles take the next
kinds of the obstacle library in turn (so every kind appears about equally often) and their
sizes and heights are drawn per episode. Every configuration runs the same episodes (same
world, seed, obstacles, noise).

Figures per configuration ``C``:

* ``success_rate_C`` with its Wilson 95 % interval (``_lo``, ``_hi``), ``collision_rate_C``,
  the outcomes and causes, ``spl_mean_C``, ``barn_mean_C``;
* ``band_collisions_C``: episodes that collided with a new obstacle reaching into the robot's
  height band (the target: none for ``fusion``);
* ``out_of_plane_fail_rate_C``: over the episodes with a new obstacle in the robot's band
  that the LiDAR's plane does not cross (low obstacles, overhangs, slabs below or above the
  plane), the share that collided with such an obstacle or did not succeed;
* ``obstacle_error_m_C``: the mean localization error of the new obstacles (what the stack
  believed the distance to them was against the truth, :mod:`hetnav.metrics`), over the
  obstacles both ``camera`` and ``fusion`` localized, so the two are comparable;
* ``no_path_open_C``: the ``no_path`` episodes whose true geometry still left the robot a
  route from where it stood (``EpisodeLog.ground_truth_route_m``): the stack's map or beliefs
  closed a way the world leaves open.

Below the figures, the table written to ``episodes.md`` has one row per episode: its world,
seed and new obstacles (``*`` marks one in the robot's band that the LiDAR plane misses), and
per configuration the outcome with its cause and, for a collision, what was hit (for a
``no_path`` whose world left a route, "route open" with the room it had to spare on each
side, ``EpisodeLog.ground_truth_route_spare_m``, and the same without the new obstacles,
``world_route_spare_m``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.bench.common import BenchResult, Row

__all__ = ["add_arguments", "run", "run_matrix"]

CONFIGS = ("lidar", "camera", "fusion")
SUCCESS_TARGET = 0.95


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=40, help="episodes per configuration (40)")
    p.add_argument(
        "--first",
        type=int,
        default=0,
        help="the first episode's number (0): --first 40 --episodes 40 runs episodes 40-79, "
        "the next 40 after a default run, to widen a sample",
    )
    p.add_argument(
        "--configs", default=",".join(CONFIGS), help=f"comma-separated ({','.join(CONFIGS)})"
    )
    p.add_argument("--worlds", default=None, help="folder of world files (default worlds/)")
    p.add_argument("--camera", default="512x256", metavar="WxH", help="camera size (512x256)")
    p.add_argument("--seg", choices=("trained", "ground_truth"), default="trained")
    p.add_argument("--depth", choices=("trained", "noise_model", "ground_truth"), default="trained")
    p.add_argument("--map", choices=("slam", "ground_truth"), default="slam")
    p.add_argument("--workers", type=int, default=1, help="worker processes (1)")
    p.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    p.add_argument("--logs", metavar="DIR", help="also write every episode's log here")


def _worker(task: tuple) -> dict[str, Any]:
    import torch

    from hetnav.config import EpisodeConfig
    from hetnav.episode import _load_models, run_episode

    world, cfg_kwargs, seed, cache, logs = task
    # one torch thread in every worker, in-process too: the nets' outputs are then the same
    # whatever --workers is (and two workers share the 2 cores without oversubscribing)
    torch.set_num_threads(1)
    cfg = EpisodeConfig(**cfg_kwargs)
    models = None
    if cfg.uses_camera:
        if "m" not in _MODELS:  # once per worker (setdefault would load every time)
            _MODELS["m"] = _load_models(cfg, None)
        models = _MODELS["m"]
    log = run_episode(world, cfg, seed, cache_dir=cache, models=models)
    if logs:
        log.save(Path(logs) / f"{log.world}-{cfg.sensors}-{seed}.json")
    d = log.summary()
    d["obstacles"] = log.obstacles
    return d


_MODELS: dict[str, Any] = {}


def run_matrix(
    worlds: list[Path],
    configs: tuple[str, ...],
    episodes: int,
    base: dict[str, Any],
    *,
    workers: int = 1,
    cache: str | None = None,
    logs: str | None = None,
    progress: bool = True,
    first: int = 0,
) -> list[dict[str, Any]]:
    """Run every configuration on the same ``episodes`` (numbers ``first`` on); one summary
    dict per episode."""
    from tqdm import tqdm

    tasks = [
        (str(worlds[k % len(worlds)]), {**base, "sensors": c}, k, cache, logs)
        for c in configs
        for k in range(first, first + episodes)
    ]
    out: list[dict[str, Any]] = []
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress)
    if workers <= 1:
        for t in tasks:
            out.append(_worker(t))
            bar.update(1)
    else:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        from hetnav.suite.runner import _worker_init

        # the suite runner's worker set-up: SIGINT left to this process, and each worker
        # dies with it (a killed evaluation left its workers behind)
        with ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=_worker_init
        ) as ex:
            for r in ex.map(_worker, tasks):
                out.append(r)
                bar.update(1)
    bar.close()
    return out


def _out_of_plane(o: dict[str, Any], plane_m: float) -> bool:
    """In the robot's band, not crossed by the LiDAR plane (from the obstacle's parts)."""
    from hetnav.worldgen.obstacles import obstacle_primitives
    from hetnav.worldgen.spec import Obstacle

    prims = obstacle_primitives(Obstacle.from_dict(o["spec"]), 0)
    cross = np.any((prims.z_lo <= plane_m) & (prims.z_hi >= plane_m))
    return bool(o["in_band"] and not cross)


def summarise(results: list[dict[str, Any]], configs: tuple[str, ...]) -> BenchResult:
    from hetnav.config import SimConfig
    from hetnav.metrics import wilson_interval

    plane = SimConfig().lidar.height_m
    res = BenchResult("episodes")
    fig: dict[str, Any] = {}
    by_cfg = {c: [r for r in results if r["config"] == c] for c in configs}
    # obstacles that both camera and fusion localized, keyed by (world, seed, index)
    located: dict[str, dict[tuple, float]] = {}
    for c in ("camera", "fusion"):
        located[c] = {
            (r["world"], r["seed"], o["index"]): o["localization_error_m"]
            for r in by_cfg.get(c, [])
            for o in r["obstacles"]
            if o["localization_error_m"] is not None
        }
    both = set(located["camera"]) & set(located["fusion"]) if all(located.values()) else set()
    for c, rs in by_cfg.items():
        n = len(rs)
        k = sum(r["success"] for r in rs)
        lo, hi = wilson_interval(k, n)
        band_coll = 0
        oop_eps = oop_fail = 0
        for r in rs:
            hit = _hit_obstacle(r)
            if hit is not None and hit["in_band"]:
                band_coll += 1
            oop = [o for o in r["obstacles"] if _out_of_plane(o, plane)]
            if oop:
                oop_eps += 1
                if not r["success"] or (hit is not None and hit in oop):
                    oop_fail += 1
        causes: dict[str, int] = {}
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
            if r["cause"]:
                causes[r["cause"]] = causes.get(r["cause"], 0) + 1
        fig[f"episodes_{c}"] = n
        fig[f"success_rate_{c}"] = k / n if n else math.nan
        fig[f"success_rate_{c}_lo"] = lo
        fig[f"success_rate_{c}_hi"] = hi
        fig[f"collision_rate_{c}"] = sum(r["collision"] for r in rs) / n if n else math.nan
        fig[f"band_collisions_{c}"] = band_coll
        fig[f"out_of_plane_episodes_{c}"] = oop_eps
        fig[f"out_of_plane_fail_rate_{c}"] = oop_fail / oop_eps if oop_eps else math.nan
        fig[f"spl_mean_{c}"] = float(np.mean([r["spl"] for r in rs])) if n else math.nan
        fig[f"barn_mean_{c}"] = float(np.mean([r["barn_score"] for r in rs])) if n else math.nan
        fig[f"outcomes_{c}"] = json.dumps(outcomes, sort_keys=True)
        fig[f"causes_{c}"] = json.dumps(causes, sort_keys=True)
        no_path = [r for r in rs if r["outcome"] == "no_path"]
        open_ = sum(_route_open(r) for r in no_path)
        fig[f"no_path_open_{c}"] = open_
        det = [o for r in rs for o in r["obstacles"] if o["in_band"]]
        fig[f"detection_rate_{c}"] = sum(o["detected"] for o in det) / len(det) if det else math.nan
        if c in located and both:
            fig[f"obstacle_error_m_{c}"] = float(np.mean([located[c][key] for key in both]))
        target = SUCCESS_TARGET if c == "fusion" else None
        res.rows.append(
            Row(
                f"success {c}",
                k / n if n else math.nan,
                "rate",
                target,
                lower_is_better=False,
                note=f"{k}/{n}, Wilson 95 % [{lo:.3f}, {hi:.3f}]; {outcomes}",
            )
        )
        res.rows.append(
            Row(
                f"band collisions {c}",
                band_coll,
                "episodes",
                0 if c == "fusion" else None,
                note="collided with a new obstacle that reaches into the robot's height band",
            )
        )
        res.rows.append(
            Row(
                f"out-of-plane failures {c}",
                fig[f"out_of_plane_fail_rate_{c}"],
                "rate",
                note=f"{oop_fail}/{oop_eps} episodes with an obstacle the LiDAR plane misses",
            )
        )
        if f"obstacle_error_m_{c}" in fig:
            res.rows.append(
                Row(
                    f"obstacle localization error {c}",
                    fig[f"obstacle_error_m_{c}"],
                    "m",
                    note=f"mean over the {len(both)} obstacles camera and fusion both localized",
                )
            )
        res.rows.append(
            Row(
                f"no path, the world open {c}",
                open_,
                "episodes",
                note=f"of {len(no_path)} no_path episodes, the true geometry left a route from "
                "where the robot stood: its map or beliefs closed it",
            )
        )
        res.rows.append(Row(f"SPL {c}", fig[f"spl_mean_{c}"], "mean"))
    fig["obstacles_compared"] = len(both)
    res.figures = fig
    res.sections.append(episode_table(results, configs, plane))
    return res


def _route_open(r: dict[str, Any]) -> bool:
    """Whether a result's true geometry left a route where it ended in ``no_path`` (logs
    from before ``ground_truth_route_m`` existed: no)."""
    v = r.get("ground_truth_route_m")
    return r["outcome"] == "no_path" and v is not None and math.isfinite(v)


def _cell(r: dict[str, Any] | None) -> str:
    """One configuration's result in :func:`episode_table`."""
    if r is None:
        return ""
    if r["success"]:
        return "success"
    text = r["outcome"] + (f" ({r['cause']})" if r["cause"] else "")
    if _route_open(r):
        spare = r.get("ground_truth_route_spare_m")
        world = r.get("world_route_spare_m")
        text += ", route open"
        if spare is not None and math.isfinite(spare):
            text += f" ({spare:.2f} m spare"
            text += f", {world:.2f} m without it)" if world is not None else ")"
    if r["collision"]:
        hit = _hit_obstacle(r)
        who = r.get("collided_with")
        if hit is not None:
            what = f"new {hit['kind']} #{hit['index']}"
        elif who is None or who < 0:
            what = "a wall"
        else:
            what = f"the world's obstacle #{who}"
        text += f", hit {what}"
    return text


def episode_table(results: list[dict[str, Any]], configs: tuple[str, ...], plane_m: float) -> str:
    """Markdown: one row per episode (world, seed, new obstacles), one column per
    configuration with its outcome, cause and what a collision hit."""
    rows: dict[tuple[str, int], dict[str, dict[str, Any]]] = {}
    for r in results:
        rows.setdefault((r["world"], r["seed"]), {})[r["config"]] = r
    head = "| world | seed | new obstacles | " + " | ".join(configs) + " |\n"
    head += "|---|---:|---|" + "---|" * len(configs) + "\n"
    lines = []
    for (world, seed), by_cfg in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        any_r = next(iter(by_cfg.values()))
        obs = ", ".join(
            f"{o['kind']} #{o['index']}" + ("*" if _out_of_plane(o, plane_m) else "")
            for o in any_r["obstacles"]
        )
        cells = " | ".join(_cell(by_cfg.get(c)) for c in configs)
        lines.append(f"| {world} | {seed} | {obs} | {cells} |")
    return (
        "## Episodes\n\n`*`: in the robot's height band, not crossed by the LiDAR plane.\n\n"
        + head
        + "\n".join(lines)
        + "\n"
    )


def _hit_obstacle(r: dict[str, Any]) -> dict[str, Any] | None:
    """The new obstacle an episode collided with (``None``: none, or something else)."""
    if not r["collision"]:
        return None
    return next((o for o in r["obstacles"] if o["index"] == r.get("collided_with")), None)


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.episode_cli import parse_size
    from hetnav.errors import UsageError

    configs = tuple(c.strip() for c in args.configs.split(",") if c.strip())
    for c in configs:
        if c not in ("lidar", "camera", "fusion", "oracle", "none"):
            raise UsageError(f"--configs: unknown configuration {c!r}")
    if args.episodes < 1:
        raise UsageError(f"--episodes: must be >= 1, got {args.episodes}")
    if args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    if args.first < 0:
        raise UsageError(f"--first: must be >= 0, got {args.first}")
    from hetnav.worldgen.canonical import worlds_folder

    folder = worlds_folder(args.worlds)
    worlds = sorted(folder.glob("*.json"))
    if not worlds:
        raise UsageError(f"{folder}: no world files (*.json)")
    w, h = parse_size(args.camera)
    base = {
        "camera_width": w,
        "camera_height": h,
        "segmentation": args.seg,
        "depth": args.depth,
        "map": args.map,
    }
    results = run_matrix(
        worlds,
        configs,
        args.episodes,
        base,
        workers=args.workers,
        cache=args.cache,
        logs=args.logs,
        first=args.first,
    )
    res = summarise(results, configs)
    res.notes.append(
        f"{args.episodes} episodes per configuration"
        + (f" (numbers {args.first}-{args.first + args.episodes - 1})" if args.first else "")
        + f" over {len(worlds)} worlds in {folder}, "
        f"camera {w}x{h}, segmentation {args.seg}, depth {args.depth}, map {args.map}"
    )
    return res
