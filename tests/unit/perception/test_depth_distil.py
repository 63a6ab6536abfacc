"""The depth training's distillation stage: the one-pass net learns the post-processed one."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hetnav.config import DepthModelConfig, DepthTrainConfig
from hetnav.perception.depth import DepthModel, blend_mirrored, save_depth_model
from hetnav.perception.nets import MonodepthNet
from hetnav.perception.train_depth import distil_loss, distil_targets, normalise

TINY = DepthModelConfig(encoder=(8, 8, 12, 16, 16), decoder=(16, 12, 8, 8, 8))
META = {
    "input_size": [64, 32],
    "camera": {"baseline_m": 0.12, "focal_px_input": 32.0},
    "normalisation": {"mean": [0.5] * 3, "std": [0.25] * 3},
}


def _net(seed: int) -> MonodepthNet:
    torch.manual_seed(seed)
    return MonodepthNet(TINY.encoder, TINY.decoder).eval()


def test_the_blend_is_the_same_on_tensors_as_on_arrays():
    rng = np.random.default_rng(1)
    plain = rng.random((2, 8, 40), dtype=np.float32)
    mirrored = rng.random((2, 8, 40), dtype=np.float32)
    a = blend_mirrored(plain, mirrored)
    t = blend_mirrored(torch.from_numpy(plain), torch.from_numpy(mirrored))
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
    assert np.array_equal(t.numpy(), a)


def test_the_targets_are_what_inference_gives_with_post_processing(tmp_path):
    """Stage 2 teaches exactly what ``DepthModel.disparity`` computes with post-processing
    from the same weights, so the one-pass net is trained toward the two-pass output."""
    net = _net(0)
    save_depth_model(tmp_path / "d.pt", net, TINY, META)
    m = DepthModel.load(tmp_path / "d.pt", fuse=False)
    rgb = np.random.default_rng(2).integers(0, 256, (3, 32, 64, 3), dtype=np.uint8)
    want = m.disparity(rgb, post_process=True)
    x = normalise(torch.from_numpy(rgb.transpose(0, 3, 1, 2).astype(np.float32) / 255.0))
    targets = distil_targets(net, x)
    assert [tuple(t.shape) for t in targets] == [(3, 32 // 2**s, 64 // 2**s) for s in range(4)]
    assert np.allclose(targets[0].numpy(), want, rtol=1e-5, atol=1e-7)
    assert not np.allclose(want, m.disparity(rgb, post_process=False), atol=1e-6)


def test_the_loss_is_zero_on_the_target_and_positive_elsewhere():
    net = _net(0)
    x = torch.randn(2, 3, 32, 64)
    targets = [d[:, 0].detach() for d in net(x)]
    assert distil_loss(net, x, targets).item() < 1e-5  # to rounding: another memory layout
    assert distil_loss(_net(1), x, targets).item() > 0.01


@pytest.mark.train
def test_distillation_brings_the_one_pass_output_toward_the_post_processed_one(tmp_path):
    from hetnav.perception.train_depth import DepthTrainData, distil_net

    rng = np.random.default_rng(3)
    left = rng.integers(0, 256, (8, 32, 64, 3), dtype=np.uint8)
    data = DepthTrainData(left, left.copy(), left[:4], left[:4], {}, "0" * 64, {})
    teacher = _net(0)
    cfg = DepthTrainConfig(
        model=TINY, batch_size=4, distil_steps=40, distil_lr=3e-3, warmup_steps=0
    )
    x = normalise(torch.from_numpy(left[:4].transpose(0, 3, 1, 2).astype(np.float32) / 255.0))
    before = distil_loss(teacher, x, distil_targets(teacher, x)).item()
    student, record = distil_net(teacher, data, cfg, tmp_path, "ab" * 32, progress=False)
    after = distil_loss(student, x, distil_targets(teacher, x)).item()
    assert after < 0.8 * before, (before, after)
    assert record["steps"] == 40 and record["teacher_sha256"] == "ab" * 32
    assert record["val_loss"] == pytest.approx(after, rel=1e-5)
    assert (tmp_path / "distil_last.pt").is_file() and (tmp_path / "distil_log.csv").is_file()
    # the teacher is untouched, and the same seed gives the same student, bit for bit
    assert distil_loss(teacher, x, distil_targets(teacher, x)).item() == before
    again, _ = distil_net(teacher, data, cfg, tmp_path / "again", "ab" * 32, progress=False)
    for a, b in zip(student.state_dict().values(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b)
