"""A depth source for fusion that needs no net: ground truth corrupted the way our monocular
depth is, per :class:`~hetnav.config.DepthNoiseConfig`, calibrated against the shipped
Monodepth.

The model has three parts, which is how a monocular net errs on an obstacle:

* one scale error per object: the object's depth is multiplied by ``1 + bias_rel + e`` with
  ``e ~ N(0, sigma(z) / z)``, ``sigma(z) = abs_sigma_m + rel_sigma_0 z + rel_sigma_per_m z^2``
  at the object's median depth ``z`` (so the object's range error, in metres, has the median
  ``bias_rel z`` and the standard deviation ``sigma(z)``);
* a smooth error over its shape (a bulge, a tilt, an edge that leans towards the wall
  behind): white noise over the object, Gaussian-filtered with a sigma of
  ``shape_corr_frac`` of the image width, centred on its median and scaled to the robust
  spread ``shape_abs_sigma_m + shape_rel_sigma z`` [m] over the object's pixels;
* independent relative noise ``pixel_rel_sigma`` on every pixel.

**Calibration** (:func:`calibrate_noise`, ``hetnav train noise``): the depth net runs on
the validation and test splits of the stereo data set, pooled (neither trains the net; one
split alone holds too few objects: fitted on either, the model misses the other's error at
1 m or at 3-5 m by half), and is compared with their ground truth at the net's own
resolution; the out-of-distribution split is kept for a held-out check (``check``). Each
connected region of obstacle pixels (4-connected, at least ``min_pixels``) is one object,
with its median true depth ``z_k``, its scale error ``e_k = median(predicted / true) - 1``
and its residual ``r = predicted / true - (1 + e_k)``.

* ``bias_rel = median_k(e_k)`` (robust: a few objects are off by a factor of several, where
  the net gives a thin leg the depth of the wall behind it);
* ``sigma(z)``: the absolute deviations ``a_k = |e_k - bias_rel| z_k`` have the mean
  ``sqrt(2 / pi) sigma(z_k)`` for a Gaussian, so ``sqrt(pi / 2) a_k`` is fitted by
  non-negative least squares on ``(1, z, z^2)``: a Gaussian matched to the mean absolute
  deviation, not to the root mean square, which those few objects would dominate;
* ``pixel_rel_sigma``: the part of ``r`` that is independent from pixel to pixel.
  Horizontal neighbours' differences of independent noise of sigma ``s`` have the sigma
  ``s sqrt(2)`` and a smooth field has almost none, so ``s = 1.4826 median|dr| / sqrt(2)``;
* the shape spread: each object's robust spread of ``r`` (1.4826 MAD), less the independent
  noise in quadrature, times ``z_k``, fitted by non-negative least squares on ``(1, z)``
  (the mean object, as for the scale error);
* ``shape_corr_frac``: a Gaussian-filtered field's correlation at lag ``L`` is
  ``exp(-L^2 / (4 sigma^2))``, which gives a sigma per object from its residual's
  correlations at 2, 4 and 8 pixels. Median-centred on a small object, a field looks
  shorter than it is, so the median over objects is matched by indirect inference: fields
  of trial sigmas are drawn on the measured objects' own masks and measured the same way.

The shipped calibration (``hetnav/assets/depth/noise_model.json``) records the weights it
was measured for (file name and SHA-256; a test fails when they are not the shipped ones),
the data set, the fitted config and the measured and modelled range error per 1 m bin.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import DepthNoiseConfig
from hetnav.errors import ModelError
from hetnav.values import is_finite_number, short_repr

__all__ = [
    "NOISE_FORMAT",
    "DepthNoiseModel",
    "ObjectErrors",
    "calibrate_noise",
    "default_noise_path",
    "error_table",
    "fit_noise",
    "object_errors",
    "read_calibration",
]

NOISE_FORMAT = "hetnav-depth-noise"
NOISE_FORMAT_VERSION = 1
DEFAULT_NOISE = "assets/depth/noise_model.json"
#: 1.4826 * MAD is the standard deviation of a Gaussian
_MAD_TO_SIGMA = 1.4826
#: a calibration's values beyond this are a damaged file (a sigma of 1 km or 1000 x range)
_MAX_CONFIG_VALUE = 1000.0


def default_noise_path() -> Path:
    """Path of the shipped calibration (``hetnav/assets/depth/noise_model.json``)."""
    return Path(str(resources.files("hetnav").joinpath(DEFAULT_NOISE)))


@dataclass(frozen=True)
class DepthNoiseModel:
    """``apply`` corrupts a ground-truth depth image; ``sigma_m`` is its range sigma.

    ``DepthNoiseModel()`` has the uncalibrated defaults of :class:`DepthNoiseConfig`;
    :meth:`load` reads a calibration (the shipped one: the noise of the shipped Monodepth)."""

    config: DepthNoiseConfig = DepthNoiseConfig()

    @classmethod
    def load(cls, path: str | Path | None = None) -> DepthNoiseModel:
        """The calibrated model of ``path`` (default: the shipped calibration); a missing or
        malformed file raises :class:`~hetnav.errors.ModelError` naming it and the field."""
        return cls(read_calibration(path)[1])

    def spread_m(self, z: np.ndarray | float) -> np.ndarray | float:
        """Standard deviation [m] of an object's range error about its bias at depth ``z``."""
        c = self.config
        z = np.asarray(z, dtype=np.float64)
        return c.abs_sigma_m + c.rel_sigma_0 * z + c.rel_sigma_per_m * z * z

    def shape_spread_m(self, z: np.ndarray | float) -> np.ndarray | float:
        """Robust spread [m] of the smooth error field over an object at depth ``z``."""
        c = self.config
        return c.shape_abs_sigma_m + c.shape_rel_sigma * np.asarray(z, dtype=np.float64)

    def rel_sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        """Standard deviation of an object's relative scale error at depth ``z`` (> 0)."""
        return self.spread_m(z) / np.asarray(z, dtype=np.float64)

    def sigma_m(self, z: float) -> float:
        """Root mean square error [m] of a part of an object (the scan plane's slice of it)
        at depth ``z`` [m]: its bias, its scale spread and its shape spread together (what a
        filter that takes the measurement as unbiased should assume)."""
        b = self.config.bias_rel * z
        return float(math.hypot(b, float(self.spread_m(z)), float(self.shape_spread_m(z))))

    def apply(
        self, depth: np.ndarray, instances: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Noisy copy of ``depth (H, W) float32``: each instance of ``instances (H, W)``
        (values >= 0) gets one scale error (with the bias) and its smooth shape error, and
        every pixel its own relative noise. Same ``rng`` state, same output."""
        c = self.config
        d = np.asarray(depth, dtype=np.float64)
        inst = np.asarray(instances)
        valid = d > 0
        scale = np.ones_like(d)
        ids = np.unique(inst[valid & (inst >= 0)])
        draws = rng.standard_normal(len(ids))
        shaped = c.shape_abs_sigma_m > 0 or c.shape_rel_sigma > 0
        for k, i in enumerate(ids):
            m = valid & (inst == i)
            z = float(np.median(d[m]))
            scale[m] = 1.0 + c.bias_rel + float(self.rel_sigma(z)) * draws[k]
            if shaped:
                field = _smooth_field(m, c.shape_corr_frac * d.shape[1], rng)
                scale[m] += float(self.shape_spread_m(z)) / z * field
        pix = rng.standard_normal(d.shape) * c.pixel_rel_sigma
        out = np.where(valid, d * np.maximum(scale + pix, 0.05), 0.0)
        return out.astype(np.float32)

    @classmethod
    def from_error_bins(
        cls, bins: Sequence[dict], *, pixel_rel_sigma: float = 0.01
    ) -> DepthNoiseModel:
        """Fit ``rel_sigma(z) = a + b z`` to a measured per-pixel error curve: ``bins`` as the
        depth evaluation writes them (``lo_m``, ``hi_m``, ``mae_m``), mean absolute error of a
        Gaussian being ``sigma * sqrt(2 / pi)``."""
        z = np.array([(b["lo_m"] + b["hi_m"]) / 2 for b in bins], dtype=np.float64)
        rel = np.array([b["mae_m"] for b in bins], dtype=np.float64) / np.sqrt(2 / np.pi) / z
        A = np.stack([np.ones_like(z), z], axis=-1)
        (a, b), *_ = np.linalg.lstsq(A, rel, rcond=None)
        cfg = DepthNoiseConfig(
            rel_sigma_0=max(float(a), 0.0),
            rel_sigma_per_m=max(float(b), 0.0),
            pixel_rel_sigma=pixel_rel_sigma,
        )
        return cls(cfg)


def _smooth_field(mask: np.ndarray, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth random field on the pixels of ``mask`` (in its row-major order): white
    noise over the mask's bounding box, Gaussian-filtered with ``sigma_px``, then centred on
    its median and scaled to a robust spread (1.4826 MAD) of 1 over the mask."""
    import cv2

    rows, cols = np.nonzero(mask)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    pad = int(math.ceil(3 * sigma_px))
    noise = rng.standard_normal((r1 - r0 + 2 * pad, c1 - c0 + 2 * pad))
    if sigma_px > 0:
        noise = cv2.GaussianBlur(noise, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    f = noise[pad : pad + r1 - r0, pad : pad + c1 - c0][mask[r0:r1, c0:c1]]
    f = f - np.median(f)
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(f)))
    return f / spread if spread > 0 else np.zeros_like(f)


