"""Ray casting: exact Bresenham cells, the inverse sensor model, grid properties."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hetnav.config import InverseSensorModelConfig
from hetnav.mapping.raycast import bresenham, integrate_scan
from hetnav.mapping.synthetic import room_segments, scan_at
from hetnav.types import LaserScan, OccupancyGrid, Pose2D

MODEL = InverseSensorModelConfig()


def reference_line(a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """The Bresenham line by its definition, in exact rational arithmetic: one cell per step
    of the major axis, on the minor-axis row nearest the ideal line, an exact tie staying on
    the start's side."""
    (x0, y0), (x1, y1) = a, b
    dx, dy = x1 - x0, y1 - y0
    steep = abs(dy) > abs(dx)
    major, minor = (dy, dx) if steep else (dx, dy)
    n = abs(major)
    cells = []
    for i in range(n + 1):
        t = Fraction(i * abs(minor), n) if n else Fraction(0)
        a_ = math.ceil(t - Fraction(1, 2))  # nearest integer, ties down (toward the start)
        s_major = i * (1 if major >= 0 else -1)
        s_minor = a_ * (1 if minor >= 0 else -1)
        cells.append((x0 + s_minor, y0 + s_major) if steep else (x0 + s_major, y0 + s_minor))
    return cells


def empty_grid(n: int = 200, res: float = 0.05, origin: Pose2D | None = None) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((n, n), dtype=np.float32), res, origin or Pose2D(-5.0, -5.0))


def one_beam(range_m: float, angle: float = 0.0, range_max: float = 12.0) -> LaserScan:
    return LaserScan(np.array([range_m], dtype=np.float32), angle, 0.01, 0.12, range_max)


@settings(max_examples=200, deadline=None)
@given(
    st.tuples(st.integers(-40, 40), st.integers(-40, 40)),
    st.tuples(st.integers(-40, 40), st.integers(-40, 40)),
)
def test_bresenham_is_the_exact_definition(a: tuple[int, int], b: tuple[int, int]) -> None:
    got = [tuple(int(v) for v in c) for c in bresenham(a, b)]
    assert got == reference_line(a, b)
    steps = np.abs(np.diff(np.array(got).reshape(-1, 2), axis=0))
    assert (steps.max(axis=1, initial=1) == 1).all()  # 8-connected, no cell skipped


def test_bresenham_known_lines() -> None:
    np.testing.assert_array_equal(
        bresenham((0, 0), (5, 2)), [[0, 0], [1, 0], [2, 1], [3, 1], [4, 2], [5, 2]]
    )
    np.testing.assert_array_equal(bresenham((3, 3), (3, 3)), [[3, 3]])
    # reflection symmetric: the line back is the line there, reversed
    fwd = bresenham((0, 0), (-14, -13))
    np.testing.assert_array_equal(fwd, -bresenham((0, 0), (14, 13)))


def test_no_return_clears_free_space_and_marks_nothing() -> None:
    for r in (np.inf, 12.0, 50.0):  # inf, exactly range_max, beyond it
        g = empty_grid()
        integrate_scan(g, one_beam(r), Pose2D(0.0, 0.0), MODEL)
        assert (g.log_odds <= 0).all()
        touched = np.argwhere(g.log_odds < 0)
        # cleared to no_return_clear_m (5 m) along +x: cells 100 .. 199 of row 100
        assert set(touched[:, 0]) == {100}
        assert touched[:, 1].min() == 100 and touched[:, 1].max() == 199


def test_no_return_clearing_can_be_turned_off() -> None:
    g = empty_grid()
    model = InverseSensorModelConfig(no_return_clear_m=0.0)
    integrate_scan(g, one_beam(np.inf), Pose2D(0.0, 0.0), model)
    assert not g.log_odds.any()


