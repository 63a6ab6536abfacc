"""Obstacle point clouds (the paper's Step 3, Eq. 5-6, Fig. 3 and 5).

* :func:`back_project_pixels`: every obstacle pixel with its depth through Eq. 6
  (``x = (u - u_c) z / f_u``, ``y = (v - v_c) z / f_v``) in the camera's optical frame, then
  through ``T_parent_camera`` into the base (or world) frame.
* :func:`voxel_downsample`: 4 cm gridding on a grid anchored at the origin of the cloud's
  frame: a point ``p`` falls in cell ``floor(p / voxel)`` and each occupied cell gives the mean
  of its points. This is Open3D's tensor ``voxel_down_sample`` (``o3d.t``); the legacy
  ``o3d.geometry.PointCloud.voxel_down_sample`` anchors its grid at the cloud's minimum minus
  half a voxel instead, so its cells (and means) move with the cloud's extent.
* :func:`radius_outlier_mask`: keep the points with more than ``min_neighbors`` other points
  strictly closer than ``radius``; with the paper's 15 and 12 cm this is Open3D's
  ``remove_radius_outlier(nb_points=16, radius=0.12)`` (measured: a point with 16 others at
  0.99999 r is kept, with 15 others or with 16 at exactly r it is removed).

Both filters are numba kernels on a cell hash (``cache=True``); outputs are deterministic
(voxel means in cell order). ``hetnav bench fusion`` times them against Open3D.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hetnav.geometry import back_project, transform_points
from hetnav.types import CameraIntrinsics

__all__ = [
    "GRID_M",
    "RADIUS_M",
    "MIN_NEIGHBORS",
    "back_project_pixels",
    "filter_cloud",
    "radius_outlier_mask",
    "voxel_downsample",
]

GRID_M = 0.04  # paper: 4 cm gridding
RADIUS_M = 0.12  # paper: neighbours within 12 cm
MIN_NEIGHBORS = 15  # paper: more than 15 neighbouring points

_OFFSET = 1 << 20  # keys are packed as 21-bit fields: |floor(p / cell)| < 2^20 cells
DENSE_CELLS_MAX = 4_000_000  # clouds spanning fewer cells are gridded with a dense index


def back_project_pixels(
    depth: np.ndarray,
    mask: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_parent_camera: np.ndarray,
) -> np.ndarray:
    """Points ``(N, 3) float64`` of the ``mask (H, W) bool`` pixels with ``depth > 0``, in
    the parent frame of ``T_parent_camera`` (paper Eq. 6)."""
    d = np.asarray(depth)
    sel = np.asarray(mask, dtype=bool) & (d > 0) & np.isfinite(d)
    v, u = np.nonzero(sel)
    cam = back_project(np.stack([u, v], axis=-1), d[v, u], intrinsics)
    return transform_points(T_parent_camera, cam)


@numba.njit(cache=True)
def _cell_keys(pts: np.ndarray, cell: float) -> np.ndarray:
    n = pts.shape[0]
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        kx = np.int64(math.floor(pts[i, 0] / cell)) + _OFFSET
        ky = np.int64(math.floor(pts[i, 1] / cell)) + _OFFSET
        kz = np.int64(math.floor(pts[i, 2] / cell)) + _OFFSET
        keys[i] = (kx << 42) | (ky << 21) | kz
    return keys


@numba.njit(cache=True)
def _voxel_means(pts: np.ndarray, voxel: float) -> np.ndarray:
    keys = _cell_keys(pts, voxel)
    order = np.argsort(keys, kind="mergesort")
    n = pts.shape[0]
    out = np.empty((n, 3), dtype=np.float64)
    m = 0
    i = 0
    while i < n:
        k = keys[order[i]]
        sx = sy = sz = 0.0
        j = i
        while j < n and keys[order[j]] == k:
            p = order[j]
            sx += pts[p, 0]
            sy += pts[p, 1]
            sz += pts[p, 2]
            j += 1
        c = j - i
        out[m, 0] = sx / c
        out[m, 1] = sy / c
        out[m, 2] = sz / c
        m += 1
        i = j
    return out[:m]


def voxel_downsample(points: np.ndarray, voxel: float = GRID_M) -> np.ndarray:
    """Mean point of each occupied cell ``floor(p / voxel)`` of ``points (N, 3)``.

    Returns ``(M, 3) float64``, ``M <= N``, in increasing cell order (x, then y, then z).
    Idempotent up to rounding: a mean lies in its own cell.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if not voxel > 0:
        raise ValueError(f"voxel must be > 0, got {voxel}")
    if not np.isfinite(pts).all():
        pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return np.zeros((0, 3))
    k = np.floor(pts / voxel).astype(np.int64)
    kmin = k.min(axis=0)
    d = k - kmin
    dims = d.max(axis=0) + 1
    if int(np.prod(dims)) > DENSE_CELLS_MAX:
        # a wide cloud: sort by cell instead (packed keys sort as the cells' rows do)
        return _into_own_cells(_voxel_means(pts, float(voxel)), np.unique(k, axis=0), pts, k, voxel)
    # a dense cell index in (x, y, z) order: the same order as sorting packed cell keys
    lin = (d[:, 0] * dims[1] + d[:, 1]) * dims[2] + d[:, 2]
    n_cells = int(np.prod(dims))
    count = np.bincount(lin, minlength=n_cells)
    occupied = np.flatnonzero(count)
    out = np.empty((len(occupied), 3))
    for axis in range(3):
        out[:, axis] = np.bincount(lin, weights=pts[:, axis], minlength=n_cells)[occupied]
    cells = np.stack(np.unravel_index(occupied, tuple(dims)), axis=-1) + kmin
    return _into_own_cells(out / count[occupied, None], cells, pts, k, voxel)


