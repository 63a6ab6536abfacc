"""Suite scaling: 1 and 2 local workers (and Ray) against the machine's two-process ceiling.

The wall time of a suite with 1 and 2 local workers (and 2 Ray workers), set against what two
processes can gain on this machine at all.

``hetnav bench suite`` runs the suite's episodes (all of them, or the first ``--limit`` in the
runner's longest-first order) into fresh folders, once per worker count, after one untimed
pass that builds the SLAM maps (cached, as in a suite that has run before). The times are
the episodes' alone (maps excluded), so ``speedup_2_vs_1`` is what a second worker buys.

Two processes on this machine do not run twice as fast as one even on perfectly balanced
work: they share its memory bandwidth and caches. ``machine_ceiling_2`` measures that
ceiling on the suite's own work: the first ``--ceiling-episodes`` episodes run once in one
process (``t1``), then twice over, the same episodes in each of two worker processes at once
(``t2``); ``2 * t1 / t2`` is the speedup no scheduler can beat, and ``scheduling_efficiency``
= ``speedup_2_vs_1 / machine_ceiling_2`` says how much of it the runner achieves. Every run's
figures are checked equal (the same suite gives the same metrics whatever the worker count).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from hetnav.bench.common import BenchResult, Row

__all__ = ["add_arguments", "run"]

SPEEDUP_TARGET = 1.8
RAY_TOLERANCE = 0.15  # Ray on one machine within 15 % of the local pool


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="default", help="a preset or suite file (default: default)")
    p.add_argument(
        "--limit", type=int, help="time only the first N episodes (longest first; default all)"
    )
    p.add_argument(
        "--ceiling-episodes",
        type=int,
        default=4,
        help="episodes of the two-process ceiling measurement (default 4)",
    )
    p.add_argument("--ray", action="store_true", help="also time 2 Ray workers on this machine")
    p.add_argument("--cache", metavar="DIR", help="SLAM map cache (default ~/.cache/hetnav)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _copy_task(item: dict[str, Any], cache: str | None) -> dict[str, Any]:
    """One episode of the ceiling measurement, into its own folder."""
    from hetnav.suite.runner import run_task

    return run_task(item["task"], item["out"], cache)


def _figures(results: list[dict[str, Any]]) -> list[tuple]:
    """What must not depend on the worker count: each episode's outcome and figures."""
    keys = ("success", "collision", "cause", "spl", "path_length_m", "time_s")
    return sorted((r["id"], *(r.get(k) for k in keys)) for r in results)


def _ceiling(todo: list, k: int, root: Path, cache: str | None) -> tuple[float, float]:
    """``(t1, t2)`` [s]: ``k`` episodes in one process, then twice over in two at once."""
    from hetnav.suite.runner import _Local

    tasks = [t.to_dict() for t in todo[:k]]
    times = []
    for workers in (1, 2):
        items = [
            {"task": t, "out": str(root / f"ceiling-{workers}-{copy}")}
            for copy in range(workers)
            for t in tasks
        ]
        with _Local(workers) as pool:
            if workers > 1:  # start both workers (spawn, imports) before the clock
                list(pool.map_unordered(_noop, [0, 1], ()))
            t0 = time.perf_counter()
            for item, res, why in pool.map_unordered(_copy_task, items, (cache,)):
                if res is None or res["status"] != "ok":
                    raise RuntimeError(f"ceiling episode {item['task']['id']}: {why or res}")
            times.append(time.perf_counter() - t0)
    return times[0], times[1]


def _noop(_: int) -> int:
    import hetnav.episode  # noqa: F401 - the imports a worker needs, outside the clock
    import hetnav.suite.runner  # noqa: F401

    return 0


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.errors import UsageError
    from hetnav.suite.runner import _COST, build_map, run_suite
    from hetnav.suite.spec import resolve_suite

    if args.limit is not None and args.limit < 1:
        raise UsageError(f"--limit: must be >= 1, got {args.limit}")
    if args.ceiling_episodes < 1:
        raise UsageError(f"--ceiling-episodes: must be >= 1, got {args.ceiling_episodes}")
    suite = resolve_suite(args.suite)
    todo = sorted(suite.episodes(), key=lambda t: (-_COST.get(t.config, 1.0), t.index))
    n = len(todo) if args.limit is None else min(args.limit, len(todo))
    res = BenchResult("suite")
    runs: list[tuple[str, int]] = [("local", 1), ("local", 2)] + ([("ray", 2)] if args.ray else [])
    walls: dict[str, float] = {}
    figures: dict[str, list[tuple]] = {}
    with tempfile.TemporaryDirectory(prefix="hetnav-bench-suite-") as tmp:
        root = Path(tmp)
        # untimed: the SLAM maps, as a suite that has run before finds them cached
        worlds = {t.world.name: t.world.to_dict() for t in todo[:n]}
        for w in worlds.values():
            build_map(w, args.cache)
        for backend, workers in runs:
            key = f"{backend}_{workers}"
            r = run_suite(
                suite,
                root / key,
                workers=workers,
                backend=backend,
                progress=not args.quiet,
                cache_dir=args.cache,
                limit=n,
            )
            if r.failed:
                raise UsageError(f"{args.suite}: {r.failed} episode(s) failed with {key}")
            walls[key] = r.wall_s - r.maps_s
            figures[key] = _figures(r.results)
        t1, t2 = _ceiling(todo, min(args.ceiling_episodes, n), root, args.cache)
    speedup = walls["local_1"] / walls["local_2"]
    ceiling = 2.0 * t1 / t2
    same = all(f == figures["local_1"] for f in figures.values())
    res.rows += [
        Row(f"{n} episodes, 1 worker", walls["local_1"], "s"),
        Row(f"{n} episodes, 2 workers", walls["local_2"], "s"),
        Row("speedup 2 vs 1 worker", speedup, "x", SPEEDUP_TARGET, lower_is_better=False),
        Row(
            "machine ceiling for 2 processes",
            ceiling,
            "x",
            note=f"{min(args.ceiling_episodes, n)} episodes: {t1:.1f} s alone, "
            f"{t2:.1f} s twice over in two processes",
        ),
        Row("scheduling efficiency (speedup / ceiling)", speedup / ceiling, ""),
    ]
    res.figures.update(
        episodes=n,
        wall_s_1=walls["local_1"],
        wall_s_2=walls["local_2"],
        speedup_2_vs_1=speedup,
        machine_ceiling_2=ceiling,
        scheduling_efficiency=speedup / ceiling,
        ceiling_t1_s=t1,
        ceiling_t2_s=t2,
        same_figures=same,
    )
    if args.ray:
        ratio = walls["ray_2"] / walls["local_2"]
        res.rows.append(
            Row("Ray (2 workers, this machine) / local pool", ratio, "x", 1.0 + RAY_TOLERANCE)
        )
        res.figures.update(wall_s_ray_2=walls["ray_2"], ray_vs_local=ratio)
    res.notes.append(
        f"suite {suite.name}: {n} of {len(todo)} episodes (longest first), SLAM maps cached "
        f"before the clock; every episode's outcome and figures identical across the runs: "
        f"{'yes' if same else 'NO'}"
    )
    return res
