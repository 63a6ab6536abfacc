"""One obstacle track: an extended Kalman filter on the obstacle's world position.

State ``x = [px, py]`` [m] in the world frame (obstacles are static, with a random-walk
process noise so slowly moving ones are followed). Measurements are range and bearing from a
sensor at a known world position and heading:

``h(x) = [|x - o|, atan2(x_y - o_y, x_x - o_x) - heading]``, with Jacobian
``H = [[dx / r, dy / r], [-dy / r^2, dx / r^2]]``.

Built on filterpy's ``ExtendedKalmanFilter`` (``predict`` / ``update(z, HJacobian, Hx, R,
residual=...)``); the bearing residual is wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

__all__ = ["RangeBearingEKF", "range_bearing", "range_bearing_jacobian", "residual_rb"]


def range_bearing(x: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """``(2, 1)`` predicted range and bearing of state ``x (2, 1)``."""
    dx = float(x[0, 0] - origin[0])
    dy = float(x[1, 0] - origin[1])
    b = math.atan2(dy, dx) - heading
    b = (b + math.pi) % (2 * math.pi) - math.pi
    return np.array([[math.hypot(dx, dy)], [b]])


def range_bearing_jacobian(x: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    dx = float(x[0, 0] - origin[0])
    dy = float(x[1, 0] - origin[1])
    r2 = max(dx * dx + dy * dy, 1e-12)
    r = math.sqrt(r2)
    return np.array([[dx / r, dy / r], [-dy / r2, dx / r2]])


def residual_rb(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a - b`` with the bearing difference wrapped."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    d[1] = (d[1] + math.pi) % (2 * math.pi) - math.pi
    return d


class RangeBearingEKF:
    """A 2D position filter updated by range-bearing measurements."""

    def __init__(self, xy: np.ndarray, sigma_m: float) -> None:
        self.f = ExtendedKalmanFilter(dim_x=2, dim_z=2)
        self.f.x = np.asarray(xy, dtype=np.float64).reshape(2, 1).copy()
        self.f.P = np.eye(2) * sigma_m**2
        self.f.F = np.eye(2)
        self.f.Q = np.zeros((2, 2))

    @property
    def xy(self) -> np.ndarray:
        return self.f.x[:, 0].copy()

    @property
    def P(self) -> np.ndarray:
        return self.f.P.copy()

    def predict(self, dt: float, sigma_m_per_s: float) -> None:
        self.f.Q = np.eye(2) * (sigma_m_per_s**2) * max(dt, 0.0)
        self.f.predict()

    def innovation(
        self, z: np.ndarray, R: np.ndarray, origin: np.ndarray, heading: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Innovation ``y (2,)`` and its covariance ``S (2, 2)`` for measurement ``z``."""
        H = range_bearing_jacobian(self.f.x, origin, heading)
        y = residual_rb(np.asarray(z).reshape(2, 1), range_bearing(self.f.x, origin, heading))
        S = H @ self.f.P @ H.T + R
        return y[:, 0], S

    def mahalanobis2(
        self, z: np.ndarray, R: np.ndarray, origin: np.ndarray, heading: float
    ) -> float:
        y, S = self.innovation(z, R, origin, heading)
        return float(y @ np.linalg.solve(S, y))

    def update(self, z: np.ndarray, R: np.ndarray, origin: np.ndarray, heading: float) -> None:
        self.f.update(
            np.asarray(z, dtype=np.float64).reshape(2, 1),
            range_bearing_jacobian,
            range_bearing,
            R=R,
            args=(origin, heading),
            hx_args=(origin, heading),
            residual=residual_rb,
        )