def test_short_nan_and_far_beams() -> None:
    g = empty_grid()
    integrate_scan(g, one_beam(0.05), Pose2D(0.0, 0.0), MODEL)  # below range_min
    integrate_scan(g, one_beam(np.nan), Pose2D(0.0, 0.0), MODEL)
    assert not g.log_odds.any()
    far = InverseSensorModelConfig(max_range_m=2.0)
    integrate_scan(g, one_beam(3.0), Pose2D(0.0, 0.0), far)  # a return beyond max_range_m
    assert (g.log_odds <= 0).all() and np.count_nonzero(g.log_odds) == 41


def test_frees_are_applied_before_hits() -> None:
    # beam 0 ends in the cell that beam 1 crosses: the hit survives
    g = empty_grid()
    scan = LaserScan(np.array([1.02, 2.0], dtype=np.float32), 0.0, 0.0, 0.12, 12.0)
    integrate_scan(g, scan, Pose2D(0.0, 0.0), MODEL)
    end = g.world_to_cell(np.array([1.02, 0.0]))
    assert g.log_odds[end[1], end[0]] == pytest.approx(MODEL.l_occ + MODEL.l_free)
    assert g.log_odds[end[1], end[0]] > 0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_an_inf_beam_marks_nothing_occupied(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = empty_grid(100)
    r = np.full(60, np.inf, dtype=np.float32)
    scan = LaserScan(r, -math.pi, 2 * math.pi / 60, 0.12, 12.0)
    integrate_scan(g, scan, Pose2D(*rng.uniform(-2, 2, 2), rng.uniform(-3, 3)), MODEL)
    assert (g.log_odds <= 0).all() and (g.log_odds < 0).any()


@settings(max_examples=100, deadline=None)
@given(
    ox=st.floats(-100, 100),
    oy=st.floats(-100, 100),
    res=st.floats(0.01, 1.0),
    ix=st.integers(-500, 500),
    iy=st.integers(-500, 500),
    fx=st.floats(0.0, 0.999),
    fy=st.floats(0.0, 0.999),
)
def test_world_to_cell_to_world_round_trip(
    ox: float, oy: float, res: float, ix: int, iy: int, fx: float, fy: float
) -> None:
    g = OccupancyGrid(np.zeros((2, 2), dtype=np.float32), res, Pose2D(ox, oy))
    cell = np.array([ix, iy])
    np.testing.assert_array_equal(g.world_to_cell(g.cell_to_world(cell)), cell)
    # any point of a cell maps to it (away from floating-point ties at its edges)
    p = np.array([ox + (ix + 0.001 + 0.998 * fx) * res, oy + (iy + 0.001 + 0.998 * fy) * res])
    np.testing.assert_array_equal(g.world_to_cell(p), cell)
    back = g.cell_to_world(g.world_to_cell(p))
    assert np.abs(back - p).max() <= 0.5 * res + 1e-9


@given(
    ox=st.floats(-100, 100),
    oy=st.floats(-100, 100),
    res=st.floats(0.01, 1.0),
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([50, 1500]),
)
def test_cell_conversions_are_the_per_axis_formulas_to_the_bit(
    ox: float, oy: float, res: float, seed: int, n: int
) -> None:
    """Small arrays take both axes in one expression, long ones (1500 rows) axis by axis:
    either way each element is the formula of its axis alone, and ``in_bounds`` reads width
    before height on a grid that is not square."""
    g = OccupancyGrid(np.zeros((7, 11), dtype=np.float32), res, Pose2D(ox, oy))
    rng = np.random.default_rng(seed)
    xy = np.column_stack([ox, oy]) + rng.uniform(-3.0, 15.0, size=(n, 2)) * res
    cells = g.world_to_cell(xy)
    assert cells.dtype == np.int64 and cells.shape == (n, 2)
    np.testing.assert_array_equal(cells[:, 0], np.floor((xy[:, 0] - ox) / res).astype(np.int64))
    np.testing.assert_array_equal(cells[:, 1], np.floor((xy[:, 1] - oy) / res).astype(np.int64))
    centres = g.cell_to_world(cells)
    np.testing.assert_array_equal(centres[:, 0], ox + (cells[:, 0] + 0.5) * res)
    np.testing.assert_array_equal(centres[:, 1], oy + (cells[:, 1] + 0.5) * res)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < 11) & (cells[:, 1] >= 0) & (cells[:, 1] < 7)
    np.testing.assert_array_equal(g.in_bounds(cells), inside)
    assert g.in_bounds(cells[0]).shape == () and g.world_to_cell(xy[0]).shape == (2,)
    # wider rows (a pose [x, y, theta]): the first two columns, as they always were
    wide = np.column_stack([xy, rng.uniform(-3.0, 3.0, size=n)])
    np.testing.assert_array_equal(g.world_to_cell(wide), cells)
    np.testing.assert_array_equal(g.world_to_cell(wide[0]), cells[0])
    wide_cells = np.column_stack([cells, np.full(n, -1)])
    np.testing.assert_array_equal(g.cell_to_world(wide_cells), centres)
    np.testing.assert_array_equal(g.in_bounds(wide_cells), inside)


