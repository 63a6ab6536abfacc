"""Faults the closed loop must survive (hetnav.faults), each a real short episode: missing
camera frames, NaN or dropped LiDAR beams, odometry slip bursts, a kidnapping, empty
segmentation, an obstacle that moves after its detection.

Each test states the outcomes the fault allows, checks that the fault really happened (the
log's ``faults`` counts it), that the episode ended by itself within its time limit and its
wall-time bound, and that faulted episodes are as deterministic as any other.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from hetnav.config import EpisodeConfig, SimConfig, from_mapping
from hetnav.episode import CAUSES, OUTCOMES, EpisodeLog, run_episode
from hetnav.errors import ConfigError, UsageError
from hetnav.faults import FaultConfig, parse_fault_items

WORLDS = Path(__file__).resolve().parents[2] / "worlds"
#: every episode here has this time limit [simulated s] (the corridors take 41-45 s)
TIMEOUT_S = 90.0
#: and must end within this much wall time [s] (about 1 s for LiDAR, 5 s for fusion here)
WALL_LIMIT_S = 120.0
#: obstacles the LiDAR's plane crosses: the LiDAR-only episodes then succeed without faults
IN_BAND = ("box", "person", "chair", "table")
LIDAR = dict(sensors="lidar", kinds=IN_BAND)
#: the camera configurations: ground-truth labels and the depth-noise model, at 256 x 128
FUSION = dict(
    sensors="fusion",
    segmentation="ground_truth",
    depth="noise_model",
    camera_width=256,
    camera_height=128,
)


def _episode(world: str, seed: int, faults: dict, cache: Path, **settings) -> EpisodeLog:
    """One episode with the ground-truth map; checks what every faulted episode must hold."""
    cfg = EpisodeConfig(map="ground_truth", timeout_s=TIMEOUT_S, faults=faults, **settings)
    t0 = time.perf_counter()
    log = run_episode(WORLDS / f"{world}.json", cfg, seed, cache_dir=cache)
    wall = time.perf_counter() - t0
    assert log.outcome in OUTCOMES
    assert (log.cause is None) == log.success
    assert log.cause is None or log.cause in CAUSES
    assert log.time_s <= TIMEOUT_S + 1e-9, log.summary_line()
    assert wall < WALL_LIMIT_S, f"{wall:.1f} s: {log.summary_line()}"
    assert log.faults["config"] == FaultConfig(**faults).changed()
    assert log.settings["faults"] == dataclasses.asdict(FaultConfig(**faults))
    json.dumps(log.to_dict(), allow_nan=True)  # serialisable, faults and all
    return log


def _allowed(log: EpisodeLog, allowed: set[tuple[str, str | None]]) -> None:
    assert (log.outcome, log.cause) in allowed, log.summary_line()


# -- the sensors ------------------------------------------------------------------------------


def test_nan_beams_are_no_returns_and_the_loop_succeeds(map_cache):
    # allowed: success. 10 % of the beams NaN, then 10 % no return (inf), drawn alike
    nan = _episode("corridor-7", 0, {"lidar_nan_p": 0.1}, map_cache, **LIDAR)
    _allowed(nan, {("success", None)})
    n = nan.faults["lidar"]
    assert n["scans"] > 300 and n["dropped"] == 0
    assert 0.09 < n["nan"] / n["beams"] < 0.11
    drop = _episode("corridor-7", 0, {"lidar_drop_p": 0.1}, map_cache, **LIDAR)
    _allowed(drop, {("success", None)})
    assert drop.faults["lidar"]["dropped"] == n["nan"] and drop.faults["lidar"]["nan"] == 0
    # the same beams, NaN or inf: every consumer (AMCL, clustering, carving, the match
    # check) reads a NaN as no return, so the two episodes are one
    assert nan.trajectory == drop.trajectory
    assert nan.plans == drop.plans


def test_nan_and_dropped_beams_together(map_cache):
    # allowed: success
    log = _episode("corridor-3", 0, {"lidar_nan_p": 0.1, "lidar_drop_p": 0.1}, map_cache, **LIDAR)
    _allowed(log, {("success", None)})
    f = log.faults["lidar"]
    assert 0.18 < (f["nan"] + f["dropped"]) / f["beams"] < 0.22
    assert log.detected == log.new_obstacles == 2


def test_missing_camera_frames(map_cache):
    # allowed: success. A fifth of the camera frames never arrive: the fuser runs on the
    # scan alone in those steps
    log = _episode("corridor-7", 0, {"camera_drop_p": 0.2}, map_cache, **FUSION)
    _allowed(log, {("success", None)})
    c = log.faults["camera"]
    assert c["frames"] > 150
    assert 0.12 < c["dropped"] / c["frames"] < 0.28
    assert log.detected == 2
    # every frame that arrived is segmented, but for one that arrives with the step that
    # reaches the goal: the loop ends there, before perceiving it
    arrived = c["frames"] - c["dropped"]
    assert log.timings_ms["segmentation"]["calls"] in (arrived, arrived - 1)


def test_odometry_slip_bursts(map_cache):
    # allowed: success (AMCL corrects the odometry with the scans)
    faults = {"odom_slip_rate_hz": 0.2, "odom_slip_scale": 2.0, "odom_slip_yaw_rad_s": 0.3}
    log = _episode("corridor-7", 0, faults, map_cache, **LIDAR)
    _allowed(log, {("success", None)})
    s = log.faults["odom_slip"]
    assert len(s["bursts"]) >= 3 and s["steps"] >= 30
    assert all(0.5 <= d <= 1.5 for _, d in s["bursts"])
    assert log.amcl_max_m < 0.5


# -- the world --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kidnap, expect",
    [
        # carried 1 m along its heading: the scan still fits the map nearby, and AMCL
        # pulls the estimate over
        ({"kidnap_dx_m": 1.0}, "success"),
        # turned by 1.5 rad: the scan no longer matches the map at the estimate
        ({"kidnap_dyaw_rad": 1.5}, "localization_lost"),
    ],
    ids=["moved-1m", "turned-1.5rad"],
)
def test_kidnapping(kidnap, expect, map_cache):
    # allowed: success, or localization_lost (cause localization)
    log = _episode("office-3", 0, {"kidnap_at_s": 10.0, **kidnap}, map_cache, **LIDAR)
    _allowed(log, {("success", None), ("localization_lost", "localization")})
    assert log.outcome == expect, log.summary_line()
    k = log.faults["kidnap"]
    assert k["t"] == pytest.approx(10.0) and k["scale"] == 1.0
    # the true pose jumps at the kidnapping; the odometry does not notice
    t = np.asarray(log.trajectory["t"])
    truth = np.asarray(log.trajectory["truth"])
    i = int(np.searchsorted(t, k["t"] + 1e-9))
    jump = np.asarray(truth[i]) - np.asarray(truth[i - 1])
    assert math.hypot(jump[0], jump[1]) > 0.9 * math.hypot(
        kidnap.get("kidnap_dx_m", 0.0), kidnap.get("kidnap_dy_m", 0.0)
    )
    if expect == "success":
        e = np.hypot(*(np.asarray(log.trajectory["estimate"])[:, :2] - truth[:, :2]).T)
        assert e[i] > 0.5 and e[-1] < 0.2  # off by the kidnapping, then recovered
    else:
        assert "has not matched the map" in log.cause_detail
        assert log.time_s < 15.0  # noticed within lost_updates scans of the kidnapping


@pytest.mark.parametrize(
    "world, kidnap, scale",
    [
        ("office-3", {"kidnap_dx_m": 1.5}, 0.75),  # 1.5 m ahead is in a wall: 1.125 m
        ("corridor-7", {"kidnap_dy_m": 5.0}, None),  # 5 m to the left is outside: none fits
    ],
    ids=["shortened", "skipped"],
)
def test_a_kidnapping_into_geometry_is_shortened_or_skipped(world, kidnap, scale, map_cache):
    # allowed: success, localization_lost (cause localization), or a collision the wrong
    # estimate caused (cause localization: set down 5 cm from a wall, the robot touches it
    # before lost_updates scans have disagreed with the map)
    log = _episode(world, 0, {"kidnap_at_s": 10.0, **kidnap}, map_cache, **LIDAR)
    _allowed(
        log,
        {
            ("success", None),
            ("localization_lost", "localization"),
            ("collision", "localization"),
        },
    )
    k = log.faults["kidnap"]
    if scale is None:
        assert k["skipped"] == "no target pose fits the world" and "to" not in k
        assert log.outcome == "success"  # nothing happened
    else:
        assert k["scale"] == scale
        moved = math.hypot(k["to"][0] - k["from"][0], k["to"][1] - k["from"][1])
        assert moved == pytest.approx(scale * 1.5, abs=1e-4)


def test_empty_segmentation_leaves_the_lidar(map_cache):
    # allowed: success (both new obstacles cross the scan plane: the LiDAR still sees them)
    log = _episode("corridor-7", 0, {"seg_empty_from_s": 0.0}, map_cache, **FUSION)
    _allowed(log, {("success", None)})
    assert log.faults["seg_empty"]["frames"] > 150
    assert log.detected == 2
    assert all(o["detected_by"] == "lidar" for o in log.obstacles)


def test_empty_segmentation_misses_what_only_the_camera_sees(map_cache):
    # allowed: success, or a collision with an obstacle no belief lay on (perception_miss).
    # Seed 2 places a low obstacle below the scan plane, which fusion avoids (and collides
    # here): without segmentation nothing can see it
    unfaulted = run_episode(
        WORLDS / "corridor-7.json",
        EpisodeConfig(map="ground_truth", timeout_s=TIMEOUT_S, **FUSION),
        2,
        cache_dir=map_cache,
    )
    assert unfaulted.outcome == "success", unfaulted.summary_line()
    log = _episode("corridor-7", 2, {"seg_empty_from_s": 0.0}, map_cache, **FUSION)
    _allowed(log, {("success", None), ("collision", "perception_miss")})
    assert log.outcome == "collision"
    hit = next(o for o in log.obstacles if o["index"] == log.collided_with)
    assert hit["z_max_m"] < SimConfig().lidar.height_m  # below the LiDAR's plane
    assert log.faults["seg_empty"]["frames"] > 0


@pytest.mark.parametrize("bearing", [90.0, 0.0], ids=["aside", "ahead"])
def test_an_obstacle_moves_after_its_detection(bearing, map_cache):
    # allowed: success, or no_path (cause planning). The stale footprint must leave the
    # costmap once the LiDAR sees free space there
    faults = {"move_obstacle_after_s": 0.5, "move_obstacle_m": 1.0}
    faults["move_obstacle_bearing_deg"] = bearing
    log = _episode("corridor-7", 0, faults, map_cache, **LIDAR)
    _allowed(log, {("success", None), ("no_path", "planning")})
    m = log.faults["move_obstacle"]
    assert "to" in m, m
    assert m["t"] >= m["detected_t"] + 0.5
    assert math.hypot(m["to"][0] - m["from"][0], m["to"][1] - m["from"][1]) == pytest.approx(
        1.0, abs=1e-3
    )
    assert m["path_after_m"] is not None  # the move left a way through
    assert m["stale_cleared_t"] is not None and m["stale_cleared_t"] - m["t"] < 5.0
    # the truth moved with it: the obstacle's record is where it is now
    o = next(o for o in log.obstacles if o["index"] == m["index"])
    assert [o["spec"]["x"], o["spec"]["y"]] == m["to"]
    assert not log.collision


# -- determinism, and the faults off -------------------------------------------------------------


def test_the_same_faulted_episode_twice_is_the_same_log(map_cache):
    faults = {
        "camera_drop_p": 0.2,
        "lidar_nan_p": 0.05,
        "lidar_drop_p": 0.05,
        "odom_slip_rate_hz": 0.2,
        "odom_slip_yaw_rad_s": 0.2,
        "seg_empty_from_s": 30.0,
        "move_obstacle_after_s": 0.5,
        "kidnap_at_s": 25.0,
        "kidnap_dx_m": 0.5,
    }
    a = _episode("corridor-7", 0, faults, map_cache, **FUSION)
    b = _episode("corridor-7", 0, faults, map_cache, **FUSION)
    assert a.to_dict(timings=False) == b.to_dict(timings=False)
    for key in ("camera", "lidar", "odom_slip", "kidnap", "seg_empty", "move_obstacle"):
        assert a.faults[key], key


def test_without_faults_the_log_has_no_trace_of_them(map_cache):
    cfg = EpisodeConfig(sensors="lidar", map="ground_truth", timeout_s=10.0)
    log = run_episode(WORLDS / "corridor-7.json", cfg, 1, cache_dir=map_cache)
    d = log.to_dict()
    assert "faults" not in d and "faults" not in d["settings"]
    assert EpisodeLog.from_dict(json.loads(json.dumps(d))).faults == {}
    # FaultConfig() is all off, and a mapping of its fields is the same config
    assert not FaultConfig().active
    assert EpisodeConfig(faults={}) == EpisodeConfig() == EpisodeConfig(faults=None)
    assert EpisodeConfig(faults={"lidar_nan_p": 0.1}).faults == FaultConfig(lidar_nan_p=0.1)


# -- configuration --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "faults, needle",
    [
        ({"camera_drop_p": 1.5}, "faults.camera_drop_p: must be in [0, 1]"),
        ({"lidar_nan_p": 0.6, "lidar_drop_p": 0.6}, "lidar_nan_p + lidar_drop_p"),
        ({"odom_slip_duration_s": 0.0}, "odom_slip_duration_s: must be > 0"),
        ({"kidnap_at_s": math.nan}, "kidnap_at_s: must be finite"),
        ({"camera_drop": 0.2}, "faults.camera_drop: unknown fault"),
        ({"lidar_nan_p": "lots"}, "lidar_nan_p: must be a number"),
    ],
)
def test_bad_faults_are_rejected(faults, needle):
    with pytest.raises(ValueError) as info:
        EpisodeConfig(faults=faults)
    assert needle in str(info.value)


def test_faults_in_a_suite_toml_table():
    cfg = from_mapping(EpisodeConfig, {"faults": {"kidnap_at_s": 5}}, "s.toml", "episode.")
    assert cfg.faults == FaultConfig(kidnap_at_s=5.0)
    with pytest.raises(ConfigError, match=r"s\.toml: episode\.faults\.camera_drop_p: must be"):
        from_mapping(EpisodeConfig, {"faults": {"camera_drop_p": 3}}, "s.toml", "episode.")


def test_parse_fault_items():
    assert parse_fault_items(["camera_drop_p=0.2", "kidnap_at_s = 5"]) == FaultConfig(
        camera_drop_p=0.2, kidnap_at_s=5.0
    )
    assert parse_fault_items(None) == FaultConfig()
    for bad in ("camera_drop_p", "nope=1", "lidar_nan_p=x", "lidar_nan_p=2"):
        with pytest.raises(UsageError) as info:
            parse_fault_items([bad])
        assert str(info.value).startswith("--fault: ") and "\n" not in str(info.value)


@pytest.mark.parametrize(
    "item, needle",
    [
        ("camera_drop_p=2", "camera_drop_p: must be in [0, 1]"),
        ("bogus=1", "unknown fault 'bogus'"),
        ("lidar_nan_p", "expected NAME=VALUE"),
        ("kidnap_at_s=soon", "expected a number"),
    ],
)
def test_hetnav_run_bad_fault_is_one_line(item, needle, tmp_path, capsys):
    import sys

    from hetnav.cli import main

    argv = ["run", str(WORLDS / "corridor-7.json"), "--fault", item, "--out", str(tmp_path / "x")]
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    assert info.value.code == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("hetnav: error: --fault: ") and needle in err
    assert not (tmp_path / "x").exists()


def test_hetnav_run_with_faults(cli, tmp_path, map_cache):
    out = tmp_path / "run"
    faults = ["--fault", "lidar_nan_p=0.1", "--fault", "odom_slip_rate_hz=0.2"]
    world = str(WORLDS / "corridor-7.json")
    opts = ["--config", "lidar", "--map", "ground_truth", "--seed", "1"]
    rc, so, se = cli("run", world, *opts, *faults, "--cache", str(map_cache), "--out", str(out))
    assert rc == 0, se
    d = json.loads((out / "episode.json").read_text())
    assert d["faults"]["config"] == {"lidar_nan_p": 0.1, "odom_slip_rate_hz": 0.2}
    assert d["faults"]["lidar"]["nan"] > 0
