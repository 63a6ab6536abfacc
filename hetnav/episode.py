"""The closed loop: one navigation episode through a world with obstacles the map never saw.

The paper's Sect. 3.4 experiment, in any world:

1. **Initial map**: by SLAM from an exploration drive (cached per world,
   :mod:`hetnav.mapping.cache`), the ground-truth LiDAR-plane map, or nothing.
2. **Global plan** on the generalized Voronoi roadmap of that map (Fig. 9).
3. **New obstacles** emerge on or near the planned path (:mod:`hetnav.worldgen.placement`).
4. Every control step (10 Hz): **localization** (AMCL on the map from the scan and the wheel
   odometry), **perception** by the sensor configuration (below), **costmap** update with the
   believed obstacles, **replanning** when a new obstacle within 2 m blocks the path
   (Fig. 10), and **pure pursuit** on the estimated pose.

Sensor configurations run through the same loop and the same tracker
(:class:`hetnav.fusion.HeterogeneousFusion`): ``lidar`` feeds it scans only, ``camera``
camera objects only, ``fusion`` both (the paper's method), ``oracle`` skips perception and
stamps the true footprints of the new obstacles within range (the upper bound), ``none``
perceives nothing. The camera's stages are the trained segmentation and depth nets, or the
named stand-ins (ground-truth labels, the depth-noise model, ground-truth depth), and the log
lists every stand-in used.

Everything is judged against the ground truth, never against what the stack believes:
collisions are the simulator's (the robot's whole body against all geometry in 3D,
independent of the sensors), success is the true pose within ``goal_tolerance_m`` of the
goal. Outcomes and causes:

=================== ===================================================================
outcome             when
=================== ===================================================================
success             the true pose reached the goal, no collision
collision           the body touched geometry
timeout             the time limit passed
localization_lost   AMCL flagged the belief lost for ``lost_updates`` updates, or the scan
                    did not match the map at the estimated pose for ``lost_updates`` scans
                    in a row (:data:`MATCH_MIN_SHARE`: a kidnapping, which tracking AMCL
                    does not notice), or the robot stopped at a believed goal that is not
                    the true one
no_path             no plan could be found (at the start, or for ``no_path_patience_s``
                    after each of ``recoveries`` clearings of the obstacle layer)
=================== ===================================================================

A failure's ``cause`` is one of :data:`CAUSES`: ``perception_miss`` (a collision with a new
obstacle no belief ever lay on: at least :data:`MATCH_SHARE` of a belief's points within
:data:`MATCH_DISTANCE_M` of its true shape), ``localization`` (the estimate was off by more
than :data:`LOCALIZATION_FAULT_M` at the time, or by more than the room the path in force
left, or lost), ``planning`` (no path, or the path in force ran through the true geometry
that was hit),
``control`` (the path was clear and the estimate good, but the body touched geometry while
following it), ``timeout``. A ``no_path`` is also judged against the ground truth: its log's
``ground_truth_route_m`` is the route the true geometry still left from where the robot
stood (nan where none), and its ``cause_detail`` says which.

``EpisodeConfig.faults`` injects faults into the loop (:mod:`hetnav.faults`: missing camera
frames, NaN or dropped LiDAR beams, odometry slip, a kidnapping, empty segmentation, an
obstacle that moves after its detection); the log's ``faults`` counts what they did. With
every fault off (the default) nothing is drawn and the log has no ``faults`` key.
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import EpisodeConfig, FusionConfig, PlannerConfig, SegPostConfig, SimConfig
from hetnav.errors import PlanningError
from hetnav.faults import MOVE_ROBOT_CLEARANCE_M, PLACE_CLEARANCE_M, FaultInjector
from hetnav.metrics import episode_figures, obstacle_localization_error
from hetnav.types import OccupancyGrid, Pose2D
from hetnav.worldgen.placement import PLACEMENT_RESOLUTION_M
from hetnav.worldgen.spec import Obstacle, WorldSpec

__all__ = [
    "CAUSES",
    "LOCALIZATION_FAULT_M",
    "OUTCOMES",
    "EpisodeLog",
    "decode_map",
    "encode_map",
    "run_episode",
]

OUTCOMES = ("success", "collision", "timeout", "localization_lost", "no_path")
CAUSES = ("perception_miss", "localization", "planning", "control", "timeout")
#: an estimate this far off the true pose makes localization the cause of a failure [m]
LOCALIZATION_FAULT_M = 0.20
#: a belief lies on an obstacle when at least MATCH_SHARE of its points come within
#: MATCH_DISTANCE_M of the obstacle's true shape [m]
MATCH_DISTANCE_M = 0.15
MATCH_SHARE = 0.5
#: obstacle localization error is sampled while the obstacle is this close [m]
LOCALIZATION_SAMPLE_RANGE_M = 6.0
#: a replan from inside an inflated footprint starts from the nearest free cell this close [m]
ESCAPE_M = 0.5
#: a no_path's route in the ground truth: the room it has to spare is measured in these steps,
#: up to ROUTE_SPARE_MAX_M, on each side [m]
ROUTE_SPARE_STEP_M = 0.05
ROUTE_SPARE_MAX_M = 0.25
#: scan points this close to the map are the map's, under AMCL's pose error [m]
STATIC_TOLERANCE_M = 0.15
#: ... plus this much per metre of range: AMCL's heading errs by up to about 0.03 rad (95th
#: percentile in the canonical corridors), which moves a return 7 m away 0.2 m sideways
STATIC_TOLERANCE_PER_M = 0.03
#: fusion drops camera points in the scan plane's ROI this much in front of the LiDAR's
#: return on their beam (:func:`hetnav.fusion.fuser.carve_free_space`) [m]
CARVE_MARGIN_M = 0.10
#: the planners keep the body this much further from what they know (nav2's
#: footprint_padding): AMCL's estimate errs by a few centimetres and pure pursuit strays
#: about as much off a path's corners, so a path that clears an obstacle by less is not safe.
#: The price: a passage narrower than 2 (radius + padding) plus a cell's diagonal, about
#: 0.67 m, is closed to them (new obstacles leave 1.0 m where the world has room) [m]
FOOTPRINT_PADDING_M = 0.05
#: the narrowest margin beyond the robot's radius that a new obstacle's placement may step
#: down to where none in the way leaves more (``place_on_path``'s ``min_margin_m``): the
#: planners' padding and one cell of the placement's grid. At the padding alone (0.60 m
#: passages in willow-0) the map's walls and the costmap's cells leave the planners no room:
#: in willow-0 seed 55 even ``oracle`` found no path past an overhang placed so (the ground
#: truth left 0.00 m to spare). Where the world itself is narrower, an obstacle keeps what
#: the world leaves [m]
PLACEMENT_MIN_MARGIN_M = FOOTPRINT_PADDING_M + PLACEMENT_RESOLUTION_M
#: a cloud the scan measured keeps no point farther than this behind its farthest scan
#: point (:func:`hetnav.fusion.fuser.trim_behind`; the library's deepest obstacle, a table
#: seen end on, is about 1.3 m, and the scan often sees its far legs as well) [m]
DEPTH_BEHIND_LIDAR_M = 1.0
#: points of a cloud the scan measured that lie more than this in front of its nearest scan
#: point go back along their rays to that range (:func:`hetnav.fusion.fuser.clamp_before`;
#: 0: off). Of the library's obstacles an office chair's base and seat reach furthest beyond
#: what the plane cuts of it, its column: up to 0.35 m, so 0.40 m would be the value. Off,
#: as measured on fusion seeds 40-79 / 80-119 (before: 34/40 and 36/40, one band collision,
#: hall-0 seed 83): at 0.40 m 36/40 and 36/40 (willow-0 seed 63 succeeds: a seat the depth
#: put 0.8 m in front of its column no longer closes the passage beside the chair), but
#: willow-0 seed 95 turns from no_path into a band collision: the robot comes to 0.8 m of a
#: chair, where the camera no longer sees its base, a recovery clears the belief, and the
#: new one holds the seat alone [m]
DEPTH_BEFORE_LIDAR_M = 0.0
#: near an obstacle its low parts leave the image (the camera, 0.50 m up with a vertical
#: half-angle of 26.6 degrees, sees the floor only from 1.0 m on and a chair's base, 0.07 m
#: up, only from 0.86 m): ``FusionConfig.keep_below_view`` keeps what of a track's cloud has
#: gone below the image, and ``FusionConfig.recovery_keeps_unseen`` makes a recovery forget
#: only what the sensors can see again. Off, as measured: with both and DEPTH_BEFORE_LIDAR_M
#: at 0.40 m, seeds 40-79 give 34/40 and 80-119 36/40 with no new band collision (seed 95
#: ends in no_path again), no better than without all three, because the memory keeps the
#: camera's false objects too (hall-2 seed 76: camera-only clouds of up to 2191 points near
#: the start, where no obstacle stands, outlive two recoveries: no_path). Kept to the tracks
#: the LiDAR has supported (stop 29: both memories skip camera-only tracks, clamp at 0.40 m),
#: 35/40 and 36/40 with two band collisions (hall-0 seed 83, an overhang no belief covers,
#: as without the options; willow-0 seed 95, the chair above): no better either
KEEP_BELOW_VIEW = False
RECOVERY_KEEPS_UNSEEN = False
#: the trained segmentation's obstacle instances are split where their colour changes
#: (:func:`hetnav.perception.segmentation.split_by_colour`): obstacles that touch in the
#: image (a chair before a table, boxes before a crate) are otherwise one instance, one
#: cloud and one depth scale, and their footprint closes the passage between them
SPLIT_BY_COLOUR = True
#: drop obstacle points the depth put on the floor behind their object's floor contact
#: (hetnav.fusion.measurements, "Floor contact"). Off: on, office-4 seeds 54 and 62 (no_path:
#: a low box and a slab the depth smeared over the floor and across a door) succeed, but
#: the smear it removes also kept the robot away from obstacles the depth puts too far: in
#: office-4 seed 86 an overhang (0.34-0.53 m) that no belief covers is then driven into
#: (no_path without it). Fusion with it and the follower's corner tolerance at 0.05 m:
#: seeds 0-39 38/40, 40-79 35/40, 13 of 80-93 11/13 with two overhang collisions (one,
#: hall-0 seed 83, happens without it too); without either (stop 24): 39/40 and 33/40.
#: Stop 29, with DEPTH_BEFORE_LIDAR_M at 0.40 m and both memories kept to LiDAR-supported
#: tracks: 40-79 38/40 (one band collision: office-4 seed 46, a table leg the scan held
#: for three frames), 80-119 34/40 with three band collisions (seeds 83 and 86, overhangs;
#: 118, a slab): 72/80 with four, against 70/80 with one as shipped
FLOOR_CONTACT = False
#: a global belief is not trusted before this many filter updates
GLOBAL_MIN_UPDATES = 10
#: AMCL's particle cap when tracking from the known start
TRACKING_MAX_PARTICLES = 2000
#: a scan matches the map at the estimated pose when at least MATCH_MIN_SHARE of its returns
#: lie within MATCH_TOLERANCE_M (plus STATIC_TOLERANCE_PER_M per metre of range) of a mapped
#: wall; a scan of fewer than MATCH_MIN_RETURNS returns says nothing. Tracking AMCL (no random
#: injection) stays confident after a kidnapping, so this is what notices it
MATCH_MIN_SHARE = 0.6
MATCH_TOLERANCE_M = 0.3
MATCH_MIN_RETURNS = 20
#: log version, bumped when fields change meaning
LOG_VERSION = 1


# -- the log ----------------------------------------------------------------------------------


@dataclass
class EpisodeLog:
    """Everything an episode recorded, JSON-serialisable (:meth:`to_dict`, :meth:`save`).

    Scalars first (what a results line carries), then the detail: ``trajectory`` (per step
    ``t``, true pose, estimated pose, command, true clearance), ``plans`` (the initial plan
    and every replan with its reason and points), ``obstacles`` (per new obstacle: its spec,
    whether it reaches into the body band, detection time and distance, localization error),
    ``tracks`` (the final beliefs against the ground truth), ``map_grid`` (the initial map,
    trinary, zlib-compressed and base64-encoded: :func:`decode_map`), ``roadmap`` (its edges'
    polylines), ``timings_ms`` (per stage: total and per call; ``depth_net``, the depth
    net's own time on its thread beside segmentation, overlaps the loop's stages),
    ``stand_ins`` and ``notes``, and with faults injected, ``faults``
    (:meth:`hetnav.faults.FaultInjector.record`).
    """

    world: str
    seed: int
    config: str
    success: bool = False
    collision: bool = False
    outcome: str = "timeout"
    cause: str | None = None
    cause_detail: str = ""
    spl: float = 0.0
    barn_score: float = 0.0
    path_length_m: float = 0.0
    shortest_path_m: float = math.nan
    time_s: float = 0.0
    min_clearance_m: float = math.nan
    mean_clearance_m: float = math.nan
    collisions: int = 0
    collided_with: int | None = None  # what the body touched: -1 a wall, else obstacle index
    replans: int = 0
    recoveries: int = 0  # times the obstacle layer was cleared for want of a path
    amcl_rmse_m: float = math.nan
    amcl_max_m: float = math.nan
    perception_gap_m: float = math.nan
    perception_overestimate_m: float = math.nan
    obstacle_error_m: float = math.nan
    # a no_path end: the shortest route the true geometry leaves from the true pose to the
    # goal at the planner's clearance [m]; nan where it leaves none (or the run had a path)
    ground_truth_route_m: float = math.nan
    # and how much wider than the planner's clearance that route stays, on each side, in
    # steps of ROUTE_SPARE_STEP_M (0: just wide enough; nan without a route)
    ground_truth_route_spare_m: float = math.nan
    # the same without the new obstacles: the world's own narrowest passage on the way bounds
    # the spare above (a real building's doors)
    world_route_spare_m: float = math.nan
    detected: int = 0
    new_obstacles: int = 0
    settings: dict[str, Any] = field(default_factory=dict)
    map: dict[str, Any] = field(default_factory=dict)
    stand_ins: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    # what the injected faults did (hetnav.faults.FaultInjector.record); absent without faults
    faults: dict[str, Any] = field(default_factory=dict)
    start: list[float] = field(default_factory=list)
    goal: list[float] = field(default_factory=list)
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    map_grid: dict[str, Any] = field(default_factory=dict)
    roadmap: list[list[list[float]]] = field(default_factory=list)
    plans: list[dict[str, Any]] = field(default_factory=list)
    tracks: list[dict[str, Any]] = field(default_factory=list)
    trajectory: dict[str, list] = field(default_factory=dict)
    timings_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    wall_s: float = 0.0
    loop_wall_s: float = 0.0
    version: int = LOG_VERSION

    #: keys that hold wall-clock measurements (excluded from determinism comparisons)
    TIMING_KEYS = ("timings_ms", "wall_s", "loop_wall_s", "map")

    def to_dict(self, *, timings: bool = True) -> dict[str, Any]:
        d = asdict(self)
        if not d["faults"]:
            del d["faults"]  # an episode without faults logs what it did before faults existed
        if not timings:
            for k in self.TIMING_KEYS:
                d.pop(k, None)
        return _jsonable(d)

    def summary(self) -> dict[str, Any]:
        """The scalars (one line of a suite's ``results.jsonl``)."""
        d = self.to_dict()
        return {k: v for k, v in d.items() if not isinstance(v, dict | list) or k == "stand_ins"}

    def summary_line(self) -> str:
        s = (
            f"{self.world} seed {self.seed} {self.config}: {self.outcome}"
            + (f" ({self.cause}: {self.cause_detail})" if self.cause else "")
            + f" in {self.time_s:.1f} s, path {self.path_length_m:.2f} m"
            f" (shortest {self.shortest_path_m:.2f}), SPL {self.spl:.3f},"
            f" BARN {self.barn_score:.3f}, min clearance {self.min_clearance_m:.3f} m,"
            f" {self.replans} replans, detected {self.detected}/{self.new_obstacles}"
        )
        return s

    def save(self, path: str | Path) -> Path:
        """Write the log as JSON atomically."""
        from hetnav.fileio import atomic_write

        return atomic_write(path, json.dumps(self.to_dict(), allow_nan=True) + "\n")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeLog:
        names = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in names})


