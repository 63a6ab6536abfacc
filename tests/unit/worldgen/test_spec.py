import json

import pytest

from hetnav.errors import SpecError
from hetnav.worldgen.spec import WorldSpec


def _valid(make_room) -> dict:
    from hetnav.worldgen.spec import Obstacle

    spec = make_room(obstacles=(Obstacle("box", 2.0, 0.0, 0.0, 0.5, 0.5, 0.8),) * 4)
    return spec.to_dict()


def test_roundtrip_is_byte_identical(make_room):
    spec = make_room()
    text = spec.to_json()
    again = WorldSpec.from_json(text)
    assert again.to_json() == text
    assert again == spec.canonical()


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (
            lambda d: d["obstacles"][3].__setitem__("height", -0.2),
            "obstacles[3].height: must be > 0, got -0.2",
        ),
        (
            lambda d: d["obstacles"][1].__setitem__("kind", "sofa"),
            "obstacles[1].kind: must be one of person, chair, table, box, low, overhang, slab; "
            "got 'sofa'",
        ),
        (
            lambda d: d["walls"][0].__setitem__("thickness", "thick"),
            "walls[0].thickness: must be a number, got a string",
        ),
        (lambda d: d.__setitem__("version", 99), "version: unsupported spec version 99"),
        (lambda d: d["start"].__setitem__("x", 1e3), "start: (1000, 0) lies outside the extent"),
        (lambda d: d["extent"].__setitem__("x_max", -20), "extent.x_max: must be >"),
        (lambda d: d.pop("walls"), "walls: is required"),
        (
            lambda d: d["obstacles"][0].__setitem__("colour", [1, 0, 0]),
            "obstacles[0]: unknown field 'colour'",
        ),
        (
            lambda d: d["obstacles"][2].__setitem__("color", [1, 0, 2]),
            "obstacles[2].color[2]: must be a number in [0, 1], got 2",
        ),
        (
            lambda d: d["obstacles"][0].update(kind="low", height=0.4),
            "obstacles[0].height: a low obstacle must end below 0.25 m",
        ),
        (
            lambda d: d["obstacles"][0].update(kind="overhang", z_min=0.0),
            "obstacles[0].z_min: an overhang floats above the floor",
        ),
        (
            lambda d: d["floor_texture"].__setitem__("pattern", "marble"),
            "floor_texture.pattern: must be one of",
        ),
        (lambda d: d.__setitem__("metrics", {"x": None}), "metrics.x: must be a finite number"),
    ],
)
def test_invalid_spec_gives_one_line_error_naming_the_field(make_room, mutate, message):
    d = _valid(make_room)
    mutate(d)
    with pytest.raises(SpecError) as info:
        WorldSpec.from_dict(d, source="w.json")
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith("w.json: ")
    assert message in text


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "invalid JSON"),
        (b'{"version": 1,', "invalid JSON"),
        (b'{"version": NaN}', "NaN is not valid JSON"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b"[1, 2]", "(top level): must be an object, got a list"),
    ],
)
def test_bad_files(tmp_path, content, message):
    p = tmp_path / "w.json"
    p.write_bytes(content)
    with pytest.raises(SpecError, match=None) as info:
        WorldSpec.load(p)
    assert message in str(info.value)
    assert str(p) in str(info.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        WorldSpec.load(tmp_path / "nope.json")
    with pytest.raises(SpecError, match="is a directory"):
        WorldSpec.load(tmp_path)


def test_save_is_atomic_and_loadable(tmp_path, make_room):
    spec = make_room()
    out = tmp_path / "sub" / "w.json"
    spec.save(out)
    assert WorldSpec.load(out).to_json() == spec.to_json()
    assert not list(out.parent.glob(".*tmp"))
    assert json.loads(out.read_text())["version"] == 1
