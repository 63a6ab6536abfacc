"""The obstacle-height stress sweep (``hetnav stress heights``): what each sensor
configuration makes of an obstacle as it moves from entirely below the LiDAR's scan plane,
through it, to above it and over the robot.

The ``heights`` suite places one obstacle in the way per episode: a slab whose bottom is
swept from the floor to above the robot, boxes standing on the floor whose height is swept
from below the plane to above it, and overhangs at the camera's height. Each variant is a
height bin; its obstacle's vertical extent ``[z_lo, z_hi]`` relates to the scan plane (height
``h``) and the robot's body band ``[0, H]`` as

* ``below``: ``z_hi < h`` (the LiDAR sees nothing, the robot hits it);
* ``across``: ``z_lo <= h <= z_hi`` (the LiDAR's case);
* ``above_in_band``: ``h < z_lo < H`` (overhangs: the LiDAR sees nothing, the robot hits it);
* ``above_robot``: ``z_lo >= H`` (nothing to avoid: the robot passes under it).

Per configuration and bin: the detection rate (the new obstacle matched by a belief, over
the episodes), the collision rate, the mean minimum clearance and the mean obstacle
localization error (:mod:`hetnav.metrics`), the rates with Wilson 95 % intervals.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hetnav.values import finite_mean

__all__ = ["height_bins", "plot_heights", "relation"]


def relation(z_lo: float, z_hi: float, plane_m: float, robot_top_m: float) -> str:
    """Where ``[z_lo, z_hi]`` lies against the scan plane and the robot's top."""
    if z_hi < plane_m:
        return "below"
    if z_lo <= plane_m:
        return "across"
    if z_lo < robot_top_m:
        return "above_in_band"
    return "above_robot"


def height_bins(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (configuration, variant) of a heights suite's final result lines."""
    from hetnav.config import SimConfig
    from hetnav.metrics import wilson_interval

    sim = SimConfig()
    plane, top = sim.lidar.height_m, sim.robot.height_m
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        if r.get("status") != "ok" or not r.get("variant"):
            continue
        groups.setdefault((r["config"], r["variant"]["label"]), []).append(r)
    rows = []
    for (config, label), rs in groups.items():
        obs = [r["obstacles"][0] for r in rs if r.get("obstacles")]
        if not obs:
            continue
        z_lo, z_hi = float(obs[0]["z_min_m"]), float(obs[0]["z_max_m"])
        n = len(obs)
        det = sum(bool(o["detected"]) for o in obs)
        col = sum(bool(r["collision"]) for r in rs)
        d_lo, d_hi = wilson_interval(det, n)
        c_lo, c_hi = wilson_interval(col, len(rs))
        rows.append(
            {
                "config": config,
                "kind": rs[0]["variant"]["kind"],
                "bin": label,
                "z_lo_m": z_lo,
                "z_hi_m": z_hi,
                "relation": relation(z_lo, z_hi, plane, top),
                "n": n,
                "detection_rate": det / n,
                "detection_lo": d_lo,
                "detection_hi": d_hi,
                "collision_rate": col / len(rs),
                "collision_lo": c_lo,
                "collision_hi": c_hi,
                "success_rate": sum(bool(r["success"]) for r in rs) / len(rs),
                "min_clearance_m": finite_mean([r.get("min_clearance_m") for r in rs]),
                "obstacle_error_m": finite_mean([o.get("localization_error_m") for o in obs]),
            }
        )
    rows.sort(key=lambda r: (r["config"], r["kind"], r["z_lo_m"], r["z_hi_m"]))
    return rows


def figures(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Flat figures: the rates per configuration and relation, over the bins."""
    out: dict[str, Any] = {}
    for c in sorted({r["config"] for r in rows}):
        for rel in ("below", "across", "above_in_band", "above_robot"):
            rs = [r for r in rows if r["config"] == c and r["relation"] == rel]
            n = sum(r["n"] for r in rs)
            if not n:
                continue
            out[f"detection_rate_{c}_{rel}"] = sum(r["detection_rate"] * r["n"] for r in rs) / n
            out[f"collision_rate_{c}_{rel}"] = sum(r["collision_rate"] * r["n"] for r in rs) / n
            out[f"episodes_{c}_{rel}"] = n
    return out


_COLOURS = {"lidar": "tab:green", "camera": "tab:orange", "fusion": "tab:blue", "oracle": "grey"}


def plot_heights(rows: list[dict[str, Any]], out: str | Path) -> Path | None:
    """Detection rate, collision rate, clearance and localization error against the
    obstacle's height (its bottom for slabs and overhangs, its top for boxes), per kind and
    configuration, with the scan plane and the robot's top marked."""
    from hetnav.config import SimConfig
    from hetnav.report.plotting import plt, save_figure

    if not rows:
        return None
    sim = SimConfig()
    kinds = sorted({r["kind"] for r in rows})
    metrics = (
        ("detection_rate", "detection rate", (-0.05, 1.05)),
        ("collision_rate", "collision rate", (-0.05, 1.05)),
        ("min_clearance_m", "min clearance [m]", None),
        ("obstacle_error_m", "localization error [m]", None),
    )
    fig, axes = plt.subplots(
        len(metrics), len(kinds), figsize=(4.2 * len(kinds), 2.6 * len(metrics)), squeeze=False
    )
    for j, kind in enumerate(kinds):
        kr = [r for r in rows if r["kind"] == kind]
        by_top = kind == "box"  # a box grows from the floor: its top is what moves
        for i, (key, label, ylim) in enumerate(metrics):
            ax = axes[i][j]
            for c in sorted({r["config"] for r in kr}):
                cr = sorted(
                    (r for r in kr if r["config"] == c),
                    key=lambda r: r["z_hi_m"] if by_top else r["z_lo_m"],
                )
                x = [r["z_hi_m"] if by_top else r["z_lo_m"] for r in cr]
                y = [r[key] for r in cr]
                ax.plot(x, y, "o-", color=_COLOURS.get(c), label=c, ms=4)
                if key in ("detection_rate", "collision_rate"):
                    pre = key.split("_")[0]
                    ax.fill_between(
                        x,
                        [r[f"{pre}_lo"] for r in cr],
                        [r[f"{pre}_hi"] for r in cr],
                        color=_COLOURS.get(c),
                        alpha=0.15,
                    )
            ax.axvline(sim.lidar.height_m, color="k", ls="--", lw=0.8)
            ax.axvline(sim.robot.height_m, color="k", ls=":", lw=0.8)
            if ylim:
                ax.set_ylim(*ylim)
            if i == 0:
                ax.set_title(f"{kind} ({'top' if by_top else 'bottom'} height)")
            if j == 0:
                ax.set_ylabel(label)
            if i == len(metrics) - 1:
                ax.set_xlabel(f"obstacle {'top' if by_top else 'bottom'} above the floor [m]")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="best")
    fig.suptitle(
        "Obstacle height stress: scan plane (dashed) and robot top (dotted); "
        "bands are Wilson 95 % intervals",
        fontsize=10,
    )
    return save_figure(fig, out)
