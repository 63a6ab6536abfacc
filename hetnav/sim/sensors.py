"""Simulated sensors, ROS conventions: a planar LiDAR by ``rayTestBatch`` and a pinhole RGB
camera (with a rectified stereo twin) by the tiny renderer.

LiDAR ranges follow REP-117: ``inf`` for no return within ``range_max`` (and for dropped
beams), ``-inf`` for a return closer than ``range_min``. Camera depth is the linearised
z-buffer, metres along the optical axis, 0 where nothing was rendered; labels map each
pixel's body to road / wall / obstacle.
"""

from __future__ import annotations

import math
import operator

import numpy as np

from hetnav.config import CameraConfig, LidarConfig
from hetnav.errors import SimulationError
from hetnav.geometry import pose2d_to_transform
from hetnav.sim.client import BulletClient, p
from hetnav.sim.scene import Scene
from hetnav.types import CameraFrame, LaserScan, Pose2D, StereoFrame
from hetnav.worldgen.spec import Lighting

__all__ = ["EYE_NUDGES_M", "EYE_PLANE_MARGIN_M", "Camera", "Lidar"]

EYE_PLANE_MARGIN_M = 1e-4
EYE_NUDGES_M = tuple(s * k * 2.5e-4 for k in range(1, 9) for s in (1.0, -1.0))
_NUDGE_REACH_M = max(abs(s) for s in EYE_NUDGES_M) + EYE_PLANE_MARGIN_M
#: threads PyBullet casts a scan's rays on (each ray on its own: the result is the same for
#: any count); on this 2-core machine 2 takes a 360-beam scan from 0.66 to 0.46 ms
RAY_THREADS = 2
#: fields of a ``rayTestBatch`` result: the body hit (-1: none) and the hit fraction
_HIT_BODY, _HIT_FRACTION = operator.itemgetter(0), operator.itemgetter(2)


class Lidar:
    """A 2D laser scanner mounted at ``config.T_base_lidar``."""

    def __init__(self, client: BulletClient, config: LidarConfig) -> None:
        self.client = client
        self.config = config
        self._local_angles = config.angle_min + config.angle_increment * np.arange(config.beams)

    def scan(self, pose: Pose2D, rng: np.random.Generator | None, stamp: float = 0.0) -> LaserScan:
        """Ray-cast a scan from robot pose ``pose``; ``rng=None`` gives a noise-free scan."""
        cfg = self.config
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        ox = pose.x + c * cfg.x_m
        oy = pose.y + s * cfg.x_m
        ang = self._local_angles + pose.theta
        n = cfg.beams
        froms = np.empty((n, 3))
        froms[:, 0], froms[:, 1], froms[:, 2] = ox, oy, cfg.height_m
        tos = froms.copy()
        tos[:, 0] += cfg.range_max_m * np.cos(ang)
        tos[:, 1] += cfg.range_max_m * np.sin(ang)
        # arrays go in as they are (the same rays, and no list conversion to pay for)
        hits = self.client.call(p.rayTestBatch, froms, tos, numThreads=RAY_THREADS)
        # hit fraction and body id of each ray (C-level getters: no Python per ray)
        frac = np.fromiter(map(_HIT_FRACTION, hits), float, count=n)
        frac[np.fromiter(map(_HIT_BODY, hits), np.int64, count=n) < 0] = np.inf
        ranges = frac * cfg.range_max_m
        if rng is not None:
            # draw for every beam, hit or not, so readings stay aligned with the stream
            noise = rng.normal(0.0, cfg.sigma_m, size=n) if cfg.sigma_m > 0 else np.zeros(n)
            drop = rng.random(n) < cfg.dropout
            ranges = ranges + noise
            ranges[drop] = np.inf
        ranges[ranges > cfg.range_max_m] = np.inf
        ranges[ranges < cfg.range_min_m] = -np.inf
        return LaserScan(
            ranges=ranges.astype(np.float32),
            angle_min=cfg.angle_min,
            angle_increment=cfg.angle_increment,
            range_min=cfg.range_min_m,
            range_max=cfg.range_max_m,
            stamp=stamp,
            frame_id="lidar",
        )


