"""Configuration: one dataclass per component, every default in one place.

``load_toml(path)`` reads a TOML file whose tables are named like the dataclasses' sections
(``[robot]``, ``[lidar]``, ...) and validates every key: an unknown key, a wrong type or a
value out of range raises :class:`~hetnav.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import numpy as np

from hetnav.errors import ConfigError
from hetnav.faults import FaultConfig
from hetnav.geometry import R_BODY_OPTICAL, make_transform
from hetnav.types import CameraIntrinsics

__all__ = [
    "AmclConfig",
    "CameraConfig",
    "DepthDataConfig",
    "DepthModelConfig",
    "DepthNoiseConfig",
    "DepthTrainConfig",
    "EpisodeConfig",
    "FusionConfig",
    "InverseSensorModelConfig",
    "LidarConfig",
    "OdometryNoiseConfig",
    "PlannerConfig",
    "RobotConfig",
    "SegDataConfig",
    "SegModelConfig",
    "SegPostConfig",
    "SegTrainConfig",
    "SimConfig",
    "SlamConfig",
    "from_mapping",
    "load_toml",
]


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be > 0, got {value}")


def _nonneg(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: must be >= 0, got {value}")


@dataclass(frozen=True)
class RobotConfig:
    """Differential-drive robot body."""

    radius_m: float = 0.25  # footprint radius
    height_m: float = 0.60  # body height (top of the robot)
    v_max: float = 0.5  # [m/s]
    w_max: float = 1.5  # [rad/s]
    dt_s: float = 0.1  # kinematic step, 10 Hz control

    def __post_init__(self) -> None:
        for f in ("radius_m", "height_m", "v_max", "w_max", "dt_s"):
            _positive(f, getattr(self, f))


@dataclass(frozen=True)
class OdometryNoiseConfig:
    """Wheel-odometry noise, the four-parameter odometry model (Thrun et al., Probabilistic
    Robotics, Sect. 5.4; amcl's ``diff`` model). Per increment (rot1, trans, rot2):

    * ``sigma_rot = sqrt(alpha1 * rot^2 + alpha2 * trans^2)``
    * ``sigma_trans = sqrt(alpha3 * trans^2 + alpha4 * (rot1^2 + rot2^2))``
    """

    alpha1: float = 0.05  # rotation noise from rotation
    alpha2: float = 0.02  # rotation noise from translation
    alpha3: float = 0.05  # translation noise from translation
    alpha4: float = 0.02  # translation noise from rotation

    def __post_init__(self) -> None:
        for f in ("alpha1", "alpha2", "alpha3", "alpha4"):
            _nonneg(f, getattr(self, f))


@dataclass(frozen=True)
class LidarConfig:
    """Planar LiDAR, ray cast with PyBullet's ``rayTestBatch``."""

    beams: int = 360
    fov_deg: float = 360.0
    range_min_m: float = 0.12
    range_max_m: float = 12.0
    height_m: float = 0.30  # mounting height of the scan plane
    x_m: float = 0.0  # mounting offset forward of base_link
    sigma_m: float = 0.01  # Gaussian range noise
    dropout: float = 0.0  # probability a beam returns nothing
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        if self.beams < 1:
            raise ValueError(f"beams: must be >= 1, got {self.beams}")
        if not 0 < self.fov_deg <= 360:
            raise ValueError(f"fov_deg: must be in (0, 360], got {self.fov_deg}")
        _nonneg("range_min_m", self.range_min_m)
        if not self.range_max_m > self.range_min_m:
            raise ValueError(
                f"range_max_m: must be > range_min_m ({self.range_min_m}), got {self.range_max_m}"
            )
        _positive("height_m", self.height_m)
        _nonneg("sigma_m", self.sigma_m)
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout: must be in [0, 1), got {self.dropout}")
        _positive("rate_hz", self.rate_hz)

    @property
    def angle_min(self) -> float:
        """First beam angle [rad]; a full circle starts at -pi, a partial FOV is centred."""
        return -math.radians(self.fov_deg) / 2.0

    @property
    def angle_increment(self) -> float:
        fov = math.radians(self.fov_deg)
        # a full circle must not repeat its first beam at the end
        n = self.beams if self.fov_deg >= 360.0 else max(self.beams - 1, 1)
        return fov / n

    @property
    def T_base_lidar(self) -> np.ndarray:
        return make_transform(np.eye(3), [self.x_m, 0.0, self.height_m])


@dataclass(frozen=True)
class CameraConfig:
    """Forward-looking pinhole RGB camera with ground-truth depth and labels."""

    width: int = 512
    height: int = 256
    hfov_deg: float = 90.0
    x_m: float = 0.20  # forward of base_link
    height_m: float = 0.50  # mounting height
    pitch_deg: float = 0.0  # positive tilts the camera down
    near_m: float = 0.05
    far_m: float = 20.0
    rate_hz: float = 5.0
    stereo_baseline_m: float = 0.12  # ZED-like; right camera along the optical +x

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(f"width/height: must be >= 8, got {self.width}x{self.height}")
        if not 10 <= self.hfov_deg <= 150:
            raise ValueError(f"hfov_deg: must be in [10, 150], got {self.hfov_deg}")
        _positive("height_m", self.height_m)
        _positive("near_m", self.near_m)
        if not self.far_m > self.near_m:
            raise ValueError(f"far_m: must be > near_m ({self.near_m}), got {self.far_m}")
        _positive("rate_hz", self.rate_hz)
        _positive("stereo_baseline_m", self.stereo_baseline_m)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The intrinsics of the images PyBullet's tiny renderer actually produces.

        Its symmetric frustum is sampled at pixel ``i`` <-> NDC ``2 i / W - 1`` and at row
        ``r`` <-> NDC ``1 - 2 (r + 1) / H``, so the optical axis falls on pixel
        ``(W / 2, H / 2 - 1)``, half a pixel off the image centre in each direction (measured:
        ``tests/integration/test_sensors.py::test_principal_point_matches_the_renderer``).
        """
        return CameraIntrinsics.from_fov(
            self.width,
            self.height,
            self.hfov_deg,
            principal_point=(self.width / 2.0, self.height / 2.0 - 1.0),
        )

    @property
    def T_base_camera(self) -> np.ndarray:
        """Camera optical frame in base_link (pitch about the body y axis, down positive)."""
        p = math.radians(self.pitch_deg)
        c, s = math.cos(p), math.sin(p)
        R_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return make_transform(R_pitch @ R_BODY_OPTICAL, [self.x_m, 0.0, self.height_m])


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs besides the world."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    odometry: OdometryNoiseConfig = field(default_factory=OdometryNoiseConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    render_camera: bool = True  # False: observations carry no images (LiDAR-only runs)
    render_stereo: bool = False  # also render the right image of the stereo pair


@dataclass(frozen=True)
class PlannerConfig:
    """Costmap, Voronoi roadmap, grid A* and replanning (nav2's inflation names).

    A cell is inscribed (cost 253: the robot's centre may not go there) when its centre lies
    within ``robot_radius_m + footprint_padding_m`` plus half a cell diagonal of the centre of
    an occupied cell, the same test as ``worldgen.groundtruth.traversable``.
    """

    robot_radius_m: float = 0.25
    footprint_padding_m: float = 0.0
    inflation_radius_m: float = 0.55  # costs decay to 0 at this distance [m]
    cost_scaling_factor: float = 3.0  # exponential decay of the inflation cost [1/m]
    unknown_is_free: bool = False  # plan through unknown cells (nav2 allow_unknown)
    cost_weight: float = 2.0  # cost-aware A*: a step costs length * (1 + w * cost / 252)
    spur_length_m: float = 0.5  # roadmap: leaf branches shorter than this are pruned
    trigger_distance_m: float = 2.0  # replan when a blocking obstacle is this close
    max_expansions: int = 20_000_000  # grid A* gives up (PlanningTimeout) beyond this

    def __post_init__(self) -> None:
        _positive("robot_radius_m", self.robot_radius_m)
        for f in ("footprint_padding_m", "inflation_radius_m", "cost_scaling_factor"):
            _nonneg(f, getattr(self, f))
        for f in ("cost_weight", "spur_length_m"):
            _nonneg(f, getattr(self, f))
        _positive("trigger_distance_m", self.trigger_distance_m)
        if self.max_expansions < 1:
            raise ValueError(f"max_expansions: must be >= 1, got {self.max_expansions}")


@dataclass(frozen=True)
class AmclConfig:
    """Adaptive Monte Carlo localization (:mod:`hetnav.localization`).

    Names and defaults are nav2_amcl's (``nav2_params.yaml``); units in the comments. The
    fields below the first block are not nav2 parameters: amcl hard-codes the KLD bin size,
    its initial-pose covariance defaults come from ROS 1 amcl, and the ``lost_*`` thresholds
    decide when :meth:`hetnav.localization.Amcl.pose` raises ``LocalizationLost``.

    nav2 ships with recovery disabled (``recovery_alpha_slow = recovery_alpha_fast = 0``);
    ROS 1 amcl's documentation suggests 0.001 and 0.1, which enable augmented MCL.
    """

    # -- nav2_amcl parameters, nav2 defaults ----------------------------------------------
    alpha1: float = 0.2  # rotation noise from rotation [rad^2/rad^2]
    alpha2: float = 0.2  # rotation noise from translation [rad^2/m^2]
    alpha3: float = 0.2  # translation noise from translation [m^2/m^2]
    alpha4: float = 0.2  # translation noise from rotation [m^2/rad^2]
    laser_likelihood_max_dist: float = 2.0  # [m] distance-transform cap of the field
    laser_max_range: float = 100.0  # [m] beams at or beyond min(this, scan.range_max) skipped
    laser_min_range: float = -1.0  # [m] beams below max(this, scan.range_min) skipped
    max_beams: int = 60  # beams used per scan, evenly spaced
    max_particles: int = 2000
    min_particles: int = 500
    pf_err: float = 0.05  # KLD bound epsilon
    pf_z: float = 0.99  # KLD upper standard normal quantile, used as given (as amcl does)
    recovery_alpha_slow: float = 0.0  # long-term likelihood average rate (0: off)
    recovery_alpha_fast: float = 0.0  # short-term likelihood average rate (0: off)
    resample_interval: int = 1  # filter updates between resamplings
    sigma_hit: float = 0.2  # [m] std of the hit Gaussian
    update_min_a: float = 0.2  # [rad] rotation that triggers a filter update
    update_min_d: float = 0.25  # [m] translation that triggers a filter update
    z_hit: float = 0.5  # mixture weight of the hit Gaussian
    z_rand: float = 0.5  # mixture weight of the uniform random-range term

    # -- beyond nav2's parameter list ------------------------------------------------------
    selective_resampling: bool = False  # ROS 1 amcl: resample only when N_eff < N / 2
    recovery_reset: bool = True  # amcl: restart w_slow / w_fast after an injection
    kld_bin_xy_m: float = 0.5  # [m] KLD / cluster histogram bin (amcl's kd-tree)
    kld_bin_yaw_rad: float = math.radians(10.0)  # [rad]
    initial_std_xy_m: float = 0.5  # [m] ROS 1 amcl initial_cov_xx = initial_cov_yy = 0.25
    initial_std_yaw_rad: float = math.pi / 12.0  # [rad] ROS 1 amcl initial_cov_aa
    lost_std_xy_m: float = 1.0  # [m] dominant cluster's largest position std beyond which lost
    lost_std_yaw_rad: float = math.radians(45.0)  # [rad] its yaw std beyond which lost
    lost_min_cluster_weight: float = 0.2  # dominant cluster weight below which lost

    def __post_init__(self) -> None:
        for f in ("alpha1", "alpha2", "alpha3", "alpha4"):
            _nonneg(f, getattr(self, f))
        for f in ("laser_likelihood_max_dist", "laser_max_range", "sigma_hit"):
            _positive(f, getattr(self, f))
        for f in ("kld_bin_xy_m", "kld_bin_yaw_rad", "lost_std_xy_m", "lost_std_yaw_rad"):
            _positive(f, getattr(self, f))
        for f in ("update_min_a", "update_min_d", "initial_std_xy_m", "initial_std_yaw_rad"):
            _nonneg(f, getattr(self, f))
        if self.max_beams < 2:
            raise ValueError(f"max_beams: must be >= 2, got {self.max_beams}")
        if self.min_particles < 1:
            raise ValueError(f"min_particles: must be >= 1, got {self.min_particles}")
        if self.max_particles < self.min_particles:
            raise ValueError(
                f"max_particles: must be >= min_particles ({self.min_particles}), "
                f"got {self.max_particles}"
            )
        if not 0 < self.pf_err < 1:
            raise ValueError(f"pf_err: must be in (0, 1), got {self.pf_err}")
        _positive("pf_z", self.pf_z)
        for f in ("recovery_alpha_slow", "recovery_alpha_fast"):
            v = getattr(self, f)
            if not 0 <= v <= 1:
                raise ValueError(f"{f}: must be in [0, 1], got {v}")
        if self.resample_interval < 1:
            raise ValueError(f"resample_interval: must be >= 1, got {self.resample_interval}")
        for f in ("z_hit", "z_rand"):
            _nonneg(f, getattr(self, f))
        if self.z_hit + self.z_rand <= 0:
            raise ValueError("z_hit/z_rand: at least one must be > 0")
        if not 0 <= self.lost_min_cluster_weight <= 1:
            raise ValueError(
                f"lost_min_cluster_weight: must be in [0, 1], got {self.lost_min_cluster_weight}"
            )

    @property
    def recovery(self) -> bool:
        """Whether augmented MCL's random-particle injection is on."""
        return 0.0 < self.recovery_alpha_slow < self.recovery_alpha_fast


def _int_tuple(obj: Any, name: str, n: int) -> None:
    """Coerce ``obj.name`` (a list from TOML, or a tuple) to a tuple of ``n`` positive ints."""
    v = getattr(obj, name)
    if (
        not isinstance(v, list | tuple)
        or len(v) != n
        or not all(isinstance(x, int) and not isinstance(x, bool) and 0 < x <= 4096 for x in v)
    ):
        raise ValueError(f"{name}: must be {n} integers in 1..4096, got {v!r}")
    object.__setattr__(obj, name, tuple(int(x) for x in v))


@dataclass(frozen=True)
class SegDataConfig:
    """The segmentation data set rendered from the world generators (``hetnav data seg``).

    Images are rendered at ``render_width x render_height`` (the paper's 512x288, Table 1)
    and cropped to the network input ``input_width x input_height`` (512x256): a centred
    crop for evaluation, which is exactly the robot's 512x256 camera, a random vertical
    offset for training. Each split draws its worlds from its own range of world seeds
    (:data:`hetnav.perception.datasets.SPLIT_SEED_OFFSETS`), so splits never share a world.
    """

    n_train: int = 1200  # the paper used 350 training images; more worlds help the CPU budget
    n_val: int = 92  # the paper's 92 validation images
    n_test: int = 200  # held-out test split, disjoint world seeds
    n_ood: int = 200  # out-of-distribution split (unseen textures, colours, placements)
    images_per_world: int = 4
    render_width: int = 512
    render_height: int = 288
    input_width: int = 512
    input_height: int = 256
    max_added_obstacles: int = 4  # obstacles of every kind added in view, per image
    seed: int = 0

    def __post_init__(self) -> None:
        for f in ("n_train", "n_val", "n_test", "n_ood"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f}: must be >= 0, got {getattr(self, f)}")
        if self.images_per_world < 1:
            raise ValueError(f"images_per_world: must be >= 1, got {self.images_per_world}")
        if self.input_width > self.render_width or self.input_height > self.render_height:
            raise ValueError(
                f"input_width/input_height: the input {self.input_width}x{self.input_height} "
                f"must fit in the render (render_width x render_height) "
                f"{self.render_width}x{self.render_height}"
            )
        if self.input_width % 32 or self.input_height % 32:
            raise ValueError(
                f"input_width/input_height: must be multiples of 32 (the net's stride), "
                f"got {self.input_width}x{self.input_height}"
            )
        if self.max_added_obstacles < 0:
            raise ValueError(f"max_added_obstacles: must be >= 0, got {self.max_added_obstacles}")
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class SegModelConfig:
    """A FasterSeg-shaped network (:class:`hetnav.perception.nets.FasterSegNet`).

    The defaults are the shipped student; :meth:`teacher` gives the wider, deeper teacher.
    """

    classes: tuple[str, ...] = ("road", "wall", "obstacle")
    stem: tuple[int, int, int] = (16, 32, 48)  # channels of the three stride-2 stem convs
    widths: tuple[int, int, int] = (48, 96, 128)  # branches at strides 8, 16, 32
    depths: tuple[int, int, int] = (1, 2, 2)  # residual blocks per branch
    head: int = 48  # channels of the stride-8 fusion head
    refine: int = 16  # channels of the stride-4 refinement (0: FasterSeg's stride-8 head only)

    def __post_init__(self) -> None:
        c = self.classes
        if (
            not isinstance(c, list | tuple)
            or len(c) < 2
            or not all(isinstance(x, str) and x for x in c)
            or len(set(c)) != len(c)
        ):
            raise ValueError(f"classes: must be at least 2 distinct names, got {c!r}")
        object.__setattr__(self, "classes", tuple(c))
        for f in ("stem", "widths", "depths"):
            _int_tuple(self, f, 3)
        if not 1 <= self.head <= 4096:
            raise ValueError(f"head: must be in 1..4096, got {self.head}")
        if not 0 <= self.refine <= 4096:
            raise ValueError(f"refine: must be in 0..4096, got {self.refine}")

    @classmethod
    def teacher(cls) -> SegModelConfig:
        """The teacher: about 2.7x the student's parameters and multiply-adds."""
        return cls(stem=(32, 48, 64), widths=(64, 128, 192), depths=(2, 3, 3), head=64, refine=32)


@dataclass(frozen=True)
class SegPostConfig:
    """From obstacle pixels to obstacle instances (:func:`hetnav.perception.segmentation.
    obstacle_instances`): an opening removes specks, a closing bridges small gaps between parts
    of one obstacle (the paper's Fig. 3d-e), then 8-connected components no smaller than
    ``min_area_px`` become instances."""

    open_px: int = 3  # square structuring element of the opening (1: no opening)
    close_px: int = 5  # square structuring element of the closing (1: no closing)
    min_area_px: int = 50  # smaller components are dropped as noise
    connectivity: int = 8

    def __post_init__(self) -> None:
        for f in ("open_px", "close_px", "min_area_px"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f}: must be >= 1, got {getattr(self, f)}")
        if self.connectivity not in (4, 8):
            raise ValueError(f"connectivity: must be 4 or 8, got {self.connectivity}")


@dataclass(frozen=True)
class SegTrainConfig:
    """Training of the segmentation teacher, then the student distilled from it.

    Losses (FasterSeg): OHEM cross-entropy on the main head, keeping pixels whose true-class
    probability is at most ``ohem_thresh`` and at least ``B*H*W / ohem_min_kept_div`` of
    them, plus ``aux_weight`` times the same on the auxiliary heads; the student adds
    ``kd_weight`` times the KL divergence to the teacher's outputs softened by
    ``kd_temperature`` (scaled by ``T^2``).

    Two options beyond FasterSeg, off by default. ``small_instance_px`` weights the
    cross-entropy of the pixels of small obstacles up: each pixel of a ground-truth obstacle
    instance whose visible area ``A`` (in the full render) is below it counts
    ``min(sqrt(small_instance_px / A), small_instance_max_weight)`` times (OHEM still picks
    the pixels by their probability alone), because the instance recall counts a 250-pixel
    box as much as a 20 000-pixel wall board. ``init`` starts every trained stage from the
    weights in that file instead of a random initialisation (fine-tuning; the file's
    architecture must be the stage's).
    """

    student: SegModelConfig = field(default_factory=SegModelConfig)
    teacher: SegModelConfig = field(default_factory=SegModelConfig.teacher)
    teacher_steps: int = 2000
    student_steps: int = 3000
    batch_size: int = 8
    crop_width: int = 256  # training crops (full input height, random horizontal offset)
    lr: float = 2e-3  # AdamW, warm-up then cosine decay
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    ohem_thresh: float = 0.7
    ohem_min_kept_div: int = 16
    aux_weight: float = 0.2
    kd_weight: float = 1.0
    kd_temperature: float = 2.0
    hflip: bool = True
    colour_jitter: float = 0.2  # brightness/contrast/per-channel gain spread
    bf16: bool = True  # autocast to bfloat16 where the CPU has native support (AMX/AVX-512)
    seed: int = 0
    threads: int = 1  # torch CPU threads; 1 is fastest when other jobs share the 2 cores
    checkpoint_every: int = 200  # steps between resumable checkpoints
    val_every: int = 600  # steps between validation passes
    small_instance_px: int = 0  # up-weight obstacles smaller than this [px] (0: off)
    small_instance_max_weight: float = 4.0
    init: str = ""  # weights file every stage starts from ("": random initialisation)

    def __post_init__(self) -> None:
        if self.small_instance_px < 0:
            raise ValueError(f"small_instance_px: must be >= 0, got {self.small_instance_px}")
        if not self.small_instance_max_weight >= 1.0:
            raise ValueError(
                f"small_instance_max_weight: must be >= 1, got {self.small_instance_max_weight}"
            )
        if not isinstance(self.init, str):
            raise ValueError(f"init: must be a file name, got {self.init!r}")
        for f in ("teacher_steps", "student_steps"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f}: must be >= 0, got {getattr(self, f)}")
        for f in ("batch_size", "crop_width", "threads", "checkpoint_every", "val_every"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f}: must be >= 1, got {getattr(self, f)}")
        if self.crop_width % 32:
            raise ValueError(f"crop_width: must be a multiple of 32, got {self.crop_width}")
        _positive("lr", self.lr)
        for f in ("weight_decay", "aux_weight", "kd_weight", "colour_jitter"):
            _nonneg(f, getattr(self, f))
        if self.warmup_steps < 0:
            raise ValueError(f"warmup_steps: must be >= 0, got {self.warmup_steps}")
        if not 0.0 < self.ohem_thresh <= 1.0:
            raise ValueError(f"ohem_thresh: must be in (0, 1], got {self.ohem_thresh}")
        if self.ohem_min_kept_div < 1:
            raise ValueError(f"ohem_min_kept_div: must be >= 1, got {self.ohem_min_kept_div}")
        _positive("kd_temperature", self.kd_temperature)
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed}")
        if self.student.classes != self.teacher.classes:
            raise ValueError(
                f"teacher.classes: must equal the student's {self.student.classes}, "
                f"got {self.teacher.classes}"
            )


@dataclass(frozen=True)
class DepthDataConfig:
    """The stereo data set of the depth model (``hetnav data stereo``).

    Rectified pairs are rendered by the robot's camera (``render_width x render_height``,
    right camera ``baseline_m`` along the optical +x) and stored area-downsampled to the
    network input ``input_width x input_height``; ground-truth depth and labels stay at the
    render size, for evaluation only. The train split is composed like the paper's 3465 pairs:
    ``n_corridor`` corridor scenes, ``n_people`` scenes with people, ``n_chairs`` scenes with
    office chairs; val, test and ood draw the same three groups in the same proportions from
    their own world seeds.
    """

    n_corridor: int = 1995  # the paper's 1995 campus (corridor) samples
    n_people: int = 849  # ... 849 with people as obstacles
    n_chairs: int = 621  # ... 621 with office chairs
    n_val: int = 160  # fit of the disparity-to-depth conversion, validation
    n_test: int = 200  # held-out test split, disjoint world seeds
    n_ood: int = 120  # out-of-distribution split (unseen textures, colours, placements)
    pairs_per_world: int = 10
    render_width: int = 512
    render_height: int = 256
    input_width: int = 256
    input_height: int = 128
    baseline_m: float = 0.12  # the ZED camera's
    max_added_obstacles: int = 3  # added in view of a corridor pair (people/chairs: 1 to 3)
    seed: int = 0

    def __post_init__(self) -> None:
        for f in ("n_corridor", "n_people", "n_chairs", "n_val", "n_test", "n_ood"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f}: must be >= 0, got {getattr(self, f)}")
        if self.pairs_per_world < 1:
            raise ValueError(f"pairs_per_world: must be >= 1, got {self.pairs_per_world}")
        if self.render_width % self.input_width or self.render_height % self.input_height:
            raise ValueError(
                f"input_width/input_height: {self.input_width}x{self.input_height} must divide "
                f"the render size (render_width x render_height) "
                f"{self.render_width}x{self.render_height}"
            )
        if (
            self.render_width // self.input_width != self.render_height // self.input_height
            or self.input_width % 32
            or self.input_height % 32
        ):
            raise ValueError(
                "input_width/input_height: must be multiples of 32 and one integer factor "
                "below the render size (render_width x render_height), got "
                f"{self.input_width}x{self.input_height}"
            )
        _positive("baseline_m", self.baseline_m)
        if self.max_added_obstacles < 0:
            raise ValueError(f"max_added_obstacles: must be >= 0, got {self.max_added_obstacles}")
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed}")

    @property
    def n_train(self) -> int:
        return self.n_corridor + self.n_people + self.n_chairs


@dataclass(frozen=True)
class DepthModelConfig:
    """A Monodepth-shaped encoder-decoder (:class:`hetnav.perception.nets.MonodepthNet`)."""

    encoder: tuple[int, int, int, int, int] = (16, 24, 40, 64, 96)  # strides 2 .. 32
    decoder: tuple[int, int, int, int, int] = (48, 32, 24, 12, 8)  # strides 16 .. 1
    max_disparity: float = 0.3  # 0.3 * sigmoid, a fraction of the image width

    def __post_init__(self) -> None:
        _int_tuple(self, "encoder", 5)
        _int_tuple(self, "decoder", 5)
        if not 0.0 < self.max_disparity <= 1.0:
            raise ValueError(f"max_disparity: must be in (0, 1], got {self.max_disparity}")


@dataclass(frozen=True)
class DepthTrainConfig:
    """Self-supervised training of the depth model from stereo pairs (Godard et al. 2017).

    Per scale ``s`` (0 = full resolution .. 3) and view: appearance matching
    ``ssim_weight * (1 - SSIM) / 2 + (1 - ssim_weight) * L1`` with a 3x3 SSIM, edge-aware
    disparity smoothness weighted ``smooth_weight / 2**s``, left-right disparity consistency
    weighted ``lr_weight``. ``full_res``: Monodepth2's variant, every scale's disparity
    upsampled to the input size for the appearance and consistency terms. ``depth_hints``:
    semi-global matching of each training pair offers a proxy disparity that pulls a pixel
    (``hint_weight * log(1 + |d - hint|)``, pixels) only where it reconstructs the view better
    than the prediction (Watson et al. 2019). Ground-truth depth is never read.
    """

    model: DepthModelConfig = field(default_factory=DepthModelConfig)
    steps: int = 5000  # about 62 min at 256x128 on one core here (fp32: this CPU has no bf16)
    batch_size: int = 8
    lr: float = 1e-3  # Adam, warm-up then cosine decay
    weight_decay: float = 0.0
    warmup_steps: int = 100
    ssim_weight: float = 0.85
    smooth_weight: float = 0.1
    lr_weight: float = 1.0
    scales: int = 4
    # Monodepth2's multi-scale loss: every scale's disparity upsampled to the input size.
    # Off: half again the time per step, and as a 1500-step fine-tuning of the shipped
    # weights (stop 36, with the hints within 0.8 m) it raised the obstacle error at 1 m
    # from 0.22 to 0.27 m (at 1-1.5 m 0.29 to 0.40 m) for 0.002 of abs rel (MODEL_CARD.md)
    full_res: bool = False
    # Depth Hints (Watson et al. 2019): semi-global matching of the training pairs as a proxy.
    # Off by default: trained from scratch with hints everywhere, it cut the wall-dominated abs
    # rel by a third (0.295 to 0.195) but doubled the error on the untextured obstacles that
    # fusion uses (0.29 to 0.57 m at 1 m). The shipped weights are the default run's,
    # fine-tuned with hints within 0.8 m (``hint_near_m``; assets/depth/MODEL_CARD.md)
    depth_hints: bool = False
    hint_weight: float = 1.0
    # with ``depth_hints``: a hint is offered only where the matcher puts the surface within
    # this range (its disparity at least ``f / W * b / hint_near_m``); 0: at every range.
    # Near walls are where the photometric loss fails (a plain wall at 0.3 m is 51 px
    # away), and what the matcher gives there is right (median error 0.6 % below 0.5 m on
    # the test pairs); offered at every range, they left the obstacles that fusion uses
    # almost as they were (MODEL_CARD.md)
    hint_near_m: float = 0.0
    # with ``depth_hints``: a second, wider search (this largest disparity, a fraction of the
    # width, above the net's ``max_disparity``) finds the surfaces nearer than the net can
    # represent (below f / W * b / max_disparity, 0.2 m for the robot camera: a camera 0.10 m
    # from a wall needs 0.6); there the hint is the net's bound and is used without the
    # photometric test (hetnav.perception.depth_hints.beyond_cap_hints). 0: off. Measured
    # (stop 38, 0.7, a 1500-step fine-tuning of the shipped weights, lr 1e-4, hints within
    # 0.8 m): abs rel 0.1356, as without it (0.1357); below 0.2 m 3.11 against 3.35: the
    # bound covers 0.18 % of the training pixels (MODEL_CARD.md)
    hint_beyond_cap: float = 0.0
    # with ``depth_hints``: a hint is also used where its appearance error is at most this
    # much above the prediction's (ties: untextured surfaces); 0: strictly below. Measured
    # (stop 38, 0.002): nearer obstacles better, near walls and far range worse; with
    # ``hint_tie_nearer`` the near walls no longer suffer (MODEL_CARD.md); not shipped
    hint_tie: float = 0.0
    hint_tie_nearer: bool = False  # the tolerance only for hints nearer than the prediction
    # with ``depth_hints``: a training pair is drawn (with replacement, per step) with weight
    # ``1 + near_oversample * s``, ``s`` the share of its pixels (both views) whose offered
    # hint puts the surface within ``near_oversample_m``; 0: every pair once per epoch. The
    # views facing a wall are 2 % of the training pairs, and the shipped weights put such
    # walls 1.75x too far on the training pairs themselves although 61 % of their pixels
    # carry a hint that passes the photometric test. Measured (stop 39, factors 3-30, 1500-step
    # fine-tunings): the near walls improve (abs rel 0.2-0.5 m 0.71 to 0.44 at 10, overall
    # 0.140 to 0.127), but the plain obstacles at 1 m get worse (0.22 to 0.30-0.35 m) at
    # every factor; not shipped (MODEL_CARD.md)
    near_oversample: float = 0.0
    near_oversample_m: float = 0.5
    # the obstacles' disparity smoothed harder: where the shipped segmentation net sees an
    # obstacle in a training view (its own prediction at the training size, no ground truth),
    # each scale adds ``region_smooth_weight / 2**s`` times the mean |grad d| between
    # neighbouring obstacle pixels, with no image-edge weighting
    # (hetnav.perception.depth_losses.region_smoothness). A plain obstacle's interior carries
    # no stereo signal, and the net fills it with the background's disparity; 0: off.
    # Measured (stop 39, weight 2, a 1500-step fine-tuning of the shipped weights): abs rel
    # 0.1326 against 0.1363 without it, obstacles at 1 m 0.212 against 0.208 m: it does not
    # hold the obstacles; not shipped (MODEL_CARD.md)
    region_smooth_weight: float = 0.0
    # Stage 2, "distil": a copy of the stereo-trained net (the teacher, frozen) learns to give
    # in one pass what the teacher gives with Monodepth's mirrored post-processing (two
    # passes, the image and its mirror): target the teacher's blended left disparity at each
    # scale, loss the mean |log d - log target|; batch norm keeps the teacher's statistics.
    # No stereo pair and no depth enter it, only the left images. The weights then run once
    # per frame (calibrated without post-processing). 0 (default): no stage 2, the weights
    # keep the post-processing. Measured with 1500 and not shipped: as accurate, 1.5-1.8x
    # faster, three collisions in 120 closed-loop episodes against none (MODEL_CARD.md)
    distil_steps: int = 0
    distil_lr: float = 1e-4
    # weights the run starts from ("": stage 1 from a fresh net, stage 2 from the run
    # folder's depth_stereo.pt): stage 1 fine-tunes them (the batches are drawn apart from a
    # fresh run's); ``--stage distil`` distils them
    init: str = ""
    colour_jitter: float = 0.2  # brightness/contrast/per-channel gain, the same on both views
    hflip: bool = True  # swap and mirror the pair (Godard's flip augmentation)
    bf16: bool = True  # autocast to bfloat16 where the CPU has native support (AMX/AVX-512)
    seed: int = 0
    threads: int = 1  # torch CPU threads; 1 is far faster when other jobs share the 2 cores
    checkpoint_every: int = 100  # steps between resumable checkpoints
    val_every: int = 500  # steps between validation passes (photometric loss, no depth)

    def __post_init__(self) -> None:
        if self.steps < 0:
            raise ValueError(f"steps: must be >= 0, got {self.steps}")
        for f in ("batch_size", "threads", "checkpoint_every", "val_every"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f}: must be >= 1, got {getattr(self, f)}")
        _nonneg("distil_steps", self.distil_steps)
        _positive("distil_lr", self.distil_lr)
        _nonneg("hint_near_m", self.hint_near_m)
        _nonneg("hint_tie", self.hint_tie)
        _nonneg("near_oversample", self.near_oversample)
        _nonneg("region_smooth_weight", self.region_smooth_weight)
        _positive("near_oversample_m", self.near_oversample_m)
        if self.near_oversample and not self.depth_hints:
            raise ValueError("near_oversample: needs depth_hints (it weighs pairs by their hints)")
        if self.hint_tie_nearer and not self.hint_tie:
            raise ValueError("hint_tie_nearer: needs hint_tie above 0")
        if self.hint_beyond_cap and not self.hint_beyond_cap > self.model.max_disparity:
            raise ValueError(
                f"hint_beyond_cap: must be 0 or above model.max_disparity"
                f" ({self.model.max_disparity}), got {self.hint_beyond_cap}"
            )
        if not 1 <= self.scales <= 4:
            raise ValueError(f"scales: must be in [1, 4], got {self.scales}")
        _positive("lr", self.lr)
        if not 0.0 <= self.ssim_weight <= 1.0:
            raise ValueError(f"ssim_weight: must be in [0, 1], got {self.ssim_weight}")
        for f in ("weight_decay", "smooth_weight", "lr_weight", "hint_weight", "colour_jitter"):
            _nonneg(f, getattr(self, f))
        if self.warmup_steps < 0:
            raise ValueError(f"warmup_steps: must be >= 0, got {self.warmup_steps}")
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed}")


