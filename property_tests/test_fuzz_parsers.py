"""Fuzzing every file parser (issue 12, bad input): a damaged file gives the documented
:class:`~hetnav.errors.HetnavError` subclass with a one-line message naming the file (and the
field or line), never a raw exception.

World JSON, configuration and suite TOML, map_server YAML and PGM, Moving AI maps and
scenarios, CARMEN logs, JSON scan sets, relations and trajectories, ``results.jsonl`` and the
report's JSON inputs. Weights files: ``test_fuzz_models.py``; the command line:
``test_fuzz_cli.py``. Damage kinds: :mod:`property_tests.fuzz_support`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from hetnav import config as cfgmod
from hetnav.errors import ConfigError, LogFormatError, MapFormatError, SpecError, UsageError
from hetnav.worldgen.spec import WorldSpec
from property_tests.fuzz_support import (
    TOML_LITERALS,
    YAML_LITERALS,
    awkward_json,
    byte_damage,
    expect_user_error,
    json_field_damage,
    line_value_damage,
    token_damage,
    toml_text,
)

REPO = Path(__file__).resolve().parents[1]
WORLD = REPO / "worlds" / "corridor-3.json"
WORLD_BYTES = WORLD.read_bytes()
WORLD_DOC = json.loads(WORLD_BYTES)


#: the parsers of small text files are cheap: four times the profile's examples
MORE = settings(max_examples=4 * settings.default.max_examples)
#: those that build a world or render a report section: half
FEWER = settings(max_examples=max(10, settings.default.max_examples // 2))


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """One folder per module; each example overwrites its file."""
    return tmp_path_factory.mktemp("fuzz")


def _write(path: Path, data: bytes | str) -> Path:
    path.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return path


def _not_a_file_cases(work: Path, name: str) -> list[Path]:
    """A missing file, a folder, an empty file."""
    missing = work / f"missing-{name}"
    folder = work / f"folder-{name}"
    folder.mkdir(exist_ok=True)
    empty = _write(work / f"empty-{name}", b"")
    return [missing, folder, empty]


# -- world JSON ------------------------------------------------------------------------------
@MORE
@given(byte_damage(WORLD_BYTES))
def test_world_bytes(work, data):
    p = _write(work / "world.json", data)
    expect_user_error(lambda: WorldSpec.load(p), SpecError, p)


@MORE
@given(json_field_damage(WORLD_DOC))
def test_world_fields(work, damage):
    text, key, typed = damage
    p = _write(work / "world.json", text)
    expect_user_error(lambda: WorldSpec.load(p), SpecError, p, *([key] if typed else []))


@pytest.mark.parametrize("path", [("extent", "x_max"), ("metrics", "geodesic_m"), ("walls",)])
def test_world_awkward_json(work, path):
    for text in awkward_json(WORLD_DOC, path):
        p = _write(work / "world.json", text)
        expect_user_error(lambda p=p: WorldSpec.load(p), SpecError, p)


def test_world_not_a_file(work):
    for p in _not_a_file_cases(work, "world.json"):
        assert expect_user_error(lambda p=p: WorldSpec.load(p), SpecError, p) is not None


# -- configuration TOML ----------------------------------------------------------------------
def _config_classes() -> list[type]:
    return [
        c
        for c in vars(cfgmod).values()
        if isinstance(c, type) and dataclasses.is_dataclass(c) and c.__module__ == cfgmod.__name__
    ]


def _as_toml(cls: type) -> str:
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        return list(v) if isinstance(v, tuple) else v

    return toml_text(plain(cls()))


CONFIG_TOML = {c.__name__: _as_toml(c) for c in _config_classes()}


def test_every_config_default_reads_back(work):
    for name, text in CONFIG_TOML.items():
        p = _write(work / f"{name}.toml", text)
        cls = getattr(cfgmod, name)
        assert cfgmod.load_toml(p, cls) == cls()


@MORE
@given(st.sampled_from(sorted(CONFIG_TOML)), st.data())
def test_config_values(work, name, data):
    text, key = data.draw(line_value_damage(CONFIG_TOML[name], "=", TOML_LITERALS))
    p = _write(work / "config.toml", text)
    cls = getattr(cfgmod, name)
    exc = expect_user_error(lambda: cfgmod.load_toml(p, cls), ConfigError, p)
    if exc is not None and "invalid TOML" not in str(exc):
        assert key in str(exc), str(exc)


@MORE
@given(st.sampled_from(sorted(CONFIG_TOML)), st.data())
def test_config_bytes(work, name, data):
    raw = data.draw(byte_damage(CONFIG_TOML[name].encode()))
    p = _write(work / "config.toml", raw)
    cls = getattr(cfgmod, name)
    expect_user_error(lambda: cfgmod.load_toml(p, cls), ConfigError, p)


def test_config_not_a_file(work):
    for p in _not_a_file_cases(work, "sim.toml")[:2]:
        assert expect_user_error(lambda p=p: cfgmod.load_toml(p), ConfigError, p) is not None


# -- suite TOML ------------------------------------------------------------------------------
SUITE_TOML = """\
name = "fuzz"
description = "a suite to damage"
configs = ["lidar", "fusion"]
repetitions = 2
seed = 1
baseline = "baseline.json"

