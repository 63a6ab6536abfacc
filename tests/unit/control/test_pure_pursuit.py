import math

import numpy as np
import pytest

from hetnav.control import PurePursuit, PurePursuitConfig
from hetnav.sim.robot import integrate_unicycle
from hetnav.types import Pose2D


def _drive(path, start, steps=600, dt=0.1, config=None):
    pp = PurePursuit(np.asarray(path, float), config)
    pose = start
    trace = [pose]
    for _ in range(steps):
        v, w = pp.command(pose)
        if v == 0.0 and w == 0.0 and pp.done(pose):
            break
        pose = integrate_unicycle(pose, v, w, dt)
        trace.append(pose)
    return pp, pose, np.array([[p.x, p.y] for p in trace])


def _distance_to_path(pts, path):
    path = np.asarray(path, float)
    d = np.full(len(pts), np.inf)
    for a, b in zip(path[:-1], path[1:], strict=True):
        ab = b - a
        t = np.clip(((pts - a) @ ab) / (ab @ ab), 0, 1)
        d = np.minimum(d, np.linalg.norm(pts - (a + t[:, None] * ab), axis=1))
    return d


def test_follows_a_straight_line_to_the_goal():
    path = [[0, 0], [5, 0]]
    pp, end, trace = _drive(path, Pose2D(0, 0.2, 0.0))
    assert pp.done(end)
    assert _distance_to_path(trace, path)[20:].max() < 0.05


def test_turns_corners_and_stays_near_the_path():
    path = [[0, 0], [4, 0], [4, 3], [1, 3]]
    pp, end, trace = _drive(path, Pose2D(0, 0, 0.0))
    assert pp.done(end)
    assert _distance_to_path(trace, path).max() < 0.35  # cuts corners by the look-ahead


def test_turns_at_corners_instead_of_cutting_them():
    # a left turn like the one past a wall's corner that the plain look-ahead cut by 0.17 m
    # (corridor-3 fusion seed 2); here the plain one cuts it by 0.13 m, a tolerance of 0.05 m
    # by 0.08 m
    path = [[0, 0], [3, 0], [3.2, 0.4], [3.2, 3]]
    corner = PurePursuitConfig(corner_tolerance_m=0.05)
    _, end_plain, plain = _drive(path, Pose2D(0, 0, 0.0))  # off by default
    pp, end, trace = _drive(path, Pose2D(0, 0, 0.0), config=corner)
    assert pp.done(end) and pp.done(end_plain)
    cut_plain = _distance_to_path(plain, path).max()
    cut = _distance_to_path(trace, path).max()
    assert cut_plain > 0.12
    assert cut < 0.7 * cut_plain and cut < 0.09
    # and where the path is straight the look-ahead is the plain one
    straight = [[0, 0], [2, 0], [4, 0.01]]
    _, _, a = _drive(straight, Pose2D(0, 0.1, 0.0), config=corner)
    _, _, b = _drive(straight, Pose2D(0, 0.1, 0.0))
    assert np.array_equal(a, b)


def test_turns_in_place_when_facing_away():
    pp = PurePursuit(np.array([[0, 0], [3, 0]]))
    v, w = pp.command(Pose2D(0, 0, math.pi))
    assert v == 0.0 and abs(w) > 0


def test_limits_are_respected():
    c = PurePursuitConfig(v_max=0.4, w_max=1.0)
    pp = PurePursuit(np.array([[0, 0], [0.5, 0.5], [0.6, -0.5], [3, 0]]), c)
    pose = Pose2D(0, 0, 0.0)
    for _ in range(200):
        v, w = pp.command(pose)
        assert 0 <= v <= 0.4 + 1e-12 and abs(w) <= 1.0 + 1e-12
        pose = integrate_unicycle(pose, v, w, 0.1)


def test_bad_config_and_path():
    with pytest.raises(ValueError, match="v_max"):
        PurePursuitConfig(v_max=0)
    with pytest.raises(ValueError, match="at least one point"):
        PurePursuit(np.zeros((0, 2)))
