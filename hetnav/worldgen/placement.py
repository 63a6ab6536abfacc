"""Obstacles that emerge after mapping, placed on or near a planned path.

An episode's new obstacles are what the map does not know: :func:`place_on_path` puts them
along the path the robot is about to follow (the paper's Sect. 3.4 experiment, Fig. 10), at
arc lengths spread between the start and the goal, their centres within ``lateral_max_m``
of the path, in random orientation and of random size and height from the obstacle library
(:func:`hetnav.worldgen.obstacles.random_dimensions`). Each placement is checked on the
ground truth: the obstacle is in the way (some part of it within the robot's radius of the
path, so that a robot that kept to its plan would touch it or pass under it), touches no wall
or other obstacle, keeps clear of the start and the goal, and leaves a way around it with
every obstacle in the robot's height band present: the path's cells just before it still
connect to those just after it for the robot's footprint grown by ``passage_margin_m`` (a
gap at least ``2 * (radius + margin)`` wide), and the start still connects to the goal.

The margin is the widest the world itself allows, judged where it matters: around each
obstacle, the widest rung of ``(passage_margin_m, 0.15, 0.05, 0)`` with which the world
alone links the path before it to the path after it; from start to goal, the widest with
which the world alone links them (a real building's narrowest door). Where no obstacle in
the way can leave that much (a corridor too narrow for an obstacle within the robot's radius
of its centre line and a 1 m gap beside it), the margin asked steps down a rung after every
``_ATTEMPTS`` attempts, down to ``min_margin_m`` and no further (the episode's floor is its
planners' padding and a cell: a narrower passage, which the world does not have there, no
planner of the stack takes; a kind that fits nowhere with it is left out).
:attr:`Placement.margin_m` gives what each obstacle keeps in the end, and ``notes`` names
each obstacle kept narrower than asked, and why. (Until stop 33 the
margin of the narrowest passage anywhere from start to goal applied everywhere: in
``willow-0``, a start 0.35 m from a wall left every new obstacle, 20 m on in a 1.5 m
corridor, only the planner's own clearance.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from hetnav.types import OccupancyGrid, Pose2D
from hetnav.worldgen.groundtruth import (
    GroundTruthPath,
    band_grid,
    clearance_m,
    connected,
    fits,
    grid_shape,
    shortest_path,
    traversable,
)
from hetnav.worldgen.obstacles import obstacle_primitives, random_dimensions, world_primitives
from hetnav.worldgen.spec import Obstacle, WorldSpec

__all__ = ["Placement", "ground_truth_path", "in_band", "place_on_path", "route_spare"]

#: grid of the placement checks [m/cell]
PLACEMENT_RESOLUTION_M = 0.05
#: free space kept around the start and the goal [m]
KEEP_CLEAR_M = 0.8
_ATTEMPTS = 30
#: length of path on either side of a new obstacle whose cells must stay linked [m]
WINDOW_M = 1.0


@dataclass(frozen=True)
class Placement:
    """What :func:`place_on_path` placed.

    obstacles : the new obstacles, in path order
    arc_m : (K,) where along the path each was aimed [m]
    notes : why fewer than asked were placed, and where a passage was kept narrower than
        asked (empty when neither)
    margin_m : (K,) the margin kept around each, beyond the robot's radius, on either side
        of the passage that bypasses it [m]
    """

    obstacles: tuple[Obstacle, ...]
    arc_m: tuple[float, ...]
    notes: tuple[str, ...] = ()
    margin_m: tuple[float, ...] = ()


class _Room:
    """Which cells of the placement grid a footprint of ``radius + margin`` fits on, and
    how they connect, for one clearance field (one labelling per margin asked)."""

    def __init__(self, clear: np.ndarray, radius_m: float, grid: OccupancyGrid) -> None:
        self.clear = clear
        self.radius_m = radius_m
        self.grid = grid
        self._labels: dict[float, np.ndarray] = {}

    def with_cells(self, cells: np.ndarray, upto_m: float) -> _Room:
        """This room with the occupied ``cells (H, W) bool`` added, exact for every margin
        up to ``upto_m`` (their distance transform is taken over their bounding box grown
        by the largest footprint asked, and a cell diagonal, not over the whole grid)."""
        iy, ix = np.nonzero(cells)
        clear = self.clear.copy()
        if len(ix):
            pad = int(math.ceil((self.radius_m + upto_m) / self.grid.resolution)) + 2
            h, w = cells.shape
            ys = slice(max(iy.min() - pad, 0), min(iy.max() + pad + 1, h))
            xs = slice(max(ix.min() - pad, 0), min(ix.max() + pad + 1, w))
            near = clearance_m(cells[ys, xs], self.grid.resolution)
            clear[ys, xs] = np.minimum(clear[ys, xs], near)
        return _Room(clear, self.radius_m, self.grid)

    def labels(self, margin_m: float) -> np.ndarray:
        if margin_m not in self._labels:
            free = fits(self.clear, self.grid.resolution, self.radius_m + margin_m)
            self._labels[margin_m] = ndimage.label(free, structure=np.ones((3, 3)))[0]
        return self._labels[margin_m]

    def links(self, margin_m: float, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether some cell of ``a (N, 2)`` and some cell of ``b (M, 2)`` (``(ix, iy)``)
        are free with ``margin_m`` and connected."""
        lab = self.labels(margin_m)
        la, lb = lab[a[:, 1], a[:, 0]], lab[b[:, 1], b[:, 0]]
        return bool(np.intersect1d(la[la > 0], lb[lb > 0]).size)

    def joins(self, margin_m: float, a: Pose2D, b: Pose2D) -> bool:
        """Whether the cells of poses ``a`` and ``b`` are free with ``margin_m`` and
        connected (:func:`hetnav.worldgen.groundtruth.connected`)."""
        ca, cb = self.grid.world_to_cell([a.x, a.y]), self.grid.world_to_cell([b.x, b.y])
        if not (self.grid.in_bounds(ca) and self.grid.in_bounds(cb)):
            return False
        return self.links(margin_m, np.array([ca]), np.array([cb]))


