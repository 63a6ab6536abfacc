"""Hypothesis strategies shared by the property suites (one module, DESIGN.md)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import note
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hetnav.types import CameraIntrinsics, OccupancyGrid, Pose2D
from hetnav.worldgen.spec import Obstacle

__all__ = ["generated_worlds", "obstacles", "seeds"]

seeds = st.integers(min_value=0, max_value=2**31 - 1)

#: (generator, seed) pairs for generated worlds
generated_worlds = st.tuples(
    st.sampled_from(["corridor", "office", "hall"]), st.integers(0, 10_000)
)


@st.composite
def obstacles(draw, *, distance=(0.8, 6.0)) -> Obstacle:
    """An obstacle of any library kind in front of a robot at the origin facing +x."""
    kind = draw(st.sampled_from(["person", "chair", "table", "box", "low", "overhang", "slab"]))
    d = draw(st.floats(*distance))
    y = draw(st.floats(-0.4, 0.4)) * d
    yaw = draw(st.floats(-3.14, 3.14))
    length = draw(st.floats(0.3, 1.0))
    width = draw(st.floats(0.3, 1.0))
    if kind == "low":
        height, z_min = draw(st.floats(0.05, 0.24)), 0.0
    elif kind in ("overhang", "slab"):
        z_min = draw(st.floats(0.05, 1.2))
        height = draw(st.floats(0.03, 0.4))
    else:
        height, z_min = draw(st.floats(0.4, 1.9)), 0.0
    return Obstacle(kind, d, y, yaw, length, width, height, z_min)


# -- the invariant and stateful suites: cameras, clouds, grids, maps --------------------------
__all__ += ["box_maps", "camera_intrinsics", "free_grids", "point_clouds"]


@st.composite
def camera_intrinsics(draw) -> CameraIntrinsics:
    """A pinhole camera with independent focal lengths and any principal point."""
    w, h = draw(st.integers(8, 2048)), draw(st.integers(8, 2048))
    fx, fy = draw(st.floats(50.0, 2000.0)), draw(st.floats(50.0, 2000.0))
    cx, cy = draw(st.floats(0.0, w - 1.0)), draw(st.floats(0.0, h - 1.0))
    return CameraIntrinsics(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), w, h)


@st.composite
def point_clouds(draw, max_points: int = 600) -> np.ndarray:
    """``(N, 3)`` clouds, N >= 1: a Gaussian blob from a drawn seed at a drawn scale (a few
    cells across up to a cloud so wide that gridding sorts cell keys), optionally snapped
    onto cell corners of the 4 cm grid (points exactly on cell edges); or a few drawn corners
    of that grid, repeats likely (these shrink to a readable handful of points)."""
    if draw(st.integers(0, 3)) == 0:
        corner = st.tuples(*[st.integers(-8, 8)] * 3)
        runs = draw(st.lists(st.tuples(corner, st.integers(1, 8)), min_size=1, max_size=4))
        return np.array([c for c, times in runs for _ in range(times)]) * 0.04
    n = draw(st.integers(1, max_points))
    scale = draw(st.sampled_from([0.05, 0.2, 1.0, 30.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pts = rng.normal(size=(n, 3)) * scale
    if draw(st.booleans()):
        pts = np.round(pts / 0.04) * 0.04
    return pts


@st.composite
def free_grids(draw, max_side: int = 16):
    """``(free (H, W) bool, start (ix, iy), goal (ix, iy))`` with free start and goal cells."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    # every cell drawn (no fill value: a grid is not mostly one value), shrinking to free
    free = ~draw(hnp.arrays(np.bool_, (h, w), elements=st.booleans(), fill=st.nothing()))
    cell = st.tuples(st.integers(0, w - 1), st.integers(0, h - 1))
    start, goal = draw(cell), draw(cell)
    free[start[1], start[0]] = free[goal[1], goal[0]] = True
    return free, start, goal


