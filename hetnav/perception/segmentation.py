"""Semantic segmentation of camera images into road, wall and obstacle, then obstacle
instances (the paper's Step 1).

:class:`Segmenter` wraps the trained FasterSeg-shaped student: RGB ``(H, W, 3) uint8`` in,
:class:`~hetnav.types.Segmentation` (labels and per-class probabilities) out, numpy only.
:func:`obstacle_instances` filters the obstacle mask morphologically (opening, then closing:
the paper's Fig. 3d-e) and labels its connected components as
:class:`~hetnav.types.ObstacleInstance` objects with masks and bounding boxes.

Inference is deterministic: eval mode, batch norm folded into the convolutions, no random
operation, and the same input gives the same output bit for bit (for a fixed number of torch
threads). Inputs are never modified.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import SegPostConfig
from hetnav.types import Label, ObstacleInstance, Segmentation

__all__ = [
    "DEFAULT_WEIGHTS",
    "Segmenter",
    "default_weights_path",
    "obstacle_instances",
    "split_by_colour",
]

#: the shipped student, inside the package
DEFAULT_WEIGHTS = "assets/seg/fasterseg_student.pt"
_STRIDE = 32


def default_weights_path() -> Path:
    """Path of the shipped student weights (``hetnav/assets/seg/fasterseg_student.pt``)."""
    return Path(str(resources.files("hetnav").joinpath(DEFAULT_WEIGHTS)))


class Segmenter:
    """The segmentation net, ready for inference.

    Parameters
    ----------
    checkpoint : a weights file's contents (:func:`hetnav.perception.model_io.load_checkpoint`)
    source : where it came from, for error messages
    fuse : fold batch norm into the convolutions (faster, same outputs to rounding)
    """

    def __init__(self, checkpoint: dict[str, Any], source: str = "weights", *, fuse: bool = True):
        import torch

        from hetnav.perception.model_io import check_seg_meta, model_from_checkpoint
        from hetnav.perception.nets import fuse_batchnorm

        check_seg_meta(checkpoint, source)
        self.checkpoint_meta = {k: v for k, v in checkpoint.items() if k != "state_dict"}
        self.classes: tuple[str, ...] = tuple(checkpoint["model_config"]["classes"])
        self.label_values: tuple[int, ...] = tuple(
            int(v) for v in checkpoint.get("label_values", range(len(self.classes)))
        )
        self.input_size: tuple[int, int] = tuple(int(v) for v in checkpoint["input_size"])  # type: ignore[assignment]
        norm = checkpoint["normalisation"]
        self._mean_t = torch.tensor(norm["mean"], dtype=torch.float32) * 255.0
        self._inv_std_t = 1.0 / (torch.tensor(norm["std"], dtype=torch.float32) * 255.0)
        self.model = model_from_checkpoint(checkpoint, source)
        if fuse:
            fuse_batchnorm(self.model)
        self.model.to(memory_format=torch.channels_last)
        self._lut = np.asarray(self.label_values, dtype=np.uint8)
        self.source = source

    @classmethod
    def load(cls, path: str | Path | None = None, *, fuse: bool = True) -> Segmenter:
        """Load weights from ``path`` (default: the shipped student). A missing or corrupt
        file raises :class:`~hetnav.errors.ModelError` naming it."""
        from hetnav.perception.model_io import load_checkpoint

        p = Path(path) if path is not None else default_weights_path()
        return cls(load_checkpoint(p), str(p), fuse=fuse)

    # -- inference ----------------------------------------------------------------------------
    def _logits(self, rgb: np.ndarray):
        """Class scores as a ``(N, H, W, C)`` float32 torch view (channels-last memory)."""
        import torch
        import torch.nn.functional as F

        x = _check_batch(rgb)
        _, h, w, _ = x.shape
        ph, pw = -h % _STRIDE, -w % _STRIDE
        t = (torch.from_numpy(x).to(torch.float32) - self._mean_t) * self._inv_std_t
        t = t.permute(0, 3, 1, 2)  # NCHW shape on channels-last memory, no copy
        if ph or pw:
            t = F.pad(t, (0, pw, 0, ph), mode="replicate")
        t = t.contiguous(memory_format=torch.channels_last)
        out = self.model(t)["main"][:, :, :h, :w]
        return out.permute(0, 2, 3, 1)

    def logits(self, rgb: np.ndarray) -> np.ndarray:
        """Raw class scores ``(N, H, W, C) float32`` of images ``rgb (N, H, W, 3) uint8``."""
        import torch

        with torch.inference_mode():
            return np.ascontiguousarray(self._logits(rgb).numpy())

    def predict_batch(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Labels ``(N, H, W) uint8`` and probabilities ``(N, H, W, C) float32`` of
        ``rgb (N, H, W, 3) uint8``."""
        import torch

        with torch.inference_mode():
            z = self._logits(rgb).contiguous()
            top, idx = torch.max(z, dim=-1, keepdim=True)
            e = torch.exp(z - top)
            probs = (e / e.sum(dim=-1, keepdim=True)).numpy()
            return self._lut[idx[..., 0].numpy()], probs

    def __call__(self, rgb: np.ndarray) -> Segmentation:
        """Segment one image ``rgb (H, W, 3) uint8`` (any size; multiples of 32 are fastest,
        the net was trained at ``input_size``)."""
        img = np.asarray(rgb)
        if img.ndim != 3:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got shape {img.shape}")
        labels, probs = self.predict_batch(img[None])
        return Segmentation(labels[0], probs[0], self.classes, self.label_values)

    def obstacle_probability(self, seg: Segmentation) -> np.ndarray:
        """``(H, W) float32`` probability of the obstacle class in ``seg``."""
        return seg.probs[..., self.label_values.index(int(Label.OBSTACLE))]


