"""Free-space carving of camera clouds by the scan (hetnav.fusion.fuser.carve_free_space)."""

from __future__ import annotations

import math

import numpy as np

from hetnav.fusion.fuser import carve_free_space
from hetnav.types import LaserScan


def _scan(range_m: float) -> LaserScan:
    n = 360
    return LaserScan(np.full(n, range_m, np.float32), -math.pi, 2 * math.pi / n, 0.12, 12.0)


def test_points_in_front_of_the_return_in_the_plane_are_dropped():
    scan = _scan(3.0)
    cloud = np.array(
        [
            [2.0, 0.0, 0.30],  # in the plane, 1 m in front of the wall: the beam crossed it
            [2.95, 0.0, 0.30],  # within the margin of the return: kept
            [3.2, 0.0, 0.30],  # behind the return: kept (the LiDAR cannot see there)
            [2.0, 0.0, 0.50],  # above the ROI: the LiDAR says nothing
            [2.0, 0.0, 0.05],  # below it
        ]
    )
    out = carve_free_space(cloud, scan, np.zeros(2), 0.0, 0.30, 0.12, 0.10)
    assert out.tolist() == cloud[1:].tolist()


def test_beams_without_a_return_carve_nothing():
    scan = _scan(float("inf"))
    cloud = np.array([[2.0, 0.5, 0.30], [1.0, -0.5, 0.25]])
    out = carve_free_space(cloud, scan, np.zeros(2), 0.3, 0.30, 0.12, 0.10)
    assert np.array_equal(out, cloud)
    assert carve_free_space(np.zeros((0, 3)), scan, np.zeros(2), 0.0, 0.3, 0.12, 0.1).shape == (
        0,
        3,
    )
