"""Measurements for fusion: LiDAR clusters and camera obstacle clouds, in the world frame.

LiDAR: the scan is cut into clusters wherever consecutive beams jump in range (or a beam has
no return); scan points the static map explains (within ``static_tolerance_m`` of an occupied
map cell) are dropped first, so what remains are obstacles the map does not know (the paper
compares the LRF with the initial map). Each cluster gives its centroid as a range-bearing
measurement from the LiDAR, and its nearest range (the near surface).

Camera: each obstacle instance's pixels are back-projected with their depth (Eq. 6), moved to
the world frame, gridded at 4 cm and radius-filtered (Fig. 5). The competitive measurement is
the centroid of the points inside the ROI of +-12 cm about the LiDAR plane; an obstacle with
no points there (entirely below or above the plane) is measured by its whole cloud's centroid
and can only ever be a camera-only track.

Floor contact (``FusionConfig.floor_contact``; off in closed loop, and
``hetnav.episode.FLOOR_CONTACT`` says why): the floor is the plane ``z = 0`` of the world
frame and the camera's height above it is known, so the ray through an image pixel below the
horizon meets the floor at a known horizontal range. An obstacle rests
on the floor or floats above it; either way the lowest of its pixels in an image column is
where it is nearest the floor in that column, and its visible surface at floor height lies
there, at that pixel's floor range (a box's front edge, a leg's foot), never behind it:
what is behind a contact and at floor height is under the obstacle, out of sight. Monocular
depth breaks this for low and thin obstacles: the trained Monodepth gives a low box's or a
slab's pixels the depth of the floor around them, which back-projects them onto the floor,
smeared over metres behind the obstacle along their rays (office-4 seed 62: a slab 5 to
28 cm above the floor at x = 3.7-4.1 m became a cloud from x = 3.7 to 6.8 m at heights of
-0.06 to 0.08 m; seed 54: a low box at x = 6.5-7.2 m, one from 6.5 to 9.2 m), and the
footprint closes a door the obstacle leaves open. With the option, an obstacle pixel whose
point lies below ``floor_band_m`` and farther than the floor range of its column's lowest
pixel (taken ``FLOOR_CONTACT_SLACK_PX`` rows up, which absorbs the rows' quantisation and a
mask's ragged rim) is dropped before gridding: what is left of a smeared object is its
contact line, where it is. The outline's edges and rims stay those of the whole mask.

On 100 images of the stereo test split, with instances as the connected components of the
obstacle labels, it drops 0.1 % of the obstacle pixels of the ground-truth depth, all in
their lowest 5 cm (a chair's foot that shows behind a nearer foot, the base of an object that
one component merges with a nearer one), and 7.2 % of those of the trained depth, whose
relative error is 1.95 on average (median 0.42) against 0.81 (0.20) for the pixels it keeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from hetnav.config import FusionConfig
from hetnav.geometry import back_project, transform_points
from hetnav.perception.pointcloud import filter_cloud
from hetnav.types import CameraIntrinsics, LaserScan, OccupancyGrid, Pose2D

__all__ = [
    "CameraObject",
    "LidarCluster",
    "StaticMapFilter",
    "camera_objects",
    "cluster_scan",
    "complementary_correct",
    "lidar_origin",
    "polar_from",
    "scan_points",
]


def polar_from(origin_xy: np.ndarray, heading: float, pts_xy: np.ndarray) -> np.ndarray:
    """``(N, 2)`` range [m] and bearing [rad, wrapped] of world points from a sensor at
    ``origin_xy`` facing ``heading``."""
    d = np.asarray(pts_xy, dtype=np.float64).reshape(-1, 2) - np.asarray(origin_xy)
    r = np.hypot(d[:, 0], d[:, 1])
    b = np.mod(np.arctan2(d[:, 1], d[:, 0]) - heading + np.pi, 2 * np.pi) - np.pi
    return np.stack([r, b], axis=-1)


class StaticMapFilter:
    """Distance from world points to the nearest occupied cell of a static map.

    A scan point is the map's (``explained``) within ``tolerance_m`` of an occupied cell,
    plus ``tolerance_per_m`` per metre of its range when the range is given: an error in the
    estimated heading moves a return sideways by its range times that error, most visibly at
    far walls seen at grazing incidence (0 gives a fixed tolerance).
    """

    def __init__(self, grid: OccupancyGrid, tolerance_m: float, tolerance_per_m: float = 0.0):
        self.grid = grid
        self.tolerance_m = tolerance_m
        self.tolerance_per_m = tolerance_per_m
        occ = grid.occupied()
        self._dist = (
            ndimage.distance_transform_edt(~occ) * grid.resolution
            if occ.any()
            else np.full(occ.shape, np.inf)
        )

    def explained(self, pts_xy: np.ndarray, range_m: np.ndarray | None = None) -> np.ndarray:
        """``(N,) bool``: points within the tolerance of the map's occupied cells (points
        off the map count as unexplained); ``range_m (N,)``: their ranges from the sensor."""
        cells = self.grid.world_to_cell(pts_xy)
        inside = self.grid.in_bounds(cells)
        out = np.zeros(len(cells), dtype=bool)
        c = cells[inside]
        # distance from the cell centre, less half a cell diagonal (the cell's extent)
        d = self._dist[c[:, 1], c[:, 0]] - self.grid.resolution * math.sqrt(0.5)
        tol = self.tolerance_m
        if range_m is not None and self.tolerance_per_m > 0:
            tol = tol + self.tolerance_per_m * np.asarray(range_m, dtype=np.float64)[inside]
        out[inside] = d <= tol
        return out


def lidar_origin(pose: Pose2D, T_base_lidar: np.ndarray) -> np.ndarray:
    """``(2,)`` world position of the LiDAR of a robot at ``pose``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    t = np.asarray(T_base_lidar)[:2, 3]
    return np.array([pose.x + c * t[0] - s * t[1], pose.y + s * t[0] + c * t[1]])


