"""``WorldSpec``: a versioned, JSON-serialisable description of one indoor world.

A world is a floor extent, straight walls (segments with thickness and height), obstacles from
the library in :mod:`hetnav.worldgen.obstacles`, textures for floor and walls, lighting, a
robot start and goal, the generator that made it (name, parameters, seed) and its difficulty
metrics. Coordinates are metres in the world frame (REP-103, z up; the floor is z = 0).

Loading validates every field and raises :class:`~hetnav.errors.SpecError` with a one-line
message naming it, e.g. ``office-3.json: obstacles[3].height: must be > 0, got -0.2``.
Serialisation is canonical (fixed key order, floats rounded to :data:`DECIMALS`), so the same
spec always gives the same bytes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hetnav.errors import SpecError
from hetnav.types import Pose2D
from hetnav.values import is_finite_number, short_repr

__all__ = [
    "DECIMALS",
    "OBSTACLE_KINDS",
    "SPEC_VERSION",
    "TEXTURE_PATTERNS",
    "Extent",
    "GeneratorInfo",
    "Lighting",
    "Obstacle",
    "TextureSpec",
    "Wall",
    "WorldSpec",
]

SPEC_VERSION = 1
DECIMALS = 6  # 1 micrometre: far below any simulated precision, keeps JSON short and stable

#: kinds of the obstacle library (see hetnav.worldgen.obstacles for their geometry)
OBSTACLE_KINDS = ("person", "chair", "table", "box", "low", "overhang", "slab")
TEXTURE_PATTERNS = ("plain", "checker", "tiles", "stripes", "noise", "planks")

#: the top of a ``low`` obstacle must stay below this [m] (the default scan plane is 0.30 m)
LOW_MAX_TOP_M = 0.25
MAX_EXTENT_M = 500.0


# -- validation helper ----------------------------------------------------------------------
class _Reader:
    """Reads one JSON object, remembering the field path for error messages."""

    def __init__(self, data: Any, path: str, source: str | None) -> None:
        self.path = path
        self.source = source
        if not isinstance(data, dict):
            self.fail(f"must be an object, got {_typename(data)}")
        self.data: dict[str, Any] = data
        self.seen: set[str] = set()

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, problem: str, key: str | None = None) -> None:
        field_path = self.where(key) if key is not None else (self.path or "(top level)")
        raise SpecError(field_path, problem, source=self.source)

    def raw(self, key: str, default: Any = ...) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                self.fail("is required", key)
            return default
        return self.data[key]

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
    ) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(f"must be a number, got {_typename(v)}", key)
        if not is_finite_number(v):
            self.fail(f"must be finite, got {short_repr(v)}", key)
        v = float(v)
        if gt is not None and not v > gt:
            self.fail(f"must be > {gt:g}, got {v:g}", key)
        if ge is not None and not v >= ge:
            self.fail(f"must be >= {ge:g}, got {v:g}", key)
        if lt is not None and not v < lt:
            self.fail(f"must be < {lt:g}, got {v:g}", key)
        if le is not None and not v <= le:
            self.fail(f"must be <= {le:g}, got {v:g}", key)
        return v

    def integer(self, key: str, default: Any = ..., *, ge: int | None = None) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(f"must be an integer, got {_typename(v)}", key)
        if ge is not None and v < ge:
            self.fail(f"must be >= {ge}, got {v}", key)
        return int(v)

    def string(
        self, key: str, default: Any = ..., *, choices: tuple[str, ...] = (), max_len: int = 200
    ) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            self.fail(f"must be a string, got {_typename(v)}", key)
        if choices and v not in choices:
            self.fail(f"must be one of {', '.join(choices)}; got {v!r}", key)
        if len(v) > max_len:
            self.fail(f"must be at most {max_len} characters, got {len(v)}", key)
        return v

    def boolean(self, key: str, default: Any = ...) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            self.fail(f"must be true or false, got {_typename(v)}", key)
        return v

    def color(self, key: str, default: Any = ...) -> tuple[float, float, float]:
        v = self.raw(key, default)
        if not isinstance(v, list | tuple) or len(v) != 3:
            self.fail("must be a list of 3 numbers in [0, 1]", key)
        out = []
        for i, c in enumerate(v):
            if isinstance(c, bool) or not isinstance(c, int | float) or not 0.0 <= c <= 1.0:
                self.fail(f"must be a number in [0, 1], got {c!r}", f"{key}[{i}]")
            out.append(float(c))
        return (out[0], out[1], out[2])

    def vec3(self, key: str, default: Any = ...) -> tuple[float, float, float]:
        v = self.raw(key, default)
        if not isinstance(v, list | tuple) or len(v) != 3:
            self.fail("must be a list of 3 numbers", key)
        out = []
        for i, c in enumerate(v):
            if not is_finite_number(c):
                self.fail(f"must be a finite number, got {short_repr(c)}", f"{key}[{i}]")
            out.append(float(c))
        return (out[0], out[1], out[2])

    def list_of(self, key: str, default: Any = ..., *, max_len: int = 100_000) -> list[Any]:
        v = self.raw(key, default)
        if not isinstance(v, list):
            self.fail(f"must be a list, got {_typename(v)}", key)
        if len(v) > max_len:
            self.fail(f"must have at most {max_len} entries, got {len(v)}", key)
        return v

    def obj(self, key: str) -> _Reader:
        """A required object (null is refused like any other non-object)."""
        return _Reader(self.raw(key), self.where(key), self.source)

    def sub(self, key: str, default: Any = ...) -> _Reader | None:
        v = self.raw(key, default)
        if v is None:
            return None
        return _Reader(v, self.where(key), self.source)

    def item(self, key: str, index: int, value: Any) -> _Reader:
        return _Reader(value, f"{self.where(key)}[{index}]", self.source)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.seen)
        if extra:
            self.fail(f"unknown field {extra[0]!r}")


def _typename(v: Any) -> str:
    if v is None:
        return "null"
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "an object",
    }.get(type(v), type(v).__name__)


def _r(v: float) -> float:
    """Canonical rounding; ``+ 0.0`` turns ``-0.0`` into ``0.0``."""
    return round(float(v), DECIMALS) + 0.0


def _pose_from(r: _Reader) -> Pose2D:
    x = r.number("x")
    y = r.number("y")
    theta = r.number("theta", 0.0)
    r.done()
    return Pose2D(x, y, theta)


def _pose_to(p: Pose2D) -> dict[str, float]:
    return {"x": _r(p.x), "y": _r(p.y), "theta": _r(p.theta)}


# -- parts of a spec ------------------------------------------------------------------------
@dataclass(frozen=True)
class Extent:
    """Axis-aligned floor rectangle [m]."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    @property
    def size(self) -> tuple[float, float]:
        return (self.x_max - self.x_min, self.y_max - self.y_min)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (
            self.x_min + margin <= x <= self.x_max - margin
            and self.y_min + margin <= y <= self.y_max - margin
        )

    @classmethod
    def read(cls, r: _Reader) -> Extent:
        lim = MAX_EXTENT_M
        x_min = r.number("x_min", ge=-lim, le=lim)
        y_min = r.number("y_min", ge=-lim, le=lim)
        x_max = r.number("x_max", gt=x_min, le=lim)
        y_max = r.number("y_max", gt=y_min, le=lim)
        r.done()
        return cls(x_min, y_min, x_max, y_max)

    def to_dict(self) -> dict[str, float]:
        return {
            "x_min": _r(self.x_min),
            "y_min": _r(self.y_min),
            "x_max": _r(self.x_max),
            "y_max": _r(self.y_max),
        }


