"""The track filter's update along a viewing ray is the 1-D Kalman update: the posterior
lies between prior and measurement with a variance below both."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hetnav.fusion.ekf import RangeBearingEKF

sigmas = st.floats(0.01, 1.0)
angles = st.floats(-math.pi, math.pi)


@given(
    sp=sigmas,
    sr=sigmas,
    r0=st.floats(1.0, 5.0),
    dz=st.floats(-0.5, 0.5),
    ox=st.floats(-10.0, 10.0),
    oy=st.floats(-10.0, 10.0),
    heading=angles,
    bearing=angles,
)
def test_range_update_lies_between_prior_and_measurement_with_less_variance(
    sp, sr, r0, dz, ox, oy, heading, bearing
):
    """A track ``r0`` along the ray at ``bearing`` from a sensor at ``(ox, oy)`` facing
    ``heading``, uncertain (``sp``) only along that ray, measured ``dz`` further (``sr``):
    ``K = P / (P + R)``, the range moves by ``K dz`` and its variance is ``(1 - K) P``."""
    origin = np.array([ox, oy])
    u = np.array([math.cos(heading + bearing), math.sin(heading + bearing)])  # the ray
    n = np.array([-u[1], u[0]])
    f = RangeBearingEKF(origin + r0 * u, 1.0)
    f.f.P = sp**2 * np.outer(u, u) + (1e-3 * r0) ** 2 * np.outer(n, n)
    f.update(np.array([r0 + dz, bearing]), np.diag([sr**2, 1e-6]), origin, heading)
    r_post = float((f.xy - origin) @ u)
    var_post = float(u @ f.P @ u)
    K = sp**2 / (sp**2 + sr**2)
    assert r_post == pytest.approx(r0 + K * dz, abs=1e-9)
    assert var_post == pytest.approx((1 - K) * sp**2, rel=1e-6)
    lo, hi = sorted((r0, r0 + dz))
    assert lo - 1e-9 <= r_post <= hi + 1e-9
    assert var_post <= min(sp**2, sr**2) * (1 + 1e-9)
    assert abs(float((f.xy - origin) @ n)) < 1e-9  # nothing moved across the ray
