"""``hetnav data stereo``, ``hetnav train depth``, ``hetnav eval depth`` on a tiny data set:
outputs, determinism, JSON figures, the checkpoint's records and one-line errors."""

import json

import pytest

from hetnav.cli import main

TINY = ["--n-corridor", "2", "--n-people", "1", "--n-chairs", "1", "--n-val", "2"]
TINY += ["--n-test", "2", "--n-ood", "1", "--no-progress"]


@pytest.fixture(scope="module")
def tiny_stereo(tmp_path_factory):
    root = tmp_path_factory.mktemp("stereo") / "data"
    assert main(["data", "stereo", "--out", str(root), "--workers", "2", *TINY]) == 0
    return root


def test_data_stereo_writes_a_deterministic_manifest(tiny_stereo, tmp_path, cli):
    m = json.loads((tiny_stereo / "manifest.json").read_text())
    assert {s: len(v) for s, v in m["splits"].items()} == {
        "train": 4,
        "val": 2,
        "test": 2,
        "ood": 1,
    }
    assert [r["group"] for r in m["splits"]["train"]] == [
        "corridor",
        "corridor",
        "people",
        "chairs",
    ]
    assert m["camera"]["baseline_m"] == 0.12 and m["camera"]["focal_px_input"] == pytest.approx(128)
    rec = m["splits"]["train"][2]
    assert {o["kind"] for o in rec["added_obstacles"]} == {"person"}
    assert set(rec["files"]) == {"left", "right", "depth", "label"}
    assert (tiny_stereo / rec["files"]["depth"]).read_bytes()[:4] == b"\x89PNG"
    again = tmp_path / "again"
    rc, out, _ = cli("data", "stereo", "--out", str(again), "--workers", "1", *TINY)
    assert rc == 0 and "train 4, val 2, test 2, ood 1 pairs" in out
    assert (again / "manifest.json").read_bytes() == (tiny_stereo / "manifest.json").read_bytes()