[[worlds]]
file = "corridor-3.json"

[[worlds]]
generator = "corridor"
seeds = [100, 100]
params = { layout = "straight", length_m = 10.0, width_m = 2.0, doors = 0, alcoves = 0 }

[obstacles]
count = 1
kinds = ["box", "slab"]

[[obstacles.sweep]]
kind = "slab"
z_min_m = [0.02, 0.4]
height_m = 0.1

[episode]
depth = "noise_model"
timeout_s = 30.0
kinds = ["box"]

[fusion_eval]
sources = ["noise_model"]
frames = 2
"""


@pytest.fixture(scope="module")
def suite_dir(work) -> Path:
    d = work / "suite"
    d.mkdir()
    (d / "baseline.json").write_text('{"name": "b", "configs": {}}')
    return d


def test_the_suite_to_damage_is_valid(suite_dir):
    from hetnav.suite.spec import load_suite

    suite = load_suite(_write(suite_dir / "suite.toml", SUITE_TOML))
    assert len(suite.worlds) == 2 and suite.baseline == str(suite_dir / "baseline.json")


@FEWER
@given(st.data())
def test_suite_values(suite_dir, data):
    from hetnav.suite.spec import load_suite

    text, key = data.draw(line_value_damage(SUITE_TOML, "=", TOML_LITERALS))
    p = _write(suite_dir / "suite.toml", text)
    exc = expect_user_error(lambda: load_suite(p), ConfigError, p)
    if exc is not None and "invalid TOML" not in str(exc):
        assert key in str(exc) or "worlds[1]" in str(exc), str(exc)


@FEWER
@given(byte_damage(SUITE_TOML.encode()))
def test_suite_bytes(suite_dir, raw):
    from hetnav.suite.spec import load_suite

    p = _write(suite_dir / "suite.toml", raw)
    expect_user_error(lambda: load_suite(p), ConfigError, p)


def test_suite_not_a_file(work):
    from hetnav.suite.spec import load_suite

    for p in _not_a_file_cases(work, "suite.toml"):
        assert expect_user_error(lambda p=p: load_suite(p), ConfigError, p) is not None


# -- map_server YAML and PGM -----------------------------------------------------------------
def _map_files(folder: Path) -> tuple[Path, bytes, str]:
    """A small valid map: (YAML path, its PGM bytes, its YAML text)."""
    import numpy as np

    from hetnav.mapping.mapio import write_map
    from hetnav.types import OccupancyGrid, Pose2D

    lo = np.zeros((6, 8), dtype=np.float32)
    lo[0, :] = 4.0
    lo[2:4, 2:6] = -4.0
    y = write_map(OccupancyGrid(lo, 0.05, Pose2D(-1.0, 2.0)), folder / "m.yaml")
    return y, y.with_suffix(".pgm").read_bytes(), y.read_text()


@pytest.fixture(scope="module")
def map_dir(work) -> Path:
    d = work / "map"
    d.mkdir()
    _map_files(d)
    return d


def _ascii_pgm(binary: bytes) -> bytes:
    """The P2 (ASCII) form of a P5 image written by ``write_pgm``."""
    import tempfile

    from hetnav.mapping.mapio import read_pgm

    with tempfile.TemporaryDirectory() as t:
        img = read_pgm(_write(Path(t) / "a.pgm", binary))
    rows = "\n".join(" ".join(str(v) for v in row) for row in img)
    return f"P2\n# ascii\n{img.shape[1]} {img.shape[0]}\n255\n{rows}\n".encode()


_, MAP_PGM, MAP_YAML = _map_files(Path(__import__("tempfile").mkdtemp()))
MAP_PGM_ASCII = _ascii_pgm(MAP_PGM)


def _map_and_image(yaml_path: Path) -> tuple[Path, ...]:
    """The YAML and the image it names: an error about the image names the image."""
    try:
        image = yaml.safe_load(yaml_path.read_bytes()).get("image")
    except Exception:  # not YAML, not a mapping: only the YAML can be named
        return (yaml_path,)
    if not isinstance(image, str) or not image or "\x00" in image:
        return (yaml_path,)
    return (yaml_path, yaml_path.parent / image, (yaml_path.parent / image).resolve())


@MORE
@given(st.data())
def test_map_yaml_values(map_dir, data):
    from hetnav.mapping.mapio import read_map

    text, key = data.draw(line_value_damage(MAP_YAML, ":", YAML_LITERALS))
    p = _write(map_dir / "m.yaml", text)
    exc = expect_user_error(lambda: read_map(p), MapFormatError, _map_and_image(p))
    if exc is not None and "invalid YAML" not in str(exc) and str(p) in str(exc):
        assert key in str(exc) or "thresh" in str(exc), str(exc)


@MORE
@given(byte_damage(MAP_YAML.encode()))
def test_map_yaml_bytes(map_dir, raw):
    from hetnav.mapping.mapio import read_map

    p = _write(map_dir / "m.yaml", raw)
    expect_user_error(lambda: read_map(p), MapFormatError, _map_and_image(p))


@MORE
@given(st.sampled_from([MAP_PGM, MAP_PGM_ASCII]).flatmap(byte_damage))
def test_pgm_bytes(map_dir, raw):
    from hetnav.mapping.mapio import read_map, read_pgm

    p = _write(map_dir / "d.pgm", raw)
    expect_user_error(lambda: read_pgm(p), MapFormatError, p)
    y = _write(map_dir / "d.yaml", MAP_YAML.replace("m.pgm", "d.pgm"))
    expect_user_error(lambda: read_map(y), MapFormatError, p)


@FEWER
@given(st.binary(max_size=200).map(lambda b: b"\x89PNG\r\n\x1a\n" + b))
def test_map_png_image_bytes(map_dir, raw):
    from hetnav.mapping.mapio import read_map

    png = _write(map_dir / "i.png", raw)
    y = _write(map_dir / "i.yaml", MAP_YAML.replace("m.pgm", "i.png"))
    expect_user_error(lambda: read_map(y), MapFormatError, png)


def test_map_not_a_file(map_dir):
    from hetnav.mapping.mapio import read_map, read_pgm

    for p in _not_a_file_cases(map_dir, "x.yaml"):
        assert expect_user_error(lambda p=p: read_map(p), MapFormatError, p) is not None
    for p in _not_a_file_cases(map_dir, "x.pgm"):
        assert expect_user_error(lambda p=p: read_pgm(p), MapFormatError, p) is not None
    (map_dir / "folder.png").mkdir(exist_ok=True)
    for image in ("folder.png", "absent.pgm", "absent.png", "folder-x.pgm"):
        y = _write(map_dir / "y.yaml", MAP_YAML.replace("m.pgm", image))
        assert expect_user_error(lambda y=y: read_map(y), MapFormatError, image) is not None


# -- Moving AI maps and scenarios ------------------------------------------------------------
MOVINGAI_MAP = "type octile\nheight 3\nwidth 5\nmap\n..@..\n.@@T.\nS...G\n"
MOVINGAI_SCEN = (
    "version 1\n0\tm.map\t5\t3\t0\t0\t4\t2\t4.82842712\n1\tm.map\t5\t3\t0\t2\t4\t0\t5.0\n"
)


@MORE
@given(
    st.one_of(
        byte_damage(MOVINGAI_MAP.encode()), token_damage(MOVINGAI_MAP).map(lambda t: t[0].encode())
    )
)
def test_movingai_map(work, raw):
    from hetnav.planning.movingai import read_movingai_map

    p = _write(work / "m.map", raw)
    expect_user_error(lambda: read_movingai_map(p), MapFormatError, p)


@MORE
@given(
    st.one_of(
        byte_damage(MOVINGAI_SCEN.encode()),
        token_damage(MOVINGAI_SCEN).map(lambda t: t[0].encode()),
    )
)
def test_movingai_scenarios(work, raw):
    from hetnav.planning.movingai import read_scenarios

    p = _write(work / "m.map.scen", raw)
    expect_user_error(lambda: read_scenarios(p), MapFormatError, p)


def test_movingai_not_a_file(work):
    from hetnav.planning.movingai import read_movingai_map, read_scenarios

    for p in _not_a_file_cases(work, "x.map"):
        assert expect_user_error(lambda p=p: read_movingai_map(p), MapFormatError, p)
        assert expect_user_error(lambda p=p: read_scenarios(p), MapFormatError, p)


# -- laser logs: CARMEN, JSON scan sets, relations, trajectories -----------------------------
CARMEN = """\
# a tiny CARMEN log
PARAM robot_front_laser_max 81.9
ODOM 0.0 0.0 0.0 0.0 0.0 0.0 0.5 host 0.5
FLASER 5 1.0 2.0 81.83 3.5 4.0 0.0 0.0 0.0 0.0 0.0 0.0 1.0 host 1.0
ODOM 0.1 0.0 0.05 0.1 0.0 0.0 1.5 host 1.5
FLASER 5 1.1 2.1 3.1 3.4 3.9 0.1 0.0 0.05 0.1 0.0 0.05 2.0 host 2.0
"""
INTEL_DOC = {
    "map": {
        "1.0": {"x": 0.0, "y": 0.0, "theta": 0.0, "range": [1.0, 2.0, 81.83, 3.5]},
        "2.0": {"x": 0.1, "y": 0.0, "theta": 0.05, "range": [1.1, 2.1, 3.1, 3.4]},
    }
}
RELATIONS = "# t1 t2 x y z roll pitch yaw\n1.0 2.0 0.1 0.0 0.0 0.0 0.0 0.05\n"
TRAJECTORY = "# t x y theta\n1.0 0.0 0.0 0.0\n2.0 0.1 0.0 0.05\n"


def _log_readers():
    from hetnav.mapping.logs import read_carmen, read_relations, read_trajectory

    return {
        "log": (read_carmen, CARMEN),
        "rel": (read_relations, RELATIONS),
        "txt": (read_trajectory, TRAJECTORY),
    }


@MORE
@given(st.sampled_from(["log", "rel", "txt"]), st.data())
def test_text_logs(work, kind, data):
    reader, valid = _log_readers()[kind]
    raw = data.draw(
        st.one_of(byte_damage(valid.encode()), token_damage(valid).map(lambda t: t[0].encode()))
    )
    p = _write(work / f"damaged.{kind}", raw)
    expect_user_error(lambda: reader(p), LogFormatError, p)


@MORE
@given(json_field_damage(INTEL_DOC))
def test_scan_set_fields(work, damage):
    from hetnav.mapping.logs import read_log, read_trajectory

    text, key, typed = damage
    p = _write(work / "scans.json", text)
    expect_user_error(lambda: read_log(p), LogFormatError, p, *([key] if typed else []))
    expect_user_error(lambda: read_trajectory(p), LogFormatError, p)


@MORE
@given(st.text(max_size=12) | st.sampled_from(["nan", "inf", "-inf", "1e999", "1_0", " 1"]))
def test_scan_set_timestamps(work, key):
    from hetnav.mapping.logs import read_intel_json

    doc = {"map": {key: INTEL_DOC["map"]["1.0"], **INTEL_DOC["map"]}}
    p = _write(work / "scans.json", json.dumps(doc))
    log = None
    try:
        log = read_intel_json(p)
    except LogFormatError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)
    if log is not None:
        import numpy as np

        assert np.isfinite(log.stamps).all()


@MORE
@given(byte_damage(json.dumps(INTEL_DOC).encode()))
def test_scan_set_bytes(work, raw):
    from hetnav.mapping.logs import read_log

    p = _write(work / "scans.json", raw)
    expect_user_error(lambda: read_log(p), LogFormatError, p)


@pytest.mark.parametrize("path", [("map", "1.0", "x"), ("map", "1.0", "range"), ("map",)])
def test_scan_set_awkward_json(work, path):
    from hetnav.mapping.logs import read_log

    for text in awkward_json(INTEL_DOC, path):
        p = _write(work / "scans.json", text)
        expect_user_error(lambda p=p: read_log(p), LogFormatError, p)


def test_logs_not_a_file(work):
    from hetnav.mapping.logs import read_log

    for kind, (reader, _) in _log_readers().items():
        for p in _not_a_file_cases(work, f"x.{kind}"):
            assert expect_user_error(lambda p=p, r=reader: r(p), LogFormatError, p)
    for p in _not_a_file_cases(work, "x.json"):
        assert expect_user_error(lambda p=p: read_log(p), LogFormatError, p)


# -- results.jsonl and the report's inputs ---------------------------------------------------
RESULT_LINES = [
    {
        "id": "w/lidar/r000",
        "status": "ok",
        "config": "lidar",
        "world": "w",
        "log": "a.json",
        "outcome": "success",
        "success": True,
        "collision": False,
        "obstacles": [],
    },
    {"id": "w/lidar/r001", "status": "error", "error": "SimulationError: x", "attempt": 1},
]
RESULTS = "".join(json.dumps(d) + "\n" for d in RESULT_LINES)


@st.composite
def results_damage(draw) -> bytes:
    """results.jsonl with its bytes damaged, or one line's drawn field replaced."""
    if draw(st.booleans()):
        return draw(byte_damage(RESULTS.encode()))
    k = draw(st.sampled_from(range(len(RESULT_LINES))))
    text, _, _ = draw(json_field_damage(RESULT_LINES[k]))
    lines = [json.dumps(d) for d in RESULT_LINES]
    lines[k] = text
    return ("\n".join(lines) + "\n").encode()


