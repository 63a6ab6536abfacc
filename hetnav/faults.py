"""Faults injected into the closed loop (:func:`hetnav.episode.run_episode`), to show that the
loop survives them: it either succeeds or ends with the right outcome and cause, never
crashes and never runs past its timeout.

:class:`FaultConfig` is :attr:`hetnav.config.EpisodeConfig.faults`; its defaults switch every
fault off, and an episode without faults is bit for bit what it was before faults existed
(no draw, no extra log key). The faults:

========================= =========================================================================
fault                     what happens
========================= =========================================================================
``camera_drop_p``         each camera frame is missing with this probability: the perception
                          stages get nothing that step (the fuser runs on the scan alone)
``lidar_nan_p``           each beam of each scan reads NaN with this probability
``lidar_drop_p``          each beam reads no return (``inf``) with this probability
``odom_slip_rate_hz``     bursts of wheel slip start at this mean rate (Poisson); during a burst
                          (``odom_slip_duration_s`` on average, each drawn uniformly in 0.5 to
                          1.5 times that) the odometry reports ``odom_slip_scale`` times the
                          translation and ``odom_slip_yaw_rad_s`` of extra turn per second
``kidnap_at_s``           at this time (>= 0) the true robot is teleported by
                          ``kidnap_dx_m`` forward, ``kidnap_dy_m`` to the left (its own frame)
                          and ``kidnap_dyaw_rad``; its odometry does not notice. A target in
                          geometry is shortened (3/4, 1/2, 1/4 of the displacement)
``seg_empty_from_s``      from this time (>= 0; 0: always) segmentation returns no obstacle pixel
``move_obstacle_after_s`` this long (>= 0) after the first new obstacle is first detected, it is
                          moved ``move_obstacle_m`` at ``move_obstacle_bearing_deg`` from the
                          robot's line of sight to it (90: to the robot's left; the mirror side
                          and shorter moves are tried when that place is taken)
========================= =========================================================================

Every fault draws from its own stream of the episode seed (``fault:camera``, ``fault:lidar``,
``fault:odom``; :func:`hetnav.rng.stream`), so faults never move the simulator's, the
particles' or the perception's draws, one fault never moves another's, and the same seed
gives the same faulted episode bit for bit. What happened is counted in the log's ``faults``
(:meth:`FaultInjector.record`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hetnav.errors import UsageError
from hetnav.types import LaserScan, Odometry, Pose2D

__all__ = ["FAULT_STREAMS", "FaultConfig", "FaultInjector", "parse_fault_items"]

#: the named random streams the faults draw from (:func:`hetnav.rng.stream`)
FAULT_STREAMS = ("fault:camera", "fault:lidar", "fault:odom")
#: a kidnap target or a moved obstacle keeps at least this much clearance [m]
PLACE_CLEARANCE_M = 0.05
#: a moved obstacle stays at least this far from the robot's body [m]
MOVE_ROBOT_CLEARANCE_M = 0.3


@dataclass(frozen=True)
class FaultConfig:
    """The faults of one episode (module docstring); the defaults switch every one off.
    Times are simulated seconds; a negative time never comes."""

    camera_drop_p: float = 0.0
    lidar_nan_p: float = 0.0
    lidar_drop_p: float = 0.0
    odom_slip_rate_hz: float = 0.0
    odom_slip_duration_s: float = 1.0
    odom_slip_scale: float = 2.0
    odom_slip_yaw_rad_s: float = 0.0
    kidnap_at_s: float = -1.0
    kidnap_dx_m: float = 0.0
    kidnap_dy_m: float = 0.0
    kidnap_dyaw_rad: float = 0.0
    seg_empty_from_s: float = -1.0
    move_obstacle_after_s: float = -1.0
    move_obstacle_m: float = 1.0
    move_obstacle_bearing_deg: float = 90.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise ValueError(f"{f.name}: must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"{f.name}: must be finite, got {v}")
            object.__setattr__(self, f.name, float(v))
        for name in ("camera_drop_p", "lidar_nan_p", "lidar_drop_p"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name}: must be in [0, 1], got {p}")
        if self.lidar_nan_p + self.lidar_drop_p > 1.0:
            raise ValueError(
                "lidar_nan_p + lidar_drop_p: must be <= 1, got "
                f"{self.lidar_nan_p + self.lidar_drop_p}"
            )
        if self.odom_slip_rate_hz < 0:
            raise ValueError(f"odom_slip_rate_hz: must be >= 0, got {self.odom_slip_rate_hz}")
        if self.odom_slip_duration_s <= 0:
            raise ValueError(f"odom_slip_duration_s: must be > 0, got {self.odom_slip_duration_s}")
        if self.odom_slip_scale < 0:
            raise ValueError(f"odom_slip_scale: must be >= 0, got {self.odom_slip_scale}")
        if self.move_obstacle_m <= 0:
            raise ValueError(f"move_obstacle_m: must be > 0, got {self.move_obstacle_m}")

    @property
    def active(self) -> bool:
        """Whether any fault is on."""
        return (
            self.camera_drop_p > 0
            or self.lidar_nan_p > 0
            or self.lidar_drop_p > 0
            or self.odom_slip_rate_hz > 0
            or self.kidnap_at_s >= 0
            or self.seg_empty_from_s >= 0
            or self.move_obstacle_after_s >= 0
        )

    def changed(self) -> dict[str, float]:
        """The fields that differ from the defaults."""
        d = FaultConfig()
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(d, f.name)
        }

    @classmethod
    def coerce(cls, value: Any) -> FaultConfig:
        """A FaultConfig from itself, ``None`` (all off) or a mapping of its fields (what
        ``dataclasses.asdict`` of an EpisodeConfig and a suite's settings hold)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            names = {f.name for f in dataclasses.fields(cls)}
            bad = sorted(set(value) - names)
            if bad:
                raise ValueError(f"{bad[0]}: unknown fault (known: {', '.join(sorted(names))})")
            return cls(**value)
        raise ValueError(f"faults: must be a table of faults, got {type(value).__name__}")


def parse_fault_items(items: list[str] | None, option: str = "--fault") -> FaultConfig:
    """``["camera_drop_p=0.2", "kidnap_at_s=5"]`` -> FaultConfig; a bad item raises a one-line
    :class:`UsageError` naming it."""
    names = [f.name for f in dataclasses.fields(FaultConfig)]
    kw: dict[str, float] = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep:
            raise UsageError(f"{option}: expected NAME=VALUE (camera_drop_p=0.2), got {item!r}")
        if key not in names:
            raise UsageError(f"{option}: unknown fault {key!r} (known: {', '.join(names)})")
        try:
            kw[key] = float(text)
        except ValueError:
            raise UsageError(f"{option}: {key}: expected a number, got {text!r}") from None
    try:
        return FaultConfig(**kw)
    except ValueError as exc:
        raise UsageError(f"{option}: {exc}") from None


class FaultInjector:
    """Applies a :class:`FaultConfig` to one episode: the sensors' observations
    (:meth:`observe`), the segmentation (:meth:`seg_empty`), the kidnap (:meth:`kidnap`)
    and the obstacle's move (:meth:`move_due`, :meth:`move_candidates`, :meth:`moved`), and
    counts what happened (:meth:`record`)."""

    def __init__(self, config: FaultConfig, seed: int) -> None:
        from hetnav.rng import stream

        self.config = config
        self.rng_camera = stream(int(seed), "fault:camera")
        self.rng_lidar = stream(int(seed), "fault:lidar")
        self.rng_odom = stream(int(seed), "fault:odom")
        self.camera_frames = 0
        self.camera_dropped = 0
        self.scans = 0
        self.beams = 0
        self.nan_beams = 0
        self.dropped_beams = 0
        self.slip_bursts: list[list[float]] = []  # [start, duration] [s]
        self.slip_steps = 0
        self._burst_end = -math.inf
        self._odom_in: np.ndarray | None = None  # the last odometry pose the simulator gave
        self._odom_out: np.ndarray | None = None  # ... and the one reported
        self._t_prev = 0.0
        self.seg_empty_frames = 0
        self.kidnap_event: dict[str, Any] | None = None
        self.move_event: dict[str, Any] | None = None
        self._stale: np.ndarray | None = None
        self._cell_m = 0.05

    # -- sensors -----------------------------------------------------------------------------
    def observe(self, obs: dict[str, Any], info: dict[str, Any]) -> tuple[dict, dict]:
        """The observation (and the ground truth the camera stand-ins read) with this step's
        faults applied; the simulator's own dicts are not changed."""
        c = self.config
        t = float(info["t"])
        obs, info = dict(obs), dict(info)
        if c.camera_drop_p > 0 and info.get("camera_gt") is not None:
            self.camera_frames += 1
            if self.rng_camera.random() < c.camera_drop_p:
                self.camera_dropped += 1
                info["camera_gt"] = info["camera_right_gt"] = None
                obs["image"] = obs["image_right"] = None
        if (c.lidar_nan_p > 0 or c.lidar_drop_p > 0) and obs.get("scan") is not None:
            obs["scan"] = self._scan(obs["scan"])
        if c.odom_slip_rate_hz > 0:
            obs["odom"] = self._odom(obs["odom"], t)
        return obs, info

    def _scan(self, scan: LaserScan) -> LaserScan:
        c = self.config
        r = np.array(scan.ranges, dtype=np.float32)
        u = self.rng_lidar.random(r.size)
        nan = u < c.lidar_nan_p
        drop = ~nan & (u < c.lidar_nan_p + c.lidar_drop_p)
        r[nan] = np.nan
        r[drop] = np.inf
        self.scans += 1
        self.beams += int(r.size)
        self.nan_beams += int(nan.sum())
        self.dropped_beams += int(drop.sum())
        return dataclasses.replace(scan, ranges=r)

    def _odom(self, odom: Odometry, t: float) -> Odometry:
        from hetnav.geometry import se2_between, se2_compose

        c = self.config
        p = odom.pose.as_array()
        if self._odom_in is None:
            self._odom_in, self._odom_out, self._t_prev = p, p.copy(), t
            return odom
        dt = max(t - self._t_prev, 0.0)
        # two draws every step, burst or not: the bursts depend on time alone
        u, v = self.rng_odom.random(2)
        if t >= self._burst_end and u < -math.expm1(-c.odom_slip_rate_hz * dt):
            dur = c.odom_slip_duration_s * (0.5 + v)
            self._burst_end = t + dur
            self.slip_bursts.append([round(t, 6), round(dur, 6)])
        d = se2_between(self._odom_in, p)
        if t < self._burst_end:
            self.slip_steps += 1
            k = c.odom_slip_scale
            d = np.array([d[0] * k, d[1] * k, d[2] + c.odom_slip_yaw_rad_s * dt])
        self._odom_in, self._t_prev = p, t
        self._odom_out = se2_compose(self._odom_out, d)
        return dataclasses.replace(odom, pose=Pose2D.from_array(self._odom_out))

    # -- perception --------------------------------------------------------------------------
    def seg_empty(self, t: float) -> bool:
        """Whether segmentation returns nothing at time ``t`` (counted)."""
        s = self.config.seg_empty_from_s
        if s >= 0 and t >= s:
            self.seg_empty_frames += 1
            return True
        return False

    # -- the world ---------------------------------------------------------------------------
    def kidnap(self, t: float, pose: Pose2D, fits) -> Pose2D | None:
        """The pose to teleport the robot to at time ``t`` (once, the first step at or after
        ``kidnap_at_s``), or ``None``. ``fits(pose) -> bool`` says whether the body may stand
        there (inside the world, clear of geometry): a target that does not fit is
        shortened, and the kidnapping skipped when no shortening fits."""
        from hetnav.geometry import wrap_angle

        c = self.config
        if c.kidnap_at_s < 0 or t < c.kidnap_at_s or self.kidnap_event is not None:
            return None
        cos, sin = math.cos(pose.theta), math.sin(pose.theta)
        for scale in (1.0, 0.75, 0.5, 0.25):
            dx, dy = scale * c.kidnap_dx_m, scale * c.kidnap_dy_m
            to = Pose2D(
                pose.x + cos * dx - sin * dy,
                pose.y + sin * dx + cos * dy,
                wrap_angle(pose.theta + c.kidnap_dyaw_rad),
            )
            if fits(to):
                self.kidnap_event = {
                    "t": round(t, 6),
                    "from": pose.as_array().round(6).tolist(),
                    "to": to.as_array().round(6).tolist(),
                    "scale": scale,
                }
                return to
        self.kidnap_event = {
            "t": round(t, 6),
            "from": pose.as_array().round(6).tolist(),
            "skipped": "no target pose fits the world",
        }
        return None

    def move_due(self, t: float, detected_t: float | None) -> bool:
        """Whether the first detected new obstacle moves now (once)."""
        a = self.config.move_obstacle_after_s
        return a >= 0 and self.move_event is None and detected_t is not None and t >= detected_t + a

    def move_candidates(self, robot: Pose2D, x: float, y: float) -> list[tuple[float, float]]:
        """Where an obstacle at ``(x, y)`` may go, best first: ``move_obstacle_m`` at
        ``move_obstacle_bearing_deg`` from the robot's line of sight, then the mirror side,
        then 3/4 and 1/2 of the distance."""
        c = self.config
        sight = math.atan2(y - robot.y, x - robot.x)
        b = math.radians(c.move_obstacle_bearing_deg)
        out = []
        for scale in (1.0, 0.75, 0.5):
            for side in (b, -b) if b % math.pi else (b,):
                d = scale * c.move_obstacle_m
                out.append((x + d * math.cos(sight + side), y + d * math.sin(sight + side)))
        return out

    def moved(
        self, event: dict[str, Any], stale: np.ndarray | None = None, cell_m: float = 0.05
    ) -> None:
        """Note the move (or why it was skipped); ``stale (N, 2)``: points of the footprint
        the obstacle covered and covers no more, watched by :meth:`check_stale` on the
        costmap's cells of size ``cell_m``."""
        self.move_event = event
        self._stale = stale if stale is not None and len(stale) else None
        self._cell_m = float(cell_m)

    def check_stale(self, t: float, stamped_xy: np.ndarray) -> None:
        """Note the first time after the move that the costmap's stamped cells
        ``stamped_xy (N, 2)`` (their centres) hold none of the stale footprint's cells."""
        if self._stale is None or self.move_event is None or "stale_cleared_t" in self.move_event:
            return
        s = self._stale
        near = False
        if len(stamped_xy):
            # a stamped cell whose centre lies within a cell of a stale point holds it
            tol = self._cell_m**2
            for i in range(0, len(s), 256):
                d2 = (stamped_xy[:, None, 0] - s[None, i : i + 256, 0]) ** 2 + (
                    stamped_xy[:, None, 1] - s[None, i : i + 256, 1]
                ) ** 2
                if (d2 <= tol).any():
                    near = True
                    break
        if not near:
            self.move_event["stale_cleared_t"] = round(t, 6)
            self._stale = None

    # -- the log -----------------------------------------------------------------------------
    def record(self) -> dict[str, Any]:
        """What the faults did, for :attr:`hetnav.episode.EpisodeLog.faults`."""
        c = self.config
        out: dict[str, Any] = {"config": c.changed()}
        if c.camera_drop_p > 0:
            out["camera"] = {"frames": self.camera_frames, "dropped": self.camera_dropped}
        if c.lidar_nan_p > 0 or c.lidar_drop_p > 0:
            out["lidar"] = {
                "scans": self.scans,
                "beams": self.beams,
                "nan": self.nan_beams,
                "dropped": self.dropped_beams,
            }
        if c.odom_slip_rate_hz > 0:
            out["odom_slip"] = {"bursts": self.slip_bursts, "steps": self.slip_steps}
        if c.kidnap_at_s >= 0:
            out["kidnap"] = self.kidnap_event
        if c.seg_empty_from_s >= 0:
            out["seg_empty"] = {"frames": self.seg_empty_frames}
        if c.move_obstacle_after_s >= 0:
            out["move_obstacle"] = self.move_event
        return out
