"""Ground truth from a world's geometry: occupancy grids for any height band, traversability
for the robot's footprint, and shortest paths between poses.

Nothing here looks at a sensor. Grids come from the exact primitives of
:mod:`hetnav.worldgen.primitives` (a cell is occupied when any primitive reaching into the
band intersects it), so a thin table leg or chair column is never lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from hetnav.types import OccupancyGrid, Pose2D
from hetnav.worldgen.obstacles import world_primitives
from hetnav.worldgen.primitives import PrimitiveSet
from hetnav.worldgen.spec import Obstacle, WorldSpec

__all__ = [
    "GroundTruthPath",
    "band_grid",
    "clearance_m",
    "connected",
    "fits",
    "grid_shape",
    "line_of_sight",
    "occupancy_grid",
    "shortest_path",
    "traversable",
]

#: resolution [m/cell] of the grids used to check and measure generated worlds
CHECK_RESOLUTION = 0.05


def grid_shape(spec: WorldSpec, resolution: float) -> tuple[float, float, int, int]:
    """``(x0, y0, width, height)`` of a grid covering the world's extent."""
    e = spec.extent
    w = int(math.ceil((e.x_max - e.x_min) / resolution - 1e-9))
    h = int(math.ceil((e.y_max - e.y_min) / resolution - 1e-9))
    return e.x_min, e.y_min, w, h


def band_grid(
    prims: PrimitiveSet, spec: WorldSpec, resolution: float, z_band: tuple[float, float]
) -> np.ndarray:
    """``(H, W) bool`` occupancy of primitives ``prims`` in band ``z_band`` over the extent."""
    x0, y0, w, h = grid_shape(spec, resolution)
    return prims.band(*z_band).rasterize(x0, y0, resolution, w, h)


def occupancy_grid(
    spec: WorldSpec,
    resolution: float = CHECK_RESOLUTION,
    z_band: tuple[float, float] = (0.0, 0.60),
    *,
    obstacles: bool = True,
    extra_obstacles: tuple[Obstacle, ...] = (),
) -> OccupancyGrid:
    """The ground-truth occupancy grid of ``spec`` for the height band ``z_band`` [m].

    ``z_band=(0, 0.6)`` is the robot's body band; ``(h, h)`` the LiDAR's scan plane at
    height ``h``. All cells are known (occupied log-odds +4, free -4). ``obstacles=False``
    leaves out the spec's obstacles; ``extra_obstacles`` adds others (placed after mapping).
    """
    obs = (spec.obstacles if obstacles else ()) + tuple(extra_obstacles)
    prims = world_primitives(spec.walls, obs)
    occ = band_grid(prims, spec, resolution, z_band)
    return OccupancyGrid.from_occupancy(
        occ, resolution, Pose2D(spec.extent.x_min, spec.extent.y_min, 0.0)
    )


def clearance_m(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """``(H, W)`` distance [m] from each cell centre to the nearest occupied cell's centre
    (``inf`` everywhere when none is occupied)."""
    occ = np.asarray(occupied, dtype=bool)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return ndimage.distance_transform_edt(~occ) * resolution


def fits(clear: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Cells of a :func:`clearance_m` field where a disc of ``radius`` [m] centred on the cell
    centre touches no occupied cell (conservative: the distance between cell centres must
    exceed ``radius`` plus half a cell diagonal)."""
    return clear > radius + resolution * math.sqrt(0.5)


def traversable(occupied: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Cells where a disc of ``radius`` [m] centred on the cell centre touches no occupied
    cell: :func:`fits` on :func:`clearance_m`."""
    return fits(clearance_m(occupied, resolution), resolution, radius)


def line_of_sight(free: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight segment between cells ``a`` and ``b`` (``(ix, iy)``, continuous)
    stays on ``free`` cells, sampled at a quarter cell."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n = max(int(math.ceil(np.abs(b - a).max() * 4.0)), 1)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    pts = a + (b - a) * t
    ix = np.floor(pts[:, 0]).astype(int)
    iy = np.floor(pts[:, 1]).astype(int)
    h, w = free.shape
    if (ix < 0).any() or (iy < 0).any() or (ix >= w).any() or (iy >= h).any():
        return False
    return bool(free[iy, ix].all())


@dataclass(frozen=True)
class GroundTruthPath:
    """A shortest path on the traversable grid.

    cells : (K, 2) ndarray of int, the 8-connected grid path as ``(ix, iy)``
    points : (M, 2) ndarray of float, the taut (string-pulled) path in world coordinates [m]
    length_m : length of ``points``, the geodesic distance estimate [m]
    grid_length_m : length of the 8-connected grid path [m]
    """

    cells: np.ndarray
    points: np.ndarray
    length_m: float
    grid_length_m: float


def connected(free: np.ndarray, grid: OccupancyGrid, start: Pose2D, goal: Pose2D) -> bool:
    """Whether ``start`` and ``goal`` lie on ``free (H, W) bool`` cells of ``grid``'s geometry
    that are 8-connected to each other (what :func:`shortest_path` needs to find one)."""
    s = grid.world_to_cell([start.x, start.y])
    g = grid.world_to_cell([goal.x, goal.y])
    if not (grid.in_bounds(s) and grid.in_bounds(g)):
        return False
    if not (free[s[1], s[0]] and free[g[1], g[0]]):
        return False
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    return bool(labels[s[1], s[0]] == labels[g[1], g[0]])


def shortest_path(
    free: np.ndarray, grid: OccupancyGrid, start: Pose2D, goal: Pose2D
) -> GroundTruthPath | None:
    """The shortest path from ``start`` to ``goal`` over ``free (H, W) bool`` cells of
    ``grid``'s geometry, or ``None`` when they are not connected.

    Dijkstra on the 8-connected grid (scikit-image's ``MCP_Geometric``), then pulled taut by
    line-of-sight shortcuts, which removes the grid's zig-zag (its length overestimates the
    geodesic by up to 8 %).
    """
    from skimage.graph import MCP_Geometric

    if not connected(free, grid, start, goal):
        return None
    s = grid.world_to_cell([start.x, start.y])
    g = grid.world_to_cell([goal.x, goal.y])
    costs = np.where(free, 1.0, np.inf)
    mcp = MCP_Geometric(costs, fully_connected=True)
    mcp.find_costs([(int(s[1]), int(s[0]))], [(int(g[1]), int(g[0]))])
    rc = np.asarray(mcp.traceback((int(g[1]), int(g[0]))), dtype=np.int64)
    cells = rc[:, ::-1].copy()  # (ix, iy)
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    grid_len = float(np.where(steps == 2, math.sqrt(2.0), 1.0).sum() * grid.resolution)
    # string pulling: from each anchor, jump to the farthest cell still in line of sight
    centres = cells.astype(np.float64) + 0.5
    keep = [0]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        lo = i + 1
        # binary search is not valid for visibility; walk back from the end in strides
        while j > lo and not line_of_sight(free, centres[i], centres[j]):
            j -= max((j - lo) // 4, 1)
        j = max(j, lo)
        keep.append(j)
        i = j
    pts = grid.cell_to_world(cells[keep])
    pts[0] = [start.x, start.y]
    pts[-1] = [goal.x, goal.y]
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
    return GroundTruthPath(cells=cells, points=pts, length_m=length, grid_length_m=grid_len)
