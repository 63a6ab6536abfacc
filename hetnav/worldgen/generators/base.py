"""What every world generator shares: seeded attempts, walls from rasters, textures and
lighting, and the validity check that makes each generated world valid by construction."""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hetnav.errors import SpecError
from hetnav.types import Pose2D
from hetnav.worldgen.difficulty import difficulty_metrics
from hetnav.worldgen.groundtruth import (
    CHECK_RESOLUTION,
    band_grid,
    grid_shape,
    shortest_path,
    traversable,
)
from hetnav.worldgen.obstacles import obstacle_primitives, wall_primitives, world_primitives
from hetnav.worldgen.spec import (
    Extent,
    GeneratorInfo,
    Lighting,
    Obstacle,
    TextureSpec,
    Wall,
    WorldSpec,
)

__all__ = [
    "Attempt",
    "MAX_ATTEMPTS",
    "ROBOT_RADIUS_M",
    "BODY_BAND",
    "finalize",
    "rectangles",
    "run_generator",
    "walls_from_mask",
]

MAX_ATTEMPTS = 60
#: footprint used to check that a world is drivable (the default robot, config.RobotConfig)
ROBOT_RADIUS_M = 0.25
BODY_BAND = (0.0, 0.60)


@dataclass
class Attempt:
    """What one generator attempt proposes; :func:`finalize` checks and measures it."""

    extent: Extent
    walls: list[Wall]
    obstacles: list[Obstacle]
    start: Pose2D
    goal: Pose2D
    floor_texture: TextureSpec
    wall_texture: TextureSpec
    lighting: Lighting
    description: str


def attempt_rng(name: str, seed: int, attempt: int) -> np.random.Generator:
    """Generator for attempt ``attempt`` of world ``seed`` of generator ``name``."""
    key = (zlib.crc32(name.encode()), attempt)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


