"""Per-particle maps that share memory: square tiles, copied on write.

Every particle of the SLAM filter owns a map, but after resampling many particles descend
from one ancestor and their maps are the same almost everywhere. :class:`TiledMaps` keeps one
pool of ``S x S`` tiles and, per particle, a table of tile indices (``-1``: nothing seen
there). Resampling copies table rows, not cells; a particle that writes into a tile it shares
first copies that tile (copy on write). Reference counts say which tiles are shared and which
are free for reuse.

A cell holds what GMapping's scan matcher needs (Grisetti et al. 2007): how often a beam
crossed or ended in it (``visits``), how often a beam ended in it (``hits``), and the sum of the
hit points' offsets inside the cell (``sum_x, sum_y``, in cell units), so that the mean hit
point is known to better than a cell.

Coordinates here are continuous cell coordinates of the tables' frame: the world point
``(x, y)`` is at ``((x - ox) / res, (y - oy) / res)`` with ``(ox, oy)`` :attr:`TiledMaps.origin`;
that conversion is made by :meth:`OccupancyGrid.world_to_cell_float` on :attr:`TiledMaps.frame`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hetnav.mapping.raycast import _bresenham_into
from hetnav.types import OccupancyGrid, Pose2D

__all__ = ["TiledMaps"]

VISITS, HITS, SUM_X, SUM_Y = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True, inline="always")
def tile_shift(pool: np.ndarray) -> int:
    """``log2`` of the tile side (tiles are ``2^shift`` cells wide, so that a cell's tile is
    a shift away: integer division is slow in the inner loops)."""
    sh = 0
    while (1 << sh) < pool.shape[1]:
        sh += 1
    return sh


@numba.njit(cache=True, nogil=True, inline="always")
def tile_at(table: np.ndarray, p: int, ix: int, iy: int, sh: int) -> int:
    """Pool index of the tile holding cell ``(ix, iy)`` of particle ``p``, ``-1`` if none;
    ``sh`` is :func:`tile_shift`."""
    if ix < 0 or iy < 0:
        return -1
    tx = ix >> sh
    ty = iy >> sh
    if ty >= table.shape[1] or tx >= table.shape[2]:
        return -1
    return table[p, ty, tx]


@numba.njit(cache=True, nogil=True)
def _writable_tile(
    table: np.ndarray,
    pool: np.ndarray,
    ref: np.ndarray,
    free: np.ndarray,
    n_free: np.ndarray,
    p: int,
    tx: int,
    ty: int,
) -> int:
    """The tile of particle ``p`` at table cell ``(tx, ty)``, made private (allocated or
    copied) so that it can be written. Returns ``-1`` when the pool is exhausted."""
    t = table[p, ty, tx]
    if t >= 0 and ref[t] == 1:
        return t
    if n_free[0] == 0:
        return -1
    n_free[0] -= 1
    new = free[n_free[0]]
    if t < 0:
        pool[new] = 0.0
    else:
        pool[new] = pool[t]
        ref[t] -= 1
    ref[new] = 1
    table[p, ty, tx] = new
    return new


@numba.njit(cache=True, nogil=True)
def _register(
    table: np.ndarray,
    pool: np.ndarray,
    ref: np.ndarray,
    free: np.ndarray,
    n_free: np.ndarray,
    p: int,
    sx: float,
    sy: float,
    ex: np.ndarray,
    ey: np.ndarray,
    hit: np.ndarray,
) -> int:
    """Add a scan to particle ``p``'s map: sensor at ``(sx, sy)``, beam ends ``ex, ey (B,)``
    (continuous cells), ``hit (B,)`` marks returns. Returns 0, or -1 if the pool ran out."""
    s = pool.shape[1]
    sh = tile_shift(pool)
    th = table.shape[1]
    tw = table.shape[2]
    x0 = int(math.floor(sx))
    y0 = int(math.floor(sy))
    longest = 0
    for b in range(ex.shape[0]):
        longest = max(longest, abs(int(math.floor(ex[b])) - x0), abs(int(math.floor(ey[b])) - y0))
    line = np.empty((longest + 1, 2), dtype=np.int64)
    for b in range(ex.shape[0]):
        x1 = int(math.floor(ex[b]))
        y1 = int(math.floor(ey[b]))
        n = _bresenham_into(x0, y0, x1, y1, line)
        for k in range(n):
            ix = line[k, 0]
            iy = line[k, 1]
            if ix < 0 or iy < 0 or ix >= tw * s or iy >= th * s:
                continue
            tx = ix >> sh
            ty = iy >> sh
            t = table[p, ty, tx]
            if t < 0 or ref[t] != 1:  # the slow path (a call) only when the tile is not ours
                t = _writable_tile(table, pool, ref, free, n_free, p, tx, ty)
                if t < 0:
                    return -1
            cy = iy - ty * s
            cx = ix - tx * s
            pool[t, cy, cx, VISITS] += 1.0
            if k == n - 1 and hit[b]:
                pool[t, cy, cx, HITS] += 1.0
                pool[t, cy, cx, SUM_X] += ex[b] - x1
                pool[t, cy, cx, SUM_Y] += ey[b] - y1
    return 0


@numba.njit(cache=True, nogil=True)
def _render(table: np.ndarray, pool: np.ndarray, p: int, out: np.ndarray) -> None:
    """Fill ``out (2, H, W) float32`` with the visits and hits of particle ``p``."""
    s = pool.shape[1]
    for ty in range(table.shape[1]):
        for tx in range(table.shape[2]):
            t = table[p, ty, tx]
            if t < 0:
                continue
            for cy in range(s):
                for cx in range(s):
                    out[0, ty * s + cy, tx * s + cx] = pool[t, cy, cx, VISITS]
                    out[1, ty * s + cy, tx * s + cx] = pool[t, cy, cx, HITS]


class TiledMaps:
    """The maps of ``particles`` particles over one growing, tiled frame.

    Parameters
    ----------
    particles : int
    resolution : float, metres per cell
    center : (2,) world point the first tables are centred on [m]
    half_size_m : float, initial half width of the covered square [m]; tables grow on demand
    tile : int, cells per tile side
    """

    def __init__(
        self,
        particles: int,
        resolution: float,
        center: np.ndarray,
        *,
        half_size_m: float = 20.0,
        tile: int = 32,
        initial_tiles: int = 256,
    ) -> None:
        if particles < 1:
            raise ValueError(f"particles must be >= 1, got {particles}")
        if tile < 4 or tile & (tile - 1):
            raise ValueError(f"tile must be a power of two >= 4, got {tile}")
        self.tile = int(tile)
        self.resolution = float(resolution)
        span = self.tile * self.resolution  # [m] per tile
        n = max(1, int(math.ceil(half_size_m / span)))
        c = np.asarray(center, dtype=np.float64).reshape(2)
        origin = Pose2D(
            math.floor(c[0] / span) * span - n * span, math.floor(c[1] / span) * span - n * span
        )
        self.frame = OccupancyGrid(np.zeros((1, 1), dtype=np.float32), self.resolution, origin)
        self.table = np.full((particles, 2 * n + 1, 2 * n + 1), -1, dtype=np.int32)
        self.pool = np.zeros((initial_tiles, self.tile, self.tile, 4), dtype=np.float32)
        self.ref = np.zeros(initial_tiles, dtype=np.int32)
        self.free = np.arange(initial_tiles - 1, -1, -1, dtype=np.int32)
        self.n_free = np.array([initial_tiles], dtype=np.int64)

    # -- geometry ----------------------------------------------------------------------
    @property
    def particles(self) -> int:
        return int(self.table.shape[0])

    @property
    def origin(self) -> Pose2D:
        """World position of the lower-left corner of table cell (0, 0)."""
        return self.frame.origin

    @property
    def shape_cells(self) -> tuple[int, int]:
        """``(H, W)`` cells covered by the tables."""
        return self.table.shape[1] * self.tile, self.table.shape[2] * self.tile

    def to_cells(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` -> continuous cell coordinates of this frame."""
        return self.frame.world_to_cell_float(xy)

    def cover(self, lo_xy: np.ndarray, hi_xy: np.ndarray) -> None:
        """Grow the tables (by whole tiles) until they cover the box ``[lo, hi]`` [m]."""
        c_lo = np.floor(self.to_cells(np.asarray(lo_xy)) / self.tile).astype(int)
        c_hi = np.floor(self.to_cells(np.asarray(hi_xy)) / self.tile).astype(int)
        th, tw = self.table.shape[1:]
        left, bottom = max(0, -c_lo[0]), max(0, -c_lo[1])
        right, top = max(0, c_hi[0] - tw + 1), max(0, c_hi[1] - th + 1)
        if left or bottom or right or top:
            # grow with slack so that a robot driving on does not pad at every scan
            left, bottom, right, top = (v + 4 if v else 0 for v in (left, bottom, right, top))
            self.table = np.pad(
                self.table, ((0, 0), (bottom, top), (left, right)), constant_values=-1
            )
            span = self.tile * self.resolution
            o = self.origin
            self.frame = OccupancyGrid(
                self.frame.log_odds, self.resolution, Pose2D(o.x - left * span, o.y - bottom * span)
            )

    # -- memory ------------------------------------------------------------------------
    def reserve(self, tiles: int) -> None:
        """Make sure at least ``tiles`` free tiles are in the pool (grows it if needed)."""
        have = int(self.n_free[0])
        if have >= tiles:
            return
        old = self.pool.shape[0]
        add = max(tiles - have, old // 2)
        self.pool = np.concatenate(
            [self.pool, np.zeros((add, self.tile, self.tile, 4), dtype=np.float32)]
        )
        self.ref = np.concatenate([self.ref, np.zeros(add, dtype=np.int32)])
        # the free stack is popped from the end of its live part free[:n_free]
        fresh = np.arange(old + add - 1, old - 1, -1, dtype=np.int32)
        self.free = np.concatenate([fresh, self.free[:have]])
        self.n_free[0] = have + add

    def tiles_used(self) -> int:
        return int((self.ref > 0).sum())

    def bytes_used(self) -> int:
        """Bytes of the tiles in use plus the tables."""
        return self.tiles_used() * self.pool[0].nbytes + self.table.nbytes

    def bytes_allocated(self) -> int:
        return int(self.pool.nbytes + self.table.nbytes + self.ref.nbytes + self.free.nbytes)

    # -- particles ---------------------------------------------------------------------
    def resample(self, parents: np.ndarray) -> None:
        """Particle ``i`` becomes a copy of particle ``parents[i]`` (maps shared)."""
        self.table = self.table[np.asarray(parents, dtype=np.int64)]
        self._recount()

    def share(self, src: int, dst: np.ndarray) -> None:
        """Particles ``dst`` take particle ``src``'s map (shared, no cell copied)."""
        self.table[np.asarray(dst, dtype=np.int64)] = self.table[src]
        self._recount()

    def _recount(self) -> None:
        live = self.table[self.table >= 0]
        self.ref = np.bincount(live, minlength=self.pool.shape[0]).astype(np.int32)
        free = np.flatnonzero(self.ref == 0).astype(np.int32)[::-1].copy()
        self.free = free
        self.n_free[0] = free.size

    def register(self, p: int, sensor_cell: np.ndarray, ends_cell: np.ndarray, hit: np.ndarray):
        """Add a scan to particle ``p``'s map.

        sensor_cell : (2,) continuous cells of the sensor
        ends_cell : (B, 2) continuous cells of the beam ends
        hit : (B,) bool, which ends are returns
        """
        if ends_cell.shape[0] == 0:
            return
        lo = np.minimum(ends_cell.min(axis=0), sensor_cell)
        hi = np.maximum(ends_cell.max(axis=0), sensor_cell)
        need = int(np.prod(np.floor(hi / self.tile) - np.floor(lo / self.tile) + 1))
        self.reserve(need)
        rc = _register(
            self.table,
            self.pool,
            self.ref,
            self.free,
            self.n_free,
            int(p),
            float(sensor_cell[0]),
            float(sensor_cell[1]),
            np.ascontiguousarray(ends_cell[:, 0]),
            np.ascontiguousarray(ends_cell[:, 1]),
            np.ascontiguousarray(hit),
        )
        if rc != 0:  # pragma: no cover - reserve() makes this unreachable
            raise RuntimeError("tile pool exhausted")

    def counts(self, p: int) -> tuple[np.ndarray, np.ndarray]:
        """``visits, hits`` of particle ``p`` as ``(H, W) float32`` arrays over the frame."""
        h, w = self.shape_cells
        out = np.zeros((2, h, w), dtype=np.float32)
        _render(self.table, self.pool, int(p), out)
        return out[0], out[1]
