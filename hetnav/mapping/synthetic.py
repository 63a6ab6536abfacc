"""Exact 2D laser scans of line-segment worlds, for tests and benchmarks of the mapping code.

No physics engine: a world is a set of segments ``(S, 4)`` as ``[x0, y0, x1, y1]`` [m] and a
beam's range is its distance to the nearest segment it crosses (``inf`` when none is within
``range_max``). :func:`drive` records scans and noisy wheel odometry along a given trajectory,
which gives SLAM tests a ground truth without PyBullet.
"""

from __future__ import annotations

import numpy as np

from hetnav.config import OdometryNoiseConfig
from hetnav.geometry import se2_between, se2_compose
from hetnav.mapping.logs import ScanLog
from hetnav.types import LaserScan, wrap_angle

__all__ = ["box_segments", "cast", "drive", "noisy_odometry", "room_segments", "scan_at"]


def box_segments(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The four sides ``(4, 4)`` of the axis-aligned rectangle ``[x0, x1] x [y0, y1]``."""
    return np.array(
        [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=np.float64
    )


def room_segments(width_m: float, height_m: float, *, boxes: tuple = ()) -> np.ndarray:
    """A ``width_m x height_m`` room with its lower-left corner at the origin, plus boxes
    ``(x0, y0, x1, y1)`` inside it. Returns ``(S, 4)`` segments."""
    parts = [box_segments(0.0, 0.0, width_m, height_m)]
    parts += [box_segments(*b) for b in boxes]
    return np.concatenate(parts, axis=0)


def cast(
    segments: np.ndarray, origin: np.ndarray, angles: np.ndarray, range_max: float
) -> np.ndarray:
    """Ranges ``(B,) float64`` [m] from ``origin (2,)`` along world ``angles (B,)`` [rad] to the
    nearest of ``segments (S, 4)``; ``inf`` where nothing is within ``range_max``."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    o = np.asarray(origin, dtype=np.float64).reshape(2)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    if len(seg) == 0:  # nothing to hit
        return np.full(angles.shape, np.inf)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (B, 2)
    p = seg[:, :2] - o  # (S, 2)
    e = seg[:, 2:] - seg[:, :2]  # (S, 2)
    # solve o + t d = a + u e  ->  t = cross(p, e) / cross(d, e), u = cross(p, d) / cross(d, e)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, S)
    t_num = p[None, :, 0] * e[None, :, 1] - p[None, :, 1] * e[None, :, 0]
    u_num = p[None, :, 0] * d[:, None, 1] - p[None, :, 1] * d[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = t_num / den
        u = u_num / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    r = np.where(ok, t, np.inf).min(axis=1)
    r[r > range_max] = np.inf
    return r


def scan_at(
    segments: np.ndarray,
    pose: np.ndarray,
    *,
    beams: int = 360,
    fov_rad: float = 2.0 * np.pi,
    range_min: float = 0.12,
    range_max: float = 12.0,
    sigma_m: float = 0.0,
    rng: np.random.Generator | None = None,
    stamp: float = 0.0,
) -> LaserScan:
    """The scan ``segments`` give a LiDAR at ``pose (3,)``; Gaussian range noise ``sigma_m``
    needs ``rng``. A full circle starts at ``-pi``; a partial FOV is centred ahead."""
    full = fov_rad >= 2.0 * np.pi - 1e-12
    inc = fov_rad / (beams if full else max(beams - 1, 1))
    a_min = -np.pi if full else -fov_rad / 2.0
    local = a_min + inc * np.arange(beams)
    pose = np.asarray(pose, dtype=np.float64)
    r = cast(segments, pose[:2], local + pose[2], range_max)
    if sigma_m > 0:
        if rng is None:
            raise ValueError("range noise needs an rng")
        r = r + rng.normal(0.0, sigma_m, size=r.shape)
        r[r >= range_max] = np.inf
    r[r < range_min] = np.inf
    return LaserScan(r.astype(np.float32), a_min, inc, range_min, range_max, stamp=stamp)


def noisy_odometry(
    poses: np.ndarray, noise: OdometryNoiseConfig, rng: np.random.Generator
) -> np.ndarray:
    """Wheel odometry ``(N, 3)`` for true ``poses (N, 3)``: each increment (rot1, trans, rot2)
    is perturbed by the four-parameter odometry model and integrated from ``poses[0]``."""
    poses = np.asarray(poses, dtype=np.float64)
    out = np.empty_like(poses)
    out[0] = poses[0]
    a1, a2, a3, a4 = noise.alpha1, noise.alpha2, noise.alpha3, noise.alpha4
    for i in range(1, len(poses)):
        d = se2_between(poses[i - 1], poses[i])
        trans = float(np.hypot(d[0], d[1]))
        rot1 = float(np.arctan2(d[1], d[0])) if trans > 1e-6 else 0.0
        rot2 = float(wrap_angle(d[2] - rot1))
        s_r1 = np.sqrt(a1 * rot1**2 + a2 * trans**2)
        s_t = np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
        s_r2 = np.sqrt(a1 * rot2**2 + a2 * trans**2)
        r1 = rot1 + rng.normal(0.0, s_r1)
        t = trans + rng.normal(0.0, s_t)
        r2 = rot2 + rng.normal(0.0, s_r2)
        inc = np.array([t * np.cos(r1), t * np.sin(r1), r1 + r2])
        out[i] = se2_compose(out[i - 1], inc)
    return out


def drive(
    segments: np.ndarray,
    poses: np.ndarray,
    rng: np.random.Generator,
    *,
    noise: OdometryNoiseConfig | None = None,
    dt_s: float = 0.1,
    **scan_kwargs: float,
) -> ScanLog:
    """Record a :class:`ScanLog` along the true ``poses (N, 3)``: exact scans plus
    ``scan_kwargs`` noise (see :func:`scan_at`) and noisy odometry (``noise``)."""
    noise = noise if noise is not None else OdometryNoiseConfig()
    odom = noisy_odometry(poses, noise, rng)
    scans = [
        scan_at(segments, p, rng=rng, stamp=i * dt_s, **scan_kwargs) for i, p in enumerate(poses)
    ]
    first = scans[0]
    return ScanLog(
        stamps=np.arange(len(poses)) * dt_s,
        odometry=odom,
        ranges=np.stack([s.ranges for s in scans]),
        angle_min=first.angle_min,
        angle_increment=first.angle_increment,
        range_min=first.range_min,
        range_max=first.range_max,
        source="synthetic",
    )
