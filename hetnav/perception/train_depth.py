"""Self-supervised training of the depth model from stereo pairs (``hetnav train depth``).

Monodepth's recipe (Godard et al. 2017): the net sees the left image only and predicts left
and right disparities at four scales; the loss (:mod:`hetnav.perception.depth_losses`)
reconstructs each view from the other one. With ``depth_hints`` (off by default) it also
offers each pixel the answer of a semi-global matcher run on the same pair
(:mod:`hetnav.perception.depth_hints`, Watson et al. 2019), used only where that answer
explains the pair better: the net then learns the large disparities of walls within a metre,
which the photometric loss alone does not find from its small starting disparity, but
measured here it left the untextured obstacles worse (``assets/depth/MODEL_CARD.md``).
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
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hetnav.config import DepthTrainConfig
from hetnav.errors import UsageError
from hetnav.perception.depth_losses import monodepth_loss
from hetnav.perception.model_io import MEAN, STD, count_macs, count_params
from hetnav.perception.nets import MonodepthNet
from hetnav.perception.training import (
    EpochSampler,
    bf16_supported,
    colour_jitter,
    gen,
    lr_factor,
    resume_state,
    save_state,
)

__all__ = ["DepthTrainData", "DepthTrainSummary", "build_net", "train_depth"]

_KEY = 3  # generator key of the depth training (the segmentation stages use 1 and 2)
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
    the net's normalised input and the pair in [0, 1], ``(N, 3, h, w)`` each."""

    def __init__(
        self, data: DepthTrainData, cfg: DepthTrainConfig, hints: np.ndarray | None = None
    ) -> None:
        self.data = data
        self.cfg = cfg
        self.hints = hints
        self.sampler = EpochSampler(len(data.left), cfg.batch_size, cfg.seed, _KEY)

    def batch(
        self, step: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        cfg = self.cfg
        b = cfg.batch_size
        idx = self.sampler.indices(step)
        rng = gen(cfg.seed, _KEY, 1, step)
        _, h, w, _ = self.data.left.shape
        ls = np.empty((b, h, w, 3), np.float32)
        rs = np.empty((b, h, w, 3), np.float32)
        hs = np.empty((b, 2, h, w), np.float32) if self.hints is not None else None
        for i, k in enumerate(idx):
            left = self.data.left[k].astype(np.float32) / 255.0
            right = self.data.right[k].astype(np.float32) / 255.0
            flip = cfg.hflip and rng.random() < 0.5
            if flip:  # the mirrored right view is a left view
                left, right = right[:, ::-1], left[:, ::-1]
            ls[i], rs[i] = colour_jitter([left, right], rng, cfg.colour_jitter)
            if hs is not None and self.hints is not None:
                hk = self.hints[k]
                hs[i] = hk[::-1, :, ::-1] if flip else hk
        left_t, right_t = _to_tensor(ls), _to_tensor(rs)
        hints_t = torch.from_numpy(hs) if hs is not None else None
        return normalise(left_t), left_t, right_t, hints_t


def normalise(x01: torch.Tensor) -> torch.Tensor:
    """The net's input from RGB ``(N, 3, h, w)`` in [0, 1] (the segmentation nets' scaling)."""
    mean = torch.tensor(MEAN, dtype=x01.dtype).view(1, 3, 1, 1)
    std = torch.tensor(STD, dtype=x01.dtype).view(1, 3, 1, 1)
    return (x01 - mean) / std


def _loss(model, x, left, right, cfg: DepthTrainConfig, bf16: bool, hints=None):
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
    )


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

    def lines(self) -> list[str]:
        c = self.calibration
        out = [
            f"depth: {self.params / 1e6:.2f} M params, {self.macs_256x128 / 1e9:.2f} G MACs at "
            f"256x128, {self.steps} steps in {self.time_s / 60:.1f} min "
            f"({'bf16' if self.bf16 else 'fp32'}, load average {self.load_avg[0]:.1f} -> "
            f"{self.load_avg[1]:.1f}), final loss {self.final_loss:.4f}, "
            f"val loss {self.val.get('val_total', float('nan')):.4f} -> {self.weights}"
        ]
        if c:
            out.append(
                f"fit (Eq. 4, val pixels within 6 m): Z = {c['b1']:.5g} / ({c['b2']:.4g} D + "
                f"{c['b3']:.4g}) + {c['b4']:.4g}, D clamped to [{c['d_min']:.4g}, "
                f"{c['d_max']:.4g}]; val abs rel: Eq. 4 {c['abs_rel_eq4']:.4f}, geometric "
                f"{c['abs_rel_geometric']:.4f} -> default conversion {c['conversion']}"
            )
        out.append(f"training time: {self.time_s / 60:.1f} min")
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
) -> tuple[MonodepthNet, DepthTrainSummary, dict[str, Any]]:
    """Train for ``cfg.steps``, writing ``depth_last.pt`` every ``checkpoint_every`` steps
    and ``depth_log.csv`` at the end; returns the net (eval mode), the summary and the
    options."""
    from tqdm import tqdm

    torch.manual_seed(cfg.seed * 1000 + _KEY)
    model = build_net(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    options = _options(cfg, data)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "depth_last.pt"
    step, elapsed, log = resume_state(last, model, opt, options, resume)
    model.train()
    model.to(memory_format=torch.channels_last)
    bf16 = cfg.bf16 and bf16_supported()
    hints = None
    if cfg.depth_hints and step < cfg.steps:
        from hetnav.perception.depth_hints import stereo_hints

        hints = stereo_hints(data.left, data.right, cfg.model.max_disparity, progress=progress)
    batches = _Batches(data, cfg, hints)
    load0 = os.getloadavg()[0]
    bar = tqdm(total=cfg.steps, initial=step, desc="train depth", unit="step", disable=not progress)
    t_start = time.perf_counter() - elapsed
    while step < cfg.steps:
        for g in opt.param_groups:
            g["lr"] = cfg.lr * lr_factor(step, cfg.warmup_steps, cfg.steps)
        x, left, right, hint = batches.batch(step)
        loss, parts = _loss(model, x, left, right, cfg, bf16, hint)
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


def train_depth(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: DepthTrainConfig | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    export: str | Path | None = None,
) -> DepthTrainSummary:
    """Train the depth net on the stereo data set in ``data_dir`` into ``out_dir``, fit its
    disparity-to-depth conversion on the val split, write ``depth.pt``; ``export`` copies it
    there too."""
    from hetnav.perception.depth import calibrate, save_depth_model

    cfg = cfg or DepthTrainConfig()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: --out exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the run folder: {exc.strerror}") from None
    torch.set_num_threads(cfg.threads)
    data = DepthTrainData.load(data_dir, progress=progress)
    (out / "options.json").write_text(
        json.dumps(_options(cfg, data), indent=1, sort_keys=True) + "\n", encoding="utf-8"
    )
    model, summary, options = train_net(data, cfg, out, resume=resume, progress=progress)
    meta = {
        **options,
        "steps": cfg.steps,
        "train_time_s": summary.time_s,
        "val_metrics": summary.val,
        "params": summary.params,
        "macs_256x128": summary.macs_256x128,
        "bf16_autocast": summary.bf16,
    }
    path = out / "depth.pt"
    blob = save_depth_model(path, model, cfg.model, meta)
    calib = calibrate(blob, data_dir, str(path), progress=progress)
    save_depth_model(path, model, cfg.model, {**meta, **calib})
    summary.calibration = calib["calibration"]
    if export is not None:
        dst = Path(export)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dst)
    return summary
