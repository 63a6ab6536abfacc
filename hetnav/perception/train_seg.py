"""Training of the segmentation teacher and the distilled student (``hetnav train seg``).

FasterSeg's recipe without its architecture search: the wide teacher is trained first with
the OHEM cross-entropy on its main head plus 0.2 times the same on its two auxiliary heads;
the student is then trained with that loss plus the KL divergence to the teacher's softened
outputs (:mod:`hetnav.perception.losses`).

Everything is seeded from :attr:`SegTrainConfig.seed`: ``torch.manual_seed`` for the
weights; the data order (a permutation per epoch) and each sample's augmentation (crop
offset, flip, colour jitter) are drawn from generators keyed by ``(seed, stage, step)``, so a
run resumed from a checkpoint sees exactly the batches of an uninterrupted one.

The run folder holds, per stage: ``<stage>_last.pt`` (resumable checkpoint: weights,
optimiser, step, loss log), ``<stage>.pt`` (the final weights, see
:mod:`hetnav.perception.model_io`), ``<stage>_log.csv``; and ``options.json``, the training
options beside the weights.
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
from torch import nn

from hetnav.config import SegModelConfig, SegTrainConfig
from hetnav.errors import UsageError
from hetnav.perception.losses import IGNORE_INDEX, distillation_kl, ohem_cross_entropy
from hetnav.perception.model_io import (
    MEAN,
    STD,
    build_model,
    count_macs,
    count_params,
    label_values,
    load_checkpoint,
    load_state,
    model_from_checkpoint,
    save_checkpoint,
)
from hetnav.perception.training import (
    EpochSampler,
    bf16_supported,
    colour_jitter,
    gen,
    lr_factor,
    resume_state,
    save_state,
)

__all__ = ["StageSummary", "TrainData", "TrainSummary", "seg_loss", "train", "train_stage"]

_STAGE_KEYS = {"teacher": 1, "student": 2}


@dataclass(frozen=True)
class TrainData:
    """Training and validation images in memory, labels as class indices.

    rgb : (N, Hr, Wr, 3) ndarray of uint8, full renders (512x288)
    target : (N, Hr, Wr) ndarray of uint8, class index or 255 (ignore)
    val_rgb : (M, H, W, 3) ndarray of uint8, centre crops at the input size (512x256)
    val_labels : (M, H, W) ndarray of uint8, Label values
    input_size : (width, height) of the net's input
    manifest_sha256 : hash of the data set's manifest
    weight : (N, Hr, Wr) ndarray of float16 or None, each training pixel's loss weight
        (:func:`small_instance_weights`; None: all 1)
    """

    rgb: np.ndarray
    target: np.ndarray
    val_rgb: np.ndarray
    val_labels: np.ndarray
    input_size: tuple[int, int]
    manifest_sha256: str
    data_config: dict[str, Any]
    weight: np.ndarray | None = None

    @classmethod
    def load(
        cls,
        root: str | Path,
        classes: tuple[str, ...],
        progress: bool = True,
        *,
        small_instance_px: int = 0,
        small_instance_max_weight: float = 4.0,
    ) -> TrainData:
        from hetnav.perception.datasets import load_split, manifest_hash, read_manifest

        m = read_manifest(root)
        cfg = m["config"]
        train = load_split(root, "train", crop=False, progress=progress)
        val = load_split(root, "val", crop=True, progress=progress)
        if len(train) == 0:
            raise UsageError(f"{root}: the train split is empty")
        return cls(
            rgb=train.rgb,
            target=class_targets(train.labels, classes),
            val_rgb=val.rgb,
            val_labels=val.labels,
            input_size=(int(cfg["input_width"]), int(cfg["input_height"])),
            manifest_sha256=manifest_hash(root),
            data_config=cfg,
            weight=(
                small_instance_weights(
                    train.instances, small_instance_px, small_instance_max_weight
                )
                if small_instance_px > 0
                else None
            ),
        )


def small_instance_weights(instances: np.ndarray, small_px: int, max_weight: float) -> np.ndarray:
    """Per-pixel loss weights ``(N, H, W) float16`` of instance images ``(N, H, W)`` (index,
    -1 for no obstacle): the pixels of an instance of area ``A < small_px`` weigh
    ``min(sqrt(small_px / A), max_weight)``, every other pixel 1."""
    out = np.ones(instances.shape, np.float16)
    for i in range(instances.shape[0]):
        inst = instances[i]
        sel = inst >= 0
        if not sel.any():
            continue
        area = np.bincount(inst[sel]).astype(np.float64)
        w = np.minimum(np.sqrt(small_px / np.maximum(area, 1.0)), max_weight)
        out[i][sel] = np.maximum(w, 1.0)[inst[sel]]
    return out


def class_targets(labels: np.ndarray, classes: tuple[str, ...]) -> np.ndarray:
    """``labels`` (Label values) as class indices in ``classes`` order; others 255."""
    lut = np.full(256, IGNORE_INDEX, np.uint8)
    lut[label_values(classes)] = np.arange(len(classes), dtype=np.uint8)
    return lut[labels]


# -- batches -------------------------------------------------------------------------------
class _Batches:
    """Deterministic batches of augmented crops: ``batch(step)`` depends only on the seed,
    the stage and ``step``."""

    def __init__(self, data: TrainData, cfg: SegTrainConfig, stage: str) -> None:
        self.data = data
        self.cfg = cfg
        self.key = _STAGE_KEYS[stage]
        self.sampler = EpochSampler(len(data.rgb), cfg.batch_size, cfg.seed, self.key)
        self.mean = np.asarray(MEAN, np.float32)
        self.std = np.asarray(STD, np.float32)

    def batch(self, step: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """``(x, target, weight)``: normalised crops ``(B, 3, H, W)``, class indices
        ``(B, H, W)`` and the pixels' loss weights (None without :attr:`TrainData.weight`)."""
        cfg = self.cfg
        b = cfg.batch_size
        idx = self.sampler.indices(step)
        rng = gen(cfg.seed, self.key, 1, step)
        w_in, h_in = self.data.input_size
        _, hr, wr, _ = self.data.rgb.shape
        cw = min(cfg.crop_width, w_in, wr)
        xs = np.empty((b, h_in, cw, 3), np.float32)
        ys = np.empty((b, h_in, cw), np.int64)
        wt = self.data.weight
        ws = np.empty((b, h_in, cw), np.float32) if wt is not None else None
        for i, k in enumerate(idx):
            oy = int(rng.integers(0, hr - h_in + 1))
            ox = int(rng.integers(0, wr - cw + 1))
            img = self.data.rgb[k, oy : oy + h_in, ox : ox + cw].astype(np.float32) / 255.0
            lab = self.data.target[k, oy : oy + h_in, ox : ox + cw]
            flip = cfg.hflip and rng.random() < 0.5
            if flip:
                img, lab = img[:, ::-1], lab[:, ::-1]
            (img,) = colour_jitter([img], rng, cfg.colour_jitter)
            xs[i] = (img - self.mean) / self.std
            ys[i] = lab
            if ws is not None:
                wk = wt[k, oy : oy + h_in, ox : ox + cw]
                ws[i] = wk[:, ::-1] if flip else wk
        x = torch.from_numpy(np.ascontiguousarray(xs.transpose(0, 3, 1, 2)))
        return x, torch.from_numpy(ys), (torch.from_numpy(ws) if ws is not None else None)


