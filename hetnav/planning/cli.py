"""``hetnav plan MAP.yaml --start x,y --goal x,y --png OUT.png``: plan on a map_server map
with the Voronoi roadmap and draw map, skeleton graph and path (the paper's Fig. 9)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from hetnav.config import PlannerConfig
from hetnav.errors import UsageError

__all__ = ["parse_xy", "register", "run"]


def parse_xy(text: str, name: str) -> tuple[float, float]:
    """``"x,y"`` [m] -> ``(x, y)``; a bad value raises :class:`UsageError`."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"--{name}: expected x,y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UsageError(f"--{name}: coordinates must be finite, got {text!r}")
    return x, y


def register(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="plan a path on a map with the Voronoi roadmap and draw it",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("map", metavar="MAP.yaml", help="map_server map (YAML beside its image)")
    p.add_argument(
        "--start",
        required=True,
        metavar="X,Y",
        help="start [m] (write --start=-1,2 for a negative x)",
    )
    p.add_argument("--goal", required=True, metavar="X,Y", help="goal [m]")
    p.add_argument("--png", metavar="OUT.png", help="draw map, roadmap and path here")
    p.add_argument(
        "--radius", type=float, default=PlannerConfig().robot_radius_m, help="robot radius [m]"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hetnav.mapping.mapio import read_map
    from hetnav.planning.figure import draw_plan
    from hetnav.planning.voronoi import build_roadmap

    start = parse_xy(args.start, "start")
    goal = parse_xy(args.goal, "goal")
    if not (math.isfinite(args.radius) and args.radius > 0):
        raise UsageError(f"--radius: must be > 0, got {args.radius}")
    if args.png is not None and Path(args.png).suffix.lower() != ".png":
        raise UsageError(f"--png: expected a .png file name, got {args.png!r}")
    grid, _ = read_map(args.map)
    roadmap = build_roadmap(grid, PlannerConfig(robot_radius_m=args.radius))
    result = roadmap.plan(start, goal)
    print(
        f"{result.planner}: {result.path.length:.3f} m, {len(result.path.points)} points, "
        f"clearance {result.clearance_m:.3f} m; roadmap {len(roadmap.roadmap.nodes)} nodes, "
        f"{len(roadmap.roadmap.edges)} edges" + (f" ({result.reason})" if result.reason else "")
    )
    if args.png is not None:
        out = draw_plan(grid, roadmap, args.png, result=result)
        print(f"wrote {out}")
    return 0
