"""Adaptive Monte Carlo localization on an :class:`~hetnav.types.OccupancyGrid`, as ROS amcl /
nav2_amcl do it, vectorised over particles.

One filter update (:meth:`Amcl.update`), taken when the odometry has moved more than
``update_min_d`` or turned more than ``update_min_a`` since the last one (the first scan and
the first after an (re)initialisation always update):

1. motion: every particle moves by the odometry increment since the last update, with the
   ``diff`` model's noise (:mod:`hetnav.localization.motion`);
2. sensor: log-weights gain each particle's scan log-likelihood
   (:mod:`hetnav.localization.likelihood`) and are normalised with log-sum-exp; the average
   likelihood ``w_avg = sum_i w_i p(z | x_i) / sum_i w_i`` over the samples not injected at
   the last resampling feeds the slow and fast running averages of
   augmented MCL (Probabilistic Robotics, Table 8.3),
   ``w_slow += alpha_slow (w_avg - w_slow)``, ``w_fast += alpha_fast (w_avg - w_fast)``,
   kept in log space;
3. the pose estimate: the dominant cluster's weighted mean and covariance
   (:mod:`hetnav.localization.estimate`);
4. every ``resample_interval`` updates, resampling (:meth:`Amcl.resample`): each new sample
   is, with probability ``max(0, 1 - w_fast / w_slow)``, a uniform pose over the map's free
   space, else drawn from the set; KLD-sampling fixes how many (amcl's sequential rule on
   the histogram of the new samples), and the drawn part is a low-variance (systematic)
   resample of that size. After an injection both averages restart, as in amcl, unless
   ``recovery_reset`` is off.

Differences from amcl, all deliberate: weights are the product of the beams' likelihoods in
log space (amcl sums their cubes); the update trigger is the Euclidean translation, not
``|dx|`` or ``|dy|`` separately; yaw bins of the histogram wrap at the half-turn; the average
likelihood ``w_avg`` is the weighted mean of the likelihoods of the belief carried over from
the last update, the samples injected at the last resampling left out (amcl averages over
all samples and divides by their count: random samples then keep ``w_avg`` low by
themselves, so injection feeds itself, which amcl stops by restarting both averages after
every injection; that restart is ``recovery_reset``, on by default, and with it a failed
first injection is not followed by another).
"""

from __future__ import annotations

import math

import numpy as np

from hetnav.config import AmclConfig
from hetnav.errors import LocalizationLost, MapFormatError
from hetnav.geometry import se2_between, se2_compose
from hetnav.localization.estimate import PoseEstimate, estimate_pose
from hetnav.localization.likelihood import LikelihoodField, select_beams
from hetnav.localization.motion import sample_diff_motion
from hetnav.localization.resample import (
    draw_from_cumulative,
    kld_sample_count,
    linear_bin_keys,
    log_sum_exp,
    low_variance_indices,
    n_yaw_bins,
    pose_bins,
)
from hetnav.types import LaserScan, OccupancyGrid, Pose2D, wrap_angle

__all__ = ["Amcl"]