_NUMERIC = (int, float)


def from_mapping(cls: type, data: Any, source: str, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from a mapping, validating keys and types.

    Errors read ``SOURCE: PREFIXKEY: problem``, e.g.
    ``sim.toml: lidar.beams: must be >= 1, got 0``.
    """
    here = prefix.rstrip(".") or "(top level)"
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {here}: must be a table, got {type(data).__name__}")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(
                f"{source}: {prefix}{key}: unknown key (known: {', '.join(sorted(names))})"
            )
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = from_mapping(hint, value, source, f"{prefix}{key}.")
            continue
        try:
            kwargs[key] = _typed(hint, value)
        except ValueError as exc:
            raise ConfigError(f"{source}: {prefix}{key}: {exc}") from None
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{source}: {prefix}{exc}") from None


def _typed(hint: Any, value: Any) -> Any:
    """``value`` checked against a field's type (a TOML array becomes a tuple); a mismatch
    raises ValueError saying what was expected, a non-finite float included."""
    if get_origin(hint) is tuple:
        args = get_args(hint)
        variadic = len(args) == 2 and args[1] is Ellipsis
        if not isinstance(value, list | tuple) or (not variadic and len(value) != len(args)):
            what = "a list" if variadic else f"a list of {len(args)}"
            raise ValueError(f"must be {what} of {args[0].__name__}, got {value!r}")
        items = (args[0],) * len(value) if variadic else args
        return tuple(_typed(h, v) for h, v in zip(items, value, strict=True))
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is float:
        ok = isinstance(value, _NUMERIC) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise ValueError(f"must be a finite number, got {value}")
        value = float(value) if ok else value
    elif hint is str:
        ok = isinstance(value, str)
    else:
        ok = True
    if not ok:
        raise ValueError(f"must be {hint.__name__}, got {type(value).__name__} {value!r}")
    return value


def read_toml(path: str | Path) -> dict[str, Any]:
    """The table of a TOML file; a missing, unreadable or invalid file is a one-line
    :class:`ConfigError` naming it."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a folder, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: invalid TOML: nested too deeply") from None


