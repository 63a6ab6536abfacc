"""Error versus distance: the paper's claim as properties a stack can be held to.

Each example is a drawn obstacle placement (kind, size, height band, distance 0.8-6 m, bearing
inside the camera's view, yaw, texture) in one of the fusion evaluation's worlds, perceived
for three frames with the robot standing still and fused
(:func:`hetnav.fusion.placement.measure`), with three perception stacks:

* ``ground_truth``: ground-truth labels and depth;
* ``noise_model``: ground-truth labels, the calibrated depth-noise model;
* ``trained``: the shipped segmentation and Monodepth nets.

Ranges are of the obstacle's near surface at the scan plane, on the beams that fall on it
(:mod:`hetnav.fusion.evaluate`). A failing example prints the ``hetnav eval placement``
command that reruns it alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, note, settings
from hypothesis import strategies as st
from scipy.stats import spearmanr

from hetnav.config import LidarConfig
from hetnav.fusion.placement import measure
from property_tests.strategies import placements

#: (depth source, segmentation)
STACKS = {
    "ground_truth": ("ground_truth", "ground_truth"),
    "noise_model": ("noise_model", "ground_truth"),
    "trained": ("trained", "trained"),
}
#: fused range error bound [m] (issue: 0.03 m at every distance up to 6 m)
FUSED_BOUND_M = 0.03
#: how much worse than camera-only a fused estimate may be [m]: three of the LiDAR's sigmas
#: (1 cm), what the nearest of a few dozen noisy beams can be off by where the camera's depth
#: is exact (ground truth)
FUSED_VS_CAMERA_TOL_M = 3 * LidarConfig().sigma_m
#: camera-only error bins [m] and how far a bin's mean may fall below the nearer bin's
BINS_M = ((0.8, 2.4), (2.4, 4.2), (4.2, 6.0))
PER_BIN = 4
CAMERA_DROP_TOL_M = 0.02
#: the learned and modelled depth err by 0.3-0.9 m per object (the noise model is calibrated
#: to the shipped Monodepth: hetnav/assets/depth/noise_model.json), so four placements a bin
#: leave each bin's mean 0.1-0.2 m uncertain, more than the rise from one bin to the next:
#: there the claim is tested as a statistic, refuted only by a drop this many standard
#: errors deep, or a rank correlation significantly negative at this level
DROP_Z = 2.5
RHO_ALPHA = 0.01

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]


def examples(fraction: float) -> int:
    """A share of the profile's examples (each example here renders and fuses a scene)."""
    return max(2, int(settings.default.max_examples * fraction))


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """The nets on one thread, as in every suite worker (and fast on a shared machine)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _measure(pl, stack: str, seed: int = 0) -> dict:
    source, seg = STACKS[stack]
    note(f"reproduce: {pl.command(source, segmentation=seg, seed=seed)}")
    return measure(pl, source, segmentation=seg, seed=seed)


#: an example is twelve placements: shrinking one would take longer than CI has; the failing
#: batch prints every placement's command instead
BATCH = dict(suppress_health_check=SLOW, phases=(Phase.explicit, Phase.reuse, Phase.generate))


@pytest.mark.parametrize("stack", ["ground_truth", "noise_model"])
@settings(max_examples=examples(0.06), **BATCH)
@given(data=st.data())
def test_camera_only_error_does_not_shrink_with_distance(stack, data):
    """See :func:`_does_not_shrink`."""
    _does_not_shrink(stack, data)


@settings(max_examples=examples(0.02), **BATCH)  # the nets: 3 examples took 254 s in ci
@given(data=st.data())
def test_trained_camera_only_error_does_not_shrink_with_distance(data):
    """See :func:`_does_not_shrink`."""
    _does_not_shrink("trained", data)


def _does_not_shrink(stack: str, data) -> None:
    """Over placements spread across 0.8-6 m, the binned mean camera-only range error does
    not shrink with distance. With ground-truth depth (the 4 cm gridding's error alone, flat
    with distance) each bin is at most ``CAMERA_DROP_TOL_M`` below the nearer one. With the
    learned and modelled depth, no bin falls ``DROP_Z`` standard errors below the nearer one
    and the rank correlation with distance is not significantly negative (``RHO_ALPHA``):
    see ``DROP_Z``. (That the modelled error grows with distance is checked on the noise
    model itself: ``tests/unit/perception/test_depth_noise.py``.)"""
    dist, err = [], []
    for lo, hi in BINS_M:
        for _ in range(PER_BIN):
            pl = data.draw(placements(distance=(lo, hi)), label=f"placement {lo}-{hi} m")
            seed = data.draw(st.integers(0, 2**16), label="its seed")  # its own depth noise
            s = _measure(pl, stack, seed)
            if s["resolvable"] and math.isfinite(s["camera_err_m"]):
                dist.append(s["distance_m"])
                err.append(s["camera_err_m"])
    dist, err = np.asarray(dist), np.asarray(err)
    means = [err[(dist >= lo) & (dist < hi + 1e-9)] for lo, hi in BINS_M]
    assume(all(len(m) >= 2 for m in means))
    se = [float(m.std(ddof=1) / math.sqrt(len(m))) for m in means]
    means = [float(m.mean()) for m in means]
    note(f"binned camera-only error {means} (standard errors {se}), errors {err.round(3).tolist()}")
    if stack == "ground_truth":  # the gridding's error alone: small and steady
        for near, far in zip(means, means[1:], strict=False):
            assert far >= near - CAMERA_DROP_TOL_M, f"camera error shrank with distance: {means}"
        return
    for k in range(len(means) - 1):
        z = (means[k] - means[k + 1]) / max(math.hypot(se[k], se[k + 1]), 1e-9)
        assert z < DROP_Z, f"camera error shrank with distance: {means}, {z:.1f} standard errors"
    res = spearmanr(dist, err, alternative="less")
    assert res.pvalue >= RHO_ALPHA, (
        f"rank correlation of camera error with distance {res.statistic:.2f}, significantly "
        f"negative (p = {res.pvalue:.3f})"
    )


@pytest.mark.parametrize("stack", list(STACKS))
@settings(max_examples=examples(0.3), suppress_health_check=SLOW)
@given(pl=placements(relation="crosses"), seed=st.integers(0, 2**16))
def test_fused_error_is_bounded_and_never_worse_than_the_camera(stack, pl, seed):
    """For an obstacle the scan plane crosses (two beams or more on it), the fused range error
    is at most ``FUSED_BOUND_M`` whatever the distance, and never more than
    ``FUSED_VS_CAMERA_TOL_M`` above the camera's."""
    s = _measure(pl, stack, seed)
    assume(s["resolvable"])
    note(
        f"errors: camera {s['camera_err_m']:.4f}, lidar {s['lidar_err_m']:.4f}, "
        f"fused {s['fused_err_m']:.4f} m at {s['gt_near_m']:.2f} m"
    )
    assert math.isfinite(s["fused_err_m"]), "no fused estimate on the obstacle's beams"
    assert s["fused_err_m"] <= FUSED_BOUND_M
    if math.isfinite(s["camera_err_m"]):
        assert s["fused_err_m"] <= s["camera_err_m"] + FUSED_VS_CAMERA_TOL_M


