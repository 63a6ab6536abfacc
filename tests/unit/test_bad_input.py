"""Bad input the parser fuzzing (``property_tests/test_fuzz_*.py``) found leaking a raw
exception, or accepting what it should refuse, one example each: every case is now the
documented :class:`~hetnav.errors.HetnavError` with one line naming the file and the field
or line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hetnav.errors import ConfigError, LogFormatError, MapFormatError, ModelError, SpecError

REPO = Path(__file__).resolve().parents[2]
WORLD = json.loads((REPO / "worlds" / "corridor-3.json").read_text())
BIG_INT = "1" + "0" * 400  # an int json and YAML parse, beyond float()
HUGE_INT = "9" * 5000  # beyond int() of a string
DEEP = "[" * 5000 + "]" * 5000  # beyond the recursion limit


def _one_line(exc: pytest.ExceptionInfo, *names: object) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    for n in names:
        assert str(n) in msg, (n, msg)
    return msg


# -- the file readers: (reader, file name, text, error, what the message names) -----------
def _readers():
    from hetnav.mapping.logs import read_intel_json
    from hetnav.mapping.mapio import read_map, read_pgm
    from hetnav.planning.movingai import read_movingai_map, read_scenarios
    from hetnav.worldgen.spec import WorldSpec

    return {
        "world": WorldSpec.load,
        "map": read_map,
        "pgm": read_pgm,
        "scans": read_intel_json,
        "movingai": read_movingai_map,
        "scen": read_scenarios,
    }


GOOD_YAML = (
    "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
)
SCANS = json.dumps({"map": {"1.0": {"x": 0.0, "y": 0.0, "theta": 0.0, "range": [1.0, 2.0]}}})
WORLD_TEXT = json.dumps(WORLD)
CASES = [
    (
        "world",
        WORLD_TEXT.replace('"x_max": 17.8', f'"x_max": {BIG_INT}'),
        SpecError,
        "extent.x_max",
    ),
    (
        "world",
        json.dumps({**WORLD, "metrics": {"m": 1}}).replace('"m": 1', f'"m": {BIG_INT}'),
        SpecError,
        "metrics.m",
    ),
    (
        "world",
        WORLD_TEXT.replace('"direction": [', f'"direction": [{BIG_INT}, '),
        SpecError,
        "direction",
    ),
    (
        "world",
        json.dumps({**WORLD, "start": None}),
        SpecError,
        "start: must be an object, got null",
    ),
    ("world", json.dumps({**WORLD, "generator": None}), SpecError, "generator: must be an object"),
    ("world", HUGE_INT, SpecError, "invalid JSON: Exceeds the limit"),
    ("world", DEEP, SpecError, "invalid JSON: nested too deeply"),
    ("map", GOOD_YAML.replace("0.05", BIG_INT), MapFormatError, "'resolution'"),
    ("map", GOOD_YAML.replace("[0, 0, 0]", f"[{BIG_INT}, 0, 0]"), MapFormatError, "'origin'"),
    ("map", GOOD_YAML.replace("0.65", "-" + BIG_INT), MapFormatError, "'occupied_thresh'"),
    (
        "map",
        GOOD_YAML.replace("image: m.pgm", "image: " + "[" * 5000),
        MapFormatError,
        "invalid YAML",
    ),
    ("map", GOOD_YAML.replace("m.pgm", '"m\\0.pgm"'), MapFormatError, "'image' holds a NUL byte"),
    ("map", GOOD_YAML.replace("m.pgm", "x" * 5000), MapFormatError, "'image' cannot be resolved"),
    ("pgm", "P5\n" + HUGE_INT + " 2\n255\n", MapFormatError, "PGM header number of 5000 digits"),
    ("scans", SCANS.replace('"x": 0.0', f'"x": {BIG_INT}'), LogFormatError, '"1.0"].x'),
    ("scans", SCANS.replace("[1.0,", f"[{BIG_INT},"), LogFormatError, '"1.0"].range'),
    ("scans", SCANS.replace('"1.0"', '"nan"'), LogFormatError, 'map["nan"]: key is not a finite'),
    ("scans", SCANS.replace('"1.0"', '"-inf"'), LogFormatError, "not a finite timestamp"),
    ("scans", '{"map": ' + HUGE_INT + "}", LogFormatError, "invalid JSON: Exceeds the limit"),
    ("scans", '{"map": ' + DEEP + "}", LogFormatError, "invalid JSON: nested too deeply"),
    ("movingai", "type octile\nheight 0\nwidth -1\nmap\n", MapFormatError, "must be in 1.."),
    ("movingai", f"type octile\nheight 0\nwidth {10**30}\nmap\n", MapFormatError, "must be in 1.."),
    (
        "scen",
        "version 1\n0\tm.map\t5\t3\t-1\t0\t4\t2\t4.8\n",
        MapFormatError,
        ":2: cells must be >= 0",
    ),
    (
        "scen",
        "version 1\n0\tm.map\t5\t3\t0\t0\t4\t2\tnan\n",
        MapFormatError,
        ":2: cells must be >= 0",
    ),
]


@pytest.mark.parametrize("reader, text, cls, names", CASES)
def test_a_bad_file_is_a_one_line_error(tmp_path, reader, text, cls, names):
    from hetnav.mapping.mapio import write_pgm

    write_pgm(tmp_path / "m.pgm", np.full((3, 3), 254, np.uint8))  # the image a map names
    p = tmp_path / f"bad.{reader}"
    p.write_text(text)
    with pytest.raises(cls) as err:
        _readers()[reader](p)
    _one_line(err, p, names)


def test_a_map_image_that_is_a_folder(tmp_path):
    from hetnav.mapping.mapio import read_map

    (tmp_path / "i.png").mkdir()
    y = tmp_path / "i.yaml"
    y.write_text(GOOD_YAML.replace("m.pgm", "i.png"))
    with pytest.raises(MapFormatError) as err:
        read_map(y)
    _one_line(err, tmp_path / "i.png", "is a folder")


def test_a_carmen_range_beyond_float32_is_no_return_not_an_overflow(tmp_path):
    from hetnav.mapping.logs import read_carmen

    p = tmp_path / "c.log"
    p.write_text("FLASER 2 1e300 2.0 0 0 0 0 0 0 1.0 h 1.0\n")
    log = read_carmen(p)  # filterwarnings = error: a cast overflow would raise here
    assert np.isinf(log.ranges[0, 0]) and log.ranges[0, 1] == 2.0


# -- configuration TOML ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "cls, text, key",
    [
        ("EpisodeConfig", "kinds = 3", "kinds: must be a list of str"),
        ("EpisodeConfig", 'kinds = ["box", 1]', "kinds: must be str"),
        ("EpisodeConfig", "sensors = 3", "sensors: must be str"),
        ("EpisodeConfig", "obstacle_height_m = nan", "obstacle_height_m: must be a finite"),
        ("FusionConfig", "body_band_m = [0.0]", "body_band_m: must be a list of 2 of float"),
        ("FusionConfig", "body_band_m = 0.3", "body_band_m"),
        ("SimConfig", "[lidar]\nx_m = inf", "lidar.x_m: must be a finite number"),
        ("SegModelConfig", "widths = [48, 96, 100000]", "widths: must be 3 integers in 1..4096"),
        ("SlamConfig", "particles = " + "[" * 5000, "nested too deeply"),
    ],
)
def test_config_types(tmp_path, cls, text, key):
    from hetnav import config

    p = tmp_path / "c.toml"
    p.write_text(text + "\n")
    with pytest.raises(ConfigError) as err:
        config.load_toml(p, getattr(config, cls))
    _one_line(err, p, key)


def test_config_arrays_become_tuples(tmp_path):
    from hetnav.config import EpisodeConfig, FusionConfig, load_toml

    p = tmp_path / "f.toml"
    p.write_text("body_band_m = [0.1, 0.5]\n")
    assert load_toml(p, FusionConfig) == FusionConfig(body_band_m=(0.1, 0.5))
    p.write_text('kinds = ["box"]\n')
    assert load_toml(p, EpisodeConfig).kinds == ("box",)


def test_a_nan_obstacle_height_is_refused():
    from hetnav.config import EpisodeConfig

    for kw in ({"obstacle_height_m": float("nan")}, {"obstacle_z_min_m": float("nan")}):
        with pytest.raises(ValueError, match="obstacle_"):
            EpisodeConfig(**kw)


# -- suite TOML ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "body, key",
    [
        ("[[worlds]]\ngenerator = [1]\n", "worlds[0].generator"),
        ('[[worlds]]\ngenerator = "corridor"\nseeds = [0, 1000000000]\n', "worlds[0].seeds"),
        (
            '[[worlds]]\ngenerator = "corridor"\nparams = { length_m = 1e9 }\n',
            "worlds[0].params: generator.params.length_m",
        ),
        (
            '[[worlds]]\nfile = "corridor-3.json"\n[[obstacles.sweep]]\nkind = "slab"\n'
            "height_m = nan\n",
            "obstacles.sweep[0].height_m",
        ),
    ],
)
def test_suite_values(tmp_path, body, key):
    from hetnav.suite.spec import load_suite

    p = tmp_path / "s.toml"
    p.write_text('configs = ["lidar"]\n' + body)
    with pytest.raises(ConfigError) as err:
        load_suite(p)
    assert _one_line(err).startswith(f"{p}: {key}")


# -- weights ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shipped():
    import torch

    from hetnav.perception import depth, segmentation

    return {
        "seg": (
            segmentation.Segmenter,
            torch.load(segmentation.default_weights_path(), weights_only=True),
        ),
        "depth": (depth.DepthModel, torch.load(depth.default_weights_path(), weights_only=True)),
    }


@pytest.mark.parametrize(
    "which, change, key",
    [
        ("seg", {"model_config": None}, "model_config.classes"),
        ("seg", {"input_size": [512]}, "input_size"),
        ("seg", {"normalisation": {"mean": [0.5] * 3, "std": [0.0] * 3}}, "normalisation"),
        ("seg", {"label_values": [0, 1, "x"]}, "label_values"),
        ("seg", {"label_values": [0, 1]}, "label_values"),
        (
            "seg",
            {"model_config": {"classes": ["road", "wall", "obstacle"], "widths": [10**6] * 3}},
            "bad model_config",
        ),
        ("depth", {"camera": {"baseline_m": "x"}}, "camera"),
        ("depth", {"calibration": {"b1": None}}, "calibration"),
        ("depth", {"calibration": {"conversion": 3}}, "calibration"),
        (
            "depth",
            {"val_error_bins": [{"n": 3, "lo_m": 0.0, "hi_m": 0.0, "mae_m": 1.0}]},
            "val_error_bins[0]",
        ),
        ("depth", {"val_error_bins": 5}, "val_error_bins"),
        ("depth", {"normalisation": None}, "normalisation"),
    ],
)
def test_weights_entries(tmp_path, shipped, which, change, key):
    import torch

    cls, blob = shipped[which]
    p = tmp_path / "w.pt"
    torch.save({**blob, **change}, p)
    with pytest.raises(ModelError) as err:
        cls.load(p)
    _one_line(err, p, key)


# -- the report's inputs ---------------------------------------------------------------------
def test_report_json_numbers_and_nesting(tmp_path):
    from hetnav.report.html import ReportInputError, _finite, load_baseline
    from hetnav.report.html import read_results as report_results

    assert _finite(10**400) is None
    p = tmp_path / "b.json"
    for text in (HUGE_INT, DEEP):
        p.write_text(text)
        with pytest.raises(ReportInputError) as err:
            load_baseline(p)
        _one_line(err, p, "not valid JSON")
    r = tmp_path / "results.jsonl"
    for text in (HUGE_INT, DEEP):
        r.write_text(text + "\n")
        with pytest.raises(ReportInputError) as err:
            report_results(r)
        _one_line(err, r, "not valid JSON")
