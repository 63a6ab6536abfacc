"""Straight segments on a grid: which cells they cross, whether they stay free, how close
they come to obstacles, and line-of-sight shortening of a polyline.

Coordinates are continuous cell coordinates ``(fx, fy)`` (cell ``(ix, iy)`` spans
``[ix, ix + 1) x [iy, iy + 1)``, its centre at ``(ix + 0.5, iy + 0.5)``; see
:meth:`hetnav.types.OccupancyGrid.world_to_cell_float`). A segment crosses every cell its
interior touches (a supercover traversal); where it passes exactly through a cell corner,
both cells beside the corner count as crossed, so a free segment never cuts a corner.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["path_clearance", "segment_cells", "segment_check", "shortcut_polyline"]


@numba.njit(cache=True)
def _segment_check(free, dist, ax, ay, bx, by):  # pragma: no cover - compiled
    """(all cells free and in bounds, minimum of ``dist`` over the crossed cells)."""
    H, W = free.shape
    ix = int(math.floor(ax))
    iy = int(math.floor(ay))
    jx = int(math.floor(bx))
    jy = int(math.floor(by))
    best = np.inf
    if ix < 0 or iy < 0 or ix >= W or iy >= H:
        return False, best
    if not free[iy, ix]:
        return False, min(best, dist[iy, ix])
    best = min(best, dist[iy, ix])
    dx = bx - ax
    dy = by - ay
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    if dx != 0.0:
        tdx = abs(1.0 / dx)
        nx = (ix + 1 - ax) if dx > 0 else (ax - ix)
        tmx = nx * tdx
    else:
        tdx = np.inf
        tmx = np.inf
    if dy != 0.0:
        tdy = abs(1.0 / dy)
        ny = (iy + 1 - ay) if dy > 0 else (ay - iy)
        tmy = ny * tdy
    else:
        tdy = np.inf
        tmy = np.inf
    n = abs(jx - ix) + abs(jy - iy)
    steps = 0
    while (ix != jx or iy != jy) and steps <= n + 2:
        steps += 1
        if abs(tmx - tmy) <= 1e-12:
            # through a corner: both side cells count
            for cx, cy in ((ix + sx, iy), (ix, iy + sy)):
                if cx < 0 or cy < 0 or cx >= W or cy >= H or not free[cy, cx]:
                    return False, best
                best = min(best, dist[cy, cx])
            ix += sx
            iy += sy
            tmx += tdx
            tmy += tdy
        elif tmx < tmy:
            ix += sx
            tmx += tdx
        else:
            iy += sy
            tmy += tdy
        if ix < 0 or iy < 0 or ix >= W or iy >= H or not free[iy, ix]:
            return False, best
        best = min(best, dist[iy, ix])
    return True, best


def segment_check(
    free: np.ndarray, dist: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[bool, float]:
    """Whether segment ``a -> b`` (continuous cell coordinates) crosses only free cells, and
    the minimum of ``dist`` over the cells it crosses (up to the first blocked one).

    Parameters
    ----------
    free : (H, W) ndarray of bool
    dist : (H, W) ndarray of float64
        Any per-cell value, usually the distance to the nearest obstacle [m].
    a, b : (2,) float
    """
    ok, m = _segment_check(
        np.asarray(free, dtype=np.bool_),
        np.asarray(dist, dtype=np.float64),
        float(a[0]),
        float(a[1]),
        float(b[0]),
        float(b[1]),
    )
    return bool(ok), float(m)


def segment_cells(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cells ``(K, 2)`` ``(ix, iy)`` that segment ``a -> b`` crosses, in order (both
    corner cells where it passes through a cell corner). A plain-Python twin of the compiled
    traversal, for drawing and tests."""
    ax, ay = float(a[0]), float(a[1])
    bx, by = float(b[0]), float(b[1])
    ix, iy = math.floor(ax), math.floor(ay)
    jx, jy = math.floor(bx), math.floor(by)
    cells = [(ix, iy)]
    dx, dy = bx - ax, by - ay
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    tdx = abs(1.0 / dx) if dx else math.inf
    tdy = abs(1.0 / dy) if dy else math.inf
    tmx = ((ix + 1 - ax) if dx > 0 else (ax - ix)) * tdx if dx else math.inf
    tmy = ((iy + 1 - ay) if dy > 0 else (ay - iy)) * tdy if dy else math.inf
    while (ix, iy) != (jx, jy):
        if abs(tmx - tmy) <= 1e-12:
            cells += [(ix + sx, iy), (ix, iy + sy)]
            ix, iy, tmx, tmy = ix + sx, iy + sy, tmx + tdx, tmy + tdy
        elif tmx < tmy:
            ix, tmx = ix + sx, tmx + tdx
        else:
            iy, tmy = iy + sy, tmy + tdy
        cells.append((ix, iy))
    return np.asarray(cells, dtype=np.int64)


