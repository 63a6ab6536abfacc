"""The exact Euclidean distance transform of a cell mask, compiled.

Felzenszwalb and Huttenlocher, "Distance Transforms of Sampled Functions", Theory of Computing
8 (2012): the squared distance to the nearest marked cell is separable, a 1-D transform down
every column and then along every row, each the lower envelope of parabolas rooted at the
samples, in linear time. Squared distances between cell centres are integers, so the result
equals ``scipy.ndimage.distance_transform_edt(~mask)`` exactly (tested); it is about twice as
fast on the costmap's update windows, where it is called several times a second.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["distance_to_mask_m"]


def distance_to_mask_m(mask: np.ndarray, resolution: float) -> np.ndarray:
    """``(H, W) float64`` distance [m] from each cell centre to the nearest cell of ``mask``
    (``(H, W) bool``; ``inf`` everywhere when it has none)."""
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    if m.size == 0:
        return np.zeros(m.shape)
    return np.sqrt(_squared_edt(m)) * resolution


@numba.njit(cache=True)
def _envelope_1d(f, d, v, z, n):  # pragma: no cover - compiled
    """``d[q] = min_p (q - p)^2 + f[p]`` over the first ``n`` samples (``f`` may be inf)."""
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for q in range(1, n):
        if f[q] == np.inf:
            continue
        if f[v[k]] == np.inf:  # the first finite sample starts the envelope
            v[k] = q
            continue
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    if f[v[0]] == np.inf:
        for q in range(n):
            d[q] = np.inf
        return
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        dq = q - v[k]
        d[q] = dq * dq + f[v[k]]


@numba.njit(cache=True)
def _squared_edt(mask):  # pragma: no cover - compiled
    H, W = mask.shape
    n = max(H, W)
    f = np.empty(n)
    d = np.empty(n)
    v = np.empty(n, np.int64)
    z = np.empty(n + 1)
    cols = np.empty((H, W))
    for x in range(W):
        for y in range(H):
            f[y] = 0.0 if mask[y, x] else np.inf
        _envelope_1d(f, d, v, z, H)
        for y in range(H):
            cols[y, x] = d[y]
    out = np.empty((H, W))
    for y in range(H):
        for x in range(W):
            f[x] = cols[y, x]
        _envelope_1d(f, d, v, z, W)
        for x in range(W):
            out[y, x] = d[x]
    return out
