"""The stereo data set of the depth model: rectified pairs rendered from the worlds.

``hetnav data stereo --out DIR`` calls :func:`build_stereo`. It shares the segmentation data
set's machinery (:mod:`hetnav.perception.datasets`): worlds from the generators at seeds of
disjoint per-split ranges, camera poses along the drivable path, obstacles placed in view,
redrawn lighting, the out-of-distribution appearance of the ``ood`` split, PNG files checked
by SHA-256 against a manifest, byte-for-byte determinism whatever the number of workers.

The train split is composed like the paper's 3465 pairs (Sect. 3.2): ``corridor`` scenes
(corridor worlds with obstacles of every kind), scenes with ``people`` (office, corridor and
hall worlds with one to three persons added in view) and scenes with office ``chairs``
(office worlds with one to three chairs added); val, test and ood hold the three groups in
the same proportions. Each group draws its worlds from its own block of seeds
(:data:`GROUP_WORLD_BLOCK`).

Layout on disk::

    DIR/manifest.json            config, camera (focal length, baseline), every pair with
                                 its group, world, pose, obstacles and files' SHA-256
    DIR/<split>/<id>_left.png    (input_height, input_width, 3) RGB, the left camera
    DIR/<split>/<id>_right.png   the right camera, baseline_m along the left's optical +x
    DIR/<split>/<id>_depth.png   (render_height, render_width) uint16 ground-truth depth of
                                 the left camera in millimetres, 0 = nothing there
    DIR/<split>/<id>_label.png   (render_height, render_width) uint8 labels of the left camera

The pairs are the renders (the robot's 512x256 camera) area-downsampled to the network input
(256x128): exactly what :meth:`hetnav.perception.depth.DepthModel.predict` feeds the net for
a camera image. Ground truth stays at the camera's size and is for evaluation only: training
never reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import CameraConfig, DepthDataConfig
from hetnav.errors import UsageError
from hetnav.perception.datasets import (
    SPLITS,
    DatasetKind,
    _rng,
    _world_for,
    build,
    read_manifest,
    read_png,
    render_scenes,
    write_pngs,
)

__all__ = [
    "FORMAT",
    "GROUPS",
    "STEREO",
    "StereoSplit",
    "area_downsample",
    "build_stereo",
    "camera_of",
    "group_counts",
    "load_stereo",
    "read_stereo_manifest",
    "render_pairs",
]

FORMAT = "hetnav-stereo-dataset"
FORMAT_VERSION = 1
#: the paper's three groups of scenes, in this order
GROUPS = ("corridor", "people", "chairs")
#: world ``j`` of group ``g`` is world ``GROUP_WORLD_BLOCK * g + j`` of its split
GROUP_WORLD_BLOCK = 30_000
_GROUP_WORLDS: dict[str, tuple[tuple[str, ...], tuple[float, ...] | None]] = {
    "corridor": (("corridor",), None),
    "people": (("office", "corridor", "hall"), (0.4, 0.3, 0.3)),
    "chairs": (("office",), None),
}
_RNG_PURPOSE = 12  # stream of the views, distinct from the segmentation set's


def camera_of(cfg: DepthDataConfig) -> CameraConfig:
    """The camera the pairs are rendered with (the robot's, with the data set's baseline)."""
    return CameraConfig(
        width=cfg.render_width, height=cfg.render_height, stereo_baseline_m=cfg.baseline_m
    )


def group_counts(cfg: DepthDataConfig, split: str) -> dict[str, int]:
    """Pairs of each group in ``split``: the configured ones in train, the train split's
    proportions elsewhere (rounded, the remainder to corridor)."""
    train = {"corridor": cfg.n_corridor, "people": cfg.n_people, "chairs": cfg.n_chairs}
    if split == "train":
        return train
    n = int(getattr(cfg, f"n_{split}"))
    total = max(cfg.n_train, 1)
    out = {g: round(n * train[g] / total) for g in GROUPS[1:]}
    out["corridor"] = n - sum(out.values())
    return {g: out[g] for g in GROUPS}


def _tasks(cfg: DepthDataConfig, split: str, root: str) -> list[tuple]:
    tasks = []
    for gi, (group, n) in enumerate(group_counts(cfg, split).items()):
        ppw = cfg.pairs_per_world
        for j in range(math.ceil(n / ppw)):
            tasks.append(
                (cfg, split, group, GROUP_WORLD_BLOCK * gi + j, min(ppw, n - j * ppw), root)
            )
    return tasks


def area_downsample(img: np.ndarray, factor: int) -> np.ndarray:
    """Mean of ``factor x factor`` blocks of ``img (H, W[, C]) uint8``, rounded half to even
    (the same as ``cv2.resize(..., INTER_AREA)`` for an integer factor, up to its rounding).

    Exact integer arithmetic: the block sums in uint16 (``factor`` at most 16), then the
    quotient by ``factor**2`` rounded half to even, which is what ``np.rint`` of the float
    mean gives (a float32 mean of such sums is exact for power-of-two factors, and never
    within rounding of a half otherwise), at a fifth of the float route's time."""
    if factor == 1:
        return np.ascontiguousarray(img)
    if not 1 < factor <= 16:
        raise ValueError(f"factor must be 1..16, got {factor}")
    h, w = img.shape[0] // factor, img.shape[1] // factor
    a = img[: h * factor, : w * factor]
    s = np.zeros((h, w, *img.shape[2:]), np.uint16)
    for i in range(factor):
        for j in range(factor):
            s += a[i::factor, j::factor]
    n = factor * factor
    q, r = np.divmod(s, n)
    q += (2 * r > n) | ((2 * r == n) & (q % 2 == 1))
    return q.astype(np.uint8)


