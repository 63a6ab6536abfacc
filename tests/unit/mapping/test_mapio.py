"""map_server io: round trips, the real Willow Garage map, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hetnav.errors import MapFormatError
from hetnav.mapping.mapio import read_map, read_pgm, write_map, write_pgm
from hetnav.types import OccupancyGrid, Pose2D


def _grid(trinary: np.ndarray, res: float = 0.05, origin: Pose2D | None = None) -> OccupancyGrid:
    lo = np.select([trinary == 1, trinary == 0], [4.0, -4.0], 0.0).astype(np.float32)
    return OccupancyGrid(lo, res, origin or Pose2D(-1.25, 3.5, 0.0))


def test_trinary_round_trip_keeps_cells_origin_and_resolution(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    t = rng.integers(-1, 2, size=(37, 53)).astype(np.int8)
    g = _grid(t, 0.05, Pose2D(-12.345, 6.789, 0.0))
    yaml_path = write_map(g, tmp_path / "m.yaml")
    back, meta = read_map(yaml_path)
    assert back.log_odds.shape == (37, 53)
    np.testing.assert_array_equal(back.trinary(), t)
    assert back.resolution == 0.05
    assert (back.origin.x, back.origin.y) == (-12.345, 6.789)
    assert meta.mode == "trinary" and meta.image == "m.pgm"


def test_row_zero_of_the_image_is_the_top_of_the_map(tmp_path: Path) -> None:
    t = np.full((4, 3), 0, dtype=np.int8)
    t[3, 0] = 1  # top-left in the world (largest iy)
    write_map(_grid(t), tmp_path / "m.yaml")
    img = read_pgm(tmp_path / "m.pgm")
    assert img[0, 0] == 0 and (img[1:] == 254).all()


@settings(max_examples=25, deadline=None)
@given(
    t=hnp.arrays(
        np.int8, st.tuples(st.integers(1, 12), st.integers(1, 12)), elements=st.integers(-1, 1)
    ),
    occ=st.floats(0.55, 0.95),
    free=st.floats(0.05, 0.45),
)
def test_round_trip_any_thresholds(
    tmp_path_factory, t: np.ndarray, occ: float, free: float
) -> None:
    d = tmp_path_factory.mktemp("rt")
    g = _grid(t)
    write_map(g, d / "m.yaml", occupied_thresh=occ, free_thresh=free)
    back, meta = read_map(d / "m.yaml")
    assert (meta.occupied_thresh, meta.free_thresh) == (occ, free)
    np.testing.assert_array_equal(back.trinary(occ, free), g.trinary(occ, free))


def test_scale_mode_keeps_known_cells_and_orders_the_rest(tmp_path: Path) -> None:
    lo = np.array([[4.0, -4.0, 0.0, 0.3, -0.3]], dtype=np.float32)
    g = OccupancyGrid(lo, 0.1)
    write_map(g, tmp_path / "s.yaml", mode="scale")
    back, meta = read_map(tmp_path / "s.yaml")
    assert meta.mode == "scale"
    v = back.log_odds[0]
    assert v[0] > 0 > v[1]
    assert v[4] < v[2] < v[3]
    # probabilities survive to 8-bit precision (the band holds about 115 grey levels)
    np.testing.assert_allclose(back.probabilities(), g.probabilities(), atol=0.01)


def test_willow_garage_loads_with_the_values_its_yaml_implies(willow_dir: Path) -> None:
    grid, meta = read_map(willow_dir / "willow-2010-02-18-0.10.yaml")
    img = read_pgm(willow_dir / "willow-2010-02-18-0.10.pgm")
    assert img.shape == (608, 566)
    assert grid.log_odds.shape == (608, 566)
    assert grid.resolution == 0.1 and (grid.origin.x, grid.origin.y) == (0.0, 0.0)
    assert (meta.occupied_thresh, meta.free_thresh, meta.negate) == (0.65, 0.196, False)
    # map_server: p = (255 - v) / 255; occupied above 0.65, free below 0.196 (image flipped)
    p = (255.0 - np.flipud(img).astype(np.float64)) / 255.0
    expect = np.where(p > 0.65, 1, np.where(p < 0.196, 0, -1))
    np.testing.assert_array_equal(grid.trinary(), expect)
    # the SOURCES note: 205 is unknown, 254 is free
    assert grid.trinary()[np.flipud(img) == 205].max() == -1
    assert grid.trinary()[np.flipud(img) == 254].min() == 0
    # a world point maps to the pixel map_server would use (origin = lower-left pixel)
    x, y = 12.34, 45.67
    ix, iy = grid.world_to_cell(np.array([x, y]))
    assert img[608 - 1 - int(y / 0.1), int(x / 0.1)] == np.flipud(img)[iy, ix]


def test_negate_flips_the_meaning_of_pixels(tmp_path: Path) -> None:
    write_pgm(tmp_path / "n.pgm", np.array([[0, 255, 128]], dtype=np.uint8))
    (tmp_path / "n.yaml").write_text(
        "image: n.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    grid, _ = read_map(tmp_path / "n.yaml")
    np.testing.assert_array_equal(grid.trinary()[0], [0, 1, -1])


def test_ascii_and_16_bit_pgm(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_bytes(b"P2\n# c\n3 2\n15\n0 15 7\n15 0 15\n")
    img = read_pgm(tmp_path / "a.pgm")
    np.testing.assert_array_equal(img, [[0, 255, 119], [255, 0, 255]])
    body = np.array([[0, 65535]], dtype=">u2").tobytes()
    (tmp_path / "b.pgm").write_bytes(b"P5 2 1 65535\n" + body)
    np.testing.assert_array_equal(read_pgm(tmp_path / "b.pgm"), [[0, 255]])


def _yaml(tmp_path: Path, body: str) -> Path:
    write_pgm(tmp_path / "ok.pgm", np.full((2, 2), 254, dtype=np.uint8))
    p = tmp_path / "bad.yaml"
    p.write_text(body)
    return p


GOOD = (
    "image: ok.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("image: ok.pgm\nresolution: [0.05\n", "invalid YAML at line"),
        ("- just\n- a list\n", "must be a YAML mapping"),
        (GOOD.replace("image: ok.pgm\n", ""), "'image'"),
        (GOOD.replace("0.05", "-1"), "'resolution' must be > 0"),
        (GOOD.replace("0.05", "fast"), "'resolution' must be a finite number"),
        (GOOD.replace("[0, 0, 0]", "[0, 0]"), "'origin' must be a list"),
        (GOOD.replace("occupied_thresh: 0.65\n", ""), "missing key 'occupied_thresh'"),
        (GOOD.replace("0.196", "0.9"), "free_thresh < occupied_thresh"),
        (GOOD + "mode: raw\n", "'mode' must be trinary or scale"),
        (GOOD + "negate: 2\n", "'negate' must be 0 or 1"),
        (GOOD.replace("[0, 0, 0]", "[0, 0, 0.5]"), "rotated origin"),
    ],
)
def test_malformed_yaml_gives_one_line_naming_the_file(
    tmp_path: Path, body: str, words: str
) -> None:
    p = _yaml(tmp_path, body)
    with pytest.raises(MapFormatError) as exc:
        read_map(p)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(p)) and words in msg


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"P6\n2 2\n255\n" + bytes(12), "not a PGM"),
        (b"P5\n2 \n", "malformed PGM header"),
        (b"P5\n2 2\n255\n\x00\x00", "truncated"),
        (b"P5\n0 2\n255\n", "size must be positive"),
        (b"P5\n2 1\n0\n\x00\x00", "maxval"),
        (b"P2\n2 1\n255\n1 x\n", "non-integer"),
        (b"P2\n2 1\n10\n1 11\n", "exceeds maxval"),
    ],
)
def test_malformed_pgm_gives_one_line_naming_the_file(
    tmp_path: Path, data: bytes, words: str
) -> None:
    (tmp_path / "ok.pgm").write_bytes(data)
    p = tmp_path / "m.yaml"
    p.write_text(GOOD)
    with pytest.raises(MapFormatError) as exc:
        read_map(p)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(tmp_path / "ok.pgm")) and words in msg


def test_missing_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(MapFormatError, match="nope.yaml: no such file"):
        read_map(tmp_path / "nope.yaml")
    p = tmp_path / "m.yaml"
    p.write_text(GOOD.replace("ok.pgm", "gone.pgm"))
    with pytest.raises(MapFormatError, match="gone.pgm: no such file"):
        read_map(p)


def test_write_map_rejects_thresholds_it_cannot_represent(tmp_path: Path) -> None:
    g = _grid(np.zeros((2, 2), dtype=np.int8))
    with pytest.raises(ValueError, match="free_thresh < occupied_thresh"):
        write_map(g, tmp_path / "m.yaml", occupied_thresh=0.3, free_thresh=0.5)
