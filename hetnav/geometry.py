"""Pure functions on plain arrays: SE(2), SE(3), camera projection (paper Eq. 5) and
back-projection (paper Eq. 6).

Poses in SE(2) are ``(..., 3)`` arrays ``[x, y, theta]``; 3D transforms are ``(4, 4)`` float64
arrays named ``T_parent_child`` (a point in the child frame maps to the parent frame as
``T_parent_child @ [p, 1]``).
"""

from __future__ import annotations

import numpy as np

from hetnav.types import CameraIntrinsics, wrap_angle

__all__ = [
    "R_BODY_OPTICAL",
    "back_project",
    "back_project_image",
    "invert_transform",
    "make_transform",
    "pose2d_to_transform",
    "project",
    "rot_x",
    "rot_y",
    "rot_z",
    "se2_between",
    "se2_compose",
    "se2_inverse",
    "se2_transform_points",
    "transform_points",
    "wrap_angle",
]

#: Rotation taking camera-optical coordinates (z forward, x right, y down) to a REP-103 body
#: frame (x forward, y left, z up): optical z -> body x, optical x -> body -y, optical y ->
#: body -z.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


# -- SE(2) --------------------------------------------------------------------------------
def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (+) b``: pose ``b`` expressed in frame ``a``, mapped to ``a``'s parent.

    a, b : (..., 3) ndarray of float64, broadcastable
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape == (3,) and b.shape == (3,):  # one pose: the same arithmetic on scalars
        c, s = np.cos(a[2]), np.sin(a[2])
        x = a[0] + c * b[0] - s * b[1]
        y = a[1] + s * b[0] + c * b[1]
        return np.array([x, y, wrap_angle(a[2] + b[2])])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def se2_inverse(a: np.ndarray) -> np.ndarray:
    """Inverse pose: ``se2_compose(a, se2_inverse(a)) == 0``."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape == (3,):
        c, s = np.cos(a[2]), np.sin(a[2])
        return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def se2_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (-) ... = a^-1 (+) b``: pose ``b`` expressed in the frame of pose ``a``."""
    return se2_compose(se2_inverse(a), b)


def se2_transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map points ``(N, 2)`` from the frame of ``pose (3,)`` to its parent frame."""
    pose = np.asarray(pose, dtype=np.float64)
    pts = np.asarray(pts, dtype=np.float64)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    return pts @ R.T + pose[:2]


# -- SE(3) --------------------------------------------------------------------------------
def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(4, 4)`` transform from a rotation ``(3, 3)`` and a translation ``(3,)``."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid ``(4, 4)`` transform (no general matrix inverse)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    return make_transform(R.T, -R.T @ T[:3, 3])


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply ``T (4, 4)`` to points ``(N, 3)``; returns float64 ``(N, 3)``."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T, dtype=np.float64)
    return pts @ T[:3, :3].T + T[:3, 3]


def pose2d_to_transform(pose: np.ndarray, z: float = 0.0) -> np.ndarray:
    """Planar pose ``(3,)`` -> ``(4, 4)`` transform (rotation about z, height ``z``)."""
    pose = np.asarray(pose, dtype=np.float64)
    return make_transform(rot_z(pose[2]), [pose[0], pose[1], z])


# -- camera (paper Eq. 5, 6) --------------------------------------------------------------
def project(points_optical: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Paper Eq. 5: optical-frame points ``(N, 3)`` -> pixels ``(N, 2)`` as ``(u, v)``.

    ``u = f_u x / z + u_c``, ``v = f_v y / z + v_c``. Points with ``z <= 0`` give ``nan``.
    """
    p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * p[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * p[:, 1] / z + intrinsics.cy
    bad = ~(z > 0)
    u[bad] = np.nan
    v[bad] = np.nan
    return np.stack([u, v], axis=-1)


def back_project(uv: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Paper Eq. 6: pixels ``(N, 2)`` with depths ``(N,)`` [m] -> optical points ``(N, 3)``.

    ``x = (u - u_c) z / f_u``, ``y = (v - v_c) z / f_v``.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(depth, dtype=np.float64).reshape(-1)
    x = (uv[:, 0] - intrinsics.cx) * z / intrinsics.fx
    y = (uv[:, 1] - intrinsics.cy) * z / intrinsics.fy
    return np.stack([x, y, z], axis=-1)


def back_project_image(
    depth: np.ndarray, intrinsics: CameraIntrinsics, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project every pixel of ``depth (H, W)`` with ``depth > 0`` (and ``mask``).

    Returns ``(points (N, 3) float64 optical frame, pixels (N, 2) int64 as (u, v))``.
    """
    d = np.asarray(depth)
    sel = d > 0
    if mask is not None:
        sel &= np.asarray(mask, dtype=bool)
    v, u = np.nonzero(sel)
    uv = np.stack([u, v], axis=-1)
    return back_project(uv, d[v, u], intrinsics), uv
