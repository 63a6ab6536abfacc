"""Map pictures: an occupancy grid with trajectories drawn over it (PNG, matplotlib Agg)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hetnav.fileio import atomic_path
from hetnav.types import OccupancyGrid

__all__ = ["save_map_png"]

#: trajectory colours, in the order trajectories are given
COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple")


def save_map_png(
    grid: OccupancyGrid,
    path: str | Path,
    *,
    trajectories: Mapping[str, np.ndarray] | None = None,
    title: str = "",
    dpi: int = 150,
) -> Path:
    """Draw ``grid`` (white free, black occupied, grey unknown; north up) with
    ``trajectories`` (name -> ``(N, 2+)`` world poses [m], cut at the map's extent) and write
    a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    x0, x1, y0, y1 = grid.extent
    width_in = float(np.clip((x1 - x0) / 4.0, 4.0, 12.0))
    height_in = float(np.clip(width_in * (y1 - y0) / max(x1 - x0, 1e-9), 3.0, 12.0))
    fig, ax = plt.subplots(figsize=(width_in, height_in + 0.6))
    try:
        img = 1.0 - grid.probabilities()
        ax.imshow(
            img,
            origin="lower",
            extent=(x0, x1, y0, y1),
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
        )
        for (name, traj), colour in zip((trajectories or {}).items(), COLOURS * 4, strict=False):
            t = np.asarray(traj, dtype=np.float64)
            ax.plot(t[:, 0], t[:, 1], "-", color=colour, lw=0.8, label=name)
        if trajectories:
            ax.legend(loc="upper right", fontsize=7)
        ax.set_xlim(x0, x1)  # the map's extent: a trajectory that leaves it is cut
        ax.set_ylim(y0, y1)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        if title:
            ax.set_title(title, fontsize=9)
        fig.tight_layout()
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return p
