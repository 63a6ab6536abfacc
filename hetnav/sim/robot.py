"""The differential-drive robot: exact kinematics, wheel odometry with the four-parameter
noise model, and ground-truth clearance of its whole body against all world geometry."""

from __future__ import annotations

import math

import numpy as np

from hetnav.config import OdometryNoiseConfig, RobotConfig
from hetnav.geometry import se2_compose, wrap_angle
from hetnav.types import Pose2D
from hetnav.worldgen.obstacles import world_primitives
from hetnav.worldgen.primitives import Shapes2D
from hetnav.worldgen.spec import Obstacle, Wall

__all__ = ["BodyClearance", "integrate_unicycle", "odometry_increment", "sample_odometry"]


def integrate_unicycle(pose: Pose2D, v: float, w: float, dt: float) -> Pose2D:
    """Exact motion along a circular arc at linear speed ``v`` [m/s] and turn rate ``w``
    [rad/s] for ``dt`` [s] (a straight line when ``w`` is zero)."""
    th = pose.theta
    if abs(w) < 1e-9:
        return Pose2D(pose.x + v * dt * math.cos(th), pose.y + v * dt * math.sin(th), th)
    r = v / w
    th2 = th + w * dt
    return Pose2D(
        pose.x + r * (math.sin(th2) - math.sin(th)),
        pose.y - r * (math.cos(th2) - math.cos(th)),
        th2,
    )


def odometry_increment(a: Pose2D, b: Pose2D) -> tuple[float, float, float]:
    """``(rot1, trans, rot2)`` taking pose ``a`` to ``b`` (Probabilistic Robotics, Sect. 5.4).

    When the translation is negligible the heading change is all ``rot2`` (``rot1 = 0``), so
    turning on the spot is not read as a half-turn.
    """
    dx, dy = b.x - a.x, b.y - a.y
    trans = math.hypot(dx, dy)
    rot1 = wrap_angle(math.atan2(dy, dx) - a.theta) if trans > 1e-6 else 0.0
    # driving backwards: read it as a negative translation, not a half-turn
    if abs(rot1) > math.pi / 2:
        rot1 = wrap_angle(rot1 + math.pi)
        trans = -trans
    rot2 = wrap_angle(b.theta - a.theta - rot1)
    return float(rot1), float(trans), float(rot2)


def sample_odometry(
    odom: Pose2D,
    a: Pose2D,
    b: Pose2D,
    noise: OdometryNoiseConfig,
    rng: np.random.Generator | None,
) -> Pose2D:
    """New odometry pose after the robot moved (or its wheels turned) from ``a`` to ``b``.

    The increment ``(rot1, trans, rot2)`` is perturbed with zero-mean Gaussians of standard
    deviations ``sqrt(alpha1 rot^2 + alpha2 trans^2)`` for each rotation and
    ``sqrt(alpha3 trans^2 + alpha4 (rot1^2 + rot2^2))`` for the translation, then composed
    onto ``odom``. ``rng=None`` gives perfect odometry.
    """
    rot1, trans, rot2 = odometry_increment(a, b)
    if rng is not None:
        n = rng.standard_normal(3)
        s1 = math.sqrt(noise.alpha1 * rot1**2 + noise.alpha2 * trans**2)
        st = math.sqrt(noise.alpha3 * trans**2 + noise.alpha4 * (rot1**2 + rot2**2))
        s2 = math.sqrt(noise.alpha1 * rot2**2 + noise.alpha2 * trans**2)
        rot1 += s1 * n[0]
        trans += st * n[1]
        rot2 += s2 * n[2]
    delta = np.array([trans * math.cos(rot1), trans * math.sin(rot1), rot1 + rot2])
    return Pose2D.from_array(se2_compose(odom.as_array(), delta))


class BodyClearance:
    """Ground-truth clearance of the robot's body, an upright cylinder of ``radius_m`` from
    the floor to ``height_m``, against every wall and obstacle part that reaches into that
    band. Exact in 3D for the library's primitives (see :mod:`hetnav.worldgen.primitives`);
    independent of any sensor."""

    def __init__(
        self, robot: RobotConfig, walls: tuple[Wall, ...], obstacles: tuple[Obstacle, ...]
    ) -> None:
        self.robot = robot
        self.walls = walls
        self.set_obstacles(obstacles)

    def set_obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        self.obstacles = tuple(obstacles)
        prims = world_primitives(self.walls, self.obstacles)
        self.shapes: Shapes2D = prims.band(0.0, self.robot.height_m)
        self._last: tuple[float, float, np.ndarray] | None = None  # (x, y, distances)

    def _each(self, pose: Pose2D) -> np.ndarray:
        """Signed distance from the body's axis to every shape (the last pose's is kept: a
        step asks twice, before and after it moves)."""
        if self._last is None or self._last[0] != pose.x or self._last[1] != pose.y:
            d = self.shapes.signed_distance_each(np.array([[pose.x, pose.y]]))[0]
            self._last = (pose.x, pose.y, d)
        return self._last[2]

    def clearance(self, pose: Pose2D) -> float:
        """Distance [m] from the body's surface to the nearest geometry (< 0: penetrating)."""
        if len(self.shapes) == 0:
            return math.inf
        return float(self._each(pose).min() - self.robot.radius_m)

    def nearest(self, pose: Pose2D) -> tuple[float, int]:
        """Clearance [m] and the owner of the nearest shape (-1 wall, else obstacle index)."""
        if len(self.shapes) == 0:
            return math.inf, -1
        d = self._each(pose)
        k = int(np.argmin(d))
        return float(d[k] - self.robot.radius_m), int(self.shapes.owner[k])
