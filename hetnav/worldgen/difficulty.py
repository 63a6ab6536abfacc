"""Difficulty metrics of a world, after BARN (Perille et al., "Benchmarking Metric Ground
Navigation", SSRR 2020), in metres on hetnav's ground-truth grids.

BARN evaluates each metric at the cells of the start-to-goal path on the occupancy grid and
averages along it. hetnav does the same on the 8-connected ground-truth path of the body-band
grid (5 cm), with rays marched at a quarter cell:

* ``dist_closest_obstacle_m``: mean distance from a path cell to the nearest occupied cell;
* ``avg_visibility_m``: mean over path cells of the mean free length of 16 rays in evenly
  spaced directions, each capped at ``VISIBILITY_MAX_M``;
* ``dispersion``: mean over path cells of the number of changes between blocked and open
  among 16 rays of length ``DISPERSION_RADIUS_M`` taken in circular order;
* ``characteristic_dimension_m``: mean over path cells of the narrowest of the four axes
  (0, 45, 90, 135 degrees), an axis's width being the free chord through the cell;
* ``tortuosity``: arc length over chord length of the grid path (BARN's definition);
* ``geodesic_euclidean_ratio``: length of the taut shortest path over the straight-line
  distance from start to goal;
* ``geodesic_m`` and ``euclidean_m``: those two lengths.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from hetnav.worldgen.groundtruth import GroundTruthPath

__all__ = ["DISPERSION_RADIUS_M", "VISIBILITY_MAX_M", "difficulty_metrics"]

VISIBILITY_MAX_M = 10.0
DISPERSION_RADIUS_M = 2.0
N_RAYS = 16


def _ray_lengths(
    occ: np.ndarray, cells: np.ndarray, angles: np.ndarray, max_m: float, res: float
) -> np.ndarray:
    """``(N, A)`` free length [m] of a ray from each cell centre in each direction."""
    chunk = 64
    return np.concatenate(
        [
            _ray_lengths_chunk(occ, cells[i : i + chunk], angles, max_m, res)
            for i in range(0, len(cells), chunk)
        ]
    )


def _ray_lengths_chunk(
    occ: np.ndarray, cells: np.ndarray, angles: np.ndarray, max_m: float, res: float
) -> np.ndarray:
    h, w = occ.shape
    step = 0.25
    n = int(math.ceil(max_m / res / step))
    t = (np.arange(1, n + 1) * step)[None, None, :]  # cells
    ox = cells[:, 0, None, None] + 0.5
    oy = cells[:, 1, None, None] + 0.5
    px = ox + np.cos(angles)[None, :, None] * t
    py = oy + np.sin(angles)[None, :, None] * t
    ix = np.floor(px).astype(np.int64)
    iy = np.floor(py).astype(np.int64)
    outside = (ix < 0) | (iy < 0) | (ix >= w) | (iy >= h)
    blocked = outside.copy()
    inside = ~outside
    blocked[inside] = occ[iy[inside], ix[inside]]
    any_block = blocked.any(axis=2)
    first = np.argmax(blocked, axis=2)
    length = np.where(any_block, first * step, n * step) * res
    return np.minimum(length, max_m)


def difficulty_metrics(
    occupied: np.ndarray, resolution: float, path: GroundTruthPath
) -> dict[str, float]:
    """BARN-style metrics of the grid ``occupied (H, W) bool`` along ``path``."""
    occ = np.asarray(occupied, dtype=bool)
    cells = path.cells
    dist = ndimage.distance_transform_edt(~occ) * resolution
    dco = float(dist[cells[:, 1], cells[:, 0]].mean())

    angles = np.arange(N_RAYS) * (2.0 * math.pi / N_RAYS)
    vis = _ray_lengths(occ, cells, angles, VISIBILITY_MAX_M, resolution)
    avg_vis = float(vis.mean())

    disp_rays = _ray_lengths(occ, cells, angles, DISPERSION_RADIUS_M, resolution)
    open_ = disp_rays >= DISPERSION_RADIUS_M - 1e-9
    changes = (open_ != np.roll(open_, -1, axis=1)).sum(axis=1)
    dispersion = float(changes.mean())

    axes = np.array([0.0, 0.25, 0.5, 0.75]) * math.pi
    both = np.concatenate([axes, axes + math.pi])
    chords = _ray_lengths(occ, cells, both, VISIBILITY_MAX_M, resolution)
    widths = chords[:, :4] + chords[:, 4:]
    char_dim = float(widths.min(axis=1).mean())

    chord = float(np.linalg.norm(path.points[-1] - path.points[0]))
    tort = path.grid_length_m / chord if chord > 0 else 1.0
    ratio = path.length_m / chord if chord > 0 else 1.0
    return {
        "dist_closest_obstacle_m": dco,
        "avg_visibility_m": avg_vis,
        "dispersion": dispersion,
        "characteristic_dimension_m": char_dim,
        "tortuosity": tort,
        "geodesic_euclidean_ratio": ratio,
        "geodesic_m": path.length_m,
        "euclidean_m": chord,
    }
