"""AMCL on the real Intel Research Lab scans (``../shared/data/slam/intel``): fed the real
scans and the raw odometry, on a map built from GMapping's poses, it tracks GMapping's poses
with a mean position error of at most 0.10 m over the 910 scans (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from hetnav.localization.intel import load_intel, map_from_poses, run_intel
from hetnav.rng import stream


@pytest.mark.slow
def test_amcl_tracks_gmapping_on_the_intel_scans(shared_data):
    d = shared_data / "slam" / "intel"
    if not d.is_dir():
        pytest.skip(f"{d} is absent (see shared/data/SOURCES.md)")
    raw, gm = load_intel(d)
    assert len(raw) == 910 and np.array_equal(raw.ranges, gm.ranges, equal_nan=True)
    grid = map_from_poses(gm, gm.odometry)
    run = run_intel(raw, gm, grid, rng=stream(0, "particles"))
    assert len(run.xy_error_m) == 910
    assert run.mean_error_m <= 0.10
    assert np.degrees(np.abs(run.yaw_error_rad)).mean() <= 2.0


def test_amcl_follows_the_first_intel_scans(shared_data):
    """The first 60 scans, on the map of those scans alone (seconds)."""
    d = shared_data / "slam" / "intel"
    if not d.is_dir():
        pytest.skip(f"{d} is absent (see shared/data/SOURCES.md)")
    raw, gm = load_intel(d)
    n = 60
    grid = map_from_poses(gm.subset(n), gm.odometry[:n])
    run = run_intel(raw, gm, grid, rng=stream(0, "particles"), n_scans=n)
    assert run.mean_error_m <= 0.10
