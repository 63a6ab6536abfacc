"""Occupancy-grid SLAM with a Rao-Blackwellized particle filter, in the manner of GMapping
(Grisetti, Stachniss and Burgard, "Improved techniques for grid mapping with Rao-Blackwellized
particle filters", IEEE T-RO 23(1), 2007).

Each particle is a pose plus its own map (:class:`~hetnav.mapping.tilemap.TiledMaps`, tiles
shared between particles and copied on write). For every scan:

1. every particle moves by the odometry increment with sampled noise (the odometry motion
   model, GMapping's ``srr, srt, str, stt``);
2. once the robot has travelled ``linear_update_m`` or turned ``angular_update_rad`` since
   the last update, the filter updates: each particle's pose is improved by scan matching
   against its own map (the improved proposal, :mod:`hetnav.mapping.scanmatch`), its
   importance weight is multiplied by the scan likelihood at the matched pose, and the
   particles are resampled (systematic resampling) when ``N_eff`` falls below
   ``resample_threshold * N``; then the scan is added to each particle's map;
3. every particle's pose is recorded as a node of a trajectory tree (parent = its ancestor's
   node), so that a particle's whole trajectory survives resampling without copies.

The result is the trajectory of the particle with the largest weight and the log-odds map
built by ray casting its scans (:func:`hetnav.mapping.raycast.integrate_scan`).
Deterministic by its ``rng``; no other randomness.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from hetnav.config import InverseSensorModelConfig, SlamConfig
from hetnav.geometry import se2_between, se2_compose, se2_inverse
from hetnav.localization.resample import low_variance_indices
from hetnav.mapping import scanmatch as sm
from hetnav.mapping.logs import ScanLog
from hetnav.mapping.raycast import integrate_scan
from hetnav.mapping.scanmatch import match_particles, scan_normals
from hetnav.mapping.tilemap import TiledMaps
from hetnav.types import LaserScan, OccupancyGrid, Pose2D, wrap_angle

__all__ = ["RbpfSlam", "SlamResult", "map_from_scans", "run_slam"]


@dataclass
class SlamResult:
    """What a SLAM run gives.

    stamps : (N,) scan times [s]
    poses : (N, 3) the best particle's pose at every scan
    updated : (N,) bool, scans at which the filter updated (and mapped)
    grid : the best particle's log-odds map
    neff : (U,) N_eff after each update; resamples : how many times it resampled
    """

    stamps: np.ndarray
    poses: np.ndarray
    updated: np.ndarray
    grid: OccupancyGrid
    neff: np.ndarray
    resamples: int
    best: int
    seconds: float
    peak_map_bytes: int
    stats: dict[str, float] = field(default_factory=dict)


class RbpfSlam:
    """The filter, fed one scan at a time with :meth:`process`.

    Parameters
    ----------
    config : SlamConfig
    rng : numpy Generator for the motion noise and resampling
    initial_pose : the robot's pose at the first scan (default: the first odometry pose)
    lidar_pose : (3,) the LiDAR in the robot frame (default at the robot)
    """

    def __init__(
        self,
        config: SlamConfig | None = None,
        *,
        rng: np.random.Generator,
        initial_pose: Pose2D | None = None,
        lidar_pose: np.ndarray | None = None,
    ) -> None:
        self.config = config if config is not None else SlamConfig()
        self.rng = rng
        self.initial_pose = initial_pose
        self.lidar_pose = (
            np.zeros(3) if lidar_pose is None else np.asarray(lidar_pose, dtype=np.float64)
        )
        n = self.config.particles
        self.poses = np.zeros((n, 3))
        self.logw = np.zeros(n)
        self.maps: TiledMaps | None = None
        self._last_odom: np.ndarray | None = None
        self._acc_lin = 0.0
        self._acc_ang = 0.0
        # trajectory tree: node k has a pose and a parent; particle p sits at node self._node[p]
        self._node_pose: list[np.ndarray] = []
        self._node_parent: list[np.ndarray] = []
        self._node = np.full(n, -1, dtype=np.int64)
        self._n_nodes = 0
        self.scans: list[LaserScan] = []
        self.updated: list[bool] = []
        self.stamps: list[float] = []
        self.odometry: list[np.ndarray] = []
        self.neff: list[float] = []
        self.resamples = 0
        self.peak_map_bytes = 0
        self.match_s = 0.0
        self.match_evals = 0
        self.match_calls = 0
        self.register_s = 0.0

    # -- pieces --------------------------------------------------------------------------
    def _sample_motion(self, delta: np.ndarray) -> np.ndarray:
        """Noisy copies ``(N, 3)`` of the odometry increment ``delta (3,)``."""
        c = self.config
        dxy = math.hypot(delta[0], delta[1])
        dth = abs(float(wrap_angle(delta[2])))
        s_xy = c.noise_xy_per_m * dxy + c.noise_xy_per_rad * dth
        s_th = c.noise_th_per_m * dxy + c.noise_th_per_rad * dth
        n = self.config.particles
        noise = self.rng.normal(0.0, 1.0, size=(n, 3)) * np.array([s_xy, s_xy, s_th])
        return delta[None, :] + noise

    def _sensor_cells(self, poses: np.ndarray) -> np.ndarray:
        """Robot poses ``(P, 3)`` -> sensor poses in map cells ``(P, 3)``."""
        assert self.maps is not None
        sp = se2_compose(poses, self.lidar_pose[None, :])
        out = np.empty_like(sp)
        out[:, :2] = self.maps.to_cells(sp[:, :2])
        out[:, 2] = sp[:, 2]
        return out

    def _robot_from_sensor_cells(self, cells: np.ndarray) -> np.ndarray:
        assert self.maps is not None
        o = self.maps.origin
        res = self.maps.resolution
        sp = np.stack(
            [o.x + cells[:, 0] * res, o.y + cells[:, 1] * res, wrap_angle(cells[:, 2])], axis=-1
        )
        return se2_compose(sp, se2_inverse(self.lidar_pose)[None, :])

    def _beams(self, scan: LaserScan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Beam geometry of ``scan`` for the particle maps.

        Returns ``angles (M,)`` [rad], ``match_rc (M,)`` the range in cells of each beam to
        match (``inf``: not matched), ``map_len (M,)`` the length in cells to map (``nan``:
        not mapped) and ``hit (M,)``, which mapped beams end in a return.
        """
        c = self.config
        r = scan.ranges.astype(np.float64)
        with np.errstate(invalid="ignore"):
            ret = np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)
        hit = ret & (r <= c.max_range_m)
        far = ret & ~hit
        res = self.config.resolution_m
        match_rc = np.where(hit, r / res, np.inf)
        map_len = np.where(hit, r, np.where(far, c.max_range_m, np.nan)) / res
        return scan.angles, match_rc, map_len, hit

    def _register_all(self, scan: LaserScan, groups: list[np.ndarray]) -> None:
        """Add ``scan`` to the maps; ``groups`` of particles that share pose and map are
        registered once and then share the result."""
        assert self.maps is not None
        t0 = time.perf_counter()
        angles, _, map_len, hit = self._beams(scan)
        use = np.isfinite(map_len)
        a = angles[use]
        ln = map_len[use]
        h = hit[use]
        sc = self._sensor_cells(self.poses)
        reach = self.config.max_range_m + 1.0
        sp_world = se2_compose(self.poses, self.lidar_pose[None, :])[:, :2]
        self.maps.cover(sp_world.min(axis=0) - reach, sp_world.max(axis=0) + reach)
        sc = self._sensor_cells(self.poses)
        for g in groups:
            p = int(g[0])
            th = sc[p, 2] + a
            ends = np.stack([sc[p, 0] + ln * np.cos(th), sc[p, 1] + ln * np.sin(th)], axis=-1)
            self.maps.register(p, sc[p, :2], ends, h)
            if g.size > 1:
                self.maps.share(p, g[1:])
        self.peak_map_bytes = max(self.peak_map_bytes, self.maps.bytes_used())
        self.register_s += time.perf_counter() - t0

    def _match_params(self) -> np.ndarray:
        """The matcher's parameter array (see :mod:`hetnav.mapping.scanmatch`)."""
        c = self.config
        res = c.resolution_m
        p = np.zeros(sm.N_PARAMS)
        p[sm.P_COARSE_K] = c.coarse_kernel_cells
        p[sm.P_COARSE_SIGMA2] = (c.coarse_sigma_m / res) ** 2
        p[sm.P_COARSE_LSTEP] = c.coarse_lstep_m / res
        p[sm.P_COARSE_ASTEP] = c.coarse_astep_rad
        p[sm.P_COARSE_ITERS] = c.coarse_iterations
        p[sm.P_K] = c.kernel_cells
        p[sm.P_SIGMA2] = (c.sigma_m / res) ** 2
        p[sm.P_LSTEP] = c.lstep_m / res
        p[sm.P_ASTEP] = c.astep_rad
        p[sm.P_ITERS] = c.iterations
        p[sm.P_LSIGMA2] = (c.lsigma_m / res) ** 2
        p[sm.P_NULL_LL] = c.null_loglik
        p[sm.P_FULLNESS] = c.fullness
        p[sm.P_MAX_EVALS] = c.max_evals
        p[sm.P_GN_ITERS] = c.gn_iterations
        p[sm.P_GN_COARSE_ITERS] = c.gn_coarse_iterations
        p[sm.P_HUBER] = c.huber_m / res
        p[sm.P_DAMPING] = c.gn_damping
        return p

    def _record(self) -> None:
        self._node_pose.append(self.poses.copy())
        self._node_parent.append(self._node.copy())
        n = self.config.particles
        self._node = self._n_nodes * n + np.arange(n, dtype=np.int64)
        self._n_nodes += 1

    # -- the filter ----------------------------------------------------------------------
    def process(self, odom_pose: np.ndarray | Pose2D, scan: LaserScan) -> bool:
        """Feed one scan with its odometry pose; returns whether the filter updated."""
        odom = (
            odom_pose.as_array()
            if isinstance(odom_pose, Pose2D)
            else np.asarray(odom_pose, dtype=np.float64).reshape(3)
        )
        c = self.config
        n = c.particles
        self.stamps.append(float(scan.stamp))
        self.odometry.append(odom)
        if self._last_odom is None:
            start = self.initial_pose.as_array() if self.initial_pose is not None else odom
            self.poses[:] = start
            self.maps = TiledMaps(
                n, c.resolution_m, start[:2], half_size_m=c.max_range_m + 2.0, tile=c.tile_cells
            )
            self._last_odom = odom
            self._register_all(scan, [np.arange(n)])
            self.scans.append(scan)
            self.updated.append(True)
            self._record()
            return True
        delta = se2_between(self._last_odom, odom)
        self._last_odom = odom
        self.poses = se2_compose(self.poses, self._sample_motion(delta))
        self._acc_lin += math.hypot(delta[0], delta[1])
        self._acc_ang += abs(float(wrap_angle(delta[2])))
        if self._acc_lin < c.linear_update_m and self._acc_ang < c.angular_update_rad:
            self.updated.append(False)
            self.scans.append(scan)
            self._record()
            return False
        self._acc_lin = 0.0
        self._acc_ang = 0.0
        assert self.maps is not None
        # improved proposal: scan-match each particle against its own map
        t0 = time.perf_counter()
        angles, match_rc, _, _ = self._beams(scan)
        beams = np.flatnonzero(np.isfinite(match_rc))[:: c.beam_step]
        start_cells = self._sensor_cells(self.poses)
        rc = np.where(np.isfinite(match_rc), match_rc, 0.0)
        cells, _score, ll, matched, evals = match_particles(
            self.maps.table,
            self.maps.pool,
            start_cells,
            rc,
            angles,
            beams,
            self._match_params(),
            beams[:: c.coarse_beam_step],
            scan_normals(np.where(np.isfinite(match_rc), scan.ranges, np.inf), angles)
            if c.gn_iterations + c.gn_coarse_iterations > 0
            else None,
            parallel=c.parallel,
        )
        good = matched >= c.min_matched * max(beams.size, 1)
        matched_poses = self._robot_from_sensor_cells(cells)
        self.poses = np.where(good[:, None], matched_poses, self.poses)
        self.match_s += time.perf_counter() - t0
        self.match_evals += int(evals.sum())
        self.match_calls += int(evals.size)
        # importance weights and selective resampling
        self.logw += c.likelihood_gain * ll
        w = np.exp(self.logw - self.logw.max())
        w /= w.sum()
        neff = float(1.0 / np.sum(w * w))
        self.neff.append(neff)
        groups: list[np.ndarray]
        if neff < c.resample_threshold * n:
            idx = low_variance_indices(w, n, self.rng)
            self.poses = self.poses[idx]
            self._node = self._node[idx]
            self.maps.resample(idx)
            self.logw = np.zeros(n)
            self.resamples += 1
            # particles drawn from one parent share its pose and map: register once
            groups = [np.flatnonzero(idx == j) for j in np.unique(idx)]
        else:
            groups = [np.array([p]) for p in range(n)]
        self._register_all(scan, groups)
        self.scans.append(scan)
        self.updated.append(True)
        self._record()
        return True

    # -- results -------------------------------------------------------------------------
    @property
    def best(self) -> int:
        """The particle with the largest weight (the first of equals)."""
        return int(np.argmax(self.logw))

    def trajectory(self, particle: int | None = None, *, interpolate: bool = True) -> np.ndarray:
        """``(N, 3)`` poses of ``particle`` (default the best) at every scan so far.

        At updates these are the filter's poses. Between updates a particle only carries
        odometry with sampled noise; with ``interpolate`` the pose there is the raw odometry
        corrected by the map <- odometry offset interpolated (linearly in scan index) between
        the updates before and after it (after the last update: that update's offset).
        """
        p = self.best if particle is None else int(particle)
        n = self.config.particles
        out = np.empty((self._n_nodes, 3))
        node = int(self._node[p])
        for k in range(self._n_nodes - 1, -1, -1):
            level, q = divmod(node, n)
            assert level == k
            out[k] = self._node_pose[k][q]
            node = int(self._node_parent[k][q])
        if not interpolate:
            return out
        upd = np.flatnonzero(self.updated)
        odom = np.asarray(self.odometry)
        corr = se2_compose(out[upd], se2_inverse(odom[upd]))  # (U, 3) map <- odom offsets
        corr[:, 2] = np.unwrap(corr[:, 2])
        idx = np.arange(self._n_nodes)
        c = np.stack([np.interp(idx, upd, corr[:, j]) for j in range(3)], axis=-1)
        between = ~np.asarray(self.updated)
        out[between] = se2_compose(c[between], odom[between])
        return out

    def build_map(
        self,
        poses: np.ndarray | None = None,
        model: InverseSensorModelConfig | None = None,
        *,
        margin_m: float = 1.0,
    ) -> OccupancyGrid:
        """The log-odds map of the updated scans at ``poses`` (default: best trajectory);
        see :func:`map_from_scans`."""
        traj = self.trajectory() if poses is None else np.asarray(poses, dtype=np.float64)
        upd = np.flatnonzero(self.updated)
        return map_from_scans(
            [self.scans[i] for i in upd],
            traj[upd],
            self.config,
            model,
            lidar_pose=self.lidar_pose,
            margin_m=margin_m,
        )


