"""Replanning: triggers for a blocking obstacle within 2 m, not beside the path nor beyond."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hetnav.config import PlannerConfig
from hetnav.planning.costmap import Costmap, inscribed_radius_m
from hetnav.planning.replan import Replanner, plan_on_costmap
from hetnav.planning.segments import path_clearance
from hetnav.types import OccupancyGrid, Path, Pose2D

RES = 0.05
CFG = PlannerConfig()  # radius 0.25 m, trigger 2 m


def hall(width_m: float = 12.0, height_m: float = 4.0) -> OccupancyGrid:
    """A walled hall; its centre line y = 2 m is far from the walls."""
    h, w = int(round(height_m / RES)), int(round(width_m / RES))
    occ = np.zeros((h, w), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return OccupancyGrid.from_occupancy(occ, RES)


def straight_path() -> Path:
    pts = np.array([[0.5, 2.0], [11.5, 2.0]])
    return Path(pts, 11.0)


def box(cx: float, cy: float, half: float = 0.15) -> np.ndarray:
    return np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) + [cx, cy]


ROBOT = Pose2D(2.0, 2.0, 0.0)


def _update(obstacles: dict, pose: Pose2D = ROBOT, path: Path | None = None):
    rp = Replanner(Costmap(hall(), CFG))
    return rp, rp.update(path or straight_path(), pose, obstacles)


def test_blocking_obstacle_within_2m_triggers_a_replan():
    path = straight_path()
    before = path.points.copy()
    rp, d = _update({"chair": box(3.5, 2.0)}, path=path)
    assert d.replan and d.path is not None and d.planner == "grid_astar"
    assert d.trigger is not None and d.trigger.key == "chair"
    assert d.trigger.distance_m <= 2.0
    assert "chair" in d.reason and "replanned" in d.reason
    np.testing.assert_array_equal(path.points, before)  # the old path is not modified
    # the new path starts at the robot, ends at the goal, and clears the stamped obstacle
    np.testing.assert_allclose(d.path.points[0], [ROBOT.x, ROBOT.y])
    np.testing.assert_allclose(d.path.points[-1], path.points[-1])
    cm = rp.costmap
    ok, clear = path_clearance(cm.free(), cm.distance_m, cm.grid.world_to_cell_float(d.path.points))
    assert ok and clear > inscribed_radius_m(RES, CFG)
    json.dumps(d.to_dict())  # loggable


def test_obstacle_beside_the_path_does_not_trigger():
    _, d = _update({"bin": box(3.5, 2.9)})  # 0.75 m to the side of the centre line
    assert not d.replan and d.reason == "path clear" and not d.blockers
    assert d.path is not None


def test_blocking_obstacle_beyond_2m_does_not_trigger_yet():
    path = straight_path()
    _, d = _update({"box": box(5.0, 2.0)}, path=path)
    assert not d.replan
    assert d.path is path
    assert d.blockers and d.blockers[0].key == "box" and d.blockers[0].distance_m > 2.0
    assert "not yet" in d.reason


def test_obstacle_behind_the_robot_is_ignored():
    _, d = _update({"box": box(1.0, 2.0)}, pose=Pose2D(3.0, 2.0, 0.0))
    assert not d.replan and not d.blockers


def test_cleared_footprint_stops_blocking():
    rp = Replanner(Costmap(hall(), CFG))
    path = straight_path()
    assert rp.update(path, ROBOT, {"p": box(3.0, 2.0)}).replan
    d = rp.update(path, ROBOT, cleared=("p",))
    assert not d.replan and d.reason == "path clear"


def test_failed_replan_is_reported():
    wall = np.array([[3.0, 0.0], [3.3, 0.0], [3.3, 4.0], [3.0, 4.0]])
    _, d = _update({"wall": wall})
    assert d.replan and d.path is None and "failed" in d.reason and d.error


def test_roadmap_replanner():
    rp = Replanner(Costmap(hall(), CFG), planner="roadmap")
    d = rp.update(straight_path(), ROBOT, {"c": box(3.5, 2.0)})
    assert d.replan and d.path is not None and d.planner in ("roadmap", "grid_astar")
    with pytest.raises(ValueError):
        Replanner(Costmap(hall(), CFG), planner="rrt")


def _dist_point_segment(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.hypot(*(p - (a + t * ab))))


@settings(max_examples=80, deadline=None)
@given(st.floats(2.2, 10.5), st.floats(0.6, 3.4), st.floats(0.02, 0.3))
def test_trigger_matches_a_brute_force_decision(cx, cy, half):
    """Replan exactly when some obstacle cell comes within the inscribed radius of the rest
    of the path and lies within 2 m of the robot (cell centres, brute force)."""
    rp, d = _update({"o": box(cx, cy, half)})
    cm = rp.costmap
    cells = cm.footprint_cells("o")
    centres = cm.grid.cell_to_world(cells)
    a, b = np.array([ROBOT.x, ROBOT.y]), straight_path().points[-1]
    r_ins = inscribed_radius_m(RES, CFG)
    blocks = any(_dist_point_segment(c, a, b) <= r_ins for c in centres)
    near = np.hypot(centres[:, 0] - a[0], centres[:, 1] - a[1]).min() <= CFG.trigger_distance_m
    # the swept test samples the path every quarter cell: allow that much at the boundary
    margin = RES * 0.25
    dmin = min(_dist_point_segment(c, a, b) for c in centres)
    if abs(dmin - r_ins) < margin:
        return
    assert d.replan == (blocks and near), (d.reason, dmin, r_ins)


def test_plan_on_costmap_cost_aware_keeps_away_from_obstacles():
    cm = Costmap(hall(), CFG)
    p_cost, c_cost = plan_on_costmap(cm, [1.0, 0.5], [11.0, 0.5], cost_aware=True)
    p_flat, c_flat = plan_on_costmap(cm, [1.0, 0.5], [11.0, 0.5], cost_aware=False)
    assert c_cost >= c_flat
    assert p_cost.length >= p_flat.length - 1e-9


def test_a_path_planned_around_a_footprint_is_not_blocked_by_it():
    # the blocker test is the costmap's own cell test, so the planner's output around a
    # stamped footprint never triggers another replan (regression: it used to, every cycle)
    import numpy as np

    from hetnav.config import PlannerConfig
    from hetnav.planning.costmap import Costmap
    from hetnav.planning.replan import find_blockers, plan_on_costmap
    from hetnav.types import OccupancyGrid, Pose2D

    free = np.zeros((60, 120), bool)
    free[0, :] = free[-1, :] = True  # walls top and bottom
    grid = OccupancyGrid.from_occupancy(free, 0.05, Pose2D(0.0, 0.0, 0.0))
    for yaw in (0.0, 0.4, 0.9):
        cm = Costmap(grid, PlannerConfig())
        c, s = np.cos(yaw), np.sin(yaw)
        box = np.array([[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]) @ [[c, s], [-s, c]]
        cm.stamp_polygon("box", box + [3.0, 1.2])
        path, _ = plan_on_costmap(cm, np.array([0.5, 1.5]), np.array([5.5, 1.5]))
        assert find_blockers(cm, path.points, np.array([0.5, 1.5])) == []


def test_a_start_inside_an_inflated_footprint_escapes_to_free_space():
    import numpy as np
    import pytest

    from hetnav.config import PlannerConfig
    from hetnav.errors import StartOccupied
    from hetnav.planning.costmap import Costmap
    from hetnav.planning.replan import plan_on_costmap
    from hetnav.types import OccupancyGrid, Pose2D

    grid = OccupancyGrid.from_occupancy(np.zeros((60, 120), bool), 0.05, Pose2D(0.0, 0.0, 0.0))
    cm = Costmap(grid, PlannerConfig())
    cm.stamp_circle("near", np.array([1.0, 1.5]), 0.1)
    start = np.array([1.0, 1.2])  # 0.2 m from the disc's centre: inside its inscribed zone
    with pytest.raises(StartOccupied):
        plan_on_costmap(cm, start, np.array([5.0, 1.5]))
    path, _ = plan_on_costmap(cm, start, np.array([5.0, 1.5]), escape_m=0.5)
    assert np.allclose(path.points[0], start)
    free = cm.free()
    cell = grid.world_to_cell(path.points[1])
    assert free[cell[1], cell[0]]
