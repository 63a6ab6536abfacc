"""The obstacle library: how each kind of :class:`~hetnav.worldgen.spec.Obstacle` is built.

Every kind is labelled ``obstacle`` in camera labels. Dimensions come from the spec's
footprint (``length`` along the obstacle's own x, ``width`` along its y), ``height`` and
``z_min``:

* ``person``: two legs (to 47 % of the height), torso, two arms, head; about 1.7 m tall.
  The scan plane at 0.30 m cuts the two legs.
* ``chair``: an office chair: five-star base with casters, a thin column, seat, backrest.
  The scan plane cuts only the column; the seat (at about 0.47 m) is inside the robot's band.
* ``table``: four thin legs and a top (top at ``height``, about 0.75 m).
* ``box``: a solid box on the floor.
* ``low``: a box entirely below the LiDAR plane (validated: top below 0.25 m).
* ``overhang``: a shelf or beam from ``z_min`` to ``z_min + height``, fixed to a wall, above
  the scan plane and below the robot's top in the default configuration.
* ``slab``: a parametric horizontal slab spanning any ``[z_min, z_min + height]`` for height
  stress tests. It has no support, so that nothing else of it crosses the scan plane.
"""

from __future__ import annotations

import math

import numpy as np

from hetnav.worldgen.primitives import BOX, CYLINDER, SPHERE, PrimitiveSet
from hetnav.worldgen.spec import Obstacle, Wall

__all__ = [
    "obstacle_primitives",
    "random_dimensions",
    "wall_primitives",
    "world_primitives",
]

_DARK = (0.18, 0.18, 0.22, 1.0)
_GREY = (0.45, 0.45, 0.48, 1.0)
_SKIN = (0.86, 0.69, 0.57, 1.0)


def _rgba(c: tuple[float, float, float]) -> tuple[float, float, float, float]:
    return (float(c[0]), float(c[1]), float(c[2]), 1.0)


