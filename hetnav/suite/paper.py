"""The ``paper`` suite's static experiment: obstacle localization error against distance at
the paper's distances (its Fig. 7: camera only, LiDAR only and fused, with spread) and the
fused clouds against the ground truth's at each distance (Fig. 8), from
:func:`hetnav.fusion.evaluate.evaluate`, written where the HTML report finds them."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["error_bins", "run_fusion_eval"]

#: clouds kept per placement for the report's 3D view
CLOUD_POINTS = 1500


def _spread(v: list[float]) -> dict[str, float]:
    a = np.asarray([x for x in v if math.isfinite(x)], dtype=np.float64)
    if not len(a):
        return {"mean": math.nan, "std": math.nan, "p25": math.nan, "p75": math.nan, "n": 0}
    return {
        "mean": float(a.mean()),
        "std": float(a.std()),
        "p25": float(np.percentile(a, 25)),
        "p75": float(np.percentile(a, 75)),
        "n": int(len(a)),
    }


def error_bins(samples: list[dict[str, Any]], source: str) -> list[dict[str, Any]]:
    """Per distance: the spread of the camera-only, LiDAR-only and fused near-surface errors
    over the placements the scan resolves (as ``hetnav eval fusion``'s headline)."""
    at_src = [s for s in samples if s["source"] == source and s["resolvable"]]
    out = []
    for d in sorted({s["distance_m"] for s in at_src}):
        at = [s for s in at_src if s["distance_m"] == d]
        out.append(
            {
                "distance_m": d,
                "n": len(at),
                **{
                    k: _spread([s[k] for s in at])
                    for k in ("camera_err_m", "lidar_err_m", "fused_err_m")
                },
            }
        )
    return out


def _thin(cloud: np.ndarray | None, rng: np.random.Generator) -> list[list[float]]:
    if cloud is None or not len(cloud):
        return []
    c = np.asarray(cloud, dtype=np.float64)
    if len(c) > CLOUD_POINTS:
        c = c[np.sort(rng.choice(len(c), CLOUD_POINTS, replace=False))]
    return np.round(c, 4).tolist()


def run_fusion_eval(
    config: dict[str, Any], out: Path, *, progress: bool = True, **placements: Any
) -> Path:
    """Run the experiment and write ``out/fusion_eval.json`` (and the two figures).
    ``placements``: ``kinds`` / ``distances`` of :func:`hetnav.fusion.evaluate.evaluate`
    (default: all of them)."""
    from hetnav.fusion.evaluate import evaluate
    from hetnav.fusion.figures import plot_clouds, plot_error_vs_distance
    from hetnav.suite.spec import WORLDS_DIR

    rep = evaluate(
        worlds_dir=WORLDS_DIR,
        sources=tuple(config["sources"]),
        frames=int(config["frames"]),
        seed=0,
        progress=progress,
        **placements,
    )
    samples = rep["samples"]
    rng = np.random.default_rng(0)
    clouds = []
    seen: set[tuple] = set()
    for s in samples:
        key = (s["source"], s["kind"], s["distance_m"])
        if key in seen or s.get("fused_cloud") is None:
            continue
        seen.add(key)
        clouds.append(
            {
                "source": s["source"],
                "kind": s["kind"],
                "distance_m": s["distance_m"],
                "fused": _thin(s["fused_cloud"], rng),
                "gt": _thin(s["gt_cloud"], rng),
            }
        )
    doc = {
        "sources": {
            src: {"bins": error_bins(samples, src)}
            for src in config["sources"]
            if rep.get(src) is not None
        },
        "clouds": clouds,
        "notes": rep.get("notes", []),
    }
    out.mkdir(parents=True, exist_ok=True)
    plot_error_vs_distance(rep, out / "error_vs_distance.png")
    for kind in ("person", "chair"):
        plot_clouds(rep, out / f"clouds_{kind}.png", kind=kind)
    target = out / "fusion_eval.json"
    from hetnav.fileio import atomic_write

    return atomic_write(target, json.dumps(doc, allow_nan=True) + "\n")
