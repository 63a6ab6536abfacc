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

__all__ = ["DEFAULT_WEIGHTS", "Segmenter", "default_weights_path", "obstacle_instances"]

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
