"""The pose estimate of a particle set: clusters, weighted mean with circular mean for yaw,
covariance, and whether the belief is too spread to give a pose.

Particles are clustered as amcl clusters them (``pf_cluster_stats``): histogram bins of
``kld_bin_xy_m x kld_bin_xy_m x kld_bin_yaw_rad`` are nodes, bins that touch (faces, edges or
corners, 26 neighbours; yaw bins wrap at the half-turn) are joined, and each connected set of
bins is a cluster. The estimate is the cluster of greatest total weight (amcl's
``max_weight_hyp``):

* position: weighted mean ``sum(w x) / sum(w)``;
* yaw: circular mean ``atan2(sum(w sin theta), sum(w cos theta))``;
* covariance ``(3, 3)``: weighted second moments about that mean, yaw residuals wrapped to
  ``[-pi, pi)``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from hetnav.config import AmclConfig
from hetnav.localization.resample import linear_bin_keys, n_yaw_bins, pose_bins
from hetnav.types import Pose2D, wrap_angle

__all__ = ["PoseEstimate", "cluster_particles", "estimate_pose", "weighted_pose_stats"]

#: the 13 neighbour offsets that are lexicographically positive (the other 13 are their
#: negatives, so each touching pair of bins is found once)
_OFFSETS = np.array(
    [o for o in itertools.product((-1, 0, 1), repeat=3) if o > (0, 0, 0)], dtype=np.int64
)


@dataclass(frozen=True)
class PoseEstimate:
    """The filter's pose estimate.

    pose : mean of the dominant cluster
    covariance : (3, 3) ndarray of float64, of ``[x, y, theta]`` in the dominant cluster
        [m^2, m^2, rad^2 and mixed]
    weight : total weight of the dominant cluster, in ``[0, 1]``
    n_clusters : number of clusters
    n_particles : number of particles
    lost : whether the belief is too spread to give a pose (see :meth:`check_lost`)
    reason : why it is lost ("" when it is not)
    """

    pose: Pose2D
    covariance: np.ndarray
    weight: float
    n_clusters: int
    n_particles: int
    lost: bool = False
    reason: str = ""

    @property
    def std_xy_m(self) -> float:
        """Largest standard deviation of position [m] (square root of the largest eigenvalue
        of the position covariance)."""
        ev = np.linalg.eigvalsh(self.covariance[:2, :2])
        return float(math.sqrt(max(float(ev[-1]), 0.0)))

    @property
    def std_yaw_rad(self) -> float:
        """Standard deviation of yaw [rad]."""
        return float(math.sqrt(max(float(self.covariance[2, 2]), 0.0)))


def weighted_pose_stats(poses: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (circular for yaw) and covariance of poses.

    poses : (N, 3) ndarray of float64; weights : (N,) ndarray, non-negative, not all zero
    Returns ``(mean (3,), covariance (3, 3))``.
    """
    p = np.asarray(poses, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mean = np.empty(3)
    mean[0] = w @ p[:, 0]
    mean[1] = w @ p[:, 1]
    mean[2] = math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2])))
    r = p - mean
    r[:, 2] = wrap_angle(r[:, 2])
    cov = (r * w[:, None]).T @ r
    return mean, cov


def cluster_particles(
    poses: np.ndarray, bin_xy_m: float, bin_yaw_rad: float
) -> tuple[np.ndarray, int]:
    """Cluster label of each pose: ``(labels (N,) int64, number of clusters)``; poses in
    touching histogram bins share a label (see the module docstring)."""
    n_yaw = n_yaw_bins(bin_yaw_rad)
    bins = pose_bins(poses, bin_xy_m, bin_yaw_rad)
    keys = linear_bin_keys(bins, n_yaw)
    ukeys, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    k = ukeys.size
    ub = bins[first]
    src: list[np.ndarray] = []
    dst: list[np.ndarray] = []
    node = np.arange(k)
    for off in _OFFSETS:
        nb = ub + off
        nb[:, 2] %= n_yaw
        nk = linear_bin_keys(nb, n_yaw)
        pos = np.minimum(np.searchsorted(ukeys, nk), k - 1)
        hit = ukeys[pos] == nk
        src.append(node[hit])
        dst.append(pos[hit])
    s = np.concatenate(src)
    d = np.concatenate(dst)
    graph = coo_matrix((np.ones(s.size, dtype=np.int8), (s, d)), shape=(k, k))
    n_comp, lab = connected_components(graph, directed=False)
    return lab[inv.reshape(-1)].astype(np.int64), int(n_comp)


def estimate_pose(poses: np.ndarray, weights: np.ndarray, config: AmclConfig) -> PoseEstimate:
    """The dominant cluster's pose and covariance, and whether the belief is lost.

    poses : (N, 3) ndarray of float64; weights : (N,) ndarray summing to 1

    Lost when the dominant cluster holds less than ``lost_min_cluster_weight`` of the weight,
    or its position spread exceeds ``lost_std_xy_m``, or its yaw spread ``lost_std_yaw_rad``.
    """
    p = np.asarray(poses, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    labels, n_clusters = cluster_particles(p, config.kld_bin_xy_m, config.kld_bin_yaw_rad)
    cw = np.bincount(labels, weights=w, minlength=n_clusters)
    best = int(np.argmax(cw))
    sel = labels == best
    mean, cov = weighted_pose_stats(p[sel], w[sel])
    est = PoseEstimate(
        Pose2D.from_array(mean), cov, float(cw[best] / cw.sum()), n_clusters, int(p.shape[0])
    )
    reason = ""
    if est.weight < config.lost_min_cluster_weight:
        reason = (
            f"dominant cluster holds {est.weight:.2f} of the weight "
            f"(< {config.lost_min_cluster_weight:g}, {n_clusters} clusters)"
        )
    elif est.std_xy_m > config.lost_std_xy_m:
        reason = f"position std {est.std_xy_m:.2f} m > {config.lost_std_xy_m:g} m"
    elif est.std_yaw_rad > config.lost_std_yaw_rad:
        reason = (
            f"yaw std {math.degrees(est.std_yaw_rad):.1f} deg > "
            f"{math.degrees(config.lost_std_yaw_rad):.1f} deg"
        )
    if reason:
        est = replace(est, lost=True, reason=reason)
    return est