@st.composite
def box_maps(draw, shape: tuple[int, int] = (40, 50), resolution: float = 0.05):
    """An occupancy grid ``shape`` cells large, walled on its border, with up to eight drawn
    boxes ``(ix, iy, w, h)`` (cells) inside it, at a drawn origin."""
    h, w = shape
    occ = np.zeros(shape, dtype=bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    box = st.tuples(
        st.integers(0, w - 1), st.integers(0, h - 1), st.integers(1, 12), st.integers(1, 12)
    )
    boxes = draw(st.lists(box, max_size=8))
    for ix, iy, bw, bh in boxes:
        occ[iy : iy + bh, ix : ix + bw] = True
    origin = Pose2D(draw(st.floats(-5.0, 5.0)), draw(st.floats(-5.0, 5.0)), 0.0)
    note(f"box_maps: boxes (ix, iy, w, h) {boxes} at {origin}")  # the grid's repr elides them
    return OccupancyGrid.from_occupancy(occ, resolution, origin)


@st.composite
def scans(draw, max_beams: int = 64, range_max: float = 12.0):
    """A :class:`~hetnav.types.LaserScan` of drawn size and angles whose ranges mix returns,
    ``inf`` (no return, REP-117), NaN (invalid), readings below ``range_min`` and at or beyond
    ``range_max``."""
    from hetnav.types import LaserScan

    n = draw(st.integers(1, max_beams))
    r_min = draw(st.floats(0.05, 0.3))
    value = st.one_of(
        st.floats(r_min, range_max, exclude_max=True),
        st.sampled_from([math.inf, math.nan, 0.0, r_min / 2, range_max, range_max + 1.0]),
    )
    ranges = np.array(draw(st.lists(value, min_size=n, max_size=n)), dtype=np.float32)
    a0 = draw(st.floats(-math.pi, math.pi))
    inc = draw(st.floats(0.001, 2 * math.pi / n))
    return LaserScan(ranges, a0, inc, r_min, range_max)


# -- obstacle placements for the error-versus-distance properties ----------------------------

#: the fusion evaluation's worlds (:data:`hetnav.fusion.evaluate.WORLDS`); in the corridors an
#: obstacle stays near the centre line, in the 14 m x 9 m hall it may stand anywhere in view
PLACEMENT_WORLDS = ("hall-5", "corridor-3", "corridor-7")
#: the camera's half field of view [rad] (90 deg) and its vertical half-view's tangent (512x256)
_HALF_HFOV = math.radians(45.0)
_TAN_HALF_VFOV = 0.5
_CAMERA_AHEAD_M, _CAMERA_HEIGHT_M, _PLANE_M = 0.20, 0.50, 0.30
#: relation of an obstacle to the LiDAR's plane -> the kinds that can have it
RELATION_KINDS = {
    "crosses": ("person", "chair", "table", "box", "slab"),
    "below": ("low",),
    "above": ("overhang", "slab"),
}


@st.composite
def placements(draw, *, relation: str = "crosses", distance=(0.8, 6.0), worlds=PLACEMENT_WORLDS):
    """A :class:`~hetnav.fusion.evaluate.Placement`: kind, size, height band (``relation``
    to the scan plane: ``crosses``, ``below``, ``above``), distance, bearing inside the
    camera's view, yaw, texture seed. Every part is at least 12 cm in each dimension but a
    table's and chair's legs and a person's arms."""
    from hetnav.fusion.evaluate import Placement

    kind = draw(st.sampled_from(RELATION_KINDS[relation]))
    yaw = draw(st.floats(-math.pi, math.pi))

    def f(a: float, b: float) -> float:
        return draw(st.floats(a, b))

    if kind == "person":
        size = (f(0.25, 0.4), f(0.4, 0.6), f(1.5, 1.9), 0.0)
    elif kind in ("chair", "table"):
        size = (f(0.5, 1.0), f(0.5, 1.0), f(0.7, 1.0), 0.0)
    elif kind == "box":
        size = (f(0.3, 0.8), f(0.3, 0.8), f(0.4, 1.2), 0.0)
    elif kind == "low":
        size = (f(0.3, 0.8), f(0.3, 0.8), f(0.08, 0.22), 0.0)
    elif relation == "crosses":  # a slab the plane cuts
        z0 = f(0.05, 0.25)
        size = (f(0.3, 0.8), f(0.4, 1.0), max(f(0.1, 0.4), _PLANE_M - z0 + 0.06), z0)
    else:  # above the plane, up to above the robot; at least the radius filter's 12 cm
        # thick (a thinner board seen edge-on at the camera's height keeps too few neighbours
        # within 12 cm and is filtered away, as by the paper's filter)
        size = (f(0.3, 0.8), f(0.4, 1.0), f(0.12, 0.3), f(_PLANE_M + 0.06, 1.0))
    size = tuple(float(v) for v in size)
    lo, hi = distance
    if kind == "low":  # its top must be in the camera's view: seen from above, near it is not
        lo = max(lo, (_CAMERA_HEIGHT_M - (size[2] + size[3])) / _TAN_HALF_VFOV + 0.1)
    d = draw(st.floats(lo, max(lo, hi)))
    world = draw(st.sampled_from(worlds))
    centre = d + size[0] / 2
    if world == "hall-5":
        # the whole footprint inside the horizontal view, seen from the camera
        half = math.hypot(size[0], size[1]) / 2
        room = _HALF_HFOV - math.asin(min(1.0, half / (centre - _CAMERA_AHEAD_M))) - 0.05
        b = draw(st.floats(-1.0, 1.0)) * max(room, 0.0)
        lateral = (centre - _CAMERA_AHEAD_M) * math.tan(b)
    else:
        lateral = draw(st.floats(-0.15, 0.15))
    texture = draw(st.none() | st.integers(0, 2**16))
    return Placement(world, kind, d, lateral, yaw, size, texture)


__all__ += ["PLACEMENT_WORLDS", "RELATION_KINDS", "placements", "scans"]
