"""AMCL on real data: the Intel Research Lab scan set (``shared/data/slam/intel``, see its
``SOURCES.md``).

The map is built from GMapping's poses: every one of the 910 scans ray cast
(:func:`hetnav.mapping.raycast.integrate_scan`) at the pose GMapping estimated for it. AMCL
starts about GMapping's first pose and is fed the real scans with the raw wheel-odometry
poses (so the increments between consecutive raw poses), updating at every scan (the scans
already sit at GMapping's update points, about 0.67 m or 0.4 rad apart). Its estimate after
each scan is compared with GMapping's pose of that scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hetnav.config import AmclConfig, InverseSensorModelConfig
from hetnav.localization.amcl import Amcl
from hetnav.mapping.logs import ScanLog, read_intel_json
from hetnav.mapping.raycast import integrate_scan
from hetnav.metrics import pose_errors
from hetnav.types import OccupancyGrid, Pose2D

__all__ = [
    "INTEL_AMCL_CONFIG",
    "IntelRun",
    "default_intel_dir",
    "map_from_poses",
    "run_intel",
]

RAW_FILE = "intel_gfs.raw_odometry.json"
GMAPPING_FILE = "intel_corrected_log.gmapping_poses.json"

#: the configuration of the Intel run: nav2's defaults, an update at every scan, and more
#: particles (the odometry increments between scans are long: median 0.67 m, up to 1.2 m)
INTEL_AMCL_CONFIG = AmclConfig(
    update_min_d=0.0, update_min_a=0.0, min_particles=2000, max_particles=5000
)

#: initial Gaussian about GMapping's first pose: 5 cm and 2 deg
_INITIAL_STD = (0.05, math.radians(2.0))


def default_intel_dir() -> Path:
    """``<repo>/../shared/data/slam/intel`` of a source checkout."""
    return Path(__file__).resolve().parents[2].parent / "shared" / "data" / "slam" / "intel"


def map_from_poses(
    log: ScanLog,
    poses: np.ndarray,
    *,
    resolution_m: float = 0.05,
    model: InverseSensorModelConfig | None = None,
) -> OccupancyGrid:
    """Occupancy grid of every scan of ``log`` ray cast at ``poses (N, 3)``.

    The grid covers the poses grown by the model's reach (``max(max_range_m,
    no_return_clear_m)``), so no beam the model integrates falls off it.
    """
    m = model if model is not None else InverseSensorModelConfig()
    p = np.asarray(poses, dtype=np.float64)
    reach = max(m.max_range_m, m.no_return_clear_m) + resolution_m
    lo = np.floor((p[:, :2].min(axis=0) - reach) / resolution_m) * resolution_m
    size = np.ceil((p[:, :2].max(axis=0) + reach - lo) / resolution_m).astype(int)
    grid = OccupancyGrid(
        np.zeros((int(size[1]), int(size[0])), dtype=np.float32),
        resolution_m,
        Pose2D(float(lo[0]), float(lo[1])),
    )
    for i in range(len(log)):
        integrate_scan(grid, log.scan(i), p[i], m)
    return grid


@dataclass(frozen=True)
class IntelRun:
    """One AMCL run over the Intel scans.

    estimate, reference : (N, 3) AMCL's poses and GMapping's
    xy_error_m, yaw_error_rad : (N,) their differences
    n_particles : (N,) particle count after each scan
    """

    estimate: np.ndarray
    reference: np.ndarray
    xy_error_m: np.ndarray
    yaw_error_rad: np.ndarray
    n_particles: np.ndarray

    @property
    def mean_error_m(self) -> float:
        return float(self.xy_error_m.mean())


def load_intel(data_dir: str | Path | None = None) -> tuple[ScanLog, ScanLog]:
    """``(raw, gmapping)`` scan logs: the same scans, raw odometry and GMapping's poses."""
    d = Path(data_dir) if data_dir is not None else default_intel_dir()
    return read_intel_json(d / RAW_FILE), read_intel_json(d / GMAPPING_FILE)


def run_intel(
    raw: ScanLog,
    gmapping: ScanLog,
    grid: OccupancyGrid,
    config: AmclConfig = INTEL_AMCL_CONFIG,
    *,
    rng: np.random.Generator,
    n_scans: int | None = None,
) -> IntelRun:
    """AMCL over the first ``n_scans`` scans (default all) of ``raw`` on ``grid``, against
    GMapping's poses."""
    n = len(raw) if n_scans is None else min(int(n_scans), len(raw))
    ref = gmapping.odometry[:n]
    amcl = Amcl(grid, config, rng=rng)
    sx, sy = _INITIAL_STD
    amcl.initialize(Pose2D.from_array(ref[0]), np.diag([sx * sx, sx * sx, sy * sy]))
    est = np.empty((n, 3))
    count = np.empty(n, dtype=np.int64)
    for i in range(n):
        amcl.update(Pose2D.from_array(raw.odometry[i]), raw.scan(i))
        est[i] = amcl.estimate().pose.as_array()
        count[i] = amcl.n_particles
    exy, eyaw = pose_errors(est, ref)
    return IntelRun(est, ref, exy, eyaw, count)
