"""Voronoi roadmap: complete planning, clearance, fallbacks (skeleton in free space and
connectivity: property_tests/test_invariants_planning.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from hetnav.config import PlannerConfig
from hetnav.errors import GoalOccupied, NoPathFound, OutOfBounds, StartOccupied
from hetnav.planning.astar import astar
from hetnav.planning.segments import path_clearance, segment_cells
from hetnav.planning.voronoi import build_roadmap
from hetnav.types import OccupancyGrid, Pose2D
from hetnav.worldgen import generate
from hetnav.worldgen.groundtruth import occupancy_grid

RES = 0.05
CFG = PlannerConfig(robot_radius_m=0.1, inflation_radius_m=0.3, spur_length_m=0.3)


@st.composite
def rect_maps(draw):
    """A walled 40 x 50 map with random boxes (seeded), as an OccupancyGrid."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    h, w = 40, 50
    occ = np.zeros((h, w), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    for _ in range(int(rng.integers(0, 9))):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        occ[y0 : y0 + int(rng.integers(1, 12)), x0 : x0 + int(rng.integers(1, 12))] = True
    return OccupancyGrid.from_occupancy(occ, RES, Pose2D(1.0, -2.0, 0.0)), rng


def _components(free: np.ndarray) -> np.ndarray:
    # grid A* never cuts a corner, so its free space connects 4-wise
    return ndimage.label(free)[0]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(rect_maps())
def test_plan_is_complete_valid_and_keeps_clearance(case):
    grid, rng = case
    rm = build_roadmap(grid, CFG)
    cells = np.argwhere(rm.free)
    assume(len(cells) >= 2)
    s, g = cells[rng.choice(len(cells), 2, replace=False)]
    s_xy = grid.cell_to_world(s[::-1]) + rng.uniform(-0.4, 0.4, 2) * RES
    g_xy = grid.cell_to_world(g[::-1]) + rng.uniform(-0.4, 0.4, 2) * RES
    labels = _components(rm.free)
    if labels[s[0], s[1]] != labels[g[0], g[1]]:
        with pytest.raises(NoPathFound):
            rm.plan(s_xy, g_xy)
        return
    res = rm.plan(s_xy, g_xy)
    pts = res.path.points
    np.testing.assert_allclose(pts[0], s_xy)
    np.testing.assert_allclose(pts[-1], g_xy)
    cf = grid.world_to_cell_float(pts)
    ok, clear = path_clearance(rm.free, rm.distance_m, cf)
    assert ok, "path leaves the free space"
    assert clear == pytest.approx(res.clearance_m)
    assert res.path.cost == pytest.approx(res.path.length)
    # at least the clearance of the grid A* path on the same free space
    ga = astar(rm.free, tuple(s[::-1]), tuple(g[::-1]))
    ga_pts = np.concatenate(
        [grid.world_to_cell_float(s_xy)[None], ga.cells + 0.5, grid.world_to_cell_float(g_xy)[None]]
    )
    _, clear_a = path_clearance(rm.free, rm.distance_m, ga_pts)
    assert res.clearance_m >= clear_a - 1e-9, (res.planner, res.clearance_m, clear_a)


def test_office_plan_uses_the_roadmap():
    spec = generate("office", 3)
    grid = occupancy_grid(spec, RES, (0.0, 0.6))
    rm = build_roadmap(grid)
    res = rm.plan([spec.start.x, spec.start.y], [spec.goal.x, spec.goal.y])
    assert res.planner == "roadmap" and res.reason == ""
    assert res.clearance_m > PlannerConfig().robot_radius_m
    # deterministic
    res2 = build_roadmap(grid).plan([spec.start.x, spec.start.y], [spec.goal.x, spec.goal.y])
    np.testing.assert_array_equal(res.path.points, res2.path.points)


def test_falls_back_to_grid_astar_where_the_roadmap_breaks():
    spec = generate("office", 3)
    grid = occupancy_grid(spec, RES, (0.0, 0.6))
    rm = build_roadmap(grid)
    rm._adj = [[] for _ in rm._adj]  # break every edge of the graph
    res = rm.plan([spec.start.x, spec.start.y], [spec.goal.x, spec.goal.y])
    assert res.planner == "grid_astar"
    assert "roadmap" in res.reason


def test_typed_failures():
    occ = np.zeros((30, 30), dtype=bool)
    occ[:, 15] = True  # a wall splitting the map
    grid = OccupancyGrid.from_occupancy(occ, RES)
    rm = build_roadmap(grid, CFG)
    with pytest.raises(OutOfBounds):
        rm.plan([-0.1, 0.5], [0.5, 0.5])
    with pytest.raises(OutOfBounds):
        rm.plan([0.5, 0.5], [0.5, 9.0])
    with pytest.raises(StartOccupied):
        rm.plan([15.5 * RES, 0.5], [0.5, 0.5])
    with pytest.raises(GoalOccupied):
        rm.plan([0.5, 0.5], [14.5 * RES, 0.5])  # inscribed: within the radius of the wall
    with pytest.raises(NoPathFound):
        rm.plan([0.3, 0.5], [1.2, 0.5])


def test_segment_cells_never_cut_corners():
    cells = segment_cells(np.array([0.5, 0.5]), np.array([2.5, 2.5]))
    assert {tuple(c) for c in cells} >= {(0, 0), (1, 0), (0, 1), (1, 1), (2, 2)}
    free = np.ones((3, 3), dtype=bool)
    free[0, 1] = False
    ok, _ = path_clearance(free, np.zeros((3, 3)), np.array([[0.5, 0.5], [1.5, 1.5]]))
    assert not ok