@pytest.mark.parametrize("stack", list(STACKS))
@settings(max_examples=examples(0.2), suppress_health_check=SLOW)
@given(
    pl=st.one_of(placements(relation="below"), placements(relation="above")),
    seed=st.integers(0, 2**16),
)
def test_obstacles_off_the_scan_plane_are_the_cameras_alone(stack, pl, seed):
    """An obstacle entirely below or above the scan plane that the camera sees: its fused
    track is camera-only, equal to the camera-only tracker's estimate with the camera's
    covariance; the LiDAR-only tracker reports nothing on it."""
    s = _measure(pl, stack, seed)
    assert not s["in_plane"]
    assert not s["lidar_track_on_body"], "LiDAR-only reported an obstacle off its plane"
    assume(s["camera_detected"])
    assert s["fused_camera_only"]
    assert s["fused_equals_camera_only"], (
        f"fused sigma {s['fused_sigma_m']:.4f} vs camera-only {s['camera_only_sigma_m']:.4f}"
    )


@pytest.mark.parametrize("stack", list(STACKS))
@settings(max_examples=examples(0.2), suppress_health_check=SLOW)
@given(
    pl=st.one_of(
        placements(relation="crosses", distance=(0.8, 2.0)),
        placements(relation="below", distance=(0.8, 2.0)),
        placements(relation="above", distance=(0.8, 2.0)).filter(lambda p: p.dims[3] < 0.6),
    ),
    seed=st.integers(0, 2**16),
)
def test_fusion_detects_every_band_obstacle_within_two_metres(stack, pl, seed):
    """An obstacle reaching into the robot's height band (0-0.6 m), within 2 m and in the
    camera's view, is always detected by the fused stack."""
    s = _measure(pl, stack, seed)
    assert s["fused_detected"], "fusion did not detect an obstacle in its band within 2 m"
