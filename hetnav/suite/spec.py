"""Suite files: a matrix of closed-loop episodes declared in TOML.

A suite names its worlds, sensor configurations, obstacle variants, repetitions and episode
settings; :func:`load_suite` validates it (every error names the file and the key) and
:meth:`Suite.episodes` expands it into :class:`EpisodeTask` rows in a fixed order. Example::

    name = "smoke"
    description = "A few episodes, a few minutes"
    configs = ["lidar", "fusion"]     # hetnav.config.SENSOR_CONFIGS
    repetitions = 2                   # seeds seed, seed + 1, ...
    seed = 0

    [[worlds]]
    file = "corridor-3.json"          # beside the suite file, then in worlds/ (never outside)
    [[worlds]]
    generator = "corridor"            # hetnav worlds generate's generators
    seeds = [10, 12]                  # first and last seed, inclusive
    params = { length_m = 10.0 }

    [obstacles]                       # optional: the new obstacles of every episode
    count = 1
    kinds = ["box", "slab"]           # drawn in turn (default: every kind)
    [[obstacles.sweep]]               # optional: variants, each a row of the matrix
    kind = "slab"
    z_min_m = [0.02, 0.12, 0.4]       # one variant per value (a list or a number)
    height_m = 0.1

    [episode]                         # any hetnav.config.EpisodeConfig field
    depth = "noise_model"

Every configuration runs the same episodes: the seed of repetition ``r`` in the ``k``-th
world is ``seed + k * repetitions + r``, whatever the configuration and variant, so the same
seed places the same obstacles (whatever their heights) in every configuration and variant,
and over the worlds the seeds run on (and the obstacle kinds, drawn in turn by seed, with
them). An episode's id is ``WORLD/CONFIG[/VARIANT]/rNNN``.

The files a suite names (world files, a ``from-map`` generator's ``map``, the ``baseline``)
are relative paths that stay inside the suite's folder (world files: or the repository's
``worlds/``): an absolute path, ``..`` out of it or a symlink pointing out is an error.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hetnav.config import SENSOR_CONFIGS, EpisodeConfig, from_mapping, read_toml
from hetnav.errors import ConfigError, HetnavError
from hetnav.paths import PathEscape, resolve_inside
from hetnav.worldgen.canonical import worlds_dir

__all__ = [
    "PRESETS",
    "EpisodeTask",
    "Suite",
    "WorldRef",
    "load_suite",
    "log_name",
    "preset_path",
    "resolve_suite",
]

PRESET_DIR = Path(__file__).resolve().parent / "presets"
#: the shipped suites (``hetnav suite PRESET``)
PRESETS = ("smoke", "default", "paper", "heights")
#: the canonical worlds (the checkout's, or a wheel's installed copy:
#: :mod:`hetnav.worldgen.canonical`), where a relative world file is also looked for
WORLDS_DIR = worlds_dir()
_TOP_KEYS = {
    "name",
    "description",
    "configs",
    "repetitions",
    "seed",
    "worlds",
    "obstacles",
    "episode",
    "fusion_eval",
    "baseline",
}
_SWEEP_FIELDS = {"z_min_m": "obstacle_z_min_m", "height_m": "obstacle_height_m"}
#: a generator world entry names at most this many seeds
MAX_SEEDS = 10_000


@dataclass(frozen=True)
class WorldRef:
    """A world: a file, or a generator and seed (rebuilt, bit for bit, wherever it runs)."""

    name: str
    file: str | None = None
    generator: str | None = None
    seed: int = 0
    params: dict[str, Any] = field(default_factory=dict)

    def load(self):
        from hetnav.worldgen.generators import generate
        from hetnav.worldgen.spec import WorldSpec

        if self.file is not None:
            return WorldSpec.load(self.file)
        assert self.generator is not None
        return generate(self.generator, self.seed, **self.params)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of a suite: what a worker needs to run it, and its id."""

    id: str
    index: int  # position in the suite's order
    world: WorldRef
    config: str
    seed: int
    variant: dict[str, Any]  # {} or {"kind", "z_min_m" | "height_m", "label"}
    settings: dict[str, Any]  # EpisodeConfig fields (sensors included)

    def episode_config(self) -> EpisodeConfig:
        return EpisodeConfig(**self.settings)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "index": self.index,
            "world": self.world.name,
            "world_ref": self.world.to_dict(),
            "config": self.config,
            "seed": self.seed,
            "variant": self.variant,
            "settings": self.settings,
        }


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    source: str  # "preset:NAME" or the file's path
    configs: tuple[str, ...]
    worlds: tuple[WorldRef, ...]
    repetitions: int
    seed: int
    episode: dict[str, Any]  # EpisodeConfig overrides
    obstacles: dict[str, Any]  # count, kinds
    sweep: tuple[dict[str, Any], ...]  # variants: {"kind", field: value, "label"}
    fusion_eval: dict[str, Any] | None = None  # the paper's error-vs-distance experiment
    baseline: str | None = None

    def episodes(self) -> list[EpisodeTask]:
        """Every episode, in the suite's order: world, configuration, variant, repetition."""
        out: list[EpisodeTask] = []
        variants = list(self.sweep) or [{}]
        for wi, w in enumerate(self.worlds):
            for c in self.configs:
                for v in variants:
                    for r in range(self.repetitions):
                        settings = dict(self.episode)
                        settings["sensors"] = c
                        if "count" in self.obstacles:
                            settings["new_obstacles"] = self.obstacles["count"]
                        if "kinds" in self.obstacles:
                            settings["kinds"] = tuple(self.obstacles["kinds"])
                        if v:
                            settings["kinds"] = (v["kind"],)
                            for key, cfg_key in _SWEEP_FIELDS.items():
                                if key in v:
                                    settings[cfg_key] = v[key]
                        parts = [w.name, c] + ([v["label"]] if v else []) + [f"r{r:03d}"]
                        out.append(
                            EpisodeTask(
                                "/".join(parts),
                                len(out),
                                w,
                                c,
                                self.seed + wi * self.repetitions + r,
                                {k: val for k, val in v.items()},
                                settings,
                            )
                        )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "configs": list(self.configs),
            "worlds": [w.name for w in self.worlds],
            "repetitions": self.repetitions,
            "seed": self.seed,
            "episode": self.episode,
            "obstacles": self.obstacles,
            "sweep": list(self.sweep),
            "fusion_eval": self.fusion_eval,
            "baseline": self.baseline,
        }


