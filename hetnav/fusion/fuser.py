"""Heterogeneous fusion of camera and LiDAR (the paper's Sect. 2.2).

Competitive fusion
------------------
Each obstacle is one :class:`~hetnav.fusion.ekf.RangeBearingEKF` track on its world position.
In a camera frame every camera object (a filtered obstacle cloud) claims the LiDAR points that
fall inside its bearing interval at the scan plane and inside its range gate; their centroid is
the LiDAR measurement ``z_L`` (sigma ``lidar_sigma_m``), the centroid of the cloud's points in
the ROI (+-12 cm about the scan plane) is the camera measurement ``z_C`` with a sigma that grows
with range (the depth model's error curve). A track is updated by ``z_L`` then ``z_C``, so for
a single measurement pair and a flat prior the fused range is the inverse-variance mean,
between the two and with a variance below both (1-D: ``K = P / (P + R)``). Between camera
frames, tracks claim the scan points near their footprint and are updated by LiDAR alone.
Unclaimed scan points form LiDAR-only tracks; camera objects with no point in the ROI (entirely
below or above the plane) form camera-only tracks, whose estimate is the camera's and whose
sigma is the camera's.

Association
-----------
A measurement joins the track nearest it in Mahalanobis distance,
``(x_m - x)^T (R_xy + P + s^2 I)^-1 (x_m - x) < gate_chi2``, with ``R_xy`` its range-bearing
covariance turned into the world frame and ``s`` (``CENTROID_SPREAD_M``) the spread of a
surface centroid with the viewpoint. For a measurement of the camera alone the range sigma in
``R_xy`` is the depth's error at the track's range, not at the measured one: the gate asks
whether the camera could have seen that track where it put the object, and the depth's error
grows with the true range. At the measured range a far object's sigma (0.6 m per metre for
the stop-15 depth weights, 0.4 m for stop 35's) reaches back along its ray over every
camera-only track in front of it: in hall-2 seed 44 a 9-point floor patch 3.9 m away took
over the track of a low box 0.8 m away, whose base had just gone below the image, and the
box's footprint went with it.

Complementary fusion
--------------------
The camera's error is along its viewing rays (monocular depth errs in scale), so the whole
cloud is corrected along them, about the camera centre ``o`` (horizontal position, height
``z_o``). Let ``c`` be the ROI centroid, seen from ``o`` at horizontal range ``r_c`` and
bearing ``b_c``, and ``x+`` the track's updated estimate, seen at ``r+``, ``b+``. With

``s = r+ / r_c``,  ``d = b+ - b_c``,

every point ``p`` of the cloud becomes

``p' = (o, z_o) + [R_z(d) s (p_xy - o), s (p_z - z_o)]``,

which moves ``c`` exactly onto ``x+`` and each other point along its own ray by the same
factor. In Kalman terms ``r+ - r_c`` is the part of the camera's innovation the filter
rejects, ``-(I - H K) (z_C - h(x-))`` to first order. Because ``x+`` is a convex combination of
the measurements, ``s`` moves the cloud toward the LiDAR and never away; it is clamped to the
interval between the camera's and the LiDAR's range of this frame to keep that exact. Tracks
with no LiDAR support are not corrected.

In closed loop (off by default, so the fusion evaluation is the paper's method alone)
-----------------------------------------------------------------------------------------
* ``FusionConfig.carve_margin_m > 0``: after the correction, a cloud's points in the ROI that
  lie nearer than their beam's return by more than the margin are dropped
  (:func:`carve_free_space`): the beam crossed free space there, so a depth error that
  smears the cloud toward the camera does not block a passage the LiDAR sees open. It trims
  a cloud but never empties one: when the beams crossed every point of an object, they went
  under or over it (a slab just above the plane that the depth put into the ROI), and the
  cloud is kept as it came.
* ``FusionConfig.depth_behind_lidar_m > 0``: a cloud the scan measured this frame keeps
  only the points within that much range (from the camera) behind its farthest scan point
  (:func:`trim_behind`): a depth that smears the object along its rays, or a segment that
  runs on into something behind it, does not stretch its footprint across a passage.
* ``FusionConfig.depth_before_lidar_m > 0``: the points of a cloud the scan measured this
  frame that lie more than that much (range from the camera) in front of its nearest scan
  point are moved back along their rays to that range (:func:`clamp_before`): the depth's
  smear toward the camera (a seat put in front of its chair's column) stops short of the
  passage, and the object keeps its bearings. Not on in closed loop
  (:data:`hetnav.episode.DEPTH_BEFORE_LIDAR_M` says why).
* ``FusionConfig.keep_below_view`` (with ``camera=``): a track's new cloud is joined by the
  points of its previous one that now lie below the bottom edge of the image, within its
  horizontal field of view (:func:`below_camera_view`). The camera 0.5 m up sees the floor
  only from 1 m on and a chair's base (0.07 m) only from 0.86 m: near an obstacle its low
  parts leave the image, not the world. Not on in closed loop
  (:data:`hetnav.episode.KEEP_BELOW_VIEW`).
* ``FusionConfig.recovery_keeps_unseen`` (with ``camera=``): a recovery
  (:meth:`HeterogeneousFusion.forget_in_view`) forgets the scan's points and whatever of the
  clouds lies in the camera's view (:func:`in_camera_view`), which looking again renews, and
  keeps the rest, which looking again would not bring back. Not on in closed loop.
* ``FusionConfig.floor_contact``: camera points the depth put on the floor behind where
  their object meets it are dropped before gridding
  (:func:`~hetnav.fusion.measurements.behind_floor_contact`; not on in closed loop,
  :data:`hetnav.episode.FLOOR_CONTACT` says why).
* ``FusionConfig.drop_mapped``: a camera object in the scan plane whose returns the static
  map explains, at the camera's range within two sigmas, is the map's own obstacle (a crate
  of the hall, a mapped chair) and makes no track.
* ``FusionConfig.triangulate``: before anything else, each frame's camera objects go through
  motion stereo (:class:`~hetnav.fusion.triangulation.OutlineCorrector`): an object whose
  outline edges (and, with ``triangulate_rims``, its horizontal rims) have been triangulated
  across frames arrives with its cloud moved there along its viewing rays, and its camera
  measurement, its test against the map (``drop_mapped``) and its claim on scan points take
  the triangulation's sigma (the association gate keeps the depth source's), unless the scan
  has returns where motion stereo put it (in its bearing interval, at the range of its
  triangulated edges and rims): the LiDAR measures that object, and it is fused as measured.
  The rest of the frame runs on the corrected objects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy.spatial import cKDTree

from hetnav.config import CameraConfig, FusionConfig, LidarConfig
from hetnav.fusion.ekf import RangeBearingEKF
from hetnav.fusion.measurements import (
    CameraObject,
    StaticMapFilter,
    cluster_scan,
    complementary_correct,
    lidar_origin,
    polar_from,
    scan_points,
)
from hetnav.fusion.triangulation import OutlineCorrector
from hetnav.geometry import (
    invert_transform,
    pose2d_to_transform,
    project,
    transform_points,
)
from hetnav.types import LaserScan, Pose2D

__all__ = [
    "FusedTrack",
    "FusionFrame",
    "HeterogeneousFusion",
    "beam_bins",
    "carve_free_space",
    "clamp_before",
    "below_camera_view",
    "in_camera_view",
    "complementary_correct",
    "virtual_scan",
]

#: spread of a surface centroid with the viewpoint [m], added when associating
CENTROID_SPREAD_M = 0.15
CLAIM_RADIUS_M = 0.20
#: depth of the first surface a camera bin keeps [m]
FIRST_SURFACE_M = 0.06
#: the plane points of a track when none are asked for (read-only, shared)
_NO_PLANE = np.zeros((0, 3))
_NO_PLANE.flags.writeable = False
#: height layer about the scan plane a camera bin keeps [m] (one grid cell)
PLANE_LAYER_M = 0.04


def beam_bins(lidar: LidarConfig, bearing: np.ndarray) -> np.ndarray:
    """Index of the LiDAR beam whose direction is nearest each bearing (robot frame)."""
    k = np.round((np.asarray(bearing) - lidar.angle_min) / lidar.angle_increment).astype(int)
    return np.mod(k, lidar.beams) if lidar.fov_deg >= 360.0 else k


@numba.njit(cache=True)
def _bin_surfaces(r, b, dz, starts, ends, layer_m, first_m):
    """Per beam bin ``starts[k]:ends[k]`` of points sorted by bin, then range: the smallest
    height offset ``dz``, and of the points within ``layer_m`` of it the median range of
    those within ``first_m`` of the nearest and the median bearing (:func:`virtual_scan`)."""
    n = len(starts)
    ranges = np.empty(n)
    bear = np.empty(n)
    best = np.empty(n)
    for k in range(n):
        a, e = starts[k], ends[k]
        lim = dz[a:e].min()
        best[k] = lim
        lim += layer_m
        rr = np.empty(e - a)
        bb = np.empty(e - a)
        c = 0
        for i in range(a, e):
            if dz[i] <= lim:
                rr[c] = r[i]
                bb[c] = b[i]
                c += 1
        j = 0
        while j < c and rr[j] <= rr[0] + first_m:  # sorted: the first surface is a prefix
            j += 1
        ranges[k] = np.median(rr[:j])
        bear[k] = np.median(bb[:c])
    return ranges, bear, best


def virtual_scan(
    points: np.ndarray, origin: np.ndarray, heading: float, lidar: LidarConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the LiDAR would read off a cloud: per beam, the first surface the points show
    at the scan plane.

    ``points`` is ``(N, 3)`` world (or ``(N, 2)``, taken as lying on the plane). In each beam's
    bin the points nearest the plane's height are kept (within one ``PLANE_LAYER_M`` of the
    closest), then the median range of those within ``FIRST_SURFACE_M`` of the nearest: the
    surface a ray at the plane height would hit first, robust to noise.

    Returns ``(beams (B,) int, points (B, 2) world, ranges (B,))``.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or not len(p):
        return np.zeros(0, int), np.zeros((0, 2)), np.zeros(0)
    dz = np.abs(p[:, 2] - lidar.height_m) if p.shape[1] == 3 else np.zeros(len(p))
    pol = polar_from(origin, heading, p[:, :2])
    bins = beam_bins(lidar, pol[:, 1])
    order = np.lexsort((pol[:, 0], bins))
    bins, pol, dz = bins[order], pol[order], dz[order]
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    ends = np.r_[starts[1:], len(bins)]
    ranges, bear, best_dz = _bin_surfaces(
        np.ascontiguousarray(pol[:, 0]),
        np.ascontiguousarray(pol[:, 1]),
        dz,
        starts,
        ends,
        PLANE_LAYER_M,
        FIRST_SURFACE_M,
    )
    # only the beams whose surface lies in the cloud's layer nearest the plane: a chair's
    # seat edge in the ROI is not what a ray at the plane hits where the column is
    keep = best_dz <= best_dz.min() + PLANE_LAYER_M
    ranges, bear = ranges[keep], bear[keep]
    pts = np.asarray(origin) + ranges[:, None] * np.stack(
        [np.cos(bear + heading), np.sin(bear + heading)], axis=-1
    )
    return bins[starts][keep], pts, ranges


def carve_free_space(
    cloud: np.ndarray,
    scan: LaserScan,
    origin: np.ndarray,
    heading: float,
    plane_z: float,
    roi_half_m: float,
    margin_m: float,
) -> np.ndarray:
    """Drop the points of ``cloud (N, 3)`` (world) that the scan shows to be free space: in
    the ROI about the scan plane and nearer than the return of their nearest beam by more
    than ``margin_m`` (the beam passed through where they are). Points off the plane's band,
    or on beams without a valid return, are kept: the LiDAR says nothing about them."""
    c = np.asarray(cloud, dtype=np.float64)
    if not len(c):
        return c
    band = np.abs(c[:, 2] - plane_z) <= roi_half_m
    if not band.any():
        return c
    pol = polar_from(origin, heading, c[band, :2])
    n = len(scan.ranges)
    k = np.round((pol[:, 1] - scan.angle_min) / scan.angle_increment).astype(np.int64)
    full = abs(scan.angle_increment) * n >= 2 * math.pi - 1e-6
    k = np.mod(k, n) if full else k
    ok = (k >= 0) & (k < n)
    r = np.full(len(k), np.inf)
    r[ok] = scan.ranges[k[ok]]
    valid = np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)
    drop = np.zeros(len(c), dtype=bool)
    drop[np.flatnonzero(band)] = valid & (pol[:, 0] < r - margin_m)
    return c[~drop]


def trim_behind(
    cloud: np.ndarray, camera_xy: np.ndarray, lidar_pts: np.ndarray, depth_m: float
) -> np.ndarray:
    """The points of ``cloud (N, 3)`` whose horizontal range from ``camera_xy`` is at most
    ``depth_m`` beyond that of the farthest of ``lidar_pts (M, 2)``, the scan points that
    measured the object (``FusionConfig.depth_behind_lidar_m``)."""
    c = np.asarray(cloud, dtype=np.float64)
    if not len(c) or not len(lidar_pts):
        return c
    far = float(np.hypot(*(np.asarray(lidar_pts)[:, :2] - camera_xy).T).max())
    return c[np.hypot(*(c[:, :2] - camera_xy).T) <= far + depth_m]


def clamp_before(
    cloud: np.ndarray,
    camera_xy: np.ndarray,
    camera_z: float,
    lidar_pts: np.ndarray,
    depth_m: float,
) -> np.ndarray:
    """``cloud (N, 3)`` with every point whose horizontal range from the camera centre
    ``(camera_xy, camera_z)`` is less than that of the nearest of ``lidar_pts (M, 2)`` minus
    ``depth_m`` moved back along its viewing ray to that range
    (``FusionConfig.depth_before_lidar_m``). A point's ray is kept, so its bearing and its
    elevation angle are those the camera measured; only its range changes."""
    c = np.asarray(cloud, dtype=np.float64)
    if not len(c) or not len(lidar_pts):
        return c
    o = np.asarray(camera_xy, dtype=np.float64)
    near = float(np.hypot(*(np.asarray(lidar_pts)[:, :2] - o).T).min()) - depth_m
    r = np.hypot(*(c[:, :2] - o).T)
    m = r < near
    if near <= 0.0 or not m.any():
        return c
    out = c.copy()
    out[m] = complementary_correct(c[m], o, camera_z, near / np.maximum(r[m], 1e-9), 0.0)
    return out


def _pixels(points: np.ndarray, T_world_camera: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """``(N, 2)`` pixel coordinates ``(u, v)`` of ``points (N, 3)`` (world) in the camera's
    image (its rendered intrinsics; ``nan`` behind the camera)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return project(transform_points(invert_transform(T_world_camera), p), camera.intrinsics)


