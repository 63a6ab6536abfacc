"""Closed-loop localization episodes in the simulator: tracking, global localization and
kidnapping, the runs behind ``hetnav eval localization`` and the integration tests.

The robot drives along grid-A* paths planned on the ground-truth body-band map, steered by a
small proportional follower that sees the true pose: what is under test is the filter, not
the controller (the pure-pursuit controller is a later stage). AMCL sees only what the
robot's sensors give, the LiDAR scan and the noisy wheel odometry, and the estimate of each
filter update is compared with the true pose at that instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from hetnav.config import AmclConfig, PlannerConfig, SimConfig, SlamConfig
from hetnav.errors import PlanningError
from hetnav.localization.amcl import Amcl
from hetnav.mapping.logs import ScanLog
from hetnav.mapping.slam import run_slam
from hetnav.metrics import pose_errors
from hetnav.planning.costmap import Costmap
from hetnav.planning.replan import plan_on_costmap, remaining_path
from hetnav.rng import stream
from hetnav.sim import NavEnv
from hetnav.types import OccupancyGrid, Pose2D, wrap_angle
from hetnav.worldgen.groundtruth import occupancy_grid
from hetnav.worldgen.spec import WorldSpec

__all__ = [
    "CONVERGED_XY_M",
    "CONVERGED_YAW_RAD",
    "Driver",
    "EpisodeTrace",
    "lidar_band_grid",
    "run_global",
    "run_kidnap",
    "run_tracking",
    "slam_map",
]

#: nav2's system-test tolerance for a localized robot [m], and our yaw tolerance [rad]
CONVERGED_XY_M = 0.25
CONVERGED_YAW_RAD = math.radians(10.0)

#: clearance the driver keeps from the body-band map: footprint radius plus a margin [m]
_DRIVE_RADIUS_M = 0.35
_LOOKAHEAD_M = 0.3


def lidar_band_grid(spec: WorldSpec, resolution: float = 0.05) -> OccupancyGrid:
    """The "map from ground truth": the world's occupancy in the LiDAR plane band
    ``(0.30, 0.30)`` m at ``resolution``."""
    return occupancy_grid(spec, resolution, (0.30, 0.30))


class Driver:
    """Follows A* paths to goals on the ground-truth body-band map, from the true pose.

    Parameters
    ----------
    spec : the world
    rng : draws random goals (and poses) over the drivable cells
    """

    def __init__(self, spec: WorldSpec, rng: np.random.Generator) -> None:
        body = occupancy_grid(spec, 0.05, (0.0, 0.60))
        self.costmap = Costmap(
            body, PlannerConfig(robot_radius_m=_DRIVE_RADIUS_M, inflation_radius_m=0.8)
        )
        self.grid = body
        free = self.costmap.free()
        # keep the drivable region the world's start lies in (or the largest one)
        lab, n = ndimage.label(free, structure=np.ones((3, 3)))
        sc = body.world_to_cell(np.array([spec.start.x, spec.start.y]))
        keep = int(lab[sc[1], sc[0]]) if body.in_bounds(sc) else 0
        if keep == 0 and n > 0:
            keep = int(np.argmax(np.bincount(lab.ravel())[1:])) + 1
        iy, ix = np.nonzero(lab == keep)
        self._cells = np.stack([ix, iy], axis=-1)
        self.rng = rng
        self.path: np.ndarray | None = None
        self.goal: np.ndarray | None = None

    def random_pose(self, away_from: Pose2D | None = None, min_distance_m: float = 0.0) -> Pose2D:
        """A drivable pose with uniform yaw, at least ``min_distance_m`` from ``away_from``."""
        for _ in range(10_000):
            xy = self.grid.cell_to_world(self._cells[self.rng.integers(len(self._cells))])
            if (
                away_from is not None
                and math.hypot(xy[0] - away_from.x, xy[1] - away_from.y) < min_distance_m
            ):
                continue
            return Pose2D(float(xy[0]), float(xy[1]), float(self.rng.uniform(-math.pi, math.pi)))
        raise PlanningError(f"no drivable pose {min_distance_m} m from {away_from}")

    def set_goal(self, start: Pose2D, goal_xy: np.ndarray | None = None) -> None:
        """Plan from ``start`` to ``goal_xy`` (a random drivable goal at least 3 m away when
        ``None``; redrawn until one is reachable)."""
        for _ in range(50):
            g = goal_xy
            if g is None:
                p = self.random_pose(start, 3.0)
                g = np.array([p.x, p.y])
            try:
                path, _ = plan_on_costmap(self.costmap, np.array([start.x, start.y]), g)
            except PlanningError:
                if goal_xy is not None:
                    raise
                continue
            self.path = path.points
            self.goal = np.asarray(g, dtype=np.float64)
            return
        raise PlanningError(f"no reachable goal from {start}")

    def command(self, pose: Pose2D, v_max: float, w_max: float) -> tuple[float, float] | None:
        """``(v, w)`` towards a point ``_LOOKAHEAD_M`` ahead on the path; ``None`` once the
        goal is within 0.2 m."""
        if self.path is None or self.goal is None:
            return None
        xy = np.array([pose.x, pose.y])
        if math.hypot(*(self.goal - xy)) < 0.2:
            return None
        rest = remaining_path(self.path, xy)
        seg = np.diff(rest, axis=0)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        target = rest[-1] if arc[-1] <= _LOOKAHEAD_M else rest[np.searchsorted(arc, _LOOKAHEAD_M)]
        err = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.theta)
        w = float(np.clip(2.0 * err, -w_max, w_max))
        v = v_max * max(0.0, math.cos(err)) ** 2 if abs(err) < math.radians(50) else 0.0
        return v, w


@dataclass
class EpisodeTrace:
    """What one episode recorded, one row per filter update (and per simulator step).

    truth, estimate : (K, 3) ndarray of float64, true and estimated poses at each update
    xy_error_m, yaw_error_rad : (K,) ndarray of float64, their differences
    lost : (K,) ndarray of bool, the estimate's ``lost`` flag
    n_particles : (K,) ndarray of int64
    step_truth, step_estimate : (S, 3) true pose and the estimate carried by odometry
        (:meth:`Amcl.pose_at`) at every simulator step, what a consumer of the pose sees
    kidnap_update : index of the first update after the kidnapping (-1: none)
    collisions : simulator steps that collided
    """

    truth: np.ndarray
    estimate: np.ndarray
    lost: np.ndarray
    n_particles: np.ndarray
    step_truth: np.ndarray
    step_estimate: np.ndarray
    kidnap_update: int = -1
    collisions: int = 0
    xy_error_m: np.ndarray = field(init=False)
    yaw_error_rad: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.xy_error_m, self.yaw_error_rad = pose_errors(self.estimate, self.truth)

    @property
    def steps(self) -> int:
        """Simulator steps taken."""
        return int(self.step_truth.shape[0])

    def step_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xy [m], yaw [rad])`` errors ``(S,)`` of the odometry-carried estimate."""
        return pose_errors(self.step_estimate, self.step_truth)

    def converged(self, k: int) -> bool:
        """Whether update ``k`` is within :data:`CONVERGED_XY_M` and
        :data:`CONVERGED_YAW_RAD` of the truth."""
        return bool(
            self.xy_error_m[k] <= CONVERGED_XY_M and abs(self.yaw_error_rad[k]) <= CONVERGED_YAW_RAD
        )

    def first_converged(self, start: int = 0) -> int:
        """First update index ``>= start`` from which every later update is converged
        (-1 if none)."""
        ok = (self.xy_error_m <= CONVERGED_XY_M) & (np.abs(self.yaw_error_rad) <= CONVERGED_YAW_RAD)
        ok = ok[start:]
        if ok.size == 0 or not ok[-1]:
            return -1
        bad = np.flatnonzero(~ok)
        return start + (int(bad[-1]) + 1 if bad.size else 0)