@pytest.mark.train
def test_train_then_eval_depth_from_the_command_line(tiny_stereo, tmp_path, cli):
    toml = tmp_path / "t.toml"
    toml.write_text(
        "batch_size = 2\nthreads = 1\ncheckpoint_every = 1\ndistil_steps = 2\n"
        "[model]\nencoder = [4, 8, 8, 8, 8]\ndecoder = [8, 8, 8, 4, 4]\n"
    )
    out = tmp_path / "run"
    export = tmp_path / "exported" / "d.pt"
    argv = ["train", "depth", "--data", str(tiny_stereo), "--out", str(out), "--config", str(toml)]
    argv += ["--steps", "2", "--no-progress"]
    rc, text, _ = cli(*argv, "--export", str(export))
    assert rc == 0 and "fit (Eq. 4" in text and "training time" in text
    assert export.read_bytes() == (out / "depth.pt").read_bytes()
    from hetnav.perception.depth import DepthModel

    meta = DepthModel.load(export).checkpoint_meta
    assert meta["input_size"] == [256, 128] and meta["camera"]["baseline_m"] == 0.12
    assert meta["camera"]["focal_px_input"] == pytest.approx(128)
    assert meta["train_config"]["steps"] == 2 and len(meta["data_manifest_sha256"]) == 64
    assert set(meta["calibration"]) >= {"b1", "b2", "b3", "b4", "d_min", "d_max", "conversion"}
    # stage 2 distilled the one-pass net: calibrated without post-processing; stage 1's
    # weights, calibrated with it, stay beside it
    assert "distilled" in text and meta["distil"]["steps"] == 2
    assert meta["calibration"]["post_process"] is False
    assert not DepthModel.load(export).post_process
    assert DepthModel.load(out / "depth_stereo.pt").post_process
    rc, _, err = cli(*argv)
    assert rc == 2 and "checkpoint is already there" in err
    rc, _, _ = cli(*argv, "--resume")
    assert rc == 0
    # stage 2 alone, from given weights, into another run folder
    again = tmp_path / "again"
    argv2 = [*argv[:4], "--out", str(again), "--config", str(toml), "--no-progress"]
    rc, text, _ = cli(*argv2, "--stage", "distil", "--init", str(out / "depth_stereo.pt"))
    assert rc == 0 and "distilled" in text
    assert DepthModel.load(again / "depth.pt").checkpoint_meta["distil"]["teacher"] == (
        "depth_stereo.pt"
    )
    rc, _, err = cli(*argv2, "--stage", "distil", "--init", str(tmp_path / "nope.pt"))
    assert rc == 2 and "nope.pt: model weights not found" in err and err.count("\n") == 1
    # stage 1 fine-tunes given weights: with no step they come back as they were, and the
    # new weights name the ones they started from
    import hashlib

    import torch

    parent = out / "depth_stereo.pt"
    tuned = tmp_path / "tuned"
    argv3 = [*argv[:4], "--out", str(tuned), "--config", str(toml), "--no-progress"]
    rc, text, _ = cli(*argv3, "--stage", "stereo", "--steps", "0", "--init", str(parent))
    assert rc == 0 and "fine-tuned from depth_stereo.pt" in text
    got = DepthModel.load(tuned / "depth.pt", fuse=False).model.state_dict()
    want = DepthModel.load(parent, fuse=False).model.state_dict()
    assert all(torch.equal(got[k], want[k]) for k in want)
    init = DepthModel.load(tuned / "depth.pt").checkpoint_meta["init"]
    assert init["sha256"] == hashlib.sha256(parent.read_bytes()).hexdigest()
    assert init["file"] == "depth_stereo.pt" and init["steps"] == 2
    other = tmp_path / "other.toml"
    other.write_text(toml.read_text().replace("[4, 8, 8, 8, 8]", "[4, 8, 8, 8, 4]"))
    rc, _, err = cli(
        *argv[:4], "--out", str(tmp_path / "x"), "--config", str(other), "--init", str(parent)
    )
    assert rc == 2 and "not of this run's [model] architecture" in err
    assert err.count("\n") == 1
    rc, _, err = cli(*argv2, "--stage", "distil", "--distil-steps", "0")
    assert rc == 2 and "give --distil-steps N" in err and err.count("\n") == 1

    js = tmp_path / "e.json"
    rc, text, _ = cli(
        "eval",
        "depth",
        "--data",
        str(tiny_stereo),
        "--weights",
        str(export),
        "--json",
        str(js),
        "--out",
        str(tmp_path / "rep"),
        "--figure",
        str(tmp_path / "fig7.png"),
        "--no-progress",
    )
    assert rc == 0 and "test: abs rel" in text and "mean abs error [m]" in text
    fig = json.loads(js.read_text())
    for key in ("abs_rel", "delta1", "rmse_m", "obstacle_mae_1m", "fit_b1", "fit_b4"):
        assert key in fig
    assert [b["lo_m"] for b in fig["bins"]] == [0.5 + 0.5 * i for i in range(11)]
    assert set(fig["bins"][0]) == {"lo_m", "hi_m", "mae_m", "p90_m", "n"}
    assert (tmp_path / "fig7.png").read_bytes()[:4] == b"\x89PNG"


def test_train_noise_calibrates_the_noise_model_to_the_weights(tiny_stereo, tmp_path, cli):
    import hashlib

    from hetnav.perception.depth import default_weights_path
    from hetnav.perception.depth_noise import DepthNoiseModel, read_calibration

    out = tmp_path / "n" / "noise.json"
    argv = ["train", "noise", "--data", str(tiny_stereo), "--min-pixels", "20", "--no-progress"]
    rc, text, _ = cli(*argv, "--out", str(out))
    assert rc == 0 and "objects in 4 val+test pairs" in text and "| model MAE [m] |" in text
    assert "held out: " in text and " in 1 ood pairs" in text
    blob, cfg = read_calibration(out)
    shipped = default_weights_path().read_bytes()
    assert blob["weights"]["sha256"] == hashlib.sha256(shipped).hexdigest()
    assert blob["pairs"] == 4 and blob["objects"] >= 3 and blob["resolution"] == [256, 128]
    assert blob["check"]["split"] == "ood" and blob["check"]["pairs"] == 1
    assert DepthNoiseModel(cfg).sigma_m(2.0) > 0
    again = tmp_path / "again.json"
    rc, _, _ = cli(*argv, "--out", str(again))
    assert rc == 0 and again.read_bytes() == out.read_bytes()  # deterministic
    rc, _, err = cli(*argv, "--out", str(again), "--min-pixels", "100000")
    assert rc == 2 and "only 0 objects measured" in err and err.count("\n") == 1
    assert again.read_bytes() == out.read_bytes()  # a failed run leaves the file as it was


