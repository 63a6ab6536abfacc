"""New obstacles placed on a planned path (hetnav.worldgen.placement)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hetnav.types import Pose2D
from hetnav.worldgen.obstacles import obstacle_primitives, world_primitives
from hetnav.worldgen.placement import ground_truth_path, in_band, place_on_path, route_spare
from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

WORLDS = Path(__file__).resolve().parents[3] / "worlds"
KINDS = ("person", "chair", "table", "box", "low", "overhang", "slab")


@pytest.fixture(scope="module")
def corridor() -> tuple[WorldSpec, np.ndarray]:
    spec = WorldSpec.load(WORLDS / "corridor-7.json")
    path = ground_truth_path(spec, (), 0.25, (0.0, 0.6))
    assert path is not None
    return spec, path.points


@pytest.mark.parametrize("kind", KINDS)
def test_placed_obstacles_are_in_the_way_and_passable(corridor, kind):
    spec, path = corridor
    pl = place_on_path(spec, path, [kind, kind], np.random.default_rng(3))
    assert len(pl.obstacles) == 2, pl.notes
    walls = world_primitives(spec.walls, spec.obstacles).band(-1e3, 1e3)
    dense = np.concatenate(
        [np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    for o in pl.obstacles:
        assert o.kind == kind
        shape = obstacle_primitives(o, 0).band(-1e3, 1e3)
        # in the way of the old path: within the robot's radius of it
        assert shape.signed_distance(dense).min() <= 0.25
        # touching no wall (rasterized footprints do not overlap walls)
        corners = np.array([[o.x, o.y]])
        assert walls.signed_distance(corners)[0] > 0.0
    # passable with the margin, and in the ground truth's shortest path length
    gt = ground_truth_path(spec, pl.obstacles, 0.25 + 0.25, (0.0, 0.6))
    assert gt is not None
    assert sorted(pl.arc_m) == list(pl.arc_m)


def test_a_start_too_near_the_geometry_escapes_to_the_nearest_free_cell(corridor):
    spec, path = corridor
    # a box 0.1 m ahead of the start, off the path's side: the start's own cell is within
    # the footprint's radius of it, a cell 0.3 m back is not
    s = spec.start
    x, y = s.x + 0.45 * math.cos(s.theta), s.y + 0.45 * math.sin(s.theta)
    box = Obstacle("box", x, y, 0.0, 0.5, 0.5, 1.0)
    assert ground_truth_path(spec, (box,), 0.25, (0.0, 0.6)) is None
    gt = ground_truth_path(spec, (box,), 0.25, (0.0, 0.6), escape_m=0.5)
    assert gt is not None and gt.length_m > 0
    # and nothing changes for a start that is free, or with nowhere free that close
    free = ground_truth_path(spec, (), 0.25, (0.0, 0.6), escape_m=0.5)
    plain = ground_truth_path(spec, (), 0.25, (0.0, 0.6))
    assert free is not None and plain is not None and free.length_m == plain.length_m
    assert ground_truth_path(spec, (box,), 0.25, (0.0, 0.6), escape_m=0.05) is None


def test_route_spare_is_the_widest_clearance_ground_truth_path_still_finds(corridor):
    spec, _ = corridor
    kw = {"escape_m": 0.5, "step_m": 0.05, "max_m": 0.25}
    band = (0.0, 0.6)
    # the open corridor (2.4 m wide) has more room than is measured
    assert route_spare(spec, (), 0.25, band, spec.start, **kw) == pytest.approx(0.25)
    # a box narrows it half way along, a wall of boxes closes it
    xm = (spec.start.x + spec.goal.x) / 2
    y0 = spec.start.y
    narrow = (Obstacle("box", xm, y0 + 0.45, 0.0, 0.5, 1.5, 1.0),)
    room = route_spare(spec, narrow, 0.25, band, spec.start, **kw)
    assert 0.0 <= room < 0.25
    k = round(room / 0.05)
    assert ground_truth_path(spec, narrow, 0.25 + k * 0.05, band, escape_m=0.5) is not None
    assert ground_truth_path(spec, narrow, 0.25 + (k + 1) * 0.05, band, escape_m=0.5) is None
    wall = tuple(Obstacle("box", xm, y0 + dy, 0.0, 0.5, 0.6, 1.0) for dy in (-0.9, -0.3, 0.3, 0.9))
    assert math.isnan(route_spare(spec, wall, 0.25, band, spec.start, **kw))


def test_placement_is_deterministic_by_rng(corridor):
    spec, path = corridor
    a = place_on_path(spec, path, ["box", "low"], np.random.default_rng(11))
    b = place_on_path(spec, path, ["box", "low"], np.random.default_rng(11))
    c = place_on_path(spec, path, ["box", "low"], np.random.default_rng(12))
    assert a == b and a != c


def test_too_short_a_path_places_nothing_and_says_why(corridor):
    spec, _ = corridor
    short = np.array([[spec.start.x, spec.start.y], [spec.start.x + 3.0, spec.start.y]])
    pl = place_on_path(spec, short, ["box"], np.random.default_rng(0))
    assert pl.obstacles == () and "too short" in pl.notes[0]


def test_in_band():
    assert in_band(Obstacle("low", 0, 0, 0, 0.5, 0.5, 0.1), (0.0, 0.6))
    assert not in_band(Obstacle("slab", 0, 0, 0, 0.5, 0.5, 0.1, 0.9), (0.0, 0.6))
    assert in_band(Obstacle("overhang", 0, 0, 0, 0.5, 0.5, 0.2, 0.5), (0.0, 0.6))


def _hall(width_m: float, door_m: float | None = None) -> WorldSpec:
    """A straight 20 m corridor ``width_m`` wide (inner faces), with, where ``door_m`` is
    given, a door that wide 1.5 m after the start."""
    t, h = 0.2, width_m / 2
    walls = [
        Wall(-0.2, -h - t / 2, 20.2, -h - t / 2, t, 2.5),
        Wall(-0.2, h + t / 2, 20.2, h + t / 2, t, 2.5),
        Wall(-0.1, -h, -0.1, h, t, 2.5),
        Wall(20.1, -h, 20.1, h, t, 2.5),
    ]
    if door_m is not None:
        walls += [Wall(2.3, -h, 2.3, -door_m / 2, t, 2.5), Wall(2.3, door_m / 2, 2.3, h, t, 2.5)]
    return WorldSpec(
        name="test-hall",
        generator=GeneratorInfo("hand", 0, {}),
        extent=Extent(-0.4, -h - t - 0.1, 20.4, h + t + 0.1),
        walls=tuple(walls),
        obstacles=(),
        start=Pose2D(0.8, 0.0, 0.0),
        goal=Pose2D(19.2, 0.0, 0.0),
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_narrow_door_by_the_start_does_not_narrow_the_passages_beyond_it(seed):
    # the door leaves 0.05 m beside a 0.30 m footprint, the 2.4 m corridor far more: the
    # obstacles in the corridor keep the full margin (a 1.0 m passage), not the door's
    spec = _hall(2.4, door_m=0.72)
    band = (0.0, 0.6)
    assert ground_truth_path(spec, (), 0.25 + 0.05, band) is not None
    assert ground_truth_path(spec, (), 0.25 + 0.15, band) is None
    path = ground_truth_path(spec, (), 0.25, band)
    assert path is not None
    pl = place_on_path(spec, path.points, ["box", "chair", "table"], np.random.default_rng(seed))
    assert len(pl.obstacles) == 3, pl.notes
    assert pl.margin_m == (0.25, 0.25, 0.25)
    beyond = replace(spec, start=Pose2D(3.5, 0.0, 0.0))
    assert ground_truth_path(beyond, pl.obstacles, 0.25 + 0.25, band) is not None
    # and still through the door, at its own width
    assert ground_truth_path(spec, pl.obstacles, 0.25 + 0.05, band) is not None


def test_a_corridor_too_narrow_for_the_margin_keeps_what_an_obstacle_in_the_way_leaves():
    # 1.3 m wide: an obstacle within the robot's radius of the centre line leaves at most
    # about 0.9 m beside it, so not the 1.0 m asked; it is placed anyway, with less, and
    # the notes say how much
    spec = _hall(1.3)
    band = (0.0, 0.6)
    path = ground_truth_path(spec, (), 0.25, band)
    assert path is not None
    pl = place_on_path(spec, path.points, ["box", "person"], np.random.default_rng(4))
    assert len(pl.obstacles) == 2, pl.notes
    assert all(m < 0.25 for m in pl.margin_m)
    assert sum("passage kept" in n and "no place in the way left more" in n for n in pl.notes) == 2
    tightest = min(pl.margin_m)
    assert ground_truth_path(spec, pl.obstacles, 0.25 + tightest, band) is not None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_margin_asked_steps_down_no_further_than_its_floor(seed):
    # 1.2 m wide: an obstacle in the way leaves at most about 0.8 m beside it. Without a
    # floor the margin steps down to 0.05 m or none (a passage the width of the robot's
    # bare footprint, which no planner with a padding takes); with the floor at 0.10 m each
    # obstacle keeps a 0.70 m passage, or is left out and named
    spec = _hall(1.2)
    band = (0.0, 0.6)
    path = ground_truth_path(spec, (), 0.25, band)
    assert path is not None
    kinds = ["box", "person"]
    free = place_on_path(spec, path.points, kinds, np.random.default_rng(seed))
    assert min(free.margin_m) < 0.10
    pl = place_on_path(spec, path.points, kinds, np.random.default_rng(seed), min_margin_m=0.10)
    assert pl.obstacles and all(m >= 0.10 for m in pl.margin_m)
    left_out = [n for n in pl.notes if "attempts, keeping passages 0.70 m wide" in n]
    assert len(left_out) == len(kinds) - len(pl.obstacles)
    assert ground_truth_path(spec, pl.obstacles, 0.25 + 0.10, band) is not None
    with pytest.raises(ValueError, match="min_margin_m"):
        place_on_path(spec, path.points, kinds, np.random.default_rng(seed), min_margin_m=0.3)
