"""Odometry motion model: the differential model of Probabilistic Robotics (Thrun et al.,
Table 5.6, ``sample_motion_model_odometry``), as amcl's ``diff`` model.

An odometry increment from pose ``a`` to ``b`` is read as ``(rot1, trans, rot2)`` by
:func:`hetnav.sim.robot.odometry_increment` (a turn, a straight move, a turn; reversing reads
as a negative translation). Each particle moves by that increment perturbed with zero-mean
Gaussians of standard deviations

* ``sigma_rot1 = sqrt(alpha1 rot1^2 + alpha2 trans^2)``
* ``sigma_trans = sqrt(alpha3 trans^2 + alpha4 (rot1^2 + rot2^2))``
* ``sigma_rot2 = sqrt(alpha1 rot2^2 + alpha2 trans^2)``

where, as in amcl, the rotations entering the noise are taken modulo a half-turn
(``min(|rot|, |pi - |rot||)``) so that driving backwards does not count as a large rotation.
"""

from __future__ import annotations

import math

import numpy as np

from hetnav.sim.robot import odometry_increment
from hetnav.types import Pose2D, wrap_angle

__all__ = ["diff_motion_sigmas", "sample_diff_motion"]


def _half_turn(rot: float) -> float:
    """``min(|rot|, |pi - |rot||)`` for ``rot`` in ``[-pi, pi)`` [rad]."""
    r = abs(rot)
    return min(r, abs(math.pi - r))


def diff_motion_sigmas(
    rot1: float, trans: float, rot2: float, alphas: tuple[float, float, float, float]
) -> tuple[float, float, float]:
    """Standard deviations ``(sigma_rot1 [rad], sigma_trans [m], sigma_rot2 [rad])`` of one
    increment ``(rot1 [rad], trans [m], rot2 [rad])`` under ``alphas = (alpha1..alpha4)``."""
    a1, a2, a3, a4 = alphas
    r1 = _half_turn(rot1)
    r2 = _half_turn(rot2)
    t2 = trans * trans
    return (
        math.sqrt(a1 * r1 * r1 + a2 * t2),
        math.sqrt(a3 * t2 + a4 * (r1 * r1 + r2 * r2)),
        math.sqrt(a1 * r2 * r2 + a2 * t2),
    )


def sample_diff_motion(
    particles: np.ndarray,
    odom_a: Pose2D,
    odom_b: Pose2D,
    alphas: tuple[float, float, float, float],
    rng: np.random.Generator,
) -> np.ndarray:
    """Move every particle by the odometry increment ``odom_a -> odom_b``, with noise.

    Parameters
    ----------
    particles : (N, 3) ndarray of float64
        Poses ``[x, y, theta]`` [m, m, rad]; not modified.
    odom_a, odom_b : Pose2D
        Odometry poses before and after the motion (odometry frame).
    alphas : (alpha1, alpha2, alpha3, alpha4)
        Noise coefficients (see the module docstring).
    rng : numpy.random.Generator
        Draws ``(N, 3)`` standard normals: columns rot1, trans, rot2.

    Returns
    -------
    (N, 3) ndarray of float64
        The moved particles, theta wrapped to ``[-pi, pi)``.
    """
    p = np.asarray(particles, dtype=np.float64)
    rot1, trans, rot2 = odometry_increment(odom_a, odom_b)
    s1, st, s2 = diff_motion_sigmas(rot1, trans, rot2, alphas)
    n = rng.standard_normal((p.shape[0], 3))
    r1 = rot1 + s1 * n[:, 0]
    tr = trans + st * n[:, 1]
    r2 = rot2 + s2 * n[:, 2]
    heading = p[:, 2] + r1
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] + tr * np.cos(heading)
    out[:, 1] = p[:, 1] + tr * np.sin(heading)
    out[:, 2] = wrap_angle(heading + r2)
    return out