def test_the_depth_ceiling_fits_a_copy_to_ground_truth_and_writes_nothing(
    tiny_stereo, tmp_path, cli
):
    """``hetnav eval depth-ceiling`` measures the net fitted to ground truth on train and test
    pairs, the same each run, and leaves no weights behind."""
    before = sorted(p.name for p in tiny_stereo.rglob("*"))
    argv = ["eval", "depth-ceiling", "--data", str(tiny_stereo), "--steps", "2", "--fresh"]
    argv += ["--encoder", "4,8,8,8,8", "--decoder", "8,8,8,4,4", "--batch-size", "2"]
    argv += ["--threads", "1", "--no-progress", "--out", str(tmp_path / "out")]
    figures = []
    for name in ("a.json", "b.json"):
        rc, text, _ = cli(*argv, "--json", str(tmp_path / name))
        assert rc == 0 and "fitted to the ground-truth depth" in text
        figures.append(json.loads((tmp_path / name).read_text()))
    for f in figures:
        f.pop("fit_s")
    assert figures[0] == figures[1]
    keys = {f"{s}_{k}" for s in ("train", "test") for k in ("abs_rel", "delta1", "rmse_m")}
    keys |= {"train_obstacle_mae_1m", "test_obstacle_mae_1m", "steps", "parameters"}
    assert keys <= set(figures[0]) and figures[0]["steps"] == 2 and figures[0]["fresh"]
    assert figures[0]["schedule"] == "cosine"
    assert sorted(p.name for p in tiny_stereo.rglob("*")) == before
    assert not list((tmp_path / "out").glob("*.pt"))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["eval", "depth", "--weights", "{tmp}/missing.pt"], "missing.pt: model weights not found"),
        (
            ["train", "noise", "--weights", "{tmp}/missing.pt"],
            "missing.pt: model weights not found",
        ),
        (["train", "noise", "--data", "{tmp}/typo"], "typo: no stereo data set there"),
        (["train", "noise", "--split", "val,nope"], "--split: expected distinct splits among"),
        (["train", "noise", "--check", "val,ood"], "--check: expected one of train"),
        (["train", "noise", "--out", "{tmp}/afile/n.json"], "afile: output folder is not writable"),
        (["data", "stereo", "--out", "{tmp}/afile"], "afile: --out exists and is not a folder"),
        (["data", "stereo", "--out", "{tmp}/full"], "holds no hetnav-stereo-dataset manifest"),
        (["train", "depth", "--data", "{tmp}/full"], "full: not a stereo data set"),
        (["train", "depth", "--data", "{tmp}/typo"], "typo: no stereo data set there"),
        (["data", "stereo", "--out", "{tmp}/d", "--splits", "nope"], "unknown split 'nope'"),
        (["eval", "depth", "--limit", "0"], "--limit must be >= 1"),
        (["eval", "depth-ceiling", "--encoder", "8,8,8,8,8"], "--encoder and --decoder need"),
        (["eval", "depth-ceiling", "--limit", "0"], "--limit must be >= 1"),
        (["eval", "depth-ceiling", "--lr", "0"], "--lr must be > 0"),
        (
            ["eval", "depth-ceiling", "--fresh", "--encoder", "8,8"],
            "--encoder: expected five positive integers",
        ),
        (["eval", "depth-ceiling", "--data", "{tmp}/typo"], "typo/manifest.json: no data set"),
        (
            ["eval", "depth-ceiling", "--init", "{tmp}/missing.pt"],
            "missing.pt: model weights not found",
        ),
    ],
)
def test_one_line_errors(argv, message, tmp_path, cli):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "other.txt").write_text("x")
    rc, _, err = cli(*(a.replace("{tmp}", str(tmp_path)) for a in argv))
    assert rc == 2
    assert message in err and err.count("\n") == 1
