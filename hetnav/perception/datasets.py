"""The segmentation data set: camera images with ground-truth labels rendered from the worlds.

``hetnav data seg --out DIR`` calls :func:`build_dataset`. Each split draws its worlds from
its own range of generator seeds (:data:`SPLIT_SEED_OFFSETS`), so no world appears in two
splits. Per world, :attr:`~hetnav.config.SegDataConfig.images_per_world` camera poses are
drawn along the drivable shortest path from the world's start to its goal (and, one time in
four, anywhere drivable with any heading); for each image up to ``max_added_obstacles``
obstacles of every kind of the library (person, chair, table, box, low, overhang, slab) are
placed in the camera's field of view on free floor, and the lighting is redrawn.

The out-of-distribution split (``ood``) changes what the others never show
(:func:`ood_world`, :func:`_ood_lighting`):

* floors: ``stripes`` or ``plain`` patterns in saturated colours (training floors are
  ``tiles``, ``planks``, ``noise`` or ``checker`` in near-greys);
* walls: ``checker`` or ``planks`` patterns, dark or saturated (training walls are light,
  ``plain``, ``noise``, ``stripes`` or ``tiles``);
* obstacles: textured with a procedural pattern (training obstacles are plain colours), one
  in three coloured like the floor or the walls around them;
* placements: 4 to 7 added obstacles at 0.5 to 4 m, allowed within 1 cm of walls and of each
  other (training: 0 to 4 at 0.8 to 6 m, kept 5 cm apart);
* lighting: dimmer (ambient 0.25 to 0.45, training 0.45 to 0.75) and more strongly tinted.

Layout on disk, compact and deterministic to the byte::

    DIR/manifest.json          config, classes, every sample with its world, pose, added
                               obstacles and the SHA-256 of its files
    DIR/<split>/<id>_rgb.png   (render_height, render_width, 3) RGB
    DIR/<split>/<id>_label.png (render_height, render_width) uint8, hetnav.types.Label
    DIR/<split>/<id>_inst.png  (render_height, render_width) uint16, obstacle index + 1

:func:`load_split` reads a split back into arrays (centre-cropped to the input size unless
asked otherwise) after checking the files against the manifest.
"""

from __future__ import annotations

import colorsys
import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from hetnav.config import CameraConfig, SegDataConfig, SimConfig
from hetnav.errors import UsageError
from hetnav.paths import PathEscape, resolve_inside
from hetnav.types import Label, Pose2D
from hetnav.worldgen.obstacles import random_dimensions
from hetnav.worldgen.spec import Lighting, Obstacle, TextureSpec, WorldSpec

__all__ = [
    "FORMAT",
    "SPLITS",
    "SPLIT_SEED_OFFSETS",
    "SEG",
    "DatasetKind",
    "SegSplit",
    "build",
    "build_dataset",
    "centre_crop",
    "ensure_splits",
    "load_split",
    "manifest_hash",
    "ood_world",
    "read_manifest",
    "read_png",
    "render_scenes",
    "render_world",
    "write_pngs",
]

FORMAT = "hetnav-seg-dataset"
FORMAT_VERSION = 1
SPLITS = ("train", "val", "test", "ood")
#: world seeds of split ``s`` are ``SPLIT_SEED_OFFSETS[s] + 1_000_000 * config.seed + k``
SPLIT_SEED_OFFSETS = {"train": 0, "val": 100_000, "test": 200_000, "ood": 300_000}
WORLD_KINDS = ("office", "corridor", "hall")
WORLD_KIND_P = (0.4, 0.3, 0.3)
#: probability that a camera pose is drawn anywhere drivable instead of along the path
OFF_PATH_P = 0.25
_CLEAR_RES_M = 0.05  # grid of the drivable check for camera poses
_ROBOT_CLEARANCE_M = 0.30  # robot radius plus a margin: poses keep this far from geometry
_KINDS = ("person", "chair", "table", "box", "low", "overhang", "slab")


