"""Closed-loop episodes (hetnav.episode): determinism, the oracle on every canonical world, the
outcomes and their causes, and the paper's point on an obstacle below the scan plane."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from hetnav.config import EpisodeConfig
from hetnav.episode import CAUSES, OUTCOMES, EpisodeLog, run_episode
from hetnav.worldgen.spec import Obstacle, WorldSpec

WORLDS = Path(__file__).resolve().parents[2] / "worlds"
CANONICAL = sorted(p.stem for p in WORLDS.glob("*.json"))
RESULT_KEYS = ("success", "collision", "spl", "barn_score", "cause", "config", "world", "seed")


@pytest.fixture(scope="module")
def cache(map_cache) -> Path:
    return map_cache


@pytest.fixture(scope="module")
def models():
    from hetnav.episode import _load_models

    return _load_models(EpisodeConfig(), None)


def _world(name: str) -> WorldSpec:
    return WorldSpec.load(WORLDS / f"{name}.json")


def _check_log(log: EpisodeLog) -> None:
    d = log.summary()
    for k in RESULT_KEYS:
        assert k in d
    assert log.outcome in OUTCOMES
    assert (log.cause is None) == log.success
    assert log.cause is None or log.cause in CAUSES
    assert 0.0 <= log.spl <= 1.0 and 0.0 <= log.barn_score <= 0.5
    json.dumps(log.to_dict())  # serialisable


def test_same_seed_same_log_with_the_trained_nets(cache, models, monkeypatch):
    """And the same log whether the depth net runs beside segmentation on its own thread (one
    torch thread, as in suites) or after it on the loop's."""
    import torch

    import hetnav.episode as episode_module

    # 25 simulated seconds: past the first obstacle's detection and the replan around it
    cfg = EpisodeConfig(
        sensors="fusion", camera_width=256, camera_height=128, map="ground_truth", timeout_s=25.0
    )
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        side_by_side = episode_module._TrackerPerception._side_by_side()  # two cores or more
        a = run_episode(_world("corridor-7"), cfg, 3, cache_dir=cache, models=models)
        with monkeypatch.context() as m:
            m.setattr(
                episode_module._TrackerPerception, "_side_by_side", staticmethod(lambda: False)
            )
            b = run_episode(_world("corridor-7"), cfg, 3, cache_dir=cache, models=models)
    finally:
        torch.set_num_threads(before)
    if side_by_side:
        assert "depth_net" in a.timings_ms  # it did run on the helper thread
    assert "depth_net" not in b.timings_ms
    _check_log(a)
    assert a.to_dict(timings=False) == b.to_dict(timings=False)
    assert a.trajectory["t"], "the episode took no step"
    assert a.replans >= 1 and a.detected >= 1, a.summary_line()
    assert a.stand_ins == ["map: ground-truth LiDAR-plane map"]
    # a different seed is a different episode
    c = run_episode(_world("corridor-7"), cfg, 4, cache_dir=cache, models=models)
    assert c.obstacles != a.obstacles


def test_the_episode_chooses_the_depth_post_processing(cache, models):
    """``depth_post_process``: the weights' mirrored post-processing where they were
    calibrated with it (the shipped ones are), off when the episode says so, and never on for
    weights calibrated without it (distilled ones, which give its output in one pass)."""
    depth = models["depth"]
    seen = []

    class Spy:
        sigma_m = depth.sigma_m

        def __init__(self, post_process: bool) -> None:
            self.post_process = post_process

        def predict(self, rgb, **kw):
            seen.append(kw.get("post_process"))
            return depth.predict(rgb, **kw)

    assert depth.post_process  # the shipped weights are calibrated with it
    for calibrated_with, choice in ((True, True), (True, False), (False, True)):
        cfg = EpisodeConfig(
            sensors="fusion",
            camera_width=256,
            camera_height=128,
            map="ground_truth",
            timeout_s=1.0,
            depth_post_process=choice,
        )
        seen.clear()
        spy = Spy(calibrated_with)
        run_episode(_world("corridor-7"), cfg, 3, cache_dir=cache, models={**models, "depth": spy})
        assert seen and set(seen) == {calibrated_with and choice}


@pytest.mark.parametrize("name", CANONICAL)
def test_oracle_succeeds_on_every_canonical_world(name, cache):
    cfg = EpisodeConfig(sensors="oracle", map="ground_truth")
    log = run_episode(_world(name), cfg, 0, cache_dir=cache)
    _check_log(log)
    assert log.outcome == "success", log.summary_line()
    assert log.new_obstacles >= 1, log.notes
    assert log.spl > 0.8


def test_oracle_succeeds_on_the_slam_map(cache):
    log = run_episode(_world("corridor-3"), EpisodeConfig(sensors="oracle"), 1, cache_dir=cache)
    assert log.map["source"] == "slam"
    assert log.outcome == "success", log.summary_line()
    # the second episode in this world reads the map from the cache
    again = run_episode(_world("corridor-3"), EpisodeConfig(sensors="lidar"), 2, cache_dir=cache)
    assert again.map["cached"] and again.map["key"] == log.map["key"]


