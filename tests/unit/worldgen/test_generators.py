import numpy as np
import pytest

from hetnav.errors import SpecError
from hetnav.worldgen import generate
from hetnav.worldgen.generators.base import (
    BODY_BAND,
    ROBOT_RADIUS_M,
    overlapping_obstacles,
    rectangles,
)
from hetnav.worldgen.groundtruth import occupancy_grid, shortest_path, traversable
from hetnav.worldgen.spec import WorldSpec

KINDS = ("corridor", "office", "hall")


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_bytes(kind):
    a = generate(kind, 11).to_json()
    b = generate(kind, 11).to_json()
    assert a == b
    assert generate(kind, 12).to_json() != a


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(6))
def test_generated_worlds_are_valid(kind, seed):
    spec = generate(kind, seed)
    # the JSON reads back to the same world
    assert WorldSpec.from_json(spec.to_json()).to_json() == spec.to_json()
    # start and goal connected for the footprint on the inflated body-band grid
    grid = occupancy_grid(spec, 0.05, BODY_BAND)
    free = traversable(grid.occupied(), 0.05, ROBOT_RADIUS_M)
    path = shortest_path(free, grid, spec.start, spec.goal)
    assert path is not None
    assert path.length_m >= np.hypot(spec.goal.x - spec.start.x, spec.goal.y - spec.start.y)
    # no body inside another
    assert overlapping_obstacles(list(spec.walls), list(spec.obstacles)) == []
    for key in (
        "dist_closest_obstacle_m",
        "avg_visibility_m",
        "dispersion",
        "characteristic_dimension_m",
        "tortuosity",
        "geodesic_euclidean_ratio",
    ):
        assert np.isfinite(spec.metrics[key])
    assert spec.metrics["geodesic_euclidean_ratio"] >= 1.0 - 1e-9
    assert spec.metrics["tortuosity"] >= spec.metrics["geodesic_euclidean_ratio"] - 0.05


def test_office_has_furniture_and_corridor_layouts():
    layouts = {generate("corridor", s).description.split()[0] for s in range(12)}
    assert layouts == {"straight", "L", "T"}
    kinds = {o.kind for s in range(5) for o in generate("office", s).obstacles}
    assert {"table", "chair"} <= kinds


def test_generator_parameters_are_validated():
    with pytest.raises(SpecError, match="generator.params.width_m: must be a number"):
        generate("corridor", 0, width_m=-1)
    with pytest.raises(SpecError, match="generator.params.colour: unknown parameter"):
        generate("office", 0, colour=3)
    with pytest.raises(SpecError, match="generator.name: must be one of"):
        generate("castle", 0)
    with pytest.raises(SpecError, match="generator.seed"):
        generate("hall", -3)


def test_explicit_parameters_are_used():
    spec = generate("corridor", 3, layout="straight", width_m=2.0, length_m=12.0)
    assert spec.description.startswith("straight corridor, 2.0 m wide, 12 m")
    assert spec.generator.params == {"layout": "straight", "width_m": 2.0, "length_m": 12.0}


def test_rectangles_cover_mask_exactly():
    rng = np.random.default_rng(0)
    mask = rng.random((40, 50)) < 0.4
    cover = np.zeros_like(mask, dtype=int)
    for r0, r1, c0, c1 in rectangles(mask):
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, mask.astype(int))


def test_from_map_willow_is_drivable(shared_data):
    yaml = shared_data / "maps" / "willow_garage" / "willow-2010-02-18-0.10.yaml"
    spec = generate("from-map", 0, map=str(yaml))
    assert len(spec.walls) > 100
    assert spec.extent.size == pytest.approx((56.6, 60.8))
    assert spec.metrics["geodesic_m"] >= 15.0
    assert generate("from-map", 0, map=str(yaml)).to_json() == spec.to_json()