@dataclass(frozen=True)
class Wall:
    """A straight wall: the rectangle of ``thickness`` centred on segment (x0, y0)-(x1, y1),
    from the floor to ``height`` (no end caps: generators overlap walls at corners)."""

    x0: float
    y0: float
    x1: float
    y1: float
    thickness: float = 0.10
    height: float = 2.50

    @property
    def length(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    @classmethod
    def read(cls, r: _Reader) -> Wall:
        x0, y0 = r.number("x0"), r.number("y0")
        x1, y1 = r.number("x1"), r.number("y1")
        if math.hypot(x1 - x0, y1 - y0) < 1e-4:
            r.fail("must have distinct end points (length >= 0.1 mm)", "x1")
        thickness = r.number("thickness", 0.10, gt=0.0, le=10.0)
        height = r.number("height", 2.50, gt=0.0, le=20.0)
        r.done()
        return cls(x0, y0, x1, y1, thickness, height)

    def to_dict(self) -> dict[str, float]:
        return {
            "x0": _r(self.x0),
            "y0": _r(self.y0),
            "x1": _r(self.x1),
            "y1": _r(self.y1),
            "thickness": _r(self.thickness),
            "height": _r(self.height),
        }


@dataclass(frozen=True)
class TextureSpec:
    """A procedural texture: ``pattern`` of two colours, tiled every ``scale_m`` metres."""

    pattern: str = "plain"
    color_a: tuple[float, float, float] = (0.7, 0.7, 0.7)
    color_b: tuple[float, float, float] = (0.5, 0.5, 0.5)
    scale_m: float = 1.0
    seed: int = 0

    @classmethod
    def read(cls, r: _Reader) -> TextureSpec:
        t = cls(
            pattern=r.string("pattern", "plain", choices=TEXTURE_PATTERNS),
            color_a=r.color("color_a", [0.7, 0.7, 0.7]),
            color_b=r.color("color_b", [0.5, 0.5, 0.5]),
            scale_m=r.number("scale_m", 1.0, gt=0.01, le=100.0),
            seed=r.integer("seed", 0, ge=0),
        )
        r.done()
        return t

    def to_dict(self) -> dict[str, Any]:
        return {
            "pattern": self.pattern,
            "color_a": [_r(c) for c in self.color_a],
            "color_b": [_r(c) for c in self.color_b],
            "scale_m": _r(self.scale_m),
            "seed": int(self.seed),
        }


@dataclass(frozen=True)
class Obstacle:
    """An obstacle from the library, labelled ``obstacle`` in camera labels.

    Its footprint is ``length`` (along its own x, rotated by ``yaw``) by ``width``, centred on
    ``(x, y)``; it spans ``z_min`` to ``z_min + height``. The kind fixes the inner structure
    (legs, seat, shelf...), see :func:`hetnav.worldgen.obstacles.parts`.
    """

    kind: str
    x: float
    y: float
    yaw: float = 0.0
    length: float = 0.5
    width: float = 0.5
    height: float = 0.5
    z_min: float = 0.0
    color: tuple[float, float, float] = (0.8, 0.3, 0.2)
    texture: TextureSpec | None = None

    @property
    def z_max(self) -> float:
        return self.z_min + self.height

    @classmethod
    def read(cls, r: _Reader) -> Obstacle:
        kind = r.string("kind", choices=OBSTACLE_KINDS)
        x, y = r.number("x"), r.number("y")
        yaw = r.number("yaw", 0.0)
        length = r.number("length", gt=0.0, le=20.0)
        width = r.number("width", gt=0.0, le=20.0)
        height = r.number("height", gt=0.0, le=10.0)
        z_min = r.number("z_min", 0.0, ge=0.0, le=10.0)
        color = r.color("color", [0.8, 0.3, 0.2])
        tr = r.sub("texture", None)
        texture = TextureSpec.read(tr) if tr is not None else None
        r.done()
        if kind == "low" and z_min + height > LOW_MAX_TOP_M:
            r.fail(
                f"a low obstacle must end below {LOW_MAX_TOP_M} m, got top {z_min + height:g} m",
                "height",
            )
        if kind in ("person", "chair", "table", "box", "low") and z_min != 0.0:
            r.fail(f"a {kind} stands on the floor: must be 0, got {z_min:g}", "z_min")
        if kind == "overhang" and z_min <= 0.0:
            r.fail("an overhang floats above the floor: must be > 0, got 0", "z_min")
        return cls(kind, x, y, yaw, length, width, height, z_min, color, texture)

    @classmethod
    def from_dict(cls, data: Any, *, source: str | None = None) -> Obstacle:
        """An obstacle from its :meth:`to_dict` form, validated as in a world file."""
        return cls.read(_Reader(data, "obstacle", source))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "kind": self.kind,
            "x": _r(self.x),
            "y": _r(self.y),
            "yaw": _r(self.yaw),
            "length": _r(self.length),
            "width": _r(self.width),
            "height": _r(self.height),
            "z_min": _r(self.z_min),
            "color": [_r(c) for c in self.color],
        }
        if self.texture is not None:
            d["texture"] = self.texture.to_dict()
        return d


