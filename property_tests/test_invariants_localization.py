"""AMCL's particle set stays well formed through any updates: its size within
``[min_particles, max_particles]``, its weights non-negative and summing to one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hetnav.config import AmclConfig
from hetnav.localization import Amcl
from hetnav.localization.resample import kld_sample_count, low_variance_indices
from hetnav.mapping.synthetic import room_segments, scan_at
from hetnav.types import OccupancyGrid, Pose2D
from property_tests.strategies import seeds

#: an 8 x 6 m room with two boxes, as segments (for the scans) and as a 5 cm grid
BOXES = ((1.0, 1.0, 1.6, 1.4), (5.0, 3.5, 5.4, 5.2))
SEGMENTS = room_segments(8.0, 6.0, boxes=BOXES)


def room_grid(res: float = 0.05, margin: float = 0.5) -> OccupancyGrid:
    """Occupied cells on the room's walls and the boxes' outlines, free elsewhere."""
    n = np.ceil((np.array([8.0, 6.0]) + 2 * margin) / res).astype(int)
    xs = -margin + (np.arange(n[0]) + 0.5) * res
    ys = -margin + (np.arange(n[1]) + 0.5) * res
    cx, cy = np.meshgrid(xs, ys)
    occ = np.zeros(cx.shape, dtype=bool)
    for x0, y0, x1, y1 in ((0.0, 0.0, 8.0, 6.0), *BOXES):
        inside = (cx >= x0 - res) & (cx <= x1 + res) & (cy >= y0 - res) & (cy <= y1 + res)
        deep = (cx > x0 + res) & (cx < x1 - res) & (cy > y0 + res) & (cy < y1 - res)
        occ |= inside & ~deep
    return OccupancyGrid.from_occupancy(occ, res, Pose2D(-margin, -margin))


GRID = room_grid()
moves = st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-1.0, 1.0))


@given(
    seed=seeds,
    steps=st.lists(moves, min_size=1, max_size=6),
    bounds=st.tuples(st.integers(20, 400), st.integers(0, 400)),
    recovery=st.booleans(),
    global_start=st.booleans(),
    selective=st.booleans(),
    interval=st.integers(1, 3),
)
def test_count_stays_within_bounds_and_weights_normalised(
    seed, steps, bounds, recovery, global_start, selective, interval
):
    lo, extra = bounds
    cfg = AmclConfig(
        min_particles=lo,
        max_particles=lo + extra,
        recovery_alpha_slow=0.001 if recovery else 0.0,
        recovery_alpha_fast=0.3 if recovery else 0.0,
        recovery_reset=False,
        selective_resampling=selective,
        resample_interval=interval,
    )
    rng = np.random.default_rng(seed)
    amcl = Amcl(GRID, cfg, rng=rng)
    if global_start:
        amcl.initialize_global()
    else:
        amcl.initialize(Pose2D(3.2, 2.6, 0.4))
    odom = np.zeros(3)
    for dx, dy, dth in steps:
        odom = odom + np.array([dx, dy, dth])
        # a scan from anywhere in the room: the filter must stay well formed whatever it sees
        where = np.array([rng.uniform(0.5, 7.5), rng.uniform(0.5, 5.5), rng.uniform(-3, 3)])
        scan = scan_at(SEGMENTS, where, sigma_m=0.01, rng=rng)
        amcl.update(Pose2D.from_array(odom), scan)
        assert cfg.min_particles <= amcl.n_particles <= cfg.max_particles
        w = amcl.weights
        assert w.shape == (amcl.n_particles,)
        assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-9)
        assert np.all(np.isfinite(amcl.particles))
        assert np.all(np.abs(amcl.particles[:, 2]) <= math.pi)


@st.composite
def kld_cases(draw):
    """``(keys, n_min, n_max)``: bin keys in draw order, as many as up to twice ``n_max``."""
    n_max = draw(st.integers(1, 60))
    n_min = draw(st.integers(1, n_max))
    m = draw(st.integers(0, 2 * n_max + 2))
    keys = draw(hnp.arrays(np.int64, m, elements=st.integers(0, draw(st.integers(0, 40)))))
    return keys, n_min, n_max


@given(kld_cases(), st.floats(0.01, 0.5))
def test_kld_sample_count_stays_within_its_bounds(case, err):
    keys, n_min, n_max = case
    n = kld_sample_count(keys, err, 0.99, n_min, n_max)
    assert min(n_min, len(keys)) <= n <= min(n_max, len(keys))


@given(seed=seeds, n_old=st.integers(1, 60), n=st.integers(0, 300))
def test_low_variance_resampling_draws_each_particle_by_its_weight(seed, n_old, n):
    """Each particle is drawn ``floor(n w)`` or ``ceil(n w)`` times, in index order."""
    rng = np.random.default_rng(seed)
    w = rng.random(n_old) ** 3
    w /= w.sum()
    idx = low_variance_indices(w, n, rng)
    assert idx.shape == (n,) and np.all(np.diff(idx) >= 0)
    counts = np.bincount(idx, minlength=n_old)
    assert np.all(counts >= np.floor(n * w - 1e-9)) and np.all(counts <= np.ceil(n * w + 1e-9))