def _check_batch(rgb: np.ndarray) -> np.ndarray:
    x = np.asarray(rgb)
    if x.ndim != 4 or x.shape[-1] != 3 or x.dtype != np.uint8:
        raise ValueError(f"rgb must be (N, H, W, 3) uint8, got {x.dtype} {x.shape}")
    if x.shape[1] < 1 or x.shape[2] < 1:
        raise ValueError(f"rgb must not be empty, got shape {x.shape}")
    return x


#: ``split_by_colour``: chromaticity step between neighbouring pixels that parts two objects
SPLIT_CHROMA = 0.05
#: ... pixels darker than this (mean of R, G, B in [0, 1]) have no reliable chromaticity
SPLIT_MIN_BRIGHTNESS = 0.08


def split_by_colour(
    instances: list[ObstacleInstance],
    rgb: np.ndarray,
    min_area_px: int,
    threshold: float = SPLIT_CHROMA,
) -> list[ObstacleInstance]:
    """Split each instance where its colour changes: where obstacles touch in the image, the
    connected components of the obstacle class merge them (a chair before a table, a box
    before a crate), and one cloud, one depth scale and one footprint then stand for all.

    Colour is compared as chromaticity ``(r, g) / (r + g + b)``, which the renderer's shading
    (a light's intensity times the surface's colour) leaves unchanged, so the faces of one
    box stay together. A pixel whose chromaticity differs from its right or lower neighbour
    inside the instance by more than ``threshold`` (L1) is a boundary; the 4-connected parts
    left between boundaries become instances, boundary pixels join the part next to them,
    and parts smaller than ``min_area_px`` are dropped (the segmentation's stray pixels of
    wall and floor). Pixels darker than ``SPLIT_MIN_BRIGHTNESS`` never form boundaries. An
    object of one colour stays one instance; two touching objects of one colour stay merged.
    Largest first, like :func:`obstacle_instances`."""
    import cv2
    from scipy import ndimage

    if not instances:
        return []
    img = np.asarray(rgb)
    r, g, b = (img[..., c].astype(np.float32) for c in range(3))
    total = r + g + b
    inv = 1.0 / np.maximum(total, 1.0)
    cr, cg = r * inv, g * inv
    lit = total >= 3.0 * 255.0 * SPLIT_MIN_BRIGHTNESS
    step_x = (np.abs(cr[:, 1:] - cr[:, :-1]) + np.abs(cg[:, 1:] - cg[:, :-1])) > threshold
    step_y = (np.abs(cr[1:] - cr[:-1]) + np.abs(cg[1:] - cg[:-1])) > threshold
    step_x &= lit[:, 1:] & lit[:, :-1]
    step_y &= lit[1:] & lit[:-1]
    edge = np.zeros(total.shape, dtype=bool)
    edge[:, :-1] |= step_x
    edge[:, 1:] |= step_x
    edge[:-1] |= step_y
    edge[1:] |= step_y
    owner = np.full(total.shape, -1, dtype=np.int32)
    for k, inst in enumerate(instances):
        owner[inst.mask] = k
    union = owner >= 0
    # the instances are apart, so no 4-connected part of their union crosses from one to another
    n, comp = cv2.connectedComponents((union & ~edge).astype(np.uint8), connectivity=4)
    k3 = np.ones((3, 3), np.uint8)
    for _ in range(3):  # boundary pixels join the part next to them
        grown = cv2.dilate(comp.astype(np.float32), k3).astype(np.int32)
        fill = union & (comp == 0)
        comp[fill] = grown[fill]
    area = np.bincount(comp.ravel(), minlength=n)
    boxes = ndimage.find_objects(comp, max_label=n - 1)  # part i at boxes[i - 1]
    part_owner = np.full(n, -1, dtype=np.int64)
    for i, sl in enumerate(boxes, start=1):
        if sl is not None and area[i] >= min_area_px:
            sub = owner[sl][comp[sl] == i]
            part_owner[i] = sub[0]
    out: list[ObstacleInstance] = []
    for k, inst in enumerate(instances):
        parts = np.flatnonzero(part_owner == k)
        if len(parts) <= 1:  # one colour: the instance as it was
            out.append(inst)
            continue
        for i in parts:
            sl = boxes[i - 1]
            m = np.zeros(union.shape, dtype=bool)
            m[sl] = comp[sl] == i
            box = (sl[0].start, sl[1].start, sl[0].stop, sl[1].stop)
            out.append(ObstacleInstance(m, box, int(area[i]), inst.score))
    out.sort(key=lambda o: -o.area_px)
    return out


