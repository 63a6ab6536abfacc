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
not the object's edge (the image cut it) and gives no ray; nor does one beside another
obstacle that may hide part of it. Another obstacle beside the edge is behind the object,
and the edge is the object's own, when it runs on past the edge's column above or below the
object (a T-junction: a thin overhang seen against a crate has the crate above and below
its ends; :func:`hetnav.fusion.measurements._passes_behind`).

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

Rims
----
An object straight ahead gives its vertical edges almost no parallax, and an overhang as wide
as the view has none in the image. Its horizontal rims still do: the lower (upper) boundary of
the object's pixels in each column is a ray that rises ``s`` per metre of horizontal range, so
a rim at height ``h`` relative to the camera lies at range ``rho = h / s`` along it. ``h`` is
unknown but one number for a straight horizontal rim (a slab's underside, a table's edge, a
box's base on the floor), and the robot's motion fixes it: with the wrong ``h`` the rim seen
in the latest frame, put at ``h / s`` along its rays, does not lie where each earlier frame saw
it. :class:`RimTriangulator` takes, for each earlier frame ``i``, up to ``RIM_COLUMNS`` points
``P = o + (h / s) d`` of the latest frame's rim, their bearing ``beta`` and range ``|P - o_i|``
from that frame's camera centre, and the range that frame's rim has at ``beta``,
``h / s_i(beta)`` (interpolated over its columns; points outside its bearings are left out;
``RIM_EARLIER`` earlier frames, spread over the window, among those whose camera centre lies
at least ``RIM_MIN_BASELINE_M`` from the latest one's: a frame from the same place has no
parallax and fits every height with zero residual; with enough such frames a height near
zero, whose points fall outside the views that do have a baseline, would win the search).
The residual ``e = |P - o_i| - h / s_i(beta)`` has the standard deviation ``sigma_e`` of the two
ranges' pixel errors (``rho^2 / |h|`` per unit of slope, ``RIM_SIGMA_PX`` pixels of it) and of
the camera centres' (``RIM_POSITION_SIGMA_M``). ``chi^2(h) = sum (e / sigma_e)^2`` is searched
over ``|h|`` on a log grid from ``RIM_HEIGHT_RANGE_M``, the minimum refined by a parabola, and
``sigma_h = sqrt(2 / chi2''(h))``. The rim is triangulated when the minimum lies inside the
grid, the rays agree (``chi^2`` within ``CHI2_PER_DOF`` per degree of freedom), at least
``RIM_MIN_FRAMES`` frames took part and ``sigma_h < |h|`` (a camera that stood still fits any
height); its estimate is the point at the latest frame's middle
column, with ``sigma_along = sqrt((rho sigma_h / h)^2 + (rho^2 / |h| sigma_s)^2)``. A rim that
is not at one height (a chair's legs and seat) disagrees and gives nothing.

Using it
--------
:class:`OutlineCorrector` runs before fusion, on the camera objects of each frame. It follows
each object from frame to frame by the overlap of its bearings and of its elevations seen
from the camera centre (the viewing rays are right even where the depth is not, so a cloud
put at the wrong depth still covers the right angles; the elevations keep a thin overhang
apart from the tall crates behind it, whose bearings it shares) and collects its edge rays
and its rims. Once an edge or a rim is triangulated
well enough it hands fusion the object with its cloud rescaled along the viewing rays about the
camera centre (the complementary correction's move, :func:`complementary_correct`) by one factor,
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

from hetnav.fusion.measurements import CameraObject, RimRays, complementary_correct, polar_from

__all__ = [
    "EdgeEstimate",
    "OutlineCorrector",
    "OutlineTriangulator",
    "RimTriangulator",
    "outline_scale",
    "triangulate_rays",
]

#: chi^2 per degree of freedom above which the rays do not meet at one point
CHI2_PER_DOF = 9.0
#: a cloud's range at an edge: its points within this share of its bearing width of the edge
EDGE_BAND = 0.1
#: ... and at least this many points, the nearest in bearing
EDGE_MIN_POINTS = 5


#: rims: points of the latest frame's rim compared with each earlier frame
RIM_COLUMNS = 7
#: ... the pixel error of a rim's boundary [px] ...
RIM_SIGMA_PX = 1.0
#: ... the error of a camera centre relative to another's (the pose estimate's) [m] ...
RIM_POSITION_SIGMA_M = 0.02
#: ... the rim heights relative to the camera searched [m] ...
RIM_HEIGHT_RANGE_M = (0.02, 3.0)
#: ... the frames a rim needs, and the earlier ones it is compared with (spread over them)
RIM_MIN_FRAMES = 4
RIM_EARLIER = 6
#: ... an earlier frame whose camera centre lies nearer than this to the latest one's has no
#: parallax against it and is left out (a robot that stands still, or turns on the spot) [m]
RIM_MIN_BASELINE_M = 0.05
#: heights searched on the log grid
RIM_GRID = 40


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
        o = np.asarray(origin_xy, dtype=np.float64)
        return [e for e in self.edges if _worth_using(e, o, max_frac, max_m)]


def _worth_using(e: EdgeEstimate | None, o: np.ndarray, max_frac: float, max_m: float) -> bool:
    """``e``'s sigma along the ray from ``o`` is at most ``min(max_frac * range, max_m)``."""
    if e is None:
        return False
    return e.sigma_along(o) <= min(max_frac * float(np.linalg.norm(e.xy - o)), max_m)


class RimTriangulator:
    """One horizontal rim of one object over its last ``window`` camera frames (module
    docstring, "Rims"). ``estimate`` holds the last good triangulation: the obstacle is
    static, so a frame that gives none keeps it."""

    def __init__(self, window: int, pixel_rad: float) -> None:
        self._frames: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=window)
        self.sigma_s = RIM_SIGMA_PX * pixel_rad
        self.estimate: EdgeEstimate | None = None
        self.height_m: float | None = None

    def add(self, origin_xy: np.ndarray, rim: RimRays | None) -> None:
        """One frame's camera centre and rim (None: not seen as its own this frame)."""
        if rim is None or len(rim.slopes) < 2:
            return
        o = np.asarray(origin_xy, dtype=np.float64).copy()
        sign = np.sign(np.median(rim.slopes))
        keep = np.sign(rim.slopes) == sign
        if keep.sum() < 2:
            return
        if self._frames and np.sign(self._frames[-1][2][0]) != sign:
            self._frames.clear()  # the rim crossed the horizon: not the same rim any more
        self._frames.append((o, rim.dirs[keep], rim.slopes[keep]))
        est = self._fit()
        if est is not None:
            self.estimate, self.height_m = est

    def _pairs(self):
        """The latest frame's sampled columns and, per earlier frame with a baseline to it,
        what it needs (None when fewer than ``RIM_MIN_FRAMES - 1`` have one)."""
        o_j, d_j, s_j = self._frames[-1]
        # the middle of its columns: seen from farther back, a point near the rim's ends
        # falls outside the rim for heights beyond the true one
        m = len(s_j)
        idx = np.unique(np.linspace(0.2 * (m - 1), 0.8 * (m - 1), RIM_COLUMNS).round().astype(int))
        earlier = []
        frames = [
            f for f in list(self._frames)[:-1] if np.hypot(*(f[0] - o_j)) >= RIM_MIN_BASELINE_M
        ]
        if len(frames) < RIM_MIN_FRAMES - 1:
            return None
        pick = np.unique(np.linspace(0, len(frames) - 1, min(RIM_EARLIER, len(frames))).round())
        for o_i, d_i, s_i in (frames[int(k)] for k in pick):
            ref = math.atan2(*d_i[len(d_i) // 2][::-1])
            b_i = np.mod(np.arctan2(d_i[:, 1], d_i[:, 0]) - ref + math.pi, 2 * math.pi) - math.pi
            order = np.argsort(b_i)
            earlier.append((o_i, ref, b_i[order], 1.0 / s_i[order]))
        return o_j, d_j[idx], 1.0 / s_j[idx], earlier

    def _chi2(self, h: np.ndarray, parts) -> tuple[np.ndarray, np.ndarray]:
        """``chi^2`` and the points it holds for each height of ``h (G,)``."""
        o_j, d_j, inv_j, earlier = parts
        h = np.asarray(h, dtype=np.float64)[:, None]
        rho_j = h * inv_j  # (G, C)
        P = o_j + rho_j[..., None] * d_j  # (G, C, 2)
        var_j = (rho_j**2 / np.abs(h) * self.sigma_s) ** 2 + 2 * RIM_POSITION_SIGMA_M**2
        total = np.zeros(len(h))
        n = np.zeros(len(h))
        for o_i, ref, b_i, inv_i in earlier:
            q = P - o_i
            beta = np.mod(np.arctan2(q[..., 1], q[..., 0]) - ref + math.pi, 2 * math.pi) - math.pi
            ok = (beta >= b_i[0]) & (beta <= b_i[-1])
            rho_i = h * np.interp(beta, b_i, inv_i)
            e = np.hypot(q[..., 0], q[..., 1]) - rho_i
            var = var_j + (rho_i**2 / np.abs(h) * self.sigma_s) ** 2
            total += np.where(ok, e**2 / var, 0.0).sum(axis=1)
            n += ok.sum(axis=1)
        return total, n

    def _fit(self) -> tuple[EdgeEstimate, float] | None:
        if len(self._frames) < RIM_MIN_FRAMES:
            return None
        parts = self._pairs()
        if parts is None:
            return None
        sign = float(np.sign(1.0 / parts[2][0]))
        lo, hi = RIM_HEIGHT_RANGE_M
        grid = sign * np.geomspace(lo, hi, RIM_GRID)
        chi2s, n = self._chi2(grid, parts)
        if n.max() < 2 * RIM_MIN_FRAMES:
            return None
        # like with like: a height that puts points outside an earlier view is judged by the
        # mean over the points it keeps (it must keep half of them)
        c = chi2s * n.max() / np.maximum(n, 1.0)
        c[n < 0.5 * n.max()] = np.inf
        k = int(np.argmin(c))
        if not np.isfinite(c[k - 1 : k + 2]).all():
            return None
        if k == 0 or k == len(grid) - 1:
            return None  # no minimum inside the heights searched
        h0, h1, h2 = grid[k - 1 : k + 2]
        c0, c1, c2 = c[k - 1 : k + 2]
        # the parabola through the three points about the minimum (unequally spaced)
        d01, d12 = (c1 - c0) / (h1 - h0), (c2 - c1) / (h2 - h1)
        curv = 2.0 * (d12 - d01) / (h2 - h0)  # its second derivative
        if curv <= 0:
            return None
        h = float(0.5 * (h0 + h1) - d01 / curv)  # where its slope is zero
        chi2_a, m_a = self._chi2(np.array([h]), parts)
        chi2, m = float(chi2_a[0]), int(m_a[0])
        if m < 2 * RIM_MIN_FRAMES or chi2 > CHI2_PER_DOF * (m - 1):
            return None
        sigma_h = math.sqrt(2.0 / curv)
        if sigma_h >= abs(h):
            return None  # the rays fit any height: no baseline across them
        o_j, d_j, inv_j, _ = parts
        mid = len(inv_j) // 2
        rho = h * float(inv_j[mid])
        d = d_j[mid]
        sigma_along = math.hypot(rho * sigma_h / abs(h), rho**2 / abs(h) * self.sigma_s)
        nrm = np.array([-d[1], d[0]])
        cov = sigma_along**2 * np.outer(d, d) + (rho * self.sigma_s) ** 2 * np.outer(nrm, nrm)
        return EdgeEstimate(o_j + rho * d, cov, m, chi2), h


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


#: the share of the wider elevation interval that two frames' objects must share to be one
MATCH_MIN_ELEVATION = 0.3


def _elevation_interval(
    origin_xy: np.ndarray, origin_z: float, cloud: np.ndarray
) -> tuple[float, float]:
    """Elevation interval [rad] of ``cloud`` seen from the camera centre."""
    q = cloud[:, :2] - origin_xy
    e = np.arctan2(cloud[:, 2] - origin_z, np.hypot(q[:, 0], q[:, 1]))
    return float(e.min()), float(e.max())


@dataclass
class _Outline:
    tri: OutlineTriangulator
    cloud: np.ndarray  # the object's latest cloud as measured (its bearings are right)
    rims: tuple[RimTriangulator, RimTriangulator] | None = None  # bottom, top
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
        object of this frame the same as one of the last (with an elevation overlap of
        ``MATCH_MIN_ELEVATION`` of the wider one)
    rims : triangulate the objects' horizontal rims too (:class:`RimTriangulator`)
    """

    def __init__(
        self,
        window: int,
        max_frac: float,
        max_sigma_m: float,
        heading_sigma_rad: float,
        miss_limit: int,
        min_overlap: float = 0.5,
        rims: bool = True,
    ) -> None:
        self.window = window
        self.rims = rims
        self.max_frac = max_frac
        self.max_sigma_m = max_sigma_m
        self.heading_sigma_rad = heading_sigma_rad
        self.miss_limit = miss_limit
        self.min_overlap = min_overlap
        self.outlines: list[_Outline] = []

    def _match(self, obj: CameraObject, taken: set[int]) -> int | None:
        """The outline of the last frames that ``obj`` continues: its bearings overlap by
        ``min_overlap`` of the narrower interval, and its elevations (seen from the camera
        centre, right along the rays whatever the depth) by ``MATCH_MIN_ELEVATION`` of the
        wider one; the best product of the two wins. The elevations keep a thin overhang
        apart from the tall crates behind it, whose bearings it shares."""
        o = obj.camera_xy
        ref = float(polar_from(o, 0.0, obj.cloud[:, :2].mean(axis=0)[None])[0, 1])
        lo, hi = _bearing_interval(o, obj.cloud, ref)
        elo, ehi = _elevation_interval(o, obj.camera_z, obj.cloud)
        best, best_f = None, -1.0
        for k, ol in enumerate(self.outlines):
            if k in taken:
                continue
            tlo, thi = _bearing_interval(o, ol.cloud, ref)
            fb = (min(hi, thi) - max(lo, tlo)) / max(min(hi - lo, thi - tlo), 1e-3)
            tel, teh = _elevation_interval(o, obj.camera_z, ol.cloud)
            fe = (min(ehi, teh) - max(elo, tel)) / max(ehi - elo, teh - tel, 1e-3)
            if fb < self.min_overlap or fe < MATCH_MIN_ELEVATION:
                continue
            if fb * fe >= best_f:
                best, best_f = k, fb * fe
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
            if self.rims:
                if ol.rims is None:
                    ol.rims = tuple(RimTriangulator(self.window, obj.pixel_rad) for _ in "bt")
                for rim, rays in zip(ol.rims, obj.rims, strict=True):
                    rim.add(obj.camera_xy, rays)
                    if _worth_using(rim.estimate, obj.camera_xy, self.max_frac, self.max_sigma_m):
                        edges.append(rim.estimate)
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
                    anchors=np.array([e.xy for e in edges]),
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
