"""The depth evaluation's accounting (hetnav.perception.evaluate_depth), on known numbers."""

import numpy as np
import pytest

from hetnav.perception.evaluate_depth import DEPTH_BANDS_M, DepthErrors, band_edges


def test_bands_split_at_the_nearest_depth_the_net_can_report():
    assert band_edges(0.0) == DEPTH_BANDS_M
    assert band_edges(0.2) == (0.0, 0.2, 0.5, 1.0, 2.0, 4.0, 6.0)
    assert band_edges(0.5) == DEPTH_BANDS_M  # already an edge


def test_per_band_figures_add_up_to_the_headline_ones():
    truth = np.array([[0.1, 0.15, 0.3, 0.8, 1.5, 3.0, 5.0, 7.0, 0.0]], np.float32)
    pred = np.array([[0.2, 0.2, 0.3, 1.2, 1.5, 3.3, 4.2, 1.0, 2.0]], np.float32)
    e = DepthErrors(min_depth_m=0.2)
    e.add(pred, truth, None)
    f = e.figures()
    # seven pixels within 6 m (7.0 m and "nothing" are out)
    rel = np.abs(pred[0, :7] - truth[0, :7]) / truth[0, :7]
    assert f["pixels"] == 7 and f["abs_rel"] == pytest.approx(rel.mean())
    assert f["unrepresentable_share"] == pytest.approx(2 / 7)
    assert f["abs_rel_representable"] == pytest.approx(rel[2:].mean())
    # delta < 1.25: 0.3, 1.5, 3.3/3.0 and 5.0/4.2 pass; 1.2/0.8 = 1.5 fails
    assert f["delta1_representable"] == pytest.approx(4 / 5)
    assert f["delta1"] == pytest.approx(4 / 7)
    bands = e.bands()
    assert [b["lo_m"] for b in bands] == [0.0, 0.2, 0.5, 1.0, 2.0, 4.0]
    assert [round(b["share"] * 7) for b in bands] == [2, 1, 1, 1, 1, 1]
    assert sum(b["abs_rel_share"] for b in bands) == pytest.approx(1.0)
    assert bands[0]["abs_rel"] == pytest.approx(rel[:2].mean())
    assert bands[0]["delta1"] == 0.0
    assert [b["reportable"] for b in bands] == [False] + [True] * 5
    # without a limit nothing is set apart
    plain = DepthErrors()
    plain.add(pred, truth, None)
    g = plain.figures()
    assert g["unrepresentable_share"] == 0.0 and g["abs_rel_representable"] == g["abs_rel"]