def load_toml(path: str | Path, cls: type = SimConfig) -> Any:
    """Read ``path`` (TOML) into ``cls``; errors name the file and key."""
    return from_mapping(cls, read_toml(path), str(Path(path)))


@dataclass(frozen=True)
class DepthNoiseConfig:
    """A stand-in for monocular depth: errors that grow with distance.

    Each obstacle's depth is scaled by ``1 + bias_rel + e``, ``e ~ N(0, sigma(z) / z)`` with
    ``sigma(z) = abs_sigma_m + rel_sigma_0 * z + rel_sigma_per_m * z**2`` [m] at the
    obstacle's median depth ``z`` (monocular depth errs mostly in scale, per object). Its
    shape is then bent by a smooth random field (Gaussian-filtered noise, filter sigma
    ``shape_corr_frac`` of the image width) whose spread over the obstacle is
    ``shape_abs_sigma_m + shape_rel_sigma * z`` [m], and every pixel gets independent relative
    noise ``pixel_rel_sigma``. These defaults follow the shape of the paper's Fig. 7 (error
    rising with distance, no bias, no shape error); the calibration of the shipped Monodepth
    (``hetnav/assets/depth/noise_model.json``, ``hetnav train noise``,
    :func:`hetnav.perception.depth_noise.calibrate_noise`) replaces them wherever hetnav runs
    the noise model.
    """

    rel_sigma_0: float = 0.03
    rel_sigma_per_m: float = 0.015  # [1/m]
    pixel_rel_sigma: float = 0.01
    abs_sigma_m: float = 0.0  # [m]
    bias_rel: float = 0.0  # median relative scale error (> -1)
    shape_abs_sigma_m: float = 0.0  # [m]
    shape_rel_sigma: float = 0.0
    shape_corr_frac: float = 0.03  # of the image width

    def __post_init__(self) -> None:
        for f in (
            "rel_sigma_0",
            "rel_sigma_per_m",
            "pixel_rel_sigma",
            "abs_sigma_m",
            "shape_abs_sigma_m",
            "shape_rel_sigma",
            "shape_corr_frac",
        ):
            _nonneg(f, getattr(self, f))
        if not (math.isfinite(self.bias_rel) and self.bias_rel > -1):
            raise ValueError(f"bias_rel: must be > -1, got {self.bias_rel}")
        if self.shape_corr_frac > 1:
            raise ValueError(f"shape_corr_frac: must be at most 1, got {self.shape_corr_frac}")


