"""The command line with bad input (issue 12): a damaged file or a malformed argument gives
exit code 2 and one line ``hetnav: error: ...`` on stderr naming the file (or the option),
no traceback; ``--debug`` shows the traceback.

The fuzzed commands are the ones that stay cheap when the damage leaves a valid input
(``worlds check``, ``plan``, ``map evaluate``, ``map from-log``, ``report``); the commands
that would then run episodes or render data sets (``run``, ``suite``, ``eval seg|depth``)
get fixed bad files.
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hetnav.cli import main
from property_tests.fuzz_support import byte_damage, json_field_damage, token_damage
from property_tests.test_fuzz_parsers import (
    MAP_YAML,
    RELATIONS,
    REPORT_SUITE,
    RESULT_LINES,
    TRAJECTORY,
    WORLD_BYTES,
    WORLD_DOC,
    _map_files,
)

CARMEN_SMALL = (
    "FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.0 h 1.0\nFLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 2.0 h 2.0\n"
)
FEW = settings(max_examples=max(10, settings.default.max_examples // 2))


def run_cli(*argv: str) -> tuple[int, str, str]:
    """``hetnav ARGV`` in-process: ``(exit code, stdout, stderr)``; argparse's SystemExit
    counts as the exit code it carries."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(argv))
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_error(rc: int, err: str, *names: str) -> None:
    assert rc == 2, (rc, err)
    assert err.startswith("hetnav: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for n in names:
        assert n in err, (n, err)


def assert_ok_or_one_line(rc: int, err: str, *names: str) -> None:
    """Either the command worked (the damage left a valid input) or it failed the contract's
    way; nothing else (a traceback, another exit code, several lines)."""
    if rc == 0:
        assert "Traceback" not in err
        return
    assert_one_line_error(rc, err)
    if not err.startswith("hetnav: error: hetnav"):  # argparse's own usage errors
        assert any(n in err for n in names), (names, err)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz-cli")
    _map_files(d)
    (d / "rel.txt").write_text(RELATIONS)
    (d / "traj.txt").write_text(TRAJECTORY)
    (d / "c.log").write_text(CARMEN_SMALL)
    rep = d / "report"
    rep.mkdir()
    (rep / "suite.json").write_text(json.dumps({**REPORT_SUITE, "baseline": None}))
    (rep / "results.jsonl").write_text(json.dumps(RESULT_LINES[1] | {"id": "w/lidar/r000"}) + "\n")
    return d


def _damaged(valid: str | bytes) -> st.SearchStrategy[bytes]:
    raw = valid.encode() if isinstance(valid, str) else valid
    out = byte_damage(raw)
    if isinstance(valid, str):
        out = out | token_damage(valid).map(lambda t: t[0].encode())
    return out


@FEW
@given(
    st.sampled_from(["world", "map", "traj", "rel", "log", "report"]).flatmap(
        lambda kind: st.tuples(
            st.just(kind),
            {
                "world": _damaged(WORLD_BYTES)
                | json_field_damage(WORLD_DOC).map(lambda d: d[0].encode()),
                "map": _damaged(MAP_YAML),
                "traj": _damaged(TRAJECTORY),
                "rel": _damaged(RELATIONS),
                "log": _damaged(CARMEN_SMALL),
                "report": json_field_damage(REPORT_SUITE).map(lambda d: d[0].encode()),
            }[kind],
        )
    )
)
def test_a_damaged_file_is_one_line_and_exit_2(work, kind_raw):
    kind, raw = kind_raw
    if kind == "world":
        p = work / "w.json"
        argv = ["worlds", "check", str(p)]
    elif kind == "map":
        p = work / "d.yaml"
        argv = ["plan", str(p), "--start", "-0.9,2.2", "--goal", "-0.7,2.2"]
    elif kind in ("traj", "rel"):
        p = work / f"d-{kind}.txt"
        other = work / ("rel.txt" if kind == "traj" else "traj.txt")
        t, r = (p, other) if kind == "traj" else (other, p)
        argv = ["map", "evaluate", str(t), "--relations", str(r)]
    elif kind == "log":
        p = work / "d.log"
        argv = [
            "map",
            "from-log",
            str(p),
            "-o",
            str(work / "out" / "m.yaml"),
            "--particles",
            "1",
            "--no-progress",
        ]
    else:
        p = work / "report" / "suite.json"
        argv = ["report", str(work / "report")]
    p.write_bytes(raw)
    rc, _, err = run_cli(*argv)
    assert_ok_or_one_line(rc, err, str(p), str(p.parent))


NUMBERS = st.one_of(
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e999",
            "-1",
            "0",
            "",
            "x",
            "1,2,3",
            "1e-400",
            "9" * 5000,
            "--",
            "-",
            " ",
            "0x10",
            "1_0",
            "\u0661",
        ]
    ),
    st.text(max_size=8),
    st.floats().map(str),
    st.integers().map(str),
)


