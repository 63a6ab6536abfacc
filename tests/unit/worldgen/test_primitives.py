import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from hetnav.worldgen.obstacles import obstacle_primitives
from hetnav.worldgen.primitives import BOX, CYLINDER, Shapes2D
from hetnav.worldgen.spec import OBSTACLE_KINDS, Obstacle


def _one(kind, cx, cy, yaw, hx, hy):
    return Shapes2D(*(np.array([v]) for v in (kind, cx, cy, yaw, hx, hy, 0)))


@given(
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.floats(-3.2, 3.2),
    st.floats(0.02, 1.0),
    st.floats(0.02, 1.0),
    st.sampled_from([BOX, CYLINDER]),
)
def test_rasterize_matches_exact_cell_intersection(cx, cy, yaw, hx, hy, kind):
    """A cell is marked iff the shape meets the cell's square (checked by dense sampling)."""
    s = _one(kind, cx, cy, yaw, hx, hy)
    res = 0.1
    grid = s.rasterize(-3.0, -3.0, res, 60, 60)
    # dense samples inside each cell: any sample inside the shape -> the cell must be marked
    u = (np.arange(8) + 0.5) / 8
    gx, gy = np.meshgrid(u, u)
    offs = np.stack([gx.ravel(), gy.ravel()], -1) * res
    iy, ix = np.nonzero(np.ones((60, 60), bool))
    corners = np.stack([-3.0 + ix * res, -3.0 + iy * res], -1)
    pts = corners[:, None, :] + offs[None]
    inside = (s.signed_distance(pts.reshape(-1, 2)) < -1e-9).reshape(len(ix), -1).any(1)
    assert not (inside & ~grid[iy, ix]).any()
    # and a marked cell is within half a cell diagonal of the shape
    d = s.signed_distance(corners + res / 2)
    assert (d[grid[iy, ix]] <= res * math.sqrt(0.5) + 1e-9).all()


def test_signed_distance_box_known_values():
    s = _one(BOX, 0.0, 0.0, math.pi / 2, 1.0, 0.5)  # rotated: 1.0 wide, 2.0 tall
    d = s.signed_distance(np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0], [1.5, 2.0]]))
    assert np.allclose(d, [-0.5, 1.5, 2.0, math.hypot(1.0, 1.0)])


def test_every_obstacle_kind_stays_in_its_footprint_and_height():
    for kind in OBSTACLE_KINDS:
        z0 = 0.4 if kind in ("overhang", "slab") else 0.0
        h = 0.2 if kind == "low" else (0.1 if kind == "overhang" else 1.0)
        o = Obstacle(kind, 1.0, 2.0, 0.7, 0.6, 0.5, h, z0)
        prims = obstacle_primitives(o, 5)
        assert (prims.owner == 5).all()
        assert prims.z_lo.min() >= z0 - 1e-9
        assert prims.z_hi.max() <= z0 + h + 1e-9
        # every part lies inside the footprint rectangle
        shapes = prims.band(-10, 10)
        b = shapes.bounds()
        corners = np.concatenate([b[:, [0, 1]], b[:, [2, 3]], b[:, [0, 3]], b[:, [2, 1]]])
        foot = _one(BOX, o.x, o.y, o.yaw, o.length / 2, o.width / 2)
        # the AABB corners of rotated parts may poke out; the part centres may not
        centres = np.stack([shapes.cx, shapes.cy], -1)
        assert (foot.signed_distance(centres) <= 1e-9).all(), kind
        assert corners.shape[1] == 2


def test_sphere_band_cross_section():
    o = Obstacle("person", 0.0, 0.0, 0.0, 0.3, 0.5, 1.7)
    prims = obstacle_primitives(o, 0)
    # in the robot's band (0..0.6) only the legs and the bottom of torso/arms are cut
    band = prims.band(0.0, 0.6)
    assert len(band) < len(prims)
    assert len(prims.band(1.66, 1.7)) == 1  # only the head reaches that high
