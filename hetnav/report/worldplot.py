"""Top-down picture of a world (ground-truth map, walls, obstacles by kind, start, goal and
the shortest path) beside the camera's view from the start."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hetnav.report.plotting import plt, save_figure
from hetnav.types import Label
from hetnav.worldgen.generators.base import BODY_BAND, ROBOT_RADIUS_M
from hetnav.worldgen.groundtruth import occupancy_grid, shortest_path, traversable
from hetnav.worldgen.obstacles import footprint_corners
from hetnav.worldgen.spec import WorldSpec

__all__ = ["LABEL_COLOURS", "colour_labels", "plot_world"]

#: label colours as in the paper's Fig. 6: road purple, wall grey blue, obstacle red
LABEL_COLOURS = {
    Label.ROAD: (128, 64, 128),
    Label.WALL: (102, 102, 156),
    Label.OBSTACLE: (220, 20, 60),
    Label.VOID: (0, 0, 0),
}
KIND_COLOURS = {
    "person": "tab:blue",
    "chair": "tab:red",
    "table": "tab:brown",
    "box": "tab:orange",
    "low": "tab:green",
    "overhang": "tab:purple",
    "slab": "tab:pink",
}


def colour_labels(labels: np.ndarray) -> np.ndarray:
    """``(H, W, 3) uint8`` picture of a label image."""
    out = np.zeros(labels.shape + (3,), dtype=np.uint8)
    for lab, c in LABEL_COLOURS.items():
        out[labels == lab] = c
    return out


def plot_world(spec: WorldSpec, out: str | Path, *, view=None) -> Path:
    """Write the picture of ``spec``; ``view`` is a CameraFrame to show beside the map."""
    res = 0.05
    grid = occupancy_grid(spec, res, BODY_BAND)
    occ = grid.occupied()
    free = traversable(occ, res, ROBOT_RADIUS_M)
    path = shortest_path(free, grid, spec.start, spec.goal)
    ncols = 2 if view is not None else 1
    fig, axes = plt.subplots(
        1,
        ncols,
        figsize=(7 * ncols, 6),
        squeeze=False,
        gridspec_kw={"width_ratios": [1, 1.3][:ncols]},
    )
    ax = axes[0, 0]
    x0, x1, y0, y1 = grid.extent
    from scipy import ndimage

    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    s = grid.world_to_cell([spec.start.x, spec.start.y])
    reachable = labels == labels[s[1], s[0]] if free[s[1], s[0]] else np.zeros_like(free)
    # occupied dark, drivable from the start white, everything else light grey
    img = np.where(occ, 0.15, np.where(reachable, 1.0, 0.82))
    ax.imshow(
        img,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap="gray",
        vmin=0,
        vmax=1,
        interpolation="nearest",
    )
    seen = set()
    for o in spec.obstacles:
        c = footprint_corners(o)
        label = o.kind if o.kind not in seen else None
        seen.add(o.kind)
        ax.fill(c[:, 0], c[:, 1], color=KIND_COLOURS[o.kind], alpha=0.7, label=label)
    if path is not None:
        ax.plot(
            path.points[:, 0],
            path.points[:, 1],
            "--",
            color="tab:blue",
            lw=1.5,
            label=f"shortest path {path.length_m:.1f} m",
        )
    for pose, colour, name in ((spec.start, "tab:green", "start"), (spec.goal, "tab:red", "goal")):
        ax.plot(pose.x, pose.y, "o", color=colour, ms=8, label=name)
        ax.arrow(
            pose.x,
            pose.y,
            0.6 * np.cos(pose.theta),
            0.6 * np.sin(pose.theta),
            color=colour,
            width=0.05,
        )
    ax.set_title(f"{spec.name}: {spec.description}", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=4, fontsize=7, frameon=False)
    if view is not None:
        pic = np.vstack([view.rgb, colour_labels(view.labels)])
        axes[0, 1].imshow(pic)
        axes[0, 1].set_title("camera at the start: RGB and ground-truth labels", fontsize=9)
        axes[0, 1].axis("off")
    return save_figure(fig, out)
