"""Grid A*: known costs, typed failures, Moving AI conformance (exact costs and valid paths
on random grids: property_tests/test_invariants_planning.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hetnav.bench.planning import random_grid
from hetnav.errors import GoalOccupied, NoPathFound, OutOfBounds, PlanningTimeout, StartOccupied
from hetnav.planning.astar import SQRT2, astar, validate_path
from hetnav.planning.movingai import read_movingai_map, read_scenarios

MOVINGAI = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "movingai"
#: problems checked per map in CI (all of a map that has fewer)
SAMPLE_PER_MAP = 200


def test_no_corner_cutting():
    free = np.array([[1, 0], [0, 1]], dtype=bool)
    with pytest.raises(NoPathFound):
        astar(free, (0, 0), (1, 1))
    free = np.array([[1, 1], [0, 1]], dtype=bool)
    r = astar(free, (0, 0), (1, 1))
    assert r.cost == pytest.approx(2.0)  # around the blocked cell, not through its corner
    free = np.ones((2, 2), dtype=bool)
    assert astar(free, (0, 0), (1, 1)).cost == pytest.approx(SQRT2)


def test_open_grid_costs():
    free = np.ones((30, 40), dtype=bool)
    r = astar(free, (0, 0), (39, 29))
    assert r.cost == pytest.approx(10 + 29 * SQRT2)
    assert astar(free, (0, 0), (39, 29), connectivity=4).cost == 39 + 29
    assert astar(free, (5, 5), (5, 5)).cells.tolist() == [[5, 5]]


def test_deterministic():
    free = random_grid(60, 0.25, np.random.default_rng(7))
    a = astar(free, (0, 0), (59, 59))
    b = astar(free, (0, 0), (59, 59))
    np.testing.assert_array_equal(a.cells, b.cells)
    assert a.expansions == b.expansions


def test_typed_failures():
    free = np.ones((5, 6), dtype=bool)
    free[2, :] = False
    with pytest.raises(OutOfBounds):
        astar(free, (6, 0), (0, 0))
    with pytest.raises(OutOfBounds):
        astar(free, (0, 0), (0, -1))
    with pytest.raises(StartOccupied):
        astar(free, (0, 2), (0, 0))
    with pytest.raises(GoalOccupied):
        astar(free, (0, 0), (3, 2))
    with pytest.raises(NoPathFound):
        astar(free, (0, 0), (0, 4))
    with pytest.raises(NoPathFound):
        astar(free, (0, 0), (0, 4), cell_cost=np.ones((5, 6)))
    big = np.ones((100, 100), dtype=bool)
    for conn in (4, 8):
        with pytest.raises(PlanningTimeout):
            astar(big, (0, 0), (99, 99), connectivity=conn, max_expansions=10)
    with pytest.raises(PlanningTimeout):
        astar(big, (0, 0), (99, 99), cell_cost=np.ones((100, 100)), max_expansions=10)
    # every message is one line
    try:
        astar(free, (0, 0), (0, 4))
    except NoPathFound as exc:
        assert "\n" not in str(exc)


def test_bad_arguments_are_value_errors():
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(ValueError):
        astar(free, (0, 0), (1, 1), connectivity=6)
    with pytest.raises(ValueError):
        astar(free, (0.5, 0), (1, 1))
    with pytest.raises(ValueError):
        astar(free, (0, 0), (1, 1), cell_cost=np.full((3, 3), 0.5))


def test_validate_path_catches_bad_paths():
    free = np.array([[1, 1], [0, 1]], dtype=bool)
    assert validate_path(free, np.array([[0, 0], [1, 1]])) is not None  # corner cut
    assert validate_path(free, np.array([[0, 0], [0, 1]])) is not None  # blocked cell
    assert validate_path(free, np.array([[0, 0], [1, 0], [1, 1]])) is None
    assert validate_path(free, np.array([[0, 0], [1, 1]]), connectivity=4) is not None


def _movingai_maps():
    if not MOVINGAI.is_dir():
        return []
    return sorted(MOVINGAI.glob("*.map"))


@pytest.mark.parametrize(
    "map_path", _movingai_maps() or [None], ids=lambda p: getattr(p, "stem", "none")
)
def test_movingai_sample(map_path):
    if map_path is None:
        pytest.skip(f"Moving AI benchmarks not found at {MOVINGAI} (shared data absent)")
    free = read_movingai_map(map_path)
    problems = read_scenarios(map_path.with_name(map_path.name + ".scen"))
    rng = np.random.default_rng(20120401)
    n = min(SAMPLE_PER_MAP, len(problems))
    chosen = rng.choice(len(problems), size=n, replace=False)
    bad = []
    for i in np.sort(chosen):
        p = problems[int(i)]
        cost = astar(free, p.start, p.goal).cost
        if abs(cost - p.optimal_length) > 1e-5:
            bad.append((p, cost))
    assert not bad, f"{len(bad)} of {n} problems differ, first: {bad[0]}"