AWKWARD_RESULTS = ["9" * 5000, "[" * 5000 + "]" * 5000, '{"id": "a", "status": NaN}', "[]"]


@MORE
@given(results_damage())
def test_results_jsonl(work, raw):
    from hetnav.report.html import ReportInputError
    from hetnav.report.html import read_results as report_results
    from hetnav.suite.runner import read_results

    p = _write(work / "results.jsonl", raw)
    expect_user_error(lambda: read_results(p), UsageError, p)
    expect_user_error(lambda: report_results(p), ReportInputError, p)


def test_results_jsonl_awkward_lines_in_the_report(work):
    from hetnav.report.html import ReportInputError
    from hetnav.report.html import read_results as report_results

    for line in AWKWARD_RESULTS:
        p = _write(work / "results.jsonl", line + "\n")
        assert expect_user_error(lambda p=p: report_results(p), ReportInputError, p)


def test_results_jsonl_awkward_lines_in_the_runner(work):
    from hetnav.suite.runner import read_results

    for line in AWKWARD_RESULTS:
        p = _write(work / "results.jsonl", line + "\n")
        expect_user_error(lambda p=p: read_results(p), UsageError, p)
    folder = work / "results-folder.jsonl"
    folder.mkdir(exist_ok=True)
    assert expect_user_error(lambda: read_results(folder), UsageError, folder)


