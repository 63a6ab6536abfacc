"""``hetnav suite`` (run a suite of episodes) and ``hetnav stress heights`` (the
obstacle-height sweep)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError
from hetnav.values import finite_mean

__all__ = ["register", "suite_figures"]


def _add_run_arguments(p: argparse.ArgumentParser, default_out: str | None) -> None:
    p.add_argument(
        "--out",
        metavar="DIR",
        default=default_out,
        help="output folder (default reports/<suite name>)",
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes (1)")
    p.add_argument("--resume", action="store_true", help="run only the missing episodes")
    p.add_argument("--quiet", action="store_true", help="no progress bar (CI)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="default local")
    p.add_argument(
        "--address",
        metavar="ADDR",
        help="Ray cluster address (--backend ray; default: a local Ray)",
    )
    p.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    p.add_argument("--json", metavar="FILE", help="write the figures as flat JSON")


def register(sub) -> None:
    p = sub.add_parser(
        "suite",
        help="run a suite of closed-loop episodes (a preset or a TOML file)",
        description="Run the episodes of a suite into DIR/results.jsonl (one line per episode, "
        "appended as each finishes), their logs into DIR/episodes/, and print the summary per "
        "sensor configuration. Presets: smoke, default, paper, heights.",
    )
    p.add_argument("suite", help="a preset (smoke, default, paper, heights) or a suite file")
    _add_run_arguments(p, None)
    p.add_argument(
        "--baseline-out",
        metavar="FILE",
        help="also write this run's summary as a baseline (on purpose; never in CI)",
    )
    p.set_defaults(func=_suite)

    s = sub.add_parser("stress", help="stress sweeps")
    ssub = s.add_subparsers(dest="stress", metavar="SWEEP")
    ssub.required = True
    h = ssub.add_parser(
        "heights",
        help="obstacles from below the LiDAR plane to above the robot, per configuration",
        description="Run the heights suite (or --suite FILE) and report, per configuration "
        "and height bin, the detection and collision rates (Wilson 95 %% intervals), the "
        "minimum clearance and the obstacle localization error; draw them (heights.png).",
    )
    h.add_argument("--suite", metavar="FILE", default="heights", help="default: the preset")
    h.add_argument("--configs", help="comma-separated configurations (default: the suite's)")
    h.add_argument("--reps", type=int, help="repetitions per bin (default: the suite's)")
    _add_run_arguments(h, None)
    h.set_defaults(func=_heights)


def _run(args: argparse.Namespace, suite) -> Any:
    from hetnav.suite.runner import RESULTS, run_suite

    out = Path(args.out) if args.out else Path("reports") / suite.name
    try:
        run = run_suite(
            suite,
            out,
            workers=args.workers,
            resume=args.resume,
            progress=not args.quiet,
            backend=args.backend,
            address=args.address,
            cache_dir=args.cache,
        )
    except KeyboardInterrupt:
        from hetnav.suite.runner import final_results

        done = sum(r["status"] == "ok" for r in final_results(out))
        sys.stderr.write(
            f"hetnav: interrupted: {done} of {len(suite.episodes())} episodes recorded in "
            f"{out / RESULTS}; the same command with --resume runs the rest\n"
        )
        raise SystemExit(130) from None
    if run.repaired:
        print(f"note: {run.repaired}")
    return out, run


def suite_figures(results: list[dict[str, Any]], configs: tuple[str, ...]):
    """The summary table and flat figures of a suite's final results (per configuration)."""
    from hetnav.episode_eval import summarise

    ok = [r for r in results if r["status"] == "ok"]
    res = summarise(ok, tuple(c for c in configs if any(r["config"] == c for r in ok)))
    res.figures["episodes"] = len(results)
    res.figures["errors"] = sum(r["status"] != "ok" for r in results)
    for c in configs:
        rs = [r for r in ok if r["config"] == c]
        for key in ("min_clearance_m", "obstacle_error_m", "replans"):
            res.figures[f"{key}_mean_{c}"] = finite_mean((r.get(key) for r in rs), None)
    return res


