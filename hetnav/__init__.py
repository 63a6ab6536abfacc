"""hetnav: a closed-loop navigation test suite for a robot fusing a 2D LiDAR with a camera."""

__version__ = "0.1.0"
