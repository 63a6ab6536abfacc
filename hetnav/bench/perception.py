"""Perception speed: the segmentation student and the depth model at 512x256 and 256x128.

Each time is the median wall time of one full call on one image, with ``--threads`` torch
threads (2 by default, the issues' setting): for segmentation a
:class:`~hetnav.perception.segmentation.Segmenter` call (normalisation, network, softmax,
arg-max, back to numpy), for depth :meth:`~hetnav.perception.depth.DepthModel.predict`
(area-downsampling to the net's 256x128, network, upsampling of the disparity, conversion
to metres), as the weights run it: with Monodepth's post-processing for weights calibrated
with it, like the shipped ones (the net on the image and its mirror image, one batch of two;
then also, as ``depth_WxH_plain_ms``, without it, to show its cost), once per image for
weights calibrated without it (distilled ones). ``depth_net_512x256_ms``
times the depth net alone run at the full 512x256. The obstacle-instance step (morphology
and connected components) is timed separately. A model
whose default weights are not installed is reported as null with a note.
"""

from __future__ import annotations

import argparse

import numpy as np

from hetnav.bench.common import BenchResult, Row, time_ms

__all__ = ["add_arguments", "run"]

#: the issue's speed targets [ms]
TARGETS_MS = {(512, 256): 30.0, (256, 128): 10.0}
DEPTH_TARGETS_MS = {(512, 256): 60.0, (256, 128): 15.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", metavar="FILE", help="weights (default: the shipped student)")
    p.add_argument(
        "--depth-weights", metavar="FILE", help="depth weights (default: the shipped model)"
    )
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--repeat", type=int, default=50, help="timed repetitions per measure")


def run(args: argparse.Namespace) -> BenchResult:
    import os

    import torch

    from hetnav.errors import UsageError
    from hetnav.perception.segmentation import Segmenter

    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    res = BenchResult("perception")
    load0 = os.getloadavg()[0]
    seg = _load(Segmenter.load, args.weights, "segmentation", res)
    if seg is not None:
        _bench_seg(seg, args, res)
    else:
        for w, h in TARGETS_MS:
            res.figures[f"seg_{w}x{h}_ms"] = None
    _bench_depth(args, res)
    res.notes.append(f"load average at start {load0:.2f} (other processes slow the timings down)")
    return res


def _load(loader, path, what: str, res: BenchResult):
    """The model of ``path``, or of the default weights; None (and a note) when the default
    weights are not installed. An explicit ``path`` that fails to load is an error."""
    from hetnav.errors import ModelError

    try:
        return loader(path)
    except ModelError as exc:
        if path is not None or "not found" not in str(exc):
            raise
        res.notes.append(f"{what}: {exc}; its figures are null")
        return None


def _bench_seg(seg, args: argparse.Namespace, res: BenchResult) -> None:
    from hetnav.perception.model_io import count_macs, count_params
    from hetnav.perception.segmentation import obstacle_instances

    rng = np.random.default_rng(0)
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
    res.notes.append(f"weights: {seg.source}")


def _bench_depth(args: argparse.Namespace, res: BenchResult) -> None:
    import torch

    from hetnav.perception.depth import DepthModel
    from hetnav.perception.model_io import count_macs, count_params

    for w, h in DEPTH_TARGETS_MS:
        res.figures[f"depth_{w}x{h}_ms"] = None
    res.figures["depth_net_512x256_ms"] = None
    model = _load(DepthModel.load, args.depth_weights, "depth", res)
    if model is None:
        return
    rng = np.random.default_rng(1)
    for (w, h), target in DEPTH_TARGETS_MS.items():
        img = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
        ms = time_ms(lambda img=img: model.predict(img), repeat=args.repeat, warmup=5)
        w_in, h_in = model.input_size
        res.rows.append(
            Row(
                f"depth {w}x{h}",
                ms,
                "ms",
                target,
                note=f"{args.threads} threads, net at {w_in}x{h_in}, "
                + ("post-processed: 2 images" if model.post_process else "one pass"),
            )
        )
        res.figures[f"depth_{w}x{h}_ms"] = ms
        if model.post_process:  # its cost, measured beside it
            ms = time_ms(
                lambda img=img: model.predict(img, post_process=False),
                repeat=args.repeat,
                warmup=5,
            )
            res.rows.append(
                Row(f"  depth {w}x{h} without post-processing", ms, "ms", note="net run once")
            )
            res.figures[f"depth_{w}x{h}_plain_ms"] = ms
    x = torch.zeros(1, 3, 256, 512).contiguous(memory_format=torch.channels_last)

    def net_full() -> None:
        with torch.inference_mode():
            model.model(x)

    ms = time_ms(net_full, repeat=args.repeat, warmup=5)
    res.rows.append(Row("depth net alone at 512x256", ms, "ms", note=f"{args.threads} threads"))
    res.figures["depth_net_512x256_ms"] = ms
    res.figures["depth_params"] = count_params(model.model)
    res.figures["depth_256x128_macs"] = count_macs(model.model, 256, 128)
    res.rows.append(Row("depth parameters", res.figures["depth_params"] / 1e6, "M"))
    res.rows.append(Row("depth MACs 256x128", res.figures["depth_256x128_macs"] / 1e9, "G"))
    res.notes.append(f"depth weights: {model.source}")
