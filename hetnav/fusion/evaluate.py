"""Fusion against ground truth at the paper's distances (``hetnav eval fusion``).

Obstacles of every kind stand straight ahead of the robot, their near surface at the paper's
distances (1, 1.5, 2, 2.5, 3, 3.2, 4, 4.2 m) and beyond to 6 m, in several worlds. For each
depth source (ground truth, the calibrated noise model, the trained Monodepth when its
weights exist) and each placement, a few frames are fused with the robot standing still, and
three estimates of the obstacle's near surface at the scan plane are compared with the exact
one from the world's geometry:

* camera-only: the filtered camera cloud (its points in the ROI about the plane);
* LiDAR-only: the same tracker fed scans alone;
* fused: the fused tracks on the obstacle (their ``plane_points``: the scan points they
  claimed, and their corrected cloud's points in the ROI on the beams that did not return).

Each estimate is the nearest range of a virtual scan of those points
(:func:`hetnav.fusion.fuser.virtual_scan`) on the beams that fall on the obstacle's
cross-section, and the truth it is compared with is the exact, noise-free range of the
nearest of those beams. A part that no beam samples (a table's near leg between two beams
6 m away; ``gt_surface_m`` keeps the exact nearest point) is left out of all three alike:
what a camera shows there can be neither confirmed nor corrected by the LiDAR.

The fused cloud is also compared with the ground-truth cloud (mean symmetric Chamfer
distance, :func:`chamfer_m`): the obstacle's pixels back-projected with ground-truth depth
and gridded on the same 4 cm grid (:func:`ground_truth_cloud`), everything the camera truly
sees of it. The radius filter is left out of that reference on purpose: it is there to
remove an estimated depth's outliers, and on exact depth it removes real structure instead,
a thin part seen from afar (a 4 cm table leg at 3 m is one column of cells with fewer than
16 neighbours), so a fused cloud that kept the leg was charged its distance to the table
top. The figure against the filtered reference (the same pipeline on ground-truth depth,
the definition until 2026-12-24) is reported beside it, ``chamfer_vs_filtered_gt_mean_m``.

The headline range figures are over the placements the scan resolves: every part of the
obstacle's cross-section at the plane spans two beam spacings or more (:func:`parts_resolved`:
a box always, a person's 14 cm legs to about 4 m, a chair's 6 cm column to 1.7 m, a table's
4 cm legs to 1.1 m). Thin parts, which one-degree beams sample now and then or miss, are
reported on their own: there the camera sees parts no beam confirms or corrects.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from hetnav.bench.common import BenchResult, Row
from hetnav.config import FusionConfig, SimConfig
from hetnav.fusion.fuser import HeterogeneousFusion, virtual_scan
from hetnav.fusion.measurements import StaticMapFilter, camera_objects
from hetnav.perception.depth_noise import DepthNoiseModel
from hetnav.types import Pose2D
from hetnav.values import finite_mean
from hetnav.worldgen.groundtruth import occupancy_grid
from hetnav.worldgen.obstacles import obstacle_primitives
from hetnav.worldgen.spec import Obstacle, WorldSpec

__all__ = ["DISTANCES_M", "add_arguments", "chamfer_m", "evaluate", "ground_truth_cloud", "run"]

#: the paper's Fig. 8 distances, then on to 6 m
DISTANCES_M = (1.0, 1.5, 2.0, 2.5, 3.0, 3.2, 4.0, 4.2, 5.0, 6.0)
#: footprint length, width, height, z_min of each kind as placed
KIND_DIMS = {
    "person": (0.30, 0.50, 1.70, 0.0),
    "chair": (0.62, 0.62, 0.95, 0.0),
    "table": (1.00, 0.70, 0.74, 0.0),
    "box": (0.50, 0.50, 0.60, 0.0),
    "low": (0.60, 0.60, 0.15, 0.0),
    "overhang": (0.40, 1.00, 0.10, 0.45),
    "slab": (0.50, 0.80, 0.20, 0.80),
}
SOURCES = ("ground_truth", "noise_model", "trained")
FRAMES = 3


def chamfer_m(a: np.ndarray, b: np.ndarray) -> float:
    """Mean symmetric Chamfer distance [m]: the mean of the two directed mean nearest-point
    distances between clouds ``a (N, 3)`` and ``b (M, 3)``."""
    if not len(a) or not len(b):
        return math.nan
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return float(0.5 * (da.mean() + db.mean()))


def ground_truth_cloud(frame, mask: np.ndarray, grid_m: float) -> np.ndarray:
    """``(M, 3)`` world cloud of the pixels ``mask (H, W) bool`` of camera ``frame`` at its
    ground-truth depth, gridded at ``grid_m``
    (:func:`~hetnav.perception.pointcloud.voxel_downsample`) and not radius-filtered: the
    reference of the Chamfer figures (module docstring)."""
    from hetnav.geometry import back_project, transform_points
    from hetnav.perception.pointcloud import voxel_downsample

    depth = np.asarray(frame.depth)
    v, u = np.nonzero(np.asarray(mask) & (depth > 0) & np.isfinite(depth))
    if not len(v):
        return np.zeros((0, 3))
    cam = back_project(np.stack([u, v], axis=-1), depth[v, u], frame.intrinsics)
    return voxel_downsample(transform_points(frame.T_world_camera, cam), grid_m)


def beam_hits(cut, origin: np.ndarray, heading: float, lidar) -> np.ndarray:
    """Exact noise-free ranges [m] of the LiDAR's beams on the obstacle's cross-section
    ``cut`` (``inf`` where a beam misses it): what "the near surface at the scan plane" can
    mean for a sensor that samples it beam by beam."""
    ang = lidar.angle_min + lidar.angle_increment * np.arange(lidar.beams) + heading
    return cut.ray_distance(origin, ang)


def parts_resolved(cut, origin: np.ndarray, lidar, beams: int = 2) -> bool:
    """Whether every part of the cross-section ``cut`` spans at least ``beams`` beam spacings
    as seen from ``origin``: the scan can then resolve each one (a 4 cm table leg 2 m away
    spans 1.1 degrees, between two 1-degree beams or on one)."""
    if not len(cut):
        return False
    dx, dy = cut.cx - origin[0], cut.cy - origin[1]
    rho = np.maximum(np.hypot(dx, dy), 1e-9)
    phi = np.arctan2(dy, dx)
    # half the part's width across the line of sight: a disc's radius, a box's projection
    half = np.where(
        cut.kind == 0,
        cut.hx * np.abs(np.sin(phi - cut.yaw)) + cut.hy * np.abs(np.cos(phi - cut.yaw)),
        cut.hx,
    )
    return bool((2.0 * np.arctan(half / rho) >= beams * lidar.angle_increment).all())


def _near(points: np.ndarray, origin: np.ndarray, heading: float, lidar, on: np.ndarray) -> float:
    """The nearest range an estimate's ``points`` show on the beams ``on`` ((B,) bool: those
    that fall on the obstacle's cross-section), NaN if it shows none there."""
    if points is None or not len(points):
        return math.nan
    beams, _, r = virtual_scan(points, origin, heading, lidar)
    r = r[on[beams]] if len(r) else r
    return float(r.min()) if len(r) else math.nan


