"""Invariants of generated worlds: JSON round trip and drivability."""

from hypothesis import given, settings

from hetnav.worldgen import WorldSpec, generate
from hetnav.worldgen.generators.base import BODY_BAND, ROBOT_RADIUS_M, overlapping_obstacles
from hetnav.worldgen.groundtruth import occupancy_grid, shortest_path, traversable
from property_tests.strategies import generated_worlds


@settings(max_examples=15)
@given(generated_worlds)
def test_every_generated_world_roundtrips_and_has_its_path(kind_seed):
    kind, seed = kind_seed
    spec = generate(kind, seed)
    assert WorldSpec.from_json(spec.to_json()).to_json() == spec.to_json()
    grid = occupancy_grid(spec, 0.05, BODY_BAND)
    free = traversable(grid.occupied(), 0.05, ROBOT_RADIUS_M)
    assert shortest_path(free, grid, spec.start, spec.goal) is not None
    assert overlapping_obstacles(list(spec.walls), list(spec.obstacles)) == []