def map_from_scans(
    scans: list[LaserScan],
    poses: np.ndarray,
    config: SlamConfig,
    model: InverseSensorModelConfig | None = None,
    *,
    lidar_pose: np.ndarray | None = None,
    margin_m: float = 1.0,
) -> OccupancyGrid:
    """Ray-cast ``scans`` at robot ``poses (K, 3)`` into a new log-odds grid at the SLAM
    resolution that holds them all (plus ``margin_m``).

    ``model`` defaults to :class:`InverseSensorModelConfig` with the SLAM config's
    ``hit_depth_m``; ranges are cut at the SLAM's ``max_range_m``.
    """
    traj = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    m = model if model is not None else InverseSensorModelConfig(hit_depth_m=config.hit_depth_m)
    m = replace(
        m,
        no_return_clear_m=min(m.no_return_clear_m, config.max_range_m),
        max_range_m=min(m.max_range_m, config.max_range_m),
    )
    reach = max(m.max_range_m, m.no_return_clear_m)
    pts = [traj[:, :2]]
    for scan, p in zip(scans, traj, strict=True):
        r = scan.ranges.astype(np.float64)
        ok = np.isfinite(r) & (r <= reach)
        a = scan.angles[ok] + p[2]
        pts.append(np.stack([p[0] + r[ok] * np.cos(a), p[1] + r[ok] * np.sin(a)], 1))
    allp = np.concatenate(pts)
    res = config.resolution_m
    lo = np.floor((allp.min(axis=0) - margin_m) / res) * res
    hi = allp.max(axis=0) + margin_m
    w, h = (int(v) for v in np.ceil((hi - lo) / res))
    grid = OccupancyGrid(np.zeros((h, w), dtype=np.float32), res, Pose2D(lo[0], lo[1]))
    for scan, p in zip(scans, traj, strict=True):
        integrate_scan(grid, scan, p, m, lidar_pose=lidar_pose)
    return grid


