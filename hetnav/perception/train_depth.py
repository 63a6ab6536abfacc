"""Self-supervised training of the depth model from stereo pairs (``hetnav train depth``).

Monodepth's recipe (Godard et al. 2017): the net sees the left image only and predicts left
and right disparities at four scales; the loss (:mod:`hetnav.perception.depth_losses`)
reconstructs each view from the other one. With ``depth_hints`` (off by default) it also
offers each pixel the answer of a semi-global matcher run on the same pair
(:mod:`hetnav.perception.depth_hints`, Watson et al. 2019), used only where that answer
explains the pair better: the net then learns the large disparities of walls within a metre,
which the photometric loss alone does not find from its small starting disparity, but
offered everywhere it left the untextured obstacles worse; ``hint_near_m`` offers them near
the camera only, and the shipped weights are the default run fine-tuned that way
(``init``; ``assets/depth/MODEL_CARD.md``).
Ground-truth depth is never loaded here: the data
is read with :func:`~hetnav.perception.stereo_data.load_stereo` without ``truth``. Only after
training does :func:`hetnav.perception.depth.calibrate` fit the disparity-to-depth conversion
(paper Eq. 4) against the ground truth of the validation split, a calibration of the output,
not a training signal.

Everything is seeded from :attr:`DepthTrainConfig.seed`: ``torch.manual_seed`` for the
weights; the data order (a permutation per epoch) and each pair's augmentation (Godard's flip:
mirror both images and swap them; colour jitter alike on both) are drawn from generators keyed
by ``(seed, purpose, step)``, so a run resumed from a checkpoint sees exactly the batches of an
uninterrupted one.

The run folder holds ``depth_last.pt`` (resumable checkpoint), ``depth.pt`` (the final,
calibrated weights, see :mod:`hetnav.perception.depth`), ``depth_log.csv`` and
``options.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hetnav.config import DepthModelConfig, DepthTrainConfig
from hetnav.errors import UsageError
from hetnav.perception.depth_hints import hint_bound
from hetnav.perception.depth_losses import monodepth_loss
from hetnav.perception.model_io import MEAN, STD, count_macs, count_params
from hetnav.perception.nets import MonodepthNet
from hetnav.perception.training import (
    EpochSampler,
    WeightedSampler,
    bf16_supported,
    colour_jitter,
    gen,
    lr_factor,
    resume_state,
    save_state,
)

__all__ = ["DepthTrainData", "DepthTrainSummary", "build_net", "train_depth"]

_KEY = 3  # generator key of the depth training (the segmentation stages use 1 and 2)
_DISTIL_KEY = 4  # and of its distillation stage
_FINETUNE_KEY = 5  # and of stage 1 fine-tuning given weights (``init``)
VAL_PAIRS = 48
_LOG_PARTS = ("total", "appearance", "smooth", "lr", "hint")


def build_net(cfg) -> MonodepthNet:
    """A freshly initialised :class:`MonodepthNet` of a :class:`DepthModelConfig`."""
    return MonodepthNet(cfg.encoder, cfg.decoder, cfg.max_disparity)


@dataclass(frozen=True)
class DepthTrainData:
    """Stereo pairs in memory, at the net's input size (no ground truth).

    left, right : (N, h, w, 3) ndarray of uint8, the train split
    val_left, val_right : (M, h, w, 3) the first pairs of the val split
    camera : the manifest's camera record (focal length, baseline, sizes)
    """

    left: np.ndarray
    right: np.ndarray
    val_left: np.ndarray
    val_right: np.ndarray
    camera: dict[str, Any]
    manifest_sha256: str
    data_config: dict[str, Any]

    @property
    def input_size(self) -> tuple[int, int]:
        return (int(self.left.shape[2]), int(self.left.shape[1]))

    @classmethod
    def load(cls, root: str | Path, progress: bool = True) -> DepthTrainData:
        from hetnav.perception.datasets import manifest_hash
        from hetnav.perception.stereo_data import load_stereo, read_stereo_manifest

        m = read_stereo_manifest(root)
        train = load_stereo(root, "train", progress=progress)
        if len(train) == 0:
            raise UsageError(f"{root}: the train split is empty")
        if "val" in m["splits"]:
            val = load_stereo(root, "val", limit=VAL_PAIRS, progress=progress)
            vl, vr = val.left, val.right
        else:
            vl, vr = train.left[:0], train.right[:0]
        return cls(train.left, train.right, vl, vr, m["camera"], manifest_hash(root), m["config"])


def _to_tensor(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2)))


class _Batches:
    """Deterministic batches: ``batch(step)`` depends only on the seed and ``step``; returns
    the net's normalised input and the pair in [0, 1], ``(N, 3, h, w)`` each, then the hints
    and the obstacle regions, ``(N, 2, h, w)`` each or None. ``weights``: draw the pairs by
    them (:class:`~hetnav.perception.training.WeightedSampler`) instead of once per epoch."""

    def __init__(
        self,
        data: DepthTrainData,
        cfg: DepthTrainConfig,
        hints: np.ndarray | None = None,
        key: int = _KEY,
        weights: np.ndarray | None = None,
        regions: np.ndarray | None = None,
    ) -> None:
        self.data = data
        self.cfg = cfg
        self.hints = hints
        self.regions = regions
        self.key = key
        self.sampler: EpochSampler | WeightedSampler = (
            EpochSampler(len(data.left), cfg.batch_size, cfg.seed, key)
            if weights is None
            else WeightedSampler(weights, cfg.batch_size, cfg.seed, key)
        )

    def batch(
        self, step: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """The net's input, the pair, its hints and its obstacle regions
        (:func:`obstacle_regions`), each of the last two None where the batches have none."""
        cfg = self.cfg
        b = cfg.batch_size
        idx = self.sampler.indices(step)
        rng = gen(cfg.seed, self.key, 1, step)
        _, h, w, _ = self.data.left.shape
        ls = np.empty((b, h, w, 3), np.float32)
        rs = np.empty((b, h, w, 3), np.float32)
        hs = np.empty((b, 2, h, w), np.float32) if self.hints is not None else None
        regs = np.empty((b, 2, h, w), bool) if self.regions is not None else None
        for i, k in enumerate(idx):
            left = self.data.left[k].astype(np.float32) / 255.0
            right = self.data.right[k].astype(np.float32) / 255.0
            flip = cfg.hflip and rng.random() < 0.5
            if flip:  # the mirrored right view is a left view
                left, right = right[:, ::-1], left[:, ::-1]
            ls[i], rs[i] = colour_jitter([left, right], rng, cfg.colour_jitter)
            if hs is not None and self.hints is not None:
                hs[i] = _per_view(self.hints[k], flip)
            if regs is not None and self.regions is not None:
                regs[i] = _per_view(self.regions[k], flip)
        left_t, right_t = _to_tensor(ls), _to_tensor(rs)
        hints_t = torch.from_numpy(hs) if hs is not None else None
        regions_t = torch.from_numpy(regs) if regs is not None else None
        return normalise(left_t), left_t, right_t, hints_t, regions_t


def _per_view(a: np.ndarray, flip: bool) -> np.ndarray:
    """A pair's per-view array ``(2, h, w)`` (channel 0 the left view) as the augmented pair
    sees it: with Godard's flip the views are mirrored and swapped."""
    return a[::-1, :, ::-1] if flip else a


