"""The files in worlds/ load, and regenerate byte for byte from their generator and seed."""

from pathlib import Path

import pytest

from hetnav.worldgen import WorldSpec, generate

WORLDS = Path(__file__).resolve().parents[3] / "worlds"
FILES = sorted(WORLDS.glob("*.json"))


def test_canonical_set_is_complete():
    names = {f.stem.rsplit("-", 1)[0] for f in FILES}
    assert {"corridor", "office", "hall", "willow"} <= names
    for kind in ("corridor", "office", "hall"):
        assert sum(f.stem.startswith(kind) for f in FILES) >= 2
    readme = (WORLDS / "README.md").read_text()
    for f in FILES:
        assert f"`{f.name}`" in readme, f"{f.name} is not described in worlds/README.md"


@pytest.mark.parametrize(
    "path", [f for f in FILES if not f.stem.startswith("willow")], ids=lambda p: p.stem
)
def test_generated_world_regenerates_byte_for_byte(path):
    spec = WorldSpec.load(path)
    again = generate(spec.generator.name, spec.generator.seed, **spec.generator.params)
    assert again.to_json() == path.read_text()


def test_willow_world_regenerates(shared_data):
    path = WORLDS / "willow-0.json"
    spec = WorldSpec.load(path)
    params = dict(spec.generator.params)
    params["map"] = str(shared_data / "maps" / "willow_garage" / "willow-2010-02-18-0.10.yaml")
    again = generate("from-map", spec.generator.seed, **params)
    assert [w.to_dict() for w in again.walls] == [w.to_dict() for w in spec.walls]
    assert again.start == spec.start and again.goal == spec.goal
