"""Every metric hetnav reports, each defined once here with its formula.

Pose errors
-----------
For an estimate ``(x, y, theta)`` of a true pose ``(x*, y*, theta*)``:

* position error ``e_xy = sqrt((x - x*)^2 + (y - y*)^2)`` [m];
* yaw error ``e_yaw = wrap(theta - theta*)`` in ``[-pi, pi)`` [rad].

Root-mean-square error over ``K`` samples: ``RMSE = sqrt(sum(e_k^2) / K)``.

Rates
-----
A success rate ``k / n`` is reported with its Wilson score interval
(Wilson, "Probable inference, the law of succession, and statistical inference", JASA 22,
1927): with ``p = k / n`` and ``z`` the standard normal quantile of the confidence level
(1.959964 for 95 %),

``centre = (p + z^2 / (2 n)) / (1 + z^2 / n)``,
``half = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / (4 n^2))``,

the interval is ``[centre - half, centre + half]``. Unlike the normal approximation it stays
inside ``[0, 1]`` and is not empty at ``k = 0`` or ``k = n``.
"""

from __future__ import annotations

import math

import numpy as np

from hetnav.types import wrap_angle

__all__ = ["WILSON_Z95", "pose_errors", "rmse", "wilson_interval"]

#: the standard normal quantile 0.975, for two-sided 95 % intervals
WILSON_Z95 = 1.959963984540054


def pose_errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and yaw errors of pose estimates.

    estimate, truth : (..., 3) array_like of ``[x, y, theta]`` [m, m, rad]

    Returns
    -------
    e_xy : (...) ndarray of float64, Euclidean position error [m]
    e_yaw : (...) ndarray of float64, wrapped yaw error ``estimate - truth`` [rad]
    """
    e = np.asarray(estimate, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    e_xy = np.hypot(e[..., 0] - t[..., 0], e[..., 1] - t[..., 1])
    e_yaw = np.asarray(wrap_angle(e[..., 2] - t[..., 2]), dtype=np.float64)
    return e_xy, e_yaw


def rmse(errors: np.ndarray) -> float:
    """Root-mean-square of ``errors (...)``: ``sqrt(mean(e^2))``; ``nan`` when empty."""
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    if e.size == 0:
        return math.nan
    return float(math.sqrt(float(np.mean(e * e))))


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a success rate ``successes / trials``
    (formula in the module docstring); ``(0, 1)`` for zero trials."""
    k, n = int(successes), int(trials)
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= successes <= trials, got {k} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)