def normalise(x01: torch.Tensor) -> torch.Tensor:
    """The net's input from RGB ``(N, 3, h, w)`` in [0, 1] (the segmentation nets' scaling)."""
    mean = torch.tensor(MEAN, dtype=x01.dtype).view(1, 3, 1, 1)
    std = torch.tensor(STD, dtype=x01.dtype).view(1, 3, 1, 1)
    return (x01 - mean) / std


def _loss(model, x, left, right, cfg: DepthTrainConfig, bf16: bool, hints=None, regions=None):
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        disps = model(x.contiguous(memory_format=torch.channels_last))
    return monodepth_loss(
        [d.float() for d in disps[: cfg.scales]],
        left,
        right,
        ssim_weight=cfg.ssim_weight,
        smooth_weight=cfg.smooth_weight,
        lr_weight=cfg.lr_weight,
        full_res=cfg.full_res,
        hints=hints,
        hint_weight=cfg.hint_weight,
        hint_forced_from=hint_bound(cfg.model.max_disparity) if cfg.hint_beyond_cap else None,
        hint_tie=cfg.hint_tie,
        hint_tie_nearer=cfg.hint_tie_nearer,
        regions=regions,
        region_smooth_weight=cfg.region_smooth_weight,
    )


def obstacle_regions(left: np.ndarray, right: np.ndarray, progress: bool = False) -> np.ndarray:
    """Where the shipped segmentation net sees an obstacle in both views of every pair
    ``left``, ``right (N, h, w, 3) uint8``, at their own size: ``(N, 2, h, w) bool``,
    channel 0 the left view, 1 the right one. The net's own labels, never the data's."""
    from tqdm import tqdm

    from hetnav.perception.segmentation import Segmenter
    from hetnav.types import Label

    seg = Segmenter.load()
    n = len(left)
    out = np.empty((n, 2) + left.shape[1:3], bool)
    for i in tqdm(range(0, n, 16), desc="obstacle regions", disable=not progress):
        for c, views in enumerate((left, right)):
            labels, _ = seg.predict_batch(views[i : i + 16])
            out[i : i + 16, c] = labels == int(Label.OBSTACLE)
    return out