@dataclass(frozen=True)
class FusionConfig:
    """Point clouds (paper Step 3) and competitive + complementary EKF fusion (Sect. 2.2)."""

    grid_m: float = 0.04  # gridding
    radius_m: float = 0.12  # radius filter: neighbours within
    min_neighbors: int = 15  # radius filter: more than this many
    roi_half_m: float = 0.12  # ROI +- about the LiDAR plane
    body_band_m: tuple[float, float] = (0.0, 0.60)  # footprints for the costmap
    max_range_m: float = 8.0  # camera objects farther than this are ignored
    min_cloud_points: int = 5  # camera objects with fewer filtered points are ignored
    lidar_sigma_m: float = 0.01  # range noise of a cluster centroid
    lidar_bearing_sigma_rad: float = 0.005
    camera_bearing_sigma_rad: float = 0.01
    camera_min_sigma_m: float = 0.02  # floor of the camera's range sigma (gridding)
    cluster_jump_m: float = 0.15  # range jump that splits LiDAR clusters
    cluster_min_points: int = 1  # a thin leg a few metres away is a single beam
    static_tolerance_m: float = 0.10  # scan points this close to the map are the map's
    # ... plus this much per metre of range (the estimated heading's error moves far returns
    # sideways); 0: a fixed tolerance
    static_tolerance_per_m: float = 0.0
    gate_chi2: float = 9.21  # Mahalanobis gate, 2 dof, 99 %
    process_sigma_m_per_s: float = 0.05  # random-walk noise on a track's position
    miss_limit: int = 6  # frames a visible track may go unmatched before it is deleted
    init_sigma_m: float = 1.0
    # drop corrected camera points in the ROI this much nearer than their beam's return
    # (the beam crossed free space there); 0: off
    carve_margin_m: float = 0.0
    # after the correction, a cloud the scan measured this frame keeps only the points at
    # most this far (horizontal range from the camera) behind its farthest scan point: the
    # scan found the object's near surface and no obstacle is deeper, so points further
    # back are the depth's smear along the rays, or something behind that the
    # segmentation merged with it; 0: off
    depth_behind_lidar_m: float = 0.0
    # after the correction, the points of a cloud the scan measured this frame that lie more
    # than this (horizontal range from the camera) in front of its nearest scan point are
    # moved back along their rays to that range: what the scan plane cuts of an object is at
    # most this far behind its nearest part, so points further forward are the depth's
    # smear toward the camera; moved, not dropped, so the object keeps its bearings; 0: off
    depth_before_lidar_m: float = 0.0
    # a track's new camera cloud is joined by the points of its previous cloud that now lie
    # below the image's bottom edge, within its horizontal field of view (needs
    # ``HeterogeneousFusion(camera=...)``): near an obstacle the camera no longer sees its low
    # parts, which have not gone; off: a cloud is the last frame's alone
    keep_below_view: bool = False
    # a recovery (HeterogeneousFusion.forget_in_view) forgets what the sensors can see again
    # and keeps what of the clouds lies outside the camera's view (needs
    # ``HeterogeneousFusion(camera=...)``, its frustum): the base of a chair below the image
    # at close range would not come back; off: a recovery forgets every track
    recovery_keeps_unseen: bool = False
    # drop camera objects in the scan plane whose returns the static map explains (the camera
    # sees an obstacle the map already holds); needs a scan and a static map
    drop_mapped: bool = False
    # motion stereo for what the scan plane misses (hetnav.fusion.triangulation): triangulate
    # each camera object's outline edges over its last ``triangulate_window`` camera frames
    # and rescale its cloud onto them when an edge's sigma along the ray is within
    # ``triangulate_max_frac`` of its range and ``triangulate_max_sigma_m``, unless the scan
    # has returns there; off: the paper's method alone
    triangulate: bool = False
    triangulate_window: int = 15
    triangulate_max_frac: float = 0.15
    triangulate_max_sigma_m: float = 0.30
    # bearing noise of an edge ray beyond the pixel's: the estimated pose's heading jitter
    triangulate_heading_sigma_rad: float = 0.010
    # with ``triangulate``: the objects' horizontal rims too (a slab's underside, a box's
    # base), which range what is straight ahead, where the vertical edges have no parallax
    triangulate_rims: bool = True
    # drop obstacle pixels that the depth put on the floor behind where their object meets
    # it (hetnav.fusion.measurements, "Floor contact"): points below ``floor_band_m`` beyond
    # the floor range of their column's lowest pixel; off: the paper's method alone
    floor_contact: bool = False
    floor_band_m: float = 0.05

    def __post_init__(self) -> None:
        for f in (
            "triangulate_max_frac",
            "triangulate_max_sigma_m",
            "triangulate_heading_sigma_rad",
            "grid_m",
            "radius_m",
            "roi_half_m",
            "max_range_m",
            "lidar_sigma_m",
            "lidar_bearing_sigma_rad",
            "camera_bearing_sigma_rad",
            "camera_min_sigma_m",
            "cluster_jump_m",
            "static_tolerance_m",
            "gate_chi2",
            "init_sigma_m",
            "floor_band_m",
        ):
            _positive(f, getattr(self, f))
        _nonneg("process_sigma_m_per_s", self.process_sigma_m_per_s)
        _nonneg("carve_margin_m", self.carve_margin_m)
        _nonneg("depth_behind_lidar_m", self.depth_behind_lidar_m)
        _nonneg("depth_before_lidar_m", self.depth_before_lidar_m)
        _nonneg("static_tolerance_per_m", self.static_tolerance_per_m)
        if self.triangulate_window < 3:
            raise ValueError(f"triangulate_window: must be >= 3, got {self.triangulate_window}")
        if self.min_neighbors < 0 or self.cluster_min_points < 1 or self.miss_limit < 1:
            raise ValueError("min_neighbors: must be >= 0 (cluster_min_points, miss_limit >= 1)")


