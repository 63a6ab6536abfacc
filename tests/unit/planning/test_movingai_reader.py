"""The Moving AI readers on small files written here (no shared data needed)."""

from __future__ import annotations

import pytest

from hetnav.errors import MapFormatError
from hetnav.planning.astar import astar
from hetnav.planning.movingai import read_movingai_map, read_scenarios

MAP = "type octile\r\nheight 3\r\nwidth 4\r\nmap\r\n.@..\r\n.T.G\r\n....\r\n"


def test_reads_map_rows_as_y(tmp_path):
    p = tmp_path / "m.map"
    p.write_bytes(MAP.encode())
    free = read_movingai_map(p)
    assert free.shape == (3, 4)
    assert free[0].tolist() == [True, False, True, True]  # row 0 = first row = y 0
    assert free[1].tolist() == [True, False, True, True]  # 'T' blocked, 'G' passable
    # (x, y) = (0, 0) to (2, 0): down, across row 2 and up again; no diagonal may cut the
    # corners of the blocked column
    assert astar(free, (0, 0), (2, 0)).cost == pytest.approx(6.0)


def test_scenarios(tmp_path):
    p = tmp_path / "m.map.scen"
    p.write_text("version 1\n0\tm.map\t4\t3\t0\t0\t2\t0\t4.82842712\n")
    (prob,) = read_scenarios(p)
    assert prob.start == (0, 0) and prob.goal == (2, 0)
    assert prob.optimal_length == pytest.approx(4.82842712)


@pytest.mark.parametrize(
    "text",
    [
        "type octile\nheight 2\nwidth 2\nmap\n..\n",  # too few rows
        "type octile\nheight 1\nwidth 2\nmap\n.X\n",  # unknown terrain
        "type octile\nwidth 2\nmap\n..\n",  # no height
    ],
)
def test_bad_maps(tmp_path, text):
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(MapFormatError):
        read_movingai_map(p)


def test_bad_scenarios(tmp_path):
    p = tmp_path / "bad.scen"
    p.write_text("version 1\n0\tm.map\t4\n")
    with pytest.raises(MapFormatError):
        read_scenarios(p)