REPORT_SUITE = {
    "name": "s",
    "description": "d",
    "configs": ["lidar"],
    "worlds": ["w"],
    "baseline": "baseline.json",
    "episodes": [{"id": "w/lidar/r000", "config": "lidar"}],
}
REPORT_BASELINE = {"name": "b", "configs": {"lidar": {"success_rate": 0.5, "episodes": 1}}}
REPORT_HEIGHTS = [
    {
        "config": "lidar",
        "kind": "slab",
        "bin": "0.00-0.10",
        "z_lo_m": 0.0,
        "z_hi_m": 0.1,
        "relation": "across",
        "n": 4,
        "detection_rate": 0.5,
        "detection_lo": 0.2,
        "detection_hi": 0.8,
        "collision_rate": 0.5,
        "collision_lo": 0.2,
        "collision_hi": 0.8,
        "min_clearance_m": 0.05,
        "obstacle_error_m": 0.1,
    },
]
REPORT_FUSION = {
    "sources": {
        "noise_model": {
            "bins": [
                {
                    "distance_m": 1.0,
                    "n": 3,
                    "camera_err_m": {"mean": 0.1, "std": 0.01, "p25": 0.05, "p75": 0.15},
                },
            ]
        }
    },
    "clouds": [
        {
            "source": "noise_model",
            "kind": "person",
            "distance_m": 1.0,
            "fused": [[1.0, 0.0, 0.0], [1.0, 0.1, 0.1]],
            "gt": [[1.0, 0.0, 0.0]],
        }
    ],
}


