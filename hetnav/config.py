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
from typing import Any, get_type_hints

import numpy as np

from hetnav.errors import ConfigError
from hetnav.geometry import R_BODY_OPTICAL, make_transform
from hetnav.types import CameraIntrinsics

__all__ = [
    "CameraConfig",
    "LidarConfig",
    "OdometryNoiseConfig",
    "PlannerConfig",
    "RobotConfig",
    "SegDataConfig",
    "SegModelConfig",
    "SegPostConfig",
    "SegTrainConfig",
    "SimConfig",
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


def _int_tuple(obj: Any, name: str, n: int) -> None:
    """Coerce ``obj.name`` (a list from TOML, or a tuple) to a tuple of ``n`` positive ints."""
    v = getattr(obj, name)
    if (
        not isinstance(v, list | tuple)
        or len(v) != n
        or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v)
    ):
        raise ValueError(f"{name}: must be {n} positive integers, got {v!r}")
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
                f"must fit in the render {self.render_width}x{self.render_height}"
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
        if self.head < 1:
            raise ValueError(f"head: must be >= 1, got {self.head}")
        if self.refine < 0:
            raise ValueError(f"refine: must be >= 0, got {self.refine}")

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

    def __post_init__(self) -> None:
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
        if hint is bool:
            ok = isinstance(value, bool)
        elif hint is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif hint is float:
            ok = isinstance(value, _NUMERIC) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:
            ok = True
        if not ok:
            raise ConfigError(
                f"{source}: {prefix}{key}: must be {hint.__name__}, "
                f"got {type(value).__name__} {value!r}"
            )
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{source}: {prefix}{exc}") from None


def load_toml(path: str | Path, cls: type = SimConfig) -> Any:
    """Read ``path`` (TOML) into ``cls``; errors name the file and key."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    return from_mapping(cls, data, str(p))