def _points_on(tracks, cut, in_plane: bool, tol_m: float = 0.3) -> np.ndarray | None:
    """The scan-plane points of the tracks within ``tol_m`` of the obstacle's cross-section."""
    if not in_plane:
        return None
    parts = [
        t.plane_points
        for t in tracks
        if len(t.plane_points) and float(cut.signed_distance(t.xy[None])[0]) < tol_m
    ]
    return np.concatenate(parts) if parts else None


@dataclass(frozen=True)
class Placement:
    """One obstacle in front of the robot at a world's start pose.

    ``distance_m``: from the LiDAR to the obstacle's near face along the robot's heading;
    ``lateral_m``: its centre's offset to the left; ``size``: ``(length, width, height,
    z_min)`` [m] (None: the kind's :data:`KIND_DIMS`); ``texture_seed``: a drawn two-colour
    texture (None: the library's colour). ``hetnav eval placement`` runs one
    (:meth:`command`)."""

    world: str
    kind: str
    distance_m: float
    lateral_m: float = 0.0
    yaw: float = 0.0
    size: tuple[float, float, float, float] | None = None
    texture_seed: int | None = None

    @property
    def dims(self) -> tuple[float, float, float, float]:
        return tuple(self.size) if self.size is not None else KIND_DIMS[self.kind]

    def obstacle(self, start: Pose2D) -> Obstacle:
        """The obstacle, placed relative to ``start`` (the robot's pose)."""
        from hetnav.worldgen.spec import TEXTURE_PATTERNS, TextureSpec

        L, W, H, z0 = self.dims
        c, s = math.cos(start.theta), math.sin(start.theta)
        ahead = self.distance_m + L / 2
        ox = start.x + c * ahead - s * self.lateral_m
        oy = start.y + s * ahead + c * self.lateral_m
        if self.texture_seed is None:
            return Obstacle(self.kind, ox, oy, self.yaw, L, W, H, z0)
        g = np.random.default_rng(self.texture_seed)
        a, b = (tuple(float(v) for v in g.uniform(0.05, 0.95, 3)) for _ in range(2))
        tex = TextureSpec(
            pattern=TEXTURE_PATTERNS[int(g.integers(len(TEXTURE_PATTERNS)))],
            color_a=a,
            color_b=b,
            scale_m=float(g.uniform(0.05, 0.5)),
            seed=self.texture_seed,
        )
        return Obstacle(self.kind, ox, oy, self.yaw, L, W, H, z0, a, tex)

    def command(self, source: str, *, segmentation: str = "ground_truth", seed: int = 0) -> str:
        """The ``hetnav`` command that runs this placement alone and prints its figures."""
        parts = [
            "hetnav eval placement",
            f"--world {self.world}",
            f"--kind {self.kind}",
            f"--distance {self.distance_m!r}",
            f"--lateral {self.lateral_m!r}",
            f"--yaw {self.yaw!r}",
        ]
        if self.size is not None:
            parts.append("--size " + ",".join(repr(float(v)) for v in self.size))
        if self.texture_seed is not None:
            parts.append(f"--texture-seed {self.texture_seed}")
        parts += [f"--source {source}", f"--segmentation {segmentation}", f"--seed {seed}"]
        return " ".join(parts)