class Camera:
    """A forward pinhole camera at ``config.T_base_camera`` rendering RGB, depth, labels."""

    def __init__(
        self, client: BulletClient, scene: Scene, config: CameraConfig, lighting: Lighting
    ) -> None:
        self.client = client
        self.scene = scene
        self.config = config
        self.intrinsics = config.intrinsics
        self.lighting = lighting
        vfov_deg = math.degrees(self.intrinsics.vfov)
        self._proj = self.client.call(
            p.computeProjectionMatrixFOV,
            vfov_deg,
            config.width / config.height,
            config.near_m,
            config.far_m,
        )

    def T_world_camera(self, pose: Pose2D) -> np.ndarray:
        return pose2d_to_transform(pose.as_array()) @ self.config.T_base_camera

    def render(
        self,
        pose: Pose2D,
        stamp: float = 0.0,
        *,
        offset_x_m: float = 0.0,
        frame_id: str = "camera_optical",
    ) -> CameraFrame:
        """Render the view from robot pose ``pose``; ``offset_x_m`` shifts the camera along
        its optical x axis (the right camera of a stereo pair)."""
        cfg = self.config
        T = self.T_world_camera(pose)
        fwd, down = T[:3, 2], T[:3, 1]
        eye = T[:3, 3] + offset_x_m * T[:3, 0]
        eye = eye + self._eye_nudge(eye, fwd) * fwd
        T = T.copy()
        T[:3, 3] = eye
        view = self.client.call(
            p.computeViewMatrix, eye.tolist(), (eye + fwd).tolist(), (-down).tolist()
        )
        lt = self.lighting
        _, _, rgba, zbuf, seg = self.client.call(
            p.getCameraImage,
            cfg.width,
            cfg.height,
            viewMatrix=view,
            projectionMatrix=self._proj,
            renderer=p.ER_TINY_RENDERER,
            lightDirection=list(lt.direction),
            lightColor=list(lt.color),
            lightAmbientCoeff=lt.ambient,
            lightDiffuseCoeff=lt.diffuse,
            lightSpecularCoeff=lt.specular,
            shadow=int(lt.shadow),
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height, cfg.width, 4)[:, :, :3]
        z = np.asarray(zbuf, dtype=np.float64).reshape(cfg.height, cfg.width)
        near, far = cfg.near_m, cfg.far_m
        depth = far * near / (far - (far - near) * z)
        depth[z >= 1.0] = 0.0
        labels, instances = self.scene.labels_of(
            np.asarray(seg, dtype=np.int64).reshape(cfg.height, cfg.width)
        )
        return CameraFrame(
            rgb=np.ascontiguousarray(rgb),
            depth=depth.astype(np.float32),
            labels=labels,
            instances=instances,
            intrinsics=self.intrinsics,
            stamp=stamp,
            frame_id=frame_id,
            T_world_camera=T,
        )

    def _eye_nudge(self, eye: np.ndarray, fwd: np.ndarray) -> float:
        """Shift [m] along the optical axis that keeps every vertex off the eye plane.

        The tiny renderer loops forever on a vertex at depth 0 (to float32 precision); at
        world coordinates of tens of metres that precision is a few micrometres. When a vertex
        lies within ``EYE_PLANE_MARGIN_M`` of the plane, the eye moves by the smallest of
        ``EYE_NUDGES_M`` that clears every vertex (the frame's ``T_world_camera`` records it).
        """
        d = self.scene.vertices() @ fwd - float(eye @ fwd)
        near = d[np.abs(d) < _NUDGE_REACH_M]
        if np.abs(near).min(initial=np.inf) >= EYE_PLANE_MARGIN_M:
            return 0.0
        for shift in EYE_NUDGES_M:
            if np.abs(near - shift).min() >= EYE_PLANE_MARGIN_M:
                return shift
        raise SimulationError("no camera position clears the scene's vertices")  # pragma: no cover

    def render_stereo(self, pose: Pose2D, stamp: float = 0.0) -> StereoFrame:
        """A rectified pair: the left camera is the mounted one, the right sits
        ``stereo_baseline_m`` along its optical +x."""
        b = self.config.stereo_baseline_m
        left = self.render(pose, stamp)
        right = self.render(pose, stamp, offset_x_m=b, frame_id="camera_right_optical")
        return StereoFrame(left=left, right=right, baseline=b)
