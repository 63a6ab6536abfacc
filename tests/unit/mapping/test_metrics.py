"""SLAM metrics: Kuemmerle relations (hand-checked and on the Intel set), ATE, cell agreement."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hetnav.geometry import se2_between, se2_compose
from hetnav.mapping.logs import Relation, read_relations, read_trajectory
from hetnav.mapping.metrics import ate_rmse, cell_agreement, relation_errors
from hetnav.types import OccupancyGrid, Pose2D


def test_a_hand_checked_relation() -> None:
    stamps = np.array([10.0, 11.0, 12.0])
    poses = np.array([[1.0, 2.0, math.pi / 2], [1.0, 3.0, math.pi / 2 + 0.1], [5.0, 5.0, 0.0]])
    rels = [
        # the estimate says: 1 m ahead, 0 m left, turned 0.1 rad; the truth: 0.9, 0.05, 0.08
        Relation(10.0, 11.0, (0.9, 0.05, 0.08)),
        Relation(10.0, 99.0, (0.0, 0.0, 0.0)),  # an end not in the estimate: not used
        Relation(11.0, 12.0, tuple(se2_between(poses[1], poses[2]))),  # exactly right
    ]
    e = relation_errors(stamps, poses, rels)
    np.testing.assert_array_equal(e.used, [0, 2])
    # |e_xy| = |(1, 0) - (0.9, 0.05)| = sqrt(0.01 + 0.0025); |e_theta| = 0.1 - 0.08
    np.testing.assert_allclose(e.trans_m, [math.sqrt(0.0125), 0.0], atol=1e-12)
    np.testing.assert_allclose(e.rot_rad, [0.02, 0.0], atol=1e-12)
    s = e.summary()
    assert s["relations"] == 2
    assert s["trans_mean_m"] == pytest.approx(math.sqrt(0.0125) / 2)
    assert s["trans_std_m"] == pytest.approx(math.sqrt(0.0125) / 2)  # population std
    assert s["rot_mean_deg"] == pytest.approx(math.degrees(0.01))


def test_relations_do_not_depend_on_the_map_frame() -> None:
    rng = np.random.default_rng(0)
    poses = np.cumsum(rng.normal(0, 0.3, size=(50, 3)), axis=0)
    stamps = np.arange(50.0)
    rels = [Relation(float(i), float(i + 3), (0.1, 0.0, 0.01)) for i in range(40)]
    moved = se2_compose(np.array([3.0, -7.0, 1.2]), poses)
    a = relation_errors(stamps, poses, rels).summary()
    b = relation_errors(stamps, moved, rels).summary()
    for k in a:
        assert a[k] == pytest.approx(b[k])


def test_no_relation_matched_gives_nan() -> None:
    s = relation_errors(np.array([1.0]), np.zeros((1, 3)), [Relation(5, 6, (0, 0, 0))]).summary()
    assert s["relations"] == 0 and math.isnan(s["trans_mean_m"])


def test_gmapping_and_odometry_scores_on_the_intel_relations(intel_dir: Path) -> None:
    rels = read_relations(intel_dir / "intel.relations")
    s, p = read_trajectory(intel_dir / "intel_corrected_log.gmapping_poses.json")
    gm = relation_errors(s, p, rels).summary()
    # SOURCES.md: GMapping 0.036 +- 0.027 m and 0.42 +- 0.46 deg on the 90 relations
    assert gm["relations"] == 90
    assert gm["trans_mean_m"] == pytest.approx(0.036, abs=5e-4)
    assert gm["trans_std_m"] == pytest.approx(0.027, abs=5e-4)
    assert gm["rot_mean_deg"] == pytest.approx(0.42, abs=5e-3)
    assert gm["rot_std_deg"] == pytest.approx(0.46, abs=5e-3)
    s, p = read_trajectory(intel_dir / "intel_gfs.raw_odometry.json")
    odo = relation_errors(s, p, rels).summary()
    assert odo["trans_mean_m"] == pytest.approx(3.3, abs=0.05)
    assert odo["trans_std_m"] == pytest.approx(7.4, abs=0.05)


def test_ate_aligns_a_rigidly_moved_trajectory() -> None:
    rng = np.random.default_rng(1)
    truth = np.cumsum(rng.normal(0, 0.2, size=(100, 3)), axis=0)
    moved = se2_compose(np.array([1.0, 2.0, 0.7]), truth)
    assert ate_rmse(moved, truth) == pytest.approx(0.0, abs=1e-9)
    assert ate_rmse(moved, truth, align=False) > 1.0
    noisy = truth.copy()
    noisy[:, :2] += rng.normal(0, 0.05, size=(100, 2))
    # 0.05 m per axis is 0.05 sqrt(2) m in the plane (a little less after alignment)
    assert ate_rmse(noisy, truth) == pytest.approx(0.05 * math.sqrt(2.0), rel=0.2)
    with pytest.raises(ValueError):
        ate_rmse(truth[:5], truth)


def test_cell_agreement_across_resolutions() -> None:
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, :] = True
    truth = OccupancyGrid.from_occupancy(occ, 0.1, Pose2D(0.0, 0.0))
    # the same map at half the cell size, a third unknown, two cells wrong
    fine = np.repeat(np.repeat(occ, 2, axis=0), 2, axis=1)
    known = np.ones_like(fine)
    known[:, :13] = False
    est = OccupancyGrid.from_occupancy(fine, 0.05, Pose2D(0.0, 0.0), known=known)
    agree, n = cell_agreement(est, truth)
    assert agree == 1.0 and n == 20 * 20 - 20 * 6  # columns 0-5 hold unknown centres
    est.log_odds[1, 39] = 4.0  # cell (19, 0) of the truth is now occupied in the estimate
    est.log_odds[3, 37] = 4.0  # (18, 1)
    agree, n = cell_agreement(est, truth)
    assert agree == pytest.approx(1.0 - 2.0 / n)
    empty = OccupancyGrid(np.zeros((4, 4), dtype=np.float32), 0.1, Pose2D(50.0, 50.0))
    agree, n = cell_agreement(empty, truth)
    assert n == 0 and math.isnan(agree)