def scan_points(
    scan: LaserScan, pose: Pose2D, T_base_lidar: np.ndarray, static: StaticMapFilter | None
) -> tuple[np.ndarray, np.ndarray]:
    """The valid returns that ``static`` does not explain: their beam indices ``(K,)`` and
    world points ``(K, 2)``."""
    r = scan.ranges.astype(np.float64)
    ang = scan.angles + pose.theta
    o = lidar_origin(pose, T_base_lidar)
    valid = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    beams = np.flatnonzero(valid)
    pts = np.stack([o[0] + r[beams] * np.cos(ang[beams]), o[1] + r[beams] * np.sin(ang[beams])], -1)
    if static is not None and len(pts):
        keep = ~static.explained(pts, r[beams])
        beams, pts = beams[keep], pts[keep]
    return beams, pts


@dataclass(frozen=True)
class LidarCluster:
    """A group of consecutive scan points: ``points (K, 2)`` world [m]."""

    points: np.ndarray
    centroid: np.ndarray  # (2,) world
    z: np.ndarray  # (2,) range, bearing of the centroid from the LiDAR
    near_range_m: float  # nearest point's range


def cluster_scan(
    scan: LaserScan,
    pose: Pose2D,
    T_base_lidar: np.ndarray,
    config: FusionConfig,
    static: StaticMapFilter | None = None,
    exclude: np.ndarray | None = None,
) -> list[LidarCluster]:
    """Clusters of scan points not explained by ``static`` (nor listed in ``exclude``, a set
    of beam indices), for a robot at ``pose``: runs of consecutive beams, cut where the range
    jumps by more than ``cluster_jump_m`` plus twice the beam spacing at that range."""
    r = scan.ranges.astype(np.float64)
    n = len(r)
    beams, pts_k = scan_points(scan, pose, T_base_lidar, static)
    valid = np.zeros(n, dtype=bool)
    valid[beams] = True
    if exclude is not None and len(exclude):
        valid[np.asarray(exclude, dtype=int)] = False
    pts = np.full((n, 2), np.nan)
    pts[beams] = pts_k
    nxt = np.roll(np.arange(n), -1)
    rr = np.where(np.isfinite(r), r, 0.0)  # unlinked anyway: `valid` excludes them
    gap = np.abs(rr - rr[nxt]) > config.cluster_jump_m + 2.0 * np.abs(scan.angle_increment) * rr
    link = valid & valid[nxt] & ~gap
    full_circle = abs(abs(scan.angle_increment) * n - 2 * math.pi) < 1e-6
    if not full_circle:
        link[-1] = False
    # runs of valid beams, each ending at a valid beam not linked to the next
    idx_valid = np.flatnonzero(valid)
    ends = np.flatnonzero(~link[idx_valid]) + 1
    clusters: list[list[int]] = [c.tolist() for c in np.split(idx_valid, ends) if len(c)]
    wraps = full_circle and len(clusters) > 1 and link[-1]
    if wraps and clusters[-1][-1] == n - 1 and clusters[0][0] == 0:
        clusters[0] = clusters.pop() + clusters[0]
    out = []
    origin = lidar_origin(pose, T_base_lidar)
    for idx in clusters:
        if len(idx) < config.cluster_min_points:
            continue
        p = pts[idx]
        cen = p.mean(axis=0)
        z = polar_from(origin, pose.theta, cen[None])[0]
        out.append(LidarCluster(p, cen, z, float(r[idx].min())))
    return out