def log_name(episode_id: str) -> str:
    """An episode log's file name: its id with ``/`` made ``__``."""
    return episode_id.replace("/", "__") + ".json"


def preset_path(name: str) -> Path:
    return PRESET_DIR / f"{name}.toml"


def resolve_suite(arg: str) -> Suite:
    """A preset name or a suite file."""
    if arg in PRESETS:
        return load_suite(preset_path(arg), source=f"preset:{arg}")
    p = Path(arg)
    if not p.suffix and not p.exists():
        raise ConfigError(f"{arg}: neither a preset ({', '.join(PRESETS)}) nor a suite file")
    return load_suite(p)


def load_suite(path: str | Path, *, source: str | None = None) -> Suite:
    """Read and validate a suite file; errors read ``FILE: KEY: problem``."""
    p = Path(path)
    data = read_toml(p)
    return parse_suite(data, p, source=source or str(p))


def _err(path: Path, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {msg}")


def _inside(ref: str, path: Path, key: str, *also: Path) -> Path:
    """The file ``ref`` names, beside the suite file (then in ``also``); a path that leaves
    those folders is an error naming ``key`` (:func:`hetnav.paths.resolve_inside`)."""
    try:
        return resolve_inside(ref, path.parent, also=also)
    except PathEscape as exc:
        raise _err(path, key, str(exc)) from None


def _int(d: dict, key: str, path: Path, prefix: str, default: int, lo: int) -> int:
    v = d.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool):
        raise _err(path, prefix + key, f"must be an integer, got {v!r}")
    if v < lo:
        raise _err(path, prefix + key, f"must be >= {lo}, got {v}")
    return v


def _str_list(d: dict, key: str, path: Path, prefix: str) -> list[str]:
    v = d[key]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise _err(path, prefix + key, f"must be a non-empty list of strings, got {v!r}")
    return v


