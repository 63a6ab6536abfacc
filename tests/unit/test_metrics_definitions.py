"""Metrics defined in hetnav.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.metrics import pose_errors, rmse, wilson_interval


def test_wilson_interval_known_values():
    # Wilson (1927) score interval, z = 1.96: values checked by hand from the formula
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = wilson_interval(38, 40)
    assert (lo, hi) == pytest.approx((0.8350, 0.9862), abs=1e-4)
    assert wilson_interval(40, 40)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(5, 4)


def test_pose_errors_wrap_yaw_and_rmse():
    est = np.array([[1.0, 1.0, math.pi - 0.1], [0.0, 0.0, 0.0]])
    truth = np.array([[1.3, 1.4, -math.pi + 0.1], [0.0, 0.0, 0.0]])
    e_xy, e_yaw = pose_errors(est, truth)
    assert e_xy == pytest.approx([0.5, 0.0])
    assert e_yaw == pytest.approx([-0.2, 0.0])
    assert rmse(e_xy) == pytest.approx(math.sqrt(0.125))
    assert math.isnan(rmse(np.zeros(0)))


def test_spl_habitat_definition():
    from hetnav.metrics import spl

    assert spl(True, 10.0, 10.0) == 1.0
    assert spl(True, 10.0, 12.5) == pytest.approx(0.8)
    # a path shorter than the "shortest" (rounding of the ground-truth grid) is capped at 1
    assert spl(True, 10.0, 9.9) == 1.0
    assert spl(False, 10.0, 10.0) == 0.0
    assert spl(True, 0.0, 0.0) == 1.0
    with pytest.raises(ValueError):
        spl(True, float("nan"), 1.0)


def test_barn_score_clips_between_two_and_eight_optimal_times():
    from hetnav.metrics import barn_score

    # l = 10 m: OT = 5 s; AT is clipped to [10, 40] s
    assert barn_score(True, 10.0, 4.0) == pytest.approx(0.5)
    assert barn_score(True, 10.0, 20.0) == pytest.approx(0.25)
    assert barn_score(True, 10.0, 100.0) == pytest.approx(0.125)
    assert barn_score(False, 10.0, 20.0) == 0.0
    # a 0.5 m/s robot driving the shortest path at full speed scores 0.25
    assert barn_score(True, 7.0, 14.0) == pytest.approx(0.25)


def test_path_length():
    from hetnav.metrics import path_length_m

    assert path_length_m(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])) == pytest.approx(6.0)
    assert path_length_m(np.zeros((1, 2))) == 0.0


def test_clearance_perception_gap_and_obstacle_error():
    from hetnav.metrics import clearance_stats, obstacle_localization_error, perception_gap

    assert clearance_stats(np.array([0.3, 0.1, 0.5])) == pytest.approx((0.1, 0.3))
    assert all(math.isnan(v) for v in clearance_stats(np.zeros(0)))
    # believed 0.4 / 0.2 against true 0.3 / 0.3: off by 0.1 on average, 0.1 too optimistic
    mean_abs, over = perception_gap(np.array([0.4, 0.2]), np.array([0.3, 0.3]))
    assert (mean_abs, over) == pytest.approx((0.1, 0.1))
    assert obstacle_localization_error(2.3, 2.0) == pytest.approx(0.3)