@dataclass
class _Recorder:
    """Rows of an :class:`EpisodeTrace` as they come."""

    truth: list[np.ndarray] = field(default_factory=list)
    estimate: list[np.ndarray] = field(default_factory=list)
    lost: list[bool] = field(default_factory=list)
    count: list[int] = field(default_factory=list)
    step_truth: list[np.ndarray] = field(default_factory=list)
    step_estimate: list[np.ndarray] = field(default_factory=list)
    collisions: int = 0

    def trace(self, kidnap_update: int = -1) -> EpisodeTrace:
        return EpisodeTrace(
            np.array(self.truth).reshape(-1, 3),
            np.array(self.estimate).reshape(-1, 3),
            np.array(self.lost, dtype=bool),
            np.array(self.count, dtype=np.int64),
            np.array(self.step_truth).reshape(-1, 3),
            np.array(self.step_estimate).reshape(-1, 3),
            kidnap_update,
            self.collisions,
        )


def _drive(
    env: NavEnv,
    amcl: Amcl,
    driver: Driver,
    obs: dict,
    info: dict,
    rec: _Recorder,
    *,
    n_updates: int | None,
    max_steps: int,
    stop_at_goal: bool = False,
) -> tuple[dict, dict]:
    """Step until ``n_updates`` more filter updates (or the goal with ``stop_at_goal``, or
    ``max_steps``), recording into ``rec``; a new random goal is drawn whenever one is
    reached. Returns the last ``(obs, info)``."""
    rc = env.config.robot
    done = 0
    for _ in range(max_steps):
        if obs["scan"] is not None and amcl.update(obs["odom"].pose, obs["scan"]):
            e = amcl.estimate()
            rec.truth.append(info["pose"].as_array())
            rec.estimate.append(e.pose.as_array())
            rec.lost.append(e.lost)
            rec.count.append(amcl.n_particles)
            done += 1
            if n_updates is not None and done >= n_updates:
                break
        cmd = driver.command(info["pose"], rc.v_max, rc.w_max)
        if cmd is None:
            if stop_at_goal:
                break
            driver.set_goal(info["pose"])
            cmd = driver.command(info["pose"], rc.v_max, rc.w_max) or (0.0, 0.5)
        obs, _, _, _, info = env.step(cmd)
        rec.collisions += int(info["collision"])
        rec.step_truth.append(info["pose"].as_array())
        rec.step_estimate.append(amcl.pose_at(obs["odom"].pose).as_array())
    return obs, info


