"""Resampling: low-variance (systematic) draws, KLD-sampling's sample-size bound, and the
histogram bins that both KLD-sampling and the pose clustering count.

KLD-sampling (Fox, "Adapting the sample size in particle filters through KLD-sampling",
IJRR 22(12), 2003): with ``k`` occupied histogram bins, the number of samples that keeps the
Kullback-Leibler distance between the sample-based and the true posterior below ``err`` with
probability ``1 - delta`` is (the Wilson-Hilferty approximation of the chi-square quantile)

``n = (k - 1) / (2 err) * (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z)^3``

with ``z`` the upper ``1 - delta`` quantile of the standard normal. amcl (and so nav2) passes
``pf_z = 0.99`` as ``z`` itself; we do the same so that the defaults mean what they mean there.
Samples are drawn one after another until their count exceeds ``n`` of the bins they occupy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "bin_key",
    "draw_from_cumulative",
    "kld_limit",
    "kld_sample_count",
    "linear_bin_keys",
    "log_sum_exp",
    "low_variance_indices",
    "n_yaw_bins",
    "pose_bins",
]


def kld_limit(k: np.ndarray | int, err: float, z: float, n_min: int, n_max: int) -> np.ndarray:
    """KLD bound on the sample count for ``k`` occupied bins, clipped to ``[n_min, n_max]``;
    ``k <= 1`` gives ``n_max`` (as amcl's ``pf_resample_limit``).

    k : (...) array_like of int
    Returns (...) ndarray of int64.
    """
    kk = np.asarray(k, dtype=np.float64)
    km1 = np.maximum(kk - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    x = 1.0 - b + np.sqrt(b) * z
    n = np.ceil(km1 / (2.0 * err) * x**3)
    n = np.where(kk <= 1, n_max, np.clip(n, n_min, n_max))
    return n.astype(np.int64)


def pose_bins(poses: np.ndarray, bin_xy_m: float, bin_yaw_rad: float) -> np.ndarray:
    """Histogram bin of each pose: ``(N, 3) int64`` ``[floor(x / b), floor(y / b), yaw bin]``;
    the yaw bin is ``floor((theta + pi) / bin_yaw)`` modulo the number of yaw bins
    ``ceil(2 pi / bin_yaw)``, so bins wrap at the half-turn."""
    p = np.asarray(poses, dtype=np.float64)
    n_yaw = n_yaw_bins(bin_yaw_rad)
    out = np.empty((p.shape[0], 3), dtype=np.int64)
    out[:, 0] = np.floor(p[:, 0] / bin_xy_m)
    out[:, 1] = np.floor(p[:, 1] / bin_xy_m)
    out[:, 2] = np.floor((p[:, 2] + math.pi) / bin_yaw_rad).astype(np.int64) % n_yaw
    return out


def n_yaw_bins(bin_yaw_rad: float) -> int:
    """Number of yaw bins in a full turn."""
    return max(int(math.ceil(2.0 * math.pi / bin_yaw_rad - 1e-9)), 1)


# x and y bins within +-2^20 (+-524 km at 0.5 m bins) fit in 21 bits each, yaw bins in 8
_XY_SHIFT = 1 << 20


@numba.njit(cache=True, inline="always")
def bin_key(bx: int, by: int, byaw: int) -> int:  # pragma: no cover - compiled
    """The int64 key of bin ``(bx, by, byaw)`` (as :func:`linear_bin_keys`)."""
    return ((bx + _XY_SHIFT) << 32) | ((by + _XY_SHIFT) << 8) | byaw


def linear_bin_keys(bins: np.ndarray, n_yaw: int) -> np.ndarray:
    """One int64 key per bin row ``(N, 3)``, equal exactly when the rows are equal
    (``n_yaw`` at most 256)."""
    b = np.asarray(bins, dtype=np.int64)
    if n_yaw > 256:
        raise ValueError(f"at most 256 yaw bins, got {n_yaw}")
    return ((b[:, 0] + _XY_SHIFT) << 32) | ((b[:, 1] + _XY_SHIFT) << 8) | b[:, 2]


def kld_sample_count(keys: np.ndarray, err: float, z: float, n_min: int, n_max: int) -> int:
    """How many of the samples in draw order ``keys (M,)`` (their bin keys) KLD-sampling
    keeps: the first ``n`` with ``n`` greater than the bound of the bins the first ``n``
    occupy, at least ``n_min`` and at most ``min(n_max, M)`` (amcl's sequential rule)."""
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    m = keys.size
    if m == 0:
        return 0
    count = _kld_first_exceeding(keys, float(err), float(z), int(n_min), int(n_max))
    return int(min(max(count, min(n_min, m)), n_max, m))


@numba.njit(cache=True)
def _kld_first_exceeding(
    keys: np.ndarray, err: float, z: float, n_min: int, n_max: int
) -> int:  # pragma: no cover - compiled
    """The first ``n`` (1-based) exceeding :func:`kld_limit` of the bins the first ``n``
    keys occupy, or ``len(keys)``: one pass, stopping there (the same arithmetic as
    :func:`kld_limit`)."""
    seen = set()
    k = 0
    for i in range(keys.size):
        key = keys[i]
        if key not in seen:
            seen.add(key)
            k += 1
        if k <= 1:
            limit = float(n_max)
        else:
            km1 = float(k - 1)
            b = 2.0 / (9.0 * km1)
            x = 1.0 - b + math.sqrt(b) * z
            limit = min(max(math.ceil(km1 / (2.0 * err) * x**3.0), float(n_min)), float(n_max))
        if i + 1 > limit:
            return i + 1
    return keys.size


def draw_from_cumulative(cw: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Indices ``(M,)`` of the samples whose cumulative weight interval holds each uniform
    draw ``u (M,)`` in ``[0, 1)``: ``searchsorted(cw, u, side="right")``, clipped to the
    last sample, by a guide table (Chen and Asau, 1974: the first index above each of ``N``
    equal steps, then a short walk), in one compiled pass; numpy's binary search is slow on
    unsorted draws."""
    return _guided_search(np.ascontiguousarray(cw, dtype=np.float64), np.asarray(u, np.float64))


@numba.njit(cache=True)
def _guided_search(cw: np.ndarray, u: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    n = cw.size
    out = np.empty(u.size, dtype=np.int64)
    if n == 0:
        return out
    guide = np.empty(n + 1, dtype=np.int64)  # guide[k]: the first i with cw[i] > k / n
    i = 0
    for k in range(n + 1):
        x = k / n
        while i < n and cw[i] <= x:
            i += 1
        guide[k] = i
    for j in range(u.size):
        x = u[j]
        k = int(x * n)
        k = min(max(k, 0), n)
        i = guide[k]
        while i > 0 and cw[i - 1] > x:  # k / n rounded up past x (float): step back
            i -= 1
        while i < n and cw[i] <= x:
            i += 1
        out[j] = min(i, n - 1)
    return out


def log_sum_exp(x: np.ndarray) -> float:
    """``log(sum(exp(x)))`` of ``x (N,)`` without overflow; ``-inf`` when empty or all
    ``-inf``."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return -math.inf
    m = float(a.max())
    if not math.isfinite(m):
        return m
    return m + math.log(float(np.exp(a - m).sum()))


def low_variance_indices(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Low-variance (systematic) resampling (Probabilistic Robotics, Table 4.4).

    One uniform offset ``u`` in ``[0, 1/n)``; sample ``j`` takes the particle whose cumulative
    weight interval holds ``u + j / n``. Each particle is drawn ``floor(n w)`` or
    ``ceil(n w)`` times.

    weights : (N,) ndarray of float, non-negative, summing to 1
    Returns (n,) ndarray of int64, sorted.
    """
    w = np.asarray(weights, dtype=np.float64)
    if n <= 0:
        return np.empty(0, dtype=np.int64)
    c = np.cumsum(w)
    c /= c[-1]
    u = (rng.random() + np.arange(n)) / n
    idx = np.searchsorted(c, u, side="right")
    return np.minimum(idx, w.size - 1).astype(np.int64)