# -- calibration ------------------------------------------------------------------------------
@dataclass
class ObjectErrors:
    """Per-object scale errors and within-object neighbour differences, gathered over
    images (:func:`object_errors`)."""

    depth_m: list[float] = dataclasses.field(default_factory=list)
    scale_err: list[float] = dataclasses.field(default_factory=list)
    diffs: list[np.ndarray] = dataclasses.field(default_factory=list)
    #: robust spread (1.4826 MAD) of each object's residual, relative
    shape_spread: list[float] = dataclasses.field(default_factory=list)
    #: correlation length of each object's residual: a Gaussian filter's sigma [px] (NaN:
    #: too small an object to tell)
    corr_px: list[float] = dataclasses.field(default_factory=list)
    #: each object's mask, cropped to its bounding box (for :func:`_indirect_corr_px`)
    masks: list[np.ndarray] = dataclasses.field(default_factory=list)
    image_width_px: int = 0

    def __len__(self) -> int:
        return len(self.depth_m)


def object_errors(
    pred: np.ndarray,
    truth: np.ndarray,
    obstacle: np.ndarray,
    into: ObjectErrors,
    *,
    min_pixels: int = 50,
    max_depth_m: float = 6.0,
) -> ObjectErrors:
    """Add the objects of one image to ``into``: ``pred`` and ``truth`` depth ``(H, W)``
    [m] and the ``obstacle`` mask, all at one resolution."""
    import cv2

    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    if p.shape != t.shape or np.shape(obstacle) != t.shape:
        raise ValueError(f"shapes differ: pred {p.shape}, truth {t.shape}, mask {obstacle.shape}")
    ok = np.asarray(obstacle, bool) & (t > 0) & (t <= max_depth_m) & np.isfinite(p) & (p > 0)
    n, cc = cv2.connectedComponents(ok.astype(np.uint8), connectivity=4)
    ratio = np.where(ok, p / np.where(ok, t, 1.0), np.nan)
    for k in range(1, n):
        m = cc == k
        if int(m.sum()) < min_pixels:
            continue
        e = float(np.median(ratio[m])) - 1.0
        into.depth_m.append(float(np.median(t[m])))
        into.scale_err.append(e)
        r = np.where(m, ratio - (1.0 + e), np.nan)
        d = r[:, 1:] - r[:, :-1]
        into.diffs.append(d[np.isfinite(d)])
        v = r[m]
        into.shape_spread.append(_MAD_TO_SIGMA * float(np.median(np.abs(v - np.median(v)))))
        into.corr_px.append(_corr_length_px(r))
        rows, cols = np.nonzero(m)
        into.masks.append(m[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1].copy())
    into.image_width_px = int(t.shape[1])
    return into