# -- loss ----------------------------------------------------------------------------------
def seg_loss(
    out: dict[str, torch.Tensor],
    target: torch.Tensor,
    cfg: SegTrainConfig,
    teacher_logits: torch.Tensor | None = None,
    weight: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """FasterSeg's loss: OHEM CE on the main head, ``aux_weight`` x OHEM CE on each auxiliary
    head and, with a teacher, ``kd_weight`` x the distillation KL. ``weight`` (B, H, W)
    weights the pixels of the cross-entropy terms. Returns the total and its parts."""
    b, h, w = target.shape
    min_kept = b * h * w // cfg.ohem_min_kept_div

    def ohem(logits: torch.Tensor) -> torch.Tensor:
        return ohem_cross_entropy(
            logits, target, thresh=cfg.ohem_thresh, min_kept=min_kept, weight=weight
        )

    main = ohem(out["main"])
    aux = sum((ohem(out[k]) for k in ("aux16", "aux32") if k in out), torch.zeros(()))
    total = main + cfg.aux_weight * aux
    parts = {"main": float(main.detach()), "aux": float(aux.detach())}
    if teacher_logits is not None and cfg.kd_weight > 0:
        valid = target != IGNORE_INDEX
        kd = distillation_kl(out["main"], teacher_logits, valid, cfg.kd_temperature)
        total = total + cfg.kd_weight * kd
        parts["kd"] = float(kd.detach())
    parts["total"] = float(total.detach())
    return total, parts


# -- validation ------------------------------------------------------------------------------
def validate(model: nn.Module, data: TrainData, classes: tuple[str, ...]) -> dict[str, float]:
    """Precision and IoU of ``model`` on the validation split (centre crops)."""
    from hetnav.perception.evaluate_seg import confusion_matrix, scores

    was = model.training
    model.eval()
    values = tuple(label_values(classes))
    lut = np.asarray(values, np.uint8)
    conf = np.zeros((len(classes), len(classes)), np.int64)
    mean = np.asarray(MEAN, np.float32) * 255
    std = np.asarray(STD, np.float32) * 255
    with torch.inference_mode():
        for i in range(0, len(data.val_rgb), 4):
            x = (data.val_rgb[i : i + 4].astype(np.float32) - mean) / std
            xt = torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))
            pred = lut[model(xt)["main"].argmax(1).numpy()]
            for j in range(pred.shape[0]):
                conf += confusion_matrix(pred[j], data.val_labels[i + j], values)
    model.train(was)
    return scores(conf, classes).figures("val_")


