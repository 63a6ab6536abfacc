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

import numba
import numpy as np

from hetnav.config import AmclConfig
from hetnav.localization.resample import bin_key, linear_bin_keys, n_yaw_bins, pose_bins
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


@numba.njit(cache=True, nogil=True)
def _find(parent: np.ndarray, i: int) -> int:  # pragma: no cover - compiled
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@numba.njit(cache=True, nogil=True)
def _label_bins(keys, bins, offsets, n_yaw):  # pragma: no cover - compiled
    """Connected components of the occupied bins; returns ``(labels (N,), count)``.

    keys : (N,) int64 bin key of each pose; bins : (N, 3) int64 its bin
    offsets : (13, 3) int64 half of the 26 neighbour offsets
    """
    n = keys.shape[0]
    order = np.argsort(keys)
    ukeys = np.empty(n, dtype=np.int64)
    urow = np.empty(n, dtype=np.int64)  # a pose in each unique bin
    inv = np.empty(n, dtype=np.int64)
    k = -1
    for j in range(n):
        i = order[j]
        if k < 0 or keys[i] != ukeys[k]:
            k += 1
            ukeys[k] = keys[i]
            urow[k] = i
        inv[i] = k
    k += 1
    ukeys = ukeys[:k]
    parent = np.arange(k)
    nb = np.empty((1, 3), dtype=np.int64)
    for u in range(k):
        r = urow[u]
        for o in range(offsets.shape[0]):
            nb[0, 0] = bins[r, 0] + offsets[o, 0]
            nb[0, 1] = bins[r, 1] + offsets[o, 1]
            nb[0, 2] = (bins[r, 2] + offsets[o, 2]) % n_yaw
            key = bin_key(nb[0, 0], nb[0, 1], nb[0, 2])
            pos = np.searchsorted(ukeys, key)
            if pos < k and ukeys[pos] == key:
                a = _find(parent, u)
                b = _find(parent, pos)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    label = np.full(k, -1, dtype=np.int64)
    count = 0
    for u in range(k):
        root = _find(parent, u)
        if label[root] < 0:
            label[root] = count
            count += 1
        label[u] = label[root]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = label[inv[i]]
    return out, count


def cluster_particles(
    poses: np.ndarray, bin_xy_m: float, bin_yaw_rad: float
) -> tuple[np.ndarray, int]:
    """Cluster label of each pose: ``(labels (N,) int64, number of clusters)``; poses in
    touching histogram bins share a label (see the module docstring)."""
    n_yaw = n_yaw_bins(bin_yaw_rad)
    bins = pose_bins(poses, bin_xy_m, bin_yaw_rad)
    if bins.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), 0
    keys = linear_bin_keys(bins, n_yaw)
    labels, count = _label_bins(keys, bins, _OFFSETS, n_yaw)
    return labels, int(count)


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