@dataclass(frozen=True)
class InverseSensorModelConfig:
    """Log-odds inverse sensor model of the ray-casting grid update.

    Cells a beam passes through get ``l_free``, its end cell ``l_occ``; every value is
    clamped to ``[l_min, l_max]``. The end cell is the one at ``range + hit_depth_m`` along
    the beam: a return lies on an obstacle's surface, and a small depth puts its mark inside
    the obstacle rather than in the free cell before it when the surface runs along a cell
    edge (the obstacle thickness of Thrun et al.'s inverse range sensor model). A beam with
    no return (``inf`` or at ``range_max``) clears free space up to ``no_return_clear_m`` and
    marks nothing occupied; a return beyond ``max_range_m`` is cut there and marks nothing.
    """

    l_free: float = -0.4  # log-odds added to a traversed cell (p = 0.40)
    l_occ: float = 0.85  # log-odds added to an end cell (p = 0.70)
    l_min: float = -2.0  # clamp (p = 0.12)
    l_max: float = 3.5  # clamp (p = 0.97)
    no_return_clear_m: float = 5.0  # [m] free space cleared along a beam with no return
    max_range_m: float = 30.0  # [m] returns farther than this are cut and mark nothing
    hit_depth_m: float = 0.0  # [m] a return marks the cell this far beyond the measured range

    def __post_init__(self) -> None:
        if not self.l_free < 0 < self.l_occ:
            raise ValueError(
                f"l_free/l_occ: need l_free < 0 < l_occ, got {self.l_free}, {self.l_occ}"
            )
        if not self.l_min < 0 < self.l_max:
            raise ValueError(f"l_min/l_max: need l_min < 0 < l_max, got {self.l_min}, {self.l_max}")
        _nonneg("no_return_clear_m", self.no_return_clear_m)
        _positive("max_range_m", self.max_range_m)
        _nonneg("hit_depth_m", self.hit_depth_m)