def obstacle_instances(
    labels: np.ndarray,
    config: SegPostConfig | None = None,
    *,
    obstacle_prob: np.ndarray | None = None,
    obstacle_value: int = int(Label.OBSTACLE),
) -> list[ObstacleInstance]:
    """Obstacle instances of a label image.

    Parameters
    ----------
    labels : (H, W) ndarray of uint8, label values (e.g. :attr:`Segmentation.labels`)
    config : morphology and minimum size (:class:`~hetnav.config.SegPostConfig`)
    obstacle_prob : (H, W) ndarray of float, optional; each instance's ``score`` is its mean
    obstacle_value : the label value of obstacle pixels

    Returns
    -------
    instances : list of ObstacleInstance, largest first (ties in raster order of the
        component's first pixel)
    """
    import cv2

    cfg = config or SegPostConfig()
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError(f"labels must be (H, W), got shape {lab.shape}")
    mask = (lab == obstacle_value).astype(np.uint8)
    if cfg.open_px > 1:
        k = np.ones((cfg.open_px, cfg.open_px), np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    if cfg.close_px > 1:
        k = np.ones((cfg.close_px, cfg.close_px), np.uint8)
        # pad so that the closing does not erode objects touching the image border
        p = cfg.close_px
        padded = cv2.copyMakeBorder(mask, p, p, p, p, cv2.BORDER_REPLICATE)
        mask = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, k)[p:-p, p:-p]
    n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=cfg.connectivity)
    out: list[ObstacleInstance] = []
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if area < cfg.min_area_px:
            continue
        x, y = int(stats[i, cv2.CC_STAT_LEFT]), int(stats[i, cv2.CC_STAT_TOP])
        w, h = int(stats[i, cv2.CC_STAT_WIDTH]), int(stats[i, cv2.CC_STAT_HEIGHT])
        m = comp == i
        score = float(np.mean(obstacle_prob[m])) if obstacle_prob is not None else 1.0
        out.append(ObstacleInstance(m, (y, x, y + h, x + w), area, score))
    out.sort(key=lambda o: -o.area_px)  # stable: equal areas keep cv2's raster order
    return out
