"""``hetnav bench planning`` on shrunken inputs: the figures and their keys, the grids."""

from __future__ import annotations

import argparse
import importlib.util

import numpy as np
import pytest
from scipy import ndimage

from hetnav.bench import planning as bench
from hetnav.planning.astar import astar, dijkstra_costs


def test_grids_are_connected_corner_to_corner():
    rnd = bench.random_grid(64, 0.2, np.random.default_rng(0))
    assert rnd.shape == (64, 64) and 0.7 < rnd.mean() < 0.9
    lab = ndimage.label(rnd)[0]
    assert lab[0, 0] == lab[-1, -1]
    maze = bench.maze_grid(13, 4, 1, np.random.default_rng(1))
    assert maze.shape == (64, 64) and maze[0, 0] and maze[-1, -1]
    lab, n = ndimage.label(maze)
    assert n == 1  # a perfect maze: one corridor system
    a = bench.maze_grid(13, 4, 1, np.random.default_rng(1))
    np.testing.assert_array_equal(a, maze)


def _tiny_movingai(folder, rng):
    free = rng.random((12, 15)) > 0.25
    rows = ["".join("." if f else "@" for f in row) for row in free]
    (folder / "tiny.map").write_text(
        "type octile\nheight 12\nwidth 15\nmap\n" + "\n".join(rows) + "\n"
    )
    cells = np.argwhere(free)
    lines = ["version 1"]
    for _ in range(20):
        s = cells[rng.integers(len(cells))]
        d = dijkstra_costs(free, (s[1], s[0]))
        reach = np.argwhere(np.isfinite(d))
        g = reach[rng.integers(len(reach))]
        lines.append(f"0\ttiny.map\t15\t12\t{s[1]}\t{s[0]}\t{g[1]}\t{g[0]}\t{d[g[0], g[1]]:.8f}")
    (folder / "tiny.map.scen").write_text("\n".join(lines) + "\n")


def test_run_gives_exactly_the_issue_figures(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "GRID_SIZE", 64)
    monkeypatch.setattr(bench, "ROADMAP_SIDE_M", 8.0)
    _tiny_movingai(tmp_path, np.random.default_rng(3))
    args = argparse.Namespace(movingai=str(tmp_path), repeat=1)
    result = bench.run(args)
    assert set(result.figures) == {
        "astar4_ratio_vs_pyastar2d",
        "octile_ratio_vs_pyastar2d_4conn",
        "voronoi_ratio_vs_skeletonize",
        "replan_ms",
        "movingai_matched",
        "movingai_total",
    }
    assert result.figures["movingai_total"] == 20
    assert result.figures["movingai_matched"] == 20
    assert result.figures["replan_ms"] > 0
    if importlib.util.find_spec("pyastar2d") is None:
        assert result.figures["astar4_ratio_vs_pyastar2d"] is None
        assert any("pyastar2d is not installed" in n for n in result.notes)
    else:
        assert result.figures["astar4_ratio_vs_pyastar2d"] > 0
    assert "| replan" in result.table()


def test_run_without_movingai_has_no_movingai_keys(monkeypatch):
    monkeypatch.setattr(bench, "GRID_SIZE", 32)
    monkeypatch.setattr(bench, "ROADMAP_SIDE_M", 6.0)
    result = bench.run(argparse.Namespace(movingai=None, repeat=1))
    assert "movingai_total" not in result.figures


def test_bad_movingai_folder(tmp_path):
    from hetnav.errors import UsageError

    with pytest.raises(UsageError, match="--movingai: .*nope is not a folder"):
        bench.run(argparse.Namespace(movingai=str(tmp_path / "nope"), repeat=1))


def test_astar_agrees_with_pyastar2d_when_installed():
    pyastar2d = pytest.importorskip("pyastar2d", reason="optional bench dependency")
    free = bench.random_grid(80, 0.3, np.random.default_rng(5))
    w = np.where(free, 1.0, np.inf).astype(np.float32)
    ref = pyastar2d.astar_path(w, (0, 0), (79, 79), allow_diagonal=False)
    assert astar(free, (0, 0), (79, 79), connectivity=4).cost == len(ref) - 1
