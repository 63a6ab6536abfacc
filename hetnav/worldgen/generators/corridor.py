"""``corridor``: a department-building corridor like the paper's test site.

A main corridor, straight or with an L or T junction to a branch, 1.6-2.4 m wide; along its
walls recessed doors (some open into a small office behind) and alcoves, some holding a box
or a bin. The robot starts at one end and its goal is the far end of the last arm.

Parameters (all optional; unset ones are drawn from the seed):
``layout`` (``straight`` | ``L`` | ``T``), ``length_m``, ``width_m``, ``branch_m``,
``doors``, ``alcoves``, ``wall_height_m``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from hetnav.errors import SpecError
from hetnav.types import Pose2D
from hetnav.worldgen.generators.base import (
    Attempt,
    check_params,
    paint_rect,
    param_number,
    random_floor_texture,
    random_lighting,
    random_obstacle_colour,
    random_wall_texture,
    run_generator,
    walls_from_mask,
)
from hetnav.worldgen.spec import Extent, Obstacle, WorldSpec

RES = 0.05
WALL_T = 0.15

PARAMS = ("layout", "length_m", "width_m", "branch_m", "doors", "alcoves", "wall_height_m")

Rect = tuple[float, float, float, float]


def _overlaps(a: Rect, b: Rect, margin: float) -> bool:
    return not (
        a[2] + margin <= b[0]
        or b[2] + margin <= a[0]
        or a[3] + margin <= b[1]
        or b[3] + margin <= a[1]
    )


def _param(params: dict[str, Any], key: str, draw, lo: float, hi: float) -> float:
    """``params[key]`` if given (range-checked), else a fresh draw."""
    return param_number(params, key, params[key] if key in params else draw(), lo, hi)


def _propose(rng: np.random.Generator, params: dict[str, Any]) -> Attempt | None:
    layout = params.get("layout", str(rng.choice(["straight", "L", "T"], p=[0.3, 0.35, 0.35])))
    if layout not in ("straight", "L", "T"):
        raise SpecError("generator.params.layout", f"must be straight, L or T, got {layout!r}")
    w = _param(params, "width_m", lambda: rng.uniform(1.6, 2.4), 1.0, 6.0)
    length = _param(params, "length_m", lambda: rng.uniform(14.0, 22.0), 4.0, 100.0)
    branch = _param(params, "branch_m", lambda: rng.uniform(6.0, 11.0), 3.0, 60.0)
    n_doors = int(_param(params, "doors", lambda: int(rng.integers(2, 6)), 0, 40))
    n_alcoves = int(_param(params, "alcoves", lambda: int(rng.integers(1, 4)), 0, 40))
    height = _param(params, "wall_height_m", lambda: rng.uniform(2.4, 3.0), 1.0, 10.0)

    # arms: (rect, axis) with axis 0 = along x, 1 = along y
    arms: list[tuple[Rect, int]] = [((0.0, 0.0, length, w), 0)]
    if layout == "L":
        arms.append(((length - w, w, length, w + branch), 1))
    elif layout == "T":
        xm = round(rng.uniform(0.35, 0.65) * length / RES) * RES
        arms.append(((xm - w / 2, w, xm + w / 2, w + branch), 1))
    free: list[Rect] = [a for a, _ in arms]
    features: list[Rect] = list(free)
    obstacles: list[Obstacle] = []

    def place_recess(depth: float, width: float) -> Rect | None:
        for _ in range(30):
            rect, axis = arms[int(rng.integers(len(arms)))]
            side = int(rng.choice([-1, 1]))
            if axis == 0:
                c = rng.uniform(rect[0] + 1.0 + width / 2, rect[2] - 1.0 - width / 2)
                r = (
                    (c - width / 2, rect[1] - depth, c + width / 2, rect[1])
                    if side < 0
                    else (c - width / 2, rect[3], c + width / 2, rect[3] + depth)
                )
            else:
                c = rng.uniform(rect[1] + 1.0 + width / 2, rect[3] - 1.0 - width / 2)
                r = (
                    (rect[0] - depth, c - width / 2, rect[0], c + width / 2)
                    if side < 0
                    else (rect[2], c - width / 2, rect[2] + depth, c + width / 2)
                )
            if all(_touches(r, f) or not _overlaps(r, f, 0.4) for f in features):
                return r
        return None

    for _ in range(n_doors):
        dw = rng.uniform(0.9, 1.0)
        niche = place_recess(rng.uniform(0.15, 0.25), dw)
        if niche is None:
            continue
        features.append(niche)
        free.append(niche)
        if rng.random() < 0.4:  # an open door into a small office
            room = _room_behind(niche, arms, rng)
            # at least 0.12 m of wall between the office and everything but its door
            if room is not None and not any(
                _overlaps(room, f, 0.12) for f in features if f is not niche
            ):
                features.append(room)
                free.append(room)
    for _ in range(n_alcoves):
        aw, ad = rng.uniform(1.0, 2.2), rng.uniform(0.45, 0.9)
        alcove = place_recess(ad, aw)
        if alcove is None:
            continue
        features.append(alcove)
        free.append(alcove)
        if rng.random() < 0.6:  # a box or bin stored in the alcove
            ax0, ay0, ax1, ay1 = alcove
            sx, sy = ax1 - ax0 - 0.1, ay1 - ay0 - 0.1
            bl = min(rng.uniform(0.3, 0.6), sx)
            bw = min(rng.uniform(0.3, 0.6), sy)
            obstacles.append(
                Obstacle(
                    "box",
                    (ax0 + ax1) / 2,
                    (ay0 + ay1) / 2,
                    0.0,
                    bl,
                    bw,
                    float(rng.uniform(0.4, 1.1)),
                    0.0,
                    random_obstacle_colour(rng),
                )
            )

    xs = [f[0] for f in free] + [f[2] for f in free]
    ys = [f[1] for f in free] + [f[3] for f in free]
    pad = WALL_T + 0.1
    x0, y0 = min(xs) - pad, min(ys) - pad
    x1, y1 = max(xs) + pad, max(ys) + pad
    W = int(math.ceil((x1 - x0) / RES))
    H = int(math.ceil((y1 - y0) / RES))
    inside = np.zeros((H, W), dtype=bool)
    for f in free:
        paint_rect(inside, f, RES, x0, y0)
    t = int(round(WALL_T / RES))
    wall = ndimage.binary_dilation(inside, structure=np.ones((2 * t + 1, 2 * t + 1))) & ~inside
    walls = walls_from_mask(wall, RES, x0, y0, height)
    extent = Extent(x0, y0, x0 + W * RES, y0 + H * RES)

    start = Pose2D(0.8, w / 2, 0.0)
    if layout == "straight":
        goal = Pose2D(length - 0.8, w / 2, 0.0)
    else:
        ar = arms[1][0]
        goal = Pose2D((ar[0] + ar[2]) / 2, ar[3] - 0.8, math.pi / 2)
    return Attempt(
        extent=extent,
        walls=walls,
        obstacles=obstacles,
        start=start,
        goal=goal,
        floor_texture=random_floor_texture(rng),
        wall_texture=random_wall_texture(rng),
        lighting=random_lighting(rng),
        description=f"{layout} corridor, {w:.1f} m wide, {length:.0f} m main arm",
    )


def _touches(a: Rect, b: Rect) -> bool:
    """Whether ``a`` shares an edge segment with ``b`` (a recess opening onto an arm)."""
    share_x = min(a[2], b[2]) - max(a[0], b[0]) > 1e-6
    share_y = min(a[3], b[3]) - max(a[1], b[1]) > 1e-6
    touch_y = abs(a[1] - b[3]) < 1e-6 or abs(a[3] - b[1]) < 1e-6
    touch_x = abs(a[0] - b[2]) < 1e-6 or abs(a[2] - b[0]) < 1e-6
    return (share_x and touch_y) or (share_y and touch_x)


def _room_behind(niche: Rect, arms, rng: np.random.Generator) -> Rect | None:
    """A 2.5-3.5 m office opening off the back of a door niche."""
    rw, rd = rng.uniform(2.5, 3.5), rng.uniform(2.5, 3.5)
    nx0, ny0, nx1, ny1 = niche
    cx, cy = (nx0 + nx1) / 2, (ny0 + ny1) / 2
    for rect, _ in arms:
        if abs(ny1 - rect[1]) < 1e-6:  # niche below an x-arm
            return (cx - rw / 2, ny0 - rd, cx + rw / 2, ny0)
        if abs(ny0 - rect[3]) < 1e-6:  # above
            return (cx - rw / 2, ny1, cx + rw / 2, ny1 + rd)
        if abs(nx1 - rect[0]) < 1e-6:  # left of a y-arm
            return (nx0 - rd, cy - rw / 2, nx0, cy + rw / 2)
        if abs(nx0 - rect[2]) < 1e-6:  # right
            return (nx1, cy - rw / 2, nx1 + rd, cy + rw / 2)
    return None


def generate(seed: int, **params: Any) -> WorldSpec:
    check_params(params, PARAMS)
    return run_generator("corridor", seed, dict(params), _propose)