@dataclass(frozen=True)
class SegSplit:
    """One split in memory.

    rgb : (N, H, W, 3) ndarray of uint8
    labels : (N, H, W) ndarray of uint8, :class:`hetnav.types.Label` values (255 = void)
    instances : (N, H, W) ndarray of int32, obstacle index in the sample's world, -1 elsewhere
    ids : the samples' ids in the manifest
    """

    rgb: np.ndarray
    labels: np.ndarray
    instances: np.ndarray
    ids: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.rgb.shape[0])


# -- sampling worlds, poses, obstacles -------------------------------------------------------
def _rng(cfg: Any, split: str, k: int, purpose: int) -> np.random.Generator:
    ss = np.random.SeedSequence([cfg.seed, SPLITS.index(split), k, purpose])
    return np.random.Generator(np.random.PCG64(ss))


def world_seed(cfg: Any, split: str, k: int) -> int:
    """Generator seed of world ``k`` of ``split``."""
    return SPLIT_SEED_OFFSETS[split] + 1_000_000 * cfg.seed + k


def _world_for(
    cfg: Any,
    split: str,
    k: int,
    kinds: tuple[str, ...] = WORLD_KINDS,
    p: tuple[float, ...] | None = WORLD_KIND_P,
) -> WorldSpec:
    """World ``k`` of ``split``: a generator of ``kinds`` (drawn with probabilities ``p``) at
    :func:`world_seed`, with the out-of-distribution appearance in the ``ood`` split."""
    from hetnav.worldgen import generate

    rng = _rng(cfg, split, k, 0)
    kind = str(rng.choice(kinds, p=p if len(kinds) == len(p or ()) else None))
    params: dict[str, Any] = {}
    if kind == "office":
        params["furniture"] = int(rng.integers(1, 6))
    spec = generate(kind, world_seed(cfg, split, k), **params)
    if split == "ood":
        spec = ood_world(spec, _rng(cfg, split, k, 1))
    return spec


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, s, v)
    return (float(r), float(g), float(b))


def _shade(c: tuple[float, float, float], f: float) -> tuple[float, float, float]:
    return tuple(float(np.clip(x * f, 0.0, 1.0)) for x in c)  # type: ignore[return-value]


def _two_tone(
    rng: np.random.Generator,
    patterns: tuple[str, ...],
    colour: tuple[float, float, float],
    shade: tuple[float, float],
    scale_m: tuple[float, float],
) -> TextureSpec:
    """A texture of one of ``patterns`` in ``colour`` and a darker shade of it."""
    return TextureSpec(
        pattern=str(rng.choice(list(patterns))),
        color_a=colour,
        color_b=_shade(colour, rng.uniform(*shade)),
        scale_m=float(rng.uniform(*scale_m)),
        seed=int(rng.integers(0, 2**31)),
    )


def ood_world(spec: WorldSpec, rng: np.random.Generator) -> WorldSpec:
    """``spec`` with the out-of-distribution appearance: floor and wall textures and obstacle
    colours and textures that the training split never uses (see the module docstring)."""
    fa = _hsv(rng.random(), rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.8))
    floor = _two_tone(rng, ("stripes", "plain"), fa, (0.5, 0.8), (0.4, 2.5))
    wa = (
        _hsv(rng.random(), rng.uniform(0.0, 0.3), rng.uniform(0.2, 0.5))
        if rng.random() < 0.5
        else _hsv(rng.random(), rng.uniform(0.5, 0.9), rng.uniform(0.5, 0.9))
    )
    wall = _two_tone(rng, ("checker", "planks"), wa, (0.55, 0.85), (0.5, 2.5))
    spec = dataclasses.replace(spec, floor_texture=floor, wall_texture=wall)
    obstacles = tuple(_ood_obstacle(o, spec, rng) for o in spec.obstacles)
    return dataclasses.replace(spec, obstacles=obstacles)


def _ood_obstacle(o: Obstacle, spec: WorldSpec, rng: np.random.Generator) -> Obstacle:
    from hetnav.worldgen.spec import TEXTURE_PATTERNS

    u = rng.random()
    if u < 1 / 6:  # camouflage: the colour of the floor or of the walls
        colour = spec.floor_texture.color_a
    elif u < 1 / 3:
        colour = spec.wall_texture.color_a
    else:
        colour = tuple(float(v) for v in rng.uniform(0.05, 0.95, size=3))
    tex = TextureSpec(
        pattern=str(rng.choice(TEXTURE_PATTERNS)),
        color_a=(1.0, 1.0, 1.0),
        color_b=tuple(float(v) for v in rng.uniform(0.3, 0.9, size=3)),
        scale_m=float(rng.uniform(0.2, 1.0)),
        seed=int(rng.integers(0, 2**31)),
    )
    return dataclasses.replace(o, color=colour, texture=tex)