def parse_suite(data: dict[str, Any], path: Path, *, source: str) -> Suite:
    from hetnav.worldgen.generators import GENERATORS

    for key in data:
        if key not in _TOP_KEYS:
            raise _err(path, key, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or "/" in name:
        raise _err(path, "name", f"must be a non-empty string without '/', got {name!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(path, "description", f"must be a string, got {desc!r}")
    if "configs" not in data:
        raise _err(path, "configs", 'missing (e.g. configs = ["lidar", "fusion"])')
    configs = _str_list(data, "configs", path, "")
    for c in configs:
        if c not in SENSOR_CONFIGS:
            raise _err(
                path, "configs", f"unknown configuration {c!r} ({', '.join(SENSOR_CONFIGS)})"
            )
    if len(set(configs)) != len(configs):
        raise _err(path, "configs", "lists a configuration twice")
    reps = _int(data, "repetitions", path, "", 1, 1)
    seed = _int(data, "seed", path, "", 0, 0)

    # worlds
    raw_worlds = data.get("worlds")
    if not isinstance(raw_worlds, list) or not raw_worlds:
        raise _err(path, "worlds", "must be a non-empty array of tables ([[worlds]])")
    worlds: list[WorldRef] = []
    for i, w in enumerate(raw_worlds):
        pre = f"worlds[{i}]."
        if not isinstance(w, dict):
            raise _err(path, f"worlds[{i}]", "must be a table")
        unknown = set(w) - {"file", "generator", "seeds", "params"}
        if unknown:
            raise _err(
                path, pre + sorted(unknown)[0], "unknown key (file, generator, seeds, params)"
            )
        if ("file" in w) == ("generator" in w):
            raise _err(path, f"worlds[{i}]", "needs exactly one of file or generator")
        if "file" in w:
            f = w["file"]
            if not isinstance(f, str):
                raise _err(path, pre + "file", f"must be a string, got {f!r}")
            hit = _inside(f, path, pre + "file", WORLDS_DIR)
            if not hit.is_file():
                raise _err(
                    path,
                    pre + "file",
                    f"no such world file {f!r} (looked beside the suite and in worlds/)",
                )
            from hetnav.worldgen.spec import WorldSpec

            spec = WorldSpec.load(hit)  # validates; errors name the world file
            worlds.append(WorldRef(spec.name, file=str(hit.resolve())))
        else:
            g = w["generator"]
            if not isinstance(g, str) or g not in GENERATORS:
                raise _err(
                    path, pre + "generator", f"must be one of {', '.join(GENERATORS)}, got {g!r}"
                )
            seeds = w.get("seeds", [0, 0])
            if (
                not isinstance(seeds, list)
                or len(seeds) != 2
                or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
                or seeds[0] < 0
                or seeds[1] < seeds[0]
            ):
                raise _err(
                    path,
                    pre + "seeds",
                    f"must be [first, last] with 0 <= first <= last, got {seeds!r}",
                )
            if seeds[1] - seeds[0] >= MAX_SEEDS:
                raise _err(path, pre + "seeds", f"spans more than {MAX_SEEDS} seeds, got {seeds!r}")
            params = w.get("params", {})
            if not isinstance(params, dict):
                raise _err(path, pre + "params", f"must be a table, got {params!r}")
            if g == "from-map" and isinstance(params.get("map"), str):
                # a map is read like a world file: beside the suite, never from elsewhere
                params = {**params, "map": str(_inside(params["map"], path, pre + "params.map"))}
            for s in range(seeds[0], seeds[1] + 1):
                try:
                    spec = WorldRef("", generator=g, seed=s, params=dict(params)).load()
                except (HetnavError, TypeError, ValueError) as exc:
                    raise _err(path, pre + "params", str(exc)) from None
                worlds.append(WorldRef(spec.name, generator=g, seed=s, params=dict(params)))
    names = [w.name for w in worlds]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _err(path, "worlds", f"world {dup!r} appears twice")

    # episode settings
    episode = data.get("episode", {})
    if not isinstance(episode, dict):
        raise _err(path, "episode", "must be a table")
    if "sensors" in episode:
        raise _err(path, "episode.sensors", "set by configs, not here")
    cfg = from_mapping(EpisodeConfig, episode, str(path), "episode.")  # validates

    # obstacles and the sweep
    obs = data.get("obstacles", {})
    if not isinstance(obs, dict):
        raise _err(path, "obstacles", "must be a table")
    unknown = set(obs) - {"count", "kinds", "sweep"}
    if unknown:
        raise _err(path, "obstacles." + sorted(unknown)[0], "unknown key (count, kinds, sweep)")
    obstacles: dict[str, Any] = {}
    if "count" in obs:
        obstacles["count"] = _int(obs, "count", path, "obstacles.", 2, 0)
    from hetnav.config import _OBSTACLE_KINDS as KINDS

    if "kinds" in obs:
        kinds = _str_list(obs, "kinds", path, "obstacles.")
        bad = [k for k in kinds if k not in KINDS]
        if bad:
            raise _err(path, "obstacles.kinds", f"unknown kind {bad[0]!r} ({', '.join(KINDS)})")
        obstacles["kinds"] = kinds
    sweep: list[dict[str, Any]] = []
    raw_sweep = obs.get("sweep", [])
    if not isinstance(raw_sweep, list):
        raise _err(path, "obstacles.sweep", "must be an array of tables ([[obstacles.sweep]])")
    for i, sw in enumerate(raw_sweep):
        pre = f"obstacles.sweep[{i}]."
        if not isinstance(sw, dict):
            raise _err(path, f"obstacles.sweep[{i}]", "must be a table")
        unknown = set(sw) - {"kind", *_SWEEP_FIELDS}
        if unknown:
            raise _err(path, pre + sorted(unknown)[0], "unknown key (kind, z_min_m, height_m)")
        kind = sw.get("kind")
        if kind not in KINDS:
            raise _err(path, pre + "kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
        fixed: dict[str, float] = {}
        swept: tuple[str, list[float]] | None = None
        for key in _SWEEP_FIELDS:
            if key not in sw:
                continue
            v = sw[key]
            vals = v if isinstance(v, list) else [v]
            if not vals or not all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in vals
            ):
                raise _err(path, pre + key, f"must be a number or a list of numbers, got {v!r}")
            if isinstance(v, list):
                if swept is not None:
                    raise _err(path, pre + key, "only one of z_min_m, height_m may be a list")
                swept = (key, [float(x) for x in vals])
            else:
                fixed[key] = float(v)
        if swept is None:
            swept = ("height_m", [fixed.pop("height_m")]) if "height_m" in fixed else None
        if swept is None:
            raise _err(path, pre + "height_m", "give z_min_m or height_m (a list sweeps it)")
        key, vals = swept
        for x in vals:
            variant = {"kind": kind, **fixed, key: x}
            label = kind + "".join(
                f"-{'z' if k == 'z_min_m' else 'h'}{variant[k]:.2f}"
                for k in _SWEEP_FIELDS
                if k in variant
            )
            variant["label"] = label
            try:  # the values must make an EpisodeConfig
                EpisodeConfig(
                    **{
                        **dataclasses.asdict(cfg),
                        **{_SWEEP_FIELDS[k]: variant[k] for k in _SWEEP_FIELDS if k in variant},
                    }
                )
            except ValueError as exc:
                raise _err(path, pre + key, str(exc)) from None
            if any(s["label"] == label for s in sweep):
                raise _err(path, pre + key, f"variant {label} appears twice")
            sweep.append(variant)

    fe = data.get("fusion_eval")
    if fe is not None:
        if not isinstance(fe, dict):
            raise _err(path, "fusion_eval", "must be a table")
        unknown = set(fe) - {"sources", "frames"}
        if unknown:
            raise _err(path, "fusion_eval." + sorted(unknown)[0], "unknown key (sources, frames)")
        from hetnav.fusion.evaluate import SOURCES

        srcs = (
            _str_list(fe, "sources", path, "fusion_eval.") if "sources" in fe else ["noise_model"]
        )
        bad = [s for s in srcs if s not in SOURCES]
        if bad:
            raise _err(
                path, "fusion_eval.sources", f"unknown source {bad[0]!r} ({', '.join(SOURCES)})"
            )
        fe = {"sources": srcs, "frames": _int(fe, "frames", path, "fusion_eval.", 3, 1)}
    baseline = data.get("baseline")
    if baseline is not None:
        if not isinstance(baseline, str):
            raise _err(path, "baseline", f"must be a path string, got {baseline!r}")
        bp = _inside(baseline, path, "baseline")
        baseline = str(bp) if bp.exists() else None
    return Suite(
        name,
        desc,
        source,
        tuple(configs),
        tuple(worlds),
        reps,
        seed,
        {k: (list(v) if isinstance(v, tuple) else v) for k, v in episode.items()},
        obstacles,
        tuple(sweep),
        fe,
        baseline,
    )
