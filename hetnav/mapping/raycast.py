"""Ray casting on occupancy grids: exact Bresenham traversal and the log-odds scan update.

A beam runs from the sensor's cell to its end cell along the integer Bresenham line (Bresenham
1965: one cell per step of the major axis, ties kept on the start's side). :func:`bresenham`
returns that line, and :func:`integrate_scan`'s numba kernel walks the cells of the very same
routine, so the cells it touches are the Bresenham cells exactly, never an approximation.

The inverse sensor model (:class:`~hetnav.config.InverseSensorModelConfig`): cells a beam
passes through get ``l_free``, its end cell ``l_occ``, and every cell it touches is clamped to
``[l_min, l_max]``. All free-space updates of a scan are applied before its hits, so a wall cell
crossed at a grazing angle by one beam and hit by another keeps its hit. A beam with no return
(``inf``, or at ``range_max``) clears free space up to ``no_return_clear_m`` and marks nothing
occupied; a beam shorter than ``range_min`` or ``nan`` is ignored.

World <-> cell conversion is :meth:`OccupancyGrid.world_to_cell`, applied to the beam
endpoints in numpy; the kernels only see integer cells.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hetnav.config import InverseSensorModelConfig
from hetnav.types import LaserScan, OccupancyGrid, Pose2D

__all__ = ["beam_endpoints", "bresenham", "integrate_scan"]


@numba.njit(cache=True, nogil=True)
def _bresenham_into(x0: int, y0: int, x1: int, y1: int, out: np.ndarray) -> int:
    """Write the Bresenham cells from ``(x0, y0)`` to ``(x1, y1)`` (both included) into
    ``out (K, 2) int64``; returns ``K = max(|dx|, |dy|) + 1``.

    Classic form: one cell per step along the major axis; the minor axis advances when the
    decision variable ``D = 2 d_minor - d_major`` (updated incrementally) is positive, so an
    exact tie stays on the row nearer the start. The line is symmetric under reflection.
    """
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    sx = 1 if x1 >= x0 else -1
    sy = 1 if y1 >= y0 else -1
    steep = dy > dx
    major = dy if steep else dx
    minor = dx if steep else dy
    d = 2 * minor - major
    a = 0  # offset along the minor axis
    for i in range(major + 1):
        if steep:
            out[i, 0] = x0 + a * sx
            out[i, 1] = y0 + i * sy
        else:
            out[i, 0] = x0 + i * sx
            out[i, 1] = y0 + a * sy
        if d > 0:
            a += 1
            d -= 2 * major
        d += 2 * minor
    return major + 1


def bresenham(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The Bresenham line of cells from ``start`` to ``end``, both included.

    start, end : (2,) array_like of int, cells as ``(ix, iy)``

    Returns
    -------
    (K, 2) ndarray of int64, ``K = max(|dx|, |dy|) + 1``, consecutive cells 8-adjacent.
    """
    x0, y0 = (int(v) for v in np.asarray(start).reshape(2))
    x1, y1 = (int(v) for v in np.asarray(end).reshape(2))
    out = np.empty((max(abs(x1 - x0), abs(y1 - y0)) + 1, 2), dtype=np.int64)
    n = _bresenham_into(x0, y0, x1, y1, out)
    return out[:n]


