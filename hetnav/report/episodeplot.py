"""The picture of one episode (the paper's Fig. 10): the initial map and its roadmap, the
initial and the replanned paths, the new obstacles as they really were, what the stack
believed about them, and the true and estimated trajectories."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.report.plotting import plt, save_figure
from hetnav.report.worldplot import KIND_COLOURS
from hetnav.worldgen.obstacles import footprint_corners
from hetnav.worldgen.spec import Obstacle

__all__ = ["episode_view", "plot_episode"]

#: the picture frames the run with this much room around it [m]
VIEW_MARGIN_M = 1.5


def _map_extent(d: dict) -> tuple[float, float, float, float] | None:
    """``(x0, x1, y0, y1)`` [m] of the log's map, or ``None`` without one."""
    if not d.get("map_grid"):
        return None
    g = d["map_grid"]
    h, w = (int(v) for v in g["shape"])
    res, (x0, y0) = float(g["resolution"]), (float(v) for v in g["origin"])
    return x0, x0 + w * res, y0, y0 + h * res


def episode_view(d: dict, margin_m: float = VIEW_MARGIN_M) -> tuple[float, float, float, float]:
    """``(x0, x1, y0, y1)`` [m]: what the picture shows. The run (start, goal, the paths, both
    trajectories, the new obstacles and the beliefs) with ``margin_m`` around it, within the
    map: a run through one corner of a building's map is drawn large enough to read."""
    pts: list[np.ndarray] = []
    for k in ("start", "goal"):
        if d.get(k):
            pts.append(np.asarray(d[k][:2], dtype=np.float64).reshape(1, 2))
    for p in d.get("plans", []):
        pts.append(np.asarray(p.get("points", []), dtype=np.float64).reshape(-1, 2))
    traj = d.get("trajectory", {})
    for k in ("truth", "estimate"):
        pts.append(np.asarray(traj.get(k, []), dtype=np.float64).reshape(-1, 3)[:, :2])
    for o in d.get("obstacles", []):
        pts.append(footprint_corners(Obstacle.from_dict(o["spec"])))
    for tr in d.get("tracks", []):
        pts.append(np.asarray(tr["xy"], dtype=np.float64).reshape(1, 2))
    allp = np.concatenate([p for p in pts if len(p)] or [np.zeros((0, 2))])
    allp = allp[np.isfinite(allp).all(axis=1)]
    bounds = _map_extent(d) or (-math.inf, math.inf, -math.inf, math.inf)
    if not len(allp):
        return bounds if math.isfinite(bounds[0]) else (0.0, 1.0, 0.0, 1.0)
    lo, hi = allp.min(axis=0) - margin_m, allp.max(axis=0) + margin_m
    x0, x1 = max(lo[0], bounds[0]), min(hi[0], bounds[1])
    y0, y1 = max(lo[1], bounds[2]), min(hi[1], bounds[3])
    if x1 <= x0 or y1 <= y0:  # the run lies off the map: show the run
        x0, x1, y0, y1 = lo[0], hi[0], lo[1], hi[1]
    return float(x0), float(x1), float(y0), float(y1)


def plot_episode(log: Any, out: str | Path, *, title: str | None = None) -> Path:
    """Draw an :class:`~hetnav.episode.EpisodeLog` (or its dict) into ``out`` (PNG)."""
    from hetnav.episode import decode_map

    d = log if isinstance(log, dict) else log.to_dict()
    fig, ax = plt.subplots(figsize=(9, 8))
    if d.get("map_grid"):
        t, res, (x0, y0) = decode_map(d["map_grid"])
        img = np.full(t.shape + (3,), 1.0)
        img[t == -1] = 0.8
        img[t == 1] = 0.0
        h, w = t.shape
        ax.imshow(
            img,
            origin="lower",
            extent=(x0, x0 + w * res, y0, y0 + h * res),
            interpolation="nearest",
        )
    for k, edge in enumerate(d.get("roadmap", [])):
        e = np.asarray(edge)
        if len(e) > 1:
            ax.plot(
                e[:, 0],
                e[:, 1],
                color="tab:cyan",
                lw=0.6,
                alpha=0.6,
                label="Voronoi roadmap" if k == 0 else None,
            )
    for k, p in enumerate(d.get("plans", [])):
        pts = np.asarray(p["points"])
        if len(pts) < 2:
            continue
        if k == 0:
            ax.plot(pts[:, 0], pts[:, 1], "--", color="tab:blue", lw=1.6, label="initial path")
        else:
            ax.plot(
                pts[:, 0],
                pts[:, 1],
                "-",
                color="tab:orange",
                lw=1.0,
                alpha=0.8,
                label="replanned path" if k == 1 else None,
            )
    for o in d.get("obstacles", []):
        spec = o["spec"]
        fp = footprint_corners(Obstacle.from_dict(spec))
        fp = np.vstack([fp, fp[:1]])  # closed
        colour = KIND_COLOURS.get(o["kind"], "tab:red")
        ax.fill(fp[:, 0], fp[:, 1], color=colour, alpha=0.45 if o["in_band"] else 0.15)
        ax.plot(fp[:, 0], fp[:, 1], color=colour, lw=1.2)
        mark = "seen" if o["detected"] else "missed"
        ax.annotate(
            f"{o['kind']} {o['z_min_m']:.2f}-{o['z_max_m']:.2f} m ({mark})",
            (spec["x"], spec["y"]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    for k, tr in enumerate(d.get("tracks", [])):
        fp = np.asarray(tr.get("footprint", []), dtype=np.float64).reshape(-1, 2)
        if len(fp):
            ax.plot(
                fp[:, 0],
                fp[:, 1],
                ",",
                color="tab:red",
                alpha=0.7,
                label="believed footprints" if k == 0 else None,
            )
        xy = tr["xy"]
        col = (
            "tab:green"
            if tr["lidar"] and tr["camera"]
            else ("tab:purple" if tr["camera"] else "tab:gray")
        )
        ax.plot(xy[0], xy[1], "x", color=col, ms=4, label=None)
    traj = d.get("trajectory", {})
    truth = np.asarray(traj.get("truth", []), dtype=np.float64).reshape(-1, 3)
    est = np.asarray(traj.get("estimate", []), dtype=np.float64).reshape(-1, 3)
    if len(truth):
        ax.plot(truth[:, 0], truth[:, 1], "-", color="k", lw=1.4, label="true trajectory")
    if len(est):
        ax.plot(est[:, 0], est[:, 1], ":", color="tab:green", lw=1.2, label="AMCL estimate")
    s, g = d.get("start", []), d.get("goal", [])
    if s:
        ax.plot(s[0], s[1], "o", color="tab:blue", ms=8, label="start")
    if g:
        ax.plot(g[0], g[1], "*", color="tab:red", ms=12, label="goal")
    if d.get("collision") and len(truth):
        ax.plot(truth[-1, 0], truth[-1, 1], "X", color="red", ms=12, label="collision")
    x0, x1, y0, y1 = episode_view(d)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    head = title or (
        f"{d['world']} seed {d['seed']}, {d['config']}: {d['outcome']}"
        + (f" ({d['cause']})" if d.get("cause") else "")
        + f", SPL {d['spl']:.2f}, {d['replans']} replans"
    )
    ax.set_title(head, fontsize=10)
    ax.legend(loc="best", fontsize=7)
    return save_figure(fig, out)
