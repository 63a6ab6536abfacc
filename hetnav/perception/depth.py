"""Monocular depth (the paper's Step 2): the trained Monodepth-shaped net, then disparity to
metric depth.

:class:`DepthModel` wraps the shipped weights: RGB ``(H, W, 3) uint8`` in, metric depth
``(H, W) float32`` out, numpy only. The image is area-downsampled to the size the net was
trained at (256x128), the left-view disparity ``D`` (a fraction of the image width) is
upsampled bilinearly back to the image's size and converted to depth by one of two
conversions:

* ``geometric``: ``Z = f * b / (D * W) = (f / W) * b / D`` with the focal length ``f`` and
  baseline ``b`` the checkpoint records (the rectified pairs' own geometry);
* ``eq4``: the paper's Eq. 4, ``Z = b1 / (b2 * D + b3) + b4``, fitted by least squares to the
  ground-truth depth of the validation split's pixels within 6 m (:func:`fit_eq4`,
  :func:`calibrate`); ``D`` is clamped to the range of disparities the fit saw. ``b1`` and
  ``b2`` only enter as their ratio, so the fit reports ``b2 = 1`` (the paper's Eq. 7 in
  that form: ``Z = 0.09420 / (D + 0.000367) - 0.7293``).

The weights file records which of the two was more accurate on the validation split
(lower abs rel) as the default; :meth:`DepthModel.sigma_m` is the 1-sigma range error at a
distance, from the validation split's error-versus-distance curve
(:meth:`hetnav.perception.depth_noise.DepthNoiseModel.from_error_bins`).

A weights file (``torch.load(..., weights_only=True)``) holds: ``format``
("hetnav-depth-model"), ``version``, ``arch``, ``model_config``, ``input_size``
``[w, h]``, ``camera`` (focal length at the render and input sizes, baseline, field of
view), ``normalisation``, ``train_config``, ``data_manifest_sha256``, ``data_config``,
``steps``, ``train_time_s``, ``val_metrics``, ``calibration`` (b1..b4, clamp range, default
conversion, validation figures), ``val_error_bins`` and ``state_dict``.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.errors import ModelError

__all__ = [
    "DEFAULT_WEIGHTS",
    "FORMAT",
    "PAPER_EQ7",
    "DepthModel",
    "calibrate",
    "default_weights_path",
    "eq4",
    "fit_eq4",
    "load_default_depth_model",
    "save_depth_model",
]

FORMAT = "hetnav-depth-model"
FORMAT_VERSION = 1
DEFAULT_WEIGHTS = "assets/depth/monodepth.pt"
#: the paper's fit, Eq. 7: Z = 0.05625 / (0.5971 D + 0.000219) - 0.7293
PAPER_EQ7 = (0.05625, 0.5971, 0.000219, -0.7293)
FIT_MAX_DEPTH_M = 6.0
_REQUIRED = ("model_config", "state_dict", "input_size", "normalisation", "camera")


def default_weights_path() -> Path:
    """Path of the shipped weights (``hetnav/assets/depth/monodepth.pt``)."""
    return Path(str(resources.files("hetnav").joinpath(DEFAULT_WEIGHTS)))


# -- the conversion ---------------------------------------------------------------------------
def eq4(d: np.ndarray, b1: float, b2: float, b3: float, b4: float) -> np.ndarray:
    """The paper's Eq. 4, ``Z = b1 / (b2 * D + b3) + b4``."""
    return b1 / (b2 * np.asarray(d, np.float64) + b3) + b4


def fit_eq4(d: np.ndarray, z: np.ndarray) -> tuple[float, float, float, float]:
    """Least-squares fit of Eq. 4 to disparities ``d`` and depths ``z`` (1-D, same length);
    returns ``(b1, b2, b3, b4)`` with ``b2 = 1`` (only ``b1 / b2`` and ``b3 / b2`` are
    determined). The start is the geometric conversion through the data's median."""
    from scipy.optimize import least_squares

    d = np.asarray(d, np.float64).ravel()
    z = np.asarray(z, np.float64).ravel()
    if d.size < 3 or d.size != z.size:
        raise ValueError(f"fit_eq4: need >= 3 matching samples, got {d.size} and {z.size}")
    d_lo = float(d.min())
    scale = float(np.median(d * z))

    def resid(p: np.ndarray) -> np.ndarray:
        a, c, e = p
        return a / (d + c) + e - z

    res = least_squares(
        resid,
        x0=np.array([scale, 0.0, 0.0]),
        bounds=([1e-9, -0.999 * d_lo, -np.inf], [np.inf, np.inf, np.inf]),
        x_scale=np.array([scale, max(d_lo, 1e-4), 1.0]),
        method="trf",
    )
    a, c, e = (float(v) for v in res.x)
    return a, 1.0, c, e