def run_slam(
    log: ScanLog,
    config: SlamConfig | None = None,
    *,
    rng: np.random.Generator,
    initial_pose: Pose2D | None = None,
    lidar_pose: np.ndarray | None = None,
    model: InverseSensorModelConfig | None = None,
    progress: bool = False,
) -> SlamResult:
    """Run the filter over a whole :class:`ScanLog` and build the best particle's map."""
    from tqdm import tqdm

    slam = RbpfSlam(config, rng=rng, initial_pose=initial_pose, lidar_pose=lidar_pose)
    t0 = time.perf_counter()
    for i in tqdm(range(len(log)), desc="slam", unit="scan", disable=not progress):
        slam.process(log.odometry[i], log.scan(i))
    seconds = time.perf_counter() - t0
    poses = slam.trajectory()
    t1 = time.perf_counter()
    grid = slam.build_map(poses, model)
    return SlamResult(
        stamps=np.asarray(log.stamps, dtype=np.float64).copy(),
        poses=poses,
        updated=np.asarray(slam.updated, dtype=bool),
        grid=grid,
        neff=np.asarray(slam.neff),
        resamples=slam.resamples,
        best=slam.best,
        seconds=seconds,
        peak_map_bytes=slam.peak_map_bytes,
        stats={
            "match_s": slam.match_s,
            "register_s": slam.register_s,
            "map_s": time.perf_counter() - t1,
            "evals_per_match": slam.match_evals / max(slam.match_calls, 1),
        },
    )
