"""Exploration in simulation: drive a tour that covers a world's free space, record scans and
noisy odometry, then build the initial map by SLAM.

The tour follows the world's ground-truth Voronoi roadmap (:mod:`hetnav.planning.voronoi` on
the robot-body band of :func:`hetnav.worldgen.groundtruth.occupancy_grid`): a depth-first walk
from the start that goes down every roadmap edge and back (so each edge is driven twice, once
each way, and every junction is revisited: SLAM sees its loops), then the way home. The
driver is a pure-pursuit controller that steers by the simulator's true pose: it collects
data and is not under test. SLAM only ever sees the scans and the wheel odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hetnav.config import PlannerConfig, SimConfig, SlamConfig
from hetnav.errors import SimulationError
from hetnav.mapping.logs import ScanLog
from hetnav.mapping.slam import SlamResult, run_slam
from hetnav.types import Pose2D
from hetnav.worldgen.spec import WorldSpec

__all__ = [
    "Exploration",
    "coverage_tour",
    "drive_tour",
    "explore_and_map",
    "lidar_band",
    "split_at_cusps",
]

#: tour planning resolution [m/cell]
TOUR_RESOLUTION_M = 0.05


def coverage_tour(spec: WorldSpec, config: PlannerConfig | None = None) -> np.ndarray:
    """``(K, 2)`` world points [m] of a tour from the world's start along every edge of its
    ground-truth Voronoi roadmap (there and back, depth first) and home again."""
    from hetnav.planning.voronoi import build_roadmap
    from hetnav.worldgen.groundtruth import occupancy_grid

    cfg = config if config is not None else PlannerConfig(robot_radius_m=0.30)
    grid = occupancy_grid(spec, TOUR_RESOLUTION_M, (0.0, 0.6))
    vr = build_roadmap(grid, cfg)
    rm = vr.roadmap
    nodes = np.asarray(rm.nodes, dtype=np.float64)
    start = np.array([spec.start.x, spec.start.y])
    if len(nodes) == 0:
        raise SimulationError(f"{spec.name}: the free space has no roadmap to explore")
    adj: dict[int, list[tuple[int, int]]] = {i: [] for i in range(len(nodes))}
    for e, (a, b) in enumerate(np.asarray(rm.edges, dtype=np.int64)):
        if vr.pinched[e]:
            continue
        adj[int(a)].append((e, int(b)))
        adj[int(b)].append((e, int(a)))
    first = int(np.argmin(np.linalg.norm(nodes - start, axis=1)))
    pts: list[np.ndarray] = [vr.plan(start, nodes[first]).path.points]
    used = np.zeros(len(rm.edges), dtype=bool)

    def edge_points(e: int, frm: int) -> np.ndarray:
        p = np.asarray(rm.edge_points[e], dtype=np.float64)
        if np.linalg.norm(p[0] - nodes[frm]) > np.linalg.norm(p[-1] - nodes[frm]):
            p = p[::-1]
        return p

    # iterative depth-first walk over edges: down each unused edge, back when done
    stack: list[tuple[int, int | None]] = [(first, None)]
    while stack:
        node, via = stack[-1]
        nxt = next(((e, n) for e, n in adj[node] if not used[e]), None)
        if nxt is None:
            stack.pop()
            if via is not None:  # back along the edge we came by
                pts.append(edge_points(via, node))
            continue
        e, n = nxt
        used[e] = True
        pts.append(edge_points(e, node))
        stack.append((n, e))
    pts.append(vr.plan(nodes[first], start).path.points)
    tour = np.concatenate(pts, axis=0)
    keep = np.ones(len(tour), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(tour, axis=0), axis=1) > 1e-9
    return tour[keep]


@dataclass
class Exploration:
    """What a drive recorded: ``log`` (scans, odometry), ``truth (N, 3)`` the true pose at
    each scan, the true ``start`` pose and the LiDAR's pose on the robot ``lidar_pose (3,)``."""

    log: ScanLog
    truth: np.ndarray
    start: Pose2D
    lidar_pose: np.ndarray
    collisions: int


