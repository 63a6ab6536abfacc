"""The episode picture frames the run, not the whole map (``episode_view``)."""

from __future__ import annotations

import base64
import zlib

import numpy as np

from hetnav.report.episodeplot import episode_view, plot_episode


def _map(w_cells: int, h_cells: int, res: float, origin=(0.0, 0.0)) -> dict:
    t = np.zeros((h_cells, w_cells), dtype=np.int8)
    return {
        "resolution": res,
        "origin": list(origin),
        "shape": [h_cells, w_cells],
        "trinary": base64.b64encode(zlib.compress(t.tobytes())).decode("ascii"),
    }


def _log(**kw) -> dict:
    d = {
        "world": "w",
        "seed": 0,
        "config": "fusion",
        "outcome": "success",
        "cause": None,
        "spl": 1.0,
        "replans": 0,
        "map_grid": _map(1200, 1200, 0.05),  # 60 m x 60 m
        "start": [40.0, 50.0, 0.0],
        "goal": [30.0, 52.0],
        "plans": [{"t": 0.0, "reason": "initial plan", "points": [[40, 50], [35, 53], [30, 52]]}],
        "trajectory": {"truth": [[40.0, 50.0, 0.0], [38.0, 49.0, 0.0]], "estimate": []},
        "obstacles": [],
        "tracks": [{"xy": [36.0, 54.0], "lidar": True, "camera": True, "footprint": []}],
    }
    d.update(kw)
    return d


def test_a_run_in_one_corner_of_a_large_map_is_framed_with_a_margin():
    x0, x1, y0, y1 = episode_view(_log(), margin_m=1.5)
    assert (x0, x1) == (30.0 - 1.5, 40.0 + 1.5)
    assert (y0, y1) == (49.0 - 1.5, 54.0 + 1.5)  # the trajectory's low point, the belief


def test_the_frame_stays_within_the_map():
    d = _log(start=[0.5, 0.5, 0.0], goal=[3.0, 59.5])
    x0, x1, y0, y1 = episode_view(d, margin_m=1.5)
    assert x0 == 0.0 and y0 == 0.0 and y1 == 60.0
    assert x1 == 40.0 + 1.5


def test_the_picture_is_drawn(tmp_path):
    png = plot_episode(_log(), tmp_path / "e.png")
    assert png.stat().st_size > 1000
