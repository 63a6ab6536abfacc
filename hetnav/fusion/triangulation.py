"""Motion stereo for camera-only obstacles: bearing-only triangulation of an object's outline.

Monocular depth is weakest exactly where the LiDAR cannot help: an overhang or a slab floating
above the floor has no floor contact for the net to lean on, and the trained Monodepth puts
such objects at the depth of what lies behind them (the depth model card). The camera still
measures their *bearing* well, and the robot moves: the same vertical edge of an obstacle seen
from several camera positions lies on several rays, and where the rays meet is where the edge
is, whatever the net says about depth. That is bearing-only triangulation with the robot's own
motion as the baseline (odometry and AMCL give the camera centres).

Rays
----
For each camera object the leftmost and rightmost image columns of its pixels give two
horizontal viewing rays in the world frame, from the camera centre ``o`` with unit direction
``d``: the outline's left and right edges. An edge whose column touches the image border is
not the object's edge (the image cut it) and gives no ray.

Least squares
-------------
A ray constrains the point ``X`` perpendicular to itself: with ``n`` the ray's unit normal,
``n . (X - o) = e``, residual ``e`` of standard deviation ``sigma_i = sigma_b |X - o|`` for a
bearing sigma ``sigma_b``. The weighted least-squares point solves

``A X = b``,  ``A = sum_i w_i (I - d_i d_i^T)``,  ``b = sum_i w_i (I - d_i d_i^T) o_i``,
``w_i = 1 / sigma_i^2``,

and its covariance is ``A^-1`` (``I - d d^T = n n^T``). The weights need ``|X - o_i|``, so the
point is solved unweighted first, then once more weighted. Near-parallel rays (no baseline
across them) leave ``A`` nearly singular along the rays: the covariance's spread along the
current viewing ray, ``sigma_along``, says how much the estimate is worth, and an estimate is
used only when ``sigma_along`` is small against its range. The rays must also agree
(``chi^2 = sum_i w_i e_i^2`` within ``3^2`` per degree of freedom, ``N - 2`` of them) and the
point must lie in front of every camera centre.

Using it
--------
:class:`OutlineCorrector` runs before fusion, on the camera objects of each frame. It follows
each object from frame to frame by bearing overlap seen from the camera centre (the viewing
rays are right even where the depth is not, so a cloud put at the wrong depth still covers
the right bearings) and collects its edge rays. Once an edge is triangulated well enough it
hands fusion the object with its cloud rescaled along the viewing rays about the camera
centre (the complementary correction's move, :func:`complementary_correct`) by one factor,
:func:`outline_scale`: the edges' triangulated ranges over the cloud's own ranges at the
edges' bearings. Monocular depth errs in scale, so the net keeps what it is good at, the
object's shape in relative depth (a box's near corner stays in front of the line between its
silhouette edges), and the motion stereo gives the scale. The cloud keeps its pixels' rays,
so its heights follow the corrected ranges, and with them whether the LiDAR plane crosses
it: a floating slab that the net put at the wall's depth, and so smeared down into the scan
plane, is lifted back out of it, and is no longer taken for the wall the map holds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from hetnav.fusion.measurements import CameraObject, complementary_correct, polar_from

__all__ = [
    "EdgeEstimate",
    "OutlineCorrector",
    "OutlineTriangulator",
    "outline_scale",
    "triangulate_rays",
]

#: chi^2 per degree of freedom above which the rays do not meet at one point
CHI2_PER_DOF = 9.0
#: a cloud's range at an edge: its points within this share of its bearing width of the edge
EDGE_BAND = 0.1
#: ... and at least this many points, the nearest in bearing
EDGE_MIN_POINTS = 5


@dataclass(frozen=True)
class EdgeEstimate:
    """A triangulated edge: ``xy (2,)`` world, ``cov (2, 2)``, ``rays`` used, ``chi2``."""

    xy: np.ndarray
    cov: np.ndarray
    rays: int
    chi2: float

    def sigma_along(self, origin_xy: np.ndarray) -> float:
        """Standard deviation of the estimate along the ray from ``origin_xy`` to it [m]."""
        d = self.xy - np.asarray(origin_xy, dtype=np.float64)
        n = math.hypot(d[0], d[1])
        if n <= 1e-9:
            return math.inf
        d = d / n
        return float(math.sqrt(max(float(d @ self.cov @ d), 0.0)))


def _solve(o: np.ndarray, d: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Weighted least-squares meeting point of rays ``o + t d``: ``(X, A)`` or None."""
    # I - d d^T per ray, weighted and summed
    P = np.eye(2)[None] - d[:, :, None] * d[:, None, :]
    A = np.einsum("i,ijk->jk", w, P)
    b = np.einsum("i,ijk,ik->j", w, P, o)
    if np.linalg.cond(A) > 1e12:
        return None
    return np.linalg.solve(A, b), A


