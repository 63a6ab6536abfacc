"""Building, saving and loading the segmentation nets; their size in parameters and MACs.

A weights file is a ``torch.save`` of plain containers and tensors only, so it loads with
``torch.load(..., weights_only=True)``::

    format, version     "hetnav-seg-model", 1
    arch                "FasterSegNet"
    model_config        SegModelConfig as a dict (classes, stem, widths, depths, head)
    classes             class names, in output-channel order
    label_values        the hetnav.types.Label value of each class
    input_size          [width, height] the net was trained for (512x256)
    normalisation       {"mean": [r, g, b], "std": [r, g, b]} on RGB scaled to [0, 1]
    train_config        SegTrainConfig as a dict (every training option)
    data_manifest_sha256, data_config   the data set it was trained on
    stage, steps, train_time_s, val_metrics
    state_dict          the weights
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any

import torch
from torch import nn

from hetnav.config import SegModelConfig
from hetnav.errors import ModelError
from hetnav.fileio import atomic_path
from hetnav.perception.nets.fasterseg import FasterSegNet
from hetnav.types import Label
from hetnav.values import is_finite_number

__all__ = [
    "FORMAT",
    "MEAN",
    "STD",
    "build_model",
    "count_macs",
    "count_params",
    "label_values",
    "load_blob",
    "load_checkpoint",
    "load_state",
    "model_from_checkpoint",
    "save_blob",
    "save_checkpoint",
]

FORMAT = "hetnav-seg-model"
FORMAT_VERSION = 1
#: input normalisation of RGB in [0, 1], recorded in every checkpoint
MEAN = (0.5, 0.5, 0.5)
STD = (0.25, 0.25, 0.25)


def label_values(classes: tuple[str, ...]) -> list[int]:
    """The :class:`~hetnav.types.Label` value of each class name (``"road"`` -> 0)."""
    out = []
    for name in classes:
        try:
            lab = Label[name.upper()]
        except KeyError:
            known = ", ".join(x.name.lower() for x in Label if x != Label.VOID)
            raise ModelError(f"unknown class {name!r} (the simulator labels {known})") from None
        if lab == Label.VOID:
            raise ModelError("class 'void' is the ignore label, not a class")
        out.append(int(lab))
    return out


def build_model(cfg: SegModelConfig) -> FasterSegNet:
    """A freshly initialised :class:`FasterSegNet` of ``cfg``."""
    return FasterSegNet(
        len(cfg.classes),
        stem=cfg.stem,
        widths=cfg.widths,
        depths=cfg.depths,
        head=cfg.head,
        refine=cfg.refine,
    )


def count_params(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def count_macs(model: nn.Module, width: int, height: int) -> int:
    """Multiply-adds of one inference forward pass at ``width x height`` (convolutions, which
    are all but a fraction of a percent; batch norm and interpolation are not counted)."""
    total = 0

    def hook(mod: nn.Conv2d, _inp: Any, out: torch.Tensor) -> None:
        nonlocal total
        k = mod.kernel_size[0] * mod.kernel_size[1] * mod.in_channels // mod.groups
        total += int(out.numel()) * k

    was_training = model.training
    model.eval()
    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    try:
        with torch.inference_mode():
            model(torch.zeros(1, 3, height, width))
    finally:
        for h in handles:
            h.remove()
        model.train(was_training)
    return total


def save_blob(path: str | Path, blob: dict[str, Any]) -> str:
    """``torch.save`` a weights file's contents (plain containers and tensors) to ``path``
    atomically; returns the file's SHA-256."""
    p = Path(path)
    with atomic_path(p) as tmp:
        torch.save(blob, tmp)
    return hashlib.sha256(p.read_bytes()).hexdigest()