#: the evaluation's worlds: two canonical corridors and an empty 14 m x 9 m hall
WORLDS = ("corridor-7", "corridor-3", "hall-5")


def world_by_name(name: str, worlds_dir: Path | None = None) -> WorldSpec:
    """One of :data:`WORLDS` (the hall is generated; the corridors are canonical files, from
    ``worlds_dir``, by default :func:`hetnav.worldgen.canonical.worlds_dir`)."""
    from hetnav.errors import UsageError
    from hetnav.worldgen import generate

    if name == "hall-5":
        return generate("hall", 5, width_m=14.0, height_m=9.0, fill=0.0)
    if name not in WORLDS:
        raise UsageError(f"--world: unknown world {name!r} (known: {', '.join(WORLDS)})")
    from hetnav.worldgen.canonical import worlds_folder

    p = worlds_folder(worlds_dir) / f"{name}.json"
    if not p.exists():
        raise UsageError(f"{p}: no such world file (--worlds names the folder)")
    return WorldSpec.load(p)


def _worlds(worlds_dir: Path) -> list[WorldSpec]:
    names = [n for n in WORLDS if n == "hall-5" or (worlds_dir / f"{n}.json").exists()]
    return [world_by_name(n, worlds_dir) for n in names]


def _depth_source(name: str):
    """``(depth_fn(frame, rng) -> depth, sigma_fn(range) -> m)`` or None if unavailable."""
    if name == "ground_truth":
        return (lambda fr, rng: fr.depth), (lambda r: 0.02)
    if name == "noise_model":
        m = DepthNoiseModel.load()  # calibrated to the shipped Monodepth
        return (lambda fr, rng: m.apply(fr.depth, fr.instances, rng)), m.sigma_m
    try:  # the trained Monodepth (perception issue); absent until it ships
        from hetnav.perception.depth import load_default_depth_model  # type: ignore
    except ImportError:
        return None
    model = load_default_depth_model()
    return (lambda fr, rng: model.predict(fr.rgb)), model.sigma_m


