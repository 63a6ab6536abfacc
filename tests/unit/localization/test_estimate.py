"""Pose estimate: circular mean, covariance, dominant cluster, lost belief."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnav.config import AmclConfig
from hetnav.localization.estimate import cluster_particles, estimate_pose, weighted_pose_stats


def test_circular_mean_across_the_half_turn():
    p = np.array([[0.0, 0.0, math.pi - 0.1], [0.0, 0.0, -math.pi + 0.1]])
    mean, cov = weighted_pose_stats(p, np.ones(2))
    assert abs(abs(mean[2]) - math.pi) < 1e-9
    assert cov[2, 2] == pytest.approx(0.01)


def test_covariance_of_a_gaussian_cloud():
    rng = np.random.default_rng(0)
    true_cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.002], [0.0, 0.002, 0.01]])
    p = rng.multivariate_normal([1.0, 2.0, 3.0], true_cov, size=100_000)
    p[:, 2] = (p[:, 2] + np.pi) % (2 * np.pi) - np.pi  # the cloud straddles the half-turn
    mean, cov = weighted_pose_stats(p, np.full(len(p), 1.0))
    assert mean[:2] == pytest.approx([1.0, 2.0], abs=3e-3)
    assert mean[2] == pytest.approx(3.0, abs=3e-3)
    assert cov == pytest.approx(true_cov, abs=1.5e-3)


def test_the_heavier_of_two_clusters_is_the_estimate():
    rng = np.random.default_rng(1)
    a = rng.normal([1.0, 1.0, 0.0], [0.05, 0.05, 0.02], size=(600, 3))
    b = rng.normal([6.0, 4.0, 2.0], [0.05, 0.05, 0.02], size=(400, 3))
    p = np.concatenate([a, b])
    w = np.concatenate([np.full(600, 0.3 / 600), np.full(400, 0.7 / 400)])
    labels, n = cluster_particles(p, 0.5, math.radians(10))
    assert n == 2 and len(set(labels[:600])) == 1 and labels[0] != labels[-1]
    est = estimate_pose(p, w, AmclConfig())
    assert (est.pose.x, est.pose.y) == pytest.approx((6.0, 4.0), abs=0.02)
    assert est.weight == pytest.approx(0.7)
    assert not est.lost and est.n_clusters == 2


def test_clusters_join_across_the_yaw_wrap():
    p = np.array([[0.1, 0.1, math.pi - 0.01], [0.1, 0.1, -math.pi + 0.01]])
    assert cluster_particles(p, 0.5, math.radians(10))[1] == 1


def test_a_uniform_spread_is_lost():
    rng = np.random.default_rng(2)
    p = np.column_stack(
        [rng.uniform(0, 10, 2000), rng.uniform(0, 10, 2000), rng.uniform(-3, 3, 2000)]
    )
    est = estimate_pose(p, np.full(2000, 1 / 2000), AmclConfig())
    assert est.lost and est.reason
    tight = rng.normal([2.0, 2.0, 0.0], [0.05, 0.05, 0.02], size=(500, 3))
    assert not estimate_pose(tight, np.full(500, 1 / 500), AmclConfig()).lost
