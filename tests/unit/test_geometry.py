import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hetnav.config import CameraConfig
from hetnav.geometry import (
    invert_transform,
    project,
    se2_between,
    se2_compose,
    se2_inverse,
    transform_points,
)
from hetnav.types import CameraIntrinsics, Pose2D, wrap_angle

finite = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)


def test_wrap_angle_range_and_scalar_type():
    a = wrap_angle(np.array([-math.pi, math.pi, 3 * math.pi, 0.1]))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    assert isinstance(wrap_angle(7.0), float)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)


@given(st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([math.pi, -math.pi, -0.0, 0.0]))
def test_wrap_angle_of_a_float_is_the_array_path_to_the_bit(theta):
    """Scalars take Python's float ``%``, arrays numpy's ``np.mod``: one result either way."""
    a = wrap_angle(theta)
    b = float(wrap_angle(np.array([theta]))[0])
    assert a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    assert wrap_angle(np.float64(theta)) == a and isinstance(wrap_angle(np.float64(theta)), float)


@given(finite, finite, angle, finite, finite, angle)
def test_se2_compose_inverse_roundtrip(x1, y1, t1, x2, y2, t2):
    a = np.array([x1, y1, t1])
    b = np.array([x2, y2, t2])
    c = se2_compose(a, b)
    back = se2_between(a, c)
    assert np.allclose(back[:2], b[:2], atol=1e-7)
    assert abs(wrap_angle(back[2] - b[2])) < 1e-9
    ident = se2_compose(a, se2_inverse(a))
    assert np.allclose(ident, 0.0, atol=1e-7)


def test_se2_compose_known_value():
    a = np.array([1.0, 2.0, math.pi / 2])
    b = np.array([1.0, 0.0, 0.0])
    assert np.allclose(se2_compose(a, b), [1.0, 3.0, math.pi / 2])


def test_pose2d_wraps_and_rejects_nan():
    assert Pose2D(0, 0, 3 * math.pi).theta == pytest.approx(-math.pi)
    with pytest.raises(ValueError, match="Pose2D.x"):
        Pose2D(float("nan"), 0, 0)


def test_intrinsics_from_fov():
    K = CameraIntrinsics.from_fov(512, 256, 90.0)
    assert K.fx == pytest.approx(256.0)
    assert K.cx == pytest.approx(255.5) and K.cy == pytest.approx(127.5)
    assert math.degrees(K.hfov) == pytest.approx(90.0)
    assert project(np.array([[0.0, 0.0, -1.0]]), K).tolist() != [[0.0, 0.0]]
    assert np.isnan(project(np.array([[0.0, 0.0, -1.0]]), K)).all()


def test_camera_extrinsics_optical_axes():
    T = CameraConfig().T_base_camera
    # optical z (forward) is base x, optical x (right) is base -y, optical y (down) base -z
    assert np.allclose(T[:3, 2], [1, 0, 0])
    assert np.allclose(T[:3, 0], [0, -1, 0])
    assert np.allclose(T[:3, 1], [0, 0, -1])
    assert np.allclose(transform_points(invert_transform(T), T[:3, 3][None]), 0.0)