def _suite(args: argparse.Namespace) -> int:
    from hetnav.bench.common import emit
    from hetnav.suite.runner import final_results
    from hetnav.suite.spec import resolve_suite

    suite = resolve_suite(args.suite)
    out, run = _run(args, suite)
    if suite.fusion_eval:
        _fusion_eval(suite, out, quiet=args.quiet)
    results = final_results(out)
    res = suite_figures(results, suite.configs)
    res.name = f"suite-{suite.name}"
    res.notes.append(
        f"{run.total} episodes: {run.skipped} already recorded, {run.ran} attempts now "
        f"({run.ok} ok, {run.failed} failed on every try) in {run.wall_s:.0f} s (SLAM maps "
        f"{run.maps_s:.0f} s) with {args.workers} {args.backend} worker(s); results in "
        f"{out / 'results.jsonl'}"
    )
    res.figures["wall_s"] = run.wall_s
    res.figures["maps_s"] = run.maps_s
    res.figures["episodes_wall_s"] = run.wall_s - run.maps_s
    res.figures["workers"] = args.workers
    res.figures["backend"] = args.backend
    emit(res, json_path=args.json, out_dir=out, command="suite")
    if args.baseline_out:
        write_baseline(suite.name, res.figures, suite.configs, Path(args.baseline_out))
        print(f"baseline written: {args.baseline_out}")
    return 0


def write_baseline(name: str, figures: dict, configs, path: Path) -> None:
    from hetnav.bench.common import _jsonable

    keys = {
        "success_rate": "success_rate_{c}",
        "collision_rate": "collision_rate_{c}",
        "spl_mean": "spl_mean_{c}",
        "barn_mean": "barn_mean_{c}",
        "min_clearance_m": "min_clearance_m_mean_{c}",
        "obstacle_error_m": "obstacle_error_m_mean_{c}",  # as the report computes it
        "detection_rate": "detection_rate_{c}",
        "episodes": "episodes_{c}",
    }
    base = {
        "name": name,
        "configs": {
            c: {k: figures.get(v.format(c=c)) for k, v in keys.items()}
            for c in configs
            if f"episodes_{c}" in figures
        },
    }
    from hetnav.fileio import atomic_json

    atomic_json(path, _jsonable(base))


def _fusion_eval(suite, out: Path, *, quiet: bool) -> None:
    """The paper's error-vs-distance experiment, once per folder (Fig. 7 and 8)."""
    from hetnav.suite.paper import run_fusion_eval

    target = out / "fusion" / "fusion_eval.json"
    if target.exists():
        return
    run_fusion_eval(suite.fusion_eval, out / "fusion", progress=not quiet)


def _heights(args: argparse.Namespace) -> int:
    from hetnav.bench.common import BenchResult, Row, emit
    from hetnav.fileio import atomic_json
    from hetnav.suite.heights import figures, height_bins, plot_heights
    from hetnav.suite.runner import final_results
    from hetnav.suite.spec import SENSOR_CONFIGS, resolve_suite

    suite = resolve_suite(args.suite)
    if not suite.sweep:
        raise UsageError(f"--suite {args.suite}: has no [[obstacles.sweep]]: nothing to sweep")
    if args.configs:
        configs = tuple(c.strip() for c in args.configs.split(",") if c.strip())
        bad = [c for c in configs if c not in SENSOR_CONFIGS]
        if bad or not configs:
            raise UsageError(f"--configs: unknown configuration {bad[0] if bad else ''!r}")
        suite = dataclasses.replace(suite, configs=configs)
    if args.reps is not None:
        if args.reps < 1:
            raise UsageError(f"--reps: must be >= 1, got {args.reps}")
        suite = dataclasses.replace(suite, repetitions=args.reps)
    out, run = _run(args, suite)
    results = final_results(out)
    rows = height_bins(results)
    # an episode whose obstacle found no place on the path has nothing to say about heights
    unplaced = [r["id"] for r in results if r["status"] == "ok" and not r.get("obstacles")]
    atomic_json(out / "heights_bins.json", rows)
    png = plot_heights(rows, out / "heights.png")
    res = BenchResult("heights")
    for r in rows:
        res.rows.append(
            Row(
                f"{r['config']} {r['bin']} ({r['relation']})",
                r["collision_rate"],
                "collision rate",
                note=f"detected {r['detection_rate']:.2f} [{r['detection_lo']:.2f}, "
                f"{r['detection_hi']:.2f}], collisions [{r['collision_lo']:.2f}, "
                f"{r['collision_hi']:.2f}], min clearance {r['min_clearance_m']:.3f} m, "
                f"error {r['obstacle_error_m']:.3f} m, n {r['n']}",
            )
        )
    res.figures = {
        **figures(rows),
        "wall_s": run.wall_s,
        "episodes": run.total,
        "unplaced_episodes": len(unplaced),
    }
    res.notes.append(f"{run.total} episodes in {out}; figure {png}; bins in heights_bins.json")
    if unplaced:
        res.notes.append(
            f"{len(unplaced)} episodes left out: their obstacle found no place in the way "
            f"(first: {unplaced[0]})"
        )
    emit(res, json_path=args.json, out_dir=out, command="stress")
    return 0