# -- one stage -------------------------------------------------------------------------------
@dataclass
class StageSummary:
    stage: str
    params: int
    macs_512x256: int
    steps: int
    time_s: float
    final_loss: float
    val: dict[str, float] = field(default_factory=dict)
    weights: str = ""
    load_avg: tuple[float, float] = (0.0, 0.0)
    bf16: bool = False

    def line(self) -> str:
        v = self.val
        return (
            f"{self.stage}: {self.params / 1e6:.2f} M params, {self.macs_512x256 / 1e9:.2f} G MACs "
            f"at 512x256, {self.steps} steps in {self.time_s / 60:.1f} min "
            f"({'bf16' if self.bf16 else 'fp32'}, load average "
            f"{self.load_avg[0]:.1f} -> {self.load_avg[1]:.1f}), final loss {self.final_loss:.4f}; "
            f"val precision road/wall/obstacle "
            f"{100 * v.get('val_precision_road', float('nan')):.2f}/"
            f"{100 * v.get('val_precision_wall', float('nan')):.2f}/"
            f"{100 * v.get('val_precision_obstacle', float('nan')):.2f} %, "
            f"IoU obstacle {v.get('val_iou_obstacle', float('nan')):.4f}, "
            f"mIoU {v.get('val_miou', float('nan')):.4f} -> {self.weights}"
        )


@dataclass
class TrainSummary:
    stages: list[StageSummary] = field(default_factory=list)

    def lines(self) -> list[str]:
        total = sum(s.time_s for s in self.stages)
        return [s.line() for s in self.stages] + [f"training time: {total / 60:.1f} min"]


