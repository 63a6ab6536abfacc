"""``hetnav plan``: draws the Fig. 9 PNG; bad arguments are one-line errors, exit 2."""

from __future__ import annotations

import pytest

import hetnav.cli as cli
from hetnav.mapping.mapio import write_map
from hetnav.worldgen import generate
from hetnav.worldgen.groundtruth import occupancy_grid


@pytest.fixture()
def office_map(tmp_path, monkeypatch):
    # only this command group, so the test does not depend on the others being importable
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("hetnav.planning.cli",))
    spec = generate("office", 3)
    grid = occupancy_grid(spec, 0.05, (0.0, 0.6))
    return write_map(grid, tmp_path / "office.yaml"), spec


def test_plan_draws_png(office_map, tmp_path, capsys):
    yaml_path, spec = office_map
    out = tmp_path / "fig9.png"
    rc = cli.main(
        [
            "plan",
            str(yaml_path),
            "--start",
            f"{spec.start.x},{spec.start.y}",
            "--goal",
            f"{spec.goal.x},{spec.goal.y}",
            "--png",
            str(out),
        ]
    )
    assert rc == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "roadmap" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--start", "1,x", "--goal", "3,3"], "--start"),
        (["--start", "1,2,3", "--goal", "3,3"], "--start"),
        (["--start", "1,1", "--goal", "nan,3"], "--goal"),
        (["--start", "0,0", "--goal", "3.75,10.45"], "start"),  # inside the wall
        (["--start=-50,0", "--goal", "3.75,10.45"], "outside"),  # negatives need "="
        (["--start", "8.9,1.6", "--goal", "3.75,10.45", "--png", "x.jpg"], "--png"),
    ],
)
def test_bad_arguments(office_map, capsys, args, needle):
    yaml_path, _ = office_map
    rc = cli.main(["plan", str(yaml_path), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("hetnav: error:") and err.count("\n") == 1
    assert needle in err


def test_missing_map(office_map, tmp_path, capsys):
    rc = cli.main(["plan", str(tmp_path / "nope.yaml"), "--start", "1,1", "--goal", "2,2"])
    assert rc == 2
    assert capsys.readouterr().err.startswith("hetnav: error:")