def validate(model, data: DepthTrainData, cfg: DepthTrainConfig) -> dict[str, float]:
    """The loss and its parts on the validation pairs (no augmentation, no depth)."""
    if len(data.val_left) == 0:
        return {}
    was = model.training
    model.eval()
    sums: dict[str, float] = {}
    n = 0
    with torch.inference_mode():
        for i in range(0, len(data.val_left), 8):
            left = _to_tensor(data.val_left[i : i + 8].astype(np.float32) / 255.0)
            right = _to_tensor(data.val_right[i : i + 8].astype(np.float32) / 255.0)
            _, parts = _loss(model, normalise(left), left, right, cfg, False)
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v * len(left)
            n += len(left)
    model.train(was)
    return {f"val_{k}": v / n for k, v in sums.items()}


@dataclass
class DepthTrainSummary:
    params: int
    macs_256x128: int
    steps: int
    time_s: float
    final_loss: float
    val: dict[str, float] = field(default_factory=dict)
    weights: str = ""
    load_avg: tuple[float, float] = (0.0, 0.0)
    bf16: bool = False
    calibration: dict[str, Any] = field(default_factory=dict)
    distil: dict[str, Any] = field(default_factory=dict)
    #: stage 1's weights: written by this run, or (``init``) the ones it started from
    stereo_weights: str = ""
    init: bool = False
    #: stage 1 fine-tuned given weights: the record of them (``_start_weights``)
    fine_tuned: dict[str, Any] | None = None

    def lines(self) -> list[str]:
        c = self.calibration
        prec = "bf16" if self.bf16 else "fp32"
        head = (
            f"depth: {self.params / 1e6:.2f} M params, {self.macs_256x128 / 1e9:.2f} G MACs at "
            "256x128, "
        )
        if self.init:
            out = [
                f"{head}stage 1 from {self.stereo_weights} ({self.steps} steps in "
                f"{self.time_s / 60:.1f} min when it was trained, {prec}, val loss "
                f"{self.val.get('val_total', float('nan')):.4f})"
            ]
        else:
            if self.fine_tuned:
                head += (
                    f"fine-tuned from {self.fine_tuned['file']} (sha256 "
                    f"{self.fine_tuned['sha256'][:16]}, {self.fine_tuned['steps']} steps): "
                )
            out = [
                f"{head}{self.steps} steps in {self.time_s / 60:.1f} min ({prec}, load average "
                f"{self.load_avg[0]:.1f} -> {self.load_avg[1]:.1f}), final loss "
                f"{self.final_loss:.4f}, val loss {self.val.get('val_total', float('nan')):.4f} "
                f"-> {self.stereo_weights or self.weights}"
            ]
        minutes = 0.0 if self.init else self.time_s / 60
        if self.distil:
            d = self.distil
            minutes += d["time_s"] / 60
            out.append(
                f"distilled (one pass learns the post-processed output): {d['steps']} steps in "
                f"{d['time_s'] / 60:.1f} min, final loss {d['final_loss']:.4f}, val loss "
                f"{d['val_loss']:.4f} (mean |log disparity ratio|) -> {self.weights}"
            )
        if c:
            out.append(
                f"fit (Eq. 4, val pixels within 6 m): Z = {c['b1']:.5g} / ({c['b2']:.4g} D + "
                f"{c['b3']:.4g}) + {c['b4']:.4g}, D clamped to [{c['d_min']:.4g}, "
                f"{c['d_max']:.4g}]; val abs rel: Eq. 4 {c['abs_rel_eq4']:.4f}, geometric "
                f"{c['abs_rel_geometric']:.4f} -> default conversion {c['conversion']}"
            )
        out.append(f"training time: {minutes:.1f} min")
        return out