def test_scans_from_known_poses_reproduce_a_known_room() -> None:
    segs = room_segments(6.0, 4.0, boxes=((2.0, 1.5, 3.0, 2.5),))
    res = 0.05
    g = OccupancyGrid(np.zeros((100, 140), dtype=np.float32), res, Pose2D(-0.5, -0.5))
    poses = [(1.0, 1.0, 0.3), (5.0, 1.0, 2.0), (5.0, 3.0, -2.5), (1.0, 3.0, -0.7), (3.0, 0.7, 1.6)]
    for p in poses:
        scan = scan_at(segs, np.array(p), beams=720)
        integrate_scan(g, scan, Pose2D(*p), MODEL)
    # truth: cells crossed by a segment are occupied, cells inside the room and outside the
    # box are free
    iy, ix = np.indices(g.log_odds.shape)
    c = g.cell_to_world(np.stack([ix, iy], -1))
    x, y = c[..., 0], c[..., 1]
    inside = (x > 0) & (x < 6) & (y > 0) & (y < 4)
    in_box = (x > 2) & (x < 3) & (y > 1.5) & (y < 2.5)
    near_wall = np.zeros_like(inside)
    for x0, y0, x1, y1 in segs:
        lo_x, hi_x = min(x0, x1) - res, max(x0, x1) + res
        lo_y, hi_y = min(y0, y1) - res, max(y0, y1) + res
        near_wall |= (x >= lo_x) & (x <= hi_x) & (y >= lo_y) & (y <= hi_y)
    tri = g.trinary()
    free_truth = inside & ~in_box & ~near_wall
    assert (tri[free_truth] == 0).mean() > 0.99  # the visible floor is mapped free
    occ = tri == 1
    assert occ.sum() > 300
    assert near_wall[occ].all()  # nothing occupied off the walls and the box
    assert (tri[~inside & ~near_wall] != 0).all()  # nothing outside the room is free


def test_input_scan_and_pose_are_not_modified() -> None:
    g = empty_grid()
    r = np.array([1.0, np.inf, 2.0], dtype=np.float32)
    scan = LaserScan(r, 0.0, 0.5, 0.12, 12.0)
    before = scan.ranges.copy()
    pose = np.array([0.1, 0.2, 0.3])
    integrate_scan(g, scan, pose, MODEL)
    np.testing.assert_array_equal(scan.ranges, before)
    np.testing.assert_array_equal(pose, [0.1, 0.2, 0.3])


def test_synthetic_scans_of_an_empty_world_see_nothing():
    from hetnav.mapping.synthetic import cast

    r = cast(np.zeros((0, 4)), np.zeros(2), np.linspace(-np.pi, np.pi, 7), 12.0)
    assert r.shape == (7,) and np.all(np.isinf(r))
    scan = scan_at(np.zeros((0, 4)), np.zeros(3), beams=9)
    assert len(scan.ranges) == 9