def in_band(o: Obstacle, band: tuple[float, float]) -> bool:
    """Whether any part of ``o`` reaches into the height band ``[lo, hi]`` [m]."""
    prims = obstacle_primitives(o, 0)
    return bool(np.any((prims.z_hi >= band[0]) & (prims.z_lo <= band[1])))


def _grid(spec: WorldSpec) -> OccupancyGrid:
    x0, y0, w, h = grid_shape(spec, PLACEMENT_RESOLUTION_M)
    return OccupancyGrid(np.zeros((h, w), np.float32), PLACEMENT_RESOLUTION_M, Pose2D(x0, y0, 0.0))


def ground_truth_path(
    spec: WorldSpec,
    extra: tuple[Obstacle, ...],
    robot_radius_m: float,
    body_band: tuple[float, float],
    start: Pose2D | None = None,
    escape_m: float = 0.0,
) -> GroundTruthPath | None:
    """The shortest path for the robot's footprint from ``start`` (default the world's) to
    the goal, with ``extra`` obstacles added (``None`` when they are disconnected).
    ``escape_m``: where ``start``'s own cell is not free (a robot standing nearer to the
    geometry than ``robot_radius_m``), start from the nearest free cell within this distance
    instead (the path then leaves that step out)."""
    grid = _grid(spec)
    free = traversable(_occupied(spec, extra, body_band), PLACEMENT_RESOLUTION_M, robot_radius_m)
    start = start or spec.start
    if escape_m > 0:
        start = _nearest_free(free, grid, start, escape_m)
    return shortest_path(free, grid, start, spec.goal)


