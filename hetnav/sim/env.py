"""``NavEnv``: one world, one robot, its sensors; ``reset`` / ``step`` in the Gymnasium manner.

Observations carry only what the robot's sensors give: the LiDAR scan, the noisy wheel
odometry and, at the camera's rate, the RGB image (and the right image of the stereo pair when
asked). Ground truth (the true pose, collisions, clearance, the camera's depth and labels)
goes to ``info`` and never into observations.

``step`` returns ``(obs, reward, terminated, truncated, info)``. hetnav scores episodes with
metrics, not rewards, so ``reward`` is always 0.0. ``terminated`` is true once the robot is
within ``goal_tolerance_m`` of the goal or has collided; ``truncated`` once ``max_steps`` is
reached (when set).

Motion is kinematic: a command ``(v, w)`` is clipped to the robot's limits and integrated
exactly over ``dt``. A step that would make the body penetrate geometry is a collision: the
robot stays where it was while its wheels still turn, so odometry counts the slip.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import SimConfig
from hetnav.errors import SimulationError
from hetnav.rng import stream
from hetnav.sim.client import BulletClient
from hetnav.sim.robot import BodyClearance, integrate_unicycle, sample_odometry
from hetnav.sim.scene import Scene
from hetnav.sim.sensors import Camera, Lidar
from hetnav.types import CameraFrame, LaserScan, Odometry, Pose2D, StereoFrame
from hetnav.worldgen.spec import Obstacle, WorldSpec

__all__ = ["NavEnv"]


def _period(rate_hz: float, dt: float) -> int:
    return max(1, round(1.0 / (rate_hz * dt)))


class NavEnv:
    """A navigation environment for one world.

    Parameters
    ----------
    world : WorldSpec or path of a world JSON file
    config : SimConfig, robot, odometry noise, LiDAR and camera settings
    seed : default episode seed for the first ``reset`` without one
    goal_tolerance_m : distance to the goal that ends an episode as reached
    max_steps : truncate after this many steps (``None``: never)
    """

    metadata = {"render_modes": [], "control_hz": 10}

    def __init__(
        self,
        world: WorldSpec | str | Path,
        config: SimConfig | None = None,
        *,
        seed: int = 0,
        goal_tolerance_m: float = 0.3,
        max_steps: int | None = None,
    ) -> None:
        self.world = world if isinstance(world, WorldSpec) else WorldSpec.load(world)
        self.config = config if config is not None else SimConfig()
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.max_steps = max_steps
        self._default_seed = int(seed)
        self.client = BulletClient()
        try:
            self.scene = Scene(self.client, self.world)
        except Exception as exc:
            self.client.close()
            raise SimulationError(f"{self.world.name}: could not build the scene: {exc}") from exc
        self.lidar = Lidar(self.client, self.config.lidar)
        self.camera = Camera(self.client, self.scene, self.config.camera, self.world.lighting)
        self.body = BodyClearance(self.config.robot, self.world.walls, self.world.obstacles)
        self._extra: list[Obstacle] = []
        dt = self.config.robot.dt_s
        self._lidar_period = _period(self.config.lidar.rate_hz, dt)
        self._camera_period = _period(self.config.camera.rate_hz, dt)
        self._seeded = False
        self._steps = 0
        #: wall time [s] spent ray casting scans and rendering camera frames inside ``step``
        #: and ``reset`` (their counts too), for per-stage timings; never reset by ``reset``
        self.sensor_time_s = {"scan": 0.0, "render": 0.0}
        self.sensor_calls = {"scan": 0, "render": 0}
        self.pose = self.world.start
        self.odom_pose = Pose2D(0.0, 0.0, 0.0)
        self._rng_sensor: np.random.Generator = stream(self._default_seed, "sensor_noise")
        self._rng_motion: np.random.Generator = stream(self._default_seed, "motion_noise")

    # -- properties -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._steps * self.config.robot.dt_s

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """All obstacles now in the world: the spec's, then those added since."""
        return self.world.obstacles + tuple(self._extra)

    # -- API --------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode.

        ``options``: ``"start"`` (Pose2D, default the world's start) and ``"obstacles"``
        (obstacles to add to the world for this episode; those of the previous episode are
        removed first).
        """
        options = dict(options or {})
        unknown = set(options) - {"start", "obstacles"}
        if unknown:
            raise SimulationError(f"reset: unknown option {sorted(unknown)[0]!r}")
        if seed is not None or not self._seeded:
            s = self._default_seed if seed is None else int(seed)
            self._rng_sensor = stream(s, "sensor_noise")
            self._rng_motion = stream(s, "motion_noise")
            self._seeded = True
        for i in range(len(self._extra)):
            self.scene.remove_obstacle(len(self.world.obstacles) + i)
        self._extra = []
        for o in options.get("obstacles", ()):
            self.add_obstacle(o)
        self.body.set_obstacles(self.obstacles)
        self.pose = options.get("start", self.world.start)
        if not isinstance(self.pose, Pose2D):
            raise SimulationError("reset: option 'start' must be a Pose2D")
        self.odom_pose = Pose2D(0.0, 0.0, 0.0)
        self._steps = 0
        obs, info = self._observe(force=True)
        info["collision"] = False
        return obs, info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Apply command ``action = (v [m/s], w [rad/s])`` for one control period."""
        try:
            v, w = (float(a) for a in np.asarray(action, dtype=np.float64).reshape(2))
        except (TypeError, ValueError):
            raise SimulationError(f"step: action must be (v, w), got {action!r}") from None
        if not (np.isfinite(v) and np.isfinite(w)):
            raise SimulationError(f"step: action must be finite, got ({v}, {w})")
        rc = self.config.robot
        v = float(np.clip(v, -rc.v_max, rc.v_max))
        w = float(np.clip(w, -rc.w_max, rc.w_max))
        wheel_pose = integrate_unicycle(self.pose, v, w, rc.dt_s)
        collision = self.body.clearance(wheel_pose) < 0.0
        self.odom_pose = sample_odometry(
            self.odom_pose, self.pose, wheel_pose, self.config.odometry, self._rng_motion
        )
        if not collision:
            self.pose = wheel_pose
        self._steps += 1
        obs, info = self._observe(force=False)
        info["collision"] = collision
        terminated = bool(collision or info["reached_goal"])
        truncated = self.max_steps is not None and self._steps >= self.max_steps
        return obs, 0.0, terminated, bool(truncated), info

    def close(self) -> None:
        self.client.close()

    def __enter__(self) -> NavEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- world changes (tests, episodes) ----------------------------------------------------
    def add_obstacle(self, o: Obstacle) -> int:
        """Add an obstacle now (e.g. one that emerges after mapping); returns its index."""
        index = len(self.world.obstacles) + len(self._extra)
        self.scene.add_obstacle(o, index)
        self._extra.append(o)
        self.body.set_obstacles(self.obstacles)
        return index

    def move_obstacle(self, index: int, x: float, y: float, yaw: float) -> None:
        """Move obstacle ``index`` (one added with :meth:`add_obstacle`)."""
        k = index - len(self.world.obstacles)
        if not 0 <= k < len(self._extra):
            raise SimulationError(f"move_obstacle: no added obstacle {index}")
        from dataclasses import replace

        self._extra[k] = replace(self._extra[k], x=x, y=y, yaw=yaw)
        self.scene.move_obstacle(index, x, y, yaw)
        self.body.set_obstacles(self.obstacles)

    def teleport(self, pose: Pose2D) -> None:
        """Move the robot without its odometry noticing (a kidnapping)."""
        self.pose = pose

    # -- sensing ----------------------------------------------------------------------------
    def scan(self, pose: Pose2D | None = None, *, noise: bool = True) -> LaserScan:
        return self.lidar.scan(pose or self.pose, self._rng_sensor if noise else None, self.time)

    def render(self, pose: Pose2D | None = None) -> CameraFrame:
        """Camera frame with ground truth from ``pose`` (default the robot's), for datasets."""
        return self.camera.render(pose or self.pose, self.time)

    def render_stereo(self, pose: Pose2D | None = None) -> StereoFrame:
        return self.camera.render_stereo(pose or self.pose, self.time)

    def _observe(self, *, force: bool) -> tuple[dict[str, Any], dict[str, Any]]:
        cfg = self.config
        t = self.time
        obs: dict[str, Any] = {
            "scan": None,
            "odom": Odometry(self.odom_pose, t),
            "image": None,
            "image_right": None,
        }
        info: dict[str, Any] = {
            "pose": self.pose,
            "t": t,
            "camera_gt": None,
            "camera_right_gt": None,
        }
        if force or self._steps % self._lidar_period == 0:
            t0 = time.perf_counter()
            obs["scan"] = self.scan()
            self.sensor_time_s["scan"] += time.perf_counter() - t0
            self.sensor_calls["scan"] += 1
        if cfg.render_camera and (force or self._steps % self._camera_period == 0):
            t0 = time.perf_counter()
            if cfg.render_stereo:
                pair = self.camera.render_stereo(self.pose, t)
                info["camera_gt"], info["camera_right_gt"] = pair.left, pair.right
                obs["image_right"] = pair.right.image
            else:
                info["camera_gt"] = self.camera.render(self.pose, t)
            obs["image"] = info["camera_gt"].image
            self.sensor_time_s["render"] += time.perf_counter() - t0
            self.sensor_calls["render"] += 1
        clearance, owner = self.body.nearest(self.pose)
        info["clearance_m"] = clearance
        info["nearest_owner"] = owner
        d = float(np.hypot(self.pose.x - self.world.goal.x, self.pose.y - self.world.goal.y))
        info["distance_to_goal_m"] = d
        info["reached_goal"] = d <= self.goal_tolerance_m
        return obs, info
