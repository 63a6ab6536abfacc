import math

import numpy as np
import pytest

from hetnav.config import OdometryNoiseConfig
from hetnav.sim.robot import integrate_unicycle, odometry_increment, sample_odometry
from hetnav.types import Pose2D


def test_unicycle_arc_is_exact():
    # a quarter circle of radius 1
    p = integrate_unicycle(Pose2D(0, 0, 0), v=math.pi / 2, w=math.pi / 2, dt=1.0)
    assert (p.x, p.y, p.theta) == pytest.approx((1.0, 1.0, math.pi / 2))
    q = integrate_unicycle(Pose2D(1, 2, math.pi), v=0.5, w=0.0, dt=2.0)
    assert (q.x, q.y) == pytest.approx((0.0, 2.0))


def test_odometry_increment_forward_turn_and_reverse():
    assert odometry_increment(Pose2D(0, 0, 0), Pose2D(1, 0, 0)) == pytest.approx((0, 1, 0))
    r1, t, r2 = odometry_increment(Pose2D(0, 0, 0), Pose2D(0, 0, 1.0))
    assert (r1, t, r2) == pytest.approx((0, 0, 1.0))
    r1, t, r2 = odometry_increment(Pose2D(0, 0, 0), Pose2D(-0.5, 0, 0))
    assert (r1, t, r2) == pytest.approx((0, -0.5, 0), abs=1e-12)


def test_noise_free_odometry_reproduces_the_motion():
    a, b = Pose2D(1, 1, 0.3), Pose2D(1.4, 1.2, 0.5)
    out = sample_odometry(Pose2D(0, 0, 0.3), a, b, OdometryNoiseConfig(), None)
    # same increment in the odometry frame (here aligned with the world frame but shifted)
    assert (out.x, out.y, out.theta) == pytest.approx((0.4, 0.2, 0.5))


def test_odometry_noise_matches_the_analytic_model():
    """Sample mean and spread of one increment against the four-parameter model.

    With rot1 = 0 and rot2 = 0 the only noise sources are alpha2 on the rotations and alpha3
    on the translation: sigma_trans = sqrt(alpha3) * trans, sigma_rot = sqrt(alpha2) * trans.
    Tolerance: 5 % on the spread and 3 standard errors on the mean (20 000 samples, seed 0).
    """
    noise = OdometryNoiseConfig(alpha1=0.1, alpha2=0.02, alpha3=0.05, alpha4=0.0)
    rng = np.random.default_rng(0)
    a, b = Pose2D(0, 0, 0), Pose2D(0.5, 0, 0)
    out = np.array(
        [sample_odometry(Pose2D(0, 0, 0), a, b, noise, rng).as_array() for _ in range(20000)]
    )
    trans = np.hypot(out[:, 0], out[:, 1])
    th = out[:, 2]
    s_t = math.sqrt(noise.alpha3) * 0.5
    s_r = math.sqrt(noise.alpha2) * 0.5
    assert trans.mean() == pytest.approx(0.5, abs=3 * s_t / math.sqrt(len(out)) + 1e-3)
    assert trans.std() == pytest.approx(s_t, rel=0.05)
    # final heading = rot1 + rot2, both independent with sigma s_r
    assert th.std() == pytest.approx(math.sqrt(2) * s_r, rel=0.05)
    assert abs(th.mean()) < 3 * math.sqrt(2) * s_r / math.sqrt(len(out))