def in_camera_view(
    points: np.ndarray, T_world_camera: np.ndarray, camera: CameraConfig
) -> np.ndarray:
    """Which of ``points (N, 3)`` (world) the camera's image holds: in front of its optical
    centre and projected inside the image's pixels. No range limit and no occlusion: a
    point in the frustum is one the camera looks at."""
    u, v = _pixels(points, T_world_camera, camera).T
    return (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5)


def below_camera_view(
    points: np.ndarray, T_world_camera: np.ndarray, camera: CameraConfig
) -> np.ndarray:
    """Which of ``points (N, 3)`` (world) lie in front of the camera, within the image's
    columns and below its bottom row (``FusionConfig.keep_below_view``): the low parts of an
    obstacle the robot has come near."""
    u, v = _pixels(points, T_world_camera, camera).T
    return (u >= -0.5) & (u <= camera.width - 0.5) & (v > camera.height - 0.5)


@dataclass
class _Track:
    id: int
    ekf: RangeBearingEKF
    lidar: bool = False  # ever supported by the LiDAR
    camera: bool = False  # ever seen by the camera
    misses: int = 0
    hits: int = 0
    cloud: np.ndarray | None = None  # latest corrected camera cloud (world)
    lidar_points: np.ndarray | None = None  # latest claimed scan points (world xy)
    camera_sigma_m: float = math.inf

    def plane_points(self, plane_z: float, roi: float) -> np.ndarray:
        parts = []
        if self.lidar_points is not None and len(self.lidar_points):
            parts.append(self.lidar_points)
        if self.cloud is not None and len(self.cloud):
            m = np.abs(self.cloud[:, 2] - plane_z) <= roi
            if m.any():
                parts.append(self.cloud[m, :2])
        return np.concatenate(parts) if parts else np.zeros((0, 2))


