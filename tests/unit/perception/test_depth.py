"""Monodepth's pieces: SSIM, horizontal warping, the Eq. 4 fit, the conversions, the loss
falling in a few training steps, weights errors and config validation."""

import dataclasses

import numpy as np
import pytest
import torch

from hetnav.config import DepthDataConfig, DepthModelConfig, DepthTrainConfig
from hetnav.errors import ModelError
from hetnav.perception.depth import PAPER_EQ7, DepthModel, eq4, fit_eq4, save_depth_model
from hetnav.perception.depth_losses import monodepth_loss, ssim, warp_horizontal
from hetnav.perception.nets import MonodepthNet

TINY = DepthModelConfig(encoder=(8, 8, 12, 16, 16), decoder=(16, 12, 8, 8, 8))


def _texture(rng: np.random.Generator, n: int, h: int, w: int) -> torch.Tensor:
    """Smooth random texture ``(n, 3, h, w)`` in [0, 1]."""
    x = torch.from_numpy(rng.random((n, 3, h // 4, w // 4)).astype(np.float32))
    return torch.nn.functional.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)


def test_ssim_of_an_image_with_itself_is_one():
    x = _texture(np.random.default_rng(0), 2, 32, 48)
    assert torch.allclose(ssim(x, x), torch.ones_like(x), atol=1e-5)
    y = x.flip(-1)
    assert float(ssim(x, y).mean()) < 0.9


def test_warping_the_right_image_with_the_true_disparity_gives_the_left():
    # a fronto-parallel scene at disparity k pixels: right(x) = left(x + k)
    rng = np.random.default_rng(1)
    h, w, k = 24, 64, 5
    scene = _texture(rng, 1, h, w + k)
    left = scene[..., :w]  # left(x) = scene(x)
    right = scene[..., k:]  # right(x) = scene(x + k), so left(x) = right(x - k)
    disp = torch.full((1, 1, h, w), k / w)
    left_est = warp_horizontal(right, -disp)
    both = slice(k, w)  # columns the right camera also sees
    assert torch.allclose(left_est[..., both], left[..., both], atol=1e-5)
    # a half-pixel shift interpolates linearly
    half = warp_horizontal(right, torch.full((1, 1, h, w), 0.5 / w))
    mid = 0.5 * (right[..., 1:] + right[..., :-1])
    assert torch.allclose(half[..., :-1], mid, atol=1e-5)


def test_eq4_fit_recovers_known_parameters():
    rng = np.random.default_rng(2)
    d = rng.uniform(0.01, 0.2, 5000)
    z = eq4(d, *PAPER_EQ7) + rng.normal(0, 1e-4, d.size)
    b1, b2, b3, b4 = fit_eq4(d, z)
    p1, p2, p3, p4 = PAPER_EQ7
    assert b2 == 1.0
    assert b1 == pytest.approx(p1 / p2, rel=1e-3)
    assert b3 == pytest.approx(p3 / p2, abs=2e-5)
    assert b4 == pytest.approx(p4, abs=2e-3)
    assert np.allclose(eq4(d, b1, b2, b3, b4), eq4(d, *PAPER_EQ7), atol=1e-3)


def _tiny_blob(tmp_path, calibration=None):
    torch.manual_seed(0)
    net = MonodepthNet(TINY.encoder, TINY.decoder).eval()
    meta = {
        "input_size": [64, 32],
        "camera": {"baseline_m": 0.12, "focal_px_input": 32.0},
        "normalisation": {"mean": [0.5] * 3, "std": [0.25] * 3},
    }
    if calibration:
        meta["calibration"] = calibration
    path = tmp_path / "d.pt"
    save_depth_model(path, net, TINY, meta)
    return path


def test_conversions_and_the_inference_api(tmp_path):
    calib = {"b1": 0.06, "b2": 1.0, "b3": 0.0, "b4": 0.1, "d_min": 0.01, "d_max": 0.2}
    calib["conversion"] = "eq4"
    m = DepthModel.load(_tiny_blob(tmp_path, calib))
    d = np.array([0.005, 0.02, 0.5])
    assert np.allclose(m.to_depth(d, "geometric"), 0.5 * 0.12 / d, rtol=1e-6)
    # Eq. 4 clamps D to its fitted domain
    assert np.allclose(
        m.to_depth(d, "eq4"), [0.06 / 0.01 + 0.1, 0.06 / 0.02 + 0.1, 0.06 / 0.2 + 0.1]
    )
    rgb = np.random.default_rng(3).integers(0, 256, (64, 128, 3), dtype=np.uint8)
    before = rgb.copy()
    z = m.predict(rgb)
    assert z.shape == (64, 128) and z.dtype == np.float32 and np.all(z > 0)
    assert np.array_equal(rgb, before)
    assert np.array_equal(z, m.predict(rgb))
    assert m.predict(rgb[::2, ::2]).shape == (32, 64)
    assert m.sigma_m(2.0) > 0
    with pytest.raises(ValueError, match="rgb must be"):
        m.predict(rgb[..., 0])


def test_missing_and_corrupt_weights_raise_model_error_naming_the_file(tmp_path):
    with pytest.raises(ModelError, match="absent.pt: model weights not found"):
        DepthModel.load(tmp_path / "absent.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelError, match="bad.pt: corrupt or unreadable"):
        DepthModel.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(ModelError, match="other.pt: not a hetnav-depth-model"):
        DepthModel.load(other)


@pytest.mark.parametrize(
    ("cls", "kw", "field"),
    [
        (DepthDataConfig, {"n_people": -1}, "n_people"),
        (DepthDataConfig, {"input_width": 200}, "input_width/input_height"),
        (DepthDataConfig, {"baseline_m": 0.0}, "baseline_m"),
        (DepthModelConfig, {"encoder": (1, 2)}, "encoder"),
        (DepthModelConfig, {"max_disparity": 2.0}, "max_disparity"),
        (DepthTrainConfig, {"scales": 5}, "scales"),
        (DepthTrainConfig, {"ssim_weight": 1.5}, "ssim_weight"),
        (DepthTrainConfig, {"batch_size": 0}, "batch_size"),
    ],
)
def test_configs_name_the_bad_field(cls, kw, field):
    with pytest.raises(ValueError, match=f"^{field}: "):
        cls(**kw)


def test_data_config_counts_the_papers_pairs():
    c = DepthDataConfig()
    assert (c.n_corridor, c.n_people, c.n_chairs, c.n_train) == (1995, 849, 621, 3465)


@pytest.mark.train
def test_the_loss_falls_in_a_few_training_steps():
    """A tiny net on synthetic fronto-parallel pairs (random disparity per image)."""
    from hetnav.perception.train_depth import normalise

    rng = np.random.default_rng(4)
    torch.manual_seed(0)
    h, w = 32, 64
    lefts, rights = [], []
    for _ in range(8):
        k = int(rng.integers(2, 6))
        scene = _texture(rng, 1, h, w + k)
        lefts.append(scene[..., :w])
        rights.append(scene[..., k:])
    left, right = torch.cat(lefts), torch.cat(rights)
    net = MonodepthNet(TINY.encoder, TINY.decoder)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    cfg = DepthTrainConfig(model=TINY)
    losses = []
    for _ in range(30):
        loss, parts = monodepth_loss(net(normalise(left)), left, right)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(parts["total"])
        assert set(parts) == {"total", "appearance", "smooth", "lr", "hint", "region"}
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:3])
    assert dataclasses.asdict(cfg)["smooth_weight"] == 0.1


@pytest.mark.parametrize("factor", [2, 3, 4, 5])
@pytest.mark.parametrize("shape", [(256, 512, 3), (131, 263, 3), (64, 96)])
def test_area_downsample_is_the_rounded_block_mean(factor, shape):
    import cv2

    from hetnav.perception.stereo_data import area_downsample

    img = np.random.default_rng(factor).integers(0, 256, shape, dtype=np.uint8)
    h, w = shape[0] // factor, shape[1] // factor
    blocks = img[: h * factor, : w * factor].astype(np.float64)
    mean = blocks.reshape(h, factor, w, factor, *shape[2:]).mean(axis=(1, 3))
    got = area_downsample(img, factor)
    assert got.dtype == np.uint8 and got.shape == mean.shape
    assert np.array_equal(got, np.rint(mean).astype(np.uint8))  # half to even, exactly
    ref = cv2.resize(img[: h * factor, : w * factor], (w, h), interpolation=cv2.INTER_AREA)
    assert np.abs(got.astype(int) - ref).max() <= 1  # OpenCV's own rounding, within one level
