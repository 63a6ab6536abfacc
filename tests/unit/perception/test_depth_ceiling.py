"""The supervised ceiling of the depth net (``hetnav eval depth-ceiling``): its targets and
its fit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hetnav.perception.depth_ceiling import fit_to_truth, truth_disparity
from hetnav.perception.nets import MonodepthNet


def test_the_true_disparity_is_the_geometric_one_and_missing_depth_is_invalid():
    depth = np.zeros((1, 4, 8), np.float32)
    depth[0, :2] = 2.0  # the top half at 2 m, the bottom half nothing
    disp, valid = truth_disparity(depth, (4, 2), focal_ratio=0.5, baseline_m=0.12)
    assert disp.shape == valid.shape == (1, 2, 4) and disp.dtype == np.float32
    assert valid[0, 0].all() and not valid[0, 1].any()
    assert np.allclose(disp[0, 0], 0.5 * 0.12 / 2.0)


@pytest.mark.train
def test_fitting_to_truth_lowers_the_loss_and_is_repeatable():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (6, 32, 64, 3), dtype=np.uint8)
    # a disparity that the image tells: brighter pixels nearer
    disp = (0.02 + 0.1 * left.mean(-1) / 255.0).astype(np.float32)
    valid = np.ones_like(disp, bool)
    valid[:, :4] = False

    def fit():
        torch.manual_seed(3)
        net = MonodepthNet((8, 8, 12, 16, 16), (16, 12, 8, 8, 8))
        losses = fit_to_truth(net, left, disp, valid, steps=40, lr=3e-3, batch_size=2)
        return net, losses

    net, losses = fit()
    assert not net.training
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5])
    _, again = fit()
    assert again == losses


@pytest.mark.parametrize("schedule", ["cosine", "constant"])
def test_the_fit_follows_its_learning_rate_schedule(schedule, monkeypatch):
    """Each step's rate is the peak rate times the training's warm-up and cosine factor, or
    the peak rate throughout."""
    from hetnav.perception.training import lr_factor

    rates: list[float] = []

    class Recording(torch.optim.Adam):
        def step(self, closure=None):
            rates.append(self.param_groups[0]["lr"])
            return super().step(closure)

    monkeypatch.setattr(torch.optim, "Adam", Recording)
    left = np.full((2, 32, 64, 3), 128, np.uint8)
    disp = np.full((2, 32, 64), 0.05, np.float32)
    net = MonodepthNet((4, 4, 4, 4, 4), (4, 4, 4, 4, 4))
    fit_to_truth(
        net,
        left,
        disp,
        disp > 0,
        steps=12,
        lr=1e-3,
        batch_size=1,
        schedule=schedule,
        warmup_steps=3,
    )
    if schedule == "cosine":
        expected = [1e-3 * lr_factor(s, 3, 12) for s in range(12)]
    else:
        expected = [1e-3] * 12
    assert rates == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="schedule must be one of"):
        fit_to_truth(net, left, disp, disp > 0, steps=1, schedule="linear")