def route_spare(
    spec: WorldSpec,
    extra: tuple[Obstacle, ...],
    robot_radius_m: float,
    body_band: tuple[float, float],
    start: Pose2D,
    *,
    escape_m: float,
    step_m: float,
    max_m: float,
) -> float:
    """How much room [m] a route from ``start`` to the goal keeps on each side beyond
    ``robot_radius_m``: the largest multiple of ``step_m`` up to ``max_m`` with which
    :func:`ground_truth_path` (same arguments) would still find one; ``nan`` where it finds
    none at ``robot_radius_m`` itself. The occupancy and its distance transform are built
    once for every radius tried."""
    grid = _grid(spec)
    clear = clearance_m(_occupied(spec, extra, body_band), PLACEMENT_RESOLUTION_M)
    room = math.nan
    for k in range(int(round(max_m / step_m)) + 1):
        free = fits(clear, PLACEMENT_RESOLUTION_M, robot_radius_m + k * step_m)
        if not connected(free, grid, _nearest_free(free, grid, start, escape_m), spec.goal):
            break
        room = k * step_m
    return room


def _occupied(
    spec: WorldSpec, extra: tuple[Obstacle, ...], body_band: tuple[float, float]
) -> np.ndarray:
    """The placement grid's occupancy in ``body_band``: walls, the world's obstacles and
    ``extra``."""
    prims = world_primitives(spec.walls, spec.obstacles + tuple(extra))
    return band_grid(prims, spec, PLACEMENT_RESOLUTION_M, body_band)


def _nearest_free(free: np.ndarray, grid: OccupancyGrid, p: Pose2D, within_m: float) -> Pose2D:
    """``p``, or the centre of the free cell nearest to it within ``within_m`` where its own
    cell is not free (``p`` again where none is that close, or it lies off the grid)."""
    c = grid.world_to_cell([p.x, p.y])
    if not grid.in_bounds(c) or free[c[1], c[0]]:
        return p
    r = int(math.ceil(within_m / grid.resolution))
    h, w = free.shape
    y0, y1, x0, x1 = max(c[1] - r, 0), min(c[1] + r + 1, h), max(c[0] - r, 0), min(c[0] + r + 1, w)
    iy, ix = np.nonzero(free[y0:y1, x0:x1])
    if not len(ix):
        return p
    d2 = (ix + x0 - c[0]) ** 2 + (iy + y0 - c[1]) ** 2
    k = int(np.argmin(d2))
    if d2[k] * grid.resolution**2 > within_m**2:
        return p
    xy = grid.cell_to_world(np.array([ix[k] + x0, iy[k] + y0]))
    return Pose2D(float(xy[0]), float(xy[1]), p.theta)


