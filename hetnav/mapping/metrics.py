"""SLAM metrics, each defined once.

* :func:`relation_errors`: the relation-based metric of Kuemmerle et al., "On measuring the
  accuracy of SLAM algorithms", Autonomous Robots 27(4), 2009. For each ground-truth relation
  ``delta* = x*_i^-1 (+) x*_j`` whose two ends are in the estimate, the estimated relation is
  ``delta = x_i^-1 (+) x_j`` and the error ``e = delta* ^-1 (+) delta``; the figures are the
  mean and the (population, ``ddof=0``) standard deviation of ``|e_xy|`` [m] and ``|e_theta|``
  [deg] over the relations.
* :func:`ate_rmse`: absolute trajectory error (Sturm et al., IROS 2012): the RMSE of the
  position differences after the rigid motion that best aligns the estimate with the ground
  truth (Horn's closed form, no scale), or without alignment.
* :func:`cell_agreement`: the share of the cells that the ground truth and a map both call
  known (occupied or free) on which the two agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hetnav.geometry import se2_between
from hetnav.mapping.logs import Relation
from hetnav.types import OccupancyGrid, wrap_angle

__all__ = ["RelationErrors", "ate_rmse", "cell_agreement", "relation_errors"]

#: timestamps of the Intel files carry 6 decimals; two stamps closer than this are one scan
STAMP_TOL_S = 5e-7


@dataclass(frozen=True)
class RelationErrors:
    """Per-relation errors of :func:`relation_errors`.

    trans_m : (K,) ndarray, translational error of each relation used [m]
    rot_rad : (K,) ndarray, absolute rotational error [rad]
    used : (K,) ndarray of int, indices into the relations given
    """

    trans_m: np.ndarray
    rot_rad: np.ndarray
    used: np.ndarray

    @property
    def relations(self) -> int:
        return int(self.used.size)

    def summary(self) -> dict[str, float | int]:
        """The flat figures: ``trans_mean_m``, ``trans_std_m``, ``rot_mean_deg``,
        ``rot_std_deg``, ``relations``."""
        if self.relations == 0:
            nan = float("nan")
            return {
                "trans_mean_m": nan,
                "trans_std_m": nan,
                "rot_mean_deg": nan,
                "rot_std_deg": nan,
                "relations": 0,
            }
        rot_deg = np.degrees(self.rot_rad)
        return {
            "trans_mean_m": float(self.trans_m.mean()),
            "trans_std_m": float(self.trans_m.std()),
            "rot_mean_deg": float(rot_deg.mean()),
            "rot_std_deg": float(rot_deg.std()),
            "relations": self.relations,
        }


def relation_errors(
    stamps: np.ndarray,
    poses: np.ndarray,
    relations: Sequence[Relation],
    *,
    tol_s: float = STAMP_TOL_S,
) -> RelationErrors:
    """Kuemmerle et al. 2009 errors of the trajectory ``poses (N, 3)`` at ``stamps (N,)``
    [s] over the ``relations`` whose both ends match a stamp within ``tol_s``."""
    stamps = np.asarray(stamps, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(stamps)
    s_sorted = stamps[order]

    def find(t: float) -> int:
        k = int(np.searchsorted(s_sorted, t))
        best = -1
        for c in (k - 1, k):
            if 0 <= c < s_sorted.size and abs(s_sorted[c] - t) <= tol_s:
                best = int(order[c])
        return best

    used, i_idx, j_idx, gt = [], [], [], []
    for r, rel in enumerate(relations):
        i, j = find(rel.t1), find(rel.t2)
        if i < 0 or j < 0:
            continue
        used.append(r)
        i_idx.append(i)
        j_idx.append(j)
        gt.append(rel.delta)
    if not used:
        z = np.zeros(0)
        return RelationErrors(z, z, np.zeros(0, dtype=np.int64))
    est = se2_between(poses[i_idx], poses[j_idx])
    err = se2_between(np.asarray(gt, dtype=np.float64), est)
    return RelationErrors(
        trans_m=np.hypot(err[:, 0], err[:, 1]),
        rot_rad=np.abs(wrap_angle(err[:, 2])),
        used=np.asarray(used, dtype=np.int64),
    )


def ate_rmse(estimate: np.ndarray, truth: np.ndarray, *, align: bool = True) -> float:
    """Absolute trajectory error [m] of ``estimate (N, 2+)`` against ``truth (N, 2+)`` (only
    ``x, y`` are used), after the best rigid alignment when ``align``."""
    e = np.asarray(estimate, dtype=np.float64)[:, :2]
    g = np.asarray(truth, dtype=np.float64)[:, :2]
    if e.shape != g.shape or e.shape[0] == 0:
        raise ValueError(f"need two equal non-empty trajectories, got {e.shape} and {g.shape}")
    if align:
        me, mg = e.mean(axis=0), g.mean(axis=0)
        h = (e - me).T @ (g - mg)  # (2, 2) cross-covariance
        u, _, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rot = vt.T @ np.diag([1.0, d]) @ u.T
        e = (e - me) @ rot.T + mg
    return float(np.sqrt(np.mean(np.sum((e - g) ** 2, axis=1))))


def cell_agreement(
    estimate: OccupancyGrid,
    truth: OccupancyGrid,
    *,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> tuple[float, int]:
    """Share of cells known in both ``truth`` and ``estimate`` on which they agree.

    Each cell of ``truth`` is compared with the cell of ``estimate`` that holds its centre
    (the grids may differ in origin and resolution). Returns ``(agreement, cells compared)``;
    agreement is ``nan`` when no cell is known in both.
    """
    t_tri = truth.trinary(occupied_thresh, free_thresh)
    iy, ix = np.indices(t_tri.shape)
    centres = truth.cell_to_world(np.stack([ix, iy], axis=-1))
    cells = estimate.world_to_cell(centres)
    inside = estimate.in_bounds(cells)
    e_tri = np.full(t_tri.shape, -1, dtype=np.int8)
    e_all = estimate.trinary(occupied_thresh, free_thresh)
    e_tri[inside] = e_all[cells[inside][:, 1], cells[inside][:, 0]]
    both = (t_tri >= 0) & (e_tri >= 0)
    n = int(both.sum())
    if n == 0:
        return float("nan"), 0
    return float((t_tri[both] == e_tri[both]).mean()), n