@dataclass(frozen=True)
class SlamConfig:
    """The GMapping-like Rao-Blackwellized particle filter (``hetnav.mapping.slam``).

    Names follow GMapping's parameters where there is one (in brackets). The scan matcher
    (``hetnav.mapping.scanmatch``) runs, per particle: a coarse hill climb with a wide window,
    Gauss-Newton point-to-line refinement with that window and then with the fine one, and
    optionally GMapping's fine hill climb (``iterations > 0``).
    """

    particles: int = 30  # [particles]
    resolution_m: float = 0.05  # [delta] map cell size
    linear_update_m: float = 0.5  # [linearUpdate] travel that triggers a filter update
    angular_update_rad: float = 0.25  # [angularUpdate] turn that triggers a filter update
    # odometry motion model, standard deviations per unit of motion since the last scan
    noise_xy_per_m: float = 0.1  # [srr] translation noise from translation [m/m]
    noise_xy_per_rad: float = 0.2  # [srt] translation noise from rotation [m/rad]
    noise_th_per_m: float = 0.1  # [str] rotation noise from translation [rad/m]
    noise_th_per_rad: float = 0.2  # [stt] rotation noise from rotation [rad/rad]
    max_range_m: float = 15.0  # [maxUrange] returns beyond are cut: free space, no hit
    # scan matcher: fine window and kernels
    kernel_cells: int = 1  # [kernelSize] fine window half width around a beam end
    sigma_m: float = 0.1  # [sigma] match score kernel
    lsigma_m: float = 0.075  # [lsigma] scan likelihood kernel
    null_loglik: float = -0.5  # log-likelihood of a beam that matches nothing
    fullness: float = 0.1  # a cell is occupied for matching when hits / visits exceeds this
    # coarse hill climb (captures odometry errors beyond the fine window)
    coarse_kernel_cells: int = 3  # coarse window half width (-1: no coarse pass)
    coarse_sigma_m: float = 0.15
    coarse_lstep_m: float = 0.1
    coarse_astep_rad: float = 0.1
    coarse_iterations: int = 2  # step halvings of the coarse climb
    coarse_beam_step: int = 4  # the coarse passes use every coarse_beam_step-th fine beam
    # Gauss-Newton point-to-line refinement
    gn_coarse_iterations: int = 3  # with the coarse window (needs coarse_kernel_cells >= 0)
    gn_iterations: int = 6  # with the fine window
    huber_m: float = 0.05  # Huber threshold of the residuals
    gn_damping: float = 0.1  # Levenberg damping (share of the diagonal)
    # GMapping's fine hill climb
    lstep_m: float = 0.05  # [lstep] first translation step
    astep_rad: float = 0.05  # [astep] first rotation step
    iterations: int = 0  # [iterations] step halvings (0: no fine climb)
    beam_step: int = 1  # [lskip + 1] use every beam_step-th beam for the fine passes
    min_matched: float = 0.2  # keep the odometry pose when fewer beams than this share match
    max_evals: int = 400  # cap on score evaluations per particle and climb
    # importance weights and resampling
    likelihood_gain: float = 0.1  # weights ~ exp(gain * scan log-likelihood)
    resample_threshold: float = 0.5  # [resampleThreshold] resample when N_eff < this * N
    tile_cells: int = 64  # cells per side of the copy-on-write map tiles (a power of two)
    hit_depth_m: float = 0.025  # output map: a return marks the cell this far behind it
    parallel: bool = False  # match particles on numba's thread pool

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise ValueError(f"particles: must be >= 1, got {self.particles}")
        for f in (
            "resolution_m",
            "max_range_m",
            "sigma_m",
            "lsigma_m",
            "coarse_sigma_m",
            "coarse_lstep_m",
            "coarse_astep_rad",
            "huber_m",
            "lstep_m",
            "astep_rad",
        ):
            _positive(f, getattr(self, f))
        for f in (
            "linear_update_m",
            "angular_update_rad",
            "noise_xy_per_m",
            "noise_xy_per_rad",
            "noise_th_per_m",
            "noise_th_per_rad",
            "fullness",
            "min_matched",
            "likelihood_gain",
            "gn_damping",
            "hit_depth_m",
        ):
            _nonneg(f, getattr(self, f))
        if self.kernel_cells < 0:
            raise ValueError(f"kernel_cells: must be >= 0, got {self.kernel_cells}")
        if self.coarse_kernel_cells < -1:
            raise ValueError(f"coarse_kernel_cells: must be >= -1, got {self.coarse_kernel_cells}")
        if self.null_loglik > 0:
            raise ValueError(f"null_loglik: must be <= 0, got {self.null_loglik}")
        if self.beam_step < 1 or self.coarse_beam_step < 1 or self.max_evals < 1:
            raise ValueError("beam_step, coarse_beam_step and max_evals must be >= 1")
        for f in ("iterations", "coarse_iterations", "gn_iterations", "gn_coarse_iterations"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f}: must be >= 0, got {getattr(self, f)}")
        if not 0 <= self.resample_threshold <= 1:
            raise ValueError(
                f"resample_threshold: must be in [0, 1], got {self.resample_threshold}"
            )
        if self.tile_cells < 4 or self.tile_cells & (self.tile_cells - 1):
            raise ValueError(f"tile_cells: must be a power of two >= 4, got {self.tile_cells}")


