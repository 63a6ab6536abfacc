"""Why a collision happened (``hetnav.episode._collision_cause``): judged against the geometry
that was hit, not against whatever else the path in force crosses further on."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from hetnav.episode import _collision_cause
from hetnav.types import Path, Pose2D
from hetnav.worldgen.primitives import BOX, Shapes2D
from hetnav.worldgen.spec import Obstacle

RADIUS = 0.25


def _shapes(*boxes):
    """Axis-aligned boxes ``(cx, cy, hx, hy, owner)``."""
    a = np.array(boxes, dtype=np.float64)
    return Shapes2D(
        np.full(len(a), BOX),
        a[:, 0],
        a[:, 1],
        np.zeros(len(a)),
        a[:, 2],
        a[:, 3],
        a[:, 4].astype(np.int64),
    )


def _cause(path_pts, est_xy, shapes):
    spec = SimpleNamespace(
        obstacles=(Obstacle("box", 0.0, 0.6, 0.0, 0.6, 0.6, 1.0), Obstacle("low", 1.0, 0.0))
    )
    env = SimpleNamespace(body=SimpleNamespace(shapes=shapes))
    info = {"pose": Pose2D(0.0, 0.0, 0.0), "nearest_owner": 0}
    est = Pose2D(est_xy[0], est_xy[1], 0.0)
    path = Path(np.asarray(path_pts, dtype=np.float64), 2.0)
    return _collision_cause([], info, est, path, None, spec, RADIUS, env)


# the robot at the origin touches mapped box 0 (its face at y = 0.3 m); the path runs along
# the x axis, 0.30 m from that face, and further on straight through a low obstacle (owner 1)
SHAPES = _shapes((0.0, 0.6, 0.3, 0.3, 0), (1.0, 0.0, 0.1, 0.1, 1))
ALONG_X = [[0.0, 0.0], [2.0, 0.0]]


def test_a_path_through_something_else_does_not_make_it_a_planning_failure():
    # 0.05 m of room beside box 0, and the estimate 0.08 m off toward it: localization
    cause, detail = _cause(ALONG_X, (0.0, -0.08), SHAPES)
    assert cause == "localization", detail
    assert "mapped obstacle 0 (box)" in detail and "0.05 m of room" in detail
    # the estimate on the truth: the path left room, the body still touched it
    cause, detail = _cause(ALONG_X, (0.0, 0.0), SHAPES)
    assert cause == "control", detail


def test_a_path_through_what_was_hit_is_a_planning_failure():
    cause, detail = _cause([[0.0, 0.0], [0.0, 0.6], [2.0, 0.6]], (0.0, 0.0), SHAPES)
    assert cause == "planning", detail
    assert "ran -0.30 m from it" in detail