# -- walls from a raster --------------------------------------------------------------------
def rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Decompose a boolean raster into disjoint axis-aligned rectangles.

    Returns ``(row0, row1, col0, col1)`` half-open, in a deterministic order: maximal runs
    per row, merged downwards while the run is unchanged.
    """
    m = np.asarray(mask, dtype=bool)
    out: list[tuple[int, int, int, int]] = []
    active: dict[tuple[int, int], int] = {}
    padded = np.zeros(m.shape[1] + 2, dtype=np.int8)
    for r in range(m.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < m.shape[0]:
            padded[1:-1] = m[r]
            d = np.diff(padded)
            starts = np.flatnonzero(d == 1)
            ends = np.flatnonzero(d == -1)
            runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in sorted(set(active) - runs):
            out.append((active.pop(run), r, run[0], run[1]))
        for run in sorted(runs - set(active)):
            active[run] = r
    return sorted(out)


def walls_from_mask(
    mask: np.ndarray, resolution: float, x0: float, y0: float, height: float
) -> list[Wall]:
    """Walls covering the cells of ``mask (H, W)`` (rows = y from ``y0``)."""
    walls = []
    for r0, r1, c0, c1 in rectangles(mask):
        xa, xb = x0 + c0 * resolution, x0 + c1 * resolution
        ya, yb = y0 + r0 * resolution, y0 + r1 * resolution
        if xb - xa >= yb - ya:
            yc = (ya + yb) / 2
            walls.append(Wall(xa, yc, xb, yc, yb - ya, height))
        else:
            xc = (xa + xb) / 2
            walls.append(Wall(xc, ya, xc, yb, xb - xa, height))
    return walls


def paint_rect(
    mask: np.ndarray,
    rect: tuple[float, float, float, float],
    res: float,
    x0: float,
    y0: float,
    value: bool = True,
) -> None:
    """Set the cells whose centres lie in ``rect = (xa, ya, xb, yb)`` [m]."""
    xa, ya, xb, yb = rect
    c0 = max(int(math.ceil((xa - x0) / res - 0.5 - 1e-9)), 0)
    c1 = min(int(math.floor((xb - x0) / res - 0.5 + 1e-9)) + 1, mask.shape[1])
    r0 = max(int(math.ceil((ya - y0) / res - 0.5 - 1e-9)), 0)
    r1 = min(int(math.floor((yb - y0) / res - 0.5 + 1e-9)) + 1, mask.shape[0])
    if c0 < c1 and r0 < r1:
        mask[r0:r1, c0:c1] = value


# -- parameters ------------------------------------------------------------------------------
def param_number(params: dict[str, Any], key: str, default: float, lo: float, hi: float) -> float:
    """A numeric generator parameter from ``params`` (else ``default``), range-checked."""
    v = params.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
        raise SpecError(f"generator.params.{key}", f"must be a number in [{lo}, {hi}], got {v!r}")
    return float(v)


def check_params(params: dict[str, Any], known: tuple[str, ...]) -> None:
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise SpecError(
            f"generator.params.{unknown[0]}", f"unknown parameter (known: {', '.join(known)})"
        )


# -- appearance ------------------------------------------------------------------------------
_FLOOR_PATTERNS = ("tiles", "planks", "noise", "checker")
_WALL_PATTERNS = ("plain", "noise", "stripes", "tiles")


def _colour(rng: np.random.Generator, lo: float, hi: float, sat: float) -> tuple:
    base = rng.uniform(lo, hi)
    tint = rng.uniform(-sat, sat, size=3)
    return tuple(float(np.clip(base + t, 0.0, 1.0)) for t in tint)


def random_floor_texture(rng: np.random.Generator) -> TextureSpec:
    a = _colour(rng, 0.35, 0.75, 0.12)
    b = tuple(float(np.clip(c * rng.uniform(0.55, 0.85), 0, 1)) for c in a)
    return TextureSpec(
        pattern=str(rng.choice(_FLOOR_PATTERNS)),
        color_a=a,
        color_b=b,
        scale_m=float(rng.uniform(0.6, 1.6)),
        seed=int(rng.integers(0, 2**31)),
    )


def random_wall_texture(rng: np.random.Generator) -> TextureSpec:
    a = _colour(rng, 0.65, 0.92, 0.08)
    b = tuple(float(np.clip(c * rng.uniform(0.7, 0.92), 0, 1)) for c in a)
    return TextureSpec(
        pattern=str(rng.choice(_WALL_PATTERNS)),
        color_a=a,
        color_b=b,
        scale_m=float(rng.uniform(0.8, 2.0)),
        seed=int(rng.integers(0, 2**31)),
    )


def random_lighting(rng: np.random.Generator) -> Lighting:
    az = rng.uniform(0, 2 * math.pi)
    el = rng.uniform(0.6, 1.4)
    return Lighting(
        direction=(math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)),
        color=_colour(rng, 0.9, 1.0, 0.05),
        ambient=float(rng.uniform(0.45, 0.7)),
        diffuse=float(rng.uniform(0.25, 0.45)),
        specular=float(rng.uniform(0.0, 0.1)),
        shadow=False,
    )


def random_obstacle_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    return tuple(float(v) for v in rng.uniform(0.1, 0.9, size=3))


# -- validity --------------------------------------------------------------------------------
def overlapping_obstacles(walls: list[Wall], obstacles: list[Obstacle]) -> list[int]:
    """Indices of obstacles whose parts overlap a wall or another obstacle's parts in 3D
    (touching within 1 mm is allowed)."""
    bad: set[int] = set()
    wall_prims = wall_primitives(walls)
    tol = 1e-3
    parts = [obstacle_primitives(o, i) for i, o in enumerate(obstacles)]
    for i, pi in enumerate(parts):
        for k in range(len(pi)):
            zlo, zhi = pi.z_lo[k], pi.z_hi[k]
            one = pi.select(np.arange(len(pi)) == k)
            shape = one.band(zlo, zhi)
            others = [wall_prims] + [parts[j] for j in range(len(parts)) if j != i]
            for other in others:
                cut = other.band(zlo + tol, zhi - tol)
                if len(cut) == 0:
                    continue
                if cut.overlaps(shape, 0, tol).any():
                    bad.add(i)
                    break
            if i in bad:
                break
    return sorted(bad)


def finalize(name: str, seed: int, params: dict[str, Any], att: Attempt) -> WorldSpec | None:
    """Check an attempt and measure it; ``None`` when the world is not valid.

    Valid means: start and goal lie inside the extent and are connected by a path that is
    collision-free for the robot's footprint on the inflated ground-truth grid of the body
    band, and no obstacle overlaps a wall or another obstacle.
    """
    spec = WorldSpec(
        name=f"{name}-{seed}",
        generator=GeneratorInfo(name, seed, params),
        extent=att.extent,
        walls=tuple(att.walls),
        obstacles=tuple(att.obstacles),
        start=att.start,
        goal=att.goal,
        floor_texture=att.floor_texture,
        wall_texture=att.wall_texture,
        lighting=att.lighting,
        description=att.description,
    ).canonical()
    if not (
        att.extent.contains(att.start.x, att.start.y)
        and att.extent.contains(att.goal.x, att.goal.y)
    ):
        return None
    if overlapping_obstacles(list(spec.walls), list(spec.obstacles)):
        return None
    res = CHECK_RESOLUTION
    prims = world_primitives(spec.walls, spec.obstacles)
    occ = band_grid(prims, spec, res, BODY_BAND)
    from hetnav.types import OccupancyGrid

    x0, y0, _, _ = grid_shape(spec, res)
    grid = OccupancyGrid.from_occupancy(occ, res, Pose2D(x0, y0, 0.0))
    free = traversable(occ, res, ROBOT_RADIUS_M)
    path = shortest_path(free, grid, spec.start, spec.goal)
    if path is None:
        return None
    metrics = difficulty_metrics(occ, res, path)
    metrics["free_area_m2"] = float(free.sum() * res * res)
    from dataclasses import replace

    return replace(spec, metrics=metrics).canonical()


def run_generator(
    name: str,
    seed: int,
    params: dict[str, Any],
    propose: Callable[[np.random.Generator, dict[str, Any]], Attempt | None],
) -> WorldSpec:
    """Try seeded attempts until one is valid (each attempt has its own derived rng)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError("generator.seed", f"must be a non-negative integer, got {seed!r}")
    for attempt in range(MAX_ATTEMPTS):
        rng = attempt_rng(name, seed, attempt)
        att = propose(rng, params)
        if att is None:
            continue
        spec = finalize(name, seed, params, att)
        if spec is not None:
            return spec
    raise SpecError(
        "generator.params",
        f"{name} generator found no valid world for seed {seed} in {MAX_ATTEMPTS} attempts "
        f"with params {params}",
    )
