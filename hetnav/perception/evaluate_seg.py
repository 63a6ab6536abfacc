"""Segmentation accuracy on the held-out test split and the out-of-distribution split.

``hetnav eval seg`` measures the shipped student (or ``--weights FILE``) against ground
truth and prints, per split, the pixel precision (the paper's "AP", Table 2) and IoU of
every class, the overall figures, the confusion matrix and the per-instance obstacle recall.

Definitions (each computed once, here):

* confusion matrix ``C[i, j]``: pixels of true class ``i`` predicted as ``j``, summed over
  the split; void pixels (nothing rendered) are ignored;
* precision of class ``j``: ``C[j, j] / sum_i C[i, j]``; recall ``C[j, j] / sum_k C[j, k]``;
  IoU ``C[j, j] / (sum_i C[i, j] + sum_k C[j, k] - C[j, j])``;
* overall: pixel accuracy ``trace(C) / sum(C)``, mean precision and mean IoU over classes;
* instance recall: the share of ground-truth obstacle instances of at least
  ``min_instance_px`` (200) visible pixels of which at least half lie inside the predicted
  obstacle instances (:func:`~hetnav.perception.segmentation.obstacle_instances`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import SegPostConfig
from hetnav.types import Label

__all__ = [
    "MIN_INSTANCE_PX",
    "SegScores",
    "add_arguments",
    "check_options",
    "confusion_matrix",
    "evaluate",
    "instance_hits",
    "run",
    "scores",
]

MIN_INSTANCE_PX = 200
INSTANCE_COVERAGE = 0.5
PRECISION_TARGET = 0.97
OBSTACLE_IOU_TARGET = 0.90
INSTANCE_RECALL_TARGET = 0.98


def confusion_matrix(
    pred: np.ndarray, truth: np.ndarray, label_values: tuple[int, ...]
) -> np.ndarray:
    """``(C, C) int64`` confusion matrix, rows true class, columns predicted, of label images
    ``pred`` and ``truth`` (same shape, :class:`~hetnav.types.Label` values); pixels whose
    true label is not one of ``label_values`` (void) are ignored."""
    lut = np.full(256, -1, np.int64)
    lut[list(label_values)] = np.arange(len(label_values))
    t = lut[np.asarray(truth, np.uint8).ravel()]
    p = lut[np.asarray(pred, np.uint8).ravel()]
    ok = t >= 0
    n = len(label_values)
    # a prediction outside the classes cannot happen with the nets here; count it as wrong
    p = np.where(p >= 0, p, (t + 1) % n)
    return np.bincount(t[ok] * n + p[ok], minlength=n * n).reshape(n, n)


@dataclass
class SegScores:
    """Scores of one split (see the module docstring for the definitions)."""

    classes: tuple[str, ...]
    confusion: np.ndarray
    instances_total: int = 0
    instances_found: int = 0
    images: int = 0
    by_kind: dict[str, list[int]] = field(default_factory=dict)

    def _diag(self) -> np.ndarray:
        return np.diag(self.confusion).astype(np.float64)

    @property
    def precision(self) -> np.ndarray:
        col = self.confusion.sum(axis=0)
        return np.where(col > 0, self._diag() / np.maximum(col, 1), np.nan)

    @property
    def recall(self) -> np.ndarray:
        row = self.confusion.sum(axis=1)
        return np.where(row > 0, self._diag() / np.maximum(row, 1), np.nan)

    @property
    def iou(self) -> np.ndarray:
        union = self.confusion.sum(axis=0) + self.confusion.sum(axis=1) - np.diag(self.confusion)
        return np.where(union > 0, self._diag() / np.maximum(union, 1), np.nan)

    @property
    def pixel_accuracy(self) -> float:
        total = self.confusion.sum()
        return float(np.trace(self.confusion) / total) if total else float("nan")

    @property
    def instance_recall(self) -> float:
        if self.instances_total == 0:
            return float("nan")
        return self.instances_found / self.instances_total

    def figures(self, prefix: str = "") -> dict[str, float]:
        """Flat figures: ``precision_<class>``, ``iou_<class>``, ``instance_recall``, ..."""
        out: dict[str, float] = {}
        for c, name in enumerate(self.classes):
            out[f"{prefix}precision_{name}"] = float(self.precision[c])
            out[f"{prefix}recall_{name}"] = float(self.recall[c])
            out[f"{prefix}iou_{name}"] = float(self.iou[c])
        out[f"{prefix}precision_mean"] = float(np.nanmean(self.precision))
        out[f"{prefix}miou"] = float(np.nanmean(self.iou))
        out[f"{prefix}pixel_accuracy"] = self.pixel_accuracy
        out[f"{prefix}instance_recall"] = float(self.instance_recall)
        out[f"{prefix}instances"] = float(self.instances_total)
        out[f"{prefix}images"] = float(self.images)
        return out

    def confusion_table(self) -> str:
        head = "| true \\ predicted | " + " | ".join(self.classes) + " |\n"
        head += "|---|" + "---:|" * len(self.classes) + "\n"
        rows = []
        for i, name in enumerate(self.classes):
            cells = " | ".join(str(int(v)) for v in self.confusion[i])
            rows.append(f"| {name} | {cells} |")
        return head + "\n".join(rows) + "\n"


def scores(
    confusion: np.ndarray,
    classes: tuple[str, ...],
    hits: tuple[int, int] = (0, 0),
    images: int = 0,
) -> SegScores:
    return SegScores(classes, confusion, hits[1], hits[0], images)


def instance_hits(
    truth_instances: np.ndarray,
    pred_mask: np.ndarray,
    *,
    min_px: int = MIN_INSTANCE_PX,
    coverage: float = INSTANCE_COVERAGE,
) -> tuple[int, int]:
    """``(found, total)`` ground-truth obstacle instances of at least ``min_px`` pixels, and
    how many of them have at least ``coverage`` of their pixels inside ``pred_mask``.

    truth_instances : (H, W) ndarray of int, instance index, -1 for no obstacle
    pred_mask : (H, W) ndarray of bool, union of the predicted obstacle instances
    """
    inst = np.asarray(truth_instances).ravel()
    pm = np.asarray(pred_mask, bool).ravel()
    sel = inst >= 0
    if not sel.any():
        return 0, 0
    ids = inst[sel]
    area = np.bincount(ids)
    covered = np.bincount(ids, weights=pm[sel].astype(np.float64), minlength=area.size)
    big = area >= min_px
    found = big & (covered >= coverage * np.maximum(area, 1))
    return int(found.sum()), int(big.sum())


def evaluate(
    segmenter: Any,
    rgb: np.ndarray,
    labels: np.ndarray,
    instances: np.ndarray | None = None,
    *,
    post: SegPostConfig | None = None,
    batch: int = 4,
    progress: bool = False,
    desc: str = "eval",
) -> SegScores:
    """Scores of ``segmenter`` (a :class:`~hetnav.perception.segmentation.Segmenter`) on
    images ``rgb (N, H, W, 3) uint8`` with truth ``labels (N, H, W)`` and, for the instance
    recall, ``instances (N, H, W)``."""
    from tqdm import tqdm

    from hetnav.perception.segmentation import obstacle_instances

    n_cls = len(segmenter.classes)
    conf = np.zeros((n_cls, n_cls), np.int64)
    found = total = 0
    for i in tqdm(range(0, len(rgb), batch), desc=desc, disable=not progress):
        pred, _ = segmenter.predict_batch(rgb[i : i + batch])
        for j in range(pred.shape[0]):
            conf += confusion_matrix(pred[j], labels[i + j], segmenter.label_values)
            if instances is not None:
                objs = obstacle_instances(pred[j], post)
                mask = np.zeros(pred.shape[1:], bool)
                for o in objs:
                    mask |= o.mask
                f, t = instance_hits(instances[i + j], mask)
                found += f
                total += t
    return scores(conf, segmenter.classes, (found, total), len(rgb))


# -- hetnav eval seg --------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        default=str(Path(".cache") / "seg-data"),
        metavar="DIR",
        help="data set from 'hetnav data seg'; its test and ood splits are rendered if absent "
        "(default .cache/seg-data)",
    )
    p.add_argument("--weights", metavar="FILE", help="weights (default: the shipped student)")
    p.add_argument("--limit", type=int, help="evaluate the first N images of each split only")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument(
        "--figure",
        metavar="PNG",
        help="draw image, ground truth, prediction and errors of a few test and ood images "
        "(the paper's Fig. 6)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def draw_examples(segmenter: Any, rgb: np.ndarray, labels: np.ndarray, path: str | Path) -> Path:
    """Write a grid of rows ``image | ground truth | prediction | errors`` (errors yellow,
    void black) for images ``rgb (N, H, W, 3)`` with truth ``labels (N, H, W)``."""
    import cv2

    from hetnav.errors import UsageError
    from hetnav.report.worldplot import colour_labels

    rows = []
    for i in range(len(rgb)):
        pred, _ = segmenter.predict_batch(rgb[i : i + 1])
        wrong = (pred[0] != labels[i]) & (labels[i] != int(Label.VOID))
        err = colour_labels(pred[0])
        err[labels[i] == int(Label.VOID)] = 0
        err[wrong] = (255, 230, 0)
        rows.append(
            np.concatenate([rgb[i], colour_labels(labels[i]), colour_labels(pred[0]), err], 1)
        )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), np.concatenate(rows, 0)[:, :, ::-1]):
        raise UsageError(f"{out}: cannot write the figure")
    return out


def check_options(args: argparse.Namespace) -> None:
    """One-line errors for the options every ``hetnav eval`` of a perception model has."""
    from hetnav.errors import UsageError

    if args.limit is not None and args.limit < 1:
        raise UsageError(f"--limit must be >= 1, got {args.limit}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    figure = getattr(args, "figure", None)
    if figure and Path(figure).suffix.lower() != ".png":
        raise UsageError(f"--figure {figure}: must end in .png")


def run(args: argparse.Namespace):
    import torch

    from hetnav.bench.common import BenchResult, Row
    from hetnav.config import SegDataConfig
    from hetnav.perception.datasets import SEG, ensure_splits, load_split
    from hetnav.perception.segmentation import Segmenter

    check_options(args)
    torch.set_num_threads(args.threads)
    seg = Segmenter.load(args.weights)
    data = Path(args.data)
    ensure_splits(data, SEG, SegDataConfig, ("test", "ood"), progress=not args.no_progress)
    res = BenchResult("seg")
    examples: list[tuple[np.ndarray, np.ndarray]] = []
    for split, prefix in (("test", ""), ("ood", "ood_")):
        s = load_split(data, split, limit=args.limit, progress=not args.no_progress)
        pick = np.linspace(0, len(s) - 1, min(4, len(s))).astype(int)
        examples.append((s.rgb[pick], s.labels[pick]))
        sc = evaluate(
            seg,
            s.rgb,
            s.labels,
            s.instances,
            progress=not args.no_progress,
            desc=f"eval {split}",
        )
        res.figures.update(sc.figures(prefix))
        test = split == "test"
        for c, name in enumerate(sc.classes):
            res.rows.append(
                Row(
                    f"{split}: precision {name}",
                    100 * sc.precision[c],
                    "%",
                    100 * PRECISION_TARGET if test else None,
                    lower_is_better=False,
                )
            )
        for c, name in enumerate(sc.classes):
            is_obs = name == Label.OBSTACLE.name.lower()
            res.rows.append(
                Row(
                    f"{split}: IoU {name}",
                    sc.iou[c],
                    "",
                    OBSTACLE_IOU_TARGET if (test and is_obs) else None,
                    lower_is_better=False,
                )
            )
        res.rows += [
            Row(
                f"{split}: mean precision",
                100 * float(np.nanmean(sc.precision)),
                "%",
                lower_is_better=False,
                note="paper, Table 2: 93.5 % overall",
            ),
            Row(f"{split}: mean IoU", float(np.nanmean(sc.iou)), "", lower_is_better=False),
            Row(f"{split}: pixel accuracy", 100 * sc.pixel_accuracy, "%", lower_is_better=False),
            Row(
                f"{split}: instance recall (>= {MIN_INSTANCE_PX} px)",
                100 * sc.instance_recall,
                "%",
                100 * INSTANCE_RECALL_TARGET if test else None,
                lower_is_better=False,
                note=f"{sc.instances_found}/{sc.instances_total} instances",
            ),
        ]
        res.notes.append(
            f"{split}: {sc.images} images of {data}; confusion matrix (pixels)\n\n"
            + sc.confusion_table()
        )
    res.notes.append(
        f"weights: {seg.source}; paper Table 2 AP: wall 95.2, road 95.9, obstacle 89.4 %"
    )
    if args.figure:
        rgb = np.concatenate([e[0] for e in examples])
        lab = np.concatenate([e[1] for e in examples])
        res.notes.append(
            f"figure (test rows, then ood rows): {draw_examples(seg, rgb, lab, args.figure)}"
        )
    return res