def random_dimensions(kind: str, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """``(length, width, height, z_min)`` [m] of a random obstacle of ``kind``, over the
    library's range of sizes (a slab may span any height band from the floor to 1.8 m)."""
    u = rng.uniform
    if kind == "person":
        return u(0.25, 0.4), u(0.45, 0.62), u(1.5, 1.9), 0.0
    if kind == "chair":
        s = u(0.55, 0.68)
        return s, s, u(0.85, 1.05), 0.0
    if kind == "table":
        return u(0.8, 1.6), u(0.6, 0.9), u(0.7, 0.78), 0.0
    if kind == "box":
        return u(0.3, 0.8), u(0.3, 0.8), u(0.3, 1.2), 0.0
    if kind == "low":
        return u(0.2, 0.8), u(0.2, 0.8), u(0.05, 0.24), 0.0
    if kind == "overhang":
        return u(0.4, 1.2), u(0.25, 0.6), u(0.05, 0.25), u(0.32, 0.55)
    if kind == "slab":
        return u(0.4, 1.4), u(0.4, 1.0), u(0.03, 0.3), u(0.0, 1.5)
    raise ValueError(f"unknown obstacle kind {kind!r}")


def _parts_local(o: Obstacle) -> list[tuple]:
    """Parts in the obstacle's frame: ``(kind, x, y, z, yaw, hx, hy, hz, rgba)``."""
    L, W, H, z0 = o.length, o.width, o.height, o.z_min
    col = _rgba(o.color)
    parts: list[tuple] = []
    if o.kind == "person":
        leg_top = 0.47 * H
        r_leg = min(0.07, 0.22 * W, 0.4 * L)
        for side in (-1.0, 1.0):
            parts.append(
                (CYLINDER, 0.0, side * 0.22 * W, leg_top / 2, 0.0, r_leg, r_leg, leg_top / 2, _DARK)
            )
        torso_lo, torso_hi = 0.46 * H, 0.82 * H
        r_arm = min(0.045, 0.12 * W)
        parts.append(
            (
                BOX,
                0.0,
                0.0,
                (torso_lo + torso_hi) / 2,
                0.0,
                0.4 * L,
                W / 2 - 2 * r_arm,
                (torso_hi - torso_lo) / 2,
                col,
            )
        )
        arm_lo, arm_hi = 0.44 * H, 0.80 * H
        for side in (-1.0, 1.0):
            parts.append(
                (
                    CYLINDER,
                    0.0,
                    side * (W / 2 - r_arm),
                    (arm_lo + arm_hi) / 2,
                    0.0,
                    r_arm,
                    r_arm,
                    (arm_hi - arm_lo) / 2,
                    col,
                )
            )
        r_head = min(0.065 * H, 0.45 * W, 0.5 * L)
        parts.append((SPHERE, 0.0, 0.0, H - r_head, 0.0, r_head, r_head, r_head, _SKIN))
    elif o.kind == "chair":
        seat_top = min(0.47, 0.6 * H)
        r_base = min(L, W) / 2
        for k in range(5):
            a = 2.0 * math.pi * k / 5.0
            arm = r_base - 0.03
            parts.append(
                (
                    BOX,
                    0.5 * arm * math.cos(a),
                    0.5 * arm * math.sin(a),
                    0.07,
                    a,
                    arm / 2,
                    0.025,
                    0.02,
                    _DARK,
                )
            )
            parts.append(
                (
                    CYLINDER,
                    arm * math.cos(a),
                    arm * math.sin(a),
                    0.025,
                    0.0,
                    0.025,
                    0.025,
                    0.025,
                    _DARK,
                )
            )
        col_lo, col_hi = 0.09, seat_top - 0.06
        parts.append(
            (
                CYLINDER,
                0.0,
                0.0,
                (col_lo + col_hi) / 2,
                0.0,
                0.03,
                0.03,
                (col_hi - col_lo) / 2,
                _GREY,
            )
        )
        seat_half = 0.39 * min(L, W)
        parts.append((BOX, 0.0, 0.0, seat_top - 0.03, 0.0, seat_half, seat_half, 0.03, col))
        back_lo = seat_top
        parts.append(
            (
                BOX,
                -(seat_half - 0.03),
                0.0,
                (back_lo + H) / 2,
                0.0,
                0.03,
                0.95 * seat_half,
                (H - back_lo) / 2,
                col,
            )
        )
    elif o.kind == "table":
        top_t = min(0.03, 0.2 * H)
        leg = min(0.02, 0.1 * L, 0.1 * W)
        inset = leg + 0.02
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                parts.append(
                    (
                        BOX,
                        sx * (L / 2 - inset),
                        sy * (W / 2 - inset),
                        (H - top_t) / 2,
                        0.0,
                        leg,
                        leg,
                        (H - top_t) / 2,
                        _GREY,
                    )
                )
        parts.append((BOX, 0.0, 0.0, H - top_t / 2, 0.0, L / 2, W / 2, top_t / 2, col))
    elif o.kind in ("box", "low", "overhang", "slab"):
        parts.append((BOX, 0.0, 0.0, z0 + H / 2, 0.0, L / 2, W / 2, H / 2, col))
    else:  # pragma: no cover - the spec validates kinds
        raise ValueError(f"unknown obstacle kind {o.kind!r}")
    return parts


def obstacle_primitives(o: Obstacle, owner: int) -> PrimitiveSet:
    """The world-frame primitives of obstacle ``o`` (index ``owner`` in its world)."""
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    rows = []
    for kind, x, y, z, yaw, hx, hy, hz, rgba in _parts_local(o):
        rows.append(
            (
                kind,
                o.x + c * x - s * y,
                o.y + s * x + c * y,
                z,
                o.yaw + yaw,
                hx,
                hy,
                hz,
                owner,
                rgba,
            )
        )
    return PrimitiveSet.from_rows(rows)


def wall_primitives(walls: tuple[Wall, ...] | list[Wall]) -> PrimitiveSet:
    rows = []
    for w in walls:
        yaw = math.atan2(w.y1 - w.y0, w.x1 - w.x0)
        rows.append(
            (
                BOX,
                (w.x0 + w.x1) / 2,
                (w.y0 + w.y1) / 2,
                w.height / 2,
                yaw,
                w.length / 2,
                w.thickness / 2,
                w.height / 2,
                -1,
                (0.8, 0.8, 0.8, 1.0),
            )
        )
    return PrimitiveSet.from_rows(rows)


def world_primitives(walls, obstacles) -> PrimitiveSet:
    """All primitives of a world: walls (owner -1) then each obstacle's parts."""
    return PrimitiveSet.concat(
        [wall_primitives(walls)] + [obstacle_primitives(o, i) for i, o in enumerate(obstacles)]
    )


def footprint_corners(o: Obstacle) -> np.ndarray:
    """``(4, 2)`` corners of the obstacle's footprint rectangle in the world frame."""
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * [
        o.length / 2,
        o.width / 2,
    ]
    R = np.array([[c, -s], [s, c]])
    return local @ R.T + [o.x, o.y]
