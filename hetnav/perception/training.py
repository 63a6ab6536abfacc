"""What the training loops of the perception models share: seeded generators, the
learning-rate schedule, colour jitter, bfloat16 detection, resumable checkpoints written
atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from hetnav.errors import UsageError
from hetnav.fileio import atomic_path

__all__ = [
    "EpochSampler",
    "WeightedSampler",
    "atomic_save",
    "bf16_supported",
    "colour_jitter",
    "gen",
    "lr_factor",
    "resume_state",
    "save_state",
]


def gen(*key: int) -> np.random.Generator:
    """A generator seeded by the integers ``key`` (seed, stage, purpose, step ...)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(list(key))))


class EpochSampler:
    """Deterministic mini-batches over ``n`` samples: each epoch a permutation seeded by
    ``(seed, key, 0, epoch)``; :meth:`indices` of ``step`` depends on nothing else."""

    def __init__(self, n: int, batch_size: int, seed: int, key: int) -> None:
        self.n, self.batch_size, self.seed, self.key = n, batch_size, seed, key
        self.per_epoch = max(n // batch_size, 1)
        self._perm: tuple[int, np.ndarray] | None = None

    def indices(self, step: int) -> np.ndarray:
        """The ``batch_size`` sample indices of ``step`` (wrapping within the epoch)."""
        epoch, pos = divmod(step, self.per_epoch)
        if self._perm is None or self._perm[0] != epoch:
            self._perm = (epoch, gen(self.seed, self.key, 0, epoch).permutation(self.n))
        order = self._perm[1]
        b = self.batch_size
        return order[(pos * b + np.arange(b)) % self.n]


class WeightedSampler:
    """Deterministic mini-batches drawn with replacement, sample ``i`` with probability
    proportional to ``weights[i]``; :meth:`indices` of ``step`` is seeded by ``(seed, key, 0,
    step)`` and depends on nothing else (so a resumed run draws what an unbroken one does)."""

    def __init__(self, weights: np.ndarray, batch_size: int, seed: int, key: int) -> None:
        w = np.asarray(weights, np.float64)
        if w.ndim != 1 or len(w) == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights: a non-empty 1-D array of finite values >= 0")
        if not w.sum() > 0:
            raise ValueError("weights: at least one must be above 0")
        self.p = w / w.sum()
        self.batch_size, self.seed, self.key = batch_size, seed, key

    def indices(self, step: int) -> np.ndarray:
        """The ``batch_size`` sample indices of ``step``."""
        return gen(self.seed, self.key, 0, step).choice(len(self.p), self.batch_size, p=self.p)


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 convolutions natively (oneDNN with AVX-512 BF16/AMX)."""
    try:
        return bool(torch.backends.mkldnn.is_available()) and bool(
            torch.ops.mkldnn._is_mkldnn_bf16_supported()
        )
    except (AttributeError, RuntimeError):  # pragma: no cover - older or unusual builds
        return False


def lr_factor(step: int, warmup_steps: int, steps: int) -> float:
    """Linear warm-up from 0.1 over ``warmup_steps``, then cosine decay to 0.01."""
    if step < warmup_steps:
        return 0.1 + 0.9 * step / max(warmup_steps, 1)
    t = (step - warmup_steps) / max(steps - warmup_steps, 1)
    return 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(t, 1.0)))


def colour_jitter(imgs: list[np.ndarray], rng: np.random.Generator, j: float) -> list[np.ndarray]:
    """Images in [0, 1] with one random contrast, brightness and per-channel gain (spread
    ``j``) applied to all of them alike."""
    if j <= 0:
        return imgs
    contrast = rng.uniform(1 - j, 1 + j)
    bright = rng.uniform(1 - j, 1 + j)
    gain = rng.uniform(1 - j / 2, 1 + j / 2, size=3).astype(np.float32)
    out = []
    for img in imgs:
        m = img.mean()
        out.append(np.clip(((img - m) * contrast + m) * bright * gain, 0.0, 1.0))
    return out


def atomic_save(obj: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def save_state(
    path: Path,
    model: nn.Module,
    opt: torch.optim.Optimizer,
    step: int,
    elapsed_s: float,
    log: list,
    options: dict[str, Any],
) -> None:
    """Write a resumable checkpoint (weights, optimiser, step, loss log, options)."""
    atomic_save(
        {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "step": step,
            "elapsed_s": elapsed_s,
            "log": log,
            "options": json.loads(json.dumps(options)),
        },
        path,
    )


def resume_state(
    path: Path,
    model: nn.Module,
    opt: torch.optim.Optimizer,
    options: dict[str, Any],
    resume: bool,
) -> tuple[int, float, list]:
    """``(step, elapsed_s, log)`` of the checkpoint at ``path`` loaded into ``model`` and
    ``opt`` with ``resume``, else ``(0, 0.0, [])``; a checkpoint of other options, or one
    there without ``resume``, is a :class:`UsageError`."""
    if resume and path.is_file():
        ck = torch.load(path, map_location="cpu", weights_only=True)
        if ck.get("options") != json.loads(json.dumps(options)):
            raise UsageError(
                f"{path}: was written with other training options or data; "
                "resume with the same ones or use another --out"
            )
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        return int(ck["step"]), float(ck["elapsed_s"]), list(ck["log"])
    if path.exists() and not resume:
        raise UsageError(f"{path}: a checkpoint is already there; pass --resume or another --out")
    return 0, 0.0, []
