"""nav2-style costmaps: a static layer from an occupancy grid, stamped obstacle footprints,
and inflation by the robot's radius.

Cost values follow nav2 (:mod:`hetnav.types`): 0 free, 253 inscribed (the robot's centre
may not go there), 254 lethal, 255 unknown. With ``d`` the distance [m] from a cell's centre
to the centre of the nearest lethal cell and ``r = robot_radius_m + footprint_padding_m +
resolution / sqrt(2)`` (the inscribed radius, padded by half a cell diagonal for the extent of
the obstacle cell):

* ``d == 0``: 254; ``0 < d <= r``: 253;
* ``r < d <= inflation_radius_m``: ``floor(252 * exp(-cost_scaling_factor * (d - r)))``;
* beyond: 0. Unknown cells stay 255 unless they are inscribed (then 253), as in nav2.

The pure functions (:func:`inflate`, :func:`costs_from_grid`, :func:`cost_multiplier`) work on
plain arrays; :class:`Costmap` keeps the layers and updates only the window around a stamped
or cleared footprint.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterator
from contextlib import contextmanager

import numpy as np
from skimage.draw import polygon as _fill_polygon

from hetnav.config import PlannerConfig
from hetnav.planning.edt import distance_to_mask_m
from hetnav.types import (
    COST_INSCRIBED,
    COST_LETHAL,
    COST_UNKNOWN,
    OccupancyGrid,
)

__all__ = [
    "Costmap",
    "cost_multiplier",
    "costs_from_grid",
    "inflate",
    "inscribed_radius_m",
    "rasterize_circle",
    "rasterize_points",
    "rasterize_polygon",
]


def inscribed_radius_m(resolution: float, config: PlannerConfig) -> float:
    """The distance [m] between cell centres within which a cell is inscribed (253)."""
    return config.robot_radius_m + config.footprint_padding_m + resolution * math.sqrt(0.5)


def _distance_m(lethal: np.ndarray, resolution: float) -> np.ndarray:
    if not lethal.any():
        return np.full(lethal.shape, np.inf)
    return distance_to_mask_m(lethal, resolution)


def _costs_from_distance(
    dist_m: np.ndarray, unknown: np.ndarray, resolution: float, config: PlannerConfig
) -> np.ndarray:
    r_ins = inscribed_radius_m(resolution, config)
    out = np.zeros(dist_m.shape, dtype=np.uint8)
    ring = (dist_m > r_ins) & (dist_m <= config.inflation_radius_m)
    if ring.any():
        decay = np.exp(-config.cost_scaling_factor * (dist_m[ring] - r_ins))
        out[ring] = np.floor((COST_INSCRIBED - 1) * decay).astype(np.uint8)
    out[unknown] = COST_UNKNOWN
    out[dist_m <= r_ins] = COST_INSCRIBED
    out[dist_m == 0] = COST_LETHAL
    return out


def inflate(
    lethal: np.ndarray,
    resolution: float,
    config: PlannerConfig | None = None,
    *,
    unknown: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Inflate lethal cells into nav2 costs.

    Parameters
    ----------
    lethal : (H, W) ndarray of bool
        Lethal (occupied) cells. Not modified.
    resolution : float
        Metres per cell.
    config : PlannerConfig, optional
    unknown : (H, W) ndarray of bool, optional
        Unknown cells (cost 255 unless inscribed).

    Returns
    -------
    costs : (H, W) ndarray of uint8
    distance_m : (H, W) ndarray of float64
        Distance from each cell centre to the nearest lethal cell centre [m]; ``inf`` if none.
    """
    cfg = config if config is not None else PlannerConfig()
    le = np.asarray(lethal, dtype=bool)
    unk = np.zeros(le.shape, dtype=bool) if unknown is None else np.asarray(unknown, dtype=bool)
    dist = _distance_m(le, resolution)
    return _costs_from_distance(dist, unk & ~le, resolution, cfg), dist


