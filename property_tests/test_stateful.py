"""Stateful properties: sequences of occupancy-grid updates against a model of the inverse
sensor model, and the fusion tracker's track lifecycle across frames."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

from hetnav.config import FusionConfig, InverseSensorModelConfig, LidarConfig
from hetnav.fusion.fuser import FusedTrack, HeterogeneousFusion
from hetnav.fusion.measurements import CameraObject, lidar_origin, polar_from
from hetnav.mapping.raycast import integrate_scan
from hetnav.mapping.synthetic import box_segments, cast
from hetnav.types import LaserScan, OccupancyGrid, Pose2D
from property_tests.strategies import seeds

# -- the occupancy grid under a sequence of scans -----------------------------------------------


def line_cells(a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells a beam from cell ``a`` to cell ``b`` crosses: one per step ``i`` of the major
    axis (``n`` steps), the minor axis at the integer nearest ``i m / n``, ties toward ``a``
    (``ceil(i m / n - 1/2)`` in integers)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    n, m = max(abs(dx), abs(dy)), min(abs(dx), abs(dy))
    out = []
    for i in range(n + 1):
        j = -((n - 2 * i * m) // (2 * n)) if n else 0
        step, side = (i, j) if abs(dx) >= abs(dy) else (j, i)
        out.append((a[0] + step * (1 if dx >= 0 else -1), a[1] + side * (1 if dy >= 0 else -1)))
    return out


class OccupancyGridUpdates(RuleBasedStateMachine):
    """Scans from anywhere (in the map, outside it, with no-returns, ``nan`` and short beams)
    integrated one after another, each compared with a model of the inverse sensor model:
    every cell a usable beam crosses gets ``l_free``, then every return's cell ``l_occ``,
    each addition clamped to ``[l_min, l_max]``."""

    @initialize(
        l_free=st.floats(-2.0, -0.05),
        l_occ=st.floats(0.05, 2.0),
        l_min=st.floats(-4.0, -0.1),
        l_max=st.floats(0.1, 4.0),
        clear_m=st.sampled_from([0.0, 2.0]),
        depth=st.sampled_from([0.0, 0.05]),
    )
    def make_grid(self, l_free, l_occ, l_min, l_max, clear_m, depth):
        self.model = InverseSensorModelConfig(
            l_free=l_free,
            l_occ=l_occ,
            l_min=l_min,
            l_max=l_max,
            no_return_clear_m=clear_m,
            max_range_m=4.0,
            hit_depth_m=depth,
        )
        self.grid = OccupancyGrid(np.zeros((40, 60), np.float32), 0.1, Pose2D(-3.0, -2.0))
        self.expect = np.zeros_like(self.grid.log_odds)
        self.touched = np.zeros(self.expect.shape, dtype=bool)

    @rule(
        seed=seeds,
        beams=st.integers(1, 24),
        x=st.floats(-4.0, 4.0),
        y=st.floats(-3.0, 3.0),
        th=st.floats(-math.pi, math.pi),
        offset=st.booleans(),
    )
    def integrate(self, seed, beams, x, y, th, offset):
        rng = np.random.default_rng(seed)
        r = rng.uniform(0.0, 6.0, beams)
        kind = rng.integers(0, 6, beams)  # a few beams of each special kind
        r[kind == 0] = np.inf
        r[kind == 1] = np.nan
        r[kind == 2] = 5.0  # exactly range_max: no return
        scan = LaserScan(r.astype(np.float32), rng.uniform(-3.0, 3.0), 0.26, 0.12, 5.0)
        lidar = np.array([0.2, -0.1, 0.3]) if offset else None
        pose = Pose2D(x, y, th)  # (its theta wrapped)
        integrate_scan(self.grid, scan, pose, self.model, lidar_pose=lidar)
        self._model_update(scan, pose.as_array(), lidar)

    def _model_update(self, scan: LaserScan, pose: np.ndarray, lidar: np.ndarray | None):
        m = self.model
        if lidar is not None:  # the LiDAR's pose in the world
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose = np.array(
                [
                    pose[0] + c * lidar[0] - s * lidar[1],
                    pose[1] + s * lidar[0] + c * lidar[1],
                    pose[2] + lidar[2],
                ]
            )
        frees, hits = [], []
        for r, a in zip(scan.ranges.astype(np.float64), scan.angles + pose[2], strict=True):
            if r == np.inf or r >= scan.range_max:  # no return: clear, mark nothing
                if m.no_return_clear_m <= 0:
                    continue
                length, hit = m.no_return_clear_m, False
            elif not r >= scan.range_min:  # nan, -inf or too short: ignored
                continue
            elif r > m.max_range_m:  # cut at max_range_m, marks nothing
                length, hit = m.max_range_m, False
            else:
                length, hit = r + m.hit_depth_m, True
            end = pose[:2] + length * np.array([np.cos(a), np.sin(a)])
            start, stop = (tuple(int(v) for v in self.grid.world_to_cell(p)) for p in (pose, end))
            cells = line_cells(start, stop)
            frees += cells[:-1] if hit else cells
            hits += cells[-1:] if hit else []
        lo, hi = np.float32(m.l_min), np.float32(m.l_max)
        for cells, add in ((frees, np.float32(m.l_free)), (hits, np.float32(m.l_occ))):
            for ix, iy in cells:
                if 0 <= ix < self.grid.width and 0 <= iy < self.grid.height:
                    self.expect[iy, ix] = min(max(self.expect[iy, ix] + add, lo), hi)
                    self.touched[iy, ix] = True

    @invariant()
    def log_odds_stay_within_the_clamp(self):
        lo = self.grid.log_odds
        assert lo.min() >= np.float32(self.model.l_min) and lo.max() <= np.float32(self.model.l_max)

    @invariant()
    def cells_no_beam_touched_stay_unknown(self):
        assert not self.grid.log_odds[~self.touched].any()

    @invariant()
    def the_grid_is_the_models(self):
        np.testing.assert_array_equal(self.grid.log_odds, self.expect)


OccupancyGridUpdates.TestCase.settings = settings(stateful_step_count=20)
test_occupancy_grid_updates = OccupancyGridUpdates.TestCase


# -- the fusion tracker's tracks across frames ------------------------------------------------

LIDAR = LidarConfig(sigma_m=0.0)
#: a box's range, bearing from the robot and half side [m, rad, m]
BOX = st.tuples(st.floats(0.8, 9.0), st.floats(-1.2, 1.2), st.floats(0.05, 0.3))


class TrackLifecycle(RuleBasedStateMachine):
    """Boxes appear, vanish and the robot moves; frames bring a scan, camera objects, both or
    nothing. Track ids are unique and never reused, every track's covariance is positive
    definite, and a track goes exactly when it has gone unmatched ``miss_limit`` times while
    in view (of the camera, or of the LiDAR if it ever saw it): a model of the rule counts."""

    @initialize(miss_limit=st.integers(1, 4), boxes=st.lists(BOX, min_size=1, max_size=5))
    def make_tracker(self, miss_limit, boxes):
        self.cfg = FusionConfig(miss_limit=miss_limit)
        self.fusion = HeterogeneousFusion(self.cfg, LIDAR, lambda r: 0.03 + 0.02 * r)
        self.boxes: list[tuple[float, float, float]] = []  # centre x, y and half side [m]
        self.pose = Pose2D(0.0, 0.0, 0.0)
        for box in boxes:
            self.place_box(*box)
        self.stamp = 0.0
        self.tracks: dict[int, FusedTrack] = {}  # the last frame's tracks by id
        self.misses: dict[int, int] = {}
        self.retired: set[int] = set()

    @rule(r=st.floats(0.8, 9.0), b=st.floats(-1.2, 1.2), half=st.floats(0.05, 0.3))
    def place_box(self, r, b, half):
        """A box ``r`` away at bearing ``b`` from the robot (mostly in the camera's view)."""
        x = self.pose.x + r * math.cos(self.pose.theta + b)
        y = self.pose.y + r * math.sin(self.pose.theta + b)
        if all(math.hypot(x - bx, y - by) > 0.8 for bx, by, _ in self.boxes):
            self.boxes.append((x, y, half))

    @precondition(lambda self: self.boxes)
    @rule(k=st.integers(0, 100))
    def remove_box(self, k):
        del self.boxes[k % len(self.boxes)]

    @rule(dx=st.floats(-1.0, 1.0), dy=st.floats(-1.0, 1.0), dth=st.floats(-1.0, 1.0))
    def move(self, dx, dy, dth):
        x, y = self.pose.x + dx, self.pose.y + dy
        if all(math.hypot(x - bx, y - by) > 0.8 for bx, by, _ in self.boxes):
            self.pose = Pose2D(x, y, self.pose.theta + dth)

    @rule()
    def lidar_frame(self):
        self._frame(self._scan(), None)

    @rule(with_scan=st.booleans())
    def camera_frame(self, with_scan):
        self._frame(self._scan() if with_scan else None, self._objects())

    @rule(with_scan=st.booleans())
    def blind_camera_frame(self, with_scan):
        """The camera looked and saw nothing."""
        self._frame(self._scan() if with_scan else None, [])

    @rule()
    def empty_frame(self):
        self._frame(None, None)

    def _scan(self) -> LaserScan:
        o = lidar_origin(self.pose, LIDAR.T_base_lidar)
        ang = LIDAR.angle_min + LIDAR.angle_increment * np.arange(LIDAR.beams)
        r = np.full(LIDAR.beams, np.inf)
        if self.boxes:
            seg = np.concatenate(
                [box_segments(x - h, y - h, x + h, y + h) for x, y, h in self.boxes]
            )
            r = cast(seg, o, ang + self.pose.theta, LIDAR.range_max_m)
        return LaserScan(
            r.astype(np.float32),
            LIDAR.angle_min,
            LIDAR.angle_increment,
            LIDAR.range_min_m,
            LIDAR.range_max_m,
        )

    def _objects(self) -> list[CameraObject]:
        """Each box in the camera's view as a cloud of its sides up to 0.6 m."""
        o = lidar_origin(self.pose, LIDAR.T_base_lidar)
        out = []
        for k, (x, y, h) in enumerate(self.boxes):
            r, b = polar_from(o, self.pose.theta, np.array([[x, y]]))[0]
            if abs(b) >= self.fusion.camera_fov_rad / 2 or r >= self.cfg.max_range_m:
                continue
            s = np.linspace(-h, h, max(int(2 * h / 0.04), 2))
            rim = np.concatenate(
                [np.stack([s, np.full_like(s, e)], -1) for e in (-h, h)]
                + [np.stack([np.full_like(s, e), s], -1) for e in (-h, h)]
            ) + [x, y]
            z = np.arange(0.02, 0.6, 0.04)
            cloud = np.column_stack([np.repeat(rim, len(z), 0), np.tile(z, len(rim))])
            roi = np.abs(cloud[:, 2] - LIDAR.height_m) <= self.cfg.roi_half_m
            zc = polar_from(o, self.pose.theta, cloud[roi, :2].mean(axis=0)[None])[0]
            out.append(CameraObject(cloud, roi, zc, True, float(r), o.copy(), 0.5, k))
        return out

    def _frame(self, scan, objects):
        self.stamp += 0.1
        frame = self.fusion.update(self.stamp, self.pose, scan, objects)
        ids = [t.id for t in frame.tracks]
        assert len(ids) == len(set(ids)), f"duplicate track ids {ids}"
        now = {t.id: t for t in frame.tracks}
        # the model: a track the frame did not update (its hits did not grow) and that was
        # in view gains a miss, and is gone at the miss limit; an update clears its misses
        origin = lidar_origin(self.pose, LIDAR.T_base_lidar)
        alive = set()
        for i, old in self.tracks.items():
            if i in now and now[i].hits > old.hits:
                self.misses[i] = 0
                alive.add(i)
                continue
            r, b = polar_from(origin, self.pose.theta, old.xy[None])[0]
            camera = objects is not None and abs(b) < self.fusion.camera_fov_rad / 2
            seen = (camera and r < self.cfg.max_range_m) or (
                scan is not None and old.lidar and r < 0.9 * self.cfg.max_range_m
            )
            self.misses[i] += int(seen)
            if self.misses[i] < self.cfg.miss_limit:
                alive.add(i)
            else:
                self.retired.add(i)
                del self.misses[i]
        new = set(now) - set(self.tracks)
        assert set(now) - new == alive, (
            f"kept {sorted(set(now) - new)}, the model keeps {sorted(alive)}"
        )
        assert not new & self.retired, f"ids reused: {sorted(new & self.retired)}"
        assert all(i > max(self.tracks, default=-1) for i in new)
        for i in new:
            assert now[i].hits >= 1
            self.misses[i] = 0
        self.retired |= set(self.tracks) - set(now)
        self.tracks = now

    @invariant()
    def covariances_are_positive_definite(self):
        for t in self.tracks.values():
            assert np.all(np.isfinite(t.cov)) and np.allclose(t.cov, t.cov.T)
            assert np.linalg.eigvalsh(t.cov).min() > 0, (t.id, t.cov)


TrackLifecycle.TestCase.settings = settings(stateful_step_count=20)
test_track_lifecycle = TrackLifecycle.TestCase