def run_tracking(
    spec: WorldSpec,
    grid: OccupancyGrid,
    config: AmclConfig,
    seed: int,
    *,
    sim: SimConfig | None = None,
    initial_std: tuple[float, float] | None = None,
    max_steps: int = 3000,
) -> EpisodeTrace:
    """Drive from the world's start to its goal with AMCL initialised about the true start.

    initial_std : ``(xy [m], yaw [rad])`` of the initial Gaussian (default the config's)
    """
    with NavEnv(spec, sim or SimConfig(render_camera=False)) as env:
        obs, info = env.reset(seed=seed)
        amcl = Amcl(grid, config, rng=stream(seed, "particles"))
        cov = None
        if initial_std is not None:
            cov = np.diag([initial_std[0] ** 2, initial_std[0] ** 2, initial_std[1] ** 2])
        amcl.initialize(info["pose"], cov)
        driver = Driver(spec, stream(seed, "world"))
        driver.set_goal(info["pose"], np.array([spec.goal.x, spec.goal.y]))
        rec = _Recorder()
        _drive(
            env,
            amcl,
            driver,
            obs,
            info,
            rec,
            n_updates=None,
            max_steps=max_steps,
            stop_at_goal=True,
        )
    return rec.trace()


def run_global(
    spec: WorldSpec,
    grid: OccupancyGrid,
    config: AmclConfig,
    seed: int,
    *,
    n_updates: int = 20,
    sim: SimConfig | None = None,
    max_steps: int = 3000,
) -> EpisodeTrace:
    """Global localization: a random drivable start, particles uniform over free space,
    ``n_updates`` filter updates while driving to random goals."""
    with NavEnv(spec, sim or SimConfig(render_camera=False)) as env:
        driver = Driver(spec, stream(seed, "world"))
        start = driver.random_pose()
        obs, info = env.reset(seed=seed, options={"start": start})
        amcl = Amcl(grid, config, rng=stream(seed, "particles"))
        amcl.initialize_global()
        driver.set_goal(start)
        rec = _Recorder()
        _drive(env, amcl, driver, obs, info, rec, n_updates=n_updates, max_steps=max_steps)
    return rec.trace()