#: lags [px] at which a residual's correlation is measured
_CORR_LAGS = (2, 4, 8)


def _corr_length_px(r: np.ndarray) -> float:
    """The sigma [px] of the Gaussian filter whose white-noise output has the correlations of
    ``r`` (NaN outside the object) at :data:`_CORR_LAGS`, along rows and columns: such a
    field's correlation at lag ``L`` is ``exp(-L^2 / (4 sigma^2))``; the median over lags."""
    est = []
    for lag in _CORR_LAGS:
        for a, b in ((r[:, :-lag], r[:, lag:]), (r[:-lag], r[lag:])):
            ok = np.isfinite(a) & np.isfinite(b)
            if ok.sum() < 20:
                continue
            x, y = a[ok], b[ok]
            den = float(np.sqrt(((x - x.mean()) ** 2).sum() * ((y - y.mean()) ** 2).sum()))
            rho = float(((x - x.mean()) * (y - y.mean())).sum()) / den if den > 0 else 0.0
            if 0.0 < rho < 1.0:
                est.append(lag / math.sqrt(-4.0 * math.log(rho)))
    return float(np.median(est)) if est else math.nan


def _median_corr_px(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _indirect_corr_px(errs: ObjectErrors, pixel: float, spread: np.ndarray) -> float:
    """The filter sigma [px] of the smooth field, by indirect inference: on objects of the
    measured shape, a median-centred field (what :func:`object_errors` sees) looks shorter
    than it is, the more so the smaller the object. So fields of trial sigmas are drawn on
    the measured objects' own masks, with their spreads and the independent pixel noise,
    measured the same way, and the sigma whose median estimate equals the measured median
    is returned (interpolated; 0 where none could be measured). Seeded: deterministic."""
    target = _median_corr_px(errs.corr_px)
    if not math.isfinite(target) or target <= 0:
        return 0.0
    trials = target * np.geomspace(0.5, 4.0, 16)
    got = []
    for sig in trials:
        rng = np.random.default_rng(0)
        est = []
        for mask, sp in zip(errs.masks, spread, strict=True):
            f = np.full(mask.shape, np.nan)
            f[mask] = sp * _smooth_field(mask, float(sig), rng)
            f[mask] += pixel * rng.standard_normal(int(mask.sum()))
            est.append(_corr_length_px(f))
        got.append(_median_corr_px(est))
    got_a = np.maximum.accumulate(np.nan_to_num(np.asarray(got), nan=0.0))  # monotone
    return float(np.interp(target, got_a, trials))


def fit_noise(errs: ObjectErrors) -> DepthNoiseConfig:
    """The :class:`DepthNoiseConfig` of the measured ``errs`` (the module's calibration)."""
    from scipy.optimize import nnls

    if len(errs) < 3:
        raise ModelError(f"only {len(errs)} objects measured; the noise fit needs at least 3")
    z = np.asarray(errs.depth_m, dtype=np.float64)
    e = np.asarray(errs.scale_err, dtype=np.float64)
    bias = float(np.median(e))
    a = np.abs(e - bias) * z * math.sqrt(math.pi / 2)
    (c0, c1, c2), _ = nnls(np.stack([np.ones_like(z), z, z * z], axis=-1), a)
    d = np.concatenate(errs.diffs) if errs.diffs else np.zeros(0)
    pixel = _MAD_TO_SIGMA * float(np.median(np.abs(d))) / math.sqrt(2) if d.size else 0.0
    # the smooth part: each object's residual spread less the independent noise, in metres
    sp = np.asarray(errs.shape_spread, dtype=np.float64)
    shape_m = np.sqrt(np.maximum(sp**2 - pixel**2, 0.0)) * z
    (s0, s1), _ = nnls(np.stack([np.ones_like(z), z], axis=-1), shape_m)
    frac = _indirect_corr_px(errs, pixel, sp) / max(errs.image_width_px, 1)
    return DepthNoiseConfig(
        abs_sigma_m=float(c0),
        rel_sigma_0=float(c1),
        rel_sigma_per_m=float(c2),
        bias_rel=bias,
        pixel_rel_sigma=pixel,
        shape_abs_sigma_m=float(s0),
        shape_rel_sigma=float(s1),
        shape_corr_frac=min(frac, 1.0),
    )


def error_table(errs: ObjectErrors, model: DepthNoiseModel, bin_m: float = 1.0) -> list[dict]:
    """Measured and modelled range error of the objects per ``bin_m`` bin of depth: ``n``,
    ``median_scale_err`` (measured), ``mae_m`` (measured mean absolute range error),
    ``model_mae_m`` (the model's, at the bin's objects' depths)."""
    from scipy.special import erf

    z = np.asarray(errs.depth_m, dtype=np.float64)
    e = np.asarray(errs.scale_err, dtype=np.float64)
    c = model.config
    out = []
    for lo in np.arange(0.0, max(float(z.max(initial=0.0)), bin_m), bin_m):
        sel = (z >= lo) & (z < lo + bin_m)
        if not sel.any():
            continue
        zs = z[sel]
        # E|mu + s N| of the model's Gaussian, at each object's depth
        mu, s = c.bias_rel * zs, np.maximum(np.asarray(model.spread_m(zs)), 1e-12)
        mae_model = s * math.sqrt(2 / math.pi) * np.exp(-(mu**2) / (2 * s**2)) + mu * erf(
            mu / (s * math.sqrt(2))
        )
        out.append(
            {
                "lo_m": round(float(lo), 6),
                "hi_m": round(float(lo + bin_m), 6),
                "n": int(sel.sum()),
                "median_scale_err": float(np.median(e[sel])),
                "mae_m": float(np.mean(np.abs(e[sel]) * zs)),
                "model_mae_m": float(np.mean(mae_model)),
            }
        )
    return out


def calibrate_noise(
    weights: str | Path | None,
    data_dir: str | Path,
    *,
    split: str | Sequence[str] = ("val", "test"),
    check_split: str | None = "ood",
    min_pixels: int = 50,
    progress: bool = False,
) -> dict[str, Any]:
    """Measure the depth model of ``weights`` (default: the shipped one) on ``split`` (one
    split or several, pooled) of the stereo data set ``data_dir`` and fit the noise model to
    it; returns the calibration file's contents (see the module docstring). ``check_split``
    (skipped where None, among ``split`` or absent from the data set): a held-out split on
    which the fitted model's range error per bin is compared with the net's (``check``)."""
    from hetnav.perception.datasets import manifest_hash
    from hetnav.perception.depth import DepthModel, default_weights_path
    from hetnav.perception.stereo_data import read_stereo_manifest

    wpath = Path(weights) if weights is not None else default_weights_path()
    model = DepthModel.load(wpath)
    splits = [split] if isinstance(split, str) else list(split)
    errs, pairs, size = ObjectErrors(), 0, [0, 0]
    for name in splits:
        n, size = _measure_split(model, data_dir, name, min_pixels, progress, errs)
        pairs += n
    cfg = fit_noise(errs)
    out: dict[str, Any] = {
        "format": NOISE_FORMAT,
        "version": NOISE_FORMAT_VERSION,
        "weights": {
            "file": wpath.name,
            "sha256": hashlib.sha256(wpath.read_bytes()).hexdigest(),
        },
        "data_manifest_sha256": manifest_hash(data_dir),
        "split": "+".join(splits),
        "pairs": pairs,
        "objects": len(errs),
        "min_pixels": min_pixels,
        "resolution": size,
        "config": dataclasses.asdict(cfg),
        "bins": error_table(errs, DepthNoiseModel(cfg)),
    }
    present = read_stereo_manifest(data_dir)["splits"]
    if check_split is not None and check_split not in splits and check_split in present:
        held = ObjectErrors()
        n, _ = _measure_split(model, data_dir, check_split, min_pixels, progress, held)
        out["check"] = {
            "split": check_split,
            "pairs": n,
            "objects": len(held),
            "bins": error_table(held, DepthNoiseModel(cfg)),
        }
    return out


def _measure_split(
    model, data_dir: str | Path, split: str, min_pixels: int, progress: bool, errs: ObjectErrors
) -> tuple[int, list[int]]:
    """Add the objects' errors of ``model`` on ``split`` to ``errs``; returns the split's
    number of pairs and the net's ``[width, height]``."""
    import cv2
    from tqdm import tqdm

    from hetnav.perception.stereo_data import load_stereo
    from hetnav.types import Label

    s = load_stereo(data_dir, split, truth=True, progress=progress)
    if len(s) == 0:
        raise ModelError(f"{data_dir}: the {split} split is empty; nothing to calibrate on")
    assert s.depth is not None and s.labels is not None
    h = w = 0
    for i in tqdm(range(len(s)), desc=f"noise on {split}", disable=not progress):
        pred = model.predict(s.left[i])
        h, w = pred.shape
        truth = cv2.resize(s.depth[i], (w, h), interpolation=cv2.INTER_NEAREST)
        lab = cv2.resize(s.labels[i], (w, h), interpolation=cv2.INTER_NEAREST)
        object_errors(pred, truth, lab == int(Label.OBSTACLE), errs, min_pixels=min_pixels)
    return len(s), [int(w), int(h)]


def read_calibration(path: str | Path | None = None) -> tuple[dict[str, Any], DepthNoiseConfig]:
    """``(contents, config)`` of a calibration file; :class:`ModelError` names the file and
    the field that is wrong."""
    p = Path(path) if path is not None else default_noise_path()
    try:
        blob = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(f"{p}: depth-noise calibration not found") from None
    except OSError as exc:
        raise ModelError(f"{p}: cannot read: {exc.strerror}") from None
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError, JSONDecodeError, int limit
        raise ModelError(f"{p}: not a depth-noise calibration (invalid JSON: {exc})") from None
    if not isinstance(blob, dict) or blob.get("format") != NOISE_FORMAT:
        raise ModelError(f"{p}: format: not a depth-noise calibration ({NOISE_FORMAT!r})")
    if blob.get("version") != NOISE_FORMAT_VERSION:
        raise ModelError(
            f"{p}: version: {short_repr(blob.get('version'))} is not {NOISE_FORMAT_VERSION}"
        )
    cfg = blob.get("config")
    if not isinstance(cfg, dict):
        raise ModelError(f"{p}: config: missing or not an object")
    fields = {f.name for f in dataclasses.fields(DepthNoiseConfig)}
    for k, v in cfg.items():
        if k not in fields:
            raise ModelError(f"{p}: config.{k}: unknown field")
        if not is_finite_number(v) or abs(v) > _MAX_CONFIG_VALUE:
            raise ModelError(
                f"{p}: config.{k}: expected a finite number of magnitude at most "
                f"{_MAX_CONFIG_VALUE:g}, got {short_repr(v)}"
            )
    try:
        return blob, DepthNoiseConfig(**{k: float(v) for k, v in cfg.items()})
    except ValueError as exc:  # the config's own range checks
        raise ModelError(f"{p}: config: {exc}") from None