def costs_from_grid(
    grid: OccupancyGrid,
    config: PlannerConfig | None = None,
    *,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> np.ndarray:
    """nav2 costs ``(H, W) uint8`` of an occupancy grid (map_server's trinary thresholds)."""
    t = grid.trinary(occupied_thresh, free_thresh)
    return inflate(t == 1, grid.resolution, config, unknown=t == -1)[0]


def cost_multiplier(
    costs: np.ndarray, weight: float, *, unknown_is_free: bool = False
) -> np.ndarray:
    """Per-cell step multipliers ``1 + weight * cost / 252`` for cost-aware A*.

    Parameters
    ----------
    costs : (H, W) ndarray of uint8
    weight : float, >= 0
    unknown_is_free : bool
        Unknown cells (255) get multiplier 1 (else ``inf``, like 253 and 254).

    Returns
    -------
    (H, W) ndarray of float64, ``inf`` where the robot's centre may not go.
    """
    c = np.asarray(costs)
    mult = 1.0 + float(weight) * c.astype(np.float64) / (COST_INSCRIBED - 1)
    mult[c >= COST_INSCRIBED] = np.inf
    if unknown_is_free:
        mult[c == COST_UNKNOWN] = 1.0
    return mult


# -- rasterizing footprints ---------------------------------------------------------------


def _cells_in_grid(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    cells = cells[grid.in_bounds(cells)]
    if not len(cells):
        return cells
    # unique rows in (ix, iy) order, as np.unique(axis=0) gives them, by one flat key
    flat = np.unique(cells[:, 0] * grid.height + cells[:, 1])
    return np.stack([flat // grid.height, flat % grid.height], axis=-1)


def rasterize_points(grid: OccupancyGrid, points_xy: np.ndarray) -> np.ndarray:
    """Cells ``(K, 2)`` ``(ix, iy)`` containing the world points ``(N, 2)`` (inside the grid)."""
    return _cells_in_grid(grid, grid.world_to_cell(np.asarray(points_xy, dtype=np.float64)))


def rasterize_polygon(grid: OccupancyGrid, vertices_xy: np.ndarray) -> np.ndarray:
    """Cells ``(K, 2)`` whose centre lies inside the polygon ``(N, 2)`` [m], plus the cells
    holding its vertices (so a polygon smaller than a cell still marks one)."""
    v = np.asarray(vertices_xy, dtype=np.float64).reshape(-1, 2)
    f = grid.world_to_cell_float(v) - 0.5  # skimage: pixel centres at integers
    rr, cc = _fill_polygon(f[:, 1], f[:, 0])
    inside = np.stack([cc, rr], axis=1)
    return _cells_in_grid(grid, np.concatenate([inside, grid.world_to_cell(v)]))


def rasterize_circle(grid: OccupancyGrid, centre_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """Cells ``(K, 2)`` whose centre lies within ``radius_m`` of ``centre_xy``, plus the cell
    holding the centre."""
    c = np.asarray(centre_xy, dtype=np.float64).reshape(2)
    res = grid.resolution
    lo = grid.world_to_cell(c - radius_m)
    hi = grid.world_to_cell(c + radius_m)
    ix, iy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    cells = np.stack([ix.ravel(), iy.ravel()], axis=1)
    centres = grid.cell_to_world(cells)
    near = np.hypot(centres[:, 0] - c[0], centres[:, 1] - c[1]) <= radius_m + 1e-12 * res
    return _cells_in_grid(grid, np.concatenate([cells[near], grid.world_to_cell(c)[None]]))


# -- layered costmap ------------------------------------------------------------------------


class Costmap:
    """A static layer, an obstacle layer of stamped footprints, and their inflation.

    Parameters
    ----------
    grid : OccupancyGrid
        The map (its geometry is the costmap's); read with map_server's thresholds.
    config : PlannerConfig, optional
    occupied_thresh, free_thresh : float
        Trinary thresholds on the grid's probabilities.

    Footprints are stamped under a key (a fused obstacle's track id, say) and cleared by the
    same key. Stamping and clearing recompute costs only in the window the footprint can
    reach (its bounding box grown by the inflation radius); :attr:`distance_m` is recomputed
    in full when it is read after a change.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        config: PlannerConfig | None = None,
        *,
        occupied_thresh: float = 0.65,
        free_thresh: float = 0.196,
    ) -> None:
        self.grid = grid
        self.config = config if config is not None else PlannerConfig()
        t = grid.trinary(occupied_thresh, free_thresh)
        self._static = t == 1
        self._unknown = t == -1
        self._count = np.zeros(t.shape, dtype=np.uint16)  # footprints covering each cell
        self._stamps: dict[Hashable, np.ndarray] = {}
        self._costs, self._dist = inflate(
            self._static, grid.resolution, self.config, unknown=self._unknown
        )
        self._static_dist = self._dist
        self._static_dist.setflags(write=False)
        self._dist_dirty = False
        self._pending: list[np.ndarray] | None = None  # changed cells, inside batch()
        self.version = 0  # bumped on every change, so caches can tell

    # -- views ------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self._static.shape

    @property
    def costs(self) -> np.ndarray:
        """``(H, W) uint8`` nav2 costs (a read-only view)."""
        v = self._costs.view()
        v.setflags(write=False)
        return v

    @property
    def lethal(self) -> np.ndarray:
        """``(H, W) bool``: static obstacles and stamped footprints."""
        return self._static | (self._count > 0)

    @property
    def obstacle_layer(self) -> np.ndarray:
        """``(H, W) bool``: the stamped footprints only."""
        return self._count > 0

    @property
    def distance_m(self) -> np.ndarray:
        """``(H, W) float64`` distance from each cell centre to the nearest lethal one [m]."""
        if self._dist_dirty:
            self._dist = _distance_m(self.lethal, self.grid.resolution)
            self._dist_dirty = False
        v = self._dist.view()
        v.setflags(write=False)
        return v

    @property
    def static_distance_m(self) -> np.ndarray:
        """``(H, W) float64`` distance to the nearest lethal cell of the map alone [m]."""
        return self._static_dist

    def free(self) -> np.ndarray:
        """``(H, W) bool``: where the robot's centre may go (cost < 253; unknown too if
        ``config.unknown_is_free``)."""
        f = self._costs < COST_INSCRIBED
        if self.config.unknown_is_free:
            f |= self._costs == COST_UNKNOWN
        return f

    def cell_cost(self) -> np.ndarray:
        """Step multipliers ``(H, W)`` for cost-aware A* (see :func:`cost_multiplier`)."""
        return cost_multiplier(
            self._costs, self.config.cost_weight, unknown_is_free=self.config.unknown_is_free
        )

    def keys(self) -> list[Hashable]:
        return list(self._stamps)

    # -- obstacle layer -------------------------------------------------------------------
    def stamp_cells(self, key: Hashable, cells: np.ndarray) -> np.ndarray:
        """Stamp lethal cells ``(K, 2)`` ``(ix, iy)`` under ``key`` (replacing what ``key``
        held). Cells outside the grid are dropped (the key is kept, with no cells). Returns
        the cells stamped."""
        c = _cells_in_grid(self.grid, cells)
        old = self._stamps.pop(key, None)
        if old is not None:
            np.subtract.at(self._count, (old[:, 1], old[:, 0]), 1)
        if len(c):
            np.add.at(self._count, (c[:, 1], c[:, 0]), 1)
        self._stamps[key] = c  # kept even when empty (a footprint off the map)
        both = c if old is None else np.concatenate([c, old])
        self._update(both)
        return c

    def stamp_polygon(self, key: Hashable, vertices_xy: np.ndarray) -> np.ndarray:
        """Stamp the polygon ``(N, 2)`` [m] under ``key``; see :func:`rasterize_polygon`."""
        return self.stamp_cells(key, rasterize_polygon(self.grid, vertices_xy))

    def stamp_points(self, key: Hashable, points_xy: np.ndarray) -> np.ndarray:
        """Stamp the cells holding points ``(N, 2)`` [m] under ``key``."""
        return self.stamp_cells(key, rasterize_points(self.grid, points_xy))

    def stamp_circle(self, key: Hashable, centre_xy: np.ndarray, radius_m: float) -> np.ndarray:
        """Stamp a disc under ``key``; see :func:`rasterize_circle`."""
        return self.stamp_cells(key, rasterize_circle(self.grid, centre_xy, radius_m))

    def clear(self, key: Hashable) -> bool:
        """Remove the footprint stamped under ``key``; ``False`` if there was none."""
        old = self._stamps.pop(key, None)
        if old is None:
            return False
        np.subtract.at(self._count, (old[:, 1], old[:, 0]), 1)
        self._update(old)
        return True

    def clear_all(self) -> None:
        for key in list(self._stamps):
            self.clear(key)

    def footprint_cells(self, key: Hashable) -> np.ndarray:
        """The cells ``(K, 2)`` stamped under ``key``."""
        return self._stamps[key].copy()

    @contextmanager
    def batch(self) -> Iterator[None]:
        """Defer the recomputation of costs until the block ends: footprints stamped and
        cleared inside it cost one update per group of overlapping windows instead of one
        each. The costs after the block are the same as without it."""
        if self._pending is not None:  # nested: the outer block updates
            yield
            return
        self._pending = []
        try:
            yield
        finally:
            pending, self._pending = self._pending, None
            for lo, hi in _merge_boxes(
                [(c.min(axis=0), c.max(axis=0)) for c in pending], self._pad_cells()
            ):
                self._update_box(lo, hi)

    def _pad_cells(self) -> int:
        res = self.grid.resolution
        reach = max(self.config.inflation_radius_m, inscribed_radius_m(res, self.config))
        return int(math.ceil(reach / res)) + 1

    def _update(self, cells: np.ndarray) -> None:
        """Recompute costs in the window that a change at ``cells`` can reach."""
        if len(cells) == 0:
            return
        if self._pending is not None:
            self._pending.append(cells)
            return
        self._update_box(cells.min(axis=0), cells.max(axis=0))

    def _update_box(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Recompute costs in the window that a change in the cell box ``lo..hi`` (``(ix,
        iy)``, inclusive) can reach."""
        H, W = self.shape
        res = self.grid.resolution
        pad = self._pad_cells()
        x0, y0 = lo - pad
        x1, y1 = hi + pad + 1
        # the window whose costs change, and around it the cells that can influence it
        ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        ox0, oy0, ox1, oy1 = max(x0 - pad, 0), max(y0 - pad, 0), min(x1 + pad, W), min(y1 + pad, H)
        lethal = self._static[oy0:oy1, ox0:ox1] | (self._count[oy0:oy1, ox0:ox1] > 0)
        dist = _distance_m(lethal, res)
        inner = (slice(iy0 - oy0, iy1 - oy0), slice(ix0 - ox0, ix1 - ox0))
        lethal_in = lethal[inner]
        unknown_in = self._unknown[iy0:iy1, ix0:ix1] & ~lethal_in
        self._costs[iy0:iy1, ix0:ix1] = _costs_from_distance(
            dist[inner], unknown_in, res, self.config
        )
        self._dist_dirty = True
        self.version += 1


def _merge_boxes(
    boxes: list[tuple[np.ndarray, np.ndarray]], pad: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Union the cell boxes ``(lo, hi)`` whose windows (grown by ``pad``) overlap, until no
    two do; the rest stay apart (one window across the map would cost more than two)."""
    out = [(np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)) for lo, hi in boxes]
    merged = True
    while merged and len(out) > 1:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                (a0, a1), (b0, b1) = out[i], out[j]
                if np.all(a0 - 2 * pad <= b1) and np.all(b0 - 2 * pad <= a1):
                    out[i] = (np.minimum(a0, b0), np.maximum(a1, b1))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out