def split_at_cusps(path: np.ndarray, max_turn_rad: float = 1.75) -> list[np.ndarray]:
    """Pieces of ``path (K, 2)`` between the points where it turns back on itself by more
    than ``max_turn_rad`` (where a depth-first walk comes back along an edge)."""
    d = np.diff(path, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    cuts = np.flatnonzero(turn > max_turn_rad) + 1
    pieces = np.split(np.arange(len(path)), cuts)
    out = []
    for i, idx in enumerate(pieces):
        end = idx[-1] + 1 if i + 1 < len(pieces) else idx[-1]
        piece = path[idx[0] : end + 1]
        if len(piece) >= 2:
            out.append(piece)
    return out


def drive_tour(
    spec: WorldSpec,
    tour: np.ndarray,
    *,
    config: SimConfig | None = None,
    seed: int = 0,
    speed_mps: float = 0.4,
    lookahead_m: float = 0.4,
    max_steps: int = 40_000,
    progress: bool = False,
) -> Exploration:
    """Drive ``tour (K, 2)`` in the simulator and record every scan.

    The tour is cut where it turns back on itself; each piece is followed by pure pursuit
    (the target is the first point ahead at least ``lookahead_m`` away), turning in place
    where the heading error exceeds 0.6 rad, until the piece's end is within 8 cm.
    """
    from tqdm import tqdm

    from hetnav.sim import NavEnv

    cfg = config if config is not None else SimConfig(render_camera=False)
    pieces = split_at_cusps(np.asarray(tour, dtype=np.float64))
    stamps, odom, ranges, truth = [], [], [], []
    geometry = None
    collisions = 0
    steps = 0
    with NavEnv(spec, cfg, seed=seed) as env:
        obs, info = env.reset(seed=seed)
        w_max = cfg.robot.w_max
        bar = tqdm(total=len(pieces), desc="explore", unit="leg", disable=not progress)
        for piece in pieces:
            k = 0
            while True:
                scan = obs["scan"]
                if scan is not None:
                    geometry = scan
                    stamps.append(scan.stamp)
                    odom.append(obs["odom"].pose.as_array())
                    ranges.append(scan.ranges)
                    truth.append(info["pose"].as_array())
                pose: Pose2D = info["pose"]
                xy = np.array([pose.x, pose.y])
                dist = np.linalg.norm(piece[k:] - xy, axis=1)
                # the nearest point ahead, within the next 30 points
                k += int(np.argmin(dist[:30]))
                dist = np.linalg.norm(piece[k:] - xy, axis=1)
                if np.linalg.norm(piece[-1] - xy) < 0.08 and len(piece) - k <= 30:
                    break
                far = np.flatnonzero(dist >= lookahead_m)
                target = piece[k + int(far[0])] if far.size else piece[-1]
                d = target - xy
                alpha = math.atan2(d[1], d[0]) - pose.theta
                alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
                if abs(alpha) > 0.6:
                    v, w = 0.0, math.copysign(0.8 * w_max, alpha)
                else:
                    L = max(float(np.hypot(*d)), 0.05)
                    v = speed_mps * math.cos(alpha) * min(1.0, L / lookahead_m + 0.25)
                    w = float(np.clip(2.0 * v * math.sin(alpha) / L, -w_max, w_max))
                obs, _, _, _, info = env.step((v, w))
                steps += 1
                if info["collision"]:
                    collisions += 1
                    if collisions > 200:
                        raise SimulationError(
                            f"{spec.name}: the exploring robot is stuck at {pose}"
                        )
                if steps >= max_steps:
                    raise SimulationError(
                        f"{spec.name}: the tour was not finished in {max_steps} steps"
                    )
            bar.update(1)
        bar.close()
    assert geometry is not None
    log = ScanLog(
        stamps=np.asarray(stamps, dtype=np.float64),
        odometry=np.asarray(odom, dtype=np.float64),
        ranges=np.stack(ranges),
        angle_min=geometry.angle_min,
        angle_increment=geometry.angle_increment,
        range_min=geometry.range_min,
        range_max=geometry.range_max,
        source=spec.name,
    )
    lidar = cfg.lidar
    return Exploration(
        log=log,
        truth=np.asarray(truth, dtype=np.float64),
        start=spec.start,
        lidar_pose=np.array([lidar.x_m, 0.0, 0.0]),
        collisions=collisions,
    )


#: SLAM settings for the simulated robot (10 Hz scans, 360 beams, 12 m): an update every
#: 0.25 m or 0.2 rad; the fine passes use every 2nd beam (180, as many as the Intel
#: scanner has), the coarse ones every 8th
SIM_SLAM = SlamConfig(
    linear_update_m=0.25,
    angular_update_rad=0.2,
    max_range_m=12.0,
    beam_step=2,
    coarse_beam_step=4,
)


def lidar_band(config: SimConfig | None = None) -> tuple[float, float]:
    """The LiDAR's scan plane as a ground-truth height band ``(h, h)`` [m]."""
    h = (config if config is not None else SimConfig()).lidar.height_m
    return (h, h)


def explore_and_map(
    spec: WorldSpec,
    *,
    slam_config: SlamConfig | None = None,
    sim_config: SimConfig | None = None,
    seed: int = 0,
    progress: bool = False,
) -> tuple[Exploration, SlamResult]:
    """Drive the coverage tour of ``spec`` and run SLAM on what was recorded. The SLAM map
    frame is the world frame: the filter starts at the world's (known) start pose."""
    from hetnav.rng import stream

    tour = coverage_tour(spec)
    ex = drive_tour(spec, tour, config=sim_config, seed=seed, progress=progress)
    res = run_slam(
        ex.log,
        slam_config if slam_config is not None else SIM_SLAM,
        rng=stream(seed, "particles"),
        initial_pose=ex.start,
        lidar_pose=ex.lidar_pose,
        progress=progress,
    )
    return ex, res
