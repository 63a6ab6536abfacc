"""The depth-noise model and its calibration against the depth model
(:mod:`hetnav.perception.depth_noise`, ``hetnav train noise``)."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from hetnav.config import DepthNoiseConfig
from hetnav.errors import ModelError
from hetnav.perception.depth_noise import (
    DepthNoiseModel,
    ObjectErrors,
    default_noise_path,
    error_table,
    fit_noise,
    object_errors,
    read_calibration,
)

KNOWN = DepthNoiseConfig(
    rel_sigma_0=0.10,
    rel_sigma_per_m=0.02,
    pixel_rel_sigma=0.02,
    abs_sigma_m=0.20,
    bias_rel=0.08,
    shape_abs_sigma_m=0.05,
    shape_rel_sigma=0.08,
    shape_corr_frac=0.03,
)


def _scenes(model: DepthNoiseModel, n_images: int, seed: int = 1) -> ObjectErrors:
    """Images (256x128, the net's size) of four flat obstacles each, as many pixels tall and
    wide as obstacles of 0.6 x 1.2 m at drawn depths, before a far wall; corrupted by
    ``model`` and measured."""
    rng = np.random.default_rng(seed)
    errs = ObjectErrors()
    for _ in range(n_images):
        depth = np.full((128, 256), 8.0, np.float32)
        inst = np.full((128, 256), -1)
        for k in range(4):
            z = rng.uniform(0.6, 6.0)
            w = int(np.clip(60 / z, 10, 58))
            box = (slice(8, 8 + min(2 * w, 112)), slice(4 + 62 * k, 4 + 62 * k + w))
            depth[box] = z
            inst[box] = k
        object_errors(model.apply(depth, inst, rng), depth, inst >= 0, errs)
    return errs


def test_the_fit_recovers_a_known_noise_model():
    errs = _scenes(DepthNoiseModel(KNOWN), 250)
    assert len(errs) == 1000 and errs.image_width_px == 256
    got = DepthNoiseModel(fit_noise(errs))
    want = DepthNoiseModel(KNOWN)
    for z in (1.0, 3.0, 5.0):  # the spread curves, not their coefficients, are identified
        assert got.spread_m(z) == pytest.approx(want.spread_m(z), rel=0.10), z
        assert got.shape_spread_m(z) == pytest.approx(want.shape_spread_m(z), rel=0.10), z
    assert got.config.bias_rel == pytest.approx(KNOWN.bias_rel, abs=0.015)
    # the smooth field adds a little to neighbours' differences
    assert got.config.pixel_rel_sigma == pytest.approx(KNOWN.pixel_rel_sigma, rel=0.15)
    # a median-centred field on a small object looks shorter than it is: the direct estimate
    # is a third short, the indirect inference recovers it
    assert np.nanmedian(errs.corr_px) / 256 < 0.8 * KNOWN.shape_corr_frac
    assert got.config.shape_corr_frac == pytest.approx(KNOWN.shape_corr_frac, rel=0.15)
    table = error_table(errs, got)
    assert [b["lo_m"] for b in table] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    for b in table:  # the modelled mean absolute error matches the measured one per bin
        assert b["model_mae_m"] == pytest.approx(b["mae_m"], rel=0.15), b


def test_exact_depth_fits_no_noise():
    cfg = fit_noise(_scenes(DepthNoiseModel(DepthNoiseConfig(0, 0, 0)), 10))
    assert (cfg.abs_sigma_m, cfg.rel_sigma_0, cfg.rel_sigma_per_m) == (0, 0, 0)
    assert (cfg.shape_abs_sigma_m, cfg.shape_rel_sigma, cfg.shape_corr_frac) == (0, 0, 0)
    assert cfg.bias_rel == pytest.approx(0, abs=1e-6)
    assert cfg.pixel_rel_sigma == pytest.approx(0, abs=1e-6)


def test_apply_has_the_configured_bias_and_spread_per_object():
    m = DepthNoiseModel(KNOWN)
    depth = np.full((8, 8), 3.0, np.float32)
    inst = np.zeros((8, 8), np.int64)
    rng = np.random.default_rng(0)
    draws = np.stack([m.apply(depth, inst, rng) for _ in range(4000)])
    ranges = np.median(draws.reshape(len(draws), -1), axis=1)  # the object's: no shape error
    assert np.median(ranges) - 3.0 == pytest.approx(KNOWN.bias_rel * 3.0, abs=0.03)
    assert ranges.std() == pytest.approx(m.spread_m(3.0), rel=0.05)
    part = draws[:, 3, 4]  # one pixel's: bias, scale, shape and pixel noise together
    rms = math.sqrt(np.mean((part - 3.0) ** 2))
    assert m.sigma_m(3.0) == pytest.approx(rms, rel=0.05)


def test_the_shape_field_is_smooth_and_has_the_configured_spread():
    cfg = DepthNoiseConfig(0, 0, 0, shape_abs_sigma_m=0.1, shape_rel_sigma=0.05)
    m = DepthNoiseModel(cfg)
    depth = np.full((128, 256), 8.0, np.float32)
    depth[20:100, 40:120] = 2.0
    inst = np.where(depth < 8, 0, -1)
    got = m.apply(depth, inst, np.random.default_rng(3))[20:100, 40:120] / 2.0 - 1.0
    spread = 1.4826 * np.median(np.abs(got - np.median(got)))
    assert spread * 2.0 == pytest.approx(float(m.shape_spread_m(2.0)), rel=1e-3)
    step = np.abs(np.diff(got, axis=1)).mean()  # neighbours differ far less than the spread
    assert step < 0.1 * spread
    assert np.all(m.apply(depth, inst, np.random.default_rng(3))[depth == 8] == 8.0)


def test_the_defaults_are_the_uncalibrated_curve():
    m = DepthNoiseModel()
    assert m.sigma_m(2.0) == pytest.approx((0.03 + 0.015 * 2.0) * 2.0)
    assert float(m.rel_sigma(4.0)) == pytest.approx(0.03 + 0.015 * 4.0)


def test_same_seed_same_noise():
    depth = np.full((16, 16), 2.0, np.float32)
    inst = np.zeros((16, 16), np.int64)
    m = DepthNoiseModel.load()
    a = m.apply(depth, inst, np.random.default_rng(5))
    b = m.apply(depth, inst, np.random.default_rng(5))
    assert a.tobytes() == b.tobytes()


def test_the_shipped_calibration_is_of_the_shipped_weights():
    """Shipping new depth weights without ``hetnav train noise --out
    hetnav/assets/depth/noise_model.json`` fails here."""
    from hetnav.perception.depth import default_weights_path

    blob, cfg = read_calibration()
    w = default_weights_path()
    assert blob["weights"]["file"] == w.name
    assert blob["weights"]["sha256"] == hashlib.sha256(w.read_bytes()).hexdigest()
    assert blob["split"] == "val+test" and blob["objects"] >= 300 and "check" in blob
    m = DepthNoiseModel(cfg)
    sig = [m.sigma_m(z) for z in (1.0, 2.0, 4.0, 6.0)]
    assert sig == sorted(sig) and sig[0] < sig[-1]  # the error grows with distance


@pytest.mark.parametrize(
    "change, names",
    [
        (lambda d: d.update(format="x"), "format"),
        (lambda d: d.update(version=2), "version"),
        (lambda d: d.pop("config"), "config"),
        (lambda d: d["config"].update(abs_sigma_m="0.1"), "config.abs_sigma_m"),
        (lambda d: d["config"].update(rel_sigma_0=True), "config.rel_sigma_0"),
        (lambda d: d["config"].update(rel_sigma_0=1e9), "config.rel_sigma_0"),
        (lambda d: d["config"].update(pixel_rel_sigma=-0.1), "pixel_rel_sigma"),
        (lambda d: d["config"].update(bias_rel=-1.0), "bias_rel"),
        (lambda d: d["config"].update(sigma=1.0), "config.sigma: unknown field"),
    ],
)
def test_a_bad_calibration_is_a_one_line_error(tmp_path, change, names):
    doc = json.loads(default_noise_path().read_text())
    change(doc)
    p = tmp_path / "noise.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ModelError) as err:
        DepthNoiseModel.load(p)
    msg = str(err.value)
    assert "\n" not in msg and str(p) in msg and names in msg, msg


@pytest.mark.parametrize("text", ["", "{", "[1]", "9" * 5000, "[" * 5000 + "]" * 5000])
def test_a_file_that_is_not_json_is_a_one_line_error(tmp_path, text):
    p = tmp_path / "noise.json"
    p.write_text(text)
    with pytest.raises(ModelError, match="noise.json: "):
        DepthNoiseModel.load(p)


def test_a_missing_calibration(tmp_path):
    with pytest.raises(ModelError, match="absent.json: depth-noise calibration not found"):
        DepthNoiseModel.load(tmp_path / "absent.json")
    with pytest.raises(ModelError, match="cannot read"):
        DepthNoiseModel.load(tmp_path)  # a folder