def triangulate_rays(
    origins: np.ndarray, dirs: np.ndarray, sigma_b: np.ndarray | float
) -> EdgeEstimate | None:
    """Where horizontal rays ``origins (N, 2) + t dirs (N, 2)`` meet (module docstring).

    ``sigma_b``: bearing sigma of each ray [rad] (a scalar or ``(N,)``). Returns None when
    fewer than 3 rays are given, the rays do not meet in front of every origin, or they
    disagree (chi^2 per degree of freedom above ``CHI2_PER_DOF``)."""
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 2)
    n = len(o)
    if n < 3:
        return None
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    sb = np.broadcast_to(np.asarray(sigma_b, dtype=np.float64), (n,))
    first = _solve(o, d, np.ones(n))
    if first is None:
        return None
    X = first[0]
    for _ in range(2):  # the weights need the ranges, which need the point
        r = np.maximum(np.linalg.norm(X - o, axis=1), 0.05)
        sol = _solve(o, d, 1.0 / (sb * r) ** 2)
        if sol is None:
            return None
        X, A = sol
    t = np.einsum("ij,ij->i", X - o, d)
    if (t <= 0.05).any():
        return None  # behind (or at) a camera centre
    r = np.maximum(np.linalg.norm(X - o, axis=1), 0.05)
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1)
    e = np.einsum("ij,ij->i", X - o, nrm)
    chi2 = float(np.sum((e / (sb * r)) ** 2))
    if chi2 > CHI2_PER_DOF * (n - 2):
        return None
    return EdgeEstimate(X, np.linalg.inv(A), n, chi2)


def _fit(rays: list[tuple[np.ndarray, np.ndarray, float]]) -> EdgeEstimate | None:
    """:func:`triangulate_rays` over ``(origin, direction, sigma_b)`` records."""
    o, d, s = zip(*rays, strict=True)
    return triangulate_rays(np.array(o), np.array(d), np.array(s))


