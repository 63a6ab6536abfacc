"""Log readers: CARMEN, the Intel scan set, relations, trajectories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hetnav.errors import LogFormatError
from hetnav.mapping.logs import (
    LaserGeometry,
    read_carmen,
    read_intel_json,
    read_log,
    read_relations,
    read_trajectory,
    write_trajectory,
)

CARMEN = """# a hand-written CARMEN log
PARAM robot_front_laser_max 81.9 nohost 0
ODOM 0 0 0 0 0 0 0.000246 pippo 0.000246
FLASER 3 1.5 81.83 2.25 9 9 9 0.1 0.2 0.3 10.5 pippo 10.5
NEFF 15
ODOM 0.5 0 0.1 0.2 0 0 11.0 pippo 11.0
FLASER 3 1.0 1.1 1.2 9 9 9 0.6 0.25 -0.1 11.25 pippo 11.25
"""


def test_carmen_scans_odometry_and_stream(tmp_path: Path) -> None:
    p = tmp_path / "a.log"
    p.write_text(CARMEN)
    log = read_carmen(p)
    assert len(log) == 2
    np.testing.assert_array_equal(log.stamps, [10.5, 11.25])
    np.testing.assert_array_equal(log.odometry, [[0.1, 0.2, 0.3], [0.6, 0.25, -0.1]])
    np.testing.assert_array_equal(log.ranges[0], np.array([1.5, np.inf, 2.25], dtype=np.float32))
    np.testing.assert_array_equal(log.odometry_stream[:, 0], [0.000246, 11.0])
    # GMapping's convention: beams fov / n apart from -90 deg
    s = log.scan(1)
    np.testing.assert_allclose(np.degrees(s.angles), [-90.0, -30.0, 30.0])
    assert s.stamp == 11.25 and s.range_max == 80.0


def test_carmen_geometry_can_be_given(tmp_path: Path) -> None:
    p = tmp_path / "a.log"
    p.write_text(CARMEN)
    log = read_carmen(p, LaserGeometry(angle_min_deg=-45.0, fov_deg=90.0, range_max_m=2.0))
    np.testing.assert_allclose(np.degrees(log.scan(0).angles), [-45.0, -15.0, 15.0])
    assert np.isinf(log.ranges[0, 2])  # 2.25 >= range_max_m


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("FLASER", "without a beam count"),
        ("FLASER x 1 2", "beam count is not an integer"),
        ("FLASER 0 0 0 0 0 0 0 0", "must be >= 1"),
        ("FLASER 3 1 2 3 0 0 0 0 0 0", "needs at least 12 fields"),
        ("FLASER 3 1 2 oops 0 0 0 0 0 0 1.0 h 1.0", "field 5 is not a number: 'oops'"),
        ("FLASER 3 1 -2 3 0 0 0 0 0 0 1.0 h 1.0", "negative range"),
        ("FLASER 3 1 nan 3 0 0 0 0 0 0 1.0 h 1.0", "not finite"),
        ("FLASER 2 1 2 0 0 0 0 0 0 1.0 h 1.0", "has 2 beams, earlier scans had 3"),
        ("ODOM 1 2 3", "ODOM needs"),
    ],
)
def test_malformed_carmen_lines_name_the_line(tmp_path: Path, line: str, words: str) -> None:
    p = tmp_path / "bad.log"
    p.write_text("FLASER 3 1 2 3 0 0 0 0 0 0 1.0 h 1.0\n# comment\n" + line + "\n")
    with pytest.raises(LogFormatError) as exc:
        read_carmen(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}:3: ") and words in msg and "\n" not in msg


def test_carmen_without_scans_or_file(tmp_path: Path) -> None:
    p = tmp_path / "odom.log"
    p.write_text("ODOM 0 0 0 0 0 0 1.0 h 1.0\n")
    with pytest.raises(LogFormatError, match="no FLASER lines"):
        read_carmen(p)
    with pytest.raises(LogFormatError, match="missing.log: no such file"):
        read_carmen(tmp_path / "missing.log")


def _json(tmp_path: Path, doc: object, name: str = "s.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def test_intel_json_sorted_by_time(tmp_path: Path) -> None:
    doc = {
        "map": {
            "20.5": {"x": 1.0, "y": 2.0, "theta": 0.5, "range": [1.0, 81.83]},
            "10.25": {"x": 0.0, "y": 0.0, "theta": 0.0, "range": [2.0, 3.0]},
        }
    }
    log = read_log(_json(tmp_path, doc))
    np.testing.assert_array_equal(log.stamps, [10.25, 20.5])
    np.testing.assert_array_equal(log.odometry[1], [1.0, 2.0, 0.5])
    assert np.isinf(log.ranges[1, 1]) and log.ranges.dtype == np.float32


@pytest.mark.parametrize(
    ("doc", "words"),
    [
        ([1, 2], 'expected an object with a "map"'),
        ({"map": {}}, "holds no scans"),
        ({"map": {"abc": {}}}, 'map["abc"]: key is not a timestamp'),
        ({"map": {"1.0": {"x": 0, "y": 0, "range": [1]}}}, 'map["1.0"].theta: must be a finite'),
        (
            {"map": {"1.0": {"x": 0, "y": 0, "theta": 0, "range": []}}},
            ".range: must be a non-empty",
        ),
        ({"map": {"1.0": {"x": 0, "y": 0, "theta": 0, "range": [1, "a"]}}}, "non-number"),
        ({"map": {"1.0": {"x": 0, "y": 0, "theta": 0, "range": [-1]}}}, "finite and >= 0"),
    ],
)
def test_malformed_json_names_the_key(tmp_path: Path, doc: object, words: str) -> None:
    p = _json(tmp_path, doc)
    with pytest.raises(LogFormatError) as exc:
        read_intel_json(p)
    assert str(exc.value).startswith(str(p)) and words in str(exc.value)


def test_invalid_json_names_the_line(tmp_path: Path) -> None:
    p = tmp_path / "b.json"
    p.write_text('{"map":\n {"1": }\n}')
    with pytest.raises(LogFormatError, match=r"b.json:2: invalid JSON"):
        read_intel_json(p)


def test_relations_and_their_errors(tmp_path: Path) -> None:
    p = tmp_path / "r.relations"
    p.write_text("1.0 2.0 0.5 -0.1 0 0 0 0.25\n\n3 4 1 2 0 0 0\n")
    with pytest.raises(LogFormatError, match=r"r.relations:3: a relation needs 8 fields"):
        read_relations(p)
    p.write_text("1.0 2.0 0.5 -0.1 0 0 0 0.25\n")
    (rel,) = read_relations(p)
    assert (rel.t1, rel.t2, rel.delta) == (1.0, 2.0, (0.5, -0.1, 0.25))


def test_trajectory_round_trip(tmp_path: Path) -> None:
    stamps = np.array([976052890.244111, 976052892.4424])
    poses = np.array([[0.1, -2.5, 3.0], [1e-7, 5.0, -3.14]])
    write_trajectory(tmp_path / "t.txt", stamps, poses)
    s, p = read_trajectory(tmp_path / "t.txt")
    np.testing.assert_allclose(s, stamps, atol=5e-7)
    np.testing.assert_allclose(p, poses, atol=1e-6)
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    with pytest.raises(LogFormatError, match=r"bad.txt:1: expected 't x y theta'"):
        read_trajectory(tmp_path / "bad.txt")


def test_the_intel_files(intel_dir: Path) -> None:
    raw = read_intel_json(intel_dir / "intel_gfs.raw_odometry.json")
    gm = read_intel_json(intel_dir / "intel_corrected_log.gmapping_poses.json")
    carmen = read_carmen(intel_dir / "intel.gfs.log")
    assert len(raw) == len(gm) == len(carmen) == 910
    assert raw.ranges.shape == (910, 180)
    np.testing.assert_array_equal(raw.stamps, gm.stamps)
    np.testing.assert_array_equal(raw.ranges, gm.ranges)  # SOURCES: range arrays identical
    # the CARMEN log holds the same scans with GMapping's corrected poses and times
    # relative to the log's start, in the order GMapping wrote them (a few scans out of time
    # order: the reader keeps file order)
    order = np.argsort(carmen.stamps, kind="stable")
    assert 0 < (order != np.arange(910)).sum() <= 10
    c_r, c_o = carmen.ranges[order], carmen.odometry[order]
    np.testing.assert_array_equal(np.isinf(c_r), np.isinf(raw.ranges))
    fin = np.isfinite(raw.ranges)
    np.testing.assert_allclose(c_r[fin], raw.ranges[fin], atol=1e-4)
    np.testing.assert_allclose(c_o[:, :2], gm.odometry[:, :2], atol=1e-3)
    # raw odometry drifts to about (-50.7, -36.0) m
    np.testing.assert_allclose(raw.odometry[-1, :2], [-50.7, -36.0], atol=0.1)
    assert len(read_relations(intel_dir / "intel.relations")) == 2984