def _lighting(rng: np.random.Generator, ood: bool) -> Lighting:
    az = rng.uniform(0, 2 * math.pi)
    el = rng.uniform(0.35, 1.45)
    tint = 0.18 if ood else 0.06
    base = rng.uniform(0.9, 1.0)
    colour = tuple(float(np.clip(base + t, 0.0, 1.0)) for t in rng.uniform(-tint, tint, 3))
    return Lighting(
        direction=(math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)),
        color=colour,  # type: ignore[arg-type]
        ambient=float(rng.uniform(0.25, 0.45) if ood else rng.uniform(0.45, 0.75)),
        diffuse=float(rng.uniform(0.2, 0.5)),
        specular=float(rng.uniform(0.0, 0.12)),
        shadow=False,
    )


@dataclass(frozen=True)
class _WorldGrids:
    """What pose and obstacle sampling need of one world, on a 5 cm grid.

    free : (H, W) bool, where the robot (radius + margin) can stand
    clearance_m : (H, W) float, distance to the nearest wall or obstacle at any height
    see_through : (H, W) bool, cells without walls (line of sight for placements)
    origin : (2,) lower-left corner of cell (0, 0)
    path : (K, 2) the drivable shortest path from the world's start to its goal
    """

    free: np.ndarray
    clearance_m: np.ndarray
    see_through: np.ndarray
    origin: np.ndarray
    path: np.ndarray


def _world_grids(spec: WorldSpec) -> _WorldGrids:
    from scipy import ndimage

    from hetnav.worldgen.groundtruth import occupancy_grid, shortest_path, traversable

    res = _CLEAR_RES_M
    body = occupancy_grid(spec, res, (0.0, 0.6))
    free = traversable(body.occupied(), res, _ROBOT_CLEARANCE_M)
    path = shortest_path(free, body, spec.start, spec.goal)
    pts = path.points if path is not None else np.array([[spec.start.x, spec.start.y]])
    every = occupancy_grid(spec, res, (0.0, 100.0)).occupied()
    walls = occupancy_grid(spec, res, (0.0, 100.0), obstacles=False).occupied()
    clearance = (
        ndimage.distance_transform_edt(~every) * res
        if every.any()
        else np.full(every.shape, np.inf)
    )
    return _WorldGrids(free, clearance, ~walls, np.array([body.origin.x, body.origin.y]), pts)


def _sample_pose(rng: np.random.Generator, g: _WorldGrids) -> Pose2D:
    path = g.path
    if len(path) >= 2 and rng.random() >= OFF_PATH_P:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.cumsum(seg)
        s = rng.uniform(0.0, cum[-1])
        i = min(int(np.searchsorted(cum, s, side="right")), len(seg) - 1)
        t = (s - (cum[i] - seg[i])) / max(seg[i], 1e-9)
        xy = path[i] + t * (path[i + 1] - path[i])
        d = path[i + 1] - path[i]
        theta = math.atan2(d[1], d[0]) + rng.normal(0.0, 0.45)
        return Pose2D(float(xy[0]), float(xy[1]), theta)
    iy, ix = np.nonzero(g.free)
    j = int(rng.integers(len(ix)))
    x = g.origin[0] + (ix[j] + rng.random()) * _CLEAR_RES_M
    y = g.origin[1] + (iy[j] + rng.random()) * _CLEAR_RES_M
    return Pose2D(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))


