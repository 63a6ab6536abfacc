"""``from-map``: walls extruded from a ROS map_server map (PGM + YAML).

Occupied pixels become walls of ``wall_height_m``; unknown pixels that border free space are
walled off too, so the robot cannot leave the mapped building. Walls are the rectangles of
a decomposition of that mask (adjacent pixels merge). The start and goal are drawn from the
largest region the robot's footprint can drive, at least ``min_distance_m`` apart along it.

Parameters: ``map`` (path to the YAML, required), ``wall_height_m``, ``min_distance_m``.
The map's path is kept in the spec for provenance only: a world file never reads it again.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from hetnav.errors import SpecError
from hetnav.mapping.mapio import read_map
from hetnav.types import Pose2D
from hetnav.worldgen.generators.base import (
    ROBOT_RADIUS_M,
    Attempt,
    check_params,
    param_number,
    random_floor_texture,
    random_lighting,
    random_wall_texture,
    run_generator,
    walls_from_mask,
)
from hetnav.worldgen.groundtruth import traversable
from hetnav.worldgen.spec import Extent, WorldSpec

PARAMS = ("map", "wall_height_m", "min_distance_m")


def _propose_for(map_path: str):
    grid, _ = read_map(map_path)
    trin = grid.trinary()
    occ = trin == 1
    free = trin == 0
    unknown = trin == -1
    wall = occ | (unknown & ndimage.binary_dilation(free, structure=np.ones((3, 3))))
    res = grid.resolution
    x0, y0 = grid.origin.x, grid.origin.y
    # drivable region on the map's own grid (conservative inflation)
    drive = traversable(wall, res, ROBOT_RADIUS_M) & free
    labels, n = ndimage.label(drive, structure=np.ones((3, 3)))
    if n == 0:
        raise SpecError(
            "generator.params.map",
            f"{map_path}: no region is wide enough for the robot's footprint ({ROBOT_RADIUS_M} m)",
        )
    sizes = ndimage.sum_labels(np.ones_like(labels), labels, index=np.arange(1, n + 1))
    largest = labels == (int(np.argmax(sizes)) + 1)
    cells = np.argwhere(largest)  # (iy, ix)

    def propose(rng: np.random.Generator, params: dict[str, Any]) -> Attempt | None:
        from skimage.graph import MCP_Geometric

        height = param_number(params, "wall_height_m", 2.5, 1.0, 10.0)
        min_d = param_number(params, "min_distance_m", 15.0, 0.0, 1000.0)
        walls = walls_from_mask(wall, res, x0, y0, height)
        s = cells[int(rng.integers(len(cells)))]
        mcp = MCP_Geometric(np.where(largest, 1.0, np.inf), fully_connected=True)
        cost, _ = mcp.find_costs([tuple(int(v) for v in s)])
        far = np.argwhere(largest & np.isfinite(cost) & (cost * res >= min_d))
        if len(far) == 0:
            return None
        g = far[int(rng.integers(len(far)))]
        sx, sy = x0 + (s[1] + 0.5) * res, y0 + (s[0] + 0.5) * res
        gx, gy = x0 + (g[1] + 0.5) * res, y0 + (g[0] + 0.5) * res
        extent = Extent(x0, y0, x0 + grid.width * res, y0 + grid.height * res)
        return Attempt(
            extent=extent,
            walls=walls,
            obstacles=[],
            start=Pose2D(float(sx), float(sy), float(rng.uniform(-math.pi, math.pi))),
            goal=Pose2D(float(gx), float(gy), 0.0),
            floor_texture=random_floor_texture(rng),
            wall_texture=random_wall_texture(rng),
            lighting=random_lighting(rng),
            description=f"walls extruded from {Path(map_path).name} "
            f"({grid.width}x{grid.height} cells at {res:g} m)",
        )

    return propose


def generate(seed: int, **params: Any) -> WorldSpec:
    check_params(params, PARAMS)
    if "map" not in params or not isinstance(params["map"], str):
        raise SpecError("generator.params.map", "is required: the path of a map_server YAML")
    return run_generator("from-map", seed, dict(params), _propose_for(params["map"]))
