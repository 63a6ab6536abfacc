"""Supervised ceiling of the depth net: the same net fitted to ground-truth depth (diagnostic).

``hetnav eval depth-ceiling`` asks what the depth net could reach if its training signal were
perfect. It trains a copy of the net (the ``--init`` weights, by default the shipped ones, or
with ``--fresh`` a new net of a given width) on the **ground-truth** depth of the train split
and measures the result as ``hetnav eval depth`` does, on training pairs and on the held-out
test split. If the net cannot bring the obstacles to the target even so, no change to the
self-supervised loss will, and the architecture or the data must change instead.

This is the one place where ground truth trains anything, and what it trains is thrown away:
it is never written to disk or exported, so it cannot be shipped. ``hetnav train depth``
never reads ground truth.

The loss per scale is the mean ``|log d - log d*|`` over the pixels with truth, where ``d`` is
the scale's left disparity upsampled (bilinear) to the input size and ``d* = (f / W) b / Z``
the true disparity of the depth ``Z`` resampled (nearest) to that size. Adam with, by default,
the training's schedule (:func:`~hetnav.perception.training.lr_factor`: linear warm-up, then
cosine decay to 1 % of the rate; ``--schedule constant`` holds the rate, as stop 40 measured),
no augmentation; batches drawn as in ``hetnav train depth`` (seeded, epoch permutations).
The fitted net is measured with the geometric conversion and without post-processing.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.errors import UsageError

__all__ = ["add_arguments", "fit_to_truth", "run", "truth_disparity"]

_KEY = 23  # batch stream of the ceiling fit, apart from hetnav train depth's
EVAL_TRAIN_PAIRS = 200  # training pairs measured (the first ones of the split)
SCHEDULES = ("cosine", "constant")
WARMUP_STEPS = 50  # of the cosine schedule, as the fine-tunings of hetnav train depth


def truth_disparity(
    depth: np.ndarray, size: tuple[int, int], focal_ratio: float, baseline_m: float
):
    """True left disparities ``(N, h, w) float32`` (fractions of width) at ``size = (w, h)`` of
    the depth maps ``depth (N, H, W)`` metres (0 = nothing), resampled by nearest neighbour,
    and where they are valid ``(N, h, w) bool``."""
    import cv2

    w, h = size
    z = np.stack([cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST) for d in depth])
    valid = z > 0
    disp = np.where(valid, focal_ratio * baseline_m / np.maximum(z, 1e-3), 1.0)
    return disp.astype(np.float32), valid


def fit_to_truth(
    net,
    left: np.ndarray,
    disp: np.ndarray,
    valid: np.ndarray,
    *,
    steps: int,
    lr: float = 3e-4,
    batch_size: int = 8,
    seed: int = 0,
    schedule: str = "cosine",
    warmup_steps: int = WARMUP_STEPS,
    progress: bool = False,
) -> list[float]:
    """Train ``net`` (a :class:`~hetnav.perception.nets.MonodepthNet`) in place for ``steps``
    on images ``left (N, h, w, 3) uint8`` against true disparities ``disp (N, h, w)`` where
    ``valid``; returns the loss of every step. ``schedule`` is ``"cosine"`` (warm-up over
    ``warmup_steps``, then cosine decay, as ``hetnav train depth``) or ``"constant"``."""
    import torch
    import torch.nn.functional as F
    from tqdm import tqdm

    from hetnav.perception.train_depth import _to_tensor, normalise
    from hetnav.perception.training import EpochSampler, lr_factor

    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    sampler = EpochSampler(len(left), batch_size, seed, _KEY)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    net.train()
    losses = []
    for step in tqdm(range(steps), desc="fit to ground truth", disable=not progress):
        if schedule == "cosine":
            for g in opt.param_groups:
                g["lr"] = lr * lr_factor(step, warmup_steps, steps)
        k = np.sort(sampler.indices(step))
        x = normalise(_to_tensor(left[k].astype(np.float32) / 255.0))
        target = torch.from_numpy(disp[k])[:, None]
        mask = torch.from_numpy(valid[k])[:, None]
        loss = torch.zeros(())
        for d in net(x):
            d0 = d[:, :1].float()
            if d0.shape[-2:] != target.shape[-2:]:
                d0 = F.interpolate(d0, size=target.shape[-2:], mode="bilinear", align_corners=False)
            err = (torch.log(d0) - torch.log(target)).abs()
            loss = loss + (err * mask).sum() / mask.sum().clamp(min=1)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    net.eval()
    return losses


def _widths(option: str, text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        v = tuple(int(c) for c in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 5 or min(v) < 1:
        raise UsageError(f"{option}: expected five positive integers, got {text!r}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    from hetnav.perception.cli import _pos_int

    p.add_argument(
        "--data",
        default=str(Path(".cache") / "stereo-data"),
        metavar="DIR",
        help="data set from 'hetnav data stereo' with its train and test splits "
        "(default .cache/stereo-data)",
    )
    p.add_argument(
        "--init",
        metavar="FILE",
        help="weights to start from, and whose camera and architecture to use "
        "(default: the shipped model)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="start from a new net instead of the --init weights' state (their camera kept)",
    )
    p.add_argument("--encoder", help="with --fresh: five encoder widths, e.g. 16,24,40,64,96")
    p.add_argument("--decoder", help="with --fresh: five decoder widths, e.g. 48,32,24,12,8")
    p.add_argument("--steps", type=_pos_int, default=1500, help="default 1500")
    p.add_argument("--lr", type=float, default=3e-4, help="peak learning rate (default 3e-4)")
    p.add_argument(
        "--schedule",
        choices=SCHEDULES,
        default="cosine",
        help=f"cosine: {WARMUP_STEPS} warm-up steps, then cosine decay to 1 %% (default); "
        "constant: the rate throughout",
    )
    p.add_argument("--batch-size", type=_pos_int, default=8, help="default 8")
    p.add_argument("--seed", type=int, default=0, help="default 0")
    p.add_argument("--limit", type=int, help="measure the first N test pairs only")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace):
    import dataclasses

    import torch

    from hetnav.bench.common import BenchResult, Row
    from hetnav.config import DepthModelConfig
    from hetnav.perception.depth import _REQUIRED, FORMAT, FORMAT_VERSION, DepthModel
    from hetnav.perception.depth import default_weights_path as depth_weights
    from hetnav.perception.evaluate_depth import MAE_1M_TARGET, evaluate
    from hetnav.perception.evaluate_seg import check_options
    from hetnav.perception.model_io import load_blob, load_state
    from hetnav.perception.stereo_data import load_stereo, read_stereo_manifest
    from hetnav.perception.train_depth import build_net

    check_options(args)
    if not args.lr > 0:
        raise UsageError(f"--lr must be > 0, got {args.lr}")
    encoder = _widths("--encoder", args.encoder)
    decoder = _widths("--decoder", args.decoder)
    if (encoder or decoder) and not args.fresh:
        raise UsageError("--encoder and --decoder need --fresh")
    init = Path(args.init) if args.init else depth_weights()
    blob = load_blob(init, FORMAT, FORMAT_VERSION, _REQUIRED)
    start = DepthModel(blob, str(init))  # checks the file's camera, sizes and architecture
    mcfg = DepthModelConfig(**blob["model_config"])
    if args.fresh:
        mcfg = dataclasses.replace(
            mcfg, encoder=encoder or mcfg.encoder, decoder=decoder or mcfg.decoder
        )
    data = Path(args.data)
    splits = read_stereo_manifest(data)["splits"]
    for split in ("train", "test"):
        if not splits.get(split):
            raise UsageError(f"{data / 'manifest.json'}: has no {split} split")
    torch.set_num_threads(args.threads)
    progress = not args.no_progress
    torch.manual_seed(args.seed * 1000 + _KEY)
    net = build_net(mcfg)
    if not args.fresh:
        load_state(net, blob["state_dict"], str(init))
    train = load_stereo(data, "train", truth=True, progress=progress)
    assert train.depth is not None and train.labels is not None
    size = (int(train.left.shape[2]), int(train.left.shape[1]))
    if start.input_size != size:
        raise UsageError(
            f"{data}: pairs are {size[0]}x{size[1]}, {init} takes "
            f"{start.input_size[0]}x{start.input_size[1]}"
        )
    disp, valid = truth_disparity(train.depth, size, start.focal_ratio, start.baseline_m)
    t0 = time.perf_counter()
    losses = fit_to_truth(
        net,
        train.left,
        disp,
        valid,
        steps=args.steps,
        lr=args.lr,
        batch_size=args.batch_size,
        seed=args.seed,
        schedule=args.schedule,
        progress=progress,
    )
    fit_s = time.perf_counter() - t0
    fitted: dict[str, Any] = dict(blob)
    fitted["model_config"] = dataclasses.asdict(mcfg)
    fitted["state_dict"] = net.state_dict()
    fitted["calibration"] = {}  # none: the geometric conversion, no post-processing
    model = DepthModel(fitted, f"{init} fitted to ground truth")  # in memory only

    res = BenchResult("depth-ceiling")
    n_train = min(EVAL_TRAIN_PAIRS, len(train))
    test = load_stereo(data, "test", truth=True, limit=args.limit, progress=progress)
    assert test.depth is not None and test.labels is not None
    for name, s_left, s_depth, s_labels in (
        ("train", train.left[:n_train], train.depth[:n_train], train.labels[:n_train]),
        ("test", test.left, test.depth, test.labels),
    ):
        f = evaluate(
            model,
            s_left,
            s_depth,
            s_labels,
            conversions=("geometric",),
            progress=progress,
            desc=f"measure {name}",
        )["geometric"].figures()
        for k in ("abs_rel", "delta1", "rmse_m", "obstacle_mae_1m"):
            res.figures[f"{name}_{k}"] = f[k]
        res.rows += [
            Row(f"{name}: abs rel (<= 6 m)", f["abs_rel"], ""),
            Row(f"{name}: delta < 1.25", f["delta1"], "", lower_is_better=False),
            Row(f"{name}: RMSE", f["rmse_m"], "m"),
            Row(
                f"{name}: obstacle mean abs error at 1 m",
                f["obstacle_mae_1m"],
                "m",
                MAE_1M_TARGET if name == "test" else None,
            ),
        ]
    res.figures.update(
        {
            "steps": args.steps,
            "schedule": args.schedule,
            "fresh": bool(args.fresh),
            "parameters": int(sum(p.numel() for p in net.parameters())),
            "final_loss": float(np.mean(losses[-50:])),
            "fit_s": fit_s,
        }
    )
    res.notes.append(
        f"{'a new net' if args.fresh else init.name} (encoder {list(mcfg.encoder)}, decoder "
        f"{list(mcfg.decoder)}, {res.figures['parameters']} parameters) fitted to the ground-truth "
        f"depth of the {len(train)} train pairs of {data} for {args.steps} steps ({args.schedule} "
        f"learning rate from {args.lr:g}; {fit_s / 60:.1f} min; mean loss of the last 50 "
        f"steps {res.figures['final_loss']:.4f}); measured on the "
        f"first {n_train} train pairs and {len(test)} test pairs, geometric conversion, no "
        "post-processing. A diagnostic of what the net can represent: the fitted net is never "
        "written."
    )
    return res
