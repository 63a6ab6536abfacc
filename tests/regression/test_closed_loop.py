"""Closed-loop regression: episodes on the canonical worlds against the stored baselines
(tests/regression/baselines.json, refreshed only on purpose by `hetnav baseline update`).

Each fixed episode's figures must stay within the tolerances of hetnav.regression.TOLERANCES
(units in their names) and its outcome must not change; each stochastic rate is gated by a
Wilson interval (hetnav.regression.rate_gate), a statistical statement rather than a retry.
The episodes run through hetnav's own pytest plugin (the run_episode fixture), so
`pytest tests/regression --hetnav-report=DIR` writes their HTML report.
"""

from __future__ import annotations

import pytest

from hetnav.regression import (
    BASELINE_FILE,
    EPISODES,
    RATES,
    compare_episode,
    load_baselines,
    rate_gate,
    run_episode_figures,
    run_rate,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def baselines():
    return load_baselines(BASELINE_FILE)


@pytest.fixture
def runner(run_episode):
    """Episodes through the pytest plugin's fixture (--hetnav-report reports them)."""

    def run(world, sensors, seed, settings):
        return run_episode(world=world, config=sensors, seed=seed, **settings)

    return run


def test_every_regression_run_has_a_baseline(baselines):
    assert sorted(baselines["episodes"]) == sorted(e.name for e in EPISODES)
    assert sorted(baselines["rates"]) == sorted(r.name for r in RATES)


@pytest.mark.hetnav_episode
@pytest.mark.parametrize("ep", EPISODES, ids=lambda e: e.name)
def test_episode_matches_its_baseline(ep, baselines, runner):
    now = run_episode_figures(ep, runner)
    bad = compare_episode(baselines["episodes"][ep.name], now)
    assert not bad, f"{ep.name}: " + "; ".join(bad)


@pytest.mark.hetnav_episode
@pytest.mark.parametrize("rate", RATES, ids=lambda r: r.name)
def test_success_rate_is_not_significantly_worse(rate, baselines, runner):
    now = run_rate(rate, runner)
    base = baselines["rates"][rate.name]
    ok, why = rate_gate(base["successes"], now["successes"], now["trials"], base["trials"])
    assert ok, f"{rate.name}: {why}; outcomes {now['outcomes']}"


def test_rate_gate_is_a_statistical_statement():
    # 6/6 at baseline (Wilson [0.61, 1]): 4/6 ([0.30, 0.90]) is within noise, 1/6
    # ([0.03, 0.56]) is significantly worse
    assert rate_gate(6, 4, 6)[0]
    assert not rate_gate(6, 1, 6)[0]
    # 20/20 at baseline ([0.84, 1]): 16/20 ([0.58, 0.92]) overlaps, 12/20 ([0.39, 0.78]) not
    assert rate_gate(20, 16, 20)[0]
    assert not rate_gate(20, 12, 20)[0]


def test_compare_names_what_moved():
    stored = {
        "outcome": "success",
        "collision": False,
        "detected": 2,
        "new_obstacles": 2,
        "path_length_m": 20.0,
        "time_s": 40.0,
        "min_clearance_m": 0.2,
        "spl": 0.98,
        "amcl_rmse_m": 0.04,
    }
    moved = {**stored, "path_length_m": 21.0, "outcome": "collision"}
    bad = compare_episode(stored, moved)
    assert any(b.startswith("outcome") for b in bad)
    assert any("path_length_m" in b and "tolerance 0.5" in b for b in bad)
    assert compare_episode(stored, {**stored, "path_length_m": 20.3}) == []
