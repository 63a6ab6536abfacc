"""Costmap: nav2 values, inflation, stamping and clearing footprints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hetnav.config import PlannerConfig
from hetnav.planning.costmap import (
    Costmap,
    cost_multiplier,
    inflate,
    inscribed_radius_m,
    rasterize_circle,
)
from hetnav.types import COST_INSCRIBED, COST_LETHAL, COST_UNKNOWN, OccupancyGrid, Pose2D
from hetnav.worldgen import generate
from hetnav.worldgen.groundtruth import occupancy_grid, traversable

RES = 0.05


def _grid(occ: np.ndarray, known: np.ndarray | None = None) -> OccupancyGrid:
    return OccupancyGrid.from_occupancy(occ, RES, Pose2D(-1.0, 2.0, 0.0), known=known)


def test_values_around_one_obstacle():
    occ = np.zeros((41, 41), dtype=bool)
    occ[20, 20] = True
    cfg = PlannerConfig(robot_radius_m=0.2, inflation_radius_m=0.6, cost_scaling_factor=4.0)
    costs, dist = inflate(occ, RES, cfg)
    r_ins = 0.2 + RES * math.sqrt(0.5)
    assert costs[20, 20] == COST_LETHAL
    yy, xx = np.mgrid[0:41, 0:41]
    d = np.hypot(xx - 20, yy - 20) * RES
    np.testing.assert_allclose(dist, d)
    assert np.all(costs[(d > 0) & (d <= r_ins)] == COST_INSCRIBED)
    ring = (d > r_ins) & (d <= 0.6)
    expect = np.floor(252 * np.exp(-4.0 * (d[ring] - r_ins)))
    np.testing.assert_array_equal(costs[ring], expect)
    assert np.all(costs[d > 0.6] == 0)
    assert inscribed_radius_m(RES, cfg) == pytest.approx(r_ins)


def test_unknown_cells():
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 10] = True
    known = np.ones_like(occ)
    known[:, :3] = False  # far from the obstacle: stays unknown
    known[10, 11] = False  # next to it: inscribed wins, as in nav2
    cm = Costmap(_grid(occ, known))
    assert np.all(cm.costs[:, :3] == COST_UNKNOWN)
    assert cm.costs[10, 11] == COST_INSCRIBED
    assert not cm.free()[:, :3].any()
    cm2 = Costmap(_grid(occ, known), PlannerConfig(unknown_is_free=True))
    assert cm2.free()[:, :3].all()


def test_free_space_matches_groundtruth_traversable():
    spec = generate("office", 3)
    grid = occupancy_grid(spec, RES, (0.0, 0.6))
    cfg = PlannerConfig()
    cm = Costmap(grid, cfg)
    np.testing.assert_array_equal(cm.free(), traversable(grid.occupied(), RES, cfg.robot_radius_m))


def test_cost_multiplier():
    c = np.array([[0, 126, 252, 253, 254, 255]], dtype=np.uint8)
    m = cost_multiplier(c, 2.0)
    np.testing.assert_allclose(m[0, :3], [1.0, 2.0, 3.0])
    assert np.all(np.isinf(m[0, 3:]))
    assert cost_multiplier(c, 2.0, unknown_is_free=True)[0, 5] == 1.0


@st.composite
def stamps(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((50, 60)) < 0.01
    shapes = []
    for k in range(draw(st.integers(1, 4))):
        cx, cy = rng.uniform(-1.3, 2.3), rng.uniform(1.7, 4.8)  # may reach past the edges
        if rng.random() < 0.5:
            shapes.append((k, "circle", (np.array([cx, cy]), float(rng.uniform(0.0, 0.3)))))
        else:
            n = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, n))
            rad = rng.uniform(0.02, 0.3, n)
            poly = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)
            shapes.append((k, "polygon", poly))
    return occ, shapes, rng


@settings(max_examples=40, deadline=None)
@given(stamps())
def test_local_updates_equal_full_inflation(case):
    occ, shapes, rng = case
    grid = _grid(occ)
    before = grid.log_odds.copy()
    cm = Costmap(grid)
    original = cm.costs.copy()
    for key, kind, data in shapes:
        if kind == "circle":
            cm.stamp_circle(key, *data)
        else:
            cm.stamp_polygon(key, data)
    full, dist = inflate(occ | cm.obstacle_layer, RES)
    np.testing.assert_array_equal(cm.costs, full)
    np.testing.assert_allclose(cm.distance_m, dist)
    # clear in a random order: each step equals a full recomputation
    order = rng.permutation(len(shapes))
    for i in order:
        assert cm.clear(shapes[i][0])
        full, _ = inflate(occ | cm.obstacle_layer, RES)
        np.testing.assert_array_equal(cm.costs, full)
    np.testing.assert_array_equal(cm.costs, original)
    np.testing.assert_array_equal(grid.log_odds, before)  # the grid is not modified
    assert not cm.clear("never stamped")


def test_overlapping_footprints_and_restamp():
    grid = _grid(np.zeros((40, 40), dtype=bool))
    cm = Costmap(grid)
    c = np.array([0.0, 3.0])
    a = cm.stamp_circle("a", c, 0.2)
    cm.stamp_circle("b", c, 0.1)
    cm.clear("b")
    ij = a[:, ::-1].T
    assert np.all(cm.costs[ij[0], ij[1]] == COST_LETHAL)  # still under "a"
    cm.stamp_circle("a", c + [0.5, 0.0], 0.1)  # moves "a"
    assert not cm.obstacle_layer[ij[0], ij[1]].any() or len(a) == 0
    assert cm.keys() == ["a"]
    cm.clear_all()
    assert not cm.obstacle_layer.any()
    assert np.all(cm.costs == 0)


def test_rasterize_circle_includes_centre_cell():
    grid = _grid(np.zeros((10, 10), dtype=bool))
    cells = rasterize_circle(grid, np.array([-0.99, 2.01]), 0.0)
    assert cells.tolist() == [[0, 0]]
    assert len(rasterize_circle(grid, np.array([-5.0, -5.0]), 0.1)) == 0  # off the grid


def test_views_are_read_only():
    cm = Costmap(_grid(np.zeros((5, 5), dtype=bool)))
    with pytest.raises(ValueError):
        cm.costs[0, 0] = 1
    with pytest.raises(ValueError):
        cm.distance_m[0, 0] = 1.0