def encode_map(grid: OccupancyGrid) -> dict[str, Any]:
    """A JSON-ready copy of a map: its trinary values (-1 unknown, 0 free, 1 occupied) as
    zlib-compressed, base64-encoded int8 cells, with resolution and origin."""
    import base64
    import zlib

    t = np.ascontiguousarray(grid.trinary(), dtype=np.int8)
    return {
        "resolution": grid.resolution,
        "origin": [grid.origin.x, grid.origin.y],
        "shape": list(t.shape),
        "trinary": base64.b64encode(zlib.compress(t.tobytes(), 9)).decode("ascii"),
    }


def decode_map(d: dict[str, Any]) -> tuple[np.ndarray, float, tuple[float, float]]:
    """``(trinary (H, W) int8, resolution, (x0, y0))`` of :func:`encode_map`'s output."""
    import base64
    import zlib

    h, w = (int(v) for v in d["shape"])
    t = np.frombuffer(zlib.decompress(base64.b64decode(d["trinary"])), dtype=np.int8)
    return t.reshape(h, w), float(d["resolution"]), (float(d["origin"][0]), float(d["origin"][1]))


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


class _Timer:
    """Wall time per stage."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def add(self, stage: str, seconds: float, calls: int = 1) -> None:
        self.total[stage] += seconds
        self.calls[stage] += calls

    def table(self) -> dict[str, dict[str, float]]:
        return {
            k: {
                "total_ms": 1e3 * v,
                "calls": self.calls[k],
                "per_call_ms": 1e3 * v / max(self.calls[k], 1),
            }
            for k, v in sorted(self.total.items())
        }


# -- beliefs ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Belief:
    """An obstacle the stack believes in: costmap key, body-band footprint points (world,
    what is stamped), all its points (for matching it with the truth), sensors."""

    key: str
    footprint: np.ndarray
    points: np.ndarray
    xy: np.ndarray
    sigma_m: float
    lidar: bool
    camera: bool
    hits: int


class _Perception:
    """The sensor configuration's perception: ``step`` returns the current beliefs, or
    ``None`` when nothing new was perceived this step."""

    stand_ins: tuple[str, ...] = ()

    def step(self, t: float, est: Pose2D, obs: dict, info: dict, timer: _Timer):
        return None

    def reset(self, pose: Pose2D) -> None:
        """Forget the beliefs the sensors can renew from ``pose`` (a recovery)."""

    def moved(self, k: int) -> None:
        """New obstacle ``k`` was moved (a fault: :mod:`hetnav.faults`)."""


_NET_POOL: Any = None  # the one helper thread the depth net runs on (made on first use)


def _net_pool():
    """A single-thread executor for the depth net, beside segmentation on the caller's
    thread. Used only when torch runs one intra-op thread (suites, evals and the episode
    bench set that): each net then computes on its own thread, and torch releases the GIL
    inside its kernels, so the two take two cores; their outputs are those of running them
    one after the other (each op is the same one-thread computation).

    Measured and not shipped (2026-12-24): once segmentation is done, the depth net's
    remaining convolutions on two intra-op threads (a forward pre-hook raising the pool
    thread's count). The disparity is the same to the bit wherever the switch falls, and
    one fusion episode alone at 256x128 ran 8-9 % faster (median RTF 4.00x -> 4.37x, 8
    runs each interleaved; 4.27x -> 4.60x in a second A/B with ``OMP_WAIT_POLICY=PASSIVE``
    set for the handoff, where the base with that variable alone gave 4.47x); no change
    at 512x256. But two such episodes in two processes at once ran 4x slower (OpenMP's
    spinning barriers on oversubscribed cores) unless that variable is set before torch
    loads, which a library cannot ensure: not worth it short of the 5x target.

    Also measured and not shipped: the mirrored post-processing as two one-image passes
    (not one batch of two), the pool's thread starting with the plain image and the loop's
    taking the mirrored one once segmentation is done. Alone, the two nets took 20.4 ms a
    frame against 27.6 ms, but in the loop segmentation with its instance post-processing
    takes about as long as one pass, and the episode gained 4 % (median RTF 4.24x -> 4.41x,
    6 runs each), with depth outputs that differ from the batch of two in the last bits."""
    global _NET_POOL
    if _NET_POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _NET_POOL = ThreadPoolExecutor(1, thread_name_prefix="hetnav-depth")
    return _NET_POOL


class _TrackerPerception(_Perception):
    """``lidar``, ``camera`` or ``fusion``: the heterogeneous tracker fed by the sensors the
    configuration has."""

    def __init__(
        self,
        cfg: EpisodeConfig,
        sim: SimConfig,
        grid: OccupancyGrid,
        rng: np.random.Generator,
        models: dict[str, Any],
        faults: FaultInjector | None = None,
    ) -> None:
        from hetnav.fusion.fuser import HeterogeneousFusion
        from hetnav.fusion.measurements import StaticMapFilter

        self.cfg = cfg
        self.sim = sim
        # scan points within STATIC_TOLERANCE_M (plus STATIC_TOLERANCE_PER_M per metre of
        # range) of the map are the map's: the estimated pose errs by a few centimetres, and
        # its heading moves far returns sideways
        self.fcfg = FusionConfig(
            static_tolerance_m=STATIC_TOLERANCE_M,
            static_tolerance_per_m=STATIC_TOLERANCE_PER_M,
            carve_margin_m=CARVE_MARGIN_M,
            depth_behind_lidar_m=DEPTH_BEHIND_LIDAR_M,
            depth_before_lidar_m=DEPTH_BEFORE_LIDAR_M,
            keep_below_view=KEEP_BELOW_VIEW,
            recovery_keeps_unseen=RECOVERY_KEEPS_UNSEEN,
            drop_mapped=True,
            triangulate=True,
            floor_contact=FLOOR_CONTACT,
        )
        self.use_lidar = cfg.sensors in ("lidar", "fusion")
        self.use_camera = cfg.sensors in ("camera", "fusion")
        self.rng = rng
        self.faults = faults
        stand_ins = []
        sigma = lambda r: 0.02  # noqa: E731 - ground-truth depth: the gridding's size
        self.seg = self.depth = self.noise = None
        self.seg_post = SegPostConfig()
        if self.use_camera:
            if cfg.segmentation == "trained":
                self.seg = models["seg"]
            else:
                stand_ins.append("segmentation: ground-truth instance labels")
            if cfg.depth == "trained":
                self.depth = models["depth"]
                sigma = self.depth.sigma_m
            elif cfg.depth == "noise_model":
                from hetnav.perception.depth_noise import DepthNoiseModel

                self.noise = DepthNoiseModel.load()  # calibrated to the shipped Monodepth
                sigma = self.noise.sigma_m
                stand_ins.append("depth: calibrated noise model on ground-truth depth")
            else:
                stand_ins.append("depth: ground-truth depth")
        self.stand_ins = tuple(stand_ins)
        self.static = StaticMapFilter(
            grid, self.fcfg.static_tolerance_m, self.fcfg.static_tolerance_per_m
        )
        self._new_tracker = lambda: HeterogeneousFusion(
            self.fcfg,
            sim.lidar,
            sigma,
            self.static,
            camera_fov_rad=math.radians(sim.camera.hfov_deg),
            camera=sim.camera,
        )
        self.tracker = self._new_tracker()
        self.T_base_camera = sim.camera.T_base_camera

    def reset(self, pose: Pose2D) -> None:
        if self.fcfg.recovery_keeps_unseen:
            self.tracker.forget_in_view(pose)
        else:  # a new tracker: its track ids start again at 0
            self.tracker = self._new_tracker()

    def _objects(self, t: float, est: Pose2D, frame, timer: _Timer) -> list:
        from hetnav.fusion.measurements import camera_objects
        from hetnav.geometry import pose2d_to_transform
        from hetnav.perception.segmentation import obstacle_instances, split_by_colour

        rgb = frame.rgb
        t0 = time.perf_counter()
        pending = None
        if self.depth is not None and self.seg is not None and self._side_by_side():
            pending = _net_pool().submit(self._predict_depth, rgb)
        if self.faults is not None and self.faults.seg_empty(t):
            inst = np.full(rgb.shape[:2], -1, dtype=np.int32)  # a fault: no obstacle pixel
        elif self.seg is not None:
            seg = self.seg(rgb)
            inst = np.full(rgb.shape[:2], -1, dtype=np.int32)
            found = obstacle_instances(seg.labels, self.seg_post)
            if SPLIT_BY_COLOUR:
                found = split_by_colour(found, rgb, self.seg_post.min_area_px)
            for k, o in enumerate(found):
                inst[o.mask] = k
        else:
            inst = np.asarray(frame.instances, dtype=np.int32)
        t1 = time.perf_counter()
        timer.add("segmentation", t1 - t0)
        if pending is not None:
            # what the loop waited for the depth net beyond segmentation ("depth"), and the
            # net's own time on its thread, overlapping segmentation ("depth_net")
            depth, net_s = pending.result()
            timer.add("depth_net", net_s)
        elif self.depth is not None:
            depth, _ = self._predict_depth(rgb)
        elif self.noise is not None:
            depth = self.noise.apply(frame.depth, frame.instances, self.rng)
        else:
            depth = frame.depth
        t2 = time.perf_counter()
        timer.add("depth", t2 - t1)
        # the camera's pose as the stack believes it: the estimate, not the truth
        T_wc = pose2d_to_transform(est.as_array()) @ self.T_base_camera
        objs = camera_objects(
            depth, inst, frame.intrinsics, T_wc, est, self.sim.lidar.T_base_lidar, self.fcfg
        )
        timer.add("pointcloud", time.perf_counter() - t2)
        return objs

    @staticmethod
    def _side_by_side() -> bool:
        """Whether the depth net runs beside segmentation (:func:`_net_pool`): with one torch
        intra-op thread and a second core for it."""
        import os

        import torch

        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        return torch.get_num_threads() == 1 and (cores or 1) >= 2

    def _predict_depth(self, rgb: np.ndarray) -> tuple[np.ndarray, float]:
        """The trained depth of ``rgb`` and the seconds it took."""
        t0 = time.perf_counter()
        # off by the episode's choice, never on for weights calibrated without it
        pp = self.depth.post_process and self.cfg.depth_post_process
        return self.depth.predict(rgb, post_process=pp), time.perf_counter() - t0

    def step(self, t: float, est: Pose2D, obs: dict, info: dict, timer: _Timer):
        scan = obs["scan"] if self.use_lidar else None
        frame = info["camera_gt"] if self.use_camera else None
        if scan is None and frame is None:
            return None
        objects = self._objects(t, est, frame, timer) if frame is not None else None
        t0 = time.perf_counter()
        out = self.tracker.update(t, est, scan, objects)
        timer.add("fusion", time.perf_counter() - t0)
        beliefs = []
        for tr in out.tracks:
            pts = tr.footprint
            if tr.cloud is not None and len(tr.cloud):
                pts = np.concatenate([pts, tr.cloud[:, :2]]) if len(pts) else tr.cloud[:, :2]
            beliefs.append(
                _Belief(
                    f"track{tr.id}",
                    tr.footprint,
                    pts,
                    np.asarray(tr.xy, dtype=np.float64),
                    tr.sigma_m,
                    tr.lidar,
                    tr.camera,
                    tr.hits,
                )
            )
        return beliefs


class _OraclePerception(_Perception):
    """The true body-band footprints of the new obstacles within ``range_m`` of the robot."""

    def __init__(self, truths: list[_Truth], range_m: float) -> None:
        self.truths = truths
        self.range_m = range_m
        self.seen: set[int] = set()
        self.stand_ins = ("perception: ground-truth footprints (oracle)",)

    def reset(self, pose: Pose2D) -> None:
        self.seen = set()

    def moved(self, k: int) -> None:
        self.seen.discard(k)  # stamped again where it is now, once within range

    def step(self, t: float, est: Pose2D, obs: dict, info: dict, timer: _Timer):
        pose: Pose2D = info["pose"]
        xy = np.array([[pose.x, pose.y]])
        new = False
        for k, tr in enumerate(self.truths):
            if k not in self.seen and float(tr.shape.signed_distance(xy)[0]) <= self.range_m:
                self.seen.add(k)
                new = True
        if not new:
            return None
        out = []
        for k in sorted(self.seen):
            tr = self.truths[k]
            fp, pts = tr.footprint_points, tr.points
            out.append(_Belief(f"oracle{k}", fp, pts, pts.mean(axis=0), 0.0, True, True, 1 << 30))
        return out


# -- ground truth of the new obstacles -----------------------------------------------------------


@dataclass
class _Truth:
    """One new obstacle, its true shape and what the episode learnt about it."""

    index: int
    obstacle: Obstacle
    in_band: bool
    shape: Any  # Shapes2D: the body-band cut (whole body when above the band)
    points: np.ndarray  # cell centres covered by ``shape``
    footprint_points: np.ndarray  # those of the body-band cut (what the oracle stamps)
    bounds: tuple[np.ndarray, np.ndarray] = (np.zeros(2), np.zeros(2))  # of ``shape``
    detected_t: float | None = None
    detected_distance_m: float | None = None
    detected_by: str = ""
    errors: list[float] = field(default_factory=list)
    camera_errors: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        o = self.obstacle
        return {
            "index": self.index,
            "kind": o.kind,
            "spec": o.to_dict(),
            "z_min_m": o.z_min,
            "z_max_m": o.z_max,
            "in_band": self.in_band,
            "detected": self.detected_t is not None,
            "detection_time_s": self.detected_t,
            "detection_distance_m": self.detected_distance_m,
            "detected_by": self.detected_by,
            "localization_error_m": float(np.mean(self.errors)) if self.errors else None,
            "localization_samples": len(self.errors),
        }


def _truths(
    spec: WorldSpec, new: tuple[Obstacle, ...], body: tuple[float, float], res: float
) -> list[_Truth]:
    return [_truth(len(spec.obstacles) + k, o, body, res) for k, o in enumerate(new)]


def _truth(idx: int, o: Obstacle, body: tuple[float, float], res: float) -> _Truth:
    """New obstacle ``o``, world obstacle index ``idx``, against the body band ``body``."""
    from hetnav.worldgen.obstacles import obstacle_primitives
    from hetnav.worldgen.placement import in_band

    prims = obstacle_primitives(o, idx)
    inside = in_band(o, body)
    shape = prims.band(*body) if inside else prims.band(-1e3, 1e3)
    pts = _raster(shape, res)
    b = shape.bounds()
    box = (b[:, :2].min(axis=0), b[:, 2:].max(axis=0))
    return _Truth(idx, o, inside, shape, pts, pts if inside else np.zeros((0, 2)), box)


def _raster(shape: Any, res: float) -> np.ndarray:
    """Centres ``(N, 2)`` of the cells of size ``res`` that ``shape`` (Shapes2D) covers."""
    b = shape.bounds()
    x0, y0 = float(b[:, 0].min()) - res, float(b[:, 1].min()) - res
    w = int(math.ceil((float(b[:, 2].max()) - x0) / res)) + 2
    h = int(math.ceil((float(b[:, 3].max()) - y0) / res)) + 2
    iy, ix = np.nonzero(shape.rasterize(x0, y0, res, w, h))
    return np.stack([x0 + (ix + 0.5) * res, y0 + (iy + 0.5) * res], axis=-1).reshape(-1, 2)


# -- localization -------------------------------------------------------------------------------


class _Localizer:
    """AMCL on the map (known start or global), or wheel odometry from the known start."""

    def __init__(self, mode: str, grid: OccupancyGrid, start: Pose2D, seed: int, sim: SimConfig):
        self.mode = mode
        self.start = start
        self.amcl = None
        self.lost_run = 0
        self.mismatch_run = 0  # consecutive scans that did not match the map at the estimate
        self.match_share = math.nan  # of the last scan checked
        self.static = None
        self._T_base_lidar = sim.lidar.T_base_lidar
        if mode in ("amcl", "amcl_global"):
            from hetnav.localization.amcl import Amcl
            from hetnav.localization.evaluate import SIM_AMCL_CONFIG
            from hetnav.rng import stream

            lidar = sim.lidar
            # tracking from a known start needs no 40000 particles (nav2 caps it at 2000), nor
            # random injection (nav2's default: off): obstacles the map never saw lower the
            # scan likelihood, and injected samples then pull the belief to a wrong place.
            # A global start needs both, to cover the map and to recover.
            amcl_cfg = (
                replace(
                    SIM_AMCL_CONFIG,
                    max_particles=TRACKING_MAX_PARTICLES,
                    recovery_alpha_slow=0.0,
                    recovery_alpha_fast=0.0,
                )
                if mode == "amcl"
                else SIM_AMCL_CONFIG
            )
            self.amcl = Amcl(
                grid,
                amcl_cfg,
                rng=stream(seed, "particles"),
                laser_pose=Pose2D(lidar.x_m, 0.0, 0.0),
            )
            if mode == "amcl":
                self.amcl.initialize(start)
            else:
                self.amcl.initialize_global()
            if grid.occupied().any():
                from hetnav.fusion.measurements import StaticMapFilter

                self.static = StaticMapFilter(grid, MATCH_TOLERANCE_M, STATIC_TOLERANCE_PER_M)

    def update(self, obs: dict, *, check: bool = True) -> Pose2D:
        """The estimated pose at this step (``lost_run`` counts the updates flagged lost;
        with ``check``, ``mismatch_run`` the scans in a row that did not match the map at the
        estimate, :data:`MATCH_MIN_SHARE`)."""
        odom: Pose2D = obs["odom"].pose
        if self.amcl is None:
            c, s = math.cos(self.start.theta), math.sin(self.start.theta)
            return Pose2D(
                self.start.x + c * odom.x - s * odom.y,
                self.start.y + s * odom.x + c * odom.y,
                self.start.theta + odom.theta,
            )
        if obs["scan"] is not None and self.amcl.update(odom, obs["scan"]):
            self.lost_run = self.lost_run + 1 if self.amcl.estimate().lost else 0
        est = self.amcl.pose_at(odom)
        if check and obs["scan"] is not None and self.static is not None:
            self._check(obs["scan"], est)
        return est

    def _check(self, scan, est: Pose2D) -> None:
        from hetnav.fusion.measurements import scan_points

        beams, pts = scan_points(scan, est, self._T_base_lidar, None)
        if len(beams) < MATCH_MIN_RETURNS:
            return
        r = scan.ranges[beams].astype(np.float64)
        self.match_share = float(np.mean(self.static.explained(pts, r)))
        self.mismatch_run = self.mismatch_run + 1 if self.match_share < MATCH_MIN_SHARE else 0

    def converged(self) -> bool:
        """Whether a global belief has settled: at least :data:`GLOBAL_MIN_UPDATES` filter
        updates (the robot turns in place meanwhile), not lost, position std below 0.15 m."""
        if self.amcl is None:
            return True
        e = self.amcl.estimate()
        return self.amcl.n_updates >= GLOBAL_MIN_UPDATES and (not e.lost) and e.std_xy_m < 0.15


# -- the episode ----------------------------------------------------------------------------------


def _load_models(cfg: EpisodeConfig, models: dict[str, Any] | None) -> dict[str, Any]:
    out = dict(models or {})
    if cfg.uses_camera and cfg.segmentation == "trained" and "seg" not in out:
        from hetnav.perception.segmentation import Segmenter

        out["seg"] = Segmenter.load()
    if cfg.uses_camera and cfg.depth == "trained" and "depth" not in out:
        from hetnav.perception.depth import DepthModel

        out["depth"] = DepthModel.load()
    return out


def _plan_record(t: float, reason: str, planner: str, points: np.ndarray | None) -> dict:
    pts = [] if points is None else np.asarray(points, dtype=np.float64).round(4).tolist()
    return {"t": round(t, 6), "reason": reason, "planner": planner, "points": pts}


def run_episode(
    world: WorldSpec | str | Path,
    config: EpisodeConfig | None = None,
    seed: int = 0,
    *,
    obstacles: tuple[Obstacle, ...] | None = None,
    sim: SimConfig | None = None,
    cache_dir: str | Path | None = None,
    models: dict[str, Any] | None = None,
    progress: bool = False,
) -> EpisodeLog:
    """Run one closed-loop episode and return its log (module docstring).

    Parameters
    ----------
    world : the world (spec or JSON path)
    config : EpisodeConfig (sensor configuration, map, localization, camera stages)
    seed : the episode seed: obstacle placement, sensor and motion noise, particles
    obstacles : the new obstacles to place instead of drawing them on the path
    sim : simulator settings (the camera's size is the config's)
    cache_dir : where SLAM maps are cached (default :func:`hetnav.mapping.cache.default_cache_dir`)
    models : loaded ``{"seg": Segmenter, "depth": DepthModel}`` to reuse across episodes
    progress : show the exploration drive's progress bar when the SLAM map is built
    """
    from hetnav.control import PurePursuit
    from hetnav.mapping.cache import initial_map
    from hetnav.planning.costmap import Costmap
    from hetnav.planning.replan import Replanner
    from hetnav.planning.voronoi import build_roadmap
    from hetnav.rng import stream
    from hetnav.sim import NavEnv
    from hetnav.worldgen.placement import ground_truth_path, place_on_path

    wall0 = time.perf_counter()
    spec = world if isinstance(world, WorldSpec) else WorldSpec.load(world)
    cfg = config if config is not None else EpisodeConfig()
    base = sim if sim is not None else SimConfig()
    simcfg = replace(
        base,
        camera=replace(base.camera, width=cfg.camera_width, height=cfg.camera_height),
        render_camera=cfg.uses_camera,
        render_stereo=False,
    )
    rc = simcfg.robot
    body = (0.0, rc.height_m)
    timer = _Timer()
    log = EpisodeLog(world=spec.name, seed=int(seed), config=cfg.sensors)
    log.settings = asdict(cfg)
    if not cfg.faults.active:
        del log.settings["faults"]  # the settings an episode logged before faults existed
    log.start = spec.start.as_array().tolist()
    log.goal = [spec.goal.x, spec.goal.y]

    # 1. the initial map
    t0 = time.perf_counter()
    grid, minfo = initial_map(
        spec,
        cfg.map,
        sim=replace(simcfg, render_camera=False),
        cache_dir=cache_dir,
        progress=progress,
    )
    timer.add("map", time.perf_counter() - t0)
    log.map = asdict(minfo)
    if minfo.source == "ground_truth":
        log.stand_ins.append(
            "map: ground-truth LiDAR-plane map" + (f" ({minfo.note})" if minfo.note else "")
        )
    models = _load_models(cfg, models)

    # 2. the global plan on the Voronoi roadmap
    pcfg = PlannerConfig(robot_radius_m=rc.radius_m, footprint_padding_m=FOOTPRINT_PADDING_M)
    costmap = Costmap(grid, pcfg)
    start_xy = np.array([spec.start.x, spec.start.y])
    goal_xy = np.array([spec.goal.x, spec.goal.y])
    t0 = time.perf_counter()
    log.map_grid = encode_map(grid)
    try:
        roadmap = build_roadmap(costmap)
        log.roadmap = [np.asarray(p).round(3).tolist() for p in roadmap.roadmap.edge_points]
        plan = roadmap.plan(start_xy, goal_xy)
        path = plan.path
        log.plans.append(_plan_record(0.0, "initial plan", plan.planner, path.points))
        plan_error = ""
    except PlanningError as exc:
        path, plan_error = None, str(exc)
    timer.add("initial_plan", time.perf_counter() - t0)

    # 3. the new obstacles, on the planned path
    rng_world = stream(int(seed), "world")
    if obstacles is not None:
        new = tuple(obstacles)
    elif path is not None and cfg.new_obstacles > 0:
        kinds = [
            cfg.kinds[(seed * cfg.new_obstacles + k) % len(cfg.kinds)]
            for k in range(cfg.new_obstacles)
        ]
        placed = place_on_path(
            spec,
            path.points,
            kinds,
            rng_world,
            robot_radius_m=rc.radius_m,
            body_band=body,
            lateral_max_m=cfg.lateral_max_m,
            min_gap_m=cfg.min_gap_m,
            min_margin_m=PLACEMENT_MIN_MARGIN_M,
            height_m=cfg.obstacle_height_m if cfg.obstacle_height_m > 0 else None,
            z_min_m=cfg.obstacle_z_min_m if cfg.obstacle_z_min_m >= 0 else None,
        )
        new = placed.obstacles
        log.notes.extend(placed.notes)
    else:
        new = ()
    truths = _truths(spec, new, body, grid.resolution)
    log.new_obstacles = len(truths)
    gt_path = ground_truth_path(spec, new, rc.radius_m, body)
    log.shortest_path_m = gt_path.length_m if gt_path is not None else math.nan
    timeout_s = cfg.timeout_s or 40.0 + 3.0 * (
        (gt_path.length_m if gt_path is not None else 50.0) / rc.v_max
    )

    if path is None:
        log.outcome, log.cause = "no_path", "planning"
        log.cause_detail = f"no initial plan on the map: {plan_error}"
        _judge_no_path(log, spec, new, spec.start, rc.radius_m + FOOTPRINT_PADDING_M, body, "map")
        log.obstacles = [tr.to_dict() for tr in truths]
        log.timings_ms = timer.table()
        log.wall_s = time.perf_counter() - wall0
        return log

    # 4. the loop
    traj: dict[str, list] = {k: [] for k in ("t", "truth", "estimate", "cmd", "clearance_m")}
    with NavEnv(spec, simcfg, goal_tolerance_m=cfg.goal_tolerance_m) as env:
        obs, info = env.reset(seed=int(seed), options={"obstacles": list(new)})
        faults = FaultInjector(cfg.faults, int(seed)) if cfg.faults.active else None
        if faults is not None:
            obs, info = faults.observe(obs, info)
        sensor0_s, sensor0_n = dict(env.sensor_time_s), dict(env.sensor_calls)
        loc = _Localizer(cfg.localization, grid, spec.start, int(seed), simcfg)
        if cfg.sensors == "oracle":
            perception: _Perception = _OraclePerception(truths, cfg.oracle_range_m)
        elif cfg.sensors == "none":
            perception = _Perception()
        else:
            perception = _TrackerPerception(
                cfg, simcfg, grid, stream(int(seed), "perception"), models, faults
            )
        log.stand_ins.extend(perception.stand_ins)
        replanner = Replanner(costmap, escape_m=ESCAPE_M)
        follower = PurePursuit(path.points)
        stamped: dict[str, set[int]] = {}
        stamped_xy: np.ndarray | None = None  # centres of the stamped cells
        xy_version = -1
        beliefs: list[_Belief] = []
        gap_believed: list[float] = []  # clearance the stack believed it had, per step [m]
        gap_true: list[float] = []
        no_path_since: float | None = None
        waiting = False  # no path for now: stand still
        settling = cfg.localization == "amcl_global"
        outcome = cause = None
        detail = ""
        steps_max = int(math.ceil(timeout_s / rc.dt_s))
        perceive_every = max(1, round(1.0 / (simcfg.camera.rate_hz * rc.dt_s)))
        loop0 = time.perf_counter()
        for step in range(steps_max + 1):
            t = env.time
            pose: Pose2D = info["pose"]
            t0 = time.perf_counter()
            est = loc.update(obs, check=not settling)
            timer.add("localization", time.perf_counter() - t0)
            traj["t"].append(t)
            traj["truth"].append(pose.as_array().round(6).tolist())
            traj["estimate"].append(est.as_array().round(6).tolist())
            traj["clearance_m"].append(round(float(info["clearance_m"]), 6))
            if loc.lost_run >= cfg.lost_updates:
                outcome, cause = "localization_lost", "localization"
                detail = f"AMCL flagged lost for {loc.lost_run} updates"
                traj["cmd"].append([0.0, 0.0])
                break
            if loc.mismatch_run >= cfg.lost_updates:
                outcome, cause = "localization_lost", "localization"
                detail = (
                    f"the scan has not matched the map at the estimate for {loc.mismatch_run}"
                    f" scans ({loc.match_share:.0%} of its returns near mapped walls)"
                )
                traj["cmd"].append([0.0, 0.0])
                break

            # perception and the costmap, at the camera's rate in every configuration
            perceive = step % perceive_every == 0
            got = perception.step(t, est, obs, info, timer) if perceive else None
            if got is not None:
                beliefs = got
                t0 = time.perf_counter()
                live = {b.key for b in beliefs if b.hits >= cfg.min_track_hits}
                with costmap.batch():  # one cost update per neighbourhood of changes
                    for key in [k for k in stamped if k not in live]:
                        costmap.clear(key)
                        del stamped[key]
                    for b in beliefs:
                        if b.key not in live or not len(b.footprint):
                            continue
                        # restamped only when its cells change (noisy returns that land in
                        # the cells it holds change nothing, and cost nothing)
                        cells = _cell_set(grid, b.footprint)
                        if stamped.get(b.key) == cells:
                            continue
                        costmap.stamp_cells(b.key, _cells_array(cells, grid.width))
                        stamped[b.key] = cells
                timer.add("costmap", time.perf_counter() - t0)
                t0 = time.perf_counter()
                _score_beliefs(truths, beliefs, pose, est, t, cfg.sensors, rc.radius_m)
                timer.add("scoring", time.perf_counter() - t0)

            # what the stack believes about its clearance, against the truth
            if stamped_xy is None or xy_version != costmap.version:
                xy_version = costmap.version
                keys = costmap.keys()
                cells_all = [costmap.footprint_cells(k) for k in keys]
                stamped_xy = (
                    grid.cell_to_world(np.concatenate(cells_all))
                    if sum(len(c) for c in cells_all)
                    else np.zeros((0, 2))
                )
            if faults is not None:
                faults.check_stale(t, stamped_xy)
            believed = _believed_clearance(costmap, stamped_xy, est) - rc.radius_m
            true_c = float(info["clearance_m"])
            if math.isfinite(believed) and math.isfinite(true_c):
                gap_believed.append(believed)
                gap_true.append(true_c)

            # planning
            cmd = (0.0, 0.0)
            if settling:
                if loc.converged() or t >= cfg.global_settle_s:
                    settling = False
                    t0 = time.perf_counter()
                    try:
                        p2 = build_roadmap(costmap).plan(np.array([est.x, est.y]), goal_xy)
                        path = p2.path
                        follower.set_path(path.points)
                        log.plans.append(
                            _plan_record(
                                t,
                                "plan from the converged global estimate",
                                p2.planner,
                                path.points,
                            )
                        )
                    except PlanningError as exc:
                        outcome, cause, detail = "no_path", "planning", str(exc)
                    timer.add("planning", time.perf_counter() - t0)
                    if outcome:
                        traj["cmd"].append([0.0, 0.0])
                        break
                else:
                    cmd = (0.0, 0.6 * rc.w_max)
            if not settling and perceive:
                t0 = time.perf_counter()
                dec = replanner.update(path, est)
                timer.add("planning", time.perf_counter() - t0)
                waiting = dec.replan and dec.path is None
                if dec.replan:
                    if dec.path is None:
                        no_path_since = t if no_path_since is None else no_path_since
                        if t - no_path_since >= cfg.no_path_patience_s:
                            if log.recoveries < cfg.recoveries:
                                # nav2's recovery: forget the obstacle layer and look again
                                # (a belief smeared across a passage may not come back; with
                                # RECOVERY_KEEPS_UNSEEN the tracker keeps what the camera
                                # cannot look at again)
                                n_cleared = len(stamped)
                                with costmap.batch():
                                    for key in list(stamped):
                                        costmap.clear(key)
                                stamped.clear()
                                perception.reset(est)
                                log.recoveries += 1
                                no_path_since = None
                                why = (
                                    f"recovery: no path for {cfg.no_path_patience_s:g} s; "
                                    f"cleared the obstacle layer ({n_cleared} beliefs)"
                                )
                                log.plans.append(_plan_record(t, why, "recovery", None))
                                # and plan afresh from here, as nav2 does after clearing: the
                                # path in force was a detour around beliefs that are gone
                                t0 = time.perf_counter()
                                fresh = _fresh_plan(roadmap, costmap, est, goal_xy)
                                timer.add("planning", time.perf_counter() - t0)
                                if fresh is not None:
                                    path = fresh[0]
                                    follower.set_path(path.points)
                                    waiting = False
                                    log.replans += 1
                                    log.plans.append(
                                        _plan_record(
                                            t,
                                            "fresh plan after the recovery",
                                            fresh[1],
                                            path.points,
                                        )
                                    )
                            else:
                                outcome = "no_path"
                                cause, detail = _stuck_cause(
                                    pose, est, f"{dec.reason}: {dec.error}"
                                )
                                if log.recoveries:
                                    detail += f" (after {log.recoveries} recoveries)"
                                traj["cmd"].append([0.0, 0.0])
                                break
                    else:
                        no_path_since = None
                        path = dec.path
                        follower.set_path(path.points)
                        log.replans += 1
                        log.plans.append(_plan_record(t, dec.reason, dec.planner, path.points))
                        if log.replans > cfg.max_replans:
                            outcome = "timeout"
                            cause, detail = _stuck_cause(
                                pose, est, f"more than {cfg.max_replans} replans"
                            )
                            traj["cmd"].append([0.0, 0.0])
                            break
            if not settling:
                t0 = time.perf_counter()
                if waiting:
                    cmd = (0.0, 0.0)  # wait for the beliefs to change
                elif follower.done(est):
                    outcome, cause = "localization_lost", "localization"
                    d = math.hypot(pose.x - goal_xy[0], pose.y - goal_xy[1])
                    detail = f"stopped at the believed goal, {d:.2f} m from the true one"
                    traj["cmd"].append([0.0, 0.0])
                    timer.add("control", time.perf_counter() - t0)
                    break
                else:
                    cmd = follower.command(est)
                timer.add("control", time.perf_counter() - t0)
            traj["cmd"].append([round(float(cmd[0]), 6), round(float(cmd[1]), 6)])
            if len(traj["t"]) > steps_max:
                outcome, cause = "timeout", "timeout"
                detail = f"the goal was not reached within {timeout_s:.0f} s"
                break

            # the faults that change the world (a kidnap, a moved obstacle), then act; the
            # simulator judges
            if faults is not None:
                _world_faults(faults, env, t, truths, perception, spec, body, rc.radius_m, grid)
            t0 = time.perf_counter()
            obs, _, _, _, info = env.step(cmd)
            timer.add("simulation", time.perf_counter() - t0)
            if faults is not None:
                obs, info = faults.observe(obs, info)
            if info["collision"]:
                log.collisions += 1
                log.collided_with = int(info.get("nearest_owner", -1))
                outcome = "collision"
                cause, detail = _collision_cause(
                    truths, info, est, path, costmap, spec, rc.radius_m, env
                )
                traj["t"].append(env.time)
                traj["truth"].append(info["pose"].as_array().round(6).tolist())
                traj["estimate"].append(est.as_array().round(6).tolist())
                traj["clearance_m"].append(round(float(info["clearance_m"]), 6))
                traj["cmd"].append([0.0, 0.0])
                break
            if info["reached_goal"]:
                outcome = "success"
                traj["t"].append(env.time)
                traj["truth"].append(info["pose"].as_array().round(6).tolist())
                est_end = loc.update(obs)
                traj["estimate"].append(est_end.as_array().round(6).tolist())
                traj["clearance_m"].append(round(float(info["clearance_m"]), 6))
                traj["cmd"].append([0.0, 0.0])
                break
        log.loop_wall_s = time.perf_counter() - loop0
        sensor_s = {k: v - sensor0_s[k] for k, v in env.sensor_time_s.items()}
        sensor_n = {k: v - sensor0_n[k] for k, v in env.sensor_calls.items()}
    # the simulator's own sensor time inside ``step``, split out of the simulation stage
    for k in ("scan", "render"):
        if sensor_n[k]:
            timer.add(f"sim_{k}", sensor_s[k], sensor_n[k])
            timer.total["simulation"] -= sensor_s[k]

    # 5. the figures
    log.outcome = outcome or "timeout"
    log.cause = None if log.outcome == "success" else (cause or "timeout")
    log.cause_detail = detail
    log.success = log.outcome == "success"
    log.collision = log.outcome == "collision"
    if log.outcome == "no_path":
        now = env.obstacles[len(spec.obstacles) :]  # where they are (a fault may move one)
        _judge_no_path(
            log, spec, now, env.pose, rc.radius_m + FOOTPRINT_PADDING_M, body, "map or the beliefs"
        )
    figures = episode_figures(
        traj,
        success=log.success,
        shortest_path_m=log.shortest_path_m,
        believed_clearance_m=gap_believed,
        true_clearance_m=gap_true,
        obstacle_errors_m=[e for tr in truths for e in tr.errors],
    )
    for name, value in figures.items():
        setattr(log, name, value)
    log.detected = sum(tr.detected_t is not None for tr in truths)
    log.obstacles = [tr.to_dict() for tr in truths]
    log.tracks = [_track_record(b, truths) for b in beliefs]
    log.trajectory = traj
    if faults is not None:
        log.faults = faults.record()
    log.timings_ms = timer.table()
    log.wall_s = time.perf_counter() - wall0
    return log


def _world_faults(
    faults: FaultInjector,
    env: Any,
    t: float,
    truths: list[_Truth],
    perception: _Perception,
    spec: WorldSpec,
    body: tuple[float, float],
    radius_m: float,
    grid: OccupancyGrid,
) -> None:
    """Apply the faults that change the simulated world before this step: teleport the
    robot (a kidnap), move the first detected new obstacle (:mod:`hetnav.faults`)."""
    to = faults.kidnap(
        t,
        env.pose,
        lambda p: (
            spec.extent.contains(p.x, p.y, radius_m) and env.body.clearance(p) >= PLACE_CLEARANCE_M
        ),
    )
    if to is not None:
        env.teleport(to)
    seen = [tr for tr in truths if tr.detected_t is not None]
    if not seen:
        return
    first = min(seen, key=lambda tr: (tr.detected_t, tr.index))
    if not faults.move_due(t, first.detected_t):
        return
    from hetnav.worldgen.obstacles import obstacle_primitives, world_primitives

    k = truths.index(first)
    o = first.obstacle
    others = world_primitives(
        spec.walls, tuple(ob for i, ob in enumerate(env.obstacles) if i != first.index)
    ).band(-1e3, 1e3)
    pose = env.pose
    robot_goal = np.array([[pose.x, pose.y], [spec.goal.x, spec.goal.y]])
    event: dict[str, Any] = {
        "t": round(t, 6),
        "index": first.index,
        "from": [o.x, o.y],
        "detected_t": first.detected_t,
        "detected_by": first.detected_by,
        "detected_distance_m": first.detected_distance_m,
    }
    ext = spec.extent
    for x, y in faults.move_candidates(pose, o.x, o.y):
        moved = replace(o, x=round(x, 6), y=round(y, 6))
        whole = obstacle_primitives(moved, first.index).band(-1e3, 1e3)
        pts = _raster(whole, grid.resolution)
        inside = bool(
            np.all((pts[:, 0] > ext.x_min) & (pts[:, 0] < ext.x_max))
            and np.all((pts[:, 1] > ext.y_min) & (pts[:, 1] < ext.y_max))
        )
        if not inside or (
            len(others) and float(others.signed_distance(pts).min()) < PLACE_CLEARANCE_M
        ):
            continue  # in a wall or another obstacle
        if float(whole.signed_distance(robot_goal).min()) < radius_m + MOVE_ROBOT_CLEARANCE_M:
            continue  # onto the robot or the goal
        from hetnav.worldgen.placement import ground_truth_path

        env.move_obstacle(first.index, moved.x, moved.y, moved.yaw)
        truths[k] = _truth(first.index, moved, body, grid.resolution)  # detected anew
        perception.moved(k)
        gt = ground_truth_path(
            spec, env.obstacles[len(spec.obstacles) :], radius_m, body, start=pose
        )
        # the old footprint's cells, less those the obstacle still covers where it is now
        old = first.footprint_points if len(first.footprint_points) else first.points
        keep = truths[k].shape.signed_distance(old) > grid.resolution if len(old) else []
        faults.moved(
            {
                **event,
                "to": [moved.x, moved.y],
                "path_after_m": round(gt.length_m, 6) if gt is not None else None,
            },
            stale=old[keep] if len(old) else old,
            cell_m=grid.resolution,
        )
        return
    faults.moved({**event, "skipped": "no free place to move it to"})


def _cell_set(grid: OccupancyGrid, xy: np.ndarray) -> set[int]:
    """Flat indices ``iy * W + ix`` of the in-bounds cells holding points ``xy (N, 2)``."""
    c = grid.world_to_cell(xy)
    c = c[grid.in_bounds(c)]
    return set((c[:, 1] * grid.width + c[:, 0]).tolist())


def _cells_array(cells: set[int], width: int) -> np.ndarray:
    flat = np.fromiter(sorted(cells), dtype=np.int64, count=len(cells))
    return np.stack([flat % width, flat // width], axis=-1)


def _believed_clearance(costmap, stamped_xy: np.ndarray, est: Pose2D) -> float:
    """Distance [m] from the estimated position to the nearest lethal cell centre the stack
    knows of (static map or stamped beliefs)."""
    grid = costmap.grid
    cell = grid.world_to_cell(np.array([est.x, est.y]))
    if not grid.in_bounds(cell):
        return math.nan
    d = float(costmap.static_distance_m[cell[1], cell[0]])
    if len(stamped_xy):
        c = grid.cell_to_world(cell)
        d = min(d, float(np.min(np.hypot(stamped_xy[:, 0] - c[0], stamped_xy[:, 1] - c[1]))))
    return d


def _score_beliefs(
    truths: list[_Truth],
    beliefs: list[_Belief],
    pose: Pose2D,
    est: Pose2D,
    t: float,
    sensors: str,
    radius_m: float,
) -> None:
    """Detection and localization error of each new obstacle against the beliefs."""
    if not truths or not beliefs:
        return
    xy_true = np.array([[pose.x, pose.y]])
    xy_est = np.array([est.x, est.y])
    for tr in truths:
        on = [b for b in beliefs if len(b.points) and _on(b, tr)]
        if not on:
            continue
        true_d = float(tr.shape.signed_distance(xy_true)[0])
        if tr.detected_t is None:
            tr.detected_t = float(t)
            tr.detected_distance_m = max(true_d - radius_m, 0.0)
            b = on[0]
            tr.detected_by = (
                "+".join(n for n, f in (("lidar", b.lidar), ("camera", b.camera)) if f) or sensors
            )
        if true_d <= LOCALIZATION_SAMPLE_RANGE_M:
            # like against like (hetnav.metrics): the band's footprint against the band's cut
            pts = np.concatenate([b.footprint if tr.in_band else b.points for b in on])
            if not len(pts):
                continue
            believed = float(np.min(np.hypot(pts[:, 0] - xy_est[0], pts[:, 1] - xy_est[1])))
            tr.errors.append(obstacle_localization_error(believed, true_d))


def _on(b: _Belief, tr: _Truth) -> bool:
    lo, hi = tr.bounds
    p = b.points
    if len(p) < 2 and not b.camera:
        return False  # one stray return is not a detection
    box = (p >= lo - MATCH_DISTANCE_M) & (p <= hi + MATCH_DISTANCE_M)
    near = box[:, 0] & box[:, 1]  # both axes (no reduction over rows of two: slow)
    if near.sum() < MATCH_SHARE * len(p):
        return False
    close = tr.shape.signed_distance(p[near]) <= MATCH_DISTANCE_M
    return bool(close.sum() >= max(MATCH_SHARE * len(p), 1))


def _track_record(b: _Belief, truths: list[_Truth]) -> dict[str, Any]:
    match = None
    err = None
    for tr in truths:
        if len(b.points) and _on(b, tr):
            match = tr.index
            err = float(tr.shape.signed_distance(b.xy[None])[0])
            break
    return {
        "key": b.key,
        "xy": b.xy.round(4).tolist(),
        "sigma_m": b.sigma_m,
        "lidar": b.lidar,
        "camera": b.camera,
        "hits": b.hits,
        "points": int(len(b.points)),
        "footprint": np.unique(np.round(b.footprint, 2), axis=0).tolist()
        if len(b.footprint)
        else [],
        "obstacle": match,
        "distance_to_obstacle_m": err,
    }


def _stuck_cause(pose: Pose2D, est: Pose2D, detail: str) -> tuple[str, str]:
    """The cause of a run that found no way on: ``planning``, or ``localization`` when the
    estimate was off by more than :data:`LOCALIZATION_FAULT_M` (the beliefs it planned in
    were then placed wrongly: a kidnapping in a featureless corridor)."""
    e = math.hypot(pose.x - est.x, pose.y - est.y)
    if e > LOCALIZATION_FAULT_M:
        return "localization", f"{detail}; the estimate was {e:.2f} m off"
    return "planning", detail


def _judge_no_path(log, spec, obstacles, pose: Pose2D, radius_m: float, body, what: str) -> None:
    """A run that found no way on, against the ground truth: whether the true geometry (walls,
    the world's obstacles, the new ones where they stand) leaves a route for the robot's
    footprint at the planner's clearance ``radius_m`` from the true ``pose`` (or the nearest
    free cell within :data:`ESCAPE_M`) to the goal, and how much room that route has to spare
    on each side (the widest clearance, in :data:`ROUTE_SPARE_STEP_M` steps up to
    :data:`ROUTE_SPARE_MAX_M` beyond ``radius_m``, that still leaves one). Sets
    ``log.ground_truth_route_m`` and ``log.ground_truth_route_spare_m`` (and, for comparison,
    ``log.world_route_spare_m``, the same without the new obstacles: a real building's doors
    bound both) and says them in ``log.cause_detail``. A route means ``what`` (the initial
    map, or the map and the beliefs of the obstacles in the loop) closed a way the world
    leaves open; none, that the world itself is closed. With no room to spare, a map's walls
    a little thicker than the true ones are enough to close it (with oracle perception too);
    with room to spare, the beliefs of the obstacles are the likelier culprit."""
    from hetnav.worldgen.placement import ground_truth_path, route_spare

    obstacles = tuple(obstacles)
    gt = ground_truth_path(spec, obstacles, radius_m, body, start=pose, escape_m=ESCAPE_M)
    if gt is None:
        log.cause_detail += "; the ground truth leaves no route either"
        return

    def spare(extra: tuple) -> float:
        return route_spare(
            spec,
            extra,
            radius_m,
            body,
            pose,
            escape_m=ESCAPE_M,
            step_m=ROUTE_SPARE_STEP_M,
            max_m=ROUTE_SPARE_MAX_M,
        )

    log.ground_truth_route_m = gt.length_m
    log.ground_truth_route_spare_m = spare(obstacles)
    log.world_route_spare_m = spare(())
    log.cause_detail += (
        f"; the ground truth leaves a {gt.length_m:.1f} m route from the true pose with "
        f"{log.ground_truth_route_spare_m:.2f} m to spare on each side (without the new "
        f"obstacles {log.world_route_spare_m:.2f} m): the {what} closed it"
    )


def _fresh_plan(roadmap, costmap, est: Pose2D, goal_xy: np.ndarray):
    """``(path, planner)`` from ``est`` to the goal on the map alone (the obstacle layer
    just cleared): on the Voronoi roadmap, which keeps the most room, else by grid A* from the
    nearest free cell; ``None`` when neither finds one (the path in force then stays, and the
    replanner judges it as before)."""
    from hetnav.planning.replan import plan_on_costmap

    xy = np.array([est.x, est.y])
    try:
        res = roadmap.plan(xy, goal_xy)
        return res.path, res.planner
    except PlanningError:
        pass
    try:
        p, _ = plan_on_costmap(costmap, xy, goal_xy, escape_m=ESCAPE_M)
    except PlanningError:
        return None
    return p, "grid_astar"


def _collision_cause(truths, info, est, path, costmap, spec, radius_m, env) -> tuple[str, str]:
    """Why the body touched geometry (module docstring)."""
    pose: Pose2D = info["pose"]
    owner = int(info.get("nearest_owner", -1))
    e = math.hypot(est.x - pose.x, est.y - pose.y)
    what = "a wall" if owner < 0 else f"obstacle {owner}"
    hit = next((tr for tr in truths if tr.index == owner), None)
    if hit is not None:
        o = hit.obstacle
        what = f"new obstacle {owner} ({o.kind}, {o.z_min:.2f}-{o.z_max:.2f} m)"
        if hit.detected_t is None:
            return "perception_miss", f"hit {what}, which no belief ever lay on"
    elif owner >= 0:
        what = f"mapped obstacle {owner} ({spec.obstacles[owner].kind})"
    if e > LOCALIZATION_FAULT_M:
        return "localization", f"hit {what} with the estimate {e:.2f} m off"
    # did the path in force run through what was hit, and by how much did it clear it? (the
    # geometry that was hit only: a path that runs through something else further on, say a
    # low obstacle nobody saw, is not why the body touched this)
    from hetnav.planning.replan import densify, remaining_path

    pts, _ = densify(remaining_path(path.points, np.array([est.x, est.y])), 0.05)
    shapes = env.body.shapes
    shapes = shapes.select(shapes.owner == owner)
    d = shapes.signed_distance(pts[: min(len(pts), 40)])
    if len(d) and float(d.min()) < radius_m:
        return "planning", f"hit {what}: the path in force ran {float(d.min()):.2f} m from it"
    margin = float(d.min()) - radius_m if len(d) else math.inf
    if e >= margin:
        return (
            "localization",
            f"hit {what}: the estimate was {e:.2f} m off, more than the path's "
            f"{margin:.2f} m of room",
        )
    return "control", f"hit {what} while following a clear path"
