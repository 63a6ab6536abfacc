"""Depth accuracy on the held-out test split (and the out-of-distribution split).

``hetnav eval depth`` measures the shipped depth model (or ``--weights FILE``) against the
ground-truth depth of the left camera, at the camera's 512x256: the net sees the stored
256x128 left image (exactly the camera image area-downsampled, as
:meth:`~hetnav.perception.depth.DepthModel.predict` does it) and its disparity is upsampled
to 512x256 before the conversion.

Definitions (each computed once, here), over the pixels whose true depth ``z`` lies in
``(0, 6]`` m, prediction ``p``:

* ``abs_rel``: mean ``|p - z| / z``; ``delta1``: share of pixels with
  ``max(p / z, z / p) < 1.25``; ``rmse_m``: ``sqrt(mean((p - z)^2))``;
* error versus distance (the paper's Fig. 7): obstacle pixels (label obstacle) binned by
  true depth in 0.5 m bins from 0.5 to 6 m, mean (``mae_m``) and 90th percentile
  (``p90_m``) of ``|p - z|`` per bin, ``n`` pixels;
* ``obstacle_mae_1m``: mean absolute error of obstacle pixels with true depth in
  ``[0.75, 1.25)`` m (the bin centred on 1 m).
* by true depth (``DEPTH_BANDS_M``, split at the net's nearest representable depth
  ``min_depth_m``, ``f / W * b / max_disparity``): share of the pixels, abs rel and share of
  the abs-rel sum per band, and ``abs_rel_representable`` / ``delta1_representable`` over
  the pixels from ``min_depth_m`` to 6 m (bands are ``(lo, hi]``; the split is the
  geometric conversion's limit for every conversion, Eq. 4's clamp stops nearer depths
  sooner). With Monodepth's ``0.3 * sigmoid`` disparities the
  robot camera cannot report anything nearer than 0.20 m, and a camera facing a wall at the
  robot's clearance sees it at 0.10 m: those pixels count in the headline figures (the
  issue's "within 6 m") and are shown apart so that the design limit is visible.

Both conversions (geometric and the fitted Eq. 4) are measured; the headline figures are the
weights' default conversion's.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ABS_REL_TARGET",
    "BIN_EDGES_M",
    "DELTA1_TARGET",
    "DepthErrors",
    "MAE_1M_TARGET",
    "add_arguments",
    "evaluate",
    "run",
]

ABS_REL_TARGET = 0.10
DELTA1_TARGET = 0.90
MAE_1M_TARGET = 0.10
MAX_DEPTH_M = 6.0
BIN_EDGES_M = tuple(0.5 + 0.5 * i for i in range(12))  # 0.5, 1.0, ..., 6.0
AT_1M = (0.75, 1.25)
DEPTH_BANDS_M = (0.0, 0.5, 1.0, 2.0, 4.0, 6.0)


@dataclass
class DepthErrors:
    """Accumulates the figures of the module docstring over images."""

    min_depth_m: float = 0.0  # the net's nearest representable depth (bands split there)
    n: int = 0
    abs_rel_sum: float = 0.0
    sq_sum: float = 0.0
    delta1_n: int = 0
    images: int = 0
    obstacle_z: list[np.ndarray] = field(default_factory=list)
    obstacle_err: list[np.ndarray] = field(default_factory=list)
    band_n: np.ndarray = field(init=False)
    band_abs_rel: np.ndarray = field(init=False)
    band_delta1: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.edges = band_edges(self.min_depth_m)
        #: the bands nearer than the net can report (those ending at or before min_depth_m)
        self.unreportable = int(np.searchsorted(self.edges[1:], self.min_depth_m, side="right"))
        self.band_n = np.zeros(len(self.edges) - 1, np.int64)
        self.band_abs_rel = np.zeros(len(self.edges) - 1)
        self.band_delta1 = np.zeros(len(self.edges) - 1, np.int64)

    def add(self, pred: np.ndarray, truth: np.ndarray, obstacle: np.ndarray | None) -> None:
        """One image: ``pred``, ``truth (H, W)`` metres (truth 0 = nothing), ``obstacle (H,
        W) bool`` the obstacle pixels (or None)."""
        p = np.asarray(pred, np.float64)
        z = np.asarray(truth, np.float64)
        sel = (z > 0) & (z <= MAX_DEPTH_M)
        pv, zv = np.maximum(p[sel], 1e-6), z[sel]
        err = np.abs(pv - zv)
        self.n += int(zv.size)
        self.abs_rel_sum += float((err / zv).sum())
        self.sq_sum += float((err**2).sum())
        good = np.maximum(pv / zv, zv / pv) < 1.25
        self.delta1_n += int(good.sum())
        band = np.clip(np.searchsorted(self.edges, zv, side="left") - 1, 0, len(self.band_n) - 1)
        self.band_n += np.bincount(band, minlength=len(self.band_n))
        self.band_abs_rel += np.bincount(band, err / zv, len(self.band_n))
        self.band_delta1 += np.bincount(band[good], minlength=len(self.band_n))
        self.images += 1
        if obstacle is not None:
            o = np.asarray(obstacle, bool) & sel
            self.obstacle_z.append(z[o].astype(np.float32))
            self.obstacle_err.append(np.abs(p[o] - z[o]).astype(np.float32))

    def figures(self) -> dict[str, float]:
        n = max(self.n, 1)
        oz, oe = self._obstacles()
        at1 = (oz >= AT_1M[0]) & (oz < AT_1M[1])
        return {
            "abs_rel": self.abs_rel_sum / n if self.n else float("nan"),
            "delta1": self.delta1_n / n if self.n else float("nan"),
            "rmse_m": float(np.sqrt(self.sq_sum / n)) if self.n else float("nan"),
            "obstacle_mae_1m": float(oe[at1].mean()) if at1.any() else float("nan"),
            "obstacle_pixels_1m": float(at1.sum()),
            "min_depth_m": self.min_depth_m,
            "unrepresentable_share": float(self.band_n[: self.unreportable].sum()) / n,
            "abs_rel_representable": self._representable(self.band_abs_rel),
            "delta1_representable": self._representable(self.band_delta1),
            "pixels": float(self.n),
            "images": float(self.images),
        }

    def _representable(self, per_band: np.ndarray) -> float:
        n = int(self.band_n[self.unreportable :].sum())
        return float(per_band[self.unreportable :].sum()) / n if n else float("nan")

    def bands(self) -> list[dict[str, Any]]:
        """Per true-depth band ``{"lo_m", "hi_m", "share", "abs_rel", "delta1",
        "abs_rel_share", "reportable"}`` (a band ends at ``min_depth_m`` where it is set;
        the bands up to there are not reportable)."""
        total = max(int(self.band_n.sum()), 1)
        rel = max(float(self.band_abs_rel.sum()), 1e-12)
        out = []
        for i, (lo, hi) in enumerate(zip(self.edges[:-1], self.edges[1:], strict=True)):
            k = int(self.band_n[i])
            out.append(
                {
                    "lo_m": float(lo),
                    "hi_m": float(hi),
                    "share": k / total,
                    "abs_rel": float(self.band_abs_rel[i]) / k if k else float("nan"),
                    "delta1": float(self.band_delta1[i]) / k if k else float("nan"),
                    "abs_rel_share": float(self.band_abs_rel[i]) / rel,
                    "reportable": i >= self.unreportable,
                }
            )
        return out

    def _obstacles(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.obstacle_z:
            return np.zeros(0, np.float32), np.zeros(0, np.float32)
        return np.concatenate(self.obstacle_z), np.concatenate(self.obstacle_err)

    def bins(self) -> list[dict[str, Any]]:
        """The error-versus-distance curve: ``{"lo_m", "hi_m", "mae_m", "p90_m", "n"}`` per
        0.5 m bin (NaN where a bin is empty)."""
        oz, oe = self._obstacles()
        out = []
        for lo, hi in zip(BIN_EDGES_M[:-1], BIN_EDGES_M[1:], strict=True):
            m = (oz >= lo) & (oz < hi)
            e = oe[m]
            out.append(
                {
                    "lo_m": lo,
                    "hi_m": hi,
                    "mae_m": float(e.mean()) if e.size else float("nan"),
                    "p90_m": float(np.percentile(e, 90)) if e.size else float("nan"),
                    "n": int(e.size),
                }
            )
        return out


def band_edges(min_depth_m: float) -> tuple[float, ...]:
    """``DEPTH_BANDS_M`` with ``min_depth_m`` added as an edge (where it is inside)."""
    if 0.0 < min_depth_m < MAX_DEPTH_M:
        return tuple(sorted({*DEPTH_BANDS_M, float(min_depth_m)}))
    return DEPTH_BANDS_M


def evaluate(
    model: Any,
    left: np.ndarray,
    depth: np.ndarray,
    labels: np.ndarray,
    *,
    conversions: tuple[str, ...] = ("eq4", "geometric"),
    progress: bool = False,
    desc: str = "eval",
) -> dict[str, DepthErrors]:
    """Errors of ``model`` (a :class:`~hetnav.perception.depth.DepthModel`) per conversion on
    left images ``left (N, h, w, 3) uint8`` against ``depth (N, H, W)`` metres with
    ``labels (N, H, W)``; the prediction is made at ``(H, W)``."""
    import cv2
    from tqdm import tqdm

    from hetnav.types import Label

    near = float(getattr(model, "min_depth_m", 0.0))
    out = {c: DepthErrors(min_depth_m=near) for c in conversions}
    h, w = depth.shape[1:]
    for i in tqdm(range(len(left)), desc=desc, disable=not progress):
        d = model.disparity(left[i : i + 1])[0]
        d = cv2.resize(d, (w, h), interpolation=cv2.INTER_LINEAR)
        obstacle = labels[i] == int(Label.OBSTACLE)
        for c in conversions:
            out[c].add(model.to_depth(d, c), depth[i], obstacle)
    return out


def bins_table(bins: list[dict[str, Any]]) -> str:
    rows = [
        "| true depth [m] | pixels | mean abs error [m] | p90 abs error [m] |",
        "|---|---:|---:|---:|",
    ]
    for b in bins:
        rows.append(
            f"| {b['lo_m']:.1f}-{b['hi_m']:.1f} | {b['n']} | {b['mae_m']:.3f} | {b['p90_m']:.3f} |"
        )
    return "\n".join(rows) + "\n"


def bands_table(bands: list[dict[str, Any]]) -> str:
    rows = [
        "| true depth [m] | share of pixels | abs rel | delta1 | share of the abs-rel sum |",
        "|---|---:|---:|---:|---:|",
    ]
    for b in bands:
        mark = "" if b["reportable"] else " (nearer than the net can report)"
        rows.append(
            f"| {b['lo_m']:.2f}-{b['hi_m']:.2f}{mark} | {b['share']:.3f} | {b['abs_rel']:.3f} "
            f"| {b['delta1']:.3f} | {b['abs_rel_share']:.3f} |"
        )
    return "\n".join(rows) + "\n"


def draw_error_curve(curves: dict[str, list[dict[str, Any]]], path: str | Path) -> Path:
    """Mean and 90th-percentile absolute error versus true distance (the paper's Fig. 7),
    one pair of lines per entry of ``curves``."""
    from hetnav.report.plotting import plt, save_figure

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, bins in curves.items():
        x = [(b["lo_m"] + b["hi_m"]) / 2 for b in bins]
        line = ax.plot(x, [b["mae_m"] for b in bins], "o-", label=f"{name}: mean")[0]
        ax.plot(x, [b["p90_m"] for b in bins], "s--", color=line.get_color(), label=f"{name}: p90")
    ax.set_xlabel("true distance [m]")
    ax.set_ylabel("absolute depth error [m]")
    ax.set_title("Monodepth error versus distance, obstacle pixels")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


# -- hetnav eval depth ------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        default=str(Path(".cache") / "stereo-data"),
        metavar="DIR",
        help="data set from 'hetnav data stereo'; its test and ood splits are rendered if "
        "absent (default .cache/stereo-data)",
    )
    p.add_argument("--weights", metavar="FILE", help="weights (default: the shipped model)")
    p.add_argument("--limit", type=int, help="evaluate the first N pairs of each split only")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument(
        "--figure",
        metavar="PNG",
        help="plot error versus distance on obstacle pixels (the paper's Fig. 7)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace):
    import torch

    from hetnav.bench.common import BenchResult, Row
    from hetnav.config import DepthDataConfig
    from hetnav.perception.datasets import ensure_splits
    from hetnav.perception.depth import PAPER_EQ7, DepthModel
    from hetnav.perception.evaluate_seg import check_options
    from hetnav.perception.stereo_data import STEREO, load_stereo

    check_options(args)
    torch.set_num_threads(args.threads)
    model = DepthModel.load(args.weights)
    data = Path(args.data)
    ensure_splits(data, STEREO, DepthDataConfig, ("test", "ood"), progress=not args.no_progress)
    res = BenchResult("depth")
    c = model.calibration
    default = model.conversion
    curves: dict[str, list[dict[str, Any]]] = {}
    for split, prefix in (("test", ""), ("ood", "ood_")):
        s = load_stereo(data, split, truth=True, limit=args.limit, progress=not args.no_progress)
        assert s.depth is not None and s.labels is not None
        errs = evaluate(
            model,
            s.left,
            s.depth,
            s.labels,
            conversions=("eq4", "geometric") if c else ("geometric",),
            progress=not args.no_progress,
            desc=f"eval {split}",
        )
        test = split == "test"
        head = errs[default].figures()
        bins = errs[default].bins()
        curves[f"{split} ({default})"] = bins
        res.figures.update({f"{prefix}{k}": v for k, v in head.items()})
        res.figures[f"{prefix}bins"] = bins
        for conv, e in errs.items():
            for k, v in e.figures().items():
                if k in ("abs_rel", "delta1", "rmse_m", "obstacle_mae_1m"):
                    res.figures[f"{prefix}{k}_{conv}"] = v
        res.rows += [
            Row(
                f"{split}: abs rel (<= 6 m)", head["abs_rel"], "", ABS_REL_TARGET if test else None
            ),
            Row(
                f"{split}: delta < 1.25",
                head["delta1"],
                "",
                DELTA1_TARGET if test else None,
                lower_is_better=False,
            ),
            Row(f"{split}: RMSE", head["rmse_m"], "m"),
            Row(
                f"{split}: obstacle mean abs error at 1 m",
                head["obstacle_mae_1m"],
                "m",
                MAE_1M_TARGET if test else None,
                note=f"{int(head['obstacle_pixels_1m'])} px in 0.75-1.25 m",
            ),
        ]
        for conv, e in errs.items():
            f = e.figures()
            res.rows.append(
                Row(
                    f"{split}: abs rel, {conv} conversion",
                    f["abs_rel"],
                    "",
                    note=f"delta1 {f['delta1']:.4f}, RMSE {f['rmse_m']:.3f} m",
                )
            )
        res.rows.append(
            Row(
                f"{split}: abs rel, {head['min_depth_m']:.2f}-6 m",
                head["abs_rel_representable"],
                "",
                note=f"delta1 {head['delta1_representable']:.4f}; "
                f"{100 * head['unrepresentable_share']:.2f} % of the pixels are nearer than "
                f"the net can report",
            )
        )
        res.notes.append(
            f"{split}: {int(head['images'])} pairs of {data}, {int(head['pixels'])} pixels "
            f"within 6 m; error versus distance on obstacle pixels ({default} conversion):\n\n"
            + bins_table(bins)
            + f"\n{split}: all pixels by true depth ({default} conversion):\n\n"
            + bands_table(errs[default].bands())
        )
    if c:
        for i, k in enumerate(("b1", "b2", "b3", "b4")):
            res.figures[f"fit_{k}"] = c[k]
            res.figures[f"paper_{k}"] = PAPER_EQ7[i]
        res.notes.append(
            f"Eq. 4 fitted on the {c['fit_split']} split ({c['fit_pixels']} pixels within "
            f"{c['fit_max_depth_m']} m): Z = {c['b1']:.5g} / ({c['b2']:.4g} D + {c['b3']:.4g}) "
            f"+ {c['b4']:.4g}, D (fraction of width) clamped to [{c['d_min']:.4g}, "
            f"{c['d_max']:.4g}]; the paper's Eq. 7: Z = 0.05625 / (0.5971 D + 0.000219) - 0.7293 "
            f"(its D in its own units). Geometric: Z = {model.focal_ratio:.4g} * "
            f"{model.baseline_m} / D. Default conversion (lower val abs rel): {default}."
        )
    res.figures["conversion"] = default
    res.notes.append(
        f"weights: {model.source}; Monodepth2 stereo on KITTI: abs rel 0.109, delta1 0.864"
    )
    if args.figure:
        res.notes.append(f"figure: {draw_error_curve(curves, args.figure)}")
    return res