#: commands whose options get drawn values {a} {b} {c}; each fails (a missing file, an
#: unknown parameter) once its options pass, so no real work starts
ARGUMENTS = {
    "plan": "plan {w}/m.yaml --start={a},{b} --goal={b} --radius={c}",
    "from-log": "map from-log {w}/missing.log -o {w}/o.yaml --fov-deg={a} --range-max={b} "
    "--particles={c}",
    "run": "run {w}/missing.json --camera={a}x{b} --obstacles={c} --seed={a}",
    "generate": "worlds generate --kind corridor --seed={a} --param={b}={c} "
    "--param=nonsense=1 -o {w}/g.json",
}


@FEW
@given(st.sampled_from(sorted(ARGUMENTS)), st.tuples(NUMBERS, NUMBERS, NUMBERS))
def test_malformed_arguments(work, which, values):
    """Drawn values for the numeric and format options of cheap commands."""
    a, b, c = values
    argv = [t.format(w=work, a=a, b=b, c=c) for t in ARGUMENTS[which].split()]
    rc, _, err = run_cli(*argv)
    assert_ok_or_one_line(rc, err, "--", str(work), "generator.params.")


# -- fixed bad files for the commands that would do real work on a valid one ------------------
def _bad_files(work: Path) -> list[tuple[list[str], Path]]:
    d = work / "fixed"
    d.mkdir(exist_ok=True)
    world = d / "bad.json"
    world.write_text(json.dumps({**WORLD_DOC, "walls": [{"x0": "a"}]}))
    suite = d / "bad.toml"
    suite.write_text('configs = ["lidar"]\n[[worlds]]\nfile = "../../../etc/passwd"\n')
    cfg = d / "bad-slam.toml"
    cfg.write_text("particles = nan\n")
    weights = d / "bad.pt"
    weights.write_bytes(b"PK\x03\x04 not a zip")
    yaml_map = d / "evil.yaml"
    yaml_map.write_text(MAP_YAML.replace("image: m.pgm", "image: /etc/passwd"))
    return [
        (["run", str(world), "--config", "lidar"], world),
        (["suite", str(suite), "--out", str(d / "out")], suite),
        (
            ["map", "from-log", str(work / "c.log"), "-o", str(d / "m.yaml"), "--config", str(cfg)],
            cfg,
        ),
        (["eval", "seg", "--weights", str(weights)], weights),
        (["eval", "depth", "--weights", str(weights)], weights),
        (["eval", "depth-ceiling", "--init", str(weights)], weights),
        (["plan", str(yaml_map), "--start", "0,0", "--goal", "1,1"], yaml_map),
        (
            [
                "worlds",
                "generate",
                "--kind",
                "from-map",
                "--seed",
                "0",
                "--map",
                str(yaml_map),
                "-o",
                str(d / "g.json"),
            ],
            yaml_map,
        ),
        # an output path under a file: the CLI's net for OSError
        (
            [
                "map",
                "evaluate",
                str(work / "traj.txt"),
                "--relations",
                str(work / "rel.txt"),
                "--json",
                "/dev/null/figures.json",
            ],
            "/dev/null",
        ),
    ]


def test_fixed_bad_files(work):
    for argv, named in _bad_files(work):
        rc, _, err = run_cli(*argv)
        assert_one_line_error(rc, err, str(named))
    assert not (work / "fixed" / "out" / "results.jsonl").exists()


def test_debug_shows_the_traceback(work):
    """In a real process: without --debug one line and exit 2, with it the traceback."""
    bad = work / "debug.json"
    bad.write_text('{"version": 1, "name": 5}')
    cmd = [sys.executable, "-m", "hetnav.cli"]
    plain = subprocess.run([*cmd, "worlds", "check", str(bad)], capture_output=True, text=True)
    assert_one_line_error(plain.returncode, plain.stderr, str(bad), "name")
    debug = subprocess.run(
        [*cmd, "--debug", "worlds", "check", str(bad)], capture_output=True, text=True
    )
    assert debug.returncode != 0 and debug.returncode != 2
    assert "Traceback (most recent call last)" in debug.stderr
    assert "hetnav.errors.SpecError" in debug.stderr and str(bad) in debug.stderr