def evaluate(
    *,
    worlds_dir: Path | None = None,
    sources: tuple[str, ...] = SOURCES,
    frames: int = FRAMES,
    seed: int = 0,
    kinds: tuple[str, ...] = tuple(KIND_DIMS),
    distances: tuple[float, ...] = DISTANCES_M,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the placements; returns per-source figures (``None`` for an unavailable source)
    plus ``samples`` (one dict per placement and source) and ``notes``."""
    from tqdm import tqdm

    from hetnav.sim import NavEnv

    fcfg = FusionConfig()
    from hetnav.worldgen.canonical import worlds_folder

    worlds = _worlds(worlds_folder(worlds_dir))
    rng_place = np.random.default_rng(seed)
    placements = [
        Placement(
            w.name,
            k,
            d,
            float(rng_place.uniform(-0.15, 0.15)),
            float(rng_place.uniform(-math.pi, math.pi)),
        )
        for w in worlds
        for k in kinds
        for d in distances
    ]
    samples: list[dict[str, Any]] = []
    notes: list[str] = []
    result: dict[str, Any] = {}
    by_name = {w.name: w for w in worlds}
    statics = {
        w.name: StaticMapFilter(
            occupancy_grid(w, 0.05, (0.30, 0.30)),
            fcfg.static_tolerance_m,
            fcfg.static_tolerance_per_m,
        )
        for w in worlds
    }
    for source in sources:
        ds = _depth_source(source)
        if ds is None:
            notes.append(f"{source}: no trained depth model is installed yet; skipped")
            result[source] = None
            continue
        depth_fn, sigma_fn = ds
        rng = np.random.default_rng([seed, SOURCES.index(source)])
        bar = tqdm(placements, desc=f"fusion eval ({source})", disable=not progress, leave=False)
        for pl in bar:
            spec = by_name[pl.world]
            samples.append(
                run_placement(
                    NavEnv,
                    spec,
                    pl,
                    source,
                    depth_fn,
                    sigma_fn,
                    fcfg,
                    statics[pl.world],
                    frames,
                    rng,
                )
            )
        result[source] = _summarise([s for s in samples if s["source"] == source])
    result["samples"] = samples
    result["notes"] = notes
    return result


def run_placement(
    NavEnv, spec, pl, source, depth_fn, sigma_fn, fcfg, static, frames, rng, segmenter=None
) -> dict[str, Any]:
    """Fuse ``frames`` frames of one placement with the robot standing at ``spec.start``:
    the fused tracker (scans and camera objects), a LiDAR-only and a camera-only one; the
    obstacle's pixels are the ground truth's or, with ``segmenter``, the net's obstacle
    instances (all of them, as in closed loop). Returns one sample (module docstring)."""
    from hetnav.perception.segmentation import obstacle_instances

    start = spec.start
    c, s = math.cos(start.theta), math.sin(start.theta)
    ob = pl.obstacle(start)
    with NavEnv(spec, SimConfig()) as env:
        env.reset(seed=int(rng.integers(2**31)), options={"obstacles": [ob], "start": start})
        index = len(spec.obstacles)
        lidar = env.config.lidar
        fused = HeterogeneousFusion(fcfg, lidar, sigma_fn, static, plane_points=True)
        lidar_only = HeterogeneousFusion(fcfg, lidar, sigma_fn, static, plane_points=True)
        camera_only = HeterogeneousFusion(fcfg, lidar, sigma_fn, static)
        t_frame = []
        for k in range(frames):
            fr = env.render()
            scan = env.scan()
            depth = depth_fn(fr, rng)
            gt_inst = np.where(fr.instances == index, index, -1)
            if segmenter is None:
                inst = gt_inst
            else:
                inst = np.full(gt_inst.shape, -1, dtype=np.int32)
                for j, o in enumerate(obstacle_instances(segmenter(fr.rgb).labels)):
                    inst[o.mask] = j
            t1 = time.perf_counter()
            objs = camera_objects(
                depth, inst, fr.intrinsics, fr.T_world_camera, env.pose, lidar.T_base_lidar, fcfg
            )
            out = fused.update(0.2 * k, env.pose, scan, objs)
            t_frame.append(time.perf_counter() - t1)
            lo = lidar_only.update(0.2 * k, env.pose, scan, None)
            co = camera_only.update(0.2 * k, env.pose, None, objs)
        gt_objs = camera_objects(
            fr.depth, gt_inst, fr.intrinsics, fr.T_world_camera, env.pose, lidar.T_base_lidar, fcfg
        )
        gt_cloud = ground_truth_cloud(fr, gt_inst >= 0, fcfg.grid_m)
        pose: Pose2D = env.pose
    origin = np.array([pose.x, pose.y]) + lidar.x_m * np.array([c, s])
    prims = obstacle_primitives(ob, index)
    cut = prims.band(lidar.height_m, lidar.height_m)
    body = prims.band(0.0, 10.0)
    in_plane = len(cut) > 0
    hits = beam_hits(cut, origin, pose.theta, lidar) if in_plane else np.full(1, np.inf)
    # the nearest beam's exact range (between beams the surface is sampled by none)
    gt_near = float(hits.min()) if np.isfinite(hits).any() else math.nan
    on = np.isfinite(hits) if in_plane else np.zeros(lidar.beams, dtype=bool)
    gt_surface = float(cut.signed_distance(origin[None])[0]) if in_plane else math.nan
    # the camera object on the obstacle: the ground truth's, or the net's instance that
    # overlaps the obstacle's true pixels most
    cam = objs[0] if objs else None
    if segmenter is not None:
        mask = gt_inst == index
        overlap = [(int(np.count_nonzero(mask & (inst == o.instance))), o) for o in objs]
        overlap = [(n, o) for n, o in overlap if n > 0]
        cam = max(overlap, key=lambda x: x[0])[1] if overlap else None
    cam_near = (
        _near(cam.cloud[cam.roi], origin, pose.theta, lidar, on)
        if cam is not None and cam.roi.any()
        else math.nan
    )
    tid = out.associations.get(cam.instance) if cam is not None else None
    track = next((t for t in out.tracks if t.id == tid), None)
    ctid = co.associations.get(cam.instance) if cam is not None else None
    ctrack = next((t for t in co.tracks if t.id == ctid), None)
    # an obstacle may be several tracks (a table's legs): use every track that lies on it
    fused_pts = _points_on(out.tracks, body, in_plane)
    fused_near = _near(fused_pts, origin, pose.theta, lidar, on)
    lidar_pts = _points_on(lo.tracks, body, in_plane)
    lidar_near = _near(lidar_pts, origin, pose.theta, lidar, on)
    lt = lidar_pts is not None and len(lidar_pts) > 0

    # any track (of any kind) on the obstacle's body, not only at the plane
    def on_body(tracks) -> bool:
        return any(float(body.signed_distance(tr.xy[None])[0]) < 0.3 for tr in tracks)

    gt_filtered = gt_objs[0].cloud if gt_objs else np.zeros((0, 3))
    fused_cloud = track.cloud if track is not None else None
    n_beams = int(np.isfinite(hits).sum())
    return {
        "beams_on": n_beams,
        "resolvable": bool(in_plane and n_beams >= 2 and parts_resolved(cut, origin, lidar)),
        "source": source,
        "world": pl.world,
        "kind": pl.kind,
        "distance_m": pl.distance_m,
        "in_plane": in_plane,
        "gt_near_m": gt_near,
        "gt_surface_m": gt_surface,
        "camera_err_m": abs(cam_near - gt_near),
        "lidar_err_m": abs(lidar_near - gt_near),
        "fused_err_m": abs(fused_near - gt_near),
        "camera_detected": cam is not None,
        "lidar_detected": bool(lt),
        "fused_lidar_support": bool(track is not None and track.lidar),
        "fused_camera_only": bool(track is not None and track.camera_only),
        "fused_detected": bool(track is not None or on_body(out.tracks)),
        "lidar_track_on_body": on_body(lo.tracks),
        # the fused track's estimate and covariance equal the camera-only tracker's
        "fused_equals_camera_only": bool(
            track is not None
            and ctrack is not None
            and np.array_equal(track.xy, ctrack.xy)
            and np.array_equal(track.cov, ctrack.cov)
        ),
        "fused_sigma_m": track.sigma_m if track is not None else math.nan,
        "camera_only_sigma_m": ctrack.sigma_m if ctrack is not None else math.nan,
        "chamfer_fused_m": chamfer_m(fused_cloud, gt_cloud)
        if fused_cloud is not None
        else math.nan,
        "chamfer_camera_m": chamfer_m(cam.cloud, gt_cloud) if cam is not None else math.nan,
        "chamfer_fused_filtered_gt_m": chamfer_m(fused_cloud, gt_filtered)
        if fused_cloud is not None
        else math.nan,
        "frame_ms": 1e3 * float(np.mean(t_frame)),
        "fused_cloud": fused_cloud,
        "gt_cloud": gt_cloud,
    }


def _bins(samples: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for d in sorted({s["distance_m"] for s in samples}):
        at = [s for s in samples if s["distance_m"] == d]
        out.append(
            {
                "distance_m": d,
                "camera_err_m": finite_mean(s["camera_err_m"] for s in at),
                "lidar_err_m": finite_mean(s["lidar_err_m"] for s in at),
                "fused_err_m": finite_mean(s["fused_err_m"] for s in at),
                "n": len(at),
                "fused_n": int(sum(np.isfinite(s["fused_err_m"]) for s in at)),
            }
        )
    return out


def _summarise(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Headline figures over the placements the scan resolves (:func:`parts_resolved`);
    the thin ones (a chair's column, table legs beyond a metre or two) are reported beside
    them."""
    solid = [s for s in samples if s["resolvable"]]
    thin = [s for s in samples if s["in_plane"] and not s["resolvable"]]
    bins = _bins(solid)
    beyond = [s for s in solid if s["distance_m"] > 3.0]
    cam_b = finite_mean(s["camera_err_m"] for s in beyond)
    fus_b = finite_mean(s["fused_err_m"] for s in beyond)
    supported = [s for s in samples if s["fused_lidar_support"]]
    return {
        "fused_range_error_max_m": max(
            (b["fused_err_m"] for b in bins if np.isfinite(b["fused_err_m"])), default=math.nan
        ),
        "camera_to_fused_error_ratio_beyond_3m": cam_b / fus_b if fus_b > 0 else math.nan,
        "chamfer_mean_m": finite_mean(s["chamfer_fused_m"] for s in supported),
        "chamfer_vs_filtered_gt_mean_m": finite_mean(
            s["chamfer_fused_filtered_gt_m"] for s in supported
        ),
        "chamfer_all_mean_m": finite_mean(s["chamfer_fused_m"] for s in samples),
        "chamfer_camera_mean_m": finite_mean(s["chamfer_camera_m"] for s in samples),
        "frame_ms_mean": finite_mean(s["frame_ms"] for s in samples),
        "bins": bins,
        "thin_bins": _bins(thin),
        "placements": len(samples),
        "resolvable_placements": len(solid),
    }


# -- hetnav eval fusion ---------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--worlds", default=None, help="folder of the canonical worlds")
    p.add_argument("--frames", type=int, default=FRAMES, help="frames fused per placement")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--sources",
        default=",".join(SOURCES),
        help=f"comma-separated depth sources ({', '.join(SOURCES)})",
    )
    p.add_argument(
        "--plots",
        default="reports/eval/fusion",
        help="folder for the error-vs-distance and point-cloud figures",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> BenchResult:
    from hetnav.errors import UsageError

    sources = tuple(s.strip() for s in args.sources.split(",") if s.strip())
    bad = [s for s in sources if s not in SOURCES]
    if bad:
        raise UsageError(
            f"--sources: unknown depth source {bad[0]!r} (known: {', '.join(SOURCES)})"
        )
    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    rep = evaluate(
        worlds_dir=args.worlds,
        sources=sources,
        frames=args.frames,
        seed=args.seed,
        progress=not args.quiet,
    )
    res = BenchResult("fusion")
    for source in sources:
        r = rep[source]
        if r is None:
            res.figures[source] = None
            continue
        res.rows += [
            Row(
                f"{source}: fused near-surface error, worst distance",
                r["fused_range_error_max_m"],
                "m",
                0.03,
            ),
            Row(
                f"{source}: camera / fused error beyond 3 m",
                r["camera_to_fused_error_ratio_beyond_3m"],
                "x",
                5.0,
                lower_is_better=False,
            ),
            Row(
                f"{source}: Chamfer fused vs ground-truth cloud (LiDAR-supported)",
                r["chamfer_mean_m"],
                "m",
                0.05,
            ),
            Row(
                f"{source}:   the same against the radius-filtered ground truth",
                r["chamfer_vs_filtered_gt_mean_m"],
                "m",
                note="the reference until 2026-12-24 (module docstring)",
            ),
            Row(
                f"{source}: Chamfer fused vs ground truth, every track",
                r["chamfer_all_mean_m"],
                "m",
            ),
            Row(f"{source}: Chamfer camera-only vs ground truth", r["chamfer_camera_mean_m"], "m"),
            Row(
                f"{source}: point cloud + filters + fusion per frame",
                r["frame_ms_mean"],
                "ms",
                10.0,
            ),
        ]
        for label, key in (("", "bins"), (" thin", "thin_bins")):
            for b in r[key]:
                res.rows.append(
                    Row(
                        f"{source}{label} @ {b['distance_m']:g} m: fused error",
                        b["fused_err_m"],
                        "m",
                        note=f"camera {b['camera_err_m']:.3f}, lidar {b['lidar_err_m']:.3f}, "
                        f"fused on {b['fused_n']}/{b['n']}",
                    )
                )
        res.figures[source] = {k: v for k, v in r.items() if k != "frame_ms_mean"}
    res.notes += rep["notes"]
    from hetnav.fusion.figures import plot_clouds, plot_error_vs_distance

    out = Path(args.plots)
    paths = [plot_error_vs_distance(rep, out / "error_vs_distance.png")]
    paths.append(plot_clouds(rep, out / "clouds_person.png"))
    res.notes += [f"figure: {p}" for p in paths if p is not None]
    return res