@dataclass(frozen=True)
class Lighting:
    """Directional light for the tiny renderer (PyBullet ``getCameraImage`` arguments)."""

    direction: tuple[float, float, float] = (0.3, 0.2, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False

    @classmethod
    def read(cls, r: _Reader) -> Lighting:
        d = r.vec3("direction", [0.3, 0.2, 1.0])
        if math.hypot(*d) < 1e-6:
            r.fail("must not be the zero vector", "direction")
        lt = cls(
            direction=d,
            color=r.color("color", [1.0, 1.0, 1.0]),
            ambient=r.number("ambient", 0.6, ge=0.0, le=2.0),
            diffuse=r.number("diffuse", 0.35, ge=0.0, le=2.0),
            specular=r.number("specular", 0.05, ge=0.0, le=2.0),
            shadow=r.boolean("shadow", False),
        )
        r.done()
        return lt

    def to_dict(self) -> dict[str, Any]:
        return {
            "direction": [_r(c) for c in self.direction],
            "color": [_r(c) for c in self.color],
            "ambient": _r(self.ambient),
            "diffuse": _r(self.diffuse),
            "specular": _r(self.specular),
            "shadow": self.shadow,
        }


@dataclass(frozen=True)
class GeneratorInfo:
    """Provenance: which generator made the world, with which parameters and seed."""

    name: str
    seed: int
    params: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def read(cls, r: _Reader) -> GeneratorInfo:
        name = r.string("name")
        seed = r.integer("seed", ge=0)
        params = r.raw("params", {})
        if not isinstance(params, dict):
            r.fail(f"must be an object, got {_typename(params)}", "params")
        _check_json_scalars(params, r, "params")
        r.done()
        return cls(name, seed, dict(params))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "seed": int(self.seed), "params": _canon(self.params)}