@dataclass(frozen=True)
class RimRays:
    """Rays through one horizontal rim of an object's outline (``CameraObject.rims``), from
    the camera centre: ``dirs (M, 2)`` world unit directions of their horizontal parts and
    ``slopes (M,)`` their rise per metre of horizontal range (negative below the camera),
    ordered by image column. A rim at height ``h`` relative to the camera lies at horizontal
    range ``h / slope`` along each ray."""

    dirs: np.ndarray
    slopes: np.ndarray


@dataclass(frozen=True)
class CameraObject:
    """One obstacle seen by the camera, its filtered cloud in the world frame.

    cloud : (N, 3) world points after gridding and the radius filter
    roi : (N,) bool, points within the ROI about the LiDAR plane
    z : (2,) range, bearing (from the LiDAR) of the ROI centroid, or of the whole cloud's
        horizontal centroid when the ROI is empty
    in_plane : whether the ROI holds points (the LiDAR plane crosses the obstacle)
    camera_xy : (2,) the camera centre, where the cloud's viewing rays start
    camera_z : height of the camera centre [m]
    instance : the label of the pixels it came from
    edge_dirs : (2, 2) world unit directions of the horizontal viewing rays through the left
        and right outer boundaries of the object's pixels (its outline's edges), or None
    edge_ok : (2,) bool, which of them are the object's own edges: not cut by the image
        border nor next to another obstacle that may hide part of it
    edge_sigma_rad : bearing sigma of an edge ray (pixel quantisation and mask noise)
    pixel_rad : the angle one pixel spans [rad]
    rims : the rays through the object's lower and upper outline, ``(bottom, top)``, each a
        :class:`RimRays` or None: per image column, the ray through the outer boundary of
        its lowest (highest) pixel, where that boundary is the object's own (not the image
        border, no other obstacle's pixel next to it) and at least ``RIM_MIN_PX`` pixels off
        the camera's horizon; only the longest run of columns whose rows step by at most
        ``RIM_JUMP_PX``, and only when it holds ``RIM_RUN_SHARE`` of them (one straight rim,
        not a chair's seat and post). Motion stereo triangulates their height
        (:class:`~hetnav.fusion.triangulation.RimTriangulator`)
    sigma_m : with ``measured``, the range sigma of the cloud [m] (else the depth source's
        error curve gives it)
    measured : the object as the depth source gave it, when this one's cloud was moved onto
        its outline triangulated across frames (:mod:`hetnav.fusion.triangulation`)
    anchors : with ``measured``, ``(K, 2)`` world points of the triangulated edges and rims
        the cloud was moved onto (where motion stereo put the object, whatever the cloud's
        own spread along its rays)
    """

    cloud: np.ndarray
    roi: np.ndarray
    z: np.ndarray
    in_plane: bool
    depth_m: float
    camera_xy: np.ndarray
    camera_z: float
    instance: int
    edge_dirs: np.ndarray | None = None
    edge_ok: np.ndarray | None = None
    edge_sigma_rad: float = math.inf
    pixel_rad: float = 0.0
    rims: tuple[RimRays | None, RimRays | None] = (None, None)
    sigma_m: float | None = None
    measured: CameraObject | None = None
    anchors: np.ndarray | None = None

    @classmethod
    def from_cloud(
        cls,
        cloud: np.ndarray,
        camera_xy: np.ndarray,
        camera_z: float,
        origin: np.ndarray,
        heading: float,
        *,
        plane_z: float,
        roi_half_m: float,
        instance: int = 0,
    ) -> CameraObject:
        """An object of a world ``cloud (N, 3)`` as it stands, seen from the camera centre
        ``(camera_xy, camera_z)`` (no gridding, no outline, no rims): its ROI within
        ``roi_half_m`` of the scan plane at ``plane_z``, and ``z`` from the LiDAR at
        ``origin`` with the robot's ``heading``. For clouds that come from elsewhere than
        :func:`camera_objects` (tests, a user's own perception)."""
        c = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
        cam = np.asarray(camera_xy, dtype=np.float64)
        roi = np.abs(c[:, 2] - plane_z) <= roi_half_m
        centre = (c[roi] if roi.any() else c)[:, :2].mean(axis=0)
        return cls(
            cloud=c,
            roi=roi,
            z=polar_from(np.asarray(origin, dtype=np.float64), heading, centre[None])[0],
            in_plane=bool(roi.any()),
            depth_m=float(np.hypot(*(c[:, :2].mean(axis=0) - cam))),
            camera_xy=cam.copy(),
            camera_z=float(camera_z),
            instance=instance,
        )

    @property
    def triangulated(self) -> bool:
        """The cloud was moved onto its triangulated outline (``measured`` holds the net's)."""
        return self.measured is not None


