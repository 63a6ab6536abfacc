"""Replanning around newly fused obstacles (the paper's Fig. 10).

Each control cycle the episode hands :meth:`Replanner.update` the path being followed, the
robot's pose and the obstacle footprints fusion reported. The replanner stamps them into its
costmap, then decides:

* an obstacle **blocks** the path when the robot's footprint swept along the rest of the
  path (from the robot's projection on it to the goal) meets the obstacle inflated by the
  robot's radius: some point of the path lies in a cell within the inscribed radius of one
  of the obstacle's cells (the costmap's own test for cost 253, cell centre to cell centre);
* the robot **replans** when a blocking obstacle lies within ``trigger_distance_m`` (2 m, the
  paper's figure) of the robot: grid A* on the updated costmap, cost-aware, from the current
  pose to the path's goal, then line-of-sight shortening that keeps the clearance (up to the
  inflation radius). ``planner="roadmap"`` rebuilds the whole Voronoi roadmap from the
  updated costmap instead (slower; not a local rebuild).

The decision, the path to follow and the reason come back as a :class:`ReplanDecision`, so
an episode can log them.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from hetnav.errors import PlanningError
from hetnav.planning.astar import astar
from hetnav.planning.costmap import Costmap, inscribed_radius_m
from hetnav.planning.segments import path_clearance, shortcut_polyline
from hetnav.types import OccupancyGrid, Path, Pose2D

__all__ = [
    "Blocker",
    "ReplanDecision",
    "Replanner",
    "densify",
    "find_blockers",
    "plan_on_costmap",
    "remaining_path",
]


@dataclass(frozen=True)
class Blocker:
    """An obstacle that blocks the rest of the path.

    key : the footprint's key (``None`` for a static obstacle of the map)
    distance_m : distance from the robot to the obstacle's nearest cell centre [m]
    along_path_m : distance along the path from the robot to where the swept footprint first
        meets the inflated obstacle [m]
    at_xy : (2,) ndarray, that point of the path [m]
    """

    key: Hashable | None
    distance_m: float
    along_path_m: float
    at_xy: np.ndarray


@dataclass(frozen=True)
class ReplanDecision:
    """What :meth:`Replanner.update` decided.

    replan : whether a new path was planned (or tried)
    reason : one line for the episode log
    path : the path to follow now: the new one, or the old one when nothing changed;
        ``None`` when replanning was needed but failed
    blockers : every obstacle blocking the rest of the path, nearest first
    trigger : the blocker that triggered the replan, if any
    planner : ``"grid_astar"``, ``"roadmap"`` or ``""`` (no replan)
    error : the planning failure's message when replanning failed
    """

    replan: bool
    reason: str
    path: Path | None
    blockers: tuple[Blocker, ...] = ()
    trigger: Blocker | None = None
    planner: str = ""
    error: str = ""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary for logs."""
        t = self.trigger
        return {
            "replan": self.replan,
            "reason": self.reason,
            "planner": self.planner,
            "error": self.error,
            "blockers": len(self.blockers),
            "trigger_key": None if t is None else repr(t.key),
            "trigger_distance_m": None if t is None else t.distance_m,
            "path_length_m": None if self.path is None else self.path.length,
        }


# -- geometry helpers -------------------------------------------------------------------------