def _options(cfg: SegTrainConfig, data: TrainData) -> dict[str, Any]:
    return {
        "train_config": dataclasses.asdict(cfg),
        "data_manifest_sha256": data.manifest_sha256,
        "data_config": data.data_config,
        "input_size": list(data.input_size),
        "normalisation": {"mean": list(MEAN), "std": list(STD)},
        "torch": torch.__version__,
    }


def train_stage(
    stage: str,
    model_cfg: SegModelConfig,
    data: TrainData,
    cfg: SegTrainConfig,
    out: Path,
    *,
    teacher: nn.Module | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_meta: dict[str, Any] | None = None,
) -> StageSummary:
    """Train one stage (``"teacher"`` or ``"student"``) for its configured steps; writes
    ``<stage>_last.pt`` every ``checkpoint_every`` steps and ``<stage>.pt`` at the end."""
    from tqdm import tqdm

    steps = cfg.teacher_steps if stage == "teacher" else cfg.student_steps
    torch.manual_seed(cfg.seed * 1000 + _STAGE_KEYS[stage])
    model = build_model(model_cfg)
    if cfg.init:
        _init_from(model, model_cfg, cfg.init)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    options = _options(cfg, data)
    out.mkdir(parents=True, exist_ok=True)
    last = out / f"{stage}_last.pt"
    step, elapsed, log = resume_state(last, model, opt, options, resume)
    model.train()
    model.to(memory_format=torch.channels_last)
    if teacher is not None:
        teacher.eval()
        teacher.to(memory_format=torch.channels_last)
    bf16 = cfg.bf16 and bf16_supported()
    batches = _Batches(data, cfg, stage)
    load0 = os.getloadavg()[0]
    bar = tqdm(total=steps, initial=step, desc=f"train {stage}", unit="step", disable=not progress)

    t_start = time.perf_counter() - elapsed
    val: dict[str, float] = {}
    while step < steps:
        for g in opt.param_groups:
            g["lr"] = cfg.lr * lr_factor(step, cfg.warmup_steps, steps)
        x, y, wpx = batches.batch(step)
        x = x.contiguous(memory_format=torch.channels_last)
        t_logits = None
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            if teacher is not None:
                with torch.no_grad():
                    t_logits = teacher(x)["main"].float()
            out_s = {k: v.float() for k, v in model(x).items()}
        loss, parts = seg_loss(out_s, y, cfg, t_logits, wpx)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        log.append([step, *(round(parts.get(k, 0.0), 6) for k in ("total", "main", "aux", "kd"))])
        bar.update(1)
        bar.set_postfix(loss=f"{parts['total']:.4f}")
        elapsed = time.perf_counter() - t_start
        if step % cfg.val_every == 0 and step < steps:
            val = validate(model, data, model_cfg.classes)
            bar.write(
                f"{stage} step {step}: val mIoU {val['val_miou']:.4f}, "
                f"obstacle IoU {val['val_iou_obstacle']:.4f}"
            )
        if step % cfg.checkpoint_every == 0 or step == steps:
            save_state(last, model, opt, step, elapsed, log, options)
    bar.close()
    val = validate(model, data, model_cfg.classes)
    with open(out / f"{stage}_log.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["step", "total", "main", "aux", "kd"])
        w.writerows(log)
    w_in, h_in = data.input_size
    summary = StageSummary(
        stage=stage,
        params=count_params(model),
        macs_512x256=count_macs(model, 512, 256),
        steps=steps,
        time_s=elapsed,
        final_loss=float(np.mean([r[1] for r in log[-50:]])) if log else float("nan"),
        val=val,
        weights=str(out / f"{stage}.pt"),
        load_avg=(load0, os.getloadavg()[0]),
        bf16=bf16,
    )
    save_checkpoint(
        out / f"{stage}.pt",
        model,
        model_cfg,
        input_size=[w_in, h_in],
        train_config=options["train_config"],
        data_manifest_sha256=data.manifest_sha256,
        data_config=data.data_config,
        stage=stage,
        steps=steps,
        train_time_s=elapsed,
        val_metrics=val,
        params=summary.params,
        macs_512x256=summary.macs_512x256,
        bf16_autocast=bf16,
        **(extra_meta or {}),
    )
    return summary


def _init_from(model: nn.Module, model_cfg: SegModelConfig, path: str) -> None:
    """Load the weights of ``path`` into ``model`` (``init``, fine-tuning); a file of another
    architecture raises :class:`~hetnav.errors.UsageError` naming it."""
    blob = load_checkpoint(path)
    try:
        theirs = SegModelConfig(**blob["model_config"])
    except (TypeError, ValueError):
        theirs = None
    if theirs != model_cfg:
        raise UsageError(f"{path}: init: its model_config is not this stage's architecture")
    load_state(model, blob["state_dict"], path)
    model.train()


def _init_meta(blob: dict[str, Any], path: str) -> dict[str, Any]:
    """What a fine-tuned stage records of the weights ``blob`` (read from ``path``) it
    started from."""
    import hashlib

    keys = ("stage", "steps", "train_time_s", "train_config", "val_metrics")
    meta = {k: blob[k] for k in keys if k in blob}
    meta["sha256"] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return meta


def train(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: SegTrainConfig | None = None,
    *,
    stage: str = "both",
    resume: bool = False,
    progress: bool = True,
    export: str | Path | None = None,
) -> TrainSummary:
    """Train the teacher and/or the student on the data set in ``data_dir`` into
    ``out_dir``; ``export`` copies the student's weights there at the end."""
    cfg = cfg or SegTrainConfig()
    if stage not in ("both", "teacher", "student"):
        raise UsageError(f"--stage must be both, teacher or student, got {stage!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: --out exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the run folder: {exc.strerror}") from None
    torch.set_num_threads(cfg.threads)
    init_blob = load_checkpoint(cfg.init) if cfg.init else None  # fails before the data loads
    data = TrainData.load(
        data_dir,
        cfg.student.classes,
        progress=progress,
        small_instance_px=cfg.small_instance_px,
        small_instance_max_weight=cfg.small_instance_max_weight,
    )
    (out / "options.json").write_text(
        json.dumps(_options(cfg, data), indent=1, sort_keys=True) + "\n", encoding="utf-8"
    )
    summary = TrainSummary()
    if stage in ("both", "teacher"):
        done = out / "teacher.pt"
        if resume and done.is_file() and not (out / "teacher_last.pt").is_file():
            raise UsageError(f"{done}: finished teacher without its checkpoint; use another --out")
        summary.stages.append(
            train_stage("teacher", cfg.teacher, data, cfg, out, resume=resume, progress=progress)
        )
    if stage in ("both", "student"):
        tpath = out / "teacher.pt"
        teacher = None
        if cfg.kd_weight > 0 or not cfg.init:
            blob = load_checkpoint(tpath)
            if blob.get("data_manifest_sha256") != data.manifest_sha256:
                raise UsageError(f"{tpath}: the teacher was trained on another data set")
            teacher = model_from_checkpoint(blob, str(tpath)) if cfg.kd_weight > 0 else None
        else:  # fine-tuning a student without distillation: its teacher is the init's
            blob = init_blob.get("teacher") or {}
        teacher_meta = {
            k: blob[k]
            for k in ("params", "macs_512x256", "steps", "train_time_s", "val_metrics")
            if k in blob
        }
        extra = {"teacher": teacher_meta}
        if init_blob is not None:
            extra["init"] = _init_meta(init_blob, cfg.init)
        summary.stages.append(
            train_stage(
                "student",
                cfg.student,
                data,
                cfg,
                out,
                teacher=teacher,
                resume=resume,
                progress=progress,
                extra_meta=extra,
            )
        )
        if export is not None:
            dst = Path(export)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out / "student.pt", dst)
    return summary