def _options(cfg: DepthTrainConfig, data: DepthTrainData) -> dict[str, Any]:
    return {
        "train_config": dataclasses.asdict(cfg),
        "data_manifest_sha256": data.manifest_sha256,
        "data_config": data.data_config,
        "input_size": list(data.input_size),
        "camera": data.camera,
        "normalisation": {"mean": list(MEAN), "std": list(STD)},
        "torch": str(torch.__version__),
    }


def train_net(
    data: DepthTrainData,
    cfg: DepthTrainConfig,
    out: Path,
    *,
    resume: bool = False,
    progress: bool = True,
    start: dict[str, Any] | None = None,
) -> tuple[MonodepthNet, DepthTrainSummary, dict[str, Any]]:
    """Train for ``cfg.steps``, writing ``depth_last.pt`` every ``checkpoint_every`` steps
    and ``depth_log.csv`` at the end; returns the net (eval mode), the summary and the
    options. ``start``: a weights file's contents (``cfg.init``'s) to fine-tune instead of a
    fresh net; its batches are keyed apart from a fresh run's."""
    from tqdm import tqdm

    from hetnav.perception.model_io import load_state

    torch.manual_seed(cfg.seed * 1000 + _KEY)
    model = build_net(cfg.model)
    options = _options(cfg, data)
    if cfg.region_smooth_weight:
        import hashlib

        from hetnav.perception.segmentation import default_weights_path

        options["region_segmenter_sha256"] = hashlib.sha256(
            default_weights_path().read_bytes()
        ).hexdigest()
    if start is not None:
        load_state(model, start["state_dict"], cfg.init)
        options["init_sha256"] = start["sha256"]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "depth_last.pt"
    step, elapsed, log = resume_state(last, model, opt, options, resume)
    model.train()
    model.to(memory_format=torch.channels_last)
    bf16 = cfg.bf16 and bf16_supported()
    hints = weights = None
    if cfg.depth_hints and step < cfg.steps:
        from hetnav.perception.depth_hints import stereo_hints

        focal_ratio = float(data.camera["focal_px_input"]) / data.input_size[0]
        baseline_m = float(data.camera["baseline_m"])
        hints = stereo_hints(data.left, data.right, cfg.model.max_disparity, progress=progress)
        if cfg.hint_near_m > 0:
            from hetnav.perception.depth_hints import near_hints

            hints = near_hints(hints, focal_ratio, baseline_m, cfg.hint_near_m)
        if cfg.hint_beyond_cap:
            from hetnav.perception.depth_hints import beyond_cap_hints

            wide = stereo_hints(
                data.left, data.right, cfg.hint_beyond_cap, progress=progress, desc="wide hints"
            )
            hints = beyond_cap_hints(hints, wide, cfg.model.max_disparity)
            del wide
        if cfg.near_oversample:
            from hetnav.perception.depth_hints import near_shares

            shares = near_shares(hints, focal_ratio, baseline_m, cfg.near_oversample_m)
            weights = 1.0 + cfg.near_oversample * shares
            if progress:
                near = shares > 0
                tqdm.write(
                    f"near oversampling: {int(np.sum(near))} of {len(shares)} pairs have hints"
                    f" within {cfg.near_oversample_m} m; they make"
                    f" {float(np.sum(weights[near]) / np.sum(weights)):.1%} of the draws"
                    f" ({float(np.mean(near)):.1%} without oversampling)"
                )
    regions = None
    if cfg.region_smooth_weight and step < cfg.steps:
        regions = obstacle_regions(data.left, data.right, progress=progress)
    batches = _Batches(
        data,
        cfg,
        hints,
        key=_KEY if start is None else _FINETUNE_KEY,
        weights=weights,
        regions=regions,
    )
    load0 = os.getloadavg()[0]
    bar = tqdm(total=cfg.steps, initial=step, desc="train depth", unit="step", disable=not progress)
    t_start = time.perf_counter() - elapsed
    while step < cfg.steps:
        for g in opt.param_groups:
            g["lr"] = cfg.lr * lr_factor(step, cfg.warmup_steps, cfg.steps)
        x, left, right, hint, regions_t = batches.batch(step)
        loss, parts = _loss(model, x, left, right, cfg, bf16, hint, regions_t)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        log.append([step, *(round(parts[k], 6) for k in _LOG_PARTS)])
        bar.update(1)
        bar.set_postfix(loss=f"{parts['total']:.4f}")
        elapsed = time.perf_counter() - t_start
        if step % cfg.val_every == 0 and step < cfg.steps:
            v = validate(model, data, cfg)
            if v:
                bar.write(f"depth step {step}: val loss {v['val_total']:.4f}")
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            save_state(last, model, opt, step, elapsed, log, options)
    bar.close()
    val = validate(model, data, cfg)
    with open(out / "depth_log.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["step", *_LOG_PARTS])
        w.writerows(log)
    w_in, h_in = data.input_size
    summary = DepthTrainSummary(
        params=count_params(model),
        macs_256x128=count_macs(model, 256, 128),
        steps=cfg.steps,
        time_s=elapsed,
        final_loss=float(np.mean([r[1] for r in log[-50:]])) if log else float("nan"),
        val=val,
        weights=str(out / "depth.pt"),
        load_avg=(load0, os.getloadavg()[0]),
        bf16=bf16,
    )
    model.eval()
    model.to(memory_format=torch.contiguous_format)
    return model, summary, options


def distil_targets(teacher: MonodepthNet, x: torch.Tensor) -> list[torch.Tensor]:
    """What the distillation stage teaches: the ``teacher``'s left disparity of the net input
    ``x`` at every scale, with Monodepth's mirrored post-processing (the teacher also sees the
    mirrored images; :func:`~hetnav.perception.depth.blend_mirrored`), ``(N, h_s, w_s)``."""
    from hetnav.perception.depth import blend_mirrored

    n = len(x)
    with torch.no_grad():
        both = torch.cat([x, x.flip(3)]).contiguous(memory_format=torch.channels_last)
        return [blend_mirrored(d[:n, 0], d[n:, 0].flip(-1)) for d in teacher(both)]


def distil_loss(
    student: MonodepthNet, x: torch.Tensor, targets: list[torch.Tensor]
) -> torch.Tensor:
    """Mean over scales of the mean ``|log d - log target|`` of the ``student``'s left
    disparity of ``x`` (relative, like the depth errors it is judged by)."""
    disps = student(x.contiguous(memory_format=torch.channels_last))
    terms = [
        (torch.log(d[:, 0]) - torch.log(t)).abs().mean()
        for d, t in zip(disps, targets, strict=True)
    ]
    return torch.stack(terms).mean()


def _distil_val(student, teacher, data: DepthTrainData) -> float:
    """The distillation loss on the validation pairs' left images (no augmentation)."""
    if len(data.val_left) == 0:
        return float("nan")
    total, n = 0.0, 0
    with torch.inference_mode():
        for i in range(0, len(data.val_left), 8):
            x = normalise(_to_tensor(data.val_left[i : i + 8].astype(np.float32) / 255.0))
            total += float(distil_loss(student, x, distil_targets(teacher, x))) * len(x)
            n += len(x)
    return total / n


def distil_net(
    teacher: MonodepthNet,
    data: DepthTrainData,
    cfg: DepthTrainConfig,
    out: Path,
    teacher_sha256: str,
    *,
    resume: bool = False,
    progress: bool = True,
) -> tuple[MonodepthNet, dict[str, Any]]:
    """Stage 2 (``DepthTrainConfig.distil_steps``): a copy of ``teacher`` trained to give in
    one pass the teacher's post-processed disparity (:func:`distil_targets`), from the same
    augmented left images as stage 1, batches keyed apart from its; ``distil_last.pt`` is its
    resumable checkpoint. Returns the net (eval mode) and what the weights record of it."""
    from tqdm import tqdm

    teacher.eval()
    teacher.to(memory_format=torch.channels_last)
    for prm in teacher.parameters():
        prm.requires_grad_(False)
    student = build_net(cfg.model)
    student.load_state_dict(teacher.state_dict())
    student.eval()  # batch norm keeps the teacher's statistics; its affine terms still learn
    student.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(student.parameters(), lr=cfg.distil_lr)
    options = {**_options(cfg, data), "stage": "distil", "teacher_sha256": teacher_sha256}
    last = out / "distil_last.pt"
    step, elapsed, log = resume_state(last, student, opt, options, resume)
    batches = _Batches(data, cfg, key=_DISTIL_KEY)
    bar = tqdm(
        total=cfg.distil_steps, initial=step, desc="distil depth", unit="step", disable=not progress
    )
    t_start = time.perf_counter() - elapsed
    while step < cfg.distil_steps:
        for g in opt.param_groups:
            g["lr"] = cfg.distil_lr * lr_factor(step, cfg.warmup_steps, cfg.distil_steps)
        x = batches.batch(step)[0]
        loss = distil_loss(student, x, distil_targets(teacher, x))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        log.append([step, round(loss.item(), 6)])
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.4f}")
        elapsed = time.perf_counter() - t_start
        if step % cfg.checkpoint_every == 0 or step == cfg.distil_steps:
            save_state(last, student, opt, step, elapsed, log, options)
    bar.close()
    with open(out / "distil_log.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["step", "loss"])
        w.writerows(log)
    student.to(memory_format=torch.contiguous_format)
    record = {
        "steps": cfg.distil_steps,
        "lr": cfg.distil_lr,
        "time_s": elapsed,
        "final_loss": float(np.mean([r[1] for r in log[-50:]])) if log else float("nan"),
        "val_loss": _distil_val(student, teacher, data),
        "teacher_sha256": teacher_sha256,
    }
    return student, record


#: what a distilled net's weights keep of its teacher's record (stage 1)
_TEACHER_KEYS = (
    "train_config",
    "data_manifest_sha256",
    "data_config",
    "input_size",
    "camera",
    "normalisation",
    "torch",
    "steps",
    "train_time_s",
    "val_metrics",
    "params",
    "macs_256x128",
    "bf16_autocast",
)


def _start_weights(path: Path, cfg: DepthTrainConfig) -> dict[str, Any]:
    """The weights file ``path`` that stage 1 fine-tunes: its state dict, SHA-256 and the
    record the new weights keep of it (file name, hash, its own training steps and any
    earlier fine-tuning). Its architecture must be this run's ``[model]``."""
    from hetnav.perception.depth import _REQUIRED, FORMAT, FORMAT_VERSION
    from hetnav.perception.model_io import load_blob

    blob = load_blob(path, FORMAT, FORMAT_VERSION, _REQUIRED)
    try:
        same = DepthModelConfig(**blob["model_config"]) == cfg.model
    except (TypeError, ValueError):
        same = False
    if not same:
        raise UsageError(f"{path}: --init weights are not of this run's [model] architecture")
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    record = {
        "file": path.name,
        "sha256": sha,
        "steps": int(blob.get("steps", 0)),
        "train_time_s": float(blob.get("train_time_s", 0.0)),
        "init": blob.get("init"),
    }
    return {"state_dict": blob["state_dict"], "sha256": sha, "record": record}


def train_depth(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: DepthTrainConfig | None = None,
    *,
    stage: str = "both",
    resume: bool = False,
    progress: bool = True,
    export: str | Path | None = None,
) -> DepthTrainSummary:
    """Train the depth net on the stereo data set in ``data_dir`` into ``out_dir`` and fit
    its disparity-to-depth conversion on the val split; ``export`` copies the final weights
    there too.

    ``stage``: ``"stereo"`` is stage 1 (self-supervised on the stereo pairs), written as
    ``depth_stereo.pt``, calibrated with Monodepth's post-processing; ``"distil"`` is stage 2
    (:func:`distil_net`) from ``cfg.init`` or the run folder's ``depth_stereo.pt``, calibrated
    without it; ``"both"`` runs them in turn. The final weights, ``depth.pt``, are stage 2's,
    or stage 1's where ``cfg.distil_steps`` is 0."""
    from hetnav.perception.depth import (
        _REQUIRED,
        FORMAT,
        FORMAT_VERSION,
        calibrate,
        save_depth_model,
    )
    from hetnav.perception.model_io import load_blob, load_state

    cfg = cfg or DepthTrainConfig()
    if stage not in ("both", "stereo", "distil"):
        raise UsageError(f"--stage must be both, stereo or distil, got {stage!r}")
    if stage == "distil" and cfg.distil_steps == 0:
        raise UsageError("--stage distil: distil_steps is 0 (the default); give --distil-steps N")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: --out exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the run folder: {exc.strerror}") from None
    stereo_path = out / "depth_stereo.pt"
    teacher_path = Path(cfg.init) if cfg.init and stage == "distil" else stereo_path
    tblob = None  # the teacher's weights: given (read here, before the data loads) or stage 1's
    if stage == "distil":
        tblob = load_blob(teacher_path, FORMAT, FORMAT_VERSION, _REQUIRED)
    start = None  # the weights stage 1 fine-tunes (read here, before the data loads)
    if cfg.init and stage != "distil":
        start = _start_weights(Path(cfg.init), cfg)
    torch.set_num_threads(cfg.threads)
    data = DepthTrainData.load(data_dir, progress=progress)
    (out / "options.json").write_text(
        json.dumps(_options(cfg, data), indent=1, sort_keys=True) + "\n", encoding="utf-8"
    )
    path = out / "depth.pt"
    summary: DepthTrainSummary | None = None
    if stage in ("both", "stereo"):
        model, summary, options = train_net(
            data, cfg, out, resume=resume, progress=progress, start=start
        )
        meta = {
            **options,
            "steps": cfg.steps,
            "train_time_s": summary.time_s,
            "val_metrics": summary.val,
            "params": summary.params,
            "macs_256x128": summary.macs_256x128,
            "bf16_autocast": summary.bf16,
        }
        if start is not None:
            meta["init"] = start["record"]
            summary.fine_tuned = start["record"]
        blob = save_depth_model(stereo_path, model, cfg.model, meta)
        calib = calibrate(blob, data_dir, str(stereo_path), progress=progress)
        save_depth_model(stereo_path, model, cfg.model, {**meta, **calib})
        summary.calibration = calib["calibration"]
        summary.stereo_weights = str(stereo_path)
        if stage == "stereo" or cfg.distil_steps == 0:
            shutil.copyfile(stereo_path, path)
            summary.weights = str(path)
    if stage in ("both", "distil") and cfg.distil_steps > 0:
        if tblob is None:
            tblob = load_blob(teacher_path, FORMAT, FORMAT_VERSION, _REQUIRED)
        if tblob.get("data_manifest_sha256") != data.manifest_sha256:
            raise UsageError(f"{teacher_path}: trained on another data set than {data_dir}")
        try:  # the student is the teacher's architecture, whatever this run's [model] says
            mcfg = DepthModelConfig(**tblob["model_config"])
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{teacher_path}: bad model_config: {exc}") from None
        cfg = dataclasses.replace(cfg, model=mcfg)
        teacher = load_state(build_net(mcfg), tblob["state_dict"], str(teacher_path))
        sha = hashlib.sha256(teacher_path.read_bytes()).hexdigest()
        student, record = distil_net(teacher, data, cfg, out, sha, resume=resume, progress=progress)
        meta = {k: tblob[k] for k in _TEACHER_KEYS if k in tblob}
        meta["distil"] = {**record, "teacher": teacher_path.name}
        blob = save_depth_model(path, student, mcfg, meta)
        calib = calibrate(blob, data_dir, str(path), progress=progress, post_process=False)
        save_depth_model(path, student, mcfg, {**meta, **calib})
        if summary is None:
            summary = DepthTrainSummary(
                params=count_params(student),
                macs_256x128=count_macs(student, 256, 128),
                steps=int(tblob.get("steps", 0)),
                time_s=float(tblob.get("train_time_s", 0.0)),
                final_loss=float("nan"),
                val=dict(tblob.get("val_metrics") or {}),
                bf16=bool(tblob.get("bf16_autocast", False)),
                stereo_weights=str(teacher_path),
                init=True,
            )
        summary.weights = str(path)
        summary.calibration = calib["calibration"]
        summary.distil = meta["distil"]
    assert summary is not None
    if export is not None:
        dst = Path(export)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dst)
    return summary