def _check_json_scalars(v: Any, r: _Reader, key: str, depth: int = 0) -> None:
    if depth > 8:
        r.fail("is nested too deeply", key)
    if isinstance(v, dict):
        for k, x in v.items():
            _check_json_scalars(x, r, f"{key}.{k}", depth + 1)
    elif isinstance(v, list):
        for i, x in enumerate(v):
            _check_json_scalars(x, r, f"{key}[{i}]", depth + 1)
    elif isinstance(v, float) and not math.isfinite(v):
        r.fail(f"must be finite, got {v}", key)


def _canon(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _canon(v[k]) for k in sorted(v)}
    if isinstance(v, list | tuple):
        return [_canon(x) for x in v]
    if isinstance(v, float):
        return _r(v)
    return v


# -- the spec -------------------------------------------------------------------------------
@dataclass(frozen=True)
class WorldSpec:
    """One world. Build with a generator (:mod:`hetnav.worldgen.generators`) or load JSON."""

    name: str
    generator: GeneratorInfo
    extent: Extent
    walls: tuple[Wall, ...]
    obstacles: tuple[Obstacle, ...]
    start: Pose2D
    goal: Pose2D
    floor_texture: TextureSpec = field(default_factory=TextureSpec)
    wall_texture: TextureSpec = field(default_factory=TextureSpec)
    lighting: Lighting = field(default_factory=Lighting)
    metrics: dict[str, float] = field(default_factory=dict)
    description: str = ""
    version: int = SPEC_VERSION

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "name": self.name,
            "description": self.description,
            "generator": self.generator.to_dict(),
            "extent": self.extent.to_dict(),
            "start": _pose_to(self.start),
            "goal": _pose_to(self.goal),
            "floor_texture": self.floor_texture.to_dict(),
            "wall_texture": self.wall_texture.to_dict(),
            "lighting": self.lighting.to_dict(),
            "walls": [w.to_dict() for w in self.walls],
            "obstacles": [o.to_dict() for o in self.obstacles],
            "metrics": {k: _r(v) for k, v in sorted(self.metrics.items())},
        }

    def to_json(self) -> str:
        """Canonical JSON text (same spec, same bytes)."""
        return json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"

    def save(self, path: str | Path) -> None:
        """Write atomically (temporary file then rename), so a crash never leaves half a file."""
        from hetnav.fileio import atomic_write

        atomic_write(path, self.to_json())

    @classmethod
    def from_dict(cls, data: Any, *, source: str | None = None) -> WorldSpec:
        r = _Reader(data, "", source)
        version = r.integer("version")
        if version != SPEC_VERSION:
            r.fail(
                f"unsupported spec version {version} (this hetnav reads {SPEC_VERSION})",
                "version",
            )
        name = r.string("name")
        description = r.string("description", "", max_len=4000)
        gen = GeneratorInfo.read(r.obj("generator"))
        extent = Extent.read(r.obj("extent"))
        start = _pose_from(r.obj("start"))
        goal = _pose_from(r.obj("goal"))
        for key, pose in (("start", start), ("goal", goal)):
            if not extent.contains(pose.x, pose.y):
                r.fail(f"({pose.x:g}, {pose.y:g}) lies outside the extent", key)
        floor_r = r.sub("floor_texture", None)
        wall_r = r.sub("wall_texture", None)
        light_r = r.sub("lighting", None)
        walls_raw = r.list_of("walls")
        walls = tuple(Wall.read(r.item("walls", i, w)) for i, w in enumerate(walls_raw))
        obs_raw = r.list_of("obstacles", max_len=10_000)
        obstacles = tuple(Obstacle.read(r.item("obstacles", i, o)) for i, o in enumerate(obs_raw))
        metrics_raw = r.raw("metrics", {})
        if not isinstance(metrics_raw, dict):
            r.fail(f"must be an object, got {_typename(metrics_raw)}", "metrics")
        metrics: dict[str, float] = {}
        for k, v in metrics_raw.items():
            if not is_finite_number(v):
                r.fail(f"must be a finite number, got {short_repr(v)}", f"metrics.{k}")
            metrics[str(k)] = float(v)
        r.done()
        return cls(
            name=name,
            generator=gen,
            extent=extent,
            walls=walls,
            obstacles=obstacles,
            start=start,
            goal=goal,
            floor_texture=TextureSpec.read(floor_r) if floor_r else TextureSpec(),
            wall_texture=TextureSpec.read(wall_r) if wall_r else TextureSpec(),
            lighting=Lighting.read(light_r) if light_r else Lighting(),
            metrics=metrics,
            description=description or "",
            version=version,
        )

    @classmethod
    def from_json(cls, text: str, *, source: str | None = None) -> WorldSpec:
        try:
            data = json.loads(text, parse_constant=_reject_constant)
        except json.JSONDecodeError as exc:
            raise SpecError(
                f"line {exc.lineno} column {exc.colno}", f"invalid JSON: {exc.msg}", source=source
            ) from None
        except ValueError as exc:  # NaN / Infinity, or an integer of too many digits
            problem = str(exc).split(";")[0].strip()
            raise SpecError("(top level)", f"invalid JSON: {problem}", source=source) from None
        except RecursionError:
            raise SpecError(
                "(top level)", "invalid JSON: nested too deeply", source=source
            ) from None
        return cls.from_dict(data, source=source)

    @classmethod
    def load(cls, path: str | Path) -> WorldSpec:
        """Read and validate a world file; every failure is a one-line :class:`SpecError`."""
        p = Path(path)
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            raise SpecError("(file)", "no such file", source=str(p)) from None
        except IsADirectoryError:
            raise SpecError("(file)", "is a directory, not a world file", source=str(p)) from None
        except OSError as exc:
            raise SpecError("(file)", f"cannot read: {exc.strerror}", source=str(p)) from None
        if len(raw) > 64 * 1024 * 1024:
            raise SpecError("(file)", "larger than 64 MiB", source=str(p))
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SpecError("(file)", f"not UTF-8 text (byte {exc.start})", source=str(p)) from None
        return cls.from_json(text, source=str(p))

    def canonical(self) -> WorldSpec:
        """The spec as it reads back from its JSON (floats rounded)."""
        return WorldSpec.from_dict(json.loads(self.to_json()))

    def with_obstacles(self, obstacles: tuple[Obstacle, ...] | list[Obstacle]) -> WorldSpec:
        return replace(self, obstacles=tuple(obstacles))


def _reject_constant(name: str) -> None:
    raise ValueError(f"{name} is not valid JSON (numbers must be finite)")