class OutlineTriangulator:
    """The left and right edge rays of one object over its last ``window`` camera frames."""

    def __init__(self, window: int) -> None:
        self.window = window
        self._rays: tuple[deque, deque] = (deque(maxlen=window), deque(maxlen=window))
        self.edges: list[EdgeEstimate | None] = [None, None]

    def add(
        self,
        origin_xy: np.ndarray,
        edge_dirs: np.ndarray,
        edge_ok: np.ndarray,
        sigma_b: float,
    ) -> None:
        """One frame: the camera centre, the ``(2, 2)`` left/right ray directions and which
        of them are the object's own edges; re-triangulates the edges that got a ray (an
        edge that got none keeps its estimate: the obstacle is static)."""
        o = np.asarray(origin_xy, dtype=np.float64)
        for k in range(2):
            if not edge_ok[k]:
                continue
            self._rays[k].append((o.copy(), np.asarray(edge_dirs[k], dtype=np.float64), sigma_b))
            q = self._rays[k]
            est = _fit(list(q))
            if est is None and len(q) >= 6:
                # the outline changed (a part came into view, the mask grew): the recent half
                recent = list(q)[len(q) // 2 :]
                est = _fit(recent)
                if est is not None:
                    q.clear()
                    q.extend(recent)
            self.edges[k] = est

    def usable(self, origin_xy: np.ndarray, max_frac: float, max_m: float) -> list[EdgeEstimate]:
        """The edges worth using from ``origin_xy``: ``sigma_along <= min(max_frac * range,
        max_m)``, left first."""
        out = []
        o = np.asarray(origin_xy, dtype=np.float64)
        for e in self.edges:
            if e is None:
                continue
            r = float(np.linalg.norm(e.xy - o))
            if e.sigma_along(o) <= min(max_frac * r, max_m):
                out.append(e)
        return out


def outline_scale(
    cloud: np.ndarray, origin_xy: np.ndarray, edges: list[EdgeEstimate]
) -> float | None:
    """The factor that takes ``cloud (N, 3)`` along its viewing rays from ``origin_xy`` onto
    the triangulated ``edges``: per edge, its range over the median range of the cloud's
    points at the edge's bearing (those within ``EDGE_BAND`` of the cloud's bearing width,
    at least the ``EDGE_MIN_POINTS`` nearest in bearing), averaged with the edges' inverse
    variances along the ray. None without an edge."""
    if not edges or not len(cloud):
        return None
    o = np.asarray(origin_xy, dtype=np.float64)
    q = np.asarray(cloud, dtype=np.float64)[:, :2] - o
    r = np.hypot(q[:, 0], q[:, 1])
    b = np.arctan2(q[:, 1], q[:, 0])
    num = den = 0.0
    for e in edges:
        d = e.xy - o
        be = math.atan2(d[1], d[0])
        wrapped = np.mod(b - be + math.pi, 2 * math.pi)
        rel = np.abs(wrapped - math.pi)
        band = max(EDGE_BAND * float(np.ptp(wrapped)), 1e-3)
        near = rel <= band
        if near.sum() < EDGE_MIN_POINTS:
            near = np.argsort(rel)[:EDGE_MIN_POINTS]
        r_net = float(np.median(r[near]))
        if r_net <= 1e-6:
            continue
        w = 1.0 / max(e.sigma_along(o), 1e-3) ** 2
        num += w * math.hypot(d[0], d[1]) / r_net
        den += w
    return num / den if den > 0 else None


def _bearing_interval(origin_xy: np.ndarray, cloud: np.ndarray, ref: float) -> tuple[float, float]:
    """Bearing interval of ``cloud`` seen from ``origin_xy``, relative to ``ref`` (no wrap)."""
    b = polar_from(origin_xy, ref, cloud[:, :2])[:, 1]
    return float(b.min()), float(b.max())


@dataclass
class _Outline:
    tri: OutlineTriangulator
    cloud: np.ndarray  # the object's latest cloud as measured (its bearings are right)
    misses: int = 0


class OutlineCorrector:
    """Motion stereo for camera objects, frame by frame (module docstring).

    Parameters
    ----------
    window : edge rays kept per object (camera frames)
    max_frac, max_sigma_m : an edge is used when its sigma along the viewing ray is at most
        ``min(max_frac * range, max_sigma_m)``
    heading_sigma_rad : bearing noise of a ray beyond its pixel's (the pose estimate's)
    miss_limit : frames an object may go unseen before its rays are forgotten
    min_overlap : bearing overlap, as a share of the narrower interval, that makes an
        object of this frame the same as one of the last
    """

    def __init__(
        self,
        window: int,
        max_frac: float,
        max_sigma_m: float,
        heading_sigma_rad: float,
        miss_limit: int,
        min_overlap: float = 0.5,
    ) -> None:
        self.window = window
        self.max_frac = max_frac
        self.max_sigma_m = max_sigma_m
        self.heading_sigma_rad = heading_sigma_rad
        self.miss_limit = miss_limit
        self.min_overlap = min_overlap
        self.outlines: list[_Outline] = []

    def _match(self, obj: CameraObject, taken: set[int]) -> int | None:
        o = obj.camera_xy
        ref = float(polar_from(o, 0.0, obj.cloud[:, :2].mean(axis=0)[None])[0, 1])
        lo, hi = _bearing_interval(o, obj.cloud, ref)
        best, best_f = None, self.min_overlap
        for k, ol in enumerate(self.outlines):
            if k in taken:
                continue
            tlo, thi = _bearing_interval(o, ol.cloud, ref)
            f = (min(hi, thi) - max(lo, tlo)) / max(min(hi - lo, thi - tlo), 1e-3)
            if f >= best_f:
                best, best_f = k, f
        return best

    def correct(
        self,
        objects: list[CameraObject],
        lidar_xy: np.ndarray,
        heading: float,
        plane_z: float,
        roi_half_m: float,
        min_sigma_m: float,
    ) -> list[CameraObject]:
        """This frame's objects, each with its cloud on its triangulated outline where it
        has one (``measured`` the object as it came, ``sigma_m`` the estimate's sigma along
        the ray)."""
        out = []
        taken: set[int] = set()
        for obj in objects:
            if obj.edge_dirs is None or obj.edge_ok is None or not len(obj.cloud):
                out.append(obj)
                continue
            k = self._match(obj, taken)
            if k is None:
                self.outlines.append(_Outline(OutlineTriangulator(self.window), obj.cloud))
                k = len(self.outlines) - 1
            taken.add(k)
            ol = self.outlines[k]
            ol.cloud, ol.misses = obj.cloud, 0
            sigma_b = math.hypot(obj.edge_sigma_rad, self.heading_sigma_rad)
            ol.tri.add(obj.camera_xy, obj.edge_dirs, obj.edge_ok, sigma_b)
            edges = ol.tri.usable(obj.camera_xy, self.max_frac, self.max_sigma_m)
            scale = outline_scale(obj.cloud, obj.camera_xy, edges)
            if scale is None:
                out.append(obj)
                continue
            cloud = complementary_correct(obj.cloud, obj.camera_xy, obj.camera_z, scale, 0.0)
            roi = np.abs(cloud[:, 2] - plane_z) <= roi_half_m
            target = cloud[roi] if roi.any() else cloud
            z = polar_from(lidar_xy, heading, target[:, :2].mean(axis=0)[None])[0]
            sigma = max(max(e.sigma_along(obj.camera_xy) for e in edges), min_sigma_m)
            out.append(
                replace(
                    obj,
                    cloud=cloud,
                    roi=roi,
                    z=z,
                    in_plane=bool(roi.any()),
                    sigma_m=sigma,
                    measured=obj,
                )
            )
        keep = []
        for k, ol in enumerate(self.outlines):
            if k not in taken:
                ol.misses += 1
            if ol.misses < self.miss_limit:
                keep.append(ol)
        self.outlines = keep
        return out
