import numpy as np
import pytest

from hetnav.config import LidarConfig, SimConfig, from_mapping, load_toml
from hetnav.errors import ConfigError, HetnavError, SpecError
from hetnav.rng import make_rng, stream, streams
from hetnav.types import LaserScan, OccupancyGrid, Pose2D


def test_streams_are_named_and_reproducible():
    a = streams(7)
    b = streams(7)
    for name in a:
        assert a[name].random() == b[name].random()
    assert stream(7, "world").random() != stream(7, "particles").random()
    assert stream(7, "world").random() != stream(8, "world").random()


def test_stream_rejects_bad_seeds():
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError):
            stream(bad, "world")  # type: ignore[arg-type]


def test_make_rng_never_uses_the_clock():
    assert make_rng(None).random() == make_rng(None).random()
    g = np.random.default_rng(3)
    assert make_rng(g) is g


def test_error_messages_are_one_line():
    e = HetnavError("a\nb\n  c")
    assert str(e) == "a b c"
    s = SpecError("obstacles[3].height", "must be > 0, got -0.2", source="w.json")
    assert str(s) == "w.json: obstacles[3].height: must be > 0, got -0.2"


def test_occupancy_grid_world_cell_roundtrip():
    g = OccupancyGrid(np.zeros((20, 30), np.float32), 0.05, Pose2D(-1.0, 2.0, 0.0))
    cells = np.array([[0, 0], [29, 19], [5, 7]])
    back = g.world_to_cell(g.cell_to_world(cells))
    assert np.array_equal(back, cells)
    assert g.in_bounds(np.array([30, 0])) == np.False_
    # a point on a cell's lower-left corner belongs to that cell
    assert g.world_to_cell([-1.0 + 0.05 * 3, 2.0 + 0.05 * 4]).tolist() == [3, 4]
    assert g.extent == pytest.approx((-1.0, 0.5, 2.0, 3.0))


def test_laserscan_is_readonly_float32():
    s = LaserScan(np.array([1.0, np.inf]), -1.0, 0.5, 0.1, 10.0)
    assert s.ranges.dtype == np.float32
    with pytest.raises(ValueError):
        s.ranges[0] = 3.0
    assert np.allclose(s.angles, [-1.0, -0.5])


def test_lidar_angles_cover_full_circle_without_repeat():
    c = LidarConfig()
    last = c.angle_min + c.angle_increment * (c.beams - 1)
    assert c.angle_min == pytest.approx(-np.pi)
    assert last < np.pi - 1e-9


def test_config_from_mapping_validates_keys(tmp_path):
    cfg = from_mapping(SimConfig, {"lidar": {"beams": 180, "sigma_m": 0}}, "x.toml")
    assert cfg.lidar.beams == 180 and cfg.lidar.sigma_m == 0.0
    with pytest.raises(ConfigError, match=r"^x.toml: lidar.beams: must be >= 1, got 0$"):
        from_mapping(SimConfig, {"lidar": {"beams": 0}}, "x.toml")
    with pytest.raises(ConfigError, match="lidar.bems: unknown key"):
        from_mapping(SimConfig, {"lidar": {"bems": 3}}, "x.toml")
    with pytest.raises(ConfigError, match="robot.radius_m: must be float"):
        from_mapping(SimConfig, {"robot": {"radius_m": "big"}}, "x.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[lidar\nbeams = 3\n")
    with pytest.raises(ConfigError, match="bad.toml: invalid TOML"):
        load_toml(p)
    p.write_text("[camera]\nwidth = 256\nheight = 128\n")
    assert load_toml(p).camera.width == 256
