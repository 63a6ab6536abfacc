"""Perception speed: the segmentation student at 512x256 and 256x128 on the CPU.

Each time is the median wall time of one full :class:`~hetnav.perception.segmentation.
Segmenter` call (normalisation, network, softmax, arg-max, back to numpy) on one image, with
``--threads`` torch threads (2 by default, the issue's setting). The obstacle-instance step
(morphology and connected components) is timed separately. The depth model is a later issue:
its figures are reported as null.
"""

from __future__ import annotations

import argparse

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "run"]

#: the issue's speed targets [ms]
TARGETS_MS = {(512, 256): 30.0, (256, 128): 10.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", metavar="FILE", help="weights (default: the shipped student)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--repeat", type=int, default=50, help="timed repetitions per measure")


def run(args: argparse.Namespace) -> BenchResult:
    import os

    import torch

    from hetnav.errors import UsageError
    from hetnav.perception.model_io import count_macs, count_params
    from hetnav.perception.segmentation import Segmenter, obstacle_instances

    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    seg = Segmenter.load(args.weights)
    res = BenchResult("perception")
    rng = np.random.default_rng(0)
    load0 = os.getloadavg()[0]
    for (w, h), target in TARGETS_MS.items():
        img = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
        ms = time_ms(lambda img=img: seg(img), repeat=args.repeat, warmup=5)
        res.rows.append(
            Row(f"segmentation {w}x{h}", ms, "ms", target, note=f"{args.threads} threads")
        )
        res.figures[f"seg_{w}x{h}_ms"] = ms
        res.figures[f"seg_{w}x{h}_macs"] = count_macs(seg.model, w, h)
    # a label image with wall above, road below and two obstacles
    lab = np.ones((256, 512), np.uint8)
    lab[150:] = 0
    lab[100:220, 60:160] = 2
    lab[120:200, 300:340] = 2
    inst_ms = time_ms(lambda: obstacle_instances(lab), repeat=args.repeat)
    res.rows.append(Row("obstacle instances 512x256", inst_ms, "ms", note="morphology, components"))
    res.figures["instances_512x256_ms"] = inst_ms
    meta = seg.checkpoint_meta
    params = count_params(seg.model)
    res.figures["seg_params"] = params
    res.rows.append(Row("student parameters", params / 1e6, "M"))
    res.rows.append(Row("student MACs 512x256", res.figures["seg_512x256_macs"] / 1e9, "G"))
    teacher = meta.get("teacher") or {}
    if teacher:
        res.rows.append(Row("teacher parameters", teacher["params"] / 1e6, "M"))
        res.rows.append(Row("teacher MACs 512x256", teacher["macs_512x256"] / 1e9, "G"))
        res.figures["teacher_params"] = teacher["params"]
        res.figures["teacher_512x256_macs"] = teacher["macs_512x256"]
    res.figures["depth_512x256_ms"] = None
    res.figures["depth_256x128_ms"] = None
    res.notes += [
        f"weights: {seg.source}",
        "depth_512x256_ms / depth_256x128_ms: null; the depth model is a later issue",
        f"load average at start {load0:.2f} (other processes slow the timings down)",
    ]
    return res
