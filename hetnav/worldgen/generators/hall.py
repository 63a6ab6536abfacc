"""``hall``: a cluttered open hall, BARN-style.

As in BARN (Perille et al. 2020), clutter comes from a cellular automaton: cells of
``cell_m`` are filled at random with probability ``fill``, then ``smoothing`` steps of the
rule "a cell is filled when at least 5 of the 9 cells of its 3x3 neighbourhood are" merge the
noise into blobs. Each blob becomes crates (box obstacles, one per rectangle of its
decomposition, one height per blob). The robot crosses the hall from the left strip to the
right one, both kept clear.

Parameters (optional): ``width_m``, ``height_m``, ``cell_m``, ``fill``, ``smoothing``,
``wall_height_m``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from hetnav.types import Pose2D
from hetnav.worldgen.generators.base import (
    Attempt,
    check_params,
    param_number,
    random_floor_texture,
    random_lighting,
    random_obstacle_colour,
    random_wall_texture,
    rectangles,
    run_generator,
)
from hetnav.worldgen.spec import Extent, Obstacle, Wall, WorldSpec

WALL_T = 0.15
CLEAR_STRIP_M = 1.6
PARAMS = ("width_m", "height_m", "cell_m", "fill", "smoothing", "wall_height_m")


def cellular_automaton(
    rng: np.random.Generator, shape: tuple[int, int], fill: float, smoothing: int
) -> np.ndarray:
    """BARN's clutter: random fill, then ``smoothing`` majority steps over 3x3."""
    grid = rng.random(shape) < fill
    for _ in range(smoothing):
        count = ndimage.convolve(
            grid.astype(np.int32), np.ones((3, 3), np.int32), mode="constant", cval=0
        )
        grid = count >= 5
    return grid


def _propose(rng: np.random.Generator, params: dict[str, Any]) -> Attempt | None:
    cell = param_number(params, "cell_m", 0.3, 0.1, 2.0)
    W = (
        round(param_number(params, "width_m", float(rng.uniform(8.0, 14.0)), 4.0, 100.0) / cell)
        * cell
    )
    H = (
        round(param_number(params, "height_m", float(rng.uniform(7.0, 12.0)), 4.0, 100.0) / cell)
        * cell
    )
    fill = param_number(params, "fill", float(rng.uniform(0.25, 0.4)), 0.0, 0.9)
    smoothing = int(param_number(params, "smoothing", int(rng.integers(1, 4)), 0, 10))
    height = param_number(params, "wall_height_m", float(rng.uniform(3.0, 4.0)), 1.0, 10.0)

    nx, ny = int(round(W / cell)), int(round(H / cell))
    clutter = cellular_automaton(rng, (ny, nx), fill, smoothing)
    strip = int(math.ceil(CLEAR_STRIP_M / cell))
    clutter[:, :strip] = False
    clutter[:, nx - strip :] = False
    labels, n_blobs = ndimage.label(clutter)
    obstacles: list[Obstacle] = []
    eps = 1e-3  # crates of one blob touch but never interpenetrate
    for blob in range(1, n_blobs + 1):
        h = float(rng.uniform(0.7, 1.8))
        colour = random_obstacle_colour(rng)
        for r0, r1, c0, c1 in rectangles(labels == blob):
            x0, x1 = c0 * cell, c1 * cell
            y0, y1 = r0 * cell, r1 * cell
            obstacles.append(
                Obstacle(
                    "box",
                    (x0 + x1) / 2,
                    (y0 + y1) / 2,
                    0.0,
                    x1 - x0 - 2 * eps,
                    y1 - y0 - 2 * eps,
                    h,
                    0.0,
                    colour,
                )
            )

    t = WALL_T
    walls = [
        Wall(-t, -t / 2, W + t, -t / 2, t, height),
        Wall(-t, H + t / 2, W + t, H + t / 2, t, height),
        Wall(-t / 2, 0.0, -t / 2, H, t, height),
        Wall(W + t / 2, 0.0, W + t / 2, H, t, height),
    ]
    m = t + 0.05
    extent = Extent(-m, -m, W + m, H + m)
    start = Pose2D(0.8, float(rng.uniform(0.3 * H, 0.7 * H)), 0.0)
    goal = Pose2D(W - 0.8, float(rng.uniform(0.3 * H, 0.7 * H)), 0.0)
    return Attempt(
        extent=extent,
        walls=walls,
        obstacles=obstacles,
        start=start,
        goal=goal,
        floor_texture=random_floor_texture(rng),
        wall_texture=random_wall_texture(rng),
        lighting=random_lighting(rng),
        description=f"cluttered hall {W:.1f} x {H:.1f} m, fill {fill:.2f}, "
        f"{smoothing} smoothing steps, {n_blobs} clutter blobs",
    )


def generate(seed: int, **params: Any) -> WorldSpec:
    check_params(params, PARAMS)
    return run_generator("hall", seed, dict(params), _propose)