class Amcl:
    """Adaptive Monte Carlo localization.

    Parameters
    ----------
    grid : OccupancyGrid
        The map. Free cells (map_server thresholds, :meth:`OccupancyGrid.trinary`) are where
        uniform particles go; occupied cells make the likelihood field.
    config : AmclConfig
        nav2_amcl's parameters (defaults: nav2's).
    rng : numpy.random.Generator
        Every draw of the filter (initial spread, motion noise, resampling, injection).
    laser_pose : Pose2D
        The laser in the robot's base frame (default: at the base, facing forward).

    The filter starts empty: call :meth:`initialize` (a Gaussian about a pose) or
    :meth:`initialize_global` (uniform over free space), then :meth:`update` with each
    odometry pose and scan.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        config: AmclConfig | None = None,
        *,
        rng: np.random.Generator,
        laser_pose: Pose2D | None = None,
    ) -> None:
        self.config = config if config is not None else AmclConfig()
        self.grid = grid
        self.rng = rng
        self.laser_pose = laser_pose if laser_pose is not None else Pose2D(0.0, 0.0, 0.0)
        self.field = LikelihoodField(grid, self.config)
        iy, ix = np.nonzero(grid.trinary() == 0)
        if ix.size == 0:
            raise MapFormatError("AMCL: the map has no free cell to put particles in")
        self._free_cells = np.stack([ix, iy], axis=-1)
        c = self.config
        self._alphas = (c.alpha1, c.alpha2, c.alpha3, c.alpha4)
        self._particles = np.zeros((0, 3))
        self._log_w = np.zeros(0)
        self._injected = np.zeros(0, dtype=bool)
        self._odom: Pose2D | None = None
        self._log_w_slow: float | None = None
        self._log_w_fast: float | None = None
        self._resample_count = 0
        self._force_update = True
        self._estimate: PoseEstimate | None = None
        #: filter updates done since construction
        self.n_updates = 0
        #: beams the sensor model used at the last update
        self.last_beam_count = 0
        #: probability of a random sample at the last resampling
        self.last_injection_probability = 0.0

    # -- state --------------------------------------------------------------------------------
    @property
    def particles(self) -> np.ndarray:
        """``(N, 3) float64`` particle poses (a copy)."""
        return self._particles.copy()

    @property
    def weights(self) -> np.ndarray:
        """``(N,) float64`` normalised weights."""
        return np.exp(self._log_w)

    @property
    def log_weights(self) -> np.ndarray:
        """``(N,) float64`` log-weights, ``logsumexp == 0`` (a copy)."""
        return self._log_w.copy()

    @property
    def n_particles(self) -> int:
        return int(self._particles.shape[0])

    @property
    def injection_probability(self) -> float:
        """``max(0, 1 - w_fast / w_slow)``: the share of random samples the next resampling
        would draw (0 while recovery is off or the averages are not yet set)."""
        if not self.config.recovery or self._log_w_slow is None or self._log_w_fast is None:
            return 0.0
        return float(max(0.0, 1.0 - math.exp(self._log_w_fast - self._log_w_slow)))

    # -- initialisation ---------------------------------------------------------------------
    def _reset_state(self, particles: np.ndarray) -> None:
        self._particles = particles
        self._log_w = np.full(particles.shape[0], -math.log(particles.shape[0]))
        self._injected = np.zeros(particles.shape[0], dtype=bool)
        self._log_w_slow = None
        self._log_w_fast = None
        self._force_update = True
        self._estimate = None

    def initialize(self, pose: Pose2D, covariance: np.ndarray | None = None) -> None:
        """``max_particles`` particles from a Gaussian about ``pose``.

        covariance : (3, 3) array_like of ``[x, y, theta]`` [m^2, rad^2]; default diagonal
            ``(initial_std_xy_m^2, initial_std_xy_m^2, initial_std_yaw_rad^2)``
        """
        c = self.config
        if covariance is None:
            cov = np.diag([c.initial_std_xy_m**2, c.initial_std_xy_m**2, c.initial_std_yaw_rad**2])
        else:
            cov = np.asarray(covariance, dtype=np.float64).reshape(3, 3)
        # eigen-decomposition, as amcl's pf_pdf_gaussian_sample: works for singular covariances
        ev, vec = np.linalg.eigh(0.5 * (cov + cov.T))
        std = np.sqrt(np.maximum(ev, 0.0))
        z = self.rng.standard_normal((c.max_particles, 3))
        p = pose.as_array() + (z * std) @ vec.T
        p[:, 2] = wrap_angle(p[:, 2])
        self._reset_state(p)

    def uniform_poses(self, n: int) -> np.ndarray:
        """``(n, 3)`` poses uniform over the map's free cells (anywhere within a cell), yaw
        uniform in ``[-pi, pi)``."""
        k = self.rng.integers(0, self._free_cells.shape[0], size=n)
        xy = self.grid.cell_to_world(self._free_cells[k])
        res = self.grid.resolution
        out = np.empty((n, 3))
        out[:, :2] = xy + (self.rng.random((n, 2)) - 0.5) * res
        out[:, 2] = self.rng.uniform(-math.pi, math.pi, size=n)
        return out

    def initialize_global(self) -> None:
        """Global localization: ``max_particles`` particles uniform over free space."""
        self._reset_state(self.uniform_poses(self.config.max_particles))

    # -- the filter -----------------------------------------------------------------------------
    def update(self, odom: Pose2D, scan: LaserScan) -> bool:
        """Feed one odometry pose and scan; returns whether the filter updated.

        The filter updates when the odometry moved more than ``update_min_d`` (Euclidean) or
        turned more than ``update_min_a`` since the last update, and always on the first
        scan after an initialisation.
        """
        if self.n_particles == 0:
            raise LocalizationLost("the filter has no particles: initialize it first")
        if self._odom is None:
            self._odom = odom
            self._force_update = True
        d = se2_between(self._odom.as_array(), odom.as_array())
        moved = (
            math.hypot(d[0], d[1]) > self.config.update_min_d
            or abs(d[2]) > self.config.update_min_a
        )
        if not (moved or self._force_update):
            return False
        if odom != self._odom:
            self.predict(self._odom, odom)
        self._odom = odom
        self.correct(scan)
        self._resample_count += 1
        if self._resample_count % self.config.resample_interval == 0:
            self.resample()
        self._force_update = False
        self.n_updates += 1
        return True

    def predict(self, odom_a: Pose2D, odom_b: Pose2D) -> None:
        """Motion update with the odometry increment ``odom_a -> odom_b``."""
        self._particles = sample_diff_motion(
            self._particles, odom_a, odom_b, self._alphas, self.rng
        )

    def correct(self, scan: LaserScan) -> None:
        """Sensor update: weight by the scan's likelihood, update the running averages and
        the pose estimate."""
        beams = select_beams(scan, self.config)
        self.last_beam_count = len(beams)
        if len(beams) > 0:
            ll = self.field.log_likelihood(self._particles, beams, self.laser_pose)
            old = self._log_w
            lw = old + ll
            total = float(log_sum_exp(lw))
            if math.isfinite(total):
                self._log_w = lw - total
                # the average likelihood of the carried-over belief: the samples injected at
                # the last resampling do not count (else they would keep it low by
                # themselves and injection would feed itself)
                kept = ~self._injected
                if kept.any():
                    log_w_avg = float(log_sum_exp(old[kept] + ll[kept]) - log_sum_exp(old[kept]))
                    self._update_averages(log_w_avg)
        self._estimate = estimate_pose(self._particles, self.weights, self.config)

    def _update_averages(self, log_w_avg: float) -> None:
        c = self.config
        if self._log_w_slow is None or self._log_w_fast is None:
            self._log_w_slow = self._log_w_fast = log_w_avg
            return
        self._log_w_slow = _log_running_average(self._log_w_slow, log_w_avg, c.recovery_alpha_slow)
        self._log_w_fast = _log_running_average(self._log_w_fast, log_w_avg, c.recovery_alpha_fast)

    def resample(self) -> None:
        """Draw a new, equally weighted set (see the module docstring)."""
        c = self.config
        w = self.weights
        n_old = w.size
        if c.selective_resampling and 1.0 / float(w @ w) >= 0.5 * n_old:
            return
        w_diff = self.injection_probability
        self.last_injection_probability = w_diff
        m = c.max_particles
        if w_diff == 0.0 and c.min_particles == m:
            new = self._particles[low_variance_indices(w, m, self.rng)]
            n_rand = 0
        else:
            new, n_rand = self._kld_draw(w, w_diff)
        if w_diff > 0.0 and c.recovery_reset:
            self._log_w_slow = self._log_w_fast = None
        self._particles = new
        self._log_w = np.full(new.shape[0], -math.log(new.shape[0]))
        self._injected = np.zeros(new.shape[0], dtype=bool)
        self._injected[:n_rand] = True

    def _kld_draw(self, w: np.ndarray, w_diff: float) -> tuple[np.ndarray, int]:
        """KLD-sampling with random injection; the drawn part is a low-variance resample."""
        c = self.config
        m = c.max_particles
        rand_slot = self.rng.random(m) < w_diff
        n_rand_all = int(rand_slot.sum())
        rand_poses = self.uniform_poses(n_rand_all) if n_rand_all else np.zeros((0, 3))
        n_yaw = n_yaw_bins(c.kld_bin_yaw_rad)
        # the count: amcl's sequential rule on independent draws of the new set
        cw = np.cumsum(w)
        cw /= cw[-1]
        draw = draw_from_cumulative(cw, self.rng.random(m))
        keys_old = linear_bin_keys(
            pose_bins(self._particles, c.kld_bin_xy_m, c.kld_bin_yaw_rad), n_yaw
        )
        keys = keys_old[draw]
        if n_rand_all:
            keys[rand_slot] = linear_bin_keys(
                pose_bins(rand_poses, c.kld_bin_xy_m, c.kld_bin_yaw_rad), n_yaw
            )
        n = kld_sample_count(keys, c.pf_err, c.pf_z, c.min_particles, m)
        n_rand = int(rand_slot[:n].sum())
        # the samples: those random poses, and a systematic resample for the rest
        kept = self._particles[low_variance_indices(w, n - n_rand, self.rng)]
        return np.concatenate([rand_poses[:n_rand], kept], axis=0), n_rand

    # -- output -------------------------------------------------------------------------------
    def estimate(self) -> PoseEstimate:
        """The estimate of the last sensor update (of the current set before any update)."""
        if self._estimate is None:
            if self.n_particles == 0:
                raise LocalizationLost("the filter has no particles: initialize it first")
            self._estimate = estimate_pose(self._particles, self.weights, self.config)
        return self._estimate

    def pose(self) -> Pose2D:
        """The estimated pose; raises :class:`~hetnav.errors.LocalizationLost` when the belief
        is too spread (:func:`~hetnav.localization.estimate.estimate_pose`)."""
        est = self.estimate()
        if est.lost:
            raise LocalizationLost(f"localization lost: {est.reason}")
        return est.pose

    def pose_at(self, odom: Pose2D) -> Pose2D:
        """The estimate carried forward by odometry to ``odom`` (what amcl's map -> odom
        transform gives between updates)."""
        est = self.estimate().pose
        if self._odom is None:
            return est
        d = se2_between(self._odom.as_array(), odom.as_array())
        return Pose2D.from_array(se2_compose(est.as_array(), d))


def _log_running_average(log_avg: float, log_x: float, alpha: float) -> float:
    """``log((1 - alpha) avg + alpha x)`` from ``log avg`` and ``log x``."""
    if alpha <= 0.0:
        return log_avg
    if alpha >= 1.0:
        return log_x
    return float(np.logaddexp(math.log1p(-alpha) + log_avg, math.log(alpha) + log_x))