@numba.njit(cache=True, nogil=True)
def _integrate_kernel(
    log_odds: np.ndarray,
    sx: int,
    sy: int,
    ends: np.ndarray,
    hit: np.ndarray,
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> None:
    """Update ``log_odds (H, W) float32`` in place for beams from cell ``(sx, sy)`` to
    ``ends (B, 2) int64``; ``hit (B,) bool`` says which end cells are returns."""
    h, w = log_odds.shape
    lf = np.float32(l_free)
    lo_ = np.float32(l_occ)
    mn = np.float32(l_min)
    mx = np.float32(l_max)
    longest = 0
    for b in range(ends.shape[0]):
        longest = max(longest, abs(ends[b, 0] - sx), abs(ends[b, 1] - sy))
    line = np.empty((longest + 1, 2), dtype=np.int64)
    for b in range(ends.shape[0]):
        n = _bresenham_into(sx, sy, ends[b, 0], ends[b, 1], line)
        if hit[b]:
            n -= 1  # the end cell gets its hit below
        for k in range(n):
            x = line[k, 0]
            y = line[k, 1]
            if 0 <= x < w and 0 <= y < h:
                v = log_odds[y, x] + lf
                log_odds[y, x] = mn if v < mn else (mx if v > mx else v)
    for b in range(ends.shape[0]):
        if hit[b]:
            x = ends[b, 0]
            y = ends[b, 1]
            if 0 <= x < w and 0 <= y < h:
                v = log_odds[y, x] + lo_
                log_odds[y, x] = mn if v < mn else (mx if v > mx else v)


def beam_endpoints(
    scan: LaserScan,
    pose: Pose2D | np.ndarray,
    model: InverseSensorModelConfig,
    lidar_pose: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each usable beam of ``scan`` ends, in the world.

    pose : the robot (base) pose in the world; ``lidar_pose (3,)`` the LiDAR in the base frame
        (default: at the base)

    Returns
    -------
    origin : (2,) ndarray of float64, the sensor position [m]
    ends : (B, 2) ndarray of float64, beam ends [m] (returns, or the cleared length)
    hit : (B,) ndarray of bool, which ends are returns that mark a cell occupied
    """
    p = pose.as_array() if isinstance(pose, Pose2D) else np.asarray(pose, dtype=np.float64)
    if lidar_pose is not None:
        lp = np.asarray(lidar_pose, dtype=np.float64)
        c, s = math.cos(p[2]), math.sin(p[2])
        p = np.array([p[0] + c * lp[0] - s * lp[1], p[1] + s * lp[0] + c * lp[1], p[2] + lp[2]])
    r = scan.ranges.astype(np.float64)
    with np.errstate(invalid="ignore"):
        no_return = np.isposinf(r) | (r >= scan.range_max)
        ret = np.isfinite(r) & (r >= scan.range_min) & ~no_return
    far = ret & (r > model.max_range_m)
    hit = ret & ~far
    length = np.where(hit, r, np.where(far, model.max_range_m, model.no_return_clear_m))
    use = hit | far | (no_return & (model.no_return_clear_m > 0))
    a = scan.angles[use] + p[2]
    ln = length[use]
    ends = np.stack([p[0] + ln * np.cos(a), p[1] + ln * np.sin(a)], axis=-1)
    return p[:2].copy(), ends, hit[use]


def integrate_scan(
    grid: OccupancyGrid,
    scan: LaserScan,
    pose: Pose2D | np.ndarray,
    model: InverseSensorModelConfig | None = None,
    *,
    lidar_pose: np.ndarray | None = None,
) -> None:
    """Ray-cast ``scan`` taken at ``pose`` into ``grid.log_odds``, in place.

    grid : OccupancyGrid, updated in place (cells outside it are skipped)
    scan : LaserScan, in the LiDAR frame
    pose : Pose2D or (3,) ndarray, the robot pose in the grid's world frame
    model : the inverse sensor model (default :class:`InverseSensorModelConfig`)
    lidar_pose : (3,) ndarray, the LiDAR in the robot frame (default at the robot)
    """
    m = model if model is not None else InverseSensorModelConfig()
    origin, ends, hit = beam_endpoints(scan, pose, m, lidar_pose)
    if ends.shape[0] == 0:
        return
    s_cell = grid.world_to_cell(origin)
    e_cells = np.ascontiguousarray(grid.world_to_cell(ends))
    if grid.log_odds.dtype != np.float32 or not grid.log_odds.flags.c_contiguous:
        raise ValueError("grid.log_odds must be a C-contiguous float32 array")
    _integrate_kernel(
        grid.log_odds,
        int(s_cell[0]),
        int(s_cell[1]),
        e_cells,
        np.ascontiguousarray(hit),
        m.l_free,
        m.l_occ,
        m.l_min,
        m.l_max,
    )