def _into_own_cells(
    means: np.ndarray, cells: np.ndarray, pts: np.ndarray, k: np.ndarray, voxel: float
) -> np.ndarray:
    """Clamp each mean ``(M, 3)`` of cell ``cells (M, 3)`` that rounding put outside it into
    the box of its points (``pts`` in cells ``k``): the mean of points on a cell's lower edge
    can round just below it (three copies of -0.2 average to -0.20000000000000004, one cell
    down). Every value in that box lies in the cell, as ``floor(p / voxel)`` is monotone."""
    for i in np.flatnonzero((np.floor(means / voxel) != cells).any(axis=1)):
        mine = pts[(k == cells[i]).all(axis=1)]
        means[i] = np.clip(means[i], mine.min(axis=0), mine.max(axis=0))
    return means


@numba.njit(cache=True)
def _radius_mask(pts: np.ndarray, radius: float, need: int) -> np.ndarray:
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    if n == 0:
        return keep
    keys = _cell_keys(pts, radius)
    order = np.argsort(keys, kind="mergesort")
    skeys = keys[order]
    # unique cells and their runs in `order`
    starts = np.empty(n + 1, dtype=np.int64)
    ukeys = np.empty(n, dtype=np.int64)
    u = 0
    for i in range(n):
        if i == 0 or skeys[i] != skeys[i - 1]:
            ukeys[u] = skeys[i]
            starts[u] = i
            u += 1
    starts[u] = n
    ukeys = ukeys[:u]
    r2 = radius * radius
    field = np.int64((1 << 21) - 1)
    for i in range(n):
        k = keys[i]
        kx = (k >> 42) & field
        ky = (k >> 21) & field
        kz = k & field
        count = 0
        done = False
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    nk = ((kx + dx) << 42) | ((ky + dy) << 21) | (kz + dz)
                    c = np.searchsorted(ukeys, nk)
                    if c >= u or ukeys[c] != nk:
                        continue
                    for s in range(starts[c], starts[c + 1]):
                        j = order[s]
                        if j == i:
                            continue
                        ddx = pts[j, 0] - pts[i, 0]
                        ddy = pts[j, 1] - pts[i, 1]
                        ddz = pts[j, 2] - pts[i, 2]
                        if ddx * ddx + ddy * ddy + ddz * ddz < r2:
                            count += 1
                            if count >= need:
                                done = True
                                break
                    if done:
                        break
                if done:
                    break
            if done:
                break
        keep[i] = done
    return keep


def radius_outlier_mask(
    points: np.ndarray, radius: float = RADIUS_M, min_neighbors: int = MIN_NEIGHBORS
) -> np.ndarray:
    """``(N,) bool``: points with more than ``min_neighbors`` other points within ``radius``
    (strictly closer). Monotone: a larger radius never removes a kept point."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if min_neighbors < 0:
        raise ValueError(f"min_neighbors must be >= 0, got {min_neighbors}")
    return _radius_mask(pts, float(radius), int(min_neighbors) + 1)


def filter_cloud(
    points: np.ndarray,
    voxel: float = GRID_M,
    radius: float = RADIUS_M,
    min_neighbors: int = MIN_NEIGHBORS,
) -> np.ndarray:
    """The paper's Fig. 5: 4 cm gridding, then the radius filter. ``(M, 3) float64``."""
    grid = voxel_downsample(points, voxel)
    return grid[radius_outlier_mask(grid, radius, min_neighbors)]
