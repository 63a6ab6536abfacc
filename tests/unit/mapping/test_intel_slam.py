"""The whole Intel Research Lab run: 910 real scans, raw odometry in, 30 particles."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from hetnav.config import SlamConfig
from hetnav.mapping.logs import read_intel_json, read_relations
from hetnav.mapping.metrics import relation_errors
from hetnav.mapping.slam import run_slam
from hetnav.rng import stream

#: the issue's targets on the 90 relations (GMapping's own poses: 0.036 m, 0.42 deg)
TRANS_TARGET_M = 0.045
ROT_TARGET_DEG = 0.6


@pytest.mark.slow
def test_intel_matches_gmapping(intel_dir: Path) -> None:
    log = read_intel_json(intel_dir / "intel_gfs.raw_odometry.json")
    rels = read_relations(intel_dir / "intel.relations")
    # the set holds exactly the scans at GMapping's update points: each one is an update
    cfg = replace(SlamConfig(), linear_update_m=0.0, angular_update_rad=0.0)
    res = run_slam(log, cfg, rng=stream(0, "particles"))
    s = relation_errors(res.stamps, res.poses, rels).summary()
    assert s["relations"] == 90
    assert s["trans_mean_m"] <= TRANS_TARGET_M
    assert s["rot_mean_deg"] <= ROT_TARGET_DEG
    assert res.peak_map_bytes < 2 * 2**30
    odo = relation_errors(log.stamps, log.odometry, rels).summary()
    assert odo["trans_mean_m"] > 50 * s["trans_mean_m"]  # raw odometry: 3.3 m
