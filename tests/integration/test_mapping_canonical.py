"""SLAM on the canonical office and corridor worlds (``worlds/``), scored against ground
truth as ``hetnav eval mapping`` does."""

from __future__ import annotations

from pathlib import Path

import pytest

from hetnav.mapping.evaluate_sim import score_map
from hetnav.mapping.explore import SIM_SLAM, explore_and_map
from hetnav.worldgen.spec import WorldSpec

WORLDS = Path(__file__).resolve().parents[2] / "worlds"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "min_world_frame"),
    [
        ("office-3", 0.98),
        # measured 0.972 in the world frame: the long L corridor's map takes on a heading
        # drift of about 0.6 deg in its first 13 m; aligned as for the ATE it scores 0.984
        ("corridor-3", 0.965),
    ],
)
def test_canonical_world(name: str, min_world_frame: float) -> None:
    spec = WorldSpec.load(WORLDS / f"{name}.json")
    ex, res = explore_and_map(spec, seed=0)
    sc = score_map(spec, ex, res, SIM_SLAM)
    assert sc.ate_rmse_m <= 0.05
    assert sc.ate_rmse_m < 0.1 * sc.odometry_ate_rmse_m
    assert sc.cells_compared > 20_000
    assert sc.cell_agreement_world_frame >= min_world_frame
    # the headline figure of ``hetnav eval mapping``: the map moved by the ATE's alignment
    assert sc.cell_agreement >= 0.98
