"""Every metric hetnav reports, each defined once here with its formula.

Pose errors
-----------
For an estimate ``(x, y, theta)`` of a true pose ``(x*, y*, theta*)``:

* position error ``e_xy = sqrt((x - x*)^2 + (y - y*)^2)`` [m];
* yaw error ``e_yaw = wrap(theta - theta*)`` in ``[-pi, pi)`` [rad].

Root-mean-square error over ``K`` samples: ``RMSE = sqrt(sum(e_k^2) / K)``.

Rates
-----
A success rate ``k / n`` is reported with its Wilson score interval
(Wilson, "Probable inference, the law of succession, and statistical inference", JASA 22,
1927): with ``p = k / n`` and ``z`` the standard normal quantile of the confidence level
(1.959964 for 95 %),

``centre = (p + z^2 / (2 n)) / (1 + z^2 / n)``,
``half = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / (4 n^2))``,

the interval is ``[centre - half, centre + half]``. Unlike the normal approximation it stays
inside ``[0, 1]`` and is not empty at ``k = 0`` or ``k = n``.

Navigation episodes
-------------------
With ``S`` the episode's success (1 or 0), ``l`` the ground-truth shortest path from start
to goal for the robot's footprint (in the world as the episode found it, new obstacles
included) and ``p`` the length of the path the robot actually drove:

* SPL, success weighted by path length (Anderson et al., "On Evaluation of Embodied
  Navigation Agents", 2018; habitat-lab's ``SPL``): ``S * l / max(l, p)``, in ``[0, 1]``.
* BARN score (Perille et al., "Benchmarking Metric Ground Navigation", SSRR 2020, the BARN
  challenge's score): ``S * OT / clip(AT, 2 OT, 8 OT)`` with ``AT`` the time the robot took
  [s] and ``OT = l / 2 m/s`` the optimal time at BARN's reference speed. A robot limited to
  ``v_max`` scores at most ``OT / max(2 OT, l / v_max)`` (0.25 at 0.5 m/s).
* path length ``p = sum_k ||x_{k+1} - x_k||`` over the true positions [m];
* clearance: the true distance from the robot's body to the nearest geometry, minimum and
  mean over the steps [m] (negative inside geometry);
* detection distance of an obstacle: the true distance from the robot's body to the
  obstacle's surface when a belief first lies on it [m];
* obstacle localization error: the mean absolute difference between the distance the stack
  believed (from its estimated pose to its nearest point of the obstacle) and the true one
  (from the true pose to the obstacle's nearest surface) [m]; for an obstacle that reaches
  into the robot's height band both sides count only what lies in the band (the believed
  footprint against the band's cut of the obstacle: a table's top above the robot is not
  what it must keep clear of, its legs are), for one above the band its whole self;
* perception gap: the mean absolute difference between the clearance the stack believed
  (its estimated pose against its costmap's lethal cells) and the true clearance, and its
  largest overestimate (believed minus true: room the stack thought it had but had not) [m].

:func:`episode_figures` computes an episode's figures from what it recorded. The ground-truth
ones (:data:`GROUND_TRUTH_FIGURES`) read only the true poses, times and clearances; the
others (:data:`BELIEF_FIGURES`) compare a belief with the truth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from hetnav.types import wrap_angle

__all__ = [
    "BARN_REFERENCE_SPEED_MPS",
    "WILSON_Z95",
    "BELIEF_FIGURES",
    "GROUND_TRUTH_FIGURES",
    "barn_score",
    "clearance_stats",
    "episode_figures",
    "obstacle_localization_error",
    "path_length_m",
    "perception_gap",
    "pose_errors",
    "rmse",
    "spl",
    "wilson_interval",
]

#: BARN's reference speed for the optimal time ``OT = l / 2 m/s`` [m/s]
BARN_REFERENCE_SPEED_MPS = 2.0

#: the standard normal quantile 0.975, for two-sided 95 % intervals
WILSON_Z95 = 1.959963984540054


def pose_errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and yaw errors of pose estimates.

    estimate, truth : (..., 3) array_like of ``[x, y, theta]`` [m, m, rad]

    Returns
    -------
    e_xy : (...) ndarray of float64, Euclidean position error [m]
    e_yaw : (...) ndarray of float64, wrapped yaw error ``estimate - truth`` [rad]
    """
    e = np.asarray(estimate, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    e_xy = np.hypot(e[..., 0] - t[..., 0], e[..., 1] - t[..., 1])
    e_yaw = np.asarray(wrap_angle(e[..., 2] - t[..., 2]), dtype=np.float64)
    return e_xy, e_yaw


def rmse(errors: np.ndarray) -> float:
    """Root-mean-square of ``errors (...)``: ``sqrt(mean(e^2))``; ``nan`` when empty."""
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    if e.size == 0:
        return math.nan
    return float(math.sqrt(float(np.mean(e * e))))


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a success rate ``successes / trials``
    (formula in the module docstring); ``(0, 1)`` for zero trials."""
    k, n = int(successes), int(trials)
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= successes <= trials, got {k} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def spl(success: bool, shortest_m: float, path_m: float) -> float:
    """Success weighted by path length, ``S * l / max(l, p)`` (module docstring)."""
    if not success:
        return 0.0
    short, p = float(shortest_m), float(path_m)
    if not (math.isfinite(short) and short >= 0 and math.isfinite(p) and p >= 0):
        raise ValueError(f"need finite non-negative lengths, got l={short}, p={p}")
    m = max(short, p)
    return 1.0 if m == 0 else short / m


def barn_score(success: bool, shortest_m: float, time_s: float) -> float:
    """BARN's ``S * OT / clip(AT, 2 OT, 8 OT)``, ``OT = l / 2 m/s`` (module docstring)."""
    if not success:
        return 0.0
    short, t = float(shortest_m), float(time_s)
    if not (math.isfinite(short) and short > 0 and math.isfinite(t) and t >= 0):
        raise ValueError(f"need l > 0 and a finite time >= 0, got l={short}, t={t}")
    ot = short / BARN_REFERENCE_SPEED_MPS
    return ot / min(max(t, 2.0 * ot), 8.0 * ot)


def path_length_m(xy: np.ndarray) -> float:
    """Length ``sum ||x_{k+1} - x_k||`` of a polyline ``xy (K, 2)`` [m] (0 for K < 2)."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def clearance_stats(clearance_m: np.ndarray) -> tuple[float, float]:
    """``(minimum, mean)`` of per-step true clearances ``(S,)`` [m]; ``nan`` when empty."""
    c = np.asarray(clearance_m, dtype=np.float64).reshape(-1)
    if c.size == 0:
        return math.nan, math.nan
    return float(c.min()), float(c.mean())


def perception_gap(believed_m: np.ndarray, true_m: np.ndarray) -> tuple[float, float]:
    """``(mean |believed - true|, max(believed - true))`` of per-step clearances [m]: how
    far the stack's picture of its surroundings was off, and the most room it thought it had
    but had not (module docstring); ``nan`` when empty."""
    b = np.asarray(believed_m, dtype=np.float64).reshape(-1)
    t = np.asarray(true_m, dtype=np.float64).reshape(-1)
    if b.size == 0:
        return math.nan, math.nan
    d = b - t
    return float(np.mean(np.abs(d))), float(np.max(d))


def obstacle_localization_error(believed_m: float, true_m: float) -> float:
    """``|believed - true|`` distance to an obstacle [m] (module docstring)."""
    return abs(float(believed_m) - float(true_m))


#: figures judged against the ground truth alone (they never read a belief)
GROUND_TRUTH_FIGURES = (
    "time_s",
    "path_length_m",
    "min_clearance_m",
    "mean_clearance_m",
    "spl",
    "barn_score",
)
#: figures that compare what the stack believed with the truth
BELIEF_FIGURES = (
    "amcl_rmse_m",
    "amcl_max_m",
    "perception_gap_m",
    "perception_overestimate_m",
    "obstacle_error_m",
)


def episode_figures(
    trajectory: Mapping[str, Sequence],
    *,
    success: bool,
    shortest_path_m: float,
    believed_clearance_m: Sequence[float] = (),
    true_clearance_m: Sequence[float] = (),
    obstacle_errors_m: Sequence[float] = (),
) -> dict[str, float]:
    """An episode's figures (:class:`hetnav.episode.EpisodeLog` fields) from its record.

    trajectory : per step ``t`` [s], ``truth`` and ``estimate`` poses ``[x, y, theta]`` and
        the true ``clearance_m`` [m] (the log's ``trajectory``)
    success : the true outcome; shortest_path_m : the ground-truth shortest path [m] (SPL
        and BARN are 0 unless it is finite and positive)
    believed_clearance_m, true_clearance_m : per step, the clearance the stack believed and
        the true one, for the perception gap
    obstacle_errors_m : every obstacle localization error sample [m]

    Returns the figures of :data:`GROUND_TRUTH_FIGURES` and :data:`BELIEF_FIGURES`; the
    first read only ``t``, ``truth``, ``clearance_m``, ``success`` and ``shortest_path_m``.
    """
    t = trajectory["t"]
    truth = np.asarray(trajectory["truth"], dtype=np.float64).reshape(-1, 3)
    est = np.asarray(trajectory["estimate"], dtype=np.float64).reshape(-1, 3)
    out: dict[str, float] = {"time_s": float(t[-1]) if len(t) else 0.0}
    out["path_length_m"] = path_length_m(truth[:, :2])
    out["min_clearance_m"], out["mean_clearance_m"] = clearance_stats(trajectory["clearance_m"])
    ok_len = math.isfinite(shortest_path_m) and shortest_path_m > 0
    out["spl"] = spl(success, shortest_path_m, out["path_length_m"]) if ok_len else 0.0
    out["barn_score"] = barn_score(success, shortest_path_m, out["time_s"]) if ok_len else 0.0
    e_xy, _ = pose_errors(est, truth)
    out["amcl_rmse_m"] = rmse(e_xy)
    out["amcl_max_m"] = float(e_xy.max()) if e_xy.size else math.nan
    gap = perception_gap(believed_clearance_m, true_clearance_m)
    out["perception_gap_m"], out["perception_overestimate_m"] = gap
    errs = np.asarray(obstacle_errors_m, dtype=np.float64)
    out["obstacle_error_m"] = float(errs.mean()) if errs.size else math.nan
    return out