def render_pairs(
    cfg: DepthDataConfig, split: str, group: str, k: int, n: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]]:
    """Render ``n`` pairs of world ``k`` of ``split`` for ``group``.

    Returns tuples ``(left, right (h, w, 3) uint8 at the input size, depth (H, W) float32
    metres, labels (H, W) uint8 at the render size, meta)``.
    """
    kinds, p = _GROUP_WORLDS[group]
    spec = _world_for(cfg, split, k, kinds, p)
    obstacle_kinds = ("person",) if group == "people" else ("chair",) if group == "chairs" else None
    added = (0, cfg.max_added_obstacles) if obstacle_kinds is None else (1, 3)
    extra = {} if obstacle_kinds is None else {"kinds": obstacle_kinds}
    views = render_scenes(
        spec,
        camera_of(cfg),
        n,
        _rng(cfg, split, k, _RNG_PURPOSE),
        ood=split == "ood",
        added=added,
        stereo=True,
        **extra,
    )
    f = cfg.render_width // cfg.input_width
    return [
        (
            area_downsample(pair.left.rgb, f),
            area_downsample(pair.right.rgb, f),
            pair.left.depth,
            pair.left.labels,
            {"group": group, **meta},
        )
        for pair, meta in views
    ]


def _render_and_write(task: tuple) -> list[dict[str, Any]]:
    cfg, split, group, k, n, root = task
    records = []
    for left, right, depth, labels, meta in render_pairs(cfg, split, group, k, n):
        sid = f"{k:05d}_{meta['image']}"
        mm = np.clip(np.rint(np.asarray(depth, np.float64) * 1000.0), 0, 65535).astype(np.uint16)
        images = {
            "left": left[:, :, ::-1],
            "right": right[:, :, ::-1],
            "depth": mm,
            "label": labels,
        }
        records.append(
            {"id": f"{split}/{sid}", **write_pngs(Path(root), split, sid, images), **meta}
        )
    return records


def _extra(cfg: DepthDataConfig) -> dict[str, Any]:
    cam = camera_of(cfg)
    fx = float(cam.intrinsics.K[0, 0])
    return {
        "camera": {
            "hfov_deg": cam.hfov_deg,
            "baseline_m": cfg.baseline_m,
            "focal_px_render": fx,
            "focal_px_input": fx * cfg.input_width / cfg.render_width,
            "render_size": [cfg.render_width, cfg.render_height],
            "input_size": [cfg.input_width, cfg.input_height],
        },
        "groups": {s: group_counts(cfg, s) for s in SPLITS},
    }


STEREO = DatasetKind(
    format=FORMAT,
    version=FORMAT_VERSION,
    splits=SPLITS,
    count=lambda cfg, split: cfg.n_train if split == "train" else int(getattr(cfg, f"n_{split}")),
    tasks=_tasks,
    worker=_render_and_write,
    command="hetnav data stereo",
    extra=_extra,
)


def build_stereo(
    out: str | Path,
    cfg: DepthDataConfig | None = None,
    *,
    splits=SPLITS,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Render the stereo data set into folder ``out`` (see :func:`hetnav.perception.datasets.
    build`); returns its manifest."""
    return build(
        out, cfg or DepthDataConfig(), STEREO, splits=splits, workers=workers, progress=progress
    )


def read_stereo_manifest(root: str | Path) -> dict[str, Any]:
    return read_manifest(root, STEREO)


@dataclass(frozen=True)
class StereoSplit:
    """One split in memory.

    left, right : (N, h, w, 3) ndarray of uint8, the pairs at the input size
    depth : (N, H, W) ndarray of float32 metres at the render size (0 = nothing), or None
    labels : (N, H, W) ndarray of uint8 at the render size, or None
    ids, groups : per pair
    """

    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray | None
    labels: np.ndarray | None
    ids: tuple[str, ...]
    groups: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.left.shape[0])


def load_stereo(
    root: str | Path,
    split: str,
    *,
    truth: bool = False,
    limit: int | None = None,
    verify: bool = True,
    progress: bool = False,
) -> StereoSplit:
    """Read ``split`` of the stereo data set in ``root``; ground truth (depth, labels) only
    with ``truth`` (training never asks for it). Missing or altered files raise
    :class:`~hetnav.errors.UsageError` naming the file."""
    import cv2
    from tqdm import tqdm

    m = read_stereo_manifest(root)
    if split not in m["splits"]:
        raise UsageError(f"{Path(root) / 'manifest.json'}: has no split {split!r}")
    recs = m["splits"][split][:limit]
    cfg = m["config"]
    n, h, w = len(recs), cfg["input_height"], cfg["input_width"]
    H, W = cfg["render_height"], cfg["render_width"]
    left = np.empty((n, h, w, 3), np.uint8)
    right = np.empty((n, h, w, 3), np.uint8)
    depth = np.empty((n, H, W), np.float32) if truth else None
    labels = np.empty((n, H, W), np.uint8) if truth else None
    for i, r in enumerate(tqdm(recs, desc=f"load {split}", disable=not progress)):
        left[i] = read_png(root, r, "left", cv2.IMREAD_COLOR, verify)[:, :, ::-1]
        right[i] = read_png(root, r, "right", cv2.IMREAD_COLOR, verify)[:, :, ::-1]
        if depth is not None and labels is not None:
            mm = read_png(root, r, "depth", cv2.IMREAD_UNCHANGED, verify)
            depth[i] = mm.astype(np.float32) / 1000.0
            labels[i] = read_png(root, r, "label", cv2.IMREAD_GRAYSCALE, verify)
    return StereoSplit(
        left,
        right,
        depth,
        labels,
        tuple(r["id"] for r in recs),
        tuple(r.get("group", "") for r in recs),
    )
