"""Ray casting: a beam frees the cells of its Bresenham line before its return and marks
the return's cell occupied, and touches nothing else; the inverse sensor model reads every
kind of range a scan can hold as REP-117 says."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from hetnav.config import InverseSensorModelConfig
from hetnav.mapping.raycast import beam_endpoints, bresenham, integrate_scan
from hetnav.types import LaserScan, OccupancyGrid, Pose2D
from property_tests.strategies import scans


@given(
    x=st.floats(-4.0, 4.0),
    y=st.floats(-4.0, 4.0),
    th=st.floats(-math.pi, math.pi),
    r=st.floats(0.2, 4.0),
    a=st.floats(-math.pi, math.pi),
    l_free=st.floats(-3.0, -0.05),
    l_occ=st.floats(0.05, 3.0),
    depth=st.sampled_from([0.0, 0.05]),
)
def test_a_beam_frees_the_cells_before_its_return_and_marks_the_return_occupied(
    x, y, th, r, a, l_free, l_occ, depth
):
    model = InverseSensorModelConfig(l_free=l_free, l_occ=l_occ, hit_depth_m=depth)
    grid = OccupancyGrid(np.zeros((400, 400), np.float32), 0.05, Pose2D(-10.0, -10.0))
    scan = LaserScan(np.array([r], np.float32), a, 0.01, 0.12, 12.0)
    integrate_scan(grid, scan, Pose2D(x, y, th), model)
    reach = float(scan.ranges[0]) + depth  # the float32 range the scan holds, and the depth
    start = grid.world_to_cell(np.array([x, y]))
    end = grid.world_to_cell(np.array([x + reach * math.cos(th + a), y + reach * math.sin(th + a)]))
    line = bresenham(start, end)
    expect = np.zeros_like(grid.log_odds)
    expect[line[:-1, 1], line[:-1, 0]] = np.float32(l_free)  # free up to the return
    expect[end[1], end[0]] = np.float32(l_occ)  # the return's cell occupied
    np.testing.assert_array_equal(grid.log_odds, np.clip(expect, model.l_min, model.l_max))


@given(
    scan=scans(),
    pose=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi)),
    clear=st.sampled_from([0.0, 2.0]),
    max_range=st.floats(1.0, 15.0),
)
def test_the_sensor_model_reads_each_kind_of_range_as_rep117_says(scan, pose, clear, max_range):
    """A return within the model's range ends at its range along its bearing and marks a hit;
    one beyond it clears up to the model's range, no hit; ``inf`` or ``range_max`` clears
    ``no_return_clear_m`` (or nothing), no hit; NaN and readings below ``range_min`` are
    skipped."""
    model = InverseSensorModelConfig(no_return_clear_m=clear, max_range_m=max_range)
    origin, ends, hit = beam_endpoints(scan, np.array(pose), model)
    r = scan.ranges.astype(np.float64)
    want_ends, want_hit = [], []
    for i, ri in enumerate(r):
        if math.isnan(ri) or (math.isfinite(ri) and ri < scan.range_min):
            continue  # invalid: says nothing
        if math.isinf(ri) or ri >= scan.range_max:
            if clear <= 0:
                continue
            length, is_hit = clear, False
        elif ri > max_range:
            length, is_hit = max_range, False
        else:
            length, is_hit = ri + model.hit_depth_m, True
        a = scan.angle_min + i * scan.angle_increment + pose[2]
        want_ends.append([pose[0] + length * math.cos(a), pose[1] + length * math.sin(a)])
        want_hit.append(is_hit)
    np.testing.assert_allclose(origin, pose[:2])
    np.testing.assert_allclose(ends.reshape(-1, 2), np.array(want_ends).reshape(-1, 2), atol=1e-9)
    assert hit.tolist() == want_hit