# -- weights ----------------------------------------------------------------------------------
def save_depth_model(path: str | Path, model, cfg, meta: dict[str, Any]) -> dict[str, Any]:
    """Write ``model`` (a :class:`~hetnav.perception.nets.MonodepthNet` of ``cfg``, a
    :class:`~hetnav.config.DepthModelConfig`) with ``meta`` to ``path``; returns the blob."""
    from hetnav.perception.model_io import save_blob

    blob = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "arch": "MonodepthNet",
        "model_config": dataclasses.asdict(cfg),
        **meta,
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
    }
    save_blob(path, blob)
    return blob


class DepthModel:
    """The depth net with its disparity-to-depth conversion, ready for inference.

    Parameters
    ----------
    checkpoint : a weights file's contents
    source : where it came from, for error messages
    fuse : fold batch norm into the convolutions (faster, same outputs to rounding)
    """

    def __init__(self, checkpoint: dict[str, Any], source: str = "weights", *, fuse: bool = True):
        import torch

        from hetnav.config import DepthModelConfig
        from hetnav.perception.model_io import load_state
        from hetnav.perception.nets import MonodepthNet, fuse_batchnorm

        _check_meta(checkpoint, source)
        try:
            cfg = DepthModelConfig(**checkpoint["model_config"])
            cam = checkpoint["camera"]
            self.baseline_m = float(cam["baseline_m"])
            self.focal_ratio = float(cam["focal_px_input"]) / float(checkpoint["input_size"][0])
        except (TypeError, ValueError, KeyError) as exc:
            raise ModelError(f"{source}: bad model_config or camera: {exc}") from None
        net = MonodepthNet(cfg.encoder, cfg.decoder, cfg.max_disparity)
        self.model = load_state(net, checkpoint["state_dict"], source)
        #: the nearest depth the net can report: its largest disparity ``max_disparity``
        #: (0.3 of the width) through the geometric conversion, ``f / W * b / 0.3`` (0.20 m
        #: for the robot camera); anything nearer comes out at least this far
        self.min_depth_m = self.focal_ratio * self.baseline_m / cfg.max_disparity
        if fuse:
            fuse_batchnorm(self.model)  # type: ignore[arg-type]
        self.model.to(memory_format=torch.channels_last)
        self.checkpoint_meta = {k: v for k, v in checkpoint.items() if k != "state_dict"}
        self.input_size: tuple[int, int] = tuple(int(v) for v in checkpoint["input_size"])  # type: ignore[assignment]
        norm = checkpoint["normalisation"]
        self._mean = torch.tensor(norm["mean"], dtype=torch.float32).view(1, 3, 1, 1)
        self._std = torch.tensor(norm["std"], dtype=torch.float32).view(1, 3, 1, 1)
        self.calibration: dict[str, Any] = dict(checkpoint.get("calibration") or {})
        self.conversion: str = str(self.calibration.get("conversion", "geometric"))
        self.error_bins: list[dict[str, Any]] = list(checkpoint.get("val_error_bins") or [])
        self._noise = None
        self.source = source
        #: Monodepth's mirrored-image post-processing in :meth:`disparity`: on where the
        #: weights were calibrated with it (the shipped ones, and stage 1 of ``hetnav train
        #: depth``), off for weights calibrated without it: distilled ones (its stage 2),
        #: which give its output in one pass, and the oldest ones
        self.post_process = bool(self.calibration.get("post_process", False))

    @classmethod
    def load(cls, path: str | Path | None = None, *, fuse: bool = True) -> DepthModel:
        """Load weights from ``path`` (default: the shipped ones). A missing or corrupt file
        raises :class:`~hetnav.errors.ModelError` naming it."""
        from hetnav.perception.model_io import load_blob

        p = Path(path) if path is not None else default_weights_path()
        return cls(load_blob(p, FORMAT, FORMAT_VERSION, _REQUIRED), str(p), fuse=fuse)

    # -- inference ----------------------------------------------------------------------------
    def _net_input(self, rgb: np.ndarray) -> np.ndarray:
        """``rgb (N, H, W, 3) uint8`` area-resampled to the input size."""
        import cv2

        from hetnav.perception.stereo_data import area_downsample

        w_in, h_in = self.input_size
        n, h, w, _ = rgb.shape
        if (w, h) == (w_in, h_in):
            return rgb
        f = w // w_in
        if f * w_in == w and f * h_in == h:
            return np.stack([area_downsample(im, f) for im in rgb])
        return np.stack([cv2.resize(im, (w_in, h_in), interpolation=cv2.INTER_AREA) for im in rgb])

    def disparity(self, rgb: np.ndarray, *, post_process: bool | None = None) -> np.ndarray:
        """Left-view disparity ``(N, h, w) float32`` (fraction of width) at the input size of
        images ``rgb (N, H, W, 3) uint8`` of any size.

        ``post_process`` (default :attr:`post_process`): Monodepth's post-processing (Godard
        et al. 2017, Sect. 4): the net also sees the mirrored image, and the two predictions
        are blended, the mirrored one alone in the leftmost 5 % of the width (where the left
        view sees what the right camera does not, and the plain prediction is unreliable),
        the plain one alone in the rightmost 5 %, their mean in between; one batch of 2N."""
        import torch

        x = _check_batch(rgb)
        x = self._net_input(x)
        pp = self.post_process if post_process is None else post_process
        if pp:
            x = np.concatenate([x, x[:, :, ::-1]])
        with torch.inference_mode():
            t = torch.from_numpy(np.ascontiguousarray(x)).to(torch.float32) / 255.0
            t = ((t.permute(0, 3, 1, 2) - self._mean) / self._std).contiguous(
                memory_format=torch.channels_last
            )
            d = self.model(t)[0][:, 0].numpy()
        if pp:
            n = len(d) // 2
            d = blend_mirrored(d[:n], d[n:, :, ::-1])
        return np.ascontiguousarray(d, dtype=np.float32)

    def to_depth(self, disp: np.ndarray, conversion: str | None = None) -> np.ndarray:
        """Depth [m] of disparities ``disp`` (fractions of width) by ``conversion``
        (``"geometric"`` or ``"eq4"``; default: the checkpoint's choice)."""
        conv = conversion or self.conversion
        d = np.asarray(disp, np.float64)
        if conv == "geometric":
            z = self.focal_ratio * self.baseline_m / np.maximum(d, 1e-6)
        elif conv == "eq4":
            c = self.calibration
            if not c:
                raise ModelError(f"{self.source}: no Eq. 4 fit in these weights")
            d = np.clip(d, c["d_min"], c["d_max"])
            z = eq4(d, c["b1"], c["b2"], c["b3"], c["b4"])
        else:
            raise ValueError(f"conversion must be 'geometric' or 'eq4', got {conv!r}")
        return np.maximum(z, 0.0).astype(np.float32)

    def predict(
        self,
        rgb: np.ndarray,
        *,
        out_size: tuple[int, int] | None = None,
        conversion: str | None = None,
        post_process: bool | None = None,
    ) -> np.ndarray:
        """Metric depth ``(H, W) float32`` of one image ``rgb (H, W, 3) uint8``, at the
        image's size or at ``out_size = (W, H)``; ``post_process`` as in :meth:`disparity`."""
        import cv2

        img = np.asarray(rgb)
        if img.ndim != 3:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got shape {img.shape}")
        w, h = out_size or (img.shape[1], img.shape[0])
        disp = self.disparity(img[None], post_process=post_process)[0]
        if disp.shape != (h, w):
            disp = cv2.resize(disp, (w, h), interpolation=cv2.INTER_LINEAR)
        return self.to_depth(disp, conversion)

    __call__ = predict

    def sigma_m(self, range_m: float) -> float:
        """1-sigma depth error [m] at ``range_m``, from the validation split's error curve of
        obstacle pixels (a relative error linear in range fitted to its bins)."""
        if self._noise is None:
            from hetnav.perception.depth_noise import DepthNoiseModel

            bins = [b for b in self.error_bins if b.get("n", 0) > 0]
            self._noise = DepthNoiseModel.from_error_bins(bins) if bins else DepthNoiseModel()
        return self._noise.sigma_m(range_m)


