"""A depth source for fusion that needs no net: ground truth corrupted the way monocular
depth is (errors growing with distance), per :class:`~hetnav.config.DepthNoiseConfig`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hetnav.config import DepthNoiseConfig

__all__ = ["DepthNoiseModel"]


@dataclass(frozen=True)
class DepthNoiseModel:
    """``apply`` corrupts a ground-truth depth image; ``sigma_m`` is its range sigma."""

    config: DepthNoiseConfig = DepthNoiseConfig()

    def rel_sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        c = self.config
        return c.rel_sigma_0 + c.rel_sigma_per_m * np.asarray(z)

    def sigma_m(self, z: float) -> float:
        """Standard deviation [m] of an object's range at depth ``z`` [m]."""
        return float(self.rel_sigma(z) * z)

    def apply(
        self, depth: np.ndarray, instances: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Noisy copy of ``depth (H, W) float32``; each instance of ``instances (H, W)``
        (values >= 0) gets one scale error, and every pixel its own relative noise."""
        d = np.asarray(depth, dtype=np.float64)
        out = d.copy()
        inst = np.asarray(instances)
        valid = d > 0
        scale = np.ones_like(d)
        ids = np.unique(inst[valid & (inst >= 0)])
        draws = rng.standard_normal(len(ids))
        for k, i in enumerate(ids):
            m = valid & (inst == i)
            z = float(np.median(d[m]))
            scale[m] = 1.0 + float(self.rel_sigma(z)) * draws[k]
        pix = rng.standard_normal(d.shape) * self.config.pixel_rel_sigma
        out = np.where(valid, d * np.maximum(scale + pix, 0.05), 0.0)
        return out.astype(np.float32)

    @classmethod
    def from_error_bins(
        cls, bins: Sequence[dict], *, pixel_rel_sigma: float = 0.01
    ) -> DepthNoiseModel:
        """Fit ``rel_sigma(z) = a + b z`` to a measured error curve: ``bins`` as the depth
        evaluation writes them (``lo_m``, ``hi_m``, ``mae_m``), mean absolute error of a
        Gaussian being ``sigma * sqrt(2 / pi)``."""
        z = np.array([(b["lo_m"] + b["hi_m"]) / 2 for b in bins], dtype=np.float64)
        rel = np.array([b["mae_m"] for b in bins], dtype=np.float64) / np.sqrt(2 / np.pi) / z
        A = np.stack([np.ones_like(z), z], axis=-1)
        (a, b), *_ = np.linalg.lstsq(A, rel, rcond=None)
        return cls(DepthNoiseConfig(max(float(a), 0.0), max(float(b), 0.0), pixel_rel_sigma))