@numba.njit(cache=True)
def _path_clearance(free, dist, pts):  # pragma: no cover - compiled
    best = np.inf
    ok_all = True
    if pts.shape[0] == 1:
        ix = int(math.floor(pts[0, 0]))
        iy = int(math.floor(pts[0, 1]))
        return bool(free[iy, ix]), dist[iy, ix]
    for i in range(pts.shape[0] - 1):
        ok, m = _segment_check(free, dist, pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1])
        ok_all = ok_all and ok
        best = min(best, m)
    return ok_all, best


def path_clearance(free: np.ndarray, dist: np.ndarray, points: np.ndarray) -> tuple[bool, float]:
    """Whether a polyline ``(K, 2)`` (continuous cell coordinates) stays on free cells, and the
    minimum of ``dist`` over every cell it crosses."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    ok, m = _path_clearance(
        np.asarray(free, dtype=np.bool_), np.asarray(dist, dtype=np.float64), pts
    )
    return bool(ok), float(m)


@numba.njit(cache=True)
def _shortcut(free, dist, pts, cap):  # pragma: no cover - compiled
    n = pts.shape[0]
    H, W = free.shape
    # clearance of each vertex, lowered to that of the segment arriving at it
    vclear = np.empty(n, dtype=np.float64)
    for k in range(n):
        ix = min(max(int(math.floor(pts[k, 0])), 0), W - 1)
        iy = min(max(int(math.floor(pts[k, 1])), 0), H - 1)
        vclear[k] = dist[iy, ix]
        if k > 0:
            m = _segment_check(free, dist, pts[k - 1, 0], pts[k - 1, 1], pts[k, 0], pts[k, 1])[1]
            vclear[k] = min(vclear[k], m)
    keep = np.empty(n, dtype=np.int64)
    nk = 0
    i = 0
    keep[nk] = 0
    nk += 1
    while i < n - 1:
        best = i + 1
        sub = min(vclear[i], vclear[i + 1])
        j = i + 2
        while j < n:
            sub = min(sub, vclear[j])
            need = min(sub, cap)
            ok, m = _segment_check(free, dist, pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1])
            if not ok or m < need:
                break
            best = j
            j += 1
        keep[nk] = best
        nk += 1
        i = best
    return keep[:nk]


def shortcut_polyline(
    free: np.ndarray,
    dist: np.ndarray,
    points: np.ndarray,
    *,
    clearance_cap: float = math.inf,
) -> np.ndarray:
    """Shorten a polyline by line-of-sight shortcuts that keep its clearance.

    From each kept vertex the walk goes forward as long as the segment to the next vertex
    crosses only free cells and comes no closer to obstacles than ``min(clearance of the
    vertices it replaces, clearance_cap)``; so shortening never lowers the path's minimum
    clearance below ``min(its old minimum, clearance_cap)``.

    Parameters
    ----------
    free : (H, W) ndarray of bool
    dist : (H, W) ndarray of float64, clearance of each cell
    points : (K, 2) ndarray of float, continuous cell coordinates; consecutive vertices
        must be joined by free segments
    clearance_cap : float
        Never demand more clearance than this.

    Returns
    -------
    (M,) ndarray of int64
        Indices of the kept vertices (first and last included).
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    if len(pts) <= 2:
        return np.arange(len(pts), dtype=np.int64)
    fr = np.asarray(free, dtype=np.bool_)
    d = np.asarray(dist, dtype=np.float64)
    return _shortcut(fr, d, pts, float(clearance_cap))
