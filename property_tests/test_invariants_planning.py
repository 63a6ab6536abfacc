"""Grid A* is exact (its cost is Dijkstra's, here an independent one) and its paths are
valid; the Voronoi roadmap lies in free space and keeps the free space's connectivity."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from hetnav.config import PlannerConfig
from hetnav.errors import NoPathFound
from hetnav.planning.astar import astar
from hetnav.planning.voronoi import build_roadmap
from property_tests.strategies import box_maps, free_grids, seeds

ROADMAP_CFG = PlannerConfig(robot_radius_m=0.1, inflation_radius_m=0.3, spur_length_m=0.3)


def legal_step(free: np.ndarray, a, b, connectivity: int) -> bool:
    """Whether one move ``a -> b`` (cells ``(ix, iy)``) is allowed: to a free neighbour in the
    grid, diagonal only 8-connected and only past two free side cells (no corner cutting)."""
    (x0, y0), (x1, y1) = a, b
    h, w = free.shape
    dx, dy = x1 - x0, y1 - y0
    if max(abs(dx), abs(dy)) != 1 or not (0 <= x1 < w and 0 <= y1 < h) or not free[y1, x1]:
        return False
    if dx and dy:
        return connectivity == 8 and bool(free[y0, x1] and free[y1, x0])
    return True


def step_cost(a, b, cost: np.ndarray | None) -> float:
    """Length times the mean multiplier of the two cells (the module's cost model)."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    return length if cost is None else length * 0.5 * (cost[a[1], a[0]] + cost[b[1], b[0]])


def reference_cost(free, start, goal, connectivity, cost) -> float:
    """Textbook Dijkstra over every legal move; ``inf`` when the goal is unreachable."""
    done: set[tuple[int, int]] = set()
    queue = [(0.0, tuple(start))]
    while queue:
        d, cell = heapq.heappop(queue)
        if cell in done:
            continue
        if cell == tuple(goal):
            return d
        done.add(cell)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nxt = (cell[0] + dx, cell[1] + dy)
                if nxt not in done and legal_step(free, cell, nxt, connectivity):
                    heapq.heappush(queue, (d + step_cost(cell, nxt, cost), nxt))
    return math.inf


@settings(max_examples=3 * settings.default.max_examples)  # three search kernels
@given(free_grids(), st.sampled_from([4, 8]), st.booleans(), seeds)
def test_astar_cost_is_dijkstras_and_its_path_is_valid(problem, connectivity, weighted, seed):
    free, start, goal = problem
    cost = 1.0 + 3.0 * np.random.default_rng(seed).random(free.shape) if weighted else None
    ref = reference_cost(free, start, goal, connectivity, cost)
    inputs = (free.copy(), None if cost is None else cost.copy())
    if not math.isfinite(ref):
        with pytest.raises(NoPathFound):
            astar(free, start, goal, connectivity=connectivity, cell_cost=cost)
        return
    r = astar(free, start, goal, connectivity=connectivity, cell_cost=cost)
    np.testing.assert_array_equal(free, inputs[0])  # inputs not modified
    np.testing.assert_array_equal(cost, inputs[1])
    assert r.cost == pytest.approx(ref, rel=1e-12, abs=1e-9)
    cells = [tuple(int(v) for v in c) for c in r.cells]
    assert cells[0] == start and cells[-1] == goal
    steps = list(zip(cells[:-1], cells[1:], strict=True))
    bad = [(a, b) for a, b in steps if not legal_step(free, a, b, connectivity)]
    assert not bad, f"illegal steps {bad}"
    walked = sum(step_cost(a, b, cost) for a, b in steps)
    assert walked == pytest.approx(r.cost, rel=1e-12, abs=1e-9)


def _corner_pinch(free: np.ndarray) -> bool:
    """Two free cells meeting only at a corner between two blocked ones: connected for the
    8-connected skeleton, not for a robot that may not cut corners."""
    a, b, c, d = free[:-1, :-1], free[:-1, 1:], free[1:, :-1], free[1:, 1:]
    return bool(((a & d & ~b & ~c) | (b & c & ~a & ~d)).any())


@given(box_maps())
def test_roadmap_lies_in_free_space_and_keeps_its_components(grid):
    before = grid.log_odds.copy()
    rm = build_roadmap(grid, ROADMAP_CFG)
    np.testing.assert_array_equal(grid.log_odds, before)
    assert not (rm.skeleton & ~rm.free).any(), "skeleton pixels off the free space"
    assume(not _corner_pinch(rm.free))
    assert not rm.pinched.any()
    labels, n = ndimage.label(rm.free)  # 4-connected: the moves of a corner-safe robot
    road = rm.roadmap

    def comp_of(xy: np.ndarray) -> np.ndarray:
        ij = grid.world_to_cell(xy).reshape(-1, 2)
        return labels[ij[:, 1], ij[:, 0]]

    # no edge joins two free components: every pixel of its chain lies in one
    for pts in road.edge_points:
        comps = set(comp_of(pts).tolist())
        assert len(comps) == 1 and 0 not in comps, f"an edge spans components {comps}"
    node_comp = comp_of(road.nodes)
    # every free component holds skeleton, and its nodes are one connected graph
    parent = list(range(len(road.nodes)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in road.edges:
        parent[root(int(a))] = root(int(b))
    for comp in range(1, n + 1):
        assert rm.skeleton[labels == comp].any(), f"free component {comp} has no skeleton"
        roots = {root(int(i)) for i in np.flatnonzero(node_comp == comp)}
        assert len(roots) <= 1, f"free component {comp} is split into {len(roots)} graphs"
    # edges: weights are their polyline lengths, clearance the least along them
    for k, pts in enumerate(road.edge_points):
        assert road.weights[k] == pytest.approx(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        ij = grid.world_to_cell(pts)
        assert road.clearance[k] == pytest.approx(rm.distance_m[ij[:, 1], ij[:, 0]].min())