def blend_mirrored(plain, mirrored):
    """Monodepth's post-processing blend of ``plain`` and ``mirrored`` (the prediction of the
    mirrored image, mirrored back), ``(N, h, w)`` each, numpy arrays or torch tensors (the
    depth training's distillation stage blends its teacher's tensors with it); see
    :meth:`DepthModel.disparity`."""
    w = plain.shape[-1]
    x = (np.arange(w, dtype=np.float32) + 0.5) / w
    left = 1.0 - np.clip(20.0 * (x - 0.05), 0.0, 1.0)  # 1 in the leftmost 5 %, 0 from 10 %
    right = left[::-1]
    if not isinstance(plain, np.ndarray):  # a torch tensor
        import torch

        left, right = torch.from_numpy(left), torch.from_numpy(right.copy())
    mean = 0.5 * (plain + mirrored)
    return right * plain + left * mirrored + (1.0 - left - right) * mean


def _check_meta(blob: dict[str, Any], source: str) -> None:
    """What :class:`DepthModel` reads besides the weights: the camera, the calibration and the
    error curve; :class:`ModelError` names a bad entry."""
    from hetnav.perception.model_io import _numbers, check_input_meta

    check_input_meta(blob, source)
    cam = blob.get("camera")
    if not isinstance(cam, dict) or not _numbers(
        [cam.get("baseline_m"), cam.get("focal_px_input")], 2, positive=True
    ):
        raise ModelError(f"{source}: camera: needs baseline_m and focal_px_input > 0")
    cal = blob.get("calibration") or {}
    if not isinstance(cal, dict):
        raise ModelError(f"{source}: calibration: must be an object")
    if cal and not (
        _numbers([cal.get(k) for k in ("b1", "b2", "b3", "b4", "d_min", "d_max")], 6)
        and cal["d_min"] <= cal["d_max"]
    ):
        raise ModelError(f"{source}: calibration: needs finite b1..b4 and d_min <= d_max")
    if cal.get("conversion", "geometric") not in ("geometric", "eq4"):
        raise ModelError(f"{source}: calibration.conversion: must be geometric or eq4")
    bins = blob.get("val_error_bins") or []
    for k, b in enumerate(bins if isinstance(bins, list) else [None]):
        n = b.get("n", 0) if isinstance(b, dict) else None
        if not _numbers([n], 1) or (
            n > 0
            and not (
                _numbers([b.get("lo_m"), b.get("hi_m"), b.get("mae_m")], 3)
                and 0 <= b["lo_m"] < b["hi_m"]
            )
        ):
            raise ModelError(f"{source}: val_error_bins[{k}]: needs n, 0 <= lo_m < hi_m, mae_m")