@dataclass(frozen=True)
class FusedTrack:
    """One obstacle after a frame.

    xy : (2,) world position estimate (centroid of its visible surface at the scan plane, or
        of its whole cloud for a camera-only track)
    cov : (2, 2) covariance
    cloud : (N, 3) corrected world cloud, or None if the camera never saw it
    footprint : (M, 2) world points inside the robot's body band, for the costmap
    plane_points : (K, 3) what the track knows about the scan plane: the scan points it
        claimed (at the plane's height) and the corrected cloud's points in the ROI on the
        beams that did not return from it (where a beam did, it measured the surface);
        filled only by a tracker built with ``plane_points=True``
    hits : frames that have updated the track so far
    """

    id: int
    xy: np.ndarray
    cov: np.ndarray
    lidar: bool
    camera: bool
    cloud: np.ndarray | None
    footprint: np.ndarray
    plane_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    hits: int = 0

    @property
    def camera_only(self) -> bool:
        return self.camera and not self.lidar

    @property
    def sigma_m(self) -> float:
        return float(math.sqrt(max(np.linalg.eigvalsh(self.cov).max(), 0.0)))


@dataclass(frozen=True)
class FusionFrame:
    stamp: float
    tracks: tuple[FusedTrack, ...]
    associations: dict[int, int] = field(default_factory=dict)  # camera instance -> track id