def _place_obstacles(
    spec: WorldSpec,
    g: _WorldGrids,
    pose: Pose2D,
    rng: np.random.Generator,
    n: int,
    *,
    ood: bool,
    hfov_deg: float,
    kinds: tuple[str, ...] = _KINDS,
) -> list[Obstacle]:
    """Up to ``n`` obstacles in view of ``pose`` on free floor.

    Centres are drawn from the grid cells in the camera's field of view, in line of sight,
    whose clearance to walls and obstacles fits the obstacle's footprint; footprints of the
    added obstacles are then checked exactly against each other.
    """
    from hetnav.worldgen.groundtruth import line_of_sight
    from hetnav.worldgen.primitives import BOX, Shapes2D

    res = _CLEAR_RES_M
    pad = 0.01 if ood else 0.05
    near, far = (0.5, 4.0) if ood else (0.8, 6.0)
    half_fov = math.radians(hfov_deg) / 2.0 * 0.9
    h, w = g.clearance_m.shape
    yy, xx = np.mgrid[0:h, 0:w]
    cx = g.origin[0] + (xx + 0.5) * res - pose.x
    cy = g.origin[1] + (yy + 0.5) * res - pose.y
    rng_m = np.hypot(cx, cy)
    bearing = np.abs((np.arctan2(cy, cx) - pose.theta + np.pi) % (2 * np.pi) - np.pi)
    cone = (rng_m >= near) & (rng_m <= far) & (bearing <= half_fov) & (g.clearance_m > 0.12)
    cand_y, cand_x = np.nonzero(cone)
    placed: list[Obstacle] = []
    shapes: list[Shapes2D] = []
    if len(cand_x) == 0:
        return placed
    eye = np.array([(pose.x - g.origin[0]) / res, (pose.y - g.origin[1]) / res])
    for _ in range(n):
        for _try in range(40):
            j = int(rng.integers(len(cand_x)))
            kind = str(rng.choice(kinds))
            L, W, H, z0 = random_dimensions(kind, rng)
            half_diag = 0.5 * math.hypot(L, W)
            if g.clearance_m[cand_y[j], cand_x[j]] < half_diag + pad:
                continue
            x = g.origin[0] + (cand_x[j] + rng.random()) * res
            y = g.origin[1] + (cand_y[j] + rng.random()) * res
            if not line_of_sight(g.see_through, eye, np.array([cand_x[j], cand_y[j]]) + 0.5):
                continue
            yaw = float(rng.uniform(-math.pi, math.pi))
            fp = Shapes2D(*(np.array([v]) for v in (BOX, x, y, yaw, L / 2 + pad, W / 2 + pad, -1)))
            if fp.signed_distance(np.array([[pose.x, pose.y]]))[0] < 0.45:
                continue
            if any(s.overlaps(fp, 0).any() for s in shapes):
                continue
            colour = tuple(float(v) for v in rng.uniform(0.1, 0.9, size=3))
            o = Obstacle(kind, x, y, yaw, L, W, H, z0, colour)  # type: ignore[arg-type]
            if ood:
                o = _ood_obstacle(o, spec, rng)
            placed.append(o)
            shapes.append(Shapes2D(*(np.array([v]) for v in (BOX, x, y, yaw, L / 2, W / 2, 0))))
            break
    return placed


# -- rendering -------------------------------------------------------------------------------
def render_scenes(
    spec: WorldSpec,
    cam: CameraConfig,
    n: int,
    rng: np.random.Generator,
    *,
    ood: bool,
    added: tuple[int, int],
    kinds: tuple[str, ...] = _KINDS,
    stereo: bool = False,
) -> list[tuple[Any, dict[str, Any]]]:
    """``n`` views of world ``spec``: per view a camera pose (:func:`_sample_pose`), between
    ``added[0]`` and ``added[1]`` obstacles of ``kinds`` placed in view, new lighting.

    Returns ``(frame, meta)`` pairs: a :class:`~hetnav.types.CameraFrame` (a
    :class:`~hetnav.types.StereoFrame` with ``stereo``) and its JSON-serialisable record.
    """
    from hetnav.sim import NavEnv

    grids = _world_grids(spec)
    out = []
    with NavEnv(spec, SimConfig(camera=cam, render_camera=False)) as env:
        for j in range(n):
            pose = _sample_pose(rng, grids)
            lo, hi = (4, 7) if ood else added
            k = int(rng.integers(lo, hi + 1)) if hi > 0 else 0
            objs = _place_obstacles(
                spec, grids, pose, rng, k, ood=ood, hfov_deg=cam.hfov_deg, kinds=kinds
            )
            env.reset(seed=0, options={"obstacles": objs, "start": pose})
            lighting = _lighting(rng, ood)
            env.camera.lighting = lighting
            frame = env.render_stereo(pose) if stereo else env.render(pose)
            meta = {
                "world": {
                    "generator": spec.generator.name,
                    "seed": spec.generator.seed,
                    "params": spec.generator.params,
                },
                "pose": [pose.x, pose.y, pose.theta],
                "added_obstacles": [o.to_dict() for o in objs],
                "lighting": lighting.to_dict(),
                "n_world_obstacles": len(spec.obstacles),
                "image": j,
            }
            out.append((frame, meta))
    return out


