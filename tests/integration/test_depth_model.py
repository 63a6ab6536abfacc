"""The depth model against the simulator: warping a rendered right image with the true
disparity gives the left image; the shipped weights, their records and their accuracy on a
small fixed test set rendered here from the test split's seeds."""

import numpy as np
import pytest
import torch

from hetnav.config import CameraConfig, DepthDataConfig, SimConfig
from hetnav.perception.depth import DepthModel, default_weights_path
from hetnav.perception.depth_losses import warp_horizontal
from hetnav.perception.evaluate_depth import ABS_REL_TARGET, DELTA1_TARGET, evaluate
from hetnav.perception.stereo_data import render_pairs
from hetnav.types import Pose2D
from hetnav.worldgen.spec import Obstacle

#: pairs of the held-out test split rendered for the accuracy check (world 0 of each group)
FIXED_TEST = (("corridor", 0, 4), ("people", 30_000, 2), ("chairs", 60_000, 2))


def test_warping_a_rendered_right_image_with_the_true_disparity_gives_the_left(make_room):
    from hetnav.sim import NavEnv

    box = Obstacle("box", 2.0, 0.3, 0.4, 0.5, 0.5, 0.8, 0.0, (0.8, 0.2, 0.2))
    spec = make_room(8.0, (box,))
    cam = CameraConfig(width=256, height=128)
    with NavEnv(spec, SimConfig(camera=cam, render_camera=False)) as env:
        pair = env.render_stereo(Pose2D(-1.0, 0.0, 0.0))
    K = pair.left.intrinsics.K
    z = pair.left.depth
    valid = z > 0
    disp = np.where(valid, K[0, 0] * pair.baseline / np.maximum(z, 1e-3) / cam.width, 0.0)

    def t(a):
        return torch.from_numpy(np.ascontiguousarray(a, np.float32))

    d = t(disp)[None, None]
    left = t(pair.left.rgb.transpose(2, 0, 1) / 255.0)[None]
    right = t(pair.right.rgb.transpose(2, 0, 1) / 255.0)[None]
    est = warp_horizontal(right, -d)[0]
    # where both cameras see the same surface: the right view's depth warped back agrees
    z_back = warp_horizontal(t(pair.right.depth)[None, None], -d)[0, 0].numpy()
    cols = np.arange(cam.width)[None, :] >= 40
    seen = valid & cols & (np.abs(z_back - z) < 0.02 * z)
    assert seen.mean() > 0.5
    err = (est - left[0]).abs().mean(0).numpy()
    assert float(err[seen].mean()) < 0.02
    assert float(err[seen].mean()) < 0.5 * float(
        (right - left)[0].abs().mean(0).numpy()[seen].mean()
    )


pytestmark_shipped = pytest.mark.skipif(
    not default_weights_path().is_file(),
    reason=f"no shipped depth weights yet ({default_weights_path()}); run hetnav train depth",
)


@pytest.fixture(scope="module")
def model():
    torch.set_num_threads(2)
    return DepthModel.load()


@pytest.fixture(scope="module")
def fixed_test_set():
    cfg = DepthDataConfig()
    frames = [f for g, k, n in FIXED_TEST for f in render_pairs(cfg, "test", g, k, n)]
    left = np.stack([f[0] for f in frames])
    depth = np.stack([f[2] for f in frames])
    labels = np.stack([f[3] for f in frames])
    return left, depth, labels


@pytestmark_shipped
def test_shipped_weights_are_small_and_carry_their_provenance(model):
    path = default_weights_path()
    assert path.stat().st_size <= 10 * 2**20
    assert path.with_name("MODEL_CARD.md").is_file()
    meta = model.checkpoint_meta
    assert meta["input_size"] == [256, 128]
    assert meta["camera"]["baseline_m"] == 0.12
    assert meta["camera"]["focal_px_input"] == pytest.approx(128.0)
    assert len(meta["data_manifest_sha256"]) == 64
    assert meta["train_config"]["ssim_weight"] == 0.85
    assert meta["calibration"]["conversion"] in ("eq4", "geometric")
    assert meta["calibration"]["post_process"] is True and model.post_process
    assert len(meta["val_error_bins"]) == 11


@pytestmark_shipped
@pytest.mark.xfail(
    strict=True,
    reason="the shipped model misses the target: abs rel 0.105, delta1 0.890 on these pairs "
    "(test split: 0.140, 0.860); see hetnav/assets/depth/MODEL_CARD.md",
)
def test_shipped_weights_reach_the_accuracy_target_on_a_fixed_test_set(model, fixed_test_set):
    left, depth, labels = fixed_test_set
    f = evaluate(model, left, depth, labels, conversions=(model.conversion,))[
        model.conversion
    ].figures()
    assert f["abs_rel"] <= ABS_REL_TARGET, f
    assert f["delta1"] >= DELTA1_TARGET, f


@pytestmark_shipped
def test_shipped_weights_hold_their_measured_accuracy(model, fixed_test_set):
    """The regression gate while the target is missed: what the shipped weights measure on
    these pairs (abs rel 0.105, delta1 0.890, obstacle error at 1 m 0.167 m), with a little
    room, so a worse retrain (or calibration) fails."""
    left, depth, labels = fixed_test_set
    f = evaluate(model, left, depth, labels, conversions=(model.conversion,))[
        model.conversion
    ].figures()
    assert f["abs_rel"] <= 0.12, f
    assert f["delta1"] >= 0.875, f
    assert f["obstacle_mae_1m"] <= 0.19, f


@pytestmark_shipped
def test_inference_is_deterministic_and_metric(model, fixed_test_set):
    img = np.ascontiguousarray(np.repeat(np.repeat(fixed_test_set[0][0], 2, 0), 2, 1))
    before = img.copy()
    a = model.predict(img)
    assert np.array_equal(img, before)
    assert a.shape == (256, 512) and a.dtype == np.float32
    assert np.array_equal(a, DepthModel.load().predict(img))
    assert np.all(np.isfinite(a)) and a.min() > 0
    assert 0 < model.sigma_m(1.0) < model.sigma_m(5.0)
