"""The ``hetnav`` command: outputs, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

from hetnav.cli import main
from hetnav.worldgen import WorldSpec, generate


def test_generate_check_show(tmp_path, cli):
    out = tmp_path / "o.json"
    rc, text, _ = cli("worlds", "generate", "--kind", "office", "--seed", "2", "-o", str(out))
    assert rc == 0 and "office floor" in text
    assert out.read_text() == generate("office", 2).to_json()
    rc, text, _ = cli("worlds", "check", str(out))
    assert rc == 0 and ": ok (office, seed 2)" in text
    png = tmp_path / "o.png"
    rc, _, _ = cli("worlds", "show", str(out), "--png", str(png))
    assert rc == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_generator_params_from_the_command_line(tmp_path, cli):
    out = tmp_path / "c.json"
    rc, _, _ = cli(
        "worlds",
        "generate",
        "--kind",
        "corridor",
        "--seed",
        "1",
        "--param",
        "layout=T",
        "--param",
        "width_m=2.2",
        "-o",
        str(out),
    )
    assert rc == 0
    spec = WorldSpec.load(out)
    assert spec.generator.params == {"layout": "T", "width_m": 2.2}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["worlds", "generate", "--kind", "castle", "--seed", "1", "-o", "x.json"],
            "invalid choice: 'castle'",
        ),
        (
            ["worlds", "generate", "--kind", "hall", "--seed", "x", "-o", "x.json"],
            "invalid int value: 'x'",
        ),
        (
            [
                "worlds",
                "generate",
                "--kind",
                "hall",
                "--seed",
                "1",
                "--param",
                "fill=7",
                "-o",
                "x.json",
            ],
            "generator.params.fill: must be a number in [0.0, 0.9], got 7",
        ),
        (["worlds", "check", "missing.json"], "missing.json: (file): no such file"),
        (["bench", "sensors", "--repeat", "0"], "--repeat must be >= 1"),
        (["nonsense"], "invalid choice: 'nonsense'"),
        (["eval", "depth-ceiling", "--schedule", "linear"], "invalid choice: 'linear'"),
    ],
)
def test_errors_are_one_line_exit_2(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    assert info.value.code == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("hetnav: error: ")
    assert message in err
    assert "Traceback" not in err


def test_bad_world_file_names_the_field(tmp_path, cli):
    bad = generate("hall", 1).to_dict()
    bad["obstacles"][3]["height"] = -0.2
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(bad))
    rc, _, err = cli("worlds", "check", str(p))
    assert rc == 2
    assert err == f"hetnav: error: {p}: obstacles[3].height: must be > 0, got -0.2\n"


def test_unwritable_output_fails_before_any_work(tmp_path, cli):
    import os

    if os.geteuid() == 0:
        pytest.skip("root ignores folder permissions")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, out, err = cli("bench", "sensors", "--json", str(ro / "f.json"))
        assert rc == 2 and "not writable" in err and out == ""
    finally:
        ro.chmod(0o700)


def test_output_path_that_is_a_file_fails_before_any_work(tmp_path, cli):
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    rc, out, err = cli("bench", "sensors", "--out", str(blocker / "sub"))
    assert rc == 2 and "output folder is not writable" in err and out == ""
    assert blocker.read_text() == "keep me"


def test_bench_sensors_writes_its_figures(tmp_path, cli):
    js = tmp_path / "s.json"
    rc, text, _ = cli(
        "bench",
        "sensors",
        "--repeat",
        "1",
        "--json",
        str(js),
        "--out",
        str(tmp_path / "bench"),
    )
    assert rc == 0 and "| 360-beam scan |" in text
    figures = json.loads(js.read_text())
    for key in ("scan_360_ms", "frame_256x128_ms", "frame_512x256_ms", "steps_per_s"):
        assert isinstance(figures[key], float) and figures[key] > 0
    assert (tmp_path / "bench" / "sensors.md").exists()


def test_bench_episode_writes_flat_figures(tmp_path, cli, map_cache):
    import torch

    threads = torch.get_num_threads()
    js = tmp_path / "e.json"
    rc, text, _ = cli(
        "bench",
        "episode",
        "--configs",
        "lidar",
        "--map",
        "ground_truth",
        "--repeat",
        "1",
        "--cache",
        str(map_cache),
        "--json",
        str(js),
        "--out",
        str(tmp_path / "bench"),
    )
    assert rc == 0 and "| rtf lidar |" in text and "rtf fusion" not in text
    figures = json.loads(js.read_text())
    assert all(not isinstance(v, dict | list) for v in figures.values())  # flat
    assert figures["rtf_lidar"] > 0 and figures["outcome_lidar"] == "success"
    assert figures["stage_ms.lidar.localization"] > 0
    # one torch thread while it runs, as in suites; the caller's count afterwards
    assert figures["torch_threads"] == 1 and torch.get_num_threads() == threads
    rc, _, err = cli("bench", "episode", "--configs", "lidar,nope")
    assert rc == 2 and "--configs: unknown configuration 'nope'" in err
    rc, _, err = cli("bench", "episode", "--configs", ",")
    assert rc == 2 and "--configs: none given (known: lidar," in err
    rc, _, err = cli("bench", "episode", "--threads", "0")
    assert rc == 2 and "--threads: must be in [1, 256], got 0" in err


def test_console_script_and_debug_flag(tmp_path):
    exe = [sys.executable, "-m", "hetnav.cli"]
    r = subprocess.run(
        exe + ["worlds", "check", str(tmp_path / "none.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = subprocess.run(
        exe + ["--debug", "worlds", "check", str(tmp_path / "none.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode != 0 and "Traceback" in r.stderr


_INTERRUPT_IN_SOURCE = """
import ctypes, sys
import hetnav.cli as cli
def interrupted():
    exec("raise KeyboardInterrupt")  # as a compiled extension's initialisation can
