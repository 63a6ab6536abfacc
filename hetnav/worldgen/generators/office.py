"""``office``: rooms and doors by recursive partition.

A rectangular floor (10-16 m by 8-14 m) is split recursively, always across the longer side,
by interior walls with one door each, until rooms are between ``min_room_m`` and twice that.
One door per split makes the rooms a tree, so every room is reachable; a new wall never ends
in front of an earlier door. Rooms get furniture from the obstacle library (tables, chairs,
boxes) kept clear of the doors. The start and the goal are in the two rooms farthest apart.

Parameters (optional): ``width_m``, ``height_m``, ``min_room_m``, ``door_m``,
``furniture`` (items per room, at most), ``wall_height_m``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hetnav.types import Pose2D
from hetnav.worldgen.generators.base import (
    Attempt,
    check_params,
    overlapping_obstacles,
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
WALL_T = 0.10
PARAMS = ("width_m", "height_m", "min_room_m", "door_m", "furniture", "wall_height_m")

Rect = tuple[float, float, float, float]


def _snap(v: float) -> float:
    return round(v / RES) * RES


def _propose(rng: np.random.Generator, params: dict[str, Any]) -> Attempt | None:
    W = _snap(param_number(params, "width_m", float(rng.uniform(10.0, 16.0)), 4.0, 100.0))
    H = _snap(param_number(params, "height_m", float(rng.uniform(8.0, 14.0)), 4.0, 100.0))
    min_room = param_number(params, "min_room_m", 3.0, 1.5, 20.0)
    door = param_number(params, "door_m", float(rng.uniform(0.9, 1.1)), 0.7, 3.0)
    max_furniture = int(param_number(params, "furniture", 2, 0, 10))
    height = param_number(params, "wall_height_m", float(rng.uniform(2.5, 3.0)), 1.0, 10.0)

    # interior walls as (x0, y0, x1, y1) centre lines; doors as (x, y, axis)
    splits: list[tuple[float, float, float, float]] = []
    doors: list[tuple[float, float, int]] = []
    rooms: list[Rect] = []

    def blocked(axis: int, pos: float, lo: float, hi: float) -> bool:
        """Would a wall at ``pos`` (x if axis 0 = vertical wall) end in front of a door?"""
        for dx, dy, dax in doors:
            if dax == axis:
                continue
            along, across = (dx, dy) if axis == 0 else (dy, dx)
            if abs(along - pos) < door / 2 + WALL_T + 0.25 and lo - 0.01 <= across <= hi + 0.01:
                return True
        return False

    def split(r: Rect, depth: int) -> None:
        x0, y0, x1, y1 = r
        w, h = x1 - x0, y1 - y0
        can_v, can_h = w >= 2 * min_room, h >= 2 * min_room
        if not (can_v or can_h) or (depth >= 2 and rng.random() < 0.2):
            rooms.append(r)
            return
        axis = 0 if (can_v and (w >= h or not can_h)) else 1
        lo, hi = (x0, x1) if axis == 0 else (y0, y1)
        for _ in range(20):
            pos = _snap(rng.uniform(lo + min_room, hi - min_room))
            if not blocked(axis, pos, *((y0, y1) if axis == 0 else (x0, x1))):
                break
        else:
            rooms.append(r)
            return
        a_lo, a_hi = (y0, y1) if axis == 0 else (x0, x1)
        d = _snap(rng.uniform(a_lo + 0.35 + door / 2, a_hi - 0.35 - door / 2))
        if axis == 0:
            splits.append((pos, y0, pos, y1))
            doors.append((pos, d, 0))
            split((x0, y0, pos, y1), depth + 1)
            split((pos, y0, x1, y1), depth + 1)
        else:
            splits.append((x0, pos, x1, pos))
            doors.append((d, pos, 1))
            split((x0, y0, x1, pos), depth + 1)
            split((x0, pos, x1, y1), depth + 1)

    split((0.0, 0.0, W, H), 0)

    pad = WALL_T + 0.05
    ox, oy = -pad, -pad
    nx, ny = int(math.ceil((W + 2 * pad) / RES)), int(math.ceil((H + 2 * pad) / RES))
    wall = np.zeros((ny, nx), dtype=bool)
    t2 = WALL_T / 2
    for rect in (
        (-WALL_T, -WALL_T, W + WALL_T, 0.0),
        (-WALL_T, H, W + WALL_T, H + WALL_T),
        (-WALL_T, 0.0, 0.0, H),
        (W, 0.0, W + WALL_T, H),
    ):
        paint_rect(wall, rect, RES, ox, oy)
    for sx0, sy0, sx1, sy1 in splits:
        if sx0 == sx1:
            paint_rect(wall, (sx0 - t2, sy0, sx0 + t2, sy1), RES, ox, oy)
        else:
            paint_rect(wall, (sx0, sy0 - t2, sx1, sy0 + t2), RES, ox, oy)
    for dx, dy, dax in doors:
        if dax == 0:
            paint_rect(
                wall,
                (dx - t2 - RES, dy - door / 2, dx + t2 + RES, dy + door / 2),
                RES,
                ox,
                oy,
                value=False,
            )
        else:
            paint_rect(
                wall,
                (dx - door / 2, dy - t2 - RES, dx + door / 2, dy + t2 + RES),
                RES,
                ox,
                oy,
                value=False,
            )
    walls = walls_from_mask(wall, RES, ox, oy, height)
    extent = Extent(ox, oy, ox + nx * RES, oy + ny * RES)

    # start and goal: centres of the two rooms farthest apart
    centres = np.array([((r[0] + r[2]) / 2, (r[1] + r[3]) / 2) for r in rooms])
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    if rng.random() < 0.5:
        i, j = j, i

    obstacles: list[Obstacle] = []
    keep_clear = [np.array([dx, dy]) for dx, dy, _ in doors] + [centres[i], centres[j]]
    for r in rooms:
        for _ in range(int(rng.integers(0, max_furniture + 1))):
            ob = _furniture(rng, r)
            if ob is None:
                continue
            if any(
                np.hypot(ob.x - c[0], ob.y - c[1]) < 1.1 + max(ob.length, ob.width) / 2
                for c in keep_clear
            ):
                continue
            if overlapping_obstacles(walls, obstacles + [ob]):
                continue
            obstacles.append(ob)
    ci, cj = centres[i], centres[j]
    start = Pose2D(float(ci[0]), float(ci[1]), float(rng.uniform(-math.pi, math.pi)))
    goal = Pose2D(float(cj[0]), float(cj[1]), 0.0)
    return Attempt(
        extent=extent,
        walls=walls,
        obstacles=obstacles,
        start=start,
        goal=goal,
        floor_texture=random_floor_texture(rng),
        wall_texture=random_wall_texture(rng),
        lighting=random_lighting(rng),
        description=f"office floor {W:.1f} x {H:.1f} m, {len(rooms)} rooms, "
        f"{len(obstacles)} pieces of furniture",
    )


def _furniture(rng: np.random.Generator, room: Rect) -> Obstacle | None:
    kind = str(rng.choice(["table", "chair", "box"], p=[0.35, 0.4, 0.25]))
    colour = random_obstacle_colour(rng)
    if kind == "table":
        L, Wd, Ht = rng.uniform(0.8, 1.6), rng.uniform(0.6, 0.9), rng.uniform(0.70, 0.78)
        yaw = float(rng.choice([0.0, math.pi / 2]))
    elif kind == "chair":
        L = Wd = rng.uniform(0.55, 0.68)
        Ht = rng.uniform(0.85, 1.05)
        yaw = float(rng.uniform(-math.pi, math.pi))
    else:
        L, Wd, Ht = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.9)
        yaw = float(rng.uniform(-math.pi, math.pi))
    half = math.hypot(L, Wd) / 2 + WALL_T / 2 + 0.05
    x0, y0, x1, y1 = room
    if x1 - x0 < 2 * half or y1 - y0 < 2 * half:
        return None
    # furniture stands along the room's walls more often than in its middle
    x = rng.uniform(x0 + half, x1 - half)
    y = rng.uniform(y0 + half, y1 - half)
    if rng.random() < 0.6:
        if rng.random() < 0.5:
            x = x0 + half if rng.random() < 0.5 else x1 - half
        else:
            y = y0 + half if rng.random() < 0.5 else y1 - half
    return Obstacle(kind, float(x), float(y), yaw, float(L), float(Wd), float(Ht), 0.0, colour)


def generate(seed: int, **params: Any) -> WorldSpec:
    check_params(params, PARAMS)
    return run_generator("office", seed, dict(params), _propose)
