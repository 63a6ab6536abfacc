"""NavEnv: the Gymnasium-style contract, determinism, collisions and world changes."""

import math

import numpy as np
import pytest

from hetnav.config import SimConfig
from hetnav.errors import SimulationError
from hetnav.sim import NavEnv
from hetnav.types import CameraImage, LaserScan, Odometry, Pose2D
from hetnav.worldgen import generate
from hetnav.worldgen.spec import Obstacle


def check_env(env: NavEnv, steps: int = 6) -> None:
    """A contract checker in the manner of Gymnasium's ``env_checker``."""
    obs, info = env.reset(seed=0)
    assert set(obs) == {"scan", "odom", "image", "image_right"}
    assert isinstance(obs["scan"], LaserScan) and isinstance(obs["odom"], Odometry)
    assert obs["odom"].pose == Pose2D(0, 0, 0)
    for key in ("pose", "collision", "clearance_m", "t", "reached_goal"):
        assert key in info
    # ground truth never leaks into observations
    if obs["image"] is not None:
        assert isinstance(obs["image"], CameraImage)
        assert not hasattr(obs["image"], "depth") and not hasattr(obs["image"], "labels")
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step((0.2, 0.1))
        assert reward == 0.0
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        assert info["t"] == pytest.approx(env.time)
    with pytest.raises(SimulationError):
        env.step((float("nan"), 0.0))
    with pytest.raises(SimulationError):
        env.step("fast")
    with pytest.raises(SimulationError):
        env.reset(options={"teleport": 1})


@pytest.mark.parametrize("kind", ["corridor", "office", "hall"])
def test_every_generator_passes_the_contract(kind):
    with NavEnv(generate(kind, 0)) as env:
        check_env(env)


def _rollout(spec, seed, n=12):
    with NavEnv(spec, SimConfig(render_stereo=True)) as env:
        obs, info = env.reset(seed=seed)
        out = [obs]
        for k in range(n):
            obs, *_ = env.step((0.3, 0.4 * math.sin(k)))
            out.append(obs)
        return out, env.pose


def test_same_seed_same_readings_bit_for_bit():
    spec = generate("office", 2)
    a, pa = _rollout(spec, 5)
    b, pb = _rollout(spec, 5)
    c, _ = _rollout(spec, 6)
    assert pa == pb
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x["scan"].ranges, y["scan"].ranges)
        assert x["odom"].pose == y["odom"].pose
        for key in ("image", "image_right"):
            if x[key] is not None:
                assert np.array_equal(x[key].rgb, y[key].rgb)
    assert not np.array_equal(a[-1]["scan"].ranges, c[-1]["scan"].ranges)


def test_camera_rate_is_five_hertz():
    with NavEnv(generate("hall", 1)) as env:
        env.reset()
        got = [env.step((0.1, 0.0))[0]["image"] is not None for _ in range(10)]
        assert got == [False, True] * 5


def test_driving_into_a_wall_collides_with_sensors_off(make_room):
    cfg = SimConfig(render_camera=False)
    with NavEnv(make_room(), cfg) as env:
        env.reset(options={"start": Pose2D(4.0, 0.0, 0.0)})
        hits = []
        for _ in range(40):
            _, _, terminated, _, info = env.step((0.5, 0.0))
            hits.append(info["collision"])
            if terminated:
                break
        assert any(hits)
        # the body stops at the wall: surface at x = 5, radius 0.25
        assert env.pose.x <= 5.0 - 0.25 + 1e-9
        assert env.pose.x > 5.0 - 0.25 - 0.06
        # the wheels kept turning: odometry ran past where the robot is
        assert env.odom_pose.x > env.pose.x - 4.0


def test_reaching_the_goal_terminates(make_room):
    spec = make_room(goal=Pose2D(1.0, 0.0, 0.0))
    with NavEnv(spec, SimConfig(render_camera=False)) as env:
        env.reset()
        for _ in range(30):
            _, _, terminated, _, info = env.step((0.5, 0.0))
            if terminated:
                break
        assert info["reached_goal"] and not info["collision"]
        assert info["distance_to_goal_m"] <= 0.3


def test_added_obstacles_are_sensed_moved_and_removed_on_reset(make_room):
    box = Obstacle("box", 2.0, 0.0, 0.0, 0.4, 0.4, 1.0)
    with NavEnv(make_room(), SimConfig(render_camera=False)) as env:
        env.reset(options={"obstacles": [box]})
        assert env.scan(noise=False).ranges[180] == pytest.approx(1.8, abs=1e-3)
        assert env.obstacles == (box,)
        idx = 0
        env.move_obstacle(idx, 3.0, 0.0, 0.0)
        assert env.scan(noise=False).ranges[180] == pytest.approx(2.8, abs=1e-3)
        env.reset()
        assert env.scan(noise=False).ranges[180] == pytest.approx(5.0, abs=1e-3)
        assert env.obstacles == ()


def test_teleport_leaves_odometry_alone(make_room):
    with NavEnv(make_room(), SimConfig(render_camera=False)) as env:
        env.reset()
        env.step((0.3, 0.0))
        before = env.odom_pose
        env.teleport(Pose2D(-3.0, 2.0, 1.0))
        assert env.pose == Pose2D(-3.0, 2.0, 1.0)
        assert env.odom_pose == before


def test_clients_are_independent_and_closed():
    a = NavEnv(generate("hall", 0), SimConfig(render_camera=False))
    b = NavEnv(generate("hall", 0), SimConfig(render_camera=False))
    assert a.client.id != b.client.id
    a.reset()
    b.reset()
    assert np.array_equal(a.scan(noise=False).ranges, b.scan(noise=False).ranges)
    a.close()
    assert a.client.closed
    b.scan()  # b is unaffected
    b.close()
    with pytest.raises(SimulationError, match="closed"):
        _ = b.client.id


def test_textures_leave_no_files_behind_even_unclosed(monkeypatch, tmp_path):
    # an environment that is never closed (a pool worker that exits, a killed run) must not
    # leave its textures in the temporary folder: they are loaded and their files removed
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = NavEnv(generate("office", 2))
    assert env.scene._textures, "the world has textures"
    obs, _ = env.reset(seed=0)
    assert obs["image"].rgb.std() > 0
    assert list(tmp_path.iterdir()) == []
    env.close()
