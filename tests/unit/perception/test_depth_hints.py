"""Depth Hints (semi-global matching proxies in the stereo loss) and Monodepth's mirrored
post-processing."""

import dataclasses

import numpy as np
import pytest
import torch

from hetnav.config import DepthModelConfig, DepthTrainConfig
from hetnav.perception.depth import DepthModel, blend_mirrored, save_depth_model
from hetnav.perception.depth_hints import (
    CAP_CLAMP,
    beyond_cap_hints,
    hint_bound,
    near_hints,
    near_shares,
    sgbm_disparity,
    stereo_hints,
)
from hetnav.perception.depth_losses import hint_masks, monodepth_loss, warp_horizontal
from hetnav.perception.nets import MonodepthNet

TINY = DepthModelConfig(encoder=(8, 8, 12, 16, 16), decoder=(16, 12, 8, 8, 8))


def _pair(rng: np.random.Generator, h: int, w: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel textured scene at disparity ``k`` pixels seen by the left camera and
    the right one at +x: left(x) = right(x - k)."""
    import cv2

    small = rng.integers(0, 256, (h // 2, (w + k) // 2 + 1, 3), dtype=np.uint8)
    scene = cv2.resize(small, (2 * small.shape[1], h), interpolation=cv2.INTER_LINEAR)
    left = np.ascontiguousarray(scene[:, :w])
    right = np.ascontiguousarray(scene[:, k : k + w])
    return left, right


def test_semi_global_matching_finds_a_large_known_disparity():
    rng = np.random.default_rng(0)
    h, w, k = 64, 128, 30  # a quarter of the width: a wall a few decimetres away
    left, right = _pair(rng, h, w, k)
    d = sgbm_disparity(left, right, 0.3)
    assert d.shape == (h, w) and d.dtype == np.float32
    valid = np.isfinite(d)
    # OpenCV leaves the leftmost search range (48 columns here) without an answer
    assert valid[:, 48 + 4 : -4].mean() > 0.8
    assert np.median(d[valid]) * w == pytest.approx(k, abs=0.5)
    assert np.all(d[valid] > 0)


def test_near_hints_keep_only_what_the_matcher_puts_within_the_range():
    # focal length half the width, baseline 0.12 m: disparity 0.06 / z
    z = np.array([[0.3, 0.5, 0.79, 0.81, 2.0, np.nan]], np.float32)
    hints = np.where(np.isfinite(z), 0.06 / z, np.nan).astype(np.float16)
    near = near_hints(hints, 0.5, 0.12, 0.8)
    assert near.dtype == hints.dtype and near is not hints
    assert np.array_equal(np.isfinite(near), [[True, True, True, False, False, False]])
    assert np.array_equal(near[:, :3], hints[:, :3])
    assert np.isnan(hints[0, -1]) and np.isfinite(hints[0, 3])  # the input is untouched
    every = near_hints(hints, 0.5, 0.12, 0.0)
    assert np.array_equal(every, hints, equal_nan=True)


def test_hints_of_the_right_view_are_the_mirrored_match():
    rng = np.random.default_rng(1)
    h, w, k = 64, 128, 12
    left, right = _pair(rng, h, w, k)
    hints = stereo_hints(left[None], right[None], 0.3)
    assert hints.shape == (1, 2, h, w) and hints.dtype == np.float16
    for c in (0, 1):
        v = np.isfinite(hints[0, c])
        assert v.mean() > 0.5
        assert np.median(hints[0, c][v].astype(np.float32)) * w == pytest.approx(k, abs=0.5)
    # the right view's hint reconstructs the right image from the left one
    t = lambda a: torch.from_numpy(a.transpose(2, 0, 1)[None].astype(np.float32) / 255)  # noqa: E731
    hr = torch.from_numpy(np.nan_to_num(hints[0, 1].astype(np.float32)))[None, None]
    est = warp_horizontal(t(left), hr)
    v = torch.from_numpy(np.isfinite(hints[0, 1]))[None, None]
    assert float((est - t(right)).abs().mean(1, keepdim=True)[v].mean()) < 0.02
    again = stereo_hints(left[None], right[None], 0.3)
    assert np.array_equal(hints, again, equal_nan=True)  # deterministic


def test_a_wall_nearer_than_the_net_can_represent_gets_the_bound_as_its_hint():
    # 0.45 of the width: a wall 0.13 m from the robot camera, beyond the net's 0.3
    rng = np.random.default_rng(4)
    h, w, k = 64, 128, 58
    left, right = _pair(rng, h, w, k)
    narrow = stereo_hints(left[None], right[None], 0.3)
    wide = stereo_hints(left[None], right[None], 0.6)
    v = np.isfinite(wide[0, 0])
    assert v.mean() > 0.3  # the wide search finds it where both cameras see the wall
    assert np.median(wide[0, 0][v].astype(np.float32)) * w == pytest.approx(k, abs=0.5)
    assert not (narrow[0, 0] > 0.3 * CAP_CLAMP).any()  # the narrow one cannot
    out = beyond_cap_hints(narrow, wide, 0.3)
    assert out.dtype == narrow.dtype and out is not narrow
    marked = out >= hint_bound(0.3)
    assert np.array_equal(marked, wide > np.float16(0.3 * CAP_CLAMP))
    assert np.all(out[marked] == np.float16(0.3 * CAP_CLAMP))
    # every other hint is the narrow search's own
    assert np.array_equal(out[~marked], narrow[~marked], equal_nan=True)
    # a pair within the net's range is left as it was
    left, right = _pair(rng, h, w, 12)
    narrow = stereo_hints(left[None], right[None], 0.3)
    wide = stereo_hints(left[None], right[None], 0.6)
    assert np.array_equal(beyond_cap_hints(narrow, wide, 0.3), narrow, equal_nan=True)


def _tensors(rng, n, h, w, k):
    pairs = [_pair(rng, h, w, k) for _ in range(n)]

    def t(i):
        return torch.from_numpy(
            np.stack([p[i] for p in pairs]).transpose(0, 3, 1, 2).astype(np.float32) / 255
        )

    return t(0), t(1)


def test_hints_are_used_only_where_they_explain_the_pair_better():
    rng = np.random.default_rng(2)
    h, w, k = 32, 64, 6
    left, right = _tensors(rng, 2, h, w, k)
    true = torch.full((2, 2, h, w), k / w)
    wrong = torch.full((2, 2, h, w), 1 / w)
    # a correct hint beats a wrong prediction almost everywhere the cameras share
    use = hint_masks(wrong, true, left, right, 0.85)
    assert use.shape == (2, 2, h, w) and use.dtype == torch.bool
    assert use[:, :, :, k + 2 : -k - 2].float().mean() > 0.9
    # a wrong hint never overrides a correct prediction where both views see the scene
    assert hint_masks(true, wrong, left, right, 0.85)[:, :, :, k + 2 : -k - 2].float().mean() < 0.05
    # NaN hints are never used
    none = torch.full_like(true, float("nan"))
    assert not hint_masks(wrong, none, left, right, 0.85).any()


def test_bound_hints_are_used_even_where_they_explain_the_pair_worse():
    rng = np.random.default_rng(5)
    h, w, k = 32, 64, 6
    left, right = _tensors(rng, 1, h, w, k)
    true = torch.full((1, 2, h, w), k / w)
    bound = torch.full((1, 2, h, w), float(np.float16(0.3 * CAP_CLAMP)))
    bound[:, :, :, : w // 2] = float("nan")
    gated = hint_masks(true, bound, left, right, 0.85)
    assert gated[:, :, :, k + 2 : -k - 2].float().mean() < 0.05
    forced = hint_masks(true, bound, left, right, 0.85, hint_bound(0.3))
    assert torch.equal(forced, torch.isfinite(bound))
    # an ordinary hint below the bound keeps the photometric test
    wrong = torch.full((1, 2, h, w), 1 / w)
    assert torch.equal(
        hint_masks(true, wrong, left, right, 0.85, hint_bound(0.3)),
        hint_masks(true, wrong, left, right, 0.85),
    )


def test_the_hint_term_pulls_the_prediction_towards_the_hint():
    rng = np.random.default_rng(3)
    h, w, k = 32, 64, 6
    left, right = _tensors(rng, 1, h, w, k)
    hints = torch.full((1, 2, h, w), k / w)
    logit = torch.full((1, 2, h, w), -3.0, requires_grad=True)

    def disps():
        d0 = 0.3 * torch.sigmoid(logit)
        return [d0] + [torch.nn.functional.avg_pool2d(d0, 2**s) for s in (1, 2, 3)]

    _, no_hint = monodepth_loss(disps(), left, right)
    assert no_hint["hint"] == 0.0
    opt = torch.optim.Adam([logit], lr=0.3)
    errs = []
    for _ in range(12):
        loss, parts = monodepth_loss(disps(), left, right, smooth_weight=0.0, hints=hints)
        errs.append(float((disps()[0] - hints).abs().mean().detach() * w))
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert parts["hint"] > 0
    assert errs[-1] < 0.5 * errs[0]


def test_batches_mirror_and_swap_the_hints_with_the_pair():
    from hetnav.perception.train_depth import DepthTrainData, _Batches

    rng = np.random.default_rng(4)
    h, w = 32, 64
    pairs = [_pair(rng, h, w, int(k)) for k in rng.integers(2, 10, 6)]
    left = np.stack([p[0] for p in pairs])
    right = np.stack([p[1] for p in pairs])
    data = DepthTrainData(left, right, left[:0], right[:0], {}, "0" * 64, {})
    cfg = DepthTrainConfig(model=TINY, batch_size=6, colour_jitter=0.0)
    batches = _Batches(data, cfg, stereo_hints(left, right, 0.3))
    flipped = 0
    for step in range(4):
        _, lt, rt, ht, _ = batches.batch(step)
        for i in range(6):
            hl = torch.nan_to_num(ht[i : i + 1, :1])
            v = torch.isfinite(ht[i : i + 1, :1])
            est = warp_horizontal(rt[i : i + 1], -hl)
            assert float((est - lt[i : i + 1]).abs().mean(1, keepdim=True)[v].mean()) < 0.03
            as_stored = [np.allclose(lt[i].numpy(), x.transpose(2, 0, 1) / 255.0) for x in left]
            flipped += not any(as_stored)
    assert 0 < flipped < 24  # both kinds of sample were checked


def test_mirrored_post_processing_blends_the_two_predictions(tmp_path):
    plain, mirrored = np.zeros((1, 2, 40), np.float32), np.ones((1, 2, 40), np.float32)
    b = blend_mirrored(plain, mirrored)[0, 0]
    assert b[0] == 1.0 and b[-1] == 0.0  # left edge: mirrored only; right edge: plain only
    assert np.allclose(b[5:35], 0.5)
    torch.manual_seed(0)
    net = MonodepthNet(TINY.encoder, TINY.decoder).eval()
    meta = {
        "input_size": [64, 32],
        "camera": {"baseline_m": 0.12, "focal_px_input": 32.0},
        "normalisation": {"mean": [0.5] * 3, "std": [0.25] * 3},
    }
    path = tmp_path / "d.pt"
    save_depth_model(path, net, TINY, meta)
    m = DepthModel.load(path)
    rgb = np.random.default_rng(5).integers(0, 256, (2, 32, 64, 3), dtype=np.uint8)
    raw = m.disparity(rgb, post_process=False)
    mir = m.disparity(np.ascontiguousarray(rgb[:, :, ::-1]), post_process=False)[:, :, ::-1]
    assert not m.post_process  # weights calibrated without it keep their behaviour
    assert np.array_equal(m.disparity(rgb), raw)
    m.post_process = True  # what calibrate() records for new weights
    assert np.allclose(m.disparity(rgb), blend_mirrored(raw, mir), atol=1e-6)
    # predict: the weights' choice by default, plain when asked (an episode's choice)
    one = rgb[0]
    assert np.allclose(m.predict(one, post_process=False), m.to_depth(raw[0]), atol=1e-5)
    assert np.allclose(m.predict(one), m.to_depth(blend_mirrored(raw, mir)[0]), atol=1e-5)


def test_the_full_resolution_loss_changes_only_the_coarse_scales():
    """Monodepth2's variant: scale 0 is the same; coarser scales are judged at full size, so
    a coarse disparity that is right at full resolution costs what the fine one does."""
    rng = np.random.default_rng(6)
    h, w, k = 32, 64, 4
    left, right = _tensors(rng, 1, h, w, k)
    d0 = torch.full((1, 2, h, w), k / w)
    coarse = [torch.full((1, 2, h // 2**s, w // 2**s), k / w) for s in (1, 2, 3)]
    kw = {"smooth_weight": 0.0}
    one = [monodepth_loss([d0], left, right, full_res=f, **kw)[1]["total"] for f in (0, 1)]
    assert one[0] == one[1]
    four = monodepth_loss([d0, *coarse], left, right, full_res=True, **kw)[1]
    assert four["appearance"] == pytest.approx(4 * one[0], rel=1e-5)  # each scale as scale 0
    plain = monodepth_loss([d0, *coarse], left, right, **kw)[1]
    assert plain["appearance"] != pytest.approx(four["appearance"], rel=1e-3)
    assert not dataclasses.asdict(DepthTrainConfig())["depth_hints"]  # the shipped recipe


def test_the_wide_search_must_reach_beyond_the_nets_largest_disparity():
    assert DepthTrainConfig().hint_beyond_cap == 0.0  # off by default
    assert DepthTrainConfig(hint_beyond_cap=0.7).hint_beyond_cap == 0.7
    with pytest.raises(ValueError, match=r"hint_beyond_cap: must be 0 or above"):
        DepthTrainConfig(hint_beyond_cap=0.3)


def test_a_tie_tolerance_uses_hints_that_explain_an_untextured_surface_as_well():
    h, w = 16, 32
    grey = torch.full((1, 3, h, w), 0.5)  # no texture: every disparity reconstructs it alike
    pred = torch.full((1, 2, h, w), 2 / w)
    hint = torch.full((1, 2, h, w), 5 / w)
    assert not hint_masks(pred, hint, grey, grey, 0.85).any()  # strict: never better
    assert hint_masks(pred, hint, grey, grey, 0.85, tie=0.002).all()
    # nearer-only: the tie goes to a hint nearer than the prediction, not to a farther one
    assert hint_masks(pred, hint, grey, grey, 0.85, tie=0.002, tie_nearer=True).all()
    farther = torch.full_like(pred, 1 / w)
    assert not hint_masks(pred, farther, grey, grey, 0.85, tie=0.002, tie_nearer=True).any()
    # on texture a wrong hint still loses by more than the tolerance
    rng = np.random.default_rng(6)
    left, right = _tensors(rng, 1, h, w, 4)
    true, wrong = torch.full_like(pred, 4 / w), torch.full_like(pred, 1 / w)
    used = hint_masks(true, wrong, left, right, 0.85, tie=0.002)[:, :, :, 6:-6]
    assert used.float().mean() < 0.05
    assert DepthTrainConfig().hint_tie == 0.0 and not DepthTrainConfig().hint_tie_nearer
    with pytest.raises(ValueError, match=r"hint_tie"):
        DepthTrainConfig(hint_tie=-0.1)
    with pytest.raises(ValueError, match=r"hint_tie_nearer: needs hint_tie"):
        DepthTrainConfig(hint_tie_nearer=True)


def test_near_shares_count_the_hinted_pixels_within_the_range_over_both_views():
    # focal length half the width, baseline 0.12 m: disparity 0.06 / z
    z = np.array(
        [[[[0.3, 0.45, 0.55, np.nan]], [[0.2, np.nan, 2.0, 3.0]]], [[[1.0] * 4], [[np.nan] * 4]]],
        np.float32,
    )  # (2 pairs, 2 views, 1, 4)
    hints = np.where(np.isfinite(z), 0.06 / z, np.nan).astype(np.float16)
    shares = near_shares(hints, 0.5, 0.12, 0.5)
    assert shares.shape == (2,) and shares.dtype == np.float64
    assert shares.tolist() == [3 / 8, 0.0]  # 0.3, 0.45 and 0.2 m of the first pair's 8 pixels
    assert near_shares(hints, 0.5, 0.12, 1.5).tolist() == [4 / 8, 4 / 8]
    with pytest.raises(ValueError, match="near_m"):
        near_shares(hints, 0.5, 0.12, 0.0)


def test_near_oversampling_draws_the_pairs_by_their_weights_and_needs_hints():
    from hetnav.perception.training import WeightedSampler

    w = np.array([1.0, 1.0, 8.0, 0.0])
    a = WeightedSampler(w, 8, 0, 5)
    b = WeightedSampler(w, 8, 0, 5)
    draws = np.concatenate([a.indices(s) for s in range(500)])
    assert np.array_equal(draws[:80], np.concatenate([b.indices(s) for s in range(10)]))
    assert np.array_equal(a.indices(123), b.indices(123))  # a step's draw is its own
    counts = np.bincount(draws, minlength=4) / len(draws)
    assert counts[3] == 0.0
    assert counts[2] == pytest.approx(0.8, abs=0.02) and counts[0] == pytest.approx(0.1, abs=0.02)
    with pytest.raises(ValueError, match="weights"):
        WeightedSampler(np.zeros(3), 8, 0, 5)
    with pytest.raises(ValueError, match="weights"):
        WeightedSampler(np.array([1.0, -1.0]), 8, 0, 5)
    assert DepthTrainConfig().near_oversample == 0.0  # off by default
    with pytest.raises(ValueError, match="near_oversample: needs depth_hints"):
        DepthTrainConfig(near_oversample=10.0)
    with pytest.raises(ValueError, match="near_oversample_m"):
        DepthTrainConfig(depth_hints=True, near_oversample=10.0, near_oversample_m=0.0)
    with pytest.raises(ValueError, match="near_oversample"):
        DepthTrainConfig(depth_hints=True, near_oversample=-1.0)


def test_batches_with_weights_draw_only_the_weighted_pairs():
    from hetnav.perception.train_depth import DepthTrainData, _Batches

    rng = np.random.default_rng(7)
    h, w = 32, 64
    pairs = [_pair(rng, h, w, int(k)) for k in (3, 5, 7, 9)]
    left = np.stack([p[0] for p in pairs])
    right = np.stack([p[1] for p in pairs])
    data = DepthTrainData(left, right, left[:0], right[:0], {}, "0" * 64, {})
    cfg = DepthTrainConfig(model=TINY, batch_size=4, colour_jitter=0.0, hflip=False)
    batches = _Batches(data, cfg, weights=np.array([0.0, 0.0, 1.0, 0.0]))
    for step in range(3):
        _, lt, _, _, _ = batches.batch(step)
        for i in range(4):
            assert np.allclose(lt[i].numpy(), left[2].transpose(2, 0, 1) / 255.0)


def test_region_smoothness_counts_only_neighbours_inside_the_region():
    from hetnav.perception.depth_losses import region_smoothness

    d = torch.zeros(1, 1, 4, 4)
    d[0, 0, :, 2:] = 1.0  # a step between columns 1 and 2
    inside = torch.zeros(1, 1, 4, 4, dtype=torch.bool)
    inside[0, 0, :, 1:3] = True  # the region straddles the step: 4 horizontal pairs
    assert float(region_smoothness(d, inside)) == pytest.approx(4 / 16)
    left_only = torch.zeros_like(inside)
    left_only[0, 0, :, :2] = True  # no pair of region pixels crosses the step
    assert float(region_smoothness(d, left_only)) == 0.0
    assert float(region_smoothness(d, torch.zeros_like(inside))) == 0.0


def test_region_smoothness_adds_to_the_loss_only_with_regions_and_a_weight():
    rng = np.random.default_rng(8)
    h, w = 32, 64
    left, right = _tensors(rng, 2, h, w, 4)
    disps = [torch.rand(2, 2, h // 2**s, w // 2**s) * 0.05 for s in range(4)]
    regions = torch.zeros(2, 2, h, w, dtype=torch.bool)
    regions[:, :, 8:24, 16:48] = True
    base, parts0 = monodepth_loss(disps, left, right)
    off, _ = monodepth_loss(disps, left, right, regions=regions)
    on, parts = monodepth_loss(disps, left, right, regions=regions, region_smooth_weight=1.0)
    assert float(off) == float(base) and parts0["region"] == 0.0
    assert parts["region"] > 0 and float(on) > float(base)
    # the regions alone carry the term: none, and it is the plain loss again
    none, _ = monodepth_loss(
        disps, left, right, regions=torch.zeros_like(regions), region_smooth_weight=1.0
    )
    assert float(none) == pytest.approx(float(base))
    with pytest.raises(ValueError, match="region_smooth_weight"):
        DepthTrainConfig(region_smooth_weight=-1.0)


def test_batches_mirror_and_swap_the_regions_with_the_pair():
    from hetnav.perception.train_depth import DepthTrainData, _Batches

    rng = np.random.default_rng(9)
    h, w = 16, 32
    pairs = [_pair(rng, h, w, 3) for _ in range(4)]
    left = np.stack([p[0] for p in pairs])
    right = np.stack([p[1] for p in pairs])
    regions = np.zeros((4, 2, h, w), bool)
    regions[:, 0, :, :5] = True  # left view: its leftmost columns; right view: none
    data = DepthTrainData(left, right, left[:0], right[:0], {}, "0" * 64, {})
    cfg = DepthTrainConfig(model=TINY, batch_size=4, colour_jitter=0.0)
    batches = _Batches(data, cfg, regions=regions)
    kinds = set()
    for step in range(6):
        _, lt, _, _, r = batches.batch(step)
        assert r is not None and r.shape == (4, 2, h, w)
        for i in range(4):
            img = lt[i].numpy()
            flipped = not any(np.allclose(img, x.transpose(2, 0, 1) / 255.0) for x in left)
            kinds.add(flipped)
            if flipped:  # the mirrored left view is now the right one, its columns at the right
                assert not r[i, 0].any() and bool(r[i, 1, :, -5:].all())
                assert not r[i, 1, :, :-5].any()
            else:
                assert bool(r[i, 0, :, :5].all()) and not r[i, 1].any()
    assert kinds == {True, False}
