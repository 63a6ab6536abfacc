"""Heterogeneous fusion of camera and LiDAR: measurements, EKF tracks, competitive and
complementary fusion (the paper's Sect. 2.2)."""

from hetnav.fusion.fuser import FusedTrack, FusionFrame, HeterogeneousFusion
from hetnav.fusion.measurements import CameraObject, StaticMapFilter, camera_objects

__all__ = [
    "CameraObject",
    "FusedTrack",
    "FusionFrame",
    "HeterogeneousFusion",
    "StaticMapFilter",
    "camera_objects",
]