#: sensor configurations an episode runs through the same loop
SENSOR_CONFIGS = ("lidar", "camera", "fusion", "oracle", "none")
#: where an episode's initial map comes from
MAP_SOURCES = ("slam", "ground_truth", "empty")
LOCALIZATION_MODES = ("amcl", "amcl_global", "odometry")
SEGMENTATION_SOURCES = ("trained", "ground_truth")
DEPTH_SOURCES = ("trained", "noise_model", "ground_truth")
_OBSTACLE_KINDS = ("person", "chair", "table", "box", "low", "overhang", "slab")


@dataclass(frozen=True)
class EpisodeConfig:
    """One closed-loop navigation episode (``hetnav.episode``).

    ``sensors``: ``lidar`` (LiDAR only), ``camera`` (camera only), ``fusion`` (the paper's
    method), ``oracle`` (the true footprints of the new obstacles within ``oracle_range_m``:
    the upper bound of perception), ``none`` (no perception at all). ``map``: the initial
    map, by SLAM from an exploration drive (cached per world), the ground-truth LiDAR-plane
    map, or an empty map (no prior knowledge). ``localization``: AMCL from the known start,
    AMCL from a uniform belief (global), or wheel odometry alone. ``segmentation`` and
    ``depth`` name the camera's stages: the trained nets, or the stand-ins (ground-truth
    labels; the calibrated depth-noise model or ground-truth depth), which the log names.
    """

    sensors: str = "fusion"
    map: str = "slam"
    localization: str = "amcl"
    segmentation: str = "trained"
    depth: str = "trained"
    # Monodepth's mirrored post-processing in the trained depth stage, where the weights were
    # calibrated with it (the shipped ones are): off runs the net once per frame instead of
    # on a batch of two, faster and less accurate (assets/depth/MODEL_CARD.md). Distilled
    # weights (hetnav train depth --stage distil) are calibrated without it and run once
    depth_post_process: bool = True
    camera_width: int = 512
    camera_height: int = 256
    new_obstacles: int = 2  # obstacles placed on or near the planned path after mapping
    kinds: tuple[str, ...] = _OBSTACLE_KINDS  # drawn from, in turn
    lateral_max_m: float = 0.6  # offset of a new obstacle's centre from the path
    # fixed vertical extent of every new obstacle (the height stress sweep): its height
    # (> 0; 0 draws it per episode) and its bottom above the floor (>= 0; < 0 draws it)
    obstacle_height_m: float = 0.0
    obstacle_z_min_m: float = -1.0
    min_gap_m: float = 2.5  # along the path, from the start, between obstacles, and to the goal
    timeout_s: float = 0.0  # 0: 40 s plus three times the shortest path at full speed
    goal_tolerance_m: float = 0.3
    min_track_hits: int = 2  # a fused track enters the costmap once seen this often
    oracle_range_m: float = 8.0
    lost_updates: int = 10  # consecutive AMCL updates flagged lost that end the episode
    no_path_patience_s: float = 3.0  # the robot waits this long for a path before giving up
    # then clears the obstacle layer and plans afresh, this many times. Measured in stop 30
    # on the 8 fusion failures of episodes 0-119 (all no_path after 2 recoveries): 4 turns
    # two of them into successes (willow-0 s47, s71) and one into a chair collision (s63).
    # Backing up 0.3 m at 0.1 m/s before each fresh plan (nav2's BackUp) did worse: 6 of the
    # 20 episodes with a recovery succeeded, against 12
    recoveries: int = 2
    global_settle_s: float = 30.0  # amcl_global: turn in place at most this long to converge
    max_replans: int = 200
    # faults injected into the loop (hetnav.faults; a mapping of its fields is accepted too):
    # all off by default, and then the episode is what it was before faults existed
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "faults", FaultConfig.coerce(self.faults))
        except (TypeError, ValueError) as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("faults") else f"faults.{msg}") from None
        for name, value, choices in (
            ("sensors", self.sensors, SENSOR_CONFIGS),
            ("map", self.map, MAP_SOURCES),
            ("localization", self.localization, LOCALIZATION_MODES),
            ("segmentation", self.segmentation, SEGMENTATION_SOURCES),
            ("depth", self.depth, DEPTH_SOURCES),
        ):
            if value not in choices:
                raise ValueError(f"{name}: must be one of {', '.join(choices)}, got {value!r}")
        for f in ("camera_width", "camera_height"):
            if not 16 <= getattr(self, f) <= 4096:
                raise ValueError(f"{f}: must be in [16, 4096], got {getattr(self, f)}")
        if self.new_obstacles < 0 or self.min_track_hits < 1 or self.lost_updates < 1:
            raise ValueError("new_obstacles: must be >= 0 (min_track_hits, lost_updates >= 1)")
        kinds = tuple(self.kinds)
        if not kinds or any(k not in _OBSTACLE_KINDS for k in kinds):
            known = ", ".join(_OBSTACLE_KINDS)
            raise ValueError(f"kinds: each must be one of {known}, got {kinds}")
        object.__setattr__(self, "kinds", kinds)
        if not 0.0 <= self.obstacle_height_m <= 3.0:  # NaN fails too
            raise ValueError(
                f"obstacle_height_m: must be in [0, 3] (0: drawn), got {self.obstacle_height_m}"
            )
        if not (math.isfinite(self.obstacle_z_min_m) and self.obstacle_z_min_m <= 3.0):
            raise ValueError(
                f"obstacle_z_min_m: must be <= 3 (< 0: drawn), got {self.obstacle_z_min_m}"
            )
        for f in ("lateral_max_m", "timeout_s", "no_path_patience_s", "global_settle_s"):
            _nonneg(f, getattr(self, f))
        for f in ("min_gap_m", "goal_tolerance_m", "oracle_range_m"):
            _positive(f, getattr(self, f))
        if self.max_replans < 0 or self.recoveries < 0:
            raise ValueError("max_replans, recoveries: must be >= 0")

    @property
    def uses_camera(self) -> bool:
        return self.sensors in ("camera", "fusion")
