"""Data types passed between hetnav's stages.

Frozen dataclasses with no logic beyond conversions. Conventions (``DESIGN.md``):

* frames follow ROS REP-103 (x forward, y left, z up); the camera optical frame is z forward,
  x right, y down;
* a LiDAR beam with no return is ``inf`` (REP-117);
* 3D transforms are ``(4, 4) float64`` arrays named ``T_parent_child``;
* every sensor product carries ``stamp`` (simulated seconds) and ``frame_id``.

``OccupancyGrid`` holds the only world <-> cell conversion of the code base.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CameraFrame",
    "CameraImage",
    "CameraIntrinsics",
    "Label",
    "LaserScan",
    "ObstacleInstance",
    "Odometry",
    "OccupancyGrid",
    "Path",
    "PointCloud",
    "Pose2D",
    "Roadmap",
    "Segmentation",
    "StereoFrame",
    "wrap_angle",
]


_TWO_PI = 2.0 * math.pi
#: arrays up to this many numbers convert their two axes in one broadcast expression (a few
#: microseconds less per call); longer ones axis by axis (a broadcast over rows of two is the
#: slower loop there). Both give the same numbers to the bit.
_SMALL = 2048


def wrap_angle(theta: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to ``[-pi, pi)`` [rad]. Scalars stay Python floats."""
    if type(theta) is float or type(theta) is int:
        # Python's float % is numpy's np.mod to the bit (fmod, then the divisor's sign)
        return (float(theta) + math.pi) % _TWO_PI - math.pi
    wrapped = np.mod(np.asarray(theta, dtype=np.float64) + np.pi, _TWO_PI) - np.pi
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped


class Label(enum.IntEnum):
    """Semantic classes of camera labels (the paper's road / wall / obstacle)."""

    ROAD = 0
    WALL = 1
    OBSTACLE = 2
    VOID = 255  # nothing rendered there (beyond the far plane, above the walls)


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose: ``x, y`` [m], ``theta`` [rad] wrapped to ``[-pi, pi)``."""

    x: float
    y: float
    theta: float = 0.0

    def __post_init__(self) -> None:
        x, y, theta = float(self.x), float(self.y), float(self.theta)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            for name, value in (("x", x), ("y", y), ("theta", theta)):
                if not math.isfinite(value):
                    raise ValueError(f"Pose2D.{name} must be finite, got {value}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "theta", wrap_angle(theta))

    def as_array(self) -> np.ndarray:
        """``(3,) float64`` array ``[x, y, theta]``."""
        return np.array([self.x, self.y, self.theta], dtype=np.float64)

    @classmethod
    def from_array(cls, a: np.ndarray | list[float] | tuple[float, ...]) -> Pose2D:
        x, y, theta = (float(v) for v in np.asarray(a, dtype=np.float64).reshape(3))
        return cls(x, y, theta)

    def to_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "theta": self.theta}


@dataclass(frozen=True, slots=True)
class LaserScan:
    """A planar laser scan (ROS ``sensor_msgs/LaserScan``).

    ``ranges`` is ``(M,) float32`` [m]; ``inf`` means no return within ``range_max``
    (REP-117). Beam ``i`` points at ``angle_min + i * angle_increment`` [rad] in ``frame_id``.
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamp: float = 0.0
    frame_id: str = "lidar"

    def __post_init__(self) -> None:
        r = np.asarray(self.ranges, dtype=np.float32)
        if r.ndim != 1:
            raise ValueError(f"LaserScan.ranges must be 1-D, got shape {r.shape}")
        r.setflags(write=False)
        object.__setattr__(self, "ranges", r)

    @property
    def angles(self) -> np.ndarray:
        """``(M,) float64`` beam angles [rad]."""
        return self.angle_min + self.angle_increment * np.arange(self.ranges.size)

    def __len__(self) -> int:
        return int(self.ranges.size)