def camera_objects(
    depth: np.ndarray,
    instances: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    pose: Pose2D,
    T_base_lidar: np.ndarray,
    config: FusionConfig,
) -> list[CameraObject]:
    """Filtered world clouds of every instance (``instances (H, W)`` values >= 0)."""
    inst = np.asarray(instances)
    origin = lidar_origin(pose, T_base_lidar)
    plane = T_base_lidar[2, 3]
    out = []
    d_all = np.asarray(depth)
    v, u, ids = _obstacle_pixels(inst, d_all)
    if not len(v):
        return out
    # every obstacle pixel back-projected at once (Eq. 6), then split per instance
    cam = back_project(np.stack([u, v], axis=-1), d_all[v, u], intrinsics)
    world = transform_points(T_world_camera, cam)
    # the floor contact drops points, not pixels: the outline (edges, rims) stays the mask's
    keep = (
        ~behind_floor_contact(u, v, ids, world, intrinsics, T_world_camera, config.floor_band_m)
        if config.floor_contact
        else None
    )
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    for a, b in zip(starts, ends, strict=True):
        i = int(ids[a])
        k = slice(a, b) if keep is None else np.flatnonzero(keep[a:b]) + a
        cloud = filter_cloud(world[k], config.grid_m, config.radius_m, config.min_neighbors)
        if len(cloud) < config.min_cloud_points:
            continue
        dirs, ok = _edge_rays(u[a:b], v[a:b], i, inst, intrinsics, T_world_camera)
        roi = np.abs(cloud[:, 2] - plane) <= config.roi_half_m
        target = cloud[roi] if roi.any() else cloud
        z = polar_from(origin, pose.theta, target[:, :2].mean(axis=0)[None])[0]
        if z[0] > config.max_range_m:
            continue
        out.append(
            CameraObject(
                cloud=cloud,
                roi=roi,
                z=z,
                in_plane=bool(roi.any()),
                depth_m=float(np.median(cam[k, 2])),
                camera_xy=T_world_camera[:2, 3].copy(),
                camera_z=float(T_world_camera[2, 3]),
                instance=i,
                edge_dirs=dirs,
                edge_ok=ok,
                edge_sigma_rad=EDGE_SIGMA_PX / intrinsics.fx,
                pixel_rad=1.0 / intrinsics.fy,
                rims=_rim_rays(u[a:b], v[a:b], i, inst, intrinsics, T_world_camera),
            )
        )
    return out