def render_world(
    cfg: SegDataConfig, split: str, k: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]]:
    """Render the images of world ``k`` of ``split``.

    Returns ``images_per_world`` tuples ``(rgb (H, W, 3) uint8, labels (H, W) uint8,
    instances (H, W) int32, meta)`` at the render size; ``meta`` is JSON-serialisable.
    """
    spec = _world_for(cfg, split, k)
    cam = CameraConfig(width=cfg.render_width, height=cfg.render_height)
    views = render_scenes(
        spec,
        cam,
        cfg.images_per_world,
        _rng(cfg, split, k, 2),
        ood=split == "ood",
        added=(0, cfg.max_added_obstacles),
    )
    return [(f.rgb, f.labels, f.instances, meta) for f, meta in views]


def _png(path: Path, img: np.ndarray) -> str:
    import cv2

    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:  # pragma: no cover - cv2 encodes any uint8/uint16 array
        raise UsageError(f"{path}: could not encode PNG")
    data = buf.tobytes()
    path.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def write_pngs(root: Path, split: str, sid: str, images: dict[str, np.ndarray]) -> dict[str, Any]:
    """Write ``images`` (name -> array, RGB as given: colour images are stored BGR by cv2, so
    pass them flipped) as ``<split>/<sid>_<name>.png``; the record's ``files`` and ``sha256``."""
    files = {key: f"{split}/{sid}_{key}.png" for key in images}
    sha = {key: _png(root / files[key], img) for key, img in images.items()}
    return {"files": files, "sha256": sha}


def _render_and_write(task: tuple[SegDataConfig, str, int, str]) -> list[dict[str, Any]]:
    cfg, split, k, root = task
    records = []
    for rgb, labels, inst, meta in render_world(cfg, split, k):
        sid = f"{k:05d}_{meta['image']}"
        images = {
            "rgb": rgb[:, :, ::-1],
            "label": labels,
            "inst": (inst + 1).astype(np.uint16),
        }
        records.append(
            {"id": f"{split}/{sid}", **write_pngs(Path(root), split, sid, images), **meta}
        )
    return records


@dataclass(frozen=True)
class DatasetKind:
    """What :func:`build` needs to know of one data set: its manifest format, its splits, how
    many samples each holds, the render tasks of a split (one per world, module-level
    ``worker(task)`` returning the records, picklable for the process pool) and the command
    that renders it (for error messages)."""

    format: str
    version: int
    splits: tuple[str, ...]
    count: Any  # (cfg, split) -> int
    tasks: Any  # (cfg, split, root) -> list of tasks
    worker: Any  # task -> list of records
    command: str
    extra: Any = None  # cfg -> dict of extra manifest entries


def _seg_tasks(cfg: SegDataConfig, split: str, root: str) -> list[tuple]:
    n_worlds = math.ceil(int(getattr(cfg, f"n_{split}")) / cfg.images_per_world)
    return [(cfg, split, k, root) for k in range(n_worlds)]


SEG = DatasetKind(
    format=FORMAT,
    version=FORMAT_VERSION,
    splits=SPLITS,
    count=lambda cfg, split: int(getattr(cfg, f"n_{split}")),
    tasks=_seg_tasks,
    worker=_render_and_write,
    command="hetnav data seg",
    extra=lambda cfg: {"classes": {lab.name.lower(): int(lab) for lab in Label}},
)


