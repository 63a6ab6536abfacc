"""Pure-pursuit path following for a differential-drive robot (Coulter, CMU-RI-TR-92-01).

The robot steers along the circular arc through a look-ahead point on the path: with the point
at ``(x_l, y_l)`` in the robot's frame and ``L^2 = x_l^2 + y_l^2``, the arc's curvature is
``k = 2 y_l / L^2`` and the command is ``w = k v``. The look-ahead distance grows with speed
(``L = clip(lookahead_time_s * v, lookahead_min_m, lookahead_max_m)``, as nav2's regulated
pure pursuit); speed is regulated down on tight curvature and on approach to the goal, and a
heading error beyond ``rotate_in_place_rad`` turns the robot on the spot first.

Corners: the arc toward a look-ahead point beyond a corner of the path cuts the corner, by
about as much as the chord from the robot to that point passes inside the corner's vertex.
A planned path may pass a wall's corner with only a few centimetres more than the robot's
radius (the costmap's inscribed zone), so with ``corner_tolerance_m > 0`` the look-ahead is
shortened (by a factor ``0.8`` a step, down to ``lookahead_min_m``) until no vertex of the
path between the robot's projection and the look-ahead point lies farther than
``corner_tolerance_m`` from that chord: the robot then turns at the corner, slower (the
curvature regulation) or on the spot, instead of before it. On straight stretches nothing
changes. The floor ``lookahead_min_m`` bounds what it can do: at 0.05 m a right-angle corner
is still cut by 0.11 m instead of 0.15 m, and the left turn of
``tests/unit/control/test_pure_pursuit.py`` by 0.08 m instead of 0.13 m.

It is off by default. Stop 35 measured it at 0.10 m on the 120 closed-loop episodes of
``hetnav eval episodes --configs fusion``: 111/120 with 4 collisions (two wall hits caused by
the localization, a mapped box, a slab) against 114/120 with 1 collision without it,
although it turned the three corner cuts it was tried on into successes
(corridor-3 fusion seeds 1 and 2 at 256x128, hall-0 fusion seed 59). In corridor-3 fusion
seed 2 at 256x128 with the floor contact on, the plain look-ahead cut a left turn by 0.17 m
and hit the wall corner the path passed with 5 cm to spare, and a tolerance of 0.05 or
0.10 m succeeds; but at 0.05 m the global-localization episode office-3 oracle seed 1 (its
estimate 0.25 m off after converging) hits a wall that the plain look-ahead misses by 4 cm
(0.08 and 0.10 m: success, 0.12 m clearance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hetnav.types import Pose2D

__all__ = ["PurePursuit", "PurePursuitConfig"]


@dataclass(frozen=True)
class PurePursuitConfig:
    v_max: float = 0.5  # [m/s]
    w_max: float = 1.5  # [rad/s]
    lookahead_time_s: float = 1.5
    lookahead_min_m: float = 0.35
    lookahead_max_m: float = 1.0
    curvature_slowdown_radius_m: float = 0.6  # below this turning radius, slow down
    approach_distance_m: float = 0.8  # slow down within this distance of the goal
    min_approach_speed: float = 0.08  # [m/s]
    rotate_in_place_rad: float = 0.9
    # stop this near the believed goal [m]: well inside an episode's success radius (0.3 m),
    # which must also absorb the localization's error (with the floor contact on, hall-0
    # fusion seed 43 stopped 0.2 m from the estimated goal and 0.33 m from the true one)
    goal_tolerance_m: float = 0.1
    # the look-ahead chord may pass at most this far from the path's vertices it skips [m];
    # 0 (the default): off, the plain speed-proportional look-ahead (module docstring)
    corner_tolerance_m: float = 0.0

    def __post_init__(self) -> None:
        for f in (
            "v_max",
            "w_max",
            "lookahead_time_s",
            "lookahead_min_m",
            "lookahead_max_m",
            "curvature_slowdown_radius_m",
            "approach_distance_m",
            "goal_tolerance_m",
        ):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{f}: must be > 0, got {v}")
        if self.lookahead_max_m < self.lookahead_min_m:
            raise ValueError("lookahead_max_m: must be >= lookahead_min_m")
        if not (math.isfinite(self.corner_tolerance_m) and self.corner_tolerance_m >= 0):
            raise ValueError(f"corner_tolerance_m: must be >= 0, got {self.corner_tolerance_m}")


class PurePursuit:
    """Follows a polyline path ``(K, 2)`` [m]; :meth:`command` returns ``(v, w)``."""

    def __init__(self, path: np.ndarray, config: PurePursuitConfig | None = None) -> None:
        self.config = config or PurePursuitConfig()
        self.set_path(path)
        self._v = 0.0

    def set_path(self, path: np.ndarray) -> None:
        p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            raise ValueError("path must have at least one point")
        if len(p) == 1:
            p = np.vstack([p, p])
        self.path = p
        seg = np.diff(p, axis=0)
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._cum = np.r_[0.0, np.cumsum(self._seg_len)]
        self._progress = 0.0  # arc length of the robot's projection, never decreasing

    @property
    def length_m(self) -> float:
        return float(self._cum[-1])

    def _project(self, xy: np.ndarray) -> float:
        """Arc length of the closest point of the path ahead of the current progress."""
        p = self.path
        best_s, best_d = self._progress, math.inf
        for i in range(len(p) - 1):
            if self._cum[i + 1] < self._progress - 1e-9:
                continue
            L = self._seg_len[i]
            if L < 1e-12:
                continue
            t = float(np.clip(np.dot(xy - p[i], p[i + 1] - p[i]) / (L * L), 0.0, 1.0))
            s = self._cum[i] + t * L
            if s < self._progress:
                s = self._progress
                t = (s - self._cum[i]) / L
            d = float(np.hypot(*(p[i] + t * (p[i + 1] - p[i]) - xy)))
            if d < best_d - 1e-9:
                best_d, best_s = d, s
            if d > best_d + 2.0:  # far past the nearest stretch: stop looking
                break
        return best_s

    def point_at(self, s: float) -> np.ndarray:
        s = float(np.clip(s, 0.0, self._cum[-1]))
        i = int(np.searchsorted(self._cum, s, side="right") - 1)
        i = min(max(i, 0), len(self.path) - 2)
        L = self._seg_len[i]
        t = 0.0 if L < 1e-12 else (s - self._cum[i]) / L
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def remaining_m(self) -> float:
        return float(self._cum[-1] - self._progress)

    def done(self, pose: Pose2D) -> bool:
        goal = self.path[-1]
        return math.hypot(pose.x - goal[0], pose.y - goal[1]) <= self.config.goal_tolerance_m

    def _cuts_corner(self, xy: np.ndarray, target: np.ndarray, lookahead: float) -> bool:
        """Whether a vertex of the path strictly between the robot's projection and the
        look-ahead point ``lookahead`` beyond it lies farther than ``corner_tolerance_m``
        from the chord ``xy`` to ``target``."""
        lo, hi = self._progress, self._progress + lookahead
        i = np.flatnonzero((self._cum > lo + 1e-9) & (self._cum < hi - 1e-9))
        if not len(i):
            return False
        ab = target - xy
        n2 = float(ab @ ab)
        if n2 < 1e-18:
            return False
        rel = self.path[i] - xy
        t = np.clip(rel @ ab / n2, 0.0, 1.0)
        off = rel - t[:, None] * ab
        return bool((np.hypot(off[:, 0], off[:, 1]) > self.config.corner_tolerance_m).any())

    def command(self, pose: Pose2D) -> tuple[float, float]:
        """``(v [m/s], w [rad/s])`` toward the look-ahead point from ``pose``."""
        c = self.config
        xy = np.array([pose.x, pose.y])
        self._progress = self._project(xy)
        if self.done(pose):
            self._v = 0.0
            return 0.0, 0.0
        lookahead = float(
            np.clip(c.lookahead_time_s * max(self._v, 0.1), c.lookahead_min_m, c.lookahead_max_m)
        )
        target = self.point_at(self._progress + lookahead)
        if c.corner_tolerance_m > 0:
            while lookahead > c.lookahead_min_m and self._cuts_corner(xy, target, lookahead):
                lookahead = max(0.8 * lookahead, c.lookahead_min_m)
                target = self.point_at(self._progress + lookahead)
        dx, dy = target[0] - pose.x, target[1] - pose.y
        cth, sth = math.cos(pose.theta), math.sin(pose.theta)
        xl, yl = cth * dx + sth * dy, -sth * dx + cth * dy
        heading_err = math.atan2(yl, xl)
        if abs(heading_err) > c.rotate_in_place_rad:
            self._v = 0.0
            return 0.0, float(math.copysign(min(c.w_max, 2.0 * abs(heading_err)), heading_err))
        L2 = max(xl * xl + yl * yl, 1e-9)
        k = 2.0 * yl / L2
        v = c.v_max
        radius = 1.0 / abs(k) if abs(k) > 1e-9 else math.inf
        if radius < c.curvature_slowdown_radius_m:
            v *= radius / c.curvature_slowdown_radius_m
        goal = self.path[-1]
        to_goal = math.hypot(goal[0] - pose.x, goal[1] - pose.y)
        if to_goal < c.approach_distance_m:
            v = min(v, max(c.v_max * to_goal / c.approach_distance_m, c.min_approach_speed))
        w = k * v
        if abs(w) > c.w_max:  # keep the arc, slow down
            v *= c.w_max / abs(w)
            w = math.copysign(c.w_max, w)
        self._v = v
        return float(v), float(w)