@dataclass(frozen=True, slots=True)
class Odometry:
    """Wheel odometry: the pose the wheels believe, in the ``odom`` frame."""

    pose: Pose2D
    stamp: float = 0.0
    frame_id: str = "odom"


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics. ``K`` is ``(3, 3) float64``; pixel centres at integer coordinates."""

    K: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64).reshape(3, 3)
        K.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        hfov_deg: float,
        principal_point: tuple[float, float] | None = None,
    ) -> CameraIntrinsics:
        """Square pixels and horizontal FOV ``hfov_deg``; the principal point defaults to the
        image centre ``((W - 1) / 2, (H - 1) / 2)``."""
        if not 1.0 <= hfov_deg < 179.0:
            raise ValueError(f"hfov_deg must be in [1, 179), got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        if principal_point is None:
            principal_point = ((width - 1) / 2.0, (height - 1) / 2.0)
        cx, cy = principal_point
        K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        return cls(K, width, height)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def hfov(self) -> float:
        """Horizontal field of view [rad]."""
        return 2.0 * math.atan(self.width / (2.0 * self.fx))

    @property
    def vfov(self) -> float:
        """Vertical field of view [rad]."""
        return 2.0 * math.atan(self.height / (2.0 * self.fy))


@dataclass(frozen=True, slots=True)
class CameraImage:
    """What a camera observes: ``rgb (H, W, 3) uint8`` and its intrinsics. No ground truth."""

    rgb: np.ndarray
    intrinsics: CameraIntrinsics
    stamp: float = 0.0
    frame_id: str = "camera_optical"


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One camera image with aligned ground truth.

    rgb : (H, W, 3) ndarray of uint8
    depth : (H, W) ndarray of float32, metres along the optical axis, 0 = nothing there
    labels : (H, W) ndarray of uint8, values of :class:`Label`
    instances : (H, W) ndarray of int32, index into the world's obstacles, -1 elsewhere
    T_world_camera : (4, 4) pose of the optical frame this frame was rendered from

    ``depth``, ``labels`` and ``instances`` are ground truth: a perception stage under test
    may only read :attr:`image`.
    """

    rgb: np.ndarray
    depth: np.ndarray
    labels: np.ndarray
    instances: np.ndarray
    intrinsics: CameraIntrinsics
    stamp: float = 0.0
    frame_id: str = "camera_optical"
    T_world_camera: np.ndarray | None = None

    @property
    def image(self) -> CameraImage:
        """The observation part of the frame (RGB only)."""
        return CameraImage(self.rgb, self.intrinsics, self.stamp, self.frame_id)


@dataclass(frozen=True, slots=True)
class StereoFrame:
    """A rectified stereo pair; the right camera sits ``baseline`` metres along the left's +x."""

    left: CameraFrame
    right: CameraFrame
    baseline: float


@dataclass(frozen=True, slots=True)
class PointCloud:
    """``points`` is ``(N, 3) float32`` in ``frame_id``; ``labels`` optional ``(N,)``."""

    points: np.ndarray
    frame_id: str = "base_link"
    stamp: float = 0.0
    labels: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float32).reshape(-1, 3)
        object.__setattr__(self, "points", pts)
        if self.labels is not None:
            lab = np.asarray(self.labels)
            if lab.shape != (pts.shape[0],):
                raise ValueError(
                    f"PointCloud.labels must have shape ({pts.shape[0]},), got {lab.shape}"
                )
            object.__setattr__(self, "labels", lab)

    def __len__(self) -> int:
        return int(self.points.shape[0])


# nav2 cost values
COST_FREE = 0
COST_INSCRIBED = 253
COST_LETHAL = 254
COST_UNKNOWN = 255


