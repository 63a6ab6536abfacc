"""Drawing a map, its Voronoi roadmap and a path (the paper's Fig. 9) to a PNG."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from hetnav.planning.voronoi import PlanResult, VoronoiRoadmap
from hetnav.types import OccupancyGrid, Path

__all__ = ["draw_plan"]


def draw_plan(
    grid: OccupancyGrid,
    roadmap: VoronoiRoadmap | None,
    out_png: str | FsPath,
    *,
    result: PlanResult | None = None,
    paths: tuple[tuple[Path, str], ...] = (),
    title: str = "",
    dpi: int = 120,
) -> FsPath:
    """Write a PNG: the map (occupied black, unknown grey, inflated zone light), the roadmap
    edges (blue, pinched ones dashed), its nodes, and the path (red) with start and goal.

    ``paths`` adds more ``(path, colour)`` pairs (a replanned path, say). Returns the file.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = grid.trinary()
    img = np.full(t.shape + (3,), 1.0)
    img[t == -1] = 0.75
    if roadmap is not None:
        img[(~roadmap.free) & (t == 0)] = (0.92, 0.92, 0.85)
    img[t == 1] = 0.0
    x0, x1, y0, y1 = grid.extent
    h, w = t.shape
    fig = Figure(figsize=(max(4.0, 8.0 * w / max(h, w)), max(4.0, 8.0 * h / max(h, w))))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(img, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
    if roadmap is not None:
        rm = roadmap.roadmap
        for pts, pinched in zip(rm.edge_points, roadmap.pinched, strict=True):
            ax.plot(pts[:, 0], pts[:, 1], color="tab:blue", lw=1.0, ls="--" if pinched else "-")
        if len(rm.nodes):
            ax.plot(rm.nodes[:, 0], rm.nodes[:, 1], "o", color="tab:blue", ms=3)
    drawn = list(paths)
    if result is not None:
        drawn.insert(0, (result.path, "tab:red"))
    for path, colour in drawn:
        p = path.points
        ax.plot(p[:, 0], p[:, 1], color=colour, lw=2.0)
        ax.plot(p[0, 0], p[0, 1], "o", color="tab:green", ms=7)
        ax.plot(p[-1, 0], p[-1, 1], "*", color="tab:red", ms=11)
    if not title and result is not None:
        title = (
            f"{result.planner}: {result.path.length:.2f} m, clearance {result.clearance_m:.2f} m"
        )
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    fig.tight_layout()
    out = FsPath(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
