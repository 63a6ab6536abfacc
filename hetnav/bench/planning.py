"""Planning speed and conformance: grid A* against pyastar2d, the Voronoi roadmap against
skeletonize alone, one replan, and (``--movingai``) every Moving AI benchmark problem.

Grids: 1024 x 1024, corner to corner, (a) 20 % of the cells blocked at random (seed 0) and
(b) a perfect maze (randomized depth-first, seed 1) of corridors 4 cells wide and walls 1
cell thick. pyastar2d (an optional dependency, ``pip install 'hetnav[bench]'``) solves the
4-connected unit-cost problem; it is timed in the same run. Ratio figures take the worse of
the two grids. Roadmap: an ``office`` world 49.7 m square at 5 cm (about 1000 x 1000 cells),
``build_roadmap`` from the occupancy grid (inflation included) against ``skeletonize`` of the
same free space. Replan: an ``office`` world 20 m square at 5 cm, a 0.4 m box dropped on the
roadmap path 1.5 m ahead of the robot; one :meth:`Replanner.update` (stamp, inflate, decide,
cost-aware A*, shortcut).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "maze_grid", "random_grid", "run"]

GRID_SIZE = 1024
BLOCKED_FRACTION = 0.2
MAZE_CORRIDOR = 4
MAZE_WALL = 1
ROADMAP_SIDE_M = 49.7  # office world side for the roadmap bench, about 1000 cells at 5 cm
REPLAN_SIDE_M = 20.0


def default_movingai_dir() -> Path:
    """``<repo>/../shared/data/movingai`` of a source checkout."""
    return Path(__file__).resolve().parents[2].parent / "shared" / "data" / "movingai"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--movingai",
        nargs="?",
        const=str(default_movingai_dir()),
        default=None,
        metavar="DIR",
        help="also solve every problem of every Moving AI map in DIR "
        "(default ../shared/data/movingai beside the checkout)",
    )
    parser.add_argument("--repeat", type=int, default=7, help="timed runs per measure")


def random_grid(size: int, blocked: float, rng: np.random.Generator) -> np.ndarray:
    """``(size, size) bool`` free cells, ``blocked`` of them blocked at random, the 2 x 2
    corners free and connected (4-connected) corner to corner; redrawn until they are."""
    while True:
        free = rng.random((size, size)) >= blocked
        free[:2, :2] = True
        free[-2:, -2:] = True
        lab, _ = ndimage.label(free)
        if lab[0, 0] == lab[-1, -1]:
            return free


def maze_grid(n_cells: int, corridor: int, wall: int, rng: np.random.Generator) -> np.ndarray:
    """A perfect maze (randomized depth-first search) on ``n_cells x n_cells`` rooms of
    ``corridor`` cells with ``wall``-cell walls: ``(N, N) bool`` free cells with
    ``N = n_cells * (corridor + wall) - wall``; rooms (0, 0) and the last sit in the corners."""
    p = corridor + wall
    N = p * n_cells - wall
    free = np.zeros((N, N), dtype=bool)
    seen = np.zeros((n_cells, n_cells), dtype=bool)
    seen[0, 0] = True
    free[:corridor, :corridor] = True
    stack = [(0, 0)]
    moves = ((1, 0), (-1, 0), (0, 1), (0, -1))
    while stack:
        i, j = stack[-1]
        nb = [
            (i + di, j + dj)
            for di, dj in moves
            if 0 <= i + di < n_cells and 0 <= j + dj < n_cells and not seen[i + di, j + dj]
        ]
        if not nb:
            stack.pop()
            continue
        a, b = nb[int(rng.integers(len(nb)))]
        seen[a, b] = True
        r0, c0 = min(i, a) * p, min(j, b) * p
        if a != i:
            free[r0 : r0 + p + corridor, c0 : c0 + corridor] = True
        else:
            free[r0 : r0 + corridor, c0 : c0 + p + corridor] = True
        stack.append((a, b))
    return free


def _time(fn, repeat: int) -> float:
    return time_ms(fn, repeat=repeat, warmup=1)


def _astar_rows(result: BenchResult, repeat: int) -> None:
    from hetnav.planning.astar import astar

    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None
        result.notes.append(
            "pyastar2d is not installed (pip install 'hetnav[bench]'): its timings and the "
            "ratio rows are skipped, the ratio figures are null"
        )
    grids = {
        "random": random_grid(GRID_SIZE, BLOCKED_FRACTION, np.random.default_rng(0)),
        "maze": maze_grid(
            (GRID_SIZE + MAZE_WALL) // (MAZE_CORRIDOR + MAZE_WALL),
            MAZE_CORRIDOR,
            MAZE_WALL,
            np.random.default_rng(1),
        ),
    }
    ratios4: list[float] = []
    ratios8: list[float] = []
    for name, free in grids.items():
        H, W = free.shape
        s, g = (0, 0), (W - 1, H - 1)
        # warm the compiled kernels before timing
        r4 = astar(free, s, g, connectivity=4)
        r8 = astar(free, s, g, connectivity=8)
        t4 = _time(lambda f=free, s=s, g=g: astar(f, s, g, connectivity=4), repeat)
        t8 = _time(lambda f=free, s=s, g=g: astar(f, s, g, connectivity=8), repeat)
        result.rows.append(
            Row(
                f"A* 4-conn {name} {H}x{W}",
                t4,
                "ms",
                note=f"cost {r4.cost:.0f}, {r4.expansions} expansions",
            )
        )
        result.rows.append(
            Row(
                f"A* octile {name} {H}x{W}",
                t8,
                "ms",
                note=f"cost {r8.cost:.4f}, {r8.expansions} expansions",
            )
        )
        if pyastar2d is None:
            continue
        weights = np.where(free, 1.0, np.inf).astype(np.float32)
        ref = pyastar2d.astar_path(weights, (0, 0), (H - 1, W - 1), allow_diagonal=False)
        ref_cost = float(len(ref) - 1) if ref is not None else math.inf
        goal_rc = (H - 1, W - 1)
        tp = _time(lambda w=weights, t=goal_rc: pyastar2d.astar_path(w, (0, 0), t), repeat)
        agree = "same cost" if ref_cost == r4.cost else f"COST DIFFERS: {ref_cost:.0f}"
        result.rows.append(Row(f"pyastar2d 4-conn {name}", tp, "ms", note=agree))
        ratios4.append(t4 / tp)
        ratios8.append(t8 / tp)
        result.rows.append(Row(f"A* 4-conn / pyastar2d, {name}", t4 / tp, "x", target=1.5))
        result.rows.append(Row(f"A* octile / pyastar2d 4-conn, {name}", t8 / tp, "x", target=5.0))
    result.figures["astar4_ratio_vs_pyastar2d"] = max(ratios4) if ratios4 else None
    result.figures["octile_ratio_vs_pyastar2d_4conn"] = max(ratios8) if ratios8 else None


def _office_grid(side_m: float, seed: int):
    from hetnav.worldgen import generate
    from hetnav.worldgen.groundtruth import occupancy_grid

    spec = generate("office", seed, width_m=side_m, height_m=side_m)
    return spec, occupancy_grid(spec, 0.05, (0.0, 0.6))


def _roadmap_rows(result: BenchResult, repeat: int) -> None:
    from skimage.morphology import skeletonize

    from hetnav.planning.costmap import Costmap
    from hetnav.planning.voronoi import build_roadmap

    _, grid = _office_grid(ROADMAP_SIDE_M, 1)
    free = Costmap(grid).free()
    build_roadmap(grid)  # compile
    reps = max(3, repeat // 2)
    t_skel = _time(lambda: skeletonize(free), reps)
    t_rm = _time(lambda: build_roadmap(grid), reps)
    rm = build_roadmap(grid)
    note = f"{len(rm.roadmap.nodes)} nodes, {len(rm.roadmap.edges)} edges"
    result.rows.append(Row(f"skeletonize {grid.height}x{grid.width}", t_skel, "ms"))
    result.rows.append(Row("build_roadmap (inflation included)", t_rm, "ms", note=note))
    result.rows.append(Row("roadmap / skeletonize", t_rm / t_skel, "x", target=1.5))
    result.figures["voronoi_ratio_vs_skeletonize"] = t_rm / t_skel


def replan_scene(side_m: float = 20.0, seed: int = 3):
    """The replan benchmark's scene: ``(grid, path, robot Pose2D, {key: polygon})``."""
    from hetnav.planning.costmap import Costmap
    from hetnav.planning.replan import densify
    from hetnav.planning.voronoi import build_roadmap
    from hetnav.types import Pose2D

    spec, grid = _office_grid(side_m, seed)
    cm = Costmap(grid)
    res = build_roadmap(cm).plan([spec.start.x, spec.start.y], [spec.goal.x, spec.goal.y])
    pts, arc = densify(res.path.points, 0.01)
    ij = grid.world_to_cell(pts)
    d = np.asarray(cm.distance_m)[ij[:, 1], ij[:, 0]]
    # the first point with room to pass a 0.4 m box, at least 2 m along the path
    i_obs = int(np.nonzero((d > 1.0) & (arc > 2.0))[0][0])
    i_rob = int(np.searchsorted(arc, arc[i_obs] - 1.5))
    box = np.array([[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]) + pts[i_obs]
    return grid, res.path, Pose2D(pts[i_rob, 0], pts[i_rob, 1], 0.0), {"box": box}


def _replan_rows(result: BenchResult, repeat: int) -> None:
    from hetnav.planning.costmap import Costmap
    from hetnav.planning.replan import Replanner

    grid, path, pose, boxes = replan_scene(REPLAN_SIDE_M)
    samples = []
    decision = None
    for k in range(repeat + 1):
        rp = Replanner(Costmap(grid))
        t0 = time.perf_counter()
        decision = rp.update(path, pose, boxes)
        dt = (time.perf_counter() - t0) * 1e3
        if k:  # the first call compiles
            samples.append(dt)
    t = float(statistics.median(samples))
    assert decision is not None
    note = decision.reason if decision.path is not None else decision.error
    result.rows.append(
        Row(
            f"replan {grid.height}x{grid.width} ({REPLAN_SIDE_M:g} m at 5 cm)",
            t,
            "ms",
            target=50.0,
            note=note,
        )
    )
    result.figures["replan_ms"] = t


def _movingai_rows(result: BenchResult, folder: Path) -> None:
    from hetnav.planning.astar import astar
    from hetnav.planning.movingai import read_movingai_map, read_scenarios

    maps = sorted(folder.glob("*.map"))
    if not maps:
        result.notes.append(f"--movingai: no .map files in {folder}")
    matched = total = 0
    for m in maps:
        free = read_movingai_map(m)
        problems = read_scenarios(m.with_name(m.name + ".scen"))
        t0 = time.perf_counter()
        ok = 0
        for p in problems:
            cost = astar(free, p.start, p.goal, connectivity=8).cost
            ok += abs(cost - p.optimal_length) <= 1e-5
        dt = time.perf_counter() - t0
        matched += ok
        total += len(problems)
        result.rows.append(
            Row(
                f"Moving AI {m.stem}: matched",
                ok,
                f"of {len(problems)}",
                target=len(problems),
                lower_is_better=False,
                note=f"{dt:.1f} s",
            )
        )
    result.rows.append(
        Row(
            "Moving AI, all maps: matched",
            matched,
            f"of {total}",
            target=total,
            lower_is_better=False,
        )
    )
    result.figures["movingai_matched"] = matched
    result.figures["movingai_total"] = total


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.errors import UsageError

    # every argument is checked before the first timing (a bad folder costs no bench run)
    repeat = int(getattr(args, "repeat", 7))
    if repeat < 1:
        raise UsageError(f"--repeat: must be >= 1, got {repeat}")
    movingai = getattr(args, "movingai", None)
    folder = Path(movingai) if movingai is not None else None
    if folder is not None and not folder.is_dir():
        raise UsageError(f"--movingai: {folder} is not a folder")
    result = BenchResult("planning")
    _astar_rows(result, repeat)
    _roadmap_rows(result, repeat)
    _replan_rows(result, repeat)
    if folder is not None:
        _movingai_rows(result, folder)
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m hetnav.bench.planning``: the same bench without the ``hetnav`` CLI."""
    from hetnav.bench.common import emit, preflight

    p = argparse.ArgumentParser(prog="python -m hetnav.bench.planning", description=__doc__)
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--out", metavar="DIR", default="reports/bench")
    add_arguments(p)
    args = p.parse_args(argv)
    preflight(Path(args.out), *([Path(args.json)] if args.json else []))
    emit(run(args), json_path=args.json, out_dir=Path(args.out))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
