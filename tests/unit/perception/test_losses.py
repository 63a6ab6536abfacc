"""OHEM cross-entropy and the distillation term on hand-made cases."""

import math

import pytest
import torch

from hetnav.perception.losses import (
    IGNORE_INDEX,
    distillation_kl,
    ohem_cross_entropy,
    ohem_keep_mask,
)


def _case():
    # one image, 2 x 4 pixels; the last pixel is void (its probability would be the lowest)
    p = torch.tensor([[[0.9, 0.8, 0.6, 0.3], [0.95, 0.1, 0.7, 0.05]]])
    valid = torch.ones_like(p, dtype=torch.bool)
    valid[0, 1, 3] = False
    return p, valid


def test_ohem_keeps_pixels_at_or_below_the_threshold():
    p, valid = _case()
    keep = ohem_keep_mask(p, valid, thresh=0.7, min_kept=2)
    expected = torch.tensor([[[False, False, True, True], [False, True, True, False]]])
    assert torch.equal(keep, expected)


def test_ohem_raises_the_threshold_to_keep_min_kept_pixels():
    p, valid = _case()
    # valid probabilities sorted: 0.1 0.3 0.6 0.7 0.8 0.9 0.95 -> the 5th smallest is 0.8
    keep = ohem_keep_mask(p, valid, thresh=0.7, min_kept=5)
    expected = torch.tensor([[[False, True, True, True], [False, True, True, False]]])
    assert torch.equal(keep, expected)
    assert int(keep.sum()) == 5


def test_ohem_never_keeps_void_and_keeps_all_when_asked_for_more_than_exist():
    p, valid = _case()
    keep = ohem_keep_mask(p, valid, thresh=0.0, min_kept=100)
    assert torch.equal(keep, valid)


def test_ohem_cross_entropy_is_the_mean_over_kept_pixels():
    # two classes; logits chosen so that the true-class probabilities are known
    probs = torch.tensor([0.9, 0.2, 0.5, 0.65])
    target = torch.tensor([[[0, 1, 0, IGNORE_INDEX]]])
    logits = torch.zeros(1, 2, 1, 4)
    for i, (q, t) in enumerate(zip(probs.tolist(), [0, 1, 0, 0], strict=True)):
        logits[0, t, 0, i] = math.log(q / (1 - q))
    loss = ohem_cross_entropy(logits, target, thresh=0.7, min_kept=1)
    # kept: pixels 1 (p 0.2) and 2 (p 0.5); pixel 0 is easy, pixel 3 is void
    expected = -(math.log(0.2) + math.log(0.5)) / 2
    assert float(loss) == pytest.approx(expected, rel=1e-6)


def test_ohem_cross_entropy_of_an_all_void_batch_is_zero_with_a_gradient():
    logits = torch.randn(1, 3, 2, 2, requires_grad=True)
    target = torch.full((1, 2, 2), IGNORE_INDEX)
    loss = ohem_cross_entropy(logits, target, min_kept=4)
    loss.backward()
    assert float(loss.detach()) == 0.0 and logits.grad is not None


def test_distillation_is_zero_for_equal_outputs_and_positive_otherwise():
    torch.manual_seed(0)
    s = torch.randn(2, 3, 4, 4)
    valid = torch.ones(2, 4, 4, dtype=torch.bool)
    assert float(distillation_kl(s, s.clone(), valid, 2.0)) == pytest.approx(0.0, abs=1e-6)
    assert float(distillation_kl(s, torch.randn(2, 3, 4, 4), valid, 2.0)) > 0.0
    # void pixels do not count
    t = s.clone()
    t[:, :, 0, 0] += 5.0
    valid[:, 0, 0] = False
    assert float(distillation_kl(s, t, valid, 2.0)) == pytest.approx(0.0, abs=1e-6)
