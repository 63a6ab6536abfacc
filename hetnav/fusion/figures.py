"""Figures of the fusion evaluation: error versus distance (the paper's Fig. 7, with LiDAR and
fused beside the camera) and fused versus ground-truth clouds at each distance (Fig. 8)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hetnav.report.plotting import plt, save_figure

__all__ = ["plot_clouds", "plot_error_vs_distance"]

_STYLE = {
    "camera": ("tab:orange", "camera only"),
    "lidar": ("tab:green", "LiDAR only"),
    "fused": ("tab:blue", "fused"),
}


def plot_error_vs_distance(report: dict[str, Any], out: Path) -> Path | None:
    sources = [s for s in ("ground_truth", "noise_model", "trained") if report.get(s)]
    if not sources:
        return None
    fig, axes = plt.subplots(
        1, len(sources), figsize=(5 * len(sources), 4), squeeze=False, sharey=True
    )
    for ax, src in zip(axes[0], sources, strict=True):
        samples = [s for s in report["samples"] if s["source"] == src and s["in_plane"]]
        dist = sorted({s["distance_m"] for s in samples})
        for key, (colour, label) in _STYLE.items():
            mean, p90 = [], []
            for d in dist:
                e = np.array([s[f"{key}_err_m"] for s in samples if s["distance_m"] == d])
                e = e[np.isfinite(e)]
                mean.append(e.mean() if len(e) else np.nan)
                p90.append(np.percentile(e, 90) if len(e) else np.nan)
            ax.plot(dist, mean, "o-", color=colour, label=f"{label} (mean)")
            ax.plot(dist, p90, ":", color=colour, alpha=0.7, label=f"{label} (90th pct)")
        ax.axhline(0.03, color="k", lw=0.8, ls="--", label="fused target 0.03 m")
        ax.set_yscale("log")
        ax.set_xlabel("distance to the obstacle [m]")
        ax.set_title(f"depth: {src.replace('_', ' ')}", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("near-surface range error at the scan plane [m]")
    axes[0, -1].legend(fontsize=7)
    return save_figure(fig, out)


def plot_clouds(report: dict[str, Any], out: Path, kind: str = "person") -> Path | None:
    src = next((s for s in ("trained", "noise_model", "ground_truth") if report.get(s)), None)
    if src is None:
        return None
    chosen = {}
    for s in report["samples"]:
        if s["source"] == src and s["kind"] == kind and s["fused_cloud"] is not None:
            chosen.setdefault(s["distance_m"], s)
    if not chosen:
        return None
    dist = sorted(chosen)
    fig, axes = plt.subplots(1, len(dist), figsize=(2.2 * len(dist), 4), squeeze=False, sharey=True)
    for ax, d in zip(axes[0], dist, strict=True):
        s = chosen[d]
        g, f = s["gt_cloud"], s["fused_cloud"]
        # side view: range from the robot against height
        if len(g):
            ax.scatter(
                np.hypot(g[:, 0], g[:, 1]) - np.hypot(g[:, 0], g[:, 1]).min(),
                g[:, 2],
                s=2,
                c="tab:green",
                label="ground-truth depth",
            )
            ref = np.hypot(g[:, 0], g[:, 1]).min()
        else:
            ref = 0.0
        ax.scatter(
            np.hypot(f[:, 0], f[:, 1]) - ref, f[:, 2], s=2, c="tab:blue", alpha=0.6, label="fused"
        )
        ax.set_title(f"{d:g} m", fontsize=9)
        ax.set_xlabel("range - GT near [m]", fontsize=7)
    axes[0, 0].set_ylabel("height [m]")
    axes[0, 0].legend(fontsize=6, markerscale=3)
    fig.suptitle(f"{kind}: fused (blue) vs ground-truth (green) clouds, depth {src}", fontsize=10)
    return save_figure(fig, out)