def test_blocked_corridor_ends_in_no_path(cache):
    spec = _world("corridor-7")
    # a wall of boxes across the straight corridor, half way to the goal
    xm = (spec.start.x + spec.goal.x) / 2
    y0 = spec.start.y  # the corridor's axis; it is 2.4 m wide
    wall = tuple(Obstacle("box", xm, y0 + dy, 0.0, 0.5, 0.6, 1.0) for dy in (-0.9, -0.3, 0.3, 0.9))
    log = run_episode(spec, EpisodeConfig(sensors="oracle", map="ground_truth"), 0, obstacles=wall)
    assert log.outcome == "no_path", log.summary_line()
    assert log.cause == "planning"
    assert "replanning failed" in log.cause_detail
    # the world itself is closed: the ground truth leaves no route either
    assert math.isnan(log.ground_truth_route_m) and math.isnan(log.ground_truth_route_spare_m)
    assert math.isnan(log.world_route_spare_m)
    assert log.cause_detail.endswith("the ground truth leaves no route either")
    assert not log.collision and log.time_s < 60.0
    assert math.isnan(log.shortest_path_m)
    # each recovery clears the obstacle layer and plans afresh from where the robot stands
    # (the path in force was a detour around beliefs that are gone)
    kinds = [p["planner"] for p in log.plans]
    assert log.recoveries >= 1 and kinds.count("recovery") == log.recoveries
    for k, kind in enumerate(kinds):
        if kind == "recovery":
            fresh = log.plans[k + 1]
            assert fresh["reason"] == "fresh plan after the recovery"
            assert fresh["t"] == log.plans[k]["t"] and len(fresh["points"]) >= 2


def test_driven_into_a_wall_with_all_sensors_off_is_a_collision():
    # no map, no perception, dead reckoning: the plan is the straight line through the L's
    # corner walls, and only the simulator's ground truth can say what happened
    cfg = EpisodeConfig(sensors="none", map="empty", localization="odometry", new_obstacles=0)
    log = run_episode(_world("corridor-3"), cfg, 0)
    assert log.outcome == "collision" and log.collision
    assert log.collided_with == -1
    assert log.cause == "planning", log.cause_detail
    # the step into the wall is refused, so the last pose recorded is just short of it
    assert log.min_clearance_m < 0.05


def test_lidar_misses_a_low_obstacle_that_fusion_avoids(cache, models):
    spec = _world("corridor-7")
    x = spec.start.x + 6.0
    low = (Obstacle("low", x, spec.start.y, 0.3, 0.6, 0.5, 0.15),)
    base = dict(map="ground_truth", camera_width=256, camera_height=128)
    lidar = run_episode(spec, EpisodeConfig(sensors="lidar", **base), 0, obstacles=low)
    assert lidar.outcome == "collision", lidar.summary_line()
    assert lidar.cause == "perception_miss"
    assert lidar.obstacles[0]["detected"] is False
    fused = run_episode(
        spec, EpisodeConfig(sensors="fusion", **base), 0, obstacles=low, models=models
    )
    assert fused.outcome == "success", fused.summary_line()
    assert fused.obstacles[0]["detected"] and "camera" in fused.obstacles[0]["detected_by"]
    assert fused.replans >= 1
    assert fused.obstacles[0]["detection_distance_m"] > 1.0


def test_log_round_trips_through_json(tmp_path, cache):
    log = run_episode(_world("corridor-7"), EpisodeConfig(sensors="lidar", map="ground_truth"), 5)
    p = log.save(tmp_path / "ep.json")
    back = EpisodeLog.from_dict(json.loads(p.read_text()))
    assert back.to_dict() == json.loads(json.dumps(log.to_dict()))
    assert len(log.trajectory["t"]) == len(log.trajectory["truth"]) == len(log.trajectory["cmd"])
    for stage in ("localization", "fusion", "planning", "control", "simulation", "sim_scan"):
        assert stage in log.timings_ms


def test_hetnav_run_writes_log_picture_and_summary(cli, tmp_path):
    out = tmp_path / "run"
    rc, so, se = cli(
        "run",
        str(WORLDS / "corridor-7.json"),
        "--config",
        "lidar",
        "--map",
        "ground_truth",
        "--seed",
        "7",
        "--out",
        str(out),
    )
    assert rc == 0, se
    assert "corridor-7 seed 7 lidar:" in so
    d = json.loads((out / "episode.json").read_text())
    for k in RESULT_KEYS:
        assert k in d
    assert (out / "episode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (("run", "nope.json"), "nope.json"),
        (("run", "WORLD", "--camera", "512"), "--camera"),
        (("run", "WORLD", "--seed", "-1"), "--seed"),
        (("run", "WORLD", "--obstacles", "99"), "--obstacles"),
        (("run", "WORLD", "--config", "sonar"), "--config"),
    ],
)
def test_hetnav_run_bad_input_is_one_line(argv, needle, tmp_path, capsys):
    import sys

    from hetnav.cli import main

    argv = tuple(str(WORLDS / "corridor-7.json") if a == "WORLD" else a for a in argv)
    with pytest.raises(SystemExit) as info:
        sys.exit(main([*argv, "--out", str(tmp_path / "x")]))
    assert info.value.code == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("hetnav: error: ") and needle in err
    assert not (tmp_path / "x" / "episode.json").exists()


def test_global_localization_settles_then_plans_from_its_estimate():
    cfg = EpisodeConfig(sensors="oracle", map="ground_truth", localization="amcl_global")
    log = run_episode(_world("office-3"), cfg, 1)
    assert log.outcome == "success", log.summary_line()
    assert log.plans[1]["reason"] == "plan from the converged global estimate"
    assert log.plans[1]["t"] > 0.5  # it turned in place first
