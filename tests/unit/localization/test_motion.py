"""The diff motion model against its analytic form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.localization.motion import diff_motion_sigmas, sample_diff_motion
from hetnav.types import Pose2D

ALPHAS = (0.05, 0.02, 0.05, 0.02)


def _increments(start: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``(rot1, trans, rot2)`` of each sample (forward moves only)."""
    dx, dy = out[:, 0] - start[:, 0], out[:, 1] - start[:, 1]
    rot1 = np.arctan2(dy, dx) - start[:, 2]
    rot1 = (rot1 + np.pi) % (2 * np.pi) - np.pi
    rot2 = (out[:, 2] - start[:, 2] - rot1 + np.pi) % (2 * np.pi) - np.pi
    return np.stack([rot1, np.hypot(dx, dy), rot2], axis=-1)


def test_sample_mean_and_spread_match_the_analytic_model():
    """200 000 particles, seed 0, one increment with all three parts non-zero (small enough
    noise that no sample's translation changes sign, which would flip its recovered turn).

    Each recovered part ``(rot1, trans, rot2)`` must have its mean within 4 standard errors
    of the increment and its standard deviation within 1 % of the model's
    (``sqrt(alpha1 rot^2 + alpha2 trans^2)`` and ``sqrt(alpha3 trans^2 + alpha4 (rot1^2 +
    rot2^2))``; the relative standard error of a sample std here is 0.16 %).
    """
    n = 200_000
    alphas = (0.02, 0.01, 0.02, 0.01)
    a, b = Pose2D(0.0, 0.0, 0.0), Pose2D(0.8, 0.4, 0.7)
    rot1, trans = math.atan2(0.4, 0.8), math.hypot(0.8, 0.4)
    rot2 = 0.7 - rot1
    start = np.tile([1.0, -2.0, 0.3], (n, 1))
    out = sample_diff_motion(start, a, b, alphas, np.random.default_rng(0))
    inc = _increments(start, out)
    sig = np.array(diff_motion_sigmas(rot1, trans, rot2, alphas))
    a1, a2, a3, a4 = alphas
    assert sig == pytest.approx(
        [
            math.sqrt(a1 * rot1**2 + a2 * trans**2),
            math.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2)),
            math.sqrt(a1 * rot2**2 + a2 * trans**2),
        ]
    )
    mean_err = np.abs(inc.mean(axis=0) - [rot1, trans, rot2])
    assert np.all(mean_err < 4 * sig / math.sqrt(n)), mean_err
    assert inc.std(axis=0) == pytest.approx(sig, rel=0.01)


def test_reversing_is_a_negative_translation_not_a_half_turn():
    a, b = Pose2D(0.0, 0.0, 0.0), Pose2D(-0.3, 0.0, 0.0)
    s1, st, s2 = diff_motion_sigmas(0.0, -0.3, 0.0, ALPHAS)
    assert s1 == pytest.approx(math.sqrt(ALPHAS[1]) * 0.3)
    assert st == pytest.approx(math.sqrt(ALPHAS[2]) * 0.3)
    out = sample_diff_motion(np.zeros((50_000, 3)), a, b, ALPHAS, np.random.default_rng(1))
    assert out[:, 0].mean() == pytest.approx(-0.3, abs=3e-3)
    assert np.abs(out[:, 2]).mean() < 0.1


def test_amcl_half_turn_rule_for_the_noise():
    # a rotation near pi counts as its distance to pi, as amcl's angle_diff(rot, pi)
    assert diff_motion_sigmas(3.1, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0))[0] == pytest.approx(
        math.pi - 3.1
    )


def test_noise_free_motion_is_exact_and_inputs_are_untouched():
    p = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, math.pi / 2]])
    before = p.copy()
    out = sample_diff_motion(
        p, Pose2D(0, 0, 0), Pose2D(1.0, 0.0, 0.5), (0, 0, 0, 0), np.random.default_rng(0)
    )
    assert np.array_equal(p, before)
    assert out[0] == pytest.approx([1.0, 0.0, 0.5])
    assert out[1] == pytest.approx([1.0, 2.0, math.pi / 2 + 0.5])


def test_same_rng_same_particles():
    p = np.zeros((100, 3))
    a, b = Pose2D(0, 0, 0), Pose2D(0.5, 0.1, 0.2)
    one = sample_diff_motion(p, a, b, ALPHAS, np.random.default_rng(7))
    two = sample_diff_motion(p, a, b, ALPHAS, np.random.default_rng(7))
    assert np.array_equal(one, two)