def run_kidnap(
    spec: WorldSpec,
    grid: OccupancyGrid,
    config: AmclConfig,
    seed: int,
    *,
    before_updates: int = 10,
    after_updates: int = 30,
    min_jump_m: float = 5.0,
    sim: SimConfig | None = None,
    max_steps: int = 5000,
) -> EpisodeTrace:
    """Kidnapping: track from a random drivable start for ``before_updates`` updates, then
    teleport the robot to a random drivable pose at least ``min_jump_m`` away (odometry does
    not notice) and run ``after_updates`` more. ``kidnap_update`` is the first update after
    the jump."""
    with NavEnv(spec, sim or SimConfig(render_camera=False)) as env:
        driver = Driver(spec, stream(seed, "world"))
        start = driver.random_pose()
        obs, info = env.reset(seed=seed, options={"start": start})
        amcl = Amcl(grid, config, rng=stream(seed, "particles"))
        amcl.initialize(start)
        driver.set_goal(start)
        rec = _Recorder()
        obs, info = _drive(
            env, amcl, driver, obs, info, rec, n_updates=before_updates, max_steps=max_steps
        )
        kidnap_update = len(rec.truth)
        target = driver.random_pose(info["pose"], min_jump_m)
        env.teleport(target)
        obs["scan"] = env.scan()
        info["pose"] = target
        driver.set_goal(target)
        _drive(env, amcl, driver, obs, info, rec, n_updates=after_updates, max_steps=max_steps)
    return rec.trace(kidnap_update)


def slam_map(
    spec: WorldSpec,
    seed: int,
    *,
    sim: SimConfig | None = None,
    slam: SlamConfig | None = None,
    max_steps: int = 3000,
) -> tuple[OccupancyGrid, ScanLog]:
    """The "map from SLAM": drive from the world's start to its goal, log every scan with
    its wheel odometry, and run :func:`hetnav.mapping.slam.run_slam` on the log, its first
    pose the true start (so that the map's frame is the world's).

    Returns the SLAM map and the log it was built from.
    """
    stamps: list[float] = []
    odom: list[np.ndarray] = []
    ranges: list[np.ndarray] = []
    with NavEnv(spec, sim or SimConfig(render_camera=False)) as env:
        obs, info = env.reset(seed=seed)
        driver = Driver(spec, stream(seed, "world"))
        driver.set_goal(info["pose"], np.array([spec.goal.x, spec.goal.y]))
        rc = env.config.robot
        scan0 = obs["scan"]
        for _ in range(max_steps):
            if obs["scan"] is not None:
                stamps.append(obs["scan"].stamp)
                odom.append(obs["odom"].pose.as_array())
                ranges.append(obs["scan"].ranges)
            cmd = driver.command(info["pose"], rc.v_max, rc.w_max)
            if cmd is None:
                break
            obs, _, _, _, info = env.step(cmd)
    log = ScanLog(
        np.array(stamps),
        np.array(odom).reshape(-1, 3),
        np.stack(ranges),
        scan0.angle_min,
        scan0.angle_increment,
        scan0.range_min,
        scan0.range_max,
        source=f"{spec.name} seed {seed}",
    )
    result = run_slam(log, slam, rng=stream(seed, "particles"), initial_pose=spec.start)
    return result.grid, log
