"""``hetnav map ...`` and ``hetnav bench mapping``: outputs, figures, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hetnav.cli import main
from hetnav.mapping.logs import read_trajectory
from hetnav.mapping.mapio import read_map
from hetnav.mapping.synthetic import drive, room_segments

SEGS = room_segments(6.0, 5.0, boxes=((2.5, 2.0, 3.5, 3.0),))


def _carmen(path: Path, n: int = 40) -> np.ndarray:
    """A CARMEN log of a drive along a line through the room; returns the true poses."""
    t = np.linspace(0.0, 1.0, n)
    truth = np.stack([1.0 + 4.0 * t, 1.0 + 0.3 * np.sin(3 * t), 0.3 * np.cos(3 * t)], -1)
    log = drive(SEGS, truth, np.random.default_rng(0), beams=181, fov_rad=np.pi, sigma_m=0.005)
    lines = []
    for i in range(len(log)):
        r = np.where(np.isfinite(log.ranges[i]), log.ranges[i], 81.83)
        o = log.odometry[i]
        lines.append(
            f"FLASER {r.size} {' '.join(f'{v:.3f}' for v in r)} {o[0]:.5f} {o[1]:.5f} "
            f"{o[2]:.5f} {o[0]:.5f} {o[1]:.5f} {o[2]:.5f} {log.stamps[i]:.6f} test 0"
        )
    path.write_text("\n".join(lines) + "\n")
    return truth


def test_evaluate_prints_and_writes_the_figures(tmp_path: Path, capsys) -> None:
    (tmp_path / "t.txt").write_text("1.0 0 0 0\n2.0 1 0 0.1\n3.0 2 0 0.2\n")
    (tmp_path / "r.rel").write_text("1.0 2.0 0.9 0 0 0 0 0.1\n2.0 3.0 1 0 0 0 0 0.1\n")
    rc = main(["map", "evaluate", str(tmp_path / "t.txt"), "--relations", str(tmp_path / "r.rel"),
               "--json", str(tmp_path / "e.json")])  # fmt: skip
    assert rc == 0
    fig = json.loads((tmp_path / "e.json").read_text())
    assert set(fig) == {"trans_mean_m", "trans_std_m", "rot_mean_deg", "rot_std_deg", "relations"}
    assert fig["relations"] == 2
    # relation 1: (1, 0) against (0.9, 0); relation 2: (cos 0.1, -sin 0.1) against (1, 0)
    expect = (0.1 + np.hypot(1 - np.cos(0.1), np.sin(0.1))) / 2
    assert fig["trans_mean_m"] == pytest.approx(expect)
    assert fig["rot_mean_deg"] == pytest.approx(0.0, abs=1e-9)
    assert "relations 2: translation 0.1000" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["map", "evaluate", "{d}/none.txt", "--relations", "{d}/r.rel"], "none.txt: no such file"),
        (["map", "evaluate", "{d}/t.txt", "--relations", "{d}/bad.rel"], "bad.rel:1: a relation"),
        (["map", "evaluate", "{d}/t.txt", "--relations", "{d}/far.rel"], "no relation has both"),
        (["map", "from-log", "{d}/t.txt", "-o", "{d}/m.png"], "expected a .yaml map"),
        (["map", "from-log", "{d}/bad.log", "-o", "{d}/m.yaml"], "bad.log:2: FLASER"),
        (["map", "from-log", "{d}/t.txt", "-o", "{d}/m.yaml", "--particles", "0"], "--particles"),
        (["map", "build", "{d}/none.json", "-o", "{d}/m.yaml"], "none.json"),
    ],
)
def test_user_errors_are_one_line(tmp_path: Path, capsys, argv: list[str], words: str) -> None:
    (tmp_path / "t.txt").write_text("1.0 0 0 0\n2.0 1 0 0.1\n")
    (tmp_path / "r.rel").write_text("1.0 2.0 0.9 0 0 0 0 0.1\n")
    (tmp_path / "bad.rel").write_text("1.0 2.0\n")
    (tmp_path / "far.rel").write_text("7.0 8.0 0.9 0 0 0 0 0.1\n")
    (tmp_path / "bad.log").write_text("# ok\nFLASER 3 1 2\n")
    rc = main([a.format(d=tmp_path) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("hetnav: error: ") and err.count("\n") == 1 and words in err


def test_from_log_writes_map_png_trajectory_and_figures(tmp_path: Path, capsys) -> None:
    truth = _carmen(tmp_path / "drive.log")
    out = tmp_path / "out" / "drive.yaml"
    rc = main(["map", "from-log", str(tmp_path / "drive.log"), "-o", str(out), "--particles", "4",
               "--linear-update", "0.2", "--angular-update", "0.2", "--no-progress",
               "--json", str(tmp_path / "f.json")])  # fmt: skip
    assert rc == 0
    grid, meta = read_map(out)
    assert meta.resolution == 0.05 and (grid.trinary() == 1).sum() > 100
    assert out.with_suffix(".png").stat().st_size > 1000
    stamps, poses = read_trajectory(out.with_name("drive.trajectory.txt"))
    assert len(stamps) == 40
    # odometry frame: the first pose is the first odometry pose; the path is close to truth
    assert np.abs(poses[:, :2] - truth[:, :2]).max() < 0.3
    fig = json.loads((tmp_path / "f.json").read_text())
    assert fig["scans"] == 40 and fig["particles"] == 4
    assert "40 scans" in capsys.readouterr().out


def test_bench_mapping_raycast_only(tmp_path: Path) -> None:
    rc = main(["bench", "mapping", "--skip-intel", "--repeat", "3", "--out", str(tmp_path),
               "--json", str(tmp_path / "b.json")])  # fmt: skip
    assert rc == 0
    fig = json.loads((tmp_path / "b.json").read_text())
    assert fig["raycast_360_ms"] > 0 and fig["intel_910_s"] is None
    assert "ray-cast update" in (tmp_path / "mapping.md").read_text()
