"""``hetnav data seg``, ``hetnav train seg``, ``hetnav eval seg``, ``hetnav bench perception``
on a tiny data set: outputs, determinism, JSON figures and one-line errors."""

import json

import pytest

from hetnav.cli import main

TINY = ["--n-train", "2", "--n-val", "1", "--n-test", "1", "--n-ood", "1", "--no-progress"]


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("seg") / "data"
    assert main(["data", "seg", "--out", str(root), "--workers", "1", *TINY]) == 0
    return root


def test_data_seg_writes_a_deterministic_manifest(tiny_data, tmp_path, cli):
    m = json.loads((tiny_data / "manifest.json").read_text())
    assert {s: len(v) for s, v in m["splits"].items()} == {
        "train": 2,
        "val": 1,
        "test": 1,
        "ood": 1,
    }
    rec = m["splits"]["ood"][0]
    assert (tiny_data / rec["files"]["rgb"]).read_bytes()[:4] == b"\x89PNG"
    assert rec["world"]["seed"] == 300_000 and len(rec["added_obstacles"]) >= 4
    again = tmp_path / "again"
    rc, out, _ = cli("data", "seg", "--out", str(again), "--workers", "1", *TINY)
    assert rc == 0 and "train 2, val 1, test 1, ood 1 images" in out
    assert (again / "manifest.json").read_bytes() == (tiny_data / "manifest.json").read_bytes()
    # a second call on a complete folder renders nothing and says the same
    rc, out2, _ = cli("data", "seg", "--out", str(again), *TINY)
    assert rc == 0 and out2.split(";")[0] == out.split(";")[0]


def test_eval_seg_json_figures(tiny_data, tmp_path, cli):
    js = tmp_path / "seg.json"
    rc, out, _ = cli(
        "eval",
        "seg",
        "--data",
        str(tiny_data),
        "--json",
        str(js),
        "--out",
        str(tmp_path / "rep"),
        "--no-progress",
    )
    assert rc == 0 and "test: precision obstacle" in out and "true \\ predicted" in out
    fig = json.loads(js.read_text())
    for prefix in ("", "ood_"):
        for key in (
            "precision_road",
            "precision_wall",
            "precision_obstacle",
            "iou_road",
            "iou_wall",
            "iou_obstacle",
            "instance_recall",
        ):
            assert prefix + key in fig
    assert 0.0 <= fig["precision_road"] <= 1.0


def test_bench_perception_json_figures(tmp_path, cli):
    js = tmp_path / "p.json"
    rc, out, _ = cli(
        "bench",
        "perception",
        "--repeat",
        "2",
        "--json",
        str(js),
        "--out",
        str(tmp_path / "rep"),
    )
    assert rc == 0 and "segmentation 512x256" in out
    fig = json.loads(js.read_text())
    assert fig["seg_512x256_ms"] > 0 and fig["seg_256x128_ms"] > 0
    from hetnav.perception.depth import default_weights_path

    if default_weights_path().is_file():
        assert fig["depth_512x256_ms"] > 0 and fig["depth_256x128_ms"] > 0
        assert fig["depth_net_512x256_ms"] > 0
    else:
        assert fig["depth_512x256_ms"] is None and fig["depth_256x128_ms"] is None


@pytest.mark.train
def test_train_seg_from_the_command_line(tiny_data, tmp_path, cli):
    toml = tmp_path / "t.toml"
    toml.write_text(
        "batch_size = 2\nthreads = 1\n"
        "[student]\nstem = [4, 8, 8]\nwidths = [8, 8, 16]\ndepths = [1, 1, 1]\nhead = 8\n"
        "[teacher]\nstem = [4, 8, 8]\nwidths = [8, 16, 16]\ndepths = [1, 1, 1]\nhead = 8\n"
    )
    out = tmp_path / "run"
    export = tmp_path / "exported" / "s.pt"
    argv = ["train", "seg", "--data", str(tiny_data), "--out", str(out), "--config", str(toml)]
    argv += ["--teacher-steps", "2", "--student-steps", "2", "--no-progress"]
    rc, text, _ = cli(*argv, "--export", str(export))
    assert rc == 0 and "teacher:" in text and "student:" in text and "training time" in text
    assert export.read_bytes() == (out / "student.pt").read_bytes()
    opts = json.loads((out / "options.json").read_text())
    assert opts["train_config"]["student_steps"] == 2 and len(opts["data_manifest_sha256"]) == 64
    # the same command again refuses to overwrite the run; --resume finds both stages done
    rc, _, err = cli(*argv)
    assert rc == 2 and "checkpoint is already there" in err
    rc, _, _ = cli(*argv, "--resume")
    assert rc == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["eval", "seg", "--weights", "{tmp}/missing.pt"], "missing.pt: model weights not found"),
        (["data", "seg", "--out", "{tmp}/afile"], "afile: --out exists and is not a folder"),
        (["data", "seg", "--out", "{tmp}/full"], "holds no hetnav-seg-dataset manifest"),
        (["train", "seg", "--data", "{tmp}/full"], "full: not a segmentation data set"),
        (["train", "seg", "--data", "{tmp}/typo"], "typo: no segmentation data set there"),
        (["data", "seg", "--out", "{tmp}/d", "--splits", "nope"], "unknown split 'nope'"),
    ],
)
def test_one_line_errors(argv, message, tmp_path, cli):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "other.txt").write_text("x")
    rc, _, err = cli(*(a.replace("{tmp}", str(tmp_path)) for a in argv))
    assert rc == 2
    assert message in err and err.count("\n") == 1


def test_bad_numbers_are_argument_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["data", "seg", "--n-train", "-1"])
    assert exc.value.code == 2
    assert "must be >= 0" in capsys.readouterr().err
