"""SLAM on the canonical office and corridor worlds (``worlds/``), scored against ground
truth as ``hetnav eval mapping`` does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hetnav.geometry import se2_compose
from hetnav.mapping.explore import SIM_SLAM, explore_and_map, lidar_band
from hetnav.mapping.metrics import ate_rmse, cell_agreement, rigid_alignment
from hetnav.mapping.slam import map_from_scans
from hetnav.worldgen.groundtruth import occupancy_grid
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
    assert ate_rmse(res.poses, ex.truth) <= 0.05
    assert ate_rmse(res.poses, ex.truth) < 0.1 * ate_rmse(ex.log.odometry, ex.truth)
    truth = occupancy_grid(spec, res.grid.resolution, lidar_band())
    agree, n = cell_agreement(res.grid, truth)
    assert n > 20_000
    assert agree >= min_world_frame
    # the headline figure of ``hetnav eval mapping``: the map moved by the ATE's alignment
    upd = np.flatnonzero(res.updated)
    moved = se2_compose(rigid_alignment(res.poses, ex.truth), res.poses)
    aligned = map_from_scans(
        [ex.log.scan(i) for i in upd], moved[upd], SIM_SLAM, lidar_pose=ex.lidar_pose
    )
    assert cell_agreement(aligned, truth)[0] >= 0.98