@pytest.fixture(scope="module")
def report_dir(work) -> Path:
    d = work / "report"
    (d / "fusion").mkdir(parents=True)
    _write(d / "suite.json", json.dumps(REPORT_SUITE))
    _write(d / "baseline.json", json.dumps(REPORT_BASELINE))
    _write(d / "results.jsonl", json.dumps(RESULT_LINES[1] | {"id": "w/lidar/r000"}) + "\n")
    return d


@FEWER
@given(st.sampled_from(["suite.json", "baseline.json"]), st.data())
def test_report_json_inputs(report_dir, name, data):
    from hetnav.report.html import write_report

    doc = REPORT_SUITE if name == "suite.json" else REPORT_BASELINE
    text = data.draw(
        st.one_of(
            json_field_damage(doc).map(lambda d: d[0].encode()),
            byte_damage(json.dumps(doc).encode()),
        )
    )
    p = _write(report_dir / name, text)
    try:
        expect_user_error(lambda: write_report(report_dir), UsageError, p)
    finally:
        _write(report_dir / name, json.dumps(doc))


@FEWER
@given(st.sampled_from(["heights", "fusion"]), st.data())
def test_report_sections(report_dir, name, data):
    from hetnav.report.html import _fusion_section, _heights_section

    doc, rel, read = {
        "heights": (REPORT_HEIGHTS, "heights_bins.json", _heights_section),
        "fusion": (REPORT_FUSION, "fusion/fusion_eval.json", _fusion_section),
    }[name]
    text = data.draw(
        json_field_damage(doc).map(lambda d: d[0].encode()) | byte_damage(json.dumps(doc).encode())
    )
    p = _write(report_dir / rel, text)
    try:
        expect_user_error(lambda: read(report_dir), UsageError, p)
    finally:
        (report_dir / rel).unlink()
