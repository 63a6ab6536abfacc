"""Navigation metrics: SPL in [0, 1], the BARN score in [0, 0.5], and the figures that claim
the ground truth never read a belief (the estimated poses, the believed clearances, the
obstacle beliefs), on drawn records and on a real LiDAR-only episode's log."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hetnav.metrics import (
    BELIEF_FIGURES,
    GROUND_TRUTH_FIGURES,
    barn_score,
    episode_figures,
    pose_errors,
    spl,
)
from property_tests.strategies import seeds

lengths = st.floats(0.0, 1e4)


@given(st.booleans(), lengths, lengths)
def test_spl_lies_in_zero_to_one(success, shortest, path):
    assert 0.0 <= spl(success, shortest, path) <= 1.0


@given(st.booleans(), st.floats(1e-3, 1e4), st.floats(0.0, 1e5))
def test_barn_score_lies_in_zero_to_half(success, shortest, time_s):
    assert 0.0 <= barn_score(success, shortest, time_s) <= 0.5


@st.composite
def records(draw):
    """``(trajectory, success, shortest, believed, true clearances, obstacle errors)``: a
    random walk of ``K`` true poses with estimates within 0.1 m of them."""
    rng = np.random.default_rng(draw(seeds))
    k = draw(st.integers(1, 40))
    truth = np.cumsum(rng.normal(0.0, 0.1, (k, 3)), axis=0)
    traj = {
        "t": np.cumsum(rng.uniform(0.05, 0.2, k)).tolist(),
        "truth": truth.tolist(),
        "estimate": (truth + rng.uniform(-0.07, 0.07, (k, 3))).tolist(),
        "clearance_m": rng.uniform(-0.05, 2.0, k).tolist(),
    }
    shortest = draw(st.sampled_from([math.nan, 0.0, 0.5, 2.0, 20.0]))
    m = draw(st.integers(0, k))
    true_c = rng.uniform(0.0, 2.0, m)
    believed = true_c + rng.normal(0.0, 0.1, m)
    errors = rng.uniform(0.0, 0.3, draw(st.integers(0, 10)))
    return traj, draw(st.booleans()), shortest, believed.tolist(), true_c.tolist(), errors.tolist()


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _assert_beliefs_do_not_reach_the_truth(traj, success, shortest, believed, true_c, errors, rng):
    """Replace every belief in a record with drawn values: the ground-truth figures stay the
    same to the bit, and the belief figures move as the beliefs did."""
    base = episode_figures(
        traj,
        success=success,
        shortest_path_m=shortest,
        believed_clearance_m=believed,
        true_clearance_m=true_c,
        obstacle_errors_m=errors,
    )
    assert set(base) == set(GROUND_TRUTH_FIGURES) | set(BELIEF_FIGURES)
    truth = np.asarray(traj["truth"])
    # every estimate further off than the worst one was, in any direction and heading
    off = base["amcl_max_m"] + rng.uniform(0.01, 1.0, len(truth))
    ang = rng.uniform(-math.pi, math.pi, len(truth))
    est = truth + np.stack([off * np.cos(ang), off * np.sin(ang), ang], axis=-1)
    shift = float(rng.uniform(0.01, 1.0))  # the stack believed it had this much more room
    moved = episode_figures(
        {**traj, "estimate": est.tolist()},
        success=success,
        shortest_path_m=shortest,
        believed_clearance_m=(np.asarray(believed) + shift).tolist(),
        true_clearance_m=true_c,
        obstacle_errors_m=rng.uniform(0.0, 3.0, len(errors) + 1).tolist(),
    )
    changed = [k for k in GROUND_TRUTH_FIGURES if not _same(base[k], moved[k])]
    assert not changed, f"ground-truth figures read a belief: {changed}"
    e_xy, _ = pose_errors(est, truth)
    assert moved["amcl_max_m"] == float(e_xy.max()) > base["amcl_max_m"]
    assert moved["amcl_rmse_m"] == pytest.approx(math.sqrt(float(np.mean(e_xy**2))))
    assert moved["amcl_rmse_m"] > base["amcl_rmse_m"]
    if believed:
        over = moved["perception_overestimate_m"] - base["perception_overestimate_m"]
        assert over == pytest.approx(shift)
    assert math.isfinite(moved["obstacle_error_m"])


@given(records(), seeds)
def test_ground_truth_figures_never_read_a_belief(record, seed):
    _assert_beliefs_do_not_reach_the_truth(*record, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def lidar_log(tmp_path_factory):
    """A real LiDAR-only episode on corridor-3 with the ground-truth map (seed 1: a success
    past both new obstacles, so SPL and BARN are not 0; about a second)."""
    from hetnav.config import EpisodeConfig
    from hetnav.episode import run_episode

    world = Path(__file__).resolve().parents[1] / "worlds" / "corridor-3.json"
    cfg = EpisodeConfig(sensors="lidar", map="ground_truth")
    return _Short(run_episode(world, cfg, 1, cache_dir=tmp_path_factory.mktemp("maps")))


class _Short:
    """An episode log with a one-line repr (hypothesis prints a test's arguments)."""

    def __init__(self, log) -> None:
        self.log = log

    def __getattr__(self, name: str):
        return getattr(self.log, name)

    def __repr__(self) -> str:
        return f"<EpisodeLog {self.log.world} {self.log.config} seed {self.log.seed}>"


def test_a_real_episode_logs_the_figures_of_its_record(lidar_log):
    """The log's figures are :func:`episode_figures` of its own trajectory (the ground-truth
    ones and the pose errors; the clearance beliefs are not logged)."""
    log = lidar_log
    assert log.success and log.spl > 0 and log.barn_score > 0
    again = episode_figures(
        log.trajectory, success=log.success, shortest_path_m=log.shortest_path_m
    )
    for k in (*GROUND_TRUTH_FIGURES, "amcl_rmse_m", "amcl_max_m"):
        assert _same(getattr(log, k), again[k]), k


@given(seeds)
def test_a_real_episodes_ground_truth_figures_never_read_its_beliefs(lidar_log, seed):
    rng = np.random.default_rng(seed)
    m = len(lidar_log.trajectory["t"])
    true_c = np.asarray(lidar_log.trajectory["clearance_m"])
    believed = (true_c + rng.normal(0.0, 0.05, m)).tolist()
    errors = [o["localization_error_m"] for o in lidar_log.obstacles if o["localization_error_m"]]
    record = (lidar_log.trajectory, lidar_log.success, lidar_log.shortest_path_m, believed)
    _assert_beliefs_do_not_reach_the_truth(*record, true_c.tolist(), errors, rng)
