"""Likelihood-field sensor model (Thrun et al., Probabilistic Robotics, Sect. 6.4; amcl's
``likelihood_field``), in log space.

The field is the Euclidean distance transform of the map's occupied cells
(:meth:`OccupancyGrid.occupied`, probability above 0.65), capped at
``laser_likelihood_max_dist``. A beam of range ``r`` and bearing ``b`` from a particle's laser
pose ends at a cell whose distance to the nearest obstacle is ``d`` (the cap when the end
falls off the map); the beam's likelihood is

``p(z) = z_hit * exp(-d^2 / (2 sigma_hit^2)) + z_rand / range_max``

and the scan's log-likelihood is ``sum(log p(z))`` over the used beams, the product of the
beams' likelihoods (amcl itself sums their cubes, an ad-hoc rule; the product is the model of
the book and what log-space weights need).

Beams used (:func:`select_beams`), as amcl does: every ``step``-th beam with
``step = max((n - 1) // (max_beams - 1), 1)``, then any beam that did not return is dropped:
no return (``inf``, or at least ``range_max``), too close (``-inf``, or at most ``range_min``)
or ``nan``. ``range_max = min(scan.range_max, laser_max_range)`` and
``range_min = max(scan.range_min, laser_min_range)``.

Two implementations of the same model: :meth:`LikelihoodField.log_likelihood` (numba, a
lookup table of ``log p(z)`` per cell) and :meth:`LikelihoodField.log_likelihood_numpy`
(plain numpy, the formula evaluated per beam), the reference the tests and
``hetnav bench localization`` compare it to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from hetnav.config import AmclConfig
from hetnav.types import LaserScan, OccupancyGrid, Pose2D

__all__ = ["BeamSet", "LikelihoodField", "select_beams"]


@dataclass(frozen=True)
class BeamSet:
    """The beams of one scan the sensor model uses.

    ranges_m : (B,) ndarray of float64, all finite and within ``(range_min, range_max)``
    bearings_rad : (B,) ndarray of float64, in the laser frame
    range_max_m : the range that scales the ``z_rand`` term [m]
    """

    ranges_m: np.ndarray
    bearings_rad: np.ndarray
    range_max_m: float

    def __len__(self) -> int:
        return int(self.ranges_m.size)


def select_beams(scan: LaserScan, config: AmclConfig) -> BeamSet:
    """Subsample ``scan`` to at most ``config.max_beams`` beams and drop those without a
    return (see the module docstring)."""
    range_max = min(float(scan.range_max), config.laser_max_range)
    range_min = max(float(scan.range_min), config.laser_min_range)
    n = len(scan)
    step = max((n - 1) // (config.max_beams - 1), 1)
    idx = np.arange(0, n, step)
    r = scan.ranges[idx].astype(np.float64)
    b = scan.angles[idx]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r < range_max) & (r > range_min)
    return BeamSet(r[ok], b[ok], range_max)


# reassociation lets the sum over beams vectorise; no nnan/ninf (inputs are finite)
@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
def _log_likelihood_kernel(cx, cy, cos_t, sin_t, ex, ey, table, off_value, out):  # pragma: no cover
    """``out[i] = sum_k table[cell of beam k from particle i]`` (``off_value`` off the map).

    cx, cy : (N,) laser positions in continuous cell coordinates
    cos_t, sin_t : (N,) laser yaw
    ex, ey : (B,) beam end points in the laser frame, in cells
    table : (H, W) float32 log-likelihood of a beam ending in each cell

    A cell index is ``floor`` of the continuous coordinate; inside the grid (coordinates
    ``>= 0``) that is the truncation ``int()``.
    """
    H, W = table.shape
    for i in range(cx.shape[0]):
        x0 = cx[i]
        y0 = cy[i]
        c = cos_t[i]
        s = sin_t[i]
        acc = 0.0
        for k in range(ex.shape[0]):
            fx = x0 + c * ex[k] - s * ey[k]
            fy = y0 + s * ex[k] + c * ey[k]
            if fx >= 0.0 and fy >= 0.0 and fx < W and fy < H:
                acc += table[int(fy), int(fx)]
            else:
                acc += off_value
        out[i] = acc


class LikelihoodField:
    """The likelihood field of one map.

    Parameters
    ----------
    grid : OccupancyGrid
        The map; occupied cells are those above probability 0.65.
    config : AmclConfig
        ``laser_likelihood_max_dist``, ``sigma_hit``, ``z_hit``, ``z_rand``.

    Attributes
    ----------
    distance_m : (H, W) ndarray of float64, read-only
        Distance from each cell centre to the nearest occupied cell centre, capped.
    """

    def __init__(self, grid: OccupancyGrid, config: AmclConfig) -> None:
        self.grid = grid
        self.config = config
        occ = grid.occupied()
        cap = config.laser_likelihood_max_dist
        if occ.any():
            d = ndimage.distance_transform_edt(~occ) * grid.resolution
            d = np.minimum(d, cap)
        else:
            d = np.full(occ.shape, cap)
        d.setflags(write=False)
        self.distance_m: np.ndarray = d
        self._tables: dict[float, tuple[np.ndarray, float]] = {}

    def beam_log_likelihood(self, distance_m: np.ndarray, range_max_m: float) -> np.ndarray:
        """``log p(z)`` of beams ending at ``distance_m (...)`` from the nearest obstacle."""
        c = self.config
        d = np.asarray(distance_m, dtype=np.float64)
        pz = c.z_hit * np.exp(-(d * d) / (2.0 * c.sigma_hit**2)) + c.z_rand / range_max_m
        with np.errstate(divide="ignore"):
            return np.log(pz)

    def table(self, range_max_m: float) -> tuple[np.ndarray, float]:
        """``(H, W) float32`` lookup table of ``log p(z)`` per end cell, and the value for an
        end off the map (the capped distance); cached per ``range_max_m``."""
        key = float(range_max_m)
        hit = self._tables.get(key)
        if hit is None:
            t = self.beam_log_likelihood(self.distance_m, key).astype(np.float32)
            off = float(
                self.beam_log_likelihood(np.array(self.config.laser_likelihood_max_dist), key)
            )
            t.setflags(write=False)
            hit = (t, off)
            if len(self._tables) > 8:
                self._tables.clear()
            self._tables[key] = hit
        return hit

    def laser_poses(self, particles: np.ndarray, laser_pose: Pose2D) -> np.ndarray:
        """``(N, 3)`` world poses of the laser mounted at ``laser_pose`` on each particle."""
        p = np.asarray(particles, dtype=np.float64)
        if laser_pose.x == 0.0 and laser_pose.y == 0.0 and laser_pose.theta == 0.0:
            return p
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        out = np.empty_like(p)
        out[:, 0] = p[:, 0] + c * laser_pose.x - s * laser_pose.y
        out[:, 1] = p[:, 1] + s * laser_pose.x + c * laser_pose.y
        out[:, 2] = p[:, 2] + laser_pose.theta
        return out

    def log_likelihood(
        self, particles: np.ndarray, beams: BeamSet, laser_pose: Pose2D | None = None
    ) -> np.ndarray:
        """Scan log-likelihood of each particle (numba kernel, lookup table).

        Parameters
        ----------
        particles : (N, 3) ndarray of float64, robot poses [m, m, rad]
        beams : BeamSet from :func:`select_beams`
        laser_pose : the laser in the robot's base frame (default: at the base)

        Returns
        -------
        (N,) ndarray of float64, ``sum_k log p(z_k | x_i)`` (0 when no beam is used)

        The kernel works in continuous cell coordinates: particle positions come from
        :meth:`OccupancyGrid.world_to_cell_float` and beam end points are ranges divided by
        the resolution, so ``floor`` in the kernel is :meth:`OccupancyGrid.world_to_cell`.
        """
        lp = self.laser_poses(particles, laser_pose or Pose2D(0.0, 0.0, 0.0))
        table, off = self.table(beams.range_max_m)
        cells = self.grid.world_to_cell_float(lp[:, :2])
        inv_res = 1.0 / self.grid.resolution
        ex = np.ascontiguousarray(beams.ranges_m * np.cos(beams.bearings_rad) * inv_res)
        ey = np.ascontiguousarray(beams.ranges_m * np.sin(beams.bearings_rad) * inv_res)
        out = np.empty(lp.shape[0], dtype=np.float64)
        _log_likelihood_kernel(
            np.ascontiguousarray(cells[:, 0]),
            np.ascontiguousarray(cells[:, 1]),
            np.cos(lp[:, 2]),
            np.sin(lp[:, 2]),
            ex,
            ey,
            table,
            off,
            out,
        )
        return out

    def log_likelihood_numpy(
        self, particles: np.ndarray, beams: BeamSet, laser_pose: Pose2D | None = None
    ) -> np.ndarray:
        """The same as :meth:`log_likelihood` in plain numpy: beam end points in world
        coordinates, :meth:`OccupancyGrid.world_to_cell`, the distance looked up and the
        model's formula evaluated per beam (the reference implementation)."""
        lp = self.laser_poses(particles, laser_pose or Pose2D(0.0, 0.0, 0.0))
        ang = lp[:, 2:3] + beams.bearings_rad[None, :]
        end = np.stack(
            [
                lp[:, 0:1] + beams.ranges_m * np.cos(ang),
                lp[:, 1:2] + beams.ranges_m * np.sin(ang),
            ],
            axis=-1,
        )
        cells = self.grid.world_to_cell(end)
        inside = self.grid.in_bounds(cells)
        H, W = self.distance_m.shape
        ix = np.clip(cells[..., 0], 0, W - 1)
        iy = np.clip(cells[..., 1], 0, H - 1)
        d = np.where(inside, self.distance_m[iy, ix], self.config.laser_likelihood_max_dist)
        return self.beam_log_likelihood(d, beams.range_max_m).sum(axis=1)