def remaining_path(points: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """The part of polyline ``points (K, 2)`` from the point nearest ``xy`` to its end."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return pts.copy()
    a = pts[:-1]
    d = pts[1:] - a
    L2 = np.einsum("ij,ij->i", d, d)
    t = np.where(L2 > 0, np.einsum("ij,ij->i", xy - a, d) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    proj = a + d * t[:, None]
    k = int(np.argmin(np.hypot(proj[:, 0] - xy[0], proj[:, 1] - xy[1])))
    return np.concatenate([proj[k : k + 1], pts[k + 1 :]])


def densify(points: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples ``(M, 2)`` along a polyline ``(K, 2)`` at most ``step_m`` apart (vertices
    included) and their arc length ``(M,)`` [m]."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return pts[:1].copy(), np.zeros(min(len(pts), 1))
    seg = pts[1:] - pts[:-1]
    L = np.hypot(seg[:, 0], seg[:, 1])
    n = np.maximum(np.ceil(L / step_m).astype(np.int64), 1)
    which = np.repeat(np.arange(len(L)), n)  # the segment of each sample
    first = np.cumsum(n) - n  # index of each segment's first sample
    t = (np.arange(len(which)) - first[which] + 1) / n[which]  # (0, 1] along its segment
    s0 = np.concatenate([[0.0], np.cumsum(L)[:-1]])
    out = pts[which] + seg[which] * t[:, None]
    return np.concatenate([pts[:1], out]), np.concatenate([[0.0], s0[which] + L[which] * t])


def find_blockers(costmap: Costmap, path_points: np.ndarray, robot_xy: np.ndarray) -> list[Blocker]:
    """Obstacles whose inflation the rest of the path (from the robot on) meets.

    Stamped footprints are found by their cells; a static lethal cell the path comes too
    close to (a path planned on another map) is reported with ``key=None``.

    Parameters
    ----------
    costmap : Costmap
    path_points : (K, 2) ndarray of float, the path [m]
    robot_xy : (2,) the robot's position [m]

    Returns
    -------
    list of Blocker, nearest to the robot first
    """
    grid = costmap.grid
    res = grid.resolution
    xy = np.asarray(robot_xy, dtype=np.float64).reshape(2)
    rest = remaining_path(path_points, xy)
    samples, arc = densify(rest, res * 0.25)
    r_ins = inscribed_radius_m(res, costmap.config)
    blockers: list[Blocker] = []
    keys = costmap.keys()
    cells = [costmap.footprint_cells(k) for k in keys]
    sc = grid.world_to_cell(samples)
    if sum(len(c) for c in cells):
        owner = np.concatenate([np.full(len(c), i) for i, c in enumerate(cells)])
        centres = grid.cell_to_world(np.concatenate(cells))
        # the test of the costmap's cells (cost 253 within r_ins of a lethal cell, centre to
        # centre), applied to the cell each sample lies in: a path through free cells, as
        # the planners make, is never blocked by the footprints it was planned around.
        # Samples in the same cell share the test: each cell once, at its first sample
        lo = sc.min(axis=0)
        flat = (sc[:, 1] - lo[1]) * (int(sc[:, 0].max() - lo[0]) + 1) + (sc[:, 0] - lo[0])
        _, first_j = np.unique(flat, return_index=True)
        # the sample cells within r_ins of each footprint cell (few footprint cells, many
        # sample cells: ask from the footprints' side)
        near = cKDTree(grid.cell_to_world(sc[first_j])).query_ball_point(centres, r_ins + 1e-9)
        counts = np.fromiter((len(h) for h in near), dtype=np.int64, count=len(near))
        first_arc: dict[int, tuple[float, int]] = {}
        if counts.sum():
            hit_j = first_j[np.concatenate([np.asarray(h, dtype=np.int64) for h in near])]
            hit_owner = np.repeat(owner, counts)
            first = np.full(len(cells), len(samples))
            np.minimum.at(first, hit_owner, hit_j)  # each footprint's first sample met
            met = np.flatnonzero(first < len(samples))
            for o in met[np.argsort(first[met], kind="stable")].tolist():  # in path order
                first_arc[o] = (float(arc[first[o]]), int(first[o]))
        for o, (s_along, j) in first_arc.items():
            cc = centres[owner == o]
            dist = float(np.hypot(cc[:, 0] - xy[0], cc[:, 1] - xy[1]).min())
            blockers.append(Blocker(keys[o], dist, s_along, samples[j].copy()))
    # static obstacles: a sample too close to a lethal cell of the map itself
    inb = grid.in_bounds(sc)
    ijc = np.clip(sc, 0, [grid.width - 1, grid.height - 1])
    static_bad = ~inb | (costmap.static_distance_m[ijc[:, 1], ijc[:, 0]] <= r_ins)
    if static_bad.any():
        j = int(np.argmax(static_bad))
        at = samples[j].copy()
        blockers.append(Blocker(None, float(np.hypot(*(at - xy))), float(arc[j]), at))
    blockers.sort(key=lambda b: (b.distance_m, b.along_path_m))
    return blockers


def plan_on_costmap(
    costmap: Costmap,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    *,
    cost_aware: bool = True,
    connectivity: int = 8,
    escape_m: float = 0.0,
) -> tuple[Path, float]:
    """Grid A* on a costmap's free space from ``start_xy`` to ``goal_xy`` [m], shortened by
    line-of-sight shortcuts that keep the clearance (up to the inflation radius).

    ``escape_m > 0``: a start inside the inscribed zone (a footprint stamped around a robot
    already close to an obstacle) plans from the nearest free cell within ``escape_m``, the
    path leading there straight from the start (nav2's planners do the same rather than
    give up); the clearance is that of the planned part.

    Returns
    -------
    path : Path, world points [m]; ``cost`` its length [m]
    clearance_m : its minimum clearance [m]

    Raises
    ------
    OutOfBounds, StartOccupied, GoalOccupied, NoPathFound, PlanningTimeout
    """
    grid: OccupancyGrid = costmap.grid
    s_xy = np.asarray(start_xy, dtype=np.float64).reshape(2)
    g_xy = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    free = costmap.free()
    s = grid.world_to_cell(s_xy)
    g = grid.world_to_cell(g_xy)
    lead: np.ndarray | None = None
    if escape_m > 0 and grid.in_bounds(s) and not free[s[1], s[0]]:
        esc = _nearest_free(free, s, escape_m / grid.resolution)
        if esc is not None:
            lead, s = s_xy, esc
            s_xy = grid.cell_to_world(esc)
    gp = astar(
        free,
        (int(s[0]), int(s[1])),
        (int(g[0]), int(g[1])),
        connectivity=connectivity,
        cell_cost=costmap.cell_cost() if cost_aware else None,
        max_expansions=costmap.config.max_expansions,
    )
    s_cf = grid.world_to_cell_float(s_xy)
    g_cf = grid.world_to_cell_float(g_xy)
    pts = np.concatenate([s_cf[None], gp.cells + 0.5, g_cf[None]])
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
    pts = pts[keep]
    if len(pts) == 1:
        pts = np.concatenate([pts, pts])
    dist = np.asarray(costmap.distance_m)
    pts = pts[shortcut_polyline(free, dist, pts, clearance_cap=costmap.config.inflation_radius_m)]
    _, clearance = path_clearance(free, dist, pts)
    world = np.array([grid.origin.x, grid.origin.y]) + pts * grid.resolution
    if lead is not None:
        world = np.concatenate([lead[None], world])
    return Path(world, float(np.linalg.norm(np.diff(world, axis=0), axis=1).sum())), clearance


def _nearest_free(free: np.ndarray, cell: np.ndarray, radius_cells: float) -> np.ndarray | None:
    """The free cell nearest ``cell`` within ``radius_cells`` (``None`` if there is none)."""
    r = int(math.ceil(radius_cells))
    x0, y0 = max(int(cell[0]) - r, 0), max(int(cell[1]) - r, 0)
    win = free[y0 : int(cell[1]) + r + 1, x0 : int(cell[0]) + r + 1]
    iy, ix = np.nonzero(win)
    if not len(ix):
        return None
    d2 = (ix + x0 - cell[0]) ** 2 + (iy + y0 - cell[1]) ** 2
    k = int(np.argmin(d2))
    if d2[k] > radius_cells * radius_cells:
        return None
    return np.array([ix[k] + x0, iy[k] + y0], dtype=np.int64)


# -- the replanner --------------------------------------------------------------------------


class Replanner:
    """Decides, cycle by cycle, whether new obstacles force a new path, and plans it.

    Parameters
    ----------
    costmap : Costmap
        Updated in place: footprints handed to :meth:`update` are stamped into it.
    planner : {"grid_astar", "roadmap"}
    cost_aware : bool
        Grid A* weighs steps by the inflation cost (``config.cost_weight``).
    escape_m : float
        Grid A* from a start inside the inscribed zone plans from the nearest free cell
        within this distance (:func:`plan_on_costmap`); 0 fails instead.
    """

    def __init__(
        self,
        costmap: Costmap,
        *,
        planner: str = "grid_astar",
        cost_aware: bool = True,
        escape_m: float = 0.0,
    ) -> None:
        if planner not in ("grid_astar", "roadmap"):
            raise ValueError(f"planner must be 'grid_astar' or 'roadmap', got {planner!r}")
        self.costmap = costmap
        self.planner = planner
        self.cost_aware = cost_aware
        self.escape_m = float(escape_m)
        self._clear: tuple[Path, int] | None = None  # (path, costmap version) found clear

    @property
    def trigger_distance_m(self) -> float:
        return self.costmap.config.trigger_distance_m

    def update(
        self,
        path: Path,
        pose: Pose2D,
        footprints: Mapping[Hashable, np.ndarray] | None = None,
        *,
        cleared: tuple[Hashable, ...] = (),
    ) -> ReplanDecision:
        """Stamp ``footprints`` (key -> polygon vertices ``(N, 2)`` [m]; a key stamped again
        replaces its old footprint), clear the keys in ``cleared``, then decide and replan.

        The goal is the path's last point. ``path`` is not modified.
        """
        cm = self.costmap
        for key in cleared:
            cm.clear(key)
        for key, poly in (footprints or {}).items():
            cm.stamp_polygon(key, np.asarray(poly, dtype=np.float64).reshape(-1, 2))
        xy = np.array([pose.x, pose.y])
        # a path found clear stays clear while neither it nor the costmap changes (the rest
        # of it only shrinks as the robot moves on)
        if self._clear is not None and self._clear[0] is path and self._clear[1] == cm.version:
            return ReplanDecision(False, "path clear", path)
        blockers = tuple(find_blockers(cm, path.points, xy))
        if not blockers:
            self._clear = (path, cm.version)
            return ReplanDecision(False, "path clear", path)
        self._clear = None
        near = [b for b in blockers if b.distance_m <= self.trigger_distance_m]
        if not near:
            b = blockers[0]
            return ReplanDecision(
                False,
                f"obstacle {b.key!r} blocks the path {b.along_path_m:.2f} m ahead but is "
                f"{b.distance_m:.2f} m away (> {self.trigger_distance_m:g} m): not yet",
                path,
                blockers,
            )
        trig = near[0]
        why = (
            f"obstacle {trig.key!r} at {trig.distance_m:.2f} m (<= "
            f"{self.trigger_distance_m:g} m) blocks the path {trig.along_path_m:.2f} m ahead"
        )
        goal = path.points[-1]
        try:
            if self.planner == "roadmap":
                from hetnav.planning.voronoi import build_roadmap

                res = build_roadmap(cm).plan(xy, goal)
                new_path, used = res.path, res.planner
            else:
                new_path, _ = plan_on_costmap(
                    cm, xy, goal, cost_aware=self.cost_aware, escape_m=self.escape_m
                )
                used = "grid_astar"
        except PlanningError as exc:
            return ReplanDecision(
                True, why + "; replanning failed", None, blockers, trig, self.planner, str(exc)
            )
        return ReplanDecision(True, why + "; replanned", new_path, blockers, trig, used)