@dataclass(frozen=True, slots=True, eq=False)
class OccupancyGrid:
    """A 2D occupancy grid in log-odds.

    log_odds : (H, W) ndarray of float32, indexed ``[row=iy, col=ix]``; 0 = unknown
    resolution : float, metres per cell
    origin : Pose2D, world pose of the lower-left corner of cell (0, 0) (ROS map_server);
        a rotated origin is rejected, as map_server ignores the yaw in practice

    Cell ``(ix, iy)`` covers ``[ox + ix*res, ox + (ix+1)*res) x [oy + iy*res, ...)``.
    The array is not frozen: mapping code updates ``log_odds`` in place on its own grids.
    """

    log_odds: np.ndarray
    resolution: float
    origin: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        lo = np.asarray(self.log_odds)
        if lo.ndim != 2:
            raise ValueError(f"OccupancyGrid.log_odds must be 2-D, got shape {lo.shape}")
        if lo.dtype != np.float32:
            lo = lo.astype(np.float32)
        object.__setattr__(self, "log_odds", lo)
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"OccupancyGrid.resolution must be > 0, got {self.resolution}")
        object.__setattr__(self, "resolution", float(self.resolution))
        if abs(self.origin.theta) > 1e-12:
            raise ValueError("OccupancyGrid.origin must have theta == 0")

    # -- shape ---------------------------------------------------------------------------
    @property
    def height(self) -> int:
        return int(self.log_odds.shape[0])

    @property
    def width(self) -> int:
        return int(self.log_odds.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` [m] of the grid's area."""
        ox, oy = self.origin.x, self.origin.y
        return (
            ox,
            ox + self.width * self.resolution,
            oy,
            oy + self.height * self.resolution,
        )

    # -- the one world <-> cell conversion -------------------------------------------------
    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` [m] -> integer cells ``(..., 2)`` as ``(ix, iy)``.

        Uses ``floor``, so a point on a cell's lower/left edge belongs to that cell. Cells may
        lie outside the grid; check with :meth:`in_bounds`.
        """
        p = np.asarray(xy, dtype=np.float64)
        if p.size <= _SMALL:
            # both axes in one expression: per element, the operations of the per-axis form
            # (and only the first two columns: a pose [x, y, theta] gives its cell)
            o = np.array([self.origin.x, self.origin.y])
            return np.floor((p[..., :2] - o) / self.resolution).astype(np.int64)
        ix = np.floor((p[..., 0] - self.origin.x) / self.resolution)
        iy = np.floor((p[..., 1] - self.origin.y) / self.resolution)
        return np.stack([ix, iy], axis=-1).astype(np.int64)

    def world_to_cell_float(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` -> continuous cell coordinates (cell centres at .5)."""
        p = np.asarray(xy, dtype=np.float64)
        fx = (p[..., 0] - self.origin.x) / self.resolution
        fy = (p[..., 1] - self.origin.y) / self.resolution
        return np.stack([fx, fy], axis=-1)

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """Integer cells ``(..., 2)`` as ``(ix, iy)`` -> world coordinates of their centres."""
        c = np.asarray(cells, dtype=np.float64)
        if c.size <= _SMALL:  # as in world_to_cell
            return (c[..., :2] + 0.5) * self.resolution + np.array([self.origin.x, self.origin.y])
        x = self.origin.x + (c[..., 0] + 0.5) * self.resolution
        y = self.origin.y + (c[..., 1] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, cells: np.ndarray) -> np.ndarray:
        """Boolean mask ``(...)`` of cells ``(..., 2)`` that lie inside the grid."""
        c = np.asarray(cells)
        x, y = c[..., 0], c[..., 1]
        h, w = self.log_odds.shape
        return (x >= 0) & (x < w) & (y >= 0) & (y < h)

    # -- conversions -------------------------------------------------------------------
    def probabilities(self) -> np.ndarray:
        """``(H, W) float32`` occupancy probabilities ``1 / (1 + exp(-log_odds))``."""
        return (1.0 / (1.0 + np.exp(-self.log_odds.astype(np.float64)))).astype(np.float32)

    def trinary(self, occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> np.ndarray:
        """``(H, W) int8``: 1 occupied, 0 free, -1 unknown (map_server thresholds)."""
        p = self.probabilities()
        out = np.full(p.shape, -1, dtype=np.int8)
        out[p > occupied_thresh] = 1
        out[p < free_thresh] = 0
        return out

    def occupied(self, occupied_thresh: float = 0.65) -> np.ndarray:
        """``(H, W) bool`` cells whose probability exceeds ``occupied_thresh``."""
        return self.probabilities() > occupied_thresh

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(self.log_odds.copy(), self.resolution, self.origin)

    @classmethod
    def from_occupancy(
        cls,
        occupied: np.ndarray,
        resolution: float,
        origin: Pose2D | None = None,
        *,
        known: np.ndarray | None = None,
        log_odds_occupied: float = 4.0,
    ) -> OccupancyGrid:
        """A grid from a boolean occupancy image (``[row=iy, col=ix]``).

        Occupied cells get ``+log_odds_occupied``, free ones the negative; cells outside
        ``known`` (if given) stay 0 (unknown).
        """
        occ = np.asarray(occupied, dtype=bool)
        lo = np.where(occ, log_odds_occupied, -log_odds_occupied).astype(np.float32)
        if known is not None:
            lo[~np.asarray(known, dtype=bool)] = 0.0
        return cls(lo, resolution, origin if origin is not None else Pose2D(0.0, 0.0, 0.0))


@dataclass(frozen=True, slots=True)
class Path:
    """A planned path: ``points (K, 2) float64`` world coordinates [m] and its cost."""

    points: np.ndarray
    cost: float

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        object.__setattr__(self, "points", pts)

    @property
    def length(self) -> float:
        """Euclidean length of the polyline [m]."""
        if len(self.points) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True, slots=True)
class Roadmap:
    """A topological roadmap: ``nodes (K, 2)`` [m], ``edges (E, 2) int``, ``weights (E,)``
    [m], ``clearance (E,)`` [m] (minimum along each edge)."""

    nodes: np.ndarray
    edges: np.ndarray
    weights: np.ndarray
    clearance: np.ndarray
    edge_points: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True, slots=True)
class Segmentation:
    """A semantic segmentation of one camera image.

    labels : (H, W) ndarray of uint8, :class:`Label` values (the arg-max class)
    probs : (H, W, C) ndarray of float32, per-class probabilities, channels in ``classes``
        order, summing to 1 over the last axis
    classes : class names in channel order (``("road", "wall", "obstacle")``)
    label_values : the :class:`Label` value of each channel
    """

    labels: np.ndarray
    probs: np.ndarray
    classes: tuple[str, ...]
    label_values: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class ObstacleInstance:
    """One obstacle found in a camera image: a connected component of obstacle pixels after
    morphological filtering (the paper's Fig. 3d-e and Step 1).

    mask : (H, W) ndarray of bool, the component's pixels
    bbox : ``(row0, col0, row1, col1)`` half-open pixel bounds of ``mask``
    area_px : number of pixels in ``mask``
    score : mean obstacle probability over ``mask`` (1.0 when none was given)
    """

    mask: np.ndarray
    bbox: tuple[int, int, int, int]
    area_px: int
    score: float = 1.0