def load_blob(
    path: str | Path, fmt: str, version: int, required: tuple[str, ...]
) -> dict[str, Any]:
    """Read a weights file of format ``fmt`` with ``weights_only=True``; :class:`ModelError`
    names a missing, unreadable, foreign or incomplete file."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"{p}: model weights not found")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{p}: corrupt or unreadable weights file ({reason[:120]})") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ModelError(f"{p}: not a {fmt} weights file")
    if blob.get("version") != version:
        raise ModelError(f"{p}: weights format version {blob.get('version')}, expected {version}")
    for key in required:
        if key not in blob:
            raise ModelError(f"{p}: weights file lacks {key!r}")
    return blob


def _numbers(v: Any, n: int, *, positive: bool = False) -> bool:
    """``v`` is a list (or tuple) of ``n`` finite numbers (each > 0 with ``positive``)."""
    if not isinstance(v, list | tuple) or len(v) != n:
        return False
    return all(is_finite_number(x) and (not positive or x > 0) for x in v)


def check_input_meta(blob: dict[str, Any], source: str) -> None:
    """The entries both wrappers read before the net: ``input_size`` ``[w, h]`` and
    ``normalisation`` ``{"mean", "std"}``; :class:`ModelError` names a bad one."""
    size = blob.get("input_size")
    if not (
        isinstance(size, list | tuple)
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and 8 <= v <= 8192 for v in size)
    ):
        raise ModelError(f"{source}: input_size: must be [width, height] in 8..8192, got {size!r}")
    norm = blob.get("normalisation")
    if not (
        isinstance(norm, dict)
        and _numbers(norm.get("mean"), 3)
        and _numbers(norm.get("std"), 3, positive=True)
    ):
        raise ModelError(
            f"{source}: normalisation: must be {{mean: 3 numbers, std: 3 numbers > 0}}"
        )


def check_seg_meta(blob: dict[str, Any], source: str) -> None:
    """What :class:`~hetnav.perception.segmentation.Segmenter` reads besides the weights."""
    check_input_meta(blob, source)
    mc = blob.get("model_config")
    classes = mc.get("classes") if isinstance(mc, dict) else None
    if not isinstance(classes, list | tuple) or not all(isinstance(c, str) for c in classes):
        raise ModelError(f"{source}: model_config.classes: must be a list of class names")
    values = blob.get("label_values", list(range(len(classes))))
    known = {int(x) for x in Label}
    if (
        not isinstance(values, list | tuple)
        or len(values) != len(classes)
        or not all(isinstance(v, int) and not isinstance(v, bool) and v in known for v in values)
    ):
        raise ModelError(
            f"{source}: label_values: must be one label value per class, got {values!r}"[:200]
        )


def save_checkpoint(path: str | Path, model: nn.Module, cfg: SegModelConfig, **meta: Any) -> str:
    """Write ``model``'s weights with their metadata to ``path`` (atomically); returns the
    file's SHA-256."""
    blob = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "arch": "FasterSegNet",
        "model_config": dataclasses.asdict(cfg),
        "classes": list(cfg.classes),
        "label_values": label_values(cfg.classes),
        "normalisation": {"mean": list(MEAN), "std": list(STD)},
        **meta,
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
    }
    return save_blob(path, blob)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a weights file with ``weights_only=True``; :class:`ModelError` names a missing,
    unreadable or foreign file."""
    return load_blob(
        path, FORMAT, FORMAT_VERSION, ("model_config", "state_dict", "input_size", "normalisation")
    )


def load_state(model: nn.Module, state_dict: Any, source: str) -> nn.Module:
    """``model`` with ``state_dict`` loaded, in eval mode; :class:`ModelError` when the
    weights do not fit it."""
    try:
        model.load_state_dict(state_dict)
    except (RuntimeError, KeyError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0][:160]
        raise ModelError(f"{source}: weights do not fit the network ({first})") from None
    return model.eval()


def model_from_checkpoint(blob: dict[str, Any], source: str = "weights") -> FasterSegNet:
    """The network of a loaded checkpoint, in eval mode; :class:`ModelError` when the weights
    do not fit the recorded architecture."""
    try:
        cfg = SegModelConfig(**blob["model_config"])
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{source}: bad model_config: {exc}") from None
    return load_state(build_model(cfg), blob["state_dict"], source)  # type: ignore[return-value]