def build_dataset(
    out: str | Path,
    cfg: SegDataConfig | None = None,
    *,
    splits: Iterable[str] = SPLITS,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Render the segmentation data set into folder ``out`` (see :func:`build`)."""
    return build(
        out, cfg or SegDataConfig(), SEG, splits=splits, workers=workers, progress=progress
    )


def build(
    out: str | Path,
    cfg: Any,
    kind: DatasetKind,
    *,
    splits: Iterable[str] | None = None,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Render data set ``kind`` of config ``cfg`` into folder ``out`` and write its manifest;
    returns the manifest.

    A folder that already holds a manifest of the same configuration with all of the asked
    splits is left as it is (the data set is a cache). ``workers`` processes render worlds in
    parallel; the result is the same, byte for byte, whatever their number.
    """
    from tqdm import tqdm

    root = Path(out)
    splits = tuple(kind.splits if splits is None else splits)
    for s in splits:
        if s not in kind.splits:
            raise UsageError(f"unknown split {s!r} (known: {', '.join(kind.splits)})")
    if root.exists() and not root.is_dir():
        raise UsageError(f"{root}: --out exists and is not a folder")
    manifest_path = root / "manifest.json"
    old: dict[str, Any] | None = None
    if root.is_dir() and any(root.iterdir()):
        if not manifest_path.is_file():
            raise UsageError(f"{root}: folder is not empty and holds no {kind.format} manifest")
        old = read_manifest(root, kind)
        if old["config"] == dataclasses.asdict(cfg) and all(s in old["splits"] for s in splits):
            return old
    try:
        root.mkdir(parents=True, exist_ok=True)
        for s in splits:
            (root / s).mkdir(exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{root}: cannot create the data folder: {exc.strerror}") from None
    keep = (
        {s: v for s, v in old["splits"].items() if s not in splits}
        if old is not None and old["config"] == dataclasses.asdict(cfg)
        else {}
    )
    manifest: dict[str, Any] = {
        "format": kind.format,
        "version": kind.version,
        "config": dataclasses.asdict(cfg),
        **(kind.extra(cfg) if kind.extra else {}),
        "splits": dict(keep),
    }
    for split in splits:
        n = kind.count(cfg, split)
        tasks = kind.tasks(cfg, split, str(root))
        records: list[dict[str, Any]] = []
        bar = tqdm(total=n, desc=f"render {split}", unit="img", disable=not progress)
        if workers > 1 and len(tasks) > 1:
            from hetnav.suite.runner import _worker_init  # SIGINT to this process; die with it

            with ProcessPoolExecutor(
                workers, mp_context=get_context("spawn"), initializer=_worker_init
            ) as pool:
                for recs in pool.map(kind.worker, tasks):
                    records += recs
                    bar.update(len(recs))
        else:
            for t in tasks:
                recs = kind.worker(t)
                records += recs
                bar.update(len(recs))
        bar.close()
        for r in records[n:]:  # the last world may render more images than asked for
            for f in r["files"].values():
                (root / f).unlink(missing_ok=True)
        manifest["splits"][split] = records[:n]
    text = json.dumps(manifest, indent=1, sort_keys=True) + "\n"
    tmp = manifest_path.with_name(".manifest.json.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(manifest_path)
    return manifest


def ensure_splits(
    root: str | Path,
    kind: DatasetKind,
    config_cls: type,
    splits: tuple[str, ...],
    *,
    progress: bool,
) -> None:
    """Render those of ``splits`` that the data set in ``root`` lacks, with its own config
    (the default one for a new folder)."""
    root = Path(root)
    have = read_manifest(root, kind)["splits"] if (root / "manifest.json").is_file() else {}
    if set(splits) <= set(have):
        return
    cfg = config_cls(**read_manifest(root, kind)["config"]) if have else config_cls()
    print(f"{root}: rendering the {' and '.join(splits)} splits first")
    build(root, cfg, kind, splits=splits, workers=default_workers(), progress=progress)


# -- reading ---------------------------------------------------------------------------------
def read_manifest(root: str | Path, kind: DatasetKind = SEG) -> dict[str, Any]:
    """The manifest of the data set in ``root``; :class:`UsageError` names a bad file."""
    path = Path(root) / "manifest.json"
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{path}: no data set here (run: {kind.command} --out {root})") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a readable manifest: {exc}") from None
    if not isinstance(m, dict) or m.get("format") != kind.format:
        raise UsageError(f"{path}: not a {kind.format} manifest")
    if m.get("version") != kind.version:
        raise UsageError(f"{path}: manifest version {m.get('version')}, expected {kind.version}")
    return m


def read_png(
    root: str | Path, rec: dict[str, Any], key: str, flag: int, verify: bool
) -> np.ndarray:
    """Image ``key`` of manifest record ``rec``, checked against its SHA-256 with ``verify``;
    :class:`UsageError` names a missing, altered or unreadable file."""
    import cv2

    try:  # a manifest names files inside its own folder, never elsewhere
        path = resolve_inside(rec["files"][key], root)
    except (PathEscape, TypeError) as exc:
        raise UsageError(f"{Path(root) / 'manifest.json'}: {rec.get('id')}: {key}: {exc}") from None
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read: {exc.strerror}") from None
    if verify and hashlib.sha256(data).hexdigest() != rec["sha256"][key]:
        raise UsageError(f"{path}: SHA-256 differs from the manifest (file altered)")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    if img is None:
        raise UsageError(f"{path}: not a readable PNG")
    return img


def manifest_hash(root: str | Path) -> str:
    """SHA-256 of the manifest file, which records the SHA-256 of every image."""
    path = Path(root) / "manifest.json"
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read: {exc.strerror}") from None


def centre_crop(a: np.ndarray, height: int, width: int) -> np.ndarray:
    """Centre crop ``height x width`` of an image ``a (H, W)`` or ``(H, W, C)``.

    With the renderer's intrinsics a centred crop of a 512x288 render is exactly the image
    of the robot's 512x256 camera (same focal length, principal point 16 rows up).
    """
    h, w = a.shape[:2]
    if height > h or width > w:
        raise ValueError(f"crop {width}x{height} is larger than the image {w}x{h}")
    r0, c0 = (h - height) // 2, (w - width) // 2
    return a[r0 : r0 + height, c0 : c0 + width]


def load_split(
    root: str | Path,
    split: str,
    *,
    crop: bool = True,
    limit: int | None = None,
    verify: bool = True,
    progress: bool = False,
) -> SegSplit:
    """Read ``split`` of the data set in ``root``.

    ``crop=True`` centre-crops to the input size of the manifest's config (512x256 by
    default); ``crop=False`` keeps the render size (training crops its own). ``verify``
    checks each file's SHA-256 against the manifest. Missing or altered files raise
    :class:`~hetnav.errors.UsageError` naming the file.
    """
    import cv2
    from tqdm import tqdm

    m = read_manifest(root)
    if split not in m["splits"]:
        raise UsageError(f"{Path(root) / 'manifest.json'}: has no split {split!r}")
    recs = m["splits"][split][:limit]
    cfg = m["config"]
    if crop:
        H, W = cfg["input_height"], cfg["input_width"]
    else:
        H, W = cfg["render_height"], cfg["render_width"]
    n = len(recs)
    rgb = np.empty((n, H, W, 3), np.uint8)
    labels = np.empty((n, H, W), np.uint8)
    inst = np.empty((n, H, W), np.int32)
    for i, r in enumerate(tqdm(recs, desc=f"load {split}", disable=not progress)):
        arrays = {
            key: read_png(root, r, key, flag, verify)
            for key, flag in (
                ("rgb", cv2.IMREAD_COLOR),
                ("label", cv2.IMREAD_GRAYSCALE),
                ("inst", cv2.IMREAD_UNCHANGED),
            )
        }
        if crop:
            arrays = {k: centre_crop(v, H, W) for k, v in arrays.items()}
        rgb[i] = arrays["rgb"][:, :, ::-1]
        labels[i] = arrays["label"]
        inst[i] = arrays["inst"].astype(np.int32) - 1
    return SegSplit(rgb, labels, inst, tuple(r["id"] for r in recs))


def default_workers() -> int:
    """Rendering processes by default: the CPUs, at most 2."""
    return max(1, min(2, os.cpu_count() or 1))