def _obstacle_pixels(inst: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows, columns and instances ``(N,)`` of the pixels of ``inst >= 0`` with a finite
    positive depth, grouped by instance (ascending) and in raster order within each: what a
    stable sort of ``np.nonzero``'s pixels by instance gives, by one counting pass."""
    inst = np.ascontiguousarray(inst)
    if inst.dtype.kind not in "iu":
        raise ValueError(f"instances must be integers, got {inst.dtype}")
    depth = np.ascontiguousarray(depth)
    if depth.shape != inst.shape:
        raise ValueError(f"depth {depth.shape} and instances {inst.shape} differ in shape")
    top = int(inst.max(initial=-1))
    return _pixels_by_instance(inst.astype(np.int64, copy=False), depth, top + 1)


@numba.njit(cache=True)
def _pixels_by_instance(
    inst: np.ndarray, depth: np.ndarray, n_ids: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = inst.shape
    count = np.zeros(n_ids + 1, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            i = inst[r, c]
            d = depth[r, c]
            if i >= 0 and d > 0 and np.isfinite(d):
                count[i + 1] += 1
    for i in range(n_ids):
        count[i + 1] += count[i]
    n = count[n_ids]
    v = np.empty(n, dtype=np.int64)
    u = np.empty(n, dtype=np.int64)
    ids = np.empty(n, dtype=inst.dtype)
    for r in range(h):
        for c in range(w):
            i = inst[r, c]
            d = depth[r, c]
            if i >= 0 and d > 0 and np.isfinite(d):
                j = count[i]
                v[j], u[j], ids[j] = r, c, i
                count[i] += 1
    return v, u, ids


#: rows above an object's lowest pixel in a column at which its floor contact is taken
FLOOR_CONTACT_SLACK_PX = 1.5


def behind_floor_contact(
    u: np.ndarray,
    v: np.ndarray,
    ids: np.ndarray,
    world: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    band_m: float,
) -> np.ndarray:
    """Which obstacle pixels ``(u, v)`` of instances ``ids``, back-projected to ``world
    (N, 3)``, lie on the floor behind their object's floor contact (module docstring, *Floor
    contact*): below ``band_m`` and farther (horizontal range from the camera) than where the
    ray through their column's lowest pixel of the same instance, ``FLOOR_CONTACT_SLACK_PX``
    rows up, meets the plane ``z = 0``. A column whose lowest pixel looks at or above the
    horizon has no contact and drops nothing."""
    u = np.asarray(u, dtype=np.int64)
    v = np.asarray(v, dtype=np.int64)
    ids = np.asarray(ids, dtype=np.int64)
    low = world[:, 2] < band_m
    if not low.any():
        return low
    # the lowest row of each (instance, column)
    key = ids * (int(u.max()) + 1) + u
    uniq, inv = np.unique(key, return_inverse=True)
    bottom = np.full(len(uniq), -1, dtype=np.int64)
    np.maximum.at(bottom, inv, v)
    uv = np.stack([u, bottom[inv] - FLOOR_CONTACT_SLACK_PX], axis=-1)
    ray = back_project(uv, np.ones(len(u)), intrinsics) @ T_world_camera[:3, :3].T
    c = T_world_camera[:3, 3]
    down = ray[:, 2] < 0.0
    # horizontal range at which each contact ray meets the floor (inf at or above the horizon)
    contact = np.full(len(u), np.inf)
    contact[down] = c[2] / -ray[down, 2] * np.hypot(ray[down, 0], ray[down, 1])
    return low & (np.hypot(world[:, 0] - c[0], world[:, 1] - c[1]) > contact)


#: bearing sigma of an outline edge [px]: half a pixel of quantisation plus mask noise
EDGE_SIGMA_PX = 1.0
#: a rim ray this close to the camera's horizon [px] says little about range: left out
RIM_MIN_PX = 3.0
#: a rim's row may step this much [px] from one column to the next ...
RIM_JUMP_PX = 2
#: ... and its longest such run must hold this share of the columns that own their rim
RIM_RUN_SHARE = 0.6


@numba.njit(cache=True)
def _rim_columns(
    u: np.ndarray, v: np.ndarray, label: int, inst: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One object's columns ``(C,)`` ascending, the row of its lowest (largest ``v``) and
    highest pixel in each, and for each of the two rims whether the two rows beyond it are
    inside the image and hold no other obstacle (``inst`` below 0 or ``label``)."""
    h, w = inst.shape
    low = np.full(w, -1, dtype=np.int64)
    high = np.full(w, h, dtype=np.int64)
    for i in range(len(u)):
        c = u[i]
        if v[i] > low[c]:
            low[c] = v[i]
        if v[i] < high[c]:
            high[c] = v[i]
    n = 0
    for c in range(w):
        if low[c] >= 0:
            n += 1
    cols = np.empty(n, dtype=np.int64)
    lo = np.empty(n, dtype=np.int64)
    hi = np.empty(n, dtype=np.int64)
    ok_lo = np.ones(n, dtype=np.bool_)
    ok_hi = np.ones(n, dtype=np.bool_)
    j = 0
    for c in range(w):
        if low[c] < 0:
            continue
        cols[j], lo[j], hi[j] = c, low[c], high[c]
        for k in (1, 2):
            for row, ok in ((low[c] + k, ok_lo), (high[c] - k, ok_hi)):
                if row < 0 or row >= h:
                    ok[j] = False
                else:
                    lab = inst[row, c]
                    if lab >= 0 and lab != label:
                        ok[j] = False
        j += 1
    return cols, lo, hi, ok_lo, ok_hi


def _rim_rays(
    u: np.ndarray,
    v: np.ndarray,
    label: int,
    inst: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
) -> tuple[RimRays | None, RimRays | None]:
    """``CameraObject.rims`` of one object's pixels ``(u, v)``."""
    cols, low, high, ok_low, ok_high = _rim_columns(
        np.asarray(u, dtype=np.int64), np.asarray(v, dtype=np.int64), int(label), inst
    )
    o = T_world_camera[:3, 3]
    out: list[RimRays | None] = []
    for rows, step, ok in ((low, 1, ok_low), (high, -1, ok_high)):
        if not ok.any():
            out.append(None)
            continue
        px = np.stack([cols[ok].astype(np.float64), rows[ok] + 0.5 * step], axis=-1)
        d = transform_points(T_world_camera, back_project(px, np.ones(len(px)), intrinsics)) - o
        hor = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
        slopes = d[:, 2] / hor
        # one straight rim projects to a smooth curve: split where neighbouring columns
        # jump (a chair's seat and its post) and keep the longest run, if it is most of them
        c = cols[ok]
        jump = (np.diff(c) > 1) | (np.abs(np.diff(rows[ok])) > RIM_JUMP_PX)
        starts = np.r_[0, np.flatnonzero(jump) + 1]
        ends = np.r_[starts[1:], len(c)]
        k = int(np.argmax(ends - starts))
        run = np.zeros(len(c), dtype=bool)
        run[starts[k] : ends[k]] = True
        keep = run & (np.abs(slopes) >= RIM_MIN_PX / intrinsics.fy)
        if run.sum() < RIM_RUN_SHARE * len(c) or keep.sum() < 2:
            out.append(None)
            continue
        out.append(RimRays(d[keep, :2] / hor[keep, None], slopes[keep]))
    return out[0], out[1]


def _edge_rays(
    u: np.ndarray,
    v: np.ndarray,
    label: int,
    inst: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World directions ``(2, 2)`` of the horizontal rays through the outer boundary of the
    leftmost and rightmost pixel columns of one object, and ``(2,) bool``: whether each is
    the object's own edge: not at the image border, and every other obstacle beside it lies
    behind it (:func:`_passes_behind`), so that it cannot hide part of the object."""
    w = inst.shape[1]
    dirs = np.zeros((2, 2))
    ok = np.zeros(2, dtype=bool)
    o = T_world_camera[:2, 3]
    for k, (col, step) in enumerate(((int(u.min()), -1), (int(u.max()), 1))):
        rows = v[u == col]
        px = np.array([[col + 0.5 * step, float(np.median(rows))]])
        ray = transform_points(T_world_camera, back_project(px, np.ones(1), intrinsics))[0, :2] - o
        dirs[k] = ray / max(float(np.hypot(ray[0], ray[1])), 1e-12)
        nb = col + step
        if 0 <= nb < w and 0 <= col + 2 * step < w:
            side = np.concatenate([inst[rows, nb], inst[rows, col + 2 * step]])
            others = np.unique(side[(side >= 0) & (side != label)])
            ok[k] = all(_passes_behind(inst, int(x), col, rows) for x in others)
    return dirs, ok


#: rows above or below an object's end column within which an obstacle beside it must go on
#: for the object to be in front of it (:func:`_passes_behind`)
BEHIND_GAP_PX = 2


def _passes_behind(inst: np.ndarray, other: int, col: int, rows: np.ndarray) -> bool:
    """Whether obstacle ``other``, seen beside an object's end column ``col`` (its pixels
    there in ``rows``), goes on behind the object: it also holds pixels of ``col`` itself just
    above or just below the object's (within ``BEHIND_GAP_PX`` rows). An occluder's outline
    ends where the object appears; the outline of what lies behind runs on around it (a
    T-junction): a thin overhang seen against a crate has the crate above and below its end,
    and its end is its own. An obstacle that hides the object's end stops at it."""
    h = inst.shape[0]
    top, bottom = int(rows.min()), int(rows.max())
    above = inst[max(top - BEHIND_GAP_PX, 0) : top, col]
    below = inst[bottom + 1 : min(bottom + 1 + BEHIND_GAP_PX, h), col]
    return bool((above == other).any() or (below == other).any())


def complementary_correct(
    cloud: np.ndarray,
    origin_xy: np.ndarray,
    origin_z: float,
    scale: float | np.ndarray,
    dbearing: float,
) -> np.ndarray:
    """Move ``cloud (N, 3)`` along the viewing rays from the camera centre: scaled by
    ``scale`` (one factor, or one per point) and turned by ``dbearing`` about it
    (:mod:`hetnav.fusion.fuser`'s docstring)."""
    c, s = math.cos(dbearing), math.sin(dbearing)
    q = np.asarray(cloud, dtype=np.float64) - [origin_xy[0], origin_xy[1], origin_z]
    out = np.empty_like(q)
    out[:, 0] = scale * (c * q[:, 0] - s * q[:, 1])
    out[:, 1] = scale * (s * q[:, 0] + c * q[:, 1])
    out[:, 2] = scale * q[:, 2]
    return out + [origin_xy[0], origin_xy[1], origin_z]