cli.build_parser = interrupted
rc = cli.main(["--version"])
mark = ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value
print(rc, mark)
"""


@pytest.mark.skipif(sys.version_info[:2] != (3, 11), reason="reads CPython 3.11's own variable")
def test_a_caught_interrupt_exits_with_130_not_as_killed_by_sigint():
    """A Ctrl-C during the imports exited ``python -m hetnav.cli`` as killed by SIGINT: a
    KeyboardInterrupt that leaves code run from source marks the interpreter, and the mark
    outlives the ``except`` that prints "interrupted" (CI caught it in the random-interruption
    suite test). After :func:`main` the mark is gone; the exit code itself is not tested here
    because whether an exit handler clears the mark depends on what was imported."""
    r = subprocess.run(
        [sys.executable, "-c", _INTERRUPT_IN_SOURCE], capture_output=True, text=True, check=False
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["130", "0"] and r.stderr == "hetnav: interrupted\n"


def test_eval_placement_reruns_one_placement_and_names_its_bad_arguments(tmp_path, cli):
    """The command a failing error-versus-distance property prints."""
    from hetnav.fusion.evaluate import Placement
    from hetnav.fusion.placement import FIGURES, FLAGS, measure

    pl = Placement("hall-5", "box", 2.0, 0.1, 0.3, (0.5, 0.5, 0.6, 0.0), 7)
    cmd = pl.command("noise_model", seed=3).split()[1:]  # without the program's name
    out = tmp_path / "p.json"
    rc, text, _ = cli(*cmd, "--out", str(tmp_path), "--json", str(out))
    assert rc == 0 and "fused range error" in text
    got = json.loads(out.read_text())
    want = measure(pl, "noise_model", seed=3)
    assert set(got) >= {k for k, _, _ in FIGURES} | set(FLAGS)
    assert got["fused_err_m"] == pytest.approx(want["fused_err_m"], abs=0, nan_ok=True)
    assert got["fused_detected"] is True and got["in_plane"] is True
    bad_args = (("--kind=sofa", "--kind"), ("--size=1,2", "--size"), ("--world=moon", "--world"))
    for bad, what in bad_args:
        rc, _, err = cli("eval", "placement", bad, "--out", str(tmp_path))
        assert rc == 2 and what in err and err.count("\n") == 1
