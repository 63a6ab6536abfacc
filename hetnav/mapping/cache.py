"""Initial maps for episodes, built once per world and cached by content hash.

A closed-loop episode starts from a map (the paper's Sect. 3.4: SLAM from an exploration
drive). Building it takes 15-30 s per world, so suites reuse it: the map is stored under
``<cache_dir>/<key>.npz`` where ``key`` is the SHA-256 of everything that determines it (the
world's canonical JSON, the simulator, SLAM and exploration settings, the mapping seed and
:data:`CACHE_VERSION`). A changed world or setting is a new key; nothing is ever reused
across a change. Files are written atomically (temporary name, then rename), so a crash or a
concurrent worker never leaves a half-written map; a file that cannot be read is rebuilt.

The default folder is ``$HETNAV_CACHE`` or ``~/.cache/hetnav``, under ``maps/``.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from hetnav.config import CameraConfig, SimConfig, SlamConfig
from hetnav.errors import SimulationError
from hetnav.fileio import atomic_path
from hetnav.types import OccupancyGrid, Pose2D
from hetnav.worldgen.spec import WorldSpec

__all__ = ["CACHE_VERSION", "MapInfo", "default_cache_dir", "initial_map", "map_key"]

#: bump when the exploration drive or SLAM change in a way their settings do not show
CACHE_VERSION = 1
#: the seed of the exploration drive every episode's SLAM map comes from
MAPPING_SEED = 0
#: worlds with more free area than this are not explored (the drive would take many
#: minutes: Willow Garage's 2490 m2); their SLAM map is the ground-truth map, and says so
MAX_EXPLORE_AREA_M2 = 600.0


@dataclass(frozen=True)
class MapInfo:
    """Where an episode's map came from.

    source : ``"slam"``, ``"ground_truth"`` or ``"empty"``
    key : the cache key (SLAM maps; ``""`` otherwise)
    cached : whether it was read from the cache rather than built now
    build_s : wall time to build it (0 when read from the cache)
    path : the cache file ('' for maps that are not cached)
    note : why the source differs from the one asked for ('' when it does not)
    """

    source: str
    key: str = ""
    cached: bool = False
    build_s: float = 0.0
    path: str = ""
    note: str = ""


def default_cache_dir() -> Path:
    env = os.environ.get("HETNAV_CACHE")
    base = Path(env) if env else Path.home() / ".cache" / "hetnav"
    return base / "maps"


def map_key(spec: WorldSpec, sim: SimConfig, slam: SlamConfig, seed: int = MAPPING_SEED) -> str:
    """The SHA-256 of what determines a world's SLAM map (the camera does not: the drive
    renders no images, so every camera size shares one map)."""
    drive = replace(sim, camera=CameraConfig(), render_camera=False, render_stereo=False)
    payload = json.dumps(
        {
            "version": CACHE_VERSION,
            "world": spec.to_json(),
            "sim": asdict(drive),
            "slam": asdict(slam),
            "seed": seed,
        },
        sort_keys=True,
        default=repr,
    )
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def _read(path: Path) -> OccupancyGrid | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            origin = Pose2D(*(float(v) for v in z["origin"]))
            return OccupancyGrid(
                np.ascontiguousarray(z["log_odds"], dtype=np.float32),
                float(z["resolution"]),
                origin,
            )
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError):
        return None


def _write(path: Path, grid: OccupancyGrid) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            log_odds=grid.log_odds,
            resolution=np.float64(grid.resolution),
            origin=grid.origin.as_array(),
        )


def initial_map(
    spec: WorldSpec,
    source: str = "slam",
    *,
    sim: SimConfig | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = False,
) -> tuple[OccupancyGrid, MapInfo]:
    """The initial map of ``spec``: by SLAM from the exploration drive
    (:func:`hetnav.mapping.explore.explore_and_map`, cached), the ground-truth LiDAR-plane
    map, or an empty (all free) map over the world's extent."""
    import time

    from hetnav.mapping.explore import SIM_SLAM, explore_and_map, lidar_band
    from hetnav.worldgen.groundtruth import occupancy_grid

    sim_cfg = sim if sim is not None else SimConfig(render_camera=False)
    if source == "ground_truth":
        return occupancy_grid(spec, SIM_SLAM.resolution_m, lidar_band(sim_cfg)), MapInfo(source)
    if source == "empty":
        g = occupancy_grid(spec, SIM_SLAM.resolution_m, lidar_band(sim_cfg))
        free = OccupancyGrid.from_occupancy(
            np.zeros(g.log_odds.shape, bool), g.resolution, g.origin
        )
        return free, MapInfo(source)
    if source != "slam":
        raise ValueError(f"map source must be slam, ground_truth or empty, got {source!r}")

    def stand_in(why: str) -> tuple[OccupancyGrid, MapInfo]:
        g = occupancy_grid(spec, SIM_SLAM.resolution_m, lidar_band(sim_cfg))
        return g, MapInfo("ground_truth", note=f"SLAM map replaced by the ground truth: {why}")

    area = float(spec.metrics.get("free_area_m2", 0.0)) if spec.metrics else 0.0
    if area > MAX_EXPLORE_AREA_M2:
        return stand_in(f"{area:.0f} m2 of free space is too large to explore here")
    key = map_key(spec, sim_cfg, SIM_SLAM)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{key}.npz"
    if path.exists():
        grid = _read(path)
        if grid is not None:
            return grid, MapInfo(source, key, True, 0.0, str(path))
    t0 = time.perf_counter()
    try:
        _, res = explore_and_map(spec, sim_config=sim_cfg, seed=MAPPING_SEED, progress=progress)
    except SimulationError as exc:
        return stand_in(f"the exploration drive failed ({exc})")
    build_s = time.perf_counter() - t0
    try:
        _write(path, res.grid)
        where = str(path)
    except OSError:
        where = ""  # an unwritable cache costs time, not correctness
    return res.grid, MapInfo(source, key, False, build_s, where)