def _check_batch(rgb: np.ndarray) -> np.ndarray:
    x = np.asarray(rgb)
    if x.ndim != 4 or x.shape[-1] != 3 or x.dtype != np.uint8:
        raise ValueError(f"rgb must be (N, H, W, 3) uint8, got {x.shape} {x.dtype}")
    return x


def load_default_depth_model() -> DepthModel:
    """The shipped depth model (what fusion uses)."""
    return DepthModel.load()


# -- calibration ------------------------------------------------------------------------------
def calibrate(
    blob: dict[str, Any],
    data_dir: str | Path,
    source: str = "weights",
    *,
    split: str = "val",
    max_pixels: int = 400_000,
    progress: bool = False,
    post_process: bool = True,
) -> dict[str, Any]:
    """Fit Eq. 4 to the ground-truth depth of ``split``'s pixels within 6 m, compare it with
    the geometric conversion and measure the error curve; returns the ``calibration`` and
    ``val_error_bins`` entries of the weights file. Ground truth is used here, after
    training, to calibrate the output, never by the training itself. ``post_process``:
    whether the calibrated model runs Monodepth's mirrored post-processing (recorded in the
    calibration; :attr:`DepthModel.post_process` follows it)."""
    import cv2

    from hetnav.perception.evaluate_depth import DepthErrors
    from hetnav.perception.stereo_data import load_stereo
    from hetnav.types import Label

    model = DepthModel(blob, source)
    model.post_process = post_process
    s = load_stereo(data_dir, split, truth=True, progress=progress)
    if len(s) == 0:
        raise ModelError(f"{data_dir}: the {split} split is empty; cannot fit Eq. 4")
    assert s.depth is not None and s.labels is not None
    h, w = s.depth.shape[1:]
    disps = []
    for i in range(len(s)):
        d = model.disparity(s.left[i : i + 1])[0]
        disps.append(cv2.resize(d, (w, h), interpolation=cv2.INTER_LINEAR))
    disp = np.stack(disps)
    sel = (s.depth > 0) & (s.depth <= FIT_MAX_DEPTH_M)
    dv, zv = disp[sel].astype(np.float64), s.depth[sel].astype(np.float64)
    if dv.size > max_pixels:  # a fixed, even subsample
        idx = np.linspace(0, dv.size - 1, max_pixels).astype(np.int64)
        dv, zv = dv[idx], zv[idx]
    d_min, d_max = (float(v) for v in np.quantile(dv, [0.001, 0.999]))
    b1, b2, b3, b4 = fit_eq4(np.clip(dv, d_min, d_max), zv)
    calib: dict[str, Any] = {
        "b1": b1,
        "b2": b2,
        "b3": b3,
        "b4": b4,
        "d_min": d_min,
        "d_max": d_max,
        "fit_split": split,
        "fit_pixels": int(dv.size),
        "fit_max_depth_m": FIT_MAX_DEPTH_M,
        "post_process": post_process,
    }
    model.calibration = calib
    errs = {}
    for conv in ("eq4", "geometric"):
        e = DepthErrors()
        for i in range(len(s)):
            e.add(model.to_depth(disp[i], conv), s.depth[i], s.labels[i] == int(Label.OBSTACLE))
        errs[conv] = e
        calib[f"abs_rel_{conv}"] = e.figures()["abs_rel"]
        calib[f"delta1_{conv}"] = e.figures()["delta1"]
    best = min(errs, key=lambda k: calib[f"abs_rel_{k}"])
    calib["conversion"] = best
    return {"calibration": calib, "val_error_bins": errs[best].bins()}