class HeterogeneousFusion:
    """Tracks obstacles from LiDAR scans and camera objects.

    Parameters
    ----------
    config : FusionConfig
    lidar : LidarConfig (mounting and beam angles: camera clouds are binned on its beams)
    camera_sigma : range [m] -> camera range sigma [m] (the depth source's error curve)
    static : optional filter of scan points explained by the static map
    plane_points : fill :attr:`FusedTrack.plane_points` (the fusion evaluation reads them;
        the closed loop does not, and leaves them empty)
    camera : the camera's configuration (its frustum), which
        ``FusionConfig.keep_below_view`` and ``recovery_keeps_unseen`` need
    """

    def __init__(
        self,
        config: FusionConfig,
        lidar: LidarConfig,
        camera_sigma: Callable[[float], float],
        static: StaticMapFilter | None = None,
        *,
        camera_fov_rad: float = math.radians(90.0),
        plane_points: bool = False,
        camera: CameraConfig | None = None,
    ) -> None:
        self.config = config
        self.camera = camera
        for name in ("keep_below_view", "recovery_keeps_unseen"):
            if getattr(config, name) and camera is None:
                raise ValueError(f"{name}: needs the camera (its frustum)")
        self.want_plane_points = plane_points
        self.lidar = lidar
        self.T_base_lidar = lidar.T_base_lidar
        self.camera_sigma = camera_sigma
        self.static = static
        self.camera_fov_rad = camera_fov_rad
        self.tracks: list[_Track] = []
        self._next_id = 0
        self._stamp: float | None = None
        self.outlines = self._new_outlines()

    # -- helpers ----------------------------------------------------------------------------
    def _R_lidar(self, n_points: int) -> np.ndarray:
        c = self.config
        sr = math.sqrt(c.lidar_sigma_m**2 / max(n_points, 1) + 0.01**2)
        return np.diag([sr**2, c.lidar_bearing_sigma_rad**2])

    def _R_camera(self, r: float) -> tuple[np.ndarray, float]:
        c = self.config
        s = max(float(self.camera_sigma(r)), c.camera_min_sigma_m)
        return np.diag([s**2, c.camera_bearing_sigma_rad**2]), s

    def _new_track(self, xy: np.ndarray) -> _Track:
        t = _Track(self._next_id, RangeBearingEKF(xy, self.config.init_sigma_m))
        self._next_id += 1
        self.tracks.append(t)
        return t

    @staticmethod
    def _rb_cov_to_xy(z: np.ndarray, R: np.ndarray, heading: float) -> np.ndarray:
        r, b = float(z[0]), float(z[1]) + heading
        J = np.array([[math.cos(b), -r * math.sin(b)], [math.sin(b), r * math.cos(b)]])
        return J @ R @ J.T

    def _camera_gate_cov(
        self, z: np.ndarray, origin: np.ndarray, heading: float
    ) -> Callable[[np.ndarray], np.ndarray]:
        """The world-frame covariance of the camera's range-bearing ``z`` (from ``origin``)
        in the gate, as a function of a track's position: its range sigma is the depth's at
        that track's range, the error the camera makes if the object is that track (module
        docstring, "Association")."""
        return lambda xy: self._rb_cov_to_xy(
            z, self._R_camera(float(np.hypot(*(xy - origin))))[0], heading
        )

    def _associate(
        self,
        xy: np.ndarray,
        cov: np.ndarray | Callable[[np.ndarray], np.ndarray],
        exclude: set[int],
    ) -> _Track | None:
        """The track nearest ``xy`` in Mahalanobis distance within the gate, or None.
        ``cov``: the measurement's covariance, or a function of a track's position that gives
        it (:meth:`_camera_gate_cov`)."""
        best, best_d = None, self.config.gate_chi2
        spread = np.eye(2) * CENTROID_SPREAD_M**2
        for t in self.tracks:
            if t.id in exclude:
                continue
            d = xy - t.ekf.xy
            S = (cov(t.ekf.xy) if callable(cov) else cov) + t.ekf.P + spread
            m = float(d @ np.linalg.solve(S, d))
            if m < best_d:
                best, best_d = t, m
        return best

    # -- the frame update -------------------------------------------------------------------
    def update(
        self,
        stamp: float,
        pose: Pose2D,
        scan: LaserScan | None,
        objects: list[CameraObject] | None,
    ) -> FusionFrame:
        """One step: ``scan`` (or None) and, in camera frames, the camera ``objects``."""
        cfg = self.config
        dt = 0.0 if self._stamp is None else max(stamp - self._stamp, 0.0)
        self._stamp = stamp
        for t in self.tracks:
            t.ekf.predict(dt, cfg.process_sigma_m_per_s)
        origin = lidar_origin(pose, self.T_base_lidar)
        plane = float(self.T_base_lidar[2, 3])

        # unexplained scan points (single points too: a thin leg far away is one beam)
        beams, pts = np.zeros(0, int), np.zeros((0, 2))
        if scan is not None:
            beams, pts = scan_points(scan, pose, self.T_base_lidar, self.static)
        claimed = np.zeros(len(pts), dtype=bool)
        updated: set[int] = set()
        associations: dict[int, int] = {}

        if objects is not None:
            # every valid return (the map's too), for the map and motion-stereo checks
            returns = (
                self._returns(scan, pose, origin)
                if cfg.drop_mapped or self.outlines is not None
                else None
            )
            if self.outlines is not None:
                objects = self.outlines.correct(
                    objects, origin, pose.theta, plane, cfg.roi_half_m, cfg.camera_min_sigma_m
                )
                if returns is not None:
                    objects = self._lidar_measured(objects, returns[0], origin, pose.theta, scan)
            polar = polar_from(origin, pose.theta, pts) if len(pts) else np.zeros((0, 2))
            mapped = None
            if cfg.drop_mapped and returns is not None and self.static is not None:
                mapped = returns[0], self.static.explained(returns[1], returns[0][:, 0])
            for obj in objects:
                if mapped is not None and self._is_mapped(obj, mapped, origin, pose, scan):
                    continue  # the camera sees an obstacle the map already holds
                z_l = R_l = lidar_pts = None
                cbins, cpts = self._camera_bins(obj, origin, pose)
                use = np.ones(len(cbins), dtype=bool)
                if obj.in_plane and len(pts):
                    mine = self._claim_for_object(obj, origin, pose, polar, scan) & ~claimed
                    if mine.sum() >= cfg.cluster_min_points:
                        lidar_pts = pts[mine]
                        claimed |= mine
                        lbins = self._bins(polar[mine, 1])
                        both = np.intersect1d(lbins, cbins)
                        if len(both) >= cfg.cluster_min_points:
                            # the same beams for both sensors: their centroids are one quantity
                            use = np.isin(cbins, both)
                            lsel = lidar_pts[np.isin(lbins, both)]
                        else:
                            lsel = lidar_pts
                        z_l = polar_from(origin, pose.theta, lsel.mean(axis=0)[None])[0]
                        R_l = self._R_lidar(len(lsel))
                c_xy = cpts[use].mean(axis=0) if use.any() else obj.cloud[:, :2].mean(axis=0)
                z_c = polar_from(origin, pose.theta, c_xy[None])[0]
                R_c, sigma_c = self._R_camera(float(z_c[0]))
                if z_l is not None and abs(z_l[0] - z_c[0]) > 3.0 * sigma_c + 0.05:
                    # not the same surface (the camera lost the part the LiDAR sees):
                    # leave those scan points to a LiDAR track of their own
                    claimed &= ~mine
                    z_l = R_l = lidar_pts = None
                    use = np.ones(len(cbins), dtype=bool)
                    c_xy = cpts.mean(axis=0) if len(cpts) else obj.cloud[:, :2].mean(axis=0)
                    z_c = polar_from(origin, pose.theta, c_xy[None])[0]
                if z_l is not None:
                    xy_m = origin + z_l[0] * np.array(
                        [math.cos(z_l[1] + pose.theta), math.sin(z_l[1] + pose.theta)]
                    )
                    cov_m = self._rb_cov_to_xy(z_l, R_l, pose.theta)
                else:
                    xy_m = c_xy
                    cov_m = self._camera_gate_cov(z_c, origin, pose.theta)
                track = self._associate(xy_m, cov_m, updated)
                if track is None:
                    track = self._new_track(xy_m)
                if z_l is not None:
                    track.ekf.update(z_l, R_l, origin, pose.theta)
                    track.lidar = True
                    track.lidar_points = lidar_pts
                if obj.sigma_m is not None:  # triangulated: its own sigma, not the net's
                    sigma_c = obj.sigma_m
                    R_c = np.diag([sigma_c**2, cfg.camera_bearing_sigma_rad**2])
                track.ekf.update(z_c, R_c, origin, pose.theta)
                track.camera = True
                track.camera_sigma_m = sigma_c
                before = track.cloud
                track.cloud = self._correct(track, obj, c_xy, z_l, origin, pose)
                if cfg.depth_behind_lidar_m > 0 and z_l is not None:
                    track.cloud = trim_behind(
                        track.cloud, obj.camera_xy, lidar_pts, cfg.depth_behind_lidar_m
                    )
                if cfg.depth_before_lidar_m > 0 and z_l is not None:
                    track.cloud = clamp_before(
                        track.cloud,
                        obj.camera_xy,
                        obj.camera_z,
                        lidar_pts,
                        cfg.depth_before_lidar_m,
                    )
                if cfg.carve_margin_m > 0 and scan is not None:
                    carved = carve_free_space(
                        track.cloud,
                        scan,
                        origin,
                        pose.theta,
                        plane,
                        cfg.roi_half_m,
                        cfg.carve_margin_m,
                    )
                    # carving trims a cloud, it never erases the object: beams that passed
                    # every point of it went under or over it (a slab just above the plane
                    # whose depth put it into the ROI), which is how an obstacle out of the
                    # scan plane looks to the LiDAR
                    if len(carved) or not len(track.cloud):
                        track.cloud = carved
                if cfg.keep_below_view and before is not None and len(before):
                    # what is now below the image has not gone for want of being seen
                    low = below_camera_view(before, self._T_world_camera(pose), self.camera)
                    if low.any():
                        track.cloud = np.concatenate([track.cloud, before[low]])
                track.hits += 1
                track.misses = 0
                updated.add(track.id)
                associations[obj.instance] = track.id
        elif len(pts):
            claimed = self._claim_for_tracks(pts, origin, pose, plane, updated)

        # what is left of the scan: LiDAR-only measurements
        if scan is not None and (~claimed).any():
            leftover = cluster_scan(
                scan, pose, self.T_base_lidar, cfg, self.static, exclude=beams[claimed]
            )
            for cl in leftover:
                R_l = self._R_lidar(len(cl.points))
                cov = self._rb_cov_to_xy(cl.z, R_l, pose.theta)
                track = self._associate(cl.centroid, cov, updated)
                if track is None:
                    track = self._new_track(cl.centroid)
                track.ekf.update(cl.z, R_l, origin, pose.theta)
                track.lidar = True
                track.lidar_points = cl.points
                track.hits += 1
                track.misses = 0
                updated.add(track.id)

        self._count_misses(updated, pose, origin, scan is not None, objects is not None)
        out = tuple(self._output(t, origin, pose.theta) for t in self.tracks)
        return FusionFrame(stamp, out, associations)

    def _lidar_measured(
        self,
        objects: list[CameraObject],
        polar: np.ndarray,
        origin: np.ndarray,
        heading: float,
        scan: LaserScan,
    ) -> list[CameraObject]:
        """A triangulated object that the scan has returns from goes back as measured: the
        LiDAR measures it far better, and the competitive and complementary fusion correct
        it with them (motion stereo is for what the plane misses). The returns must lie in
        its bearing interval, between the nearest and farthest range of the triangulated
        edges and rims it was moved onto (``CameraObject.anchors``) widened by three of its
        sigmas and 0.1 m. Not the corrected cloud's range span: a net that smears the object
        along its rays toward the wall behind it leaves a tail there after the rescaling,
        and the wall's returns would then send an overhang back to the net's depth, where
        ``drop_mapped`` takes it for the wall. ``polar (K, 2)``: every valid return's range
        and bearing from the LiDAR."""
        if not any(o.triangulated for o in objects):
            return objects
        margin = 2.0 * abs(scan.angle_increment)
        out = []
        for o in objects:
            if o.measured is None:
                out.append(o)
                continue
            pc = polar_from(origin, heading, o.cloud[:, :2])
            ref = float(np.median(pc[:, 1]))
            rel = np.mod(pc[:, 1] - ref + math.pi, 2 * math.pi) - math.pi
            prel = np.mod(polar[:, 1] - ref + math.pi, 2 * math.pi) - math.pi
            gate = 3.0 * float(o.sigma_m or 0.0) + 0.1
            at = pc if o.anchors is None else polar_from(origin, heading, o.anchors)
            seen = (
                (prel >= rel.min() - margin)
                & (prel <= rel.max() + margin)
                & (polar[:, 0] >= at[:, 0].min() - gate)
                & (polar[:, 0] <= at[:, 0].max() + gate)
            )
            out.append(o.measured if seen.sum() >= self.config.cluster_min_points else o)
        return out

    def _returns(
        self, scan: LaserScan | None, pose: Pose2D, origin: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(polar (K, 2), points (K, 2) world)`` of every valid return, or ``None``."""
        if scan is None:
            return None
        _, pts = scan_points(scan, pose, self.T_base_lidar, None)
        if not len(pts):
            return None
        return polar_from(origin, pose.theta, pts), pts

    def _is_mapped(
        self,
        obj: CameraObject,
        mapped: tuple[np.ndarray, np.ndarray],
        origin: np.ndarray,
        pose: Pose2D,
        scan: LaserScan | None,
    ) -> bool:
        """Whether a camera object in the scan plane is an obstacle of the static map: the
        returns inside its bearing interval and range gate (those
        :meth:`_claim_for_object` would claim) are at least two, the map explains every one
        of them, and their median range agrees with the camera's within two of its sigmas
        (plus 0.1 m; a triangulated object's sigma is its own). A return far behind the
        camera's estimate does not make the object the map's: the camera may see something
        nearer that the plane does not cross."""
        if not obj.in_plane:
            return False
        polar, explained = mapped
        inside = self._claim_for_object(obj, origin, pose, polar, scan)
        if inside.sum() < 2 or not explained[inside].all():
            return False
        sigma = self._range_sigma(obj)
        return bool(abs(float(np.median(polar[inside, 0])) - obj.z[0]) <= 2.0 * sigma + 0.1)

    def _range_sigma(self, obj: CameraObject) -> float:
        """The range sigma of a camera object: a triangulated one's own, else the depth
        source's at its range."""
        if obj.sigma_m is not None:
            return float(obj.sigma_m)
        return self._R_camera(float(obj.z[0]))[1]

    def _bins(self, bearing: np.ndarray) -> np.ndarray:
        return beam_bins(self.lidar, bearing)

    def _camera_bins(
        self, obj: CameraObject, origin: np.ndarray, pose: Pose2D
    ) -> tuple[np.ndarray, np.ndarray]:
        """The camera cloud's virtual scan over the ROI (or the whole cloud when the ROI is
        empty), so that camera and LiDAR centroids are taken over the same beams."""
        target = obj.cloud[obj.roi] if obj.roi.any() else obj.cloud
        bins, pts, _ = virtual_scan(target, origin, pose.theta, self.lidar)
        return bins, pts

    def _claim_for_object(
        self,
        obj: CameraObject,
        origin: np.ndarray,
        pose: Pose2D,
        polar: np.ndarray,
        scan: LaserScan | None,
    ) -> np.ndarray:
        """Scan points inside the object's bearing interval (at the plane) and range gate."""
        roi_xy = obj.cloud[obj.roi, :2]
        pb = polar_from(origin, pose.theta, roi_xy)
        margin = 2.0 * abs(scan.angle_increment) if scan is not None else 0.02
        # bearings relative to the object's centre bearing, so intervals never wrap
        rel = np.mod(pb[:, 1] - obj.z[1] + math.pi, 2 * math.pi) - math.pi
        lo, hi = rel.min() - margin, rel.max() + margin
        sigma = self._range_sigma(obj)
        extent = float(pb[:, 0].max() - pb[:, 0].min())
        gate = 3.0 * sigma + extent + 0.1
        prel = np.mod(polar[:, 1] - obj.z[1] + math.pi, 2 * math.pi) - math.pi
        return (prel >= lo) & (prel <= hi) & (np.abs(polar[:, 0] - obj.z[0]) <= gate)

    def _claim_for_tracks(
        self, pts: np.ndarray, origin: np.ndarray, pose: Pose2D, plane: float, updated: set[int]
    ) -> np.ndarray:
        """LiDAR-only frame: tracks take the scan points near their footprint."""
        cfg = self.config
        claimed = np.zeros(len(pts), dtype=bool)
        owner = np.full(len(pts), -1)
        fps = [t.plane_points(plane, cfg.roi_half_m) for t in self.tracks]
        label = np.concatenate([np.full(len(f), k) for k, f in enumerate(fps)] + [np.zeros(0, int)])
        if not len(label):
            return claimed
        # each point goes to the track holding the nearest footprint point within the claim
        # radius; one tree over all tracks (equidistant tracks: the first one)
        kk = min(4, len(label))
        d, idx = cKDTree(np.concatenate(fps)).query(pts, k=kk, distance_upper_bound=CLAIM_RADIUS_M)
        d, idx = d.reshape(len(pts), kk), idx.reshape(len(pts), kk)
        ok = d[:, 0] < CLAIM_RADIUS_M
        lab = np.where(d == d[:, :1], label[np.minimum(idx, len(label) - 1)], len(fps))
        owner[ok] = lab[ok].min(axis=1)
        for k in np.unique(owner[owner >= 0]):
            t = self.tracks[int(k)]
            mine = owner == k
            if mine.sum() < cfg.cluster_min_points:
                continue
            p = pts[mine]
            z = polar_from(origin, pose.theta, p.mean(axis=0)[None])[0]
            t.ekf.update(z, self._R_lidar(len(p)), origin, pose.theta)
            t.lidar = True
            t.lidar_points = p
            t.hits += 1
            t.misses = 0
            claimed |= mine
            updated.add(t.id)
        return claimed

    def _correct(
        self,
        track: _Track,
        obj: CameraObject,
        c: np.ndarray,
        z_l: np.ndarray | None,
        origin: np.ndarray,
        pose: Pose2D,
    ) -> np.ndarray:
        """Complementary fusion: move the cloud so that the camera's measurement point ``c``
        lands on the track's estimate (module docstring)."""
        if not track.lidar:
            return obj.cloud
        o = obj.camera_xy
        rc, bc = polar_from(o, 0.0, c[None])[0]
        rp, bp = polar_from(o, 0.0, track.ekf.xy[None])[0]
        if rc <= 1e-6:
            return obj.cloud
        s = rp / rc
        if z_l is not None:
            # keep the correction between the camera and this frame's LiDAR range
            rl = polar_from(
                o,
                0.0,
                (
                    origin
                    + z_l[0]
                    * np.array([math.cos(z_l[1] + pose.theta), math.sin(z_l[1] + pose.theta)])
                )[None],
            )[0, 0]
            s = float(np.clip(s, min(1.0, rl / rc), max(1.0, rl / rc)))
        d = (bp - bc + math.pi) % (2 * math.pi) - math.pi
        return complementary_correct(obj.cloud, o, obj.camera_z, s, d)

    def _new_outlines(self) -> OutlineCorrector | None:
        c = self.config
        if not c.triangulate:
            return None
        return OutlineCorrector(
            c.triangulate_window,
            c.triangulate_max_frac,
            c.triangulate_max_sigma_m,
            c.triangulate_heading_sigma_rad,
            c.miss_limit,
            rims=c.triangulate_rims,
        )

    def _T_world_camera(self, pose: Pose2D) -> np.ndarray:
        return pose2d_to_transform(pose.as_array()) @ self.camera.T_base_camera

    def forget_in_view(self, pose: Pose2D) -> None:
        """A recovery's clearing (nav2 clears the obstacle layer and looks again): forget
        every belief the sensors can renew from ``pose``, the scan's points and whatever of the
        clouds lies in the camera's view, and keep what of them lies outside it, which
        looking again would not bring back (a chair's base below the image at close range).
        Without ``recovery_keeps_unseen`` every track goes."""
        keep = []
        if self.config.recovery_keeps_unseen:
            T = self._T_world_camera(pose)
            for t in self.tracks:
                if t.cloud is None or not len(t.cloud):
                    continue
                t.cloud = t.cloud[~in_camera_view(t.cloud, T, self.camera)]
                if len(t.cloud):
                    t.lidar_points = None
                    t.misses = 0
                    keep.append(t)
        self.tracks = keep
        self.outlines = self._new_outlines()  # motion stereo starts over, as on a new tracker

    def _count_misses(
        self, updated: set[int], pose: Pose2D, origin: np.ndarray, had_scan: bool, had_camera: bool
    ) -> None:
        cfg = self.config
        keep = []
        for t in self.tracks:
            if t.id in updated:
                keep.append(t)
                continue
            r, b = polar_from(origin, pose.theta, t.ekf.xy[None])[0]
            in_view = had_camera and abs(b) < self.camera_fov_rad / 2 and r < cfg.max_range_m
            lidar_view = had_scan and t.lidar and r < 0.9 * cfg.max_range_m
            if in_view or lidar_view:
                t.misses += 1
            if t.misses < cfg.miss_limit:
                keep.append(t)
        self.tracks = keep

    def _plane_points(self, t: _Track, origin: np.ndarray, heading: float) -> np.ndarray:
        """``(K, 3)``: the scan points the track claimed (at the plane's height) and its
        cloud's points in the ROI on the beams that did not return from it."""
        plane = []
        h = self.lidar.height_m
        lp = t.lidar_points if t.lidar_points is not None else np.zeros((0, 2))
        if t.cloud is not None and len(t.cloud):
            m = np.abs(t.cloud[:, 2] - h) <= self.config.roi_half_m
            if m.any() and len(lp):
                # at the plane, a beam that returned from this obstacle measured it (sigma
                # lidar_sigma_m, far below the camera's): the cloud speaks only for the
                # beams that did not
                roi = np.flatnonzero(m)
                lit = self._bins(polar_from(origin, heading, lp)[:, 1])
                mine = self._bins(polar_from(origin, heading, t.cloud[roi, :2])[:, 1])
                m[roi[np.isin(mine, lit)]] = False
            if m.any():
                plane.append(t.cloud[m])
        if len(lp):
            plane.append(np.column_stack([lp, np.full(len(lp), h)]))
        return np.concatenate(plane) if plane else _NO_PLANE

    def _output(self, t: _Track, origin: np.ndarray, heading: float) -> FusedTrack:
        lo, hi = self.config.body_band_m
        parts = []
        if t.cloud is not None:
            m = (t.cloud[:, 2] >= lo) & (t.cloud[:, 2] <= hi)
            parts.append(t.cloud[m, :2])
        if t.lidar_points is not None:
            parts.append(t.lidar_points)
        fp = np.concatenate(parts) if parts else np.zeros((0, 2))
        pp = self._plane_points(t, origin, heading) if self.want_plane_points else _NO_PLANE
        return FusedTrack(t.id, t.ekf.xy, t.ekf.P, t.lidar, t.camera, t.cloud, fp, pp, t.hits)