def _point_at(path: np.ndarray, cum: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The point of the polyline at arc length ``s`` and the unit tangent there."""
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(path) - 2))
    d = path[i + 1] - path[i]
    L = float(np.hypot(*d))
    t = 0.0 if L < 1e-12 else (s - cum[i]) / L
    tangent = d / L if L > 1e-12 else np.array([1.0, 0.0])
    return path[i] + t * d, tangent


def place_on_path(
    spec: WorldSpec,
    path: np.ndarray,
    kinds: list[str] | tuple[str, ...],
    rng: np.random.Generator,
    *,
    robot_radius_m: float = 0.25,
    body_band: tuple[float, float] = (0.0, 0.60),
    lateral_max_m: float = 0.6,
    min_gap_m: float = 2.5,
    passage_margin_m: float = 0.25,
    min_margin_m: float = 0.0,
    colour: tuple[float, float, float] | None = None,
    height_m: float | None = None,
    z_min_m: float | None = None,
) -> Placement:
    """Place one obstacle of each of ``kinds`` along ``path (K, 2)`` [m] (module docstring).

    The usable stretch runs from ``min_gap_m`` after the start to ``min_gap_m`` before the
    goal; it is cut into one slot per obstacle and each is aimed at a uniform arc length in
    its slot, so consecutive obstacles are about a slot apart. A kind that fits nowhere
    after its attempts is left out and named in ``notes``.

    ``min_margin_m`` is the narrowest margin the placement may step down to where no
    obstacle in the way leaves more (the episode's: its planner's footprint padding and a
    cell, :data:`hetnav.episode.PLACEMENT_MIN_MARGIN_M`); where the world alone is
    narrower, an obstacle keeps what the world leaves.

    ``height_m`` / ``z_min_m`` fix every obstacle's vertical extent (the height stress
    sweep); the sizes are still drawn, so a seed makes the same draws whatever the heights
    (and the same footprints, unless a height changes whether a drawn place leaves the
    world passable, as one above the robot's band always does).
    """
    from hetnav.worldgen.generators.base import random_obstacle_colour

    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    notes: list[str] = []
    if len(pts) < 2 or not kinds:
        return Placement((), (), ("no path to place obstacles on",) if kinds else ())
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.r_[0.0, np.cumsum(seg)]
    length = float(cum[-1])
    lo, hi = min_gap_m, length - min_gap_m
    n = len(kinds)
    if hi <= lo:
        return Placement((), (), (f"the path is {length:.1f} m: too short for new obstacles",))
    slot = (hi - lo) / n
    static = world_primitives(spec.walls, spec.obstacles).band(-1e3, 1e3)
    x0, y0, w, h = grid_shape(spec, PLACEMENT_RESOLUTION_M)
    taken = static.rasterize(x0, y0, PLACEMENT_RESOLUTION_M, w, h)
    ends = np.array([[spec.start.x, spec.start.y], [spec.goal.x, spec.goal.y]])
    dense_arc = np.linspace(0.0, length, max(int(math.ceil(length / 0.05)), 2))
    dense = np.stack([_point_at(pts, cum, s)[0] for s in dense_arc])
    grid = _grid(spec)
    dense_cells = grid.world_to_cell(dense)
    inside = (dense_cells >= 0).all(axis=1) & (dense_cells < [w, h]).all(axis=1)
    if not 0.0 <= min_margin_m <= passage_margin_m:
        raise ValueError("min_margin_m: must lie in [0, passage_margin_m]")
    ladder = tuple(m for m in (passage_margin_m, 0.15, 0.05, 0.0) if m <= passage_margin_m)
    # what is reported: the ladder's rungs and the floor the margin asked stops at
    rungs = tuple(sorted({*ladder, min_margin_m}, reverse=True))

    def asked(world_m: float, m: float) -> float:
        """Margin ``m`` of the ladder, asked where the world alone leaves ``world_m``: never
        below the floor, unless the world itself is narrower."""
        return max(m, min(world_m, min_margin_m))

    world = _Room(
        clearance_m(_occupied(spec, (), body_band), PLACEMENT_RESOLUTION_M), robot_radius_m, grid
    )
    # from start to goal, the widest margin the world allows (its narrowest door) ...
    margin = next((m for m in ladder if world.joins(m, spec.start, spec.goal)), passage_margin_m)
    if margin < passage_margin_m:
        notes.append(
            f"from start to goal, passages kept {2 * (robot_radius_m + margin):.2f} m wide (the "
            f"world has none {2 * (robot_radius_m + passage_margin_m):.2f} m wide all the way)"
        )

    def window(s: float, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """The path's cells just before and just after ``reach`` either side of arc ``s``."""
        before = (dense_arc >= s - reach - WINDOW_M) & (dense_arc <= s - reach) & inside
        after = (dense_arc >= s + reach) & (dense_arc <= s + reach + WINDOW_M) & inside
        return dense_cells[before], dense_cells[after]

    placed: list[Obstacle] = []
    arcs: list[float] = []
    # per placed obstacle: the margin the world alone leaves about it, the margin asked
    # there and the path's cells either side (None where the world links them at none)
    about: list[tuple[float, float, tuple[np.ndarray, np.ndarray]] | None] = []
    new_cells = np.zeros((h, w), dtype=bool)
    for k, kind in enumerate(kinds):
        ok = False
        for attempt in range(_ATTEMPTS * len(ladder)):
            s = lo + slot * (k + float(rng.uniform(0.1, 0.9)))
            p, tangent = _point_at(pts, cum, s)
            normal = np.array([-tangent[1], tangent[0]])
            offset = float(rng.uniform(-lateral_max_m, lateral_max_m))
            c = p + normal * offset
            L, W, H, z0 = random_dimensions(kind, rng)
            H = H if height_m is None else float(height_m)
            z0 = z0 if z_min_m is None else float(z_min_m)
            yaw = float(rng.uniform(-math.pi, math.pi))
            col = colour if colour is not None else random_obstacle_colour(rng)
            o = Obstacle(kind, float(c[0]), float(c[1]), yaw, L, W, H, z0, col)  # type: ignore[arg-type]
            prims = obstacle_primitives(o, 0)
            shapes = prims.band(-1e3, 1e3)
            # clear of the start and the goal by the robot's radius and a margin
            if np.min(shapes.signed_distance(ends)) < robot_radius_m + KEEP_CLEAR_M:
                continue
            # in the way: the robot following the old path would touch it (or pass under it)
            if np.min(shapes.signed_distance(dense)) > robot_radius_m:
                continue
            cells = shapes.rasterize(x0, y0, PLACEMENT_RESOLUTION_M, w, h)
            if (cells & taken).any():
                continue
            # ... and around each obstacle the widest the world itself allows there: the
            # path just before it still reaches the path just after it with that margin.
            # Where an obstacle in the way cannot leave so much (a corridor too narrow), the
            # margin asked, there and from start to goal, steps down a rung after every
            # ``_ATTEMPTS`` attempts
            reach = abs(offset) + 0.5 * math.hypot(L, W) + robot_radius_m + passage_margin_m
            win = window(s, reach)
            rung = next((i for i, m in enumerate(ladder) if world.links(m, *win)), None)
            step = attempt // _ATTEMPTS
            here = None
            if rung is not None:
                here = (
                    ladder[rung],
                    asked(ladder[rung], ladder[min(rung + step, len(ladder) - 1)]),
                    win,
                )
            through = min(margin, asked(margin, ladder[min(step, len(ladder) - 1)]))
            body = prims.band(*body_band).rasterize(x0, y0, PLACEMENT_RESOLUTION_M, w, h)
            room = world.with_cells(new_cells | body, passage_margin_m)
            if not room.joins(through, spec.start, spec.goal):
                continue
            if not all(room.links(m, *wi) for _, m, wi in filter(None, (*about, here))):
                continue
            placed.append(o)
            arcs.append(s)
            about.append(here)
            taken |= cells
            new_cells |= body
            ok = True
            break
        if not ok:
            note = f"{kind}: no free place near the path in {_ATTEMPTS * len(ladder)} attempts"
            if min_margin_m > 0:
                note += f", keeping passages {2 * (robot_radius_m + min_margin_m):.2f} m wide"
            notes.append(note)
    # the margin each keeps in the end, with all of them placed
    final = world.with_cells(new_cells, passage_margin_m)
    margins = [
        margin if a is None else next((m for m in rungs if final.links(m, *a[2])), 0.0)
        for a in about
    ]
    for o, s, m, a in zip(placed, arcs, margins, about, strict=True):
        r = margin if a is None else a[0]
        if m < passage_margin_m:
            why = "the world is narrower there" if r == m else "no place in the way left more"
            notes.append(
                f"{o.kind} at {s:.1f} m along the path: passage kept "
                f"{2 * (robot_radius_m + m):.2f} m wide, not "
                f"{2 * (robot_radius_m + passage_margin_m):.2f} m ({why})"
            )
    return Placement(tuple(placed), tuple(arcs), tuple(notes), tuple(margins))
