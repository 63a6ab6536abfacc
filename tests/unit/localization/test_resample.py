"""KLD bound, low-variance resampling and the histogram bins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.localization.resample import (
    kld_limit,
    kld_sample_count,
    linear_bin_keys,
    log_sum_exp,
    low_variance_indices,
    n_yaw_bins,
    pose_bins,
)


def test_kld_limit_is_foxs_bound():
    k, err, z = 50, 0.05, 0.99
    b = 2.0 / (9.0 * (k - 1))
    expected = math.ceil((k - 1) / (2 * err) * (1 - b + math.sqrt(b) * z) ** 3)
    assert int(kld_limit(k, err, z, 1, 10**9)) == expected
    assert int(kld_limit(1, err, z, 500, 2000)) == 2000  # amcl: k <= 1 -> max
    assert int(kld_limit(2, err, z, 500, 2000)) == 500  # clipped to min
    n = kld_limit(np.arange(2, 400), err, z, 1, 10**9)
    assert np.all(np.diff(n) > 0)


def test_kld_sample_count_follows_amcls_sequential_rule():
    rng = np.random.default_rng(0)
    keys = rng.integers(0, 100, size=5000)
    n = kld_sample_count(keys, 0.05, 0.99, 10, 5000)
    k = len(np.unique(keys[:n]))
    assert n > int(kld_limit(k, 0.05, 0.99, 10, 5000))
    k_before = len(np.unique(keys[: n - 1]))
    assert n - 1 <= int(kld_limit(k_before, 0.05, 0.99, 10, 5000))
    # never beyond the draws or the maximum, never below the minimum
    assert kld_sample_count(keys, 0.05, 0.99, 10, 300) == 300
    assert kld_sample_count(np.zeros(100, np.int64), 0.05, 0.99, 10, 5000) == 100
    assert kld_sample_count(np.arange(3), 0.05, 0.99, 10, 5000) == 3


def test_low_variance_draws_floor_or_ceil_copies():
    rng = np.random.default_rng(1)
    w = rng.random(37)
    w /= w.sum()
    for n in (10, 100, 1000):
        idx = low_variance_indices(w, n, rng)
        counts = np.bincount(idx, minlength=w.size)
        assert counts.sum() == n
        assert np.all(counts >= np.floor(n * w) - 1e-9)
        assert np.all(counts <= np.ceil(n * w) + 1e-9)
        assert np.all(np.diff(idx) >= 0)


def test_bins_wrap_yaw_and_keys_are_unique():
    assert n_yaw_bins(math.radians(10)) == 36
    p = np.array([[0.1, -0.1, -math.pi], [0.1, -0.1, math.pi - 1e-9], [-3.2, 7.9, 0.0]])
    b = pose_bins(p, 0.5, math.radians(10))
    assert b.tolist() == [[0, -1, 0], [0, -1, 35], [-7, 15, 18]]
    keys = linear_bin_keys(b, 36)
    assert len(set(keys.tolist())) == 3


def test_log_sum_exp():
    x = np.array([-1000.0, -1001.0, -1002.0])
    assert log_sum_exp(x) == pytest.approx(-1000 + math.log(1 + math.exp(-1) + math.exp(-2)))
    assert log_sum_exp(np.array([-np.inf, -np.inf])) == -np.inf
    assert log_sum_exp(np.zeros(0)) == -np.inf


def test_guided_draws_equal_numpys_search():
    from hetnav.localization.resample import draw_from_cumulative

    rng = np.random.default_rng(3)
    for t in range(300):
        n = int(rng.integers(1, 2000))
        w = rng.random(n) ** int(rng.integers(1, 30))
        if t % 3 == 0:
            w[rng.random(n) < 0.5] = 0.0  # runs of empty intervals
        w[0] += 1e-12
        cw = np.cumsum(w)
        cw /= cw[-1]
        u = np.concatenate([rng.random(int(rng.integers(0, 2000))), [0.0, cw[0], 1 - 1e-16]])
        want = np.minimum(np.searchsorted(cw, u, side="right"), n - 1)
        assert np.array_equal(draw_from_cumulative(cw, u), want)
