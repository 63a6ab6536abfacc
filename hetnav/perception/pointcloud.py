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

Both filters are numba kernels (``cache=True``): the gridding on a dense index over the
cloud's box of cells (by sorting packed cell keys for a cloud spanning more than
``DENSE_CELLS_MAX`` cells; both give the same means, bit for bit), the radius filter on a
hash of radius-sized cells. Outputs are deterministic (voxel means in cell order).
``hetnav bench fusion`` times them against Open3D.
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
    means, cells, dense = _voxel_dense(pts, float(voxel), DENSE_CELLS_MAX)
    if not dense:  # a wide cloud: sort by cell instead (packed keys sort as the cells' rows do)
        means = _voxel_means(pts, float(voxel))
        cells = np.unique(np.floor(pts / voxel).astype(np.int64), axis=0)
    return _into_own_cells(means, cells, pts, voxel)


@numba.njit(cache=True)
def _voxel_dense(
    pts: np.ndarray, voxel: float, max_cells: int
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Gridding on a dense cell index over the cloud's bounding box of cells: the means
    ``(M, 3)`` and cells ``(M, 3) int64`` in (x, y, z) cell order, and True; or nothing and
    False when the box holds more than ``max_cells`` cells. Each cell's sum runs over its
    points in input order, as ``np.bincount`` adds its weights."""
    n = pts.shape[0]
    k = np.empty((n, 3), dtype=np.int64)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        c = np.int64(math.floor(pts[0, a] / voxel))
        lo[a] = c
        hi[a] = c
    for i in range(n):
        for a in range(3):
            c = np.int64(math.floor(pts[i, a] / voxel))
            k[i, a] = c
            if c < lo[a]:
                lo[a] = c
            elif c > hi[a]:
                hi[a] = c
    d0 = hi[0] - lo[0] + 1
    d1 = hi[1] - lo[1] + 1
    d2 = hi[2] - lo[2] + 1
    if float(d0) * float(d1) * float(d2) > max_cells:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), False
    n_cells = d0 * d1 * d2
    count = np.zeros(n_cells, dtype=np.int64)
    sums = np.zeros((n_cells, 3))
    for i in range(n):
        lin = ((k[i, 0] - lo[0]) * d1 + (k[i, 1] - lo[1])) * d2 + (k[i, 2] - lo[2])
        count[lin] += 1
        sums[lin, 0] += pts[i, 0]
        sums[lin, 1] += pts[i, 1]
        sums[lin, 2] += pts[i, 2]
    m = 0
    for c in range(n_cells):
        if count[c] > 0:
            m += 1
    means = np.empty((m, 3))
    cells = np.empty((m, 3), dtype=np.int64)
    j = 0
    for c in range(n_cells):
        if count[c] > 0:
            for a in range(3):
                means[j, a] = sums[c, a] / count[c]
            cells[j, 0] = c // (d1 * d2) + lo[0]
            cells[j, 1] = (c // d2) % d1 + lo[1]
            cells[j, 2] = c % d2 + lo[2]
            j += 1
    return means, cells, True


def _into_own_cells(
    means: np.ndarray, cells: np.ndarray, pts: np.ndarray, voxel: float
) -> np.ndarray:
    """Clamp each mean ``(M, 3)`` of cell ``cells (M, 3)`` that rounding put outside it into
    the box of its points ``pts``: the mean of points on a cell's lower edge can round just
    below it (three copies of -0.2 average to -0.20000000000000004, one cell down). Every
    value in that box lies in the cell, as ``floor(p / voxel)`` is monotone."""
    out = np.flatnonzero((np.floor(means / voxel) != cells).any(axis=1))
    if len(out):
        k = np.floor(pts / voxel).astype(np.int64)
        for i in out:
            mine = pts[(k == cells[i]).all(axis=1)]
            means[i] = np.clip(means[i], mine.min(axis=0), mine.max(axis=0))
    return means


@numba.njit(cache=True)
def _radius_mask(pts: np.ndarray, radius: float, need: int) -> np.ndarray:
    """Whether each point has at least ``need`` others strictly within ``radius``, on a hash
    of ``radius``-sized cells: every such neighbour lies in the point's cell or one of the
    26 around it. The neighbouring cells are looked up once per cell, not per point; a cell
    whose 27 cells hold too few points is rejected whole, and a point's count stops as soon
    as it is reached (its own cell first)."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    if n == 0:
        return keep
    keys = _cell_keys(pts, radius)
    order = np.argsort(keys, kind="mergesort")
    starts = np.empty(n + 1, dtype=np.int64)
    ukeys = np.empty(n, dtype=np.int64)
    u = 0
    for s in range(n):
        kk = keys[order[s]]
        if s == 0 or kk != ukeys[u - 1]:
            ukeys[u] = kk
            starts[u] = s
            u += 1
    starts[u] = n
    ukeys = ukeys[:u]
    sorted_pts = np.empty((n, 3))  # the points in cell order: each cell's run is contiguous
    for s in range(n):
        sorted_pts[s] = pts[order[s]]
    r2 = radius * radius
    field = np.int64((1 << 21) - 1)
    nb = np.empty(27, dtype=np.int64)  # the occupied cells around cell c
    for c in range(u):
        k = ukeys[c]
        kx = (k >> 42) & field
        ky = (k >> 21) & field
        kz = k & field
        m = 1
        nb[0] = c  # its own cell first: the nearest points, so the count stops soonest
        total = starts[c + 1] - starts[c]
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    nk = ((kx + dx) << 42) | ((ky + dy) << 21) | (kz + dz)
                    if nk == k:
                        continue
                    q = np.searchsorted(ukeys, nk)
                    if q < u and ukeys[q] == nk:
                        nb[m] = q
                        m += 1
                        total += starts[q + 1] - starts[q]
        if total - 1 < need:  # not enough points in the whole neighbourhood
            continue
        for s in range(starts[c], starts[c + 1]):
            x = sorted_pts[s, 0]
            y = sorted_pts[s, 1]
            z = sorted_pts[s, 2]
            count = 0
            for t in range(m):
                q = nb[t]
                for r in range(starts[q], starts[q + 1]):
                    if r == s:
                        continue
                    ddx = sorted_pts[r, 0] - x
                    ddy = sorted_pts[r, 1] - y
                    ddz = sorted_pts[r, 2] - z
                    if ddx * ddx + ddy * ddy + ddz * ddz < r2:
                        count += 1
                if count >= need:
                    break
            keep[order[s]] = count >= need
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
