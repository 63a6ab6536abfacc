"""The shipped segmentation student: its file, its accuracy on a small fixed test set rendered
here from the test split's seeds, deterministic inference, and errors for bad weights."""

import numpy as np
import pytest
import torch

from hetnav.config import SegDataConfig
from hetnav.errors import ModelError
from hetnav.perception.datasets import centre_crop, render_world
from hetnav.perception.evaluate_seg import (
    INSTANCE_RECALL_TARGET,
    OBSTACLE_IOU_TARGET,
    PRECISION_TARGET,
    evaluate,
)
from hetnav.perception.segmentation import Segmenter, default_weights_path

#: worlds 0..N-1 of the held-out test split (4 images each), the same images as the data set's
FIXED_TEST_WORLDS = 5


@pytest.fixture(scope="module")
def segmenter():
    torch.set_num_threads(2)
    return Segmenter.load()


@pytest.fixture(scope="module")
def fixed_test_set():
    cfg = SegDataConfig()
    frames = [f for k in range(FIXED_TEST_WORLDS) for f in render_world(cfg, "test", k)]
    h, w = cfg.input_height, cfg.input_width
    rgb = np.stack([centre_crop(f[0], h, w) for f in frames])
    labels = np.stack([centre_crop(f[1], h, w) for f in frames])
    inst = np.stack([centre_crop(f[2], h, w) for f in frames])
    return rgb, labels, inst


def test_shipped_weights_are_small_and_carry_their_provenance(segmenter):
    path = default_weights_path()
    assert path.stat().st_size <= 10 * 2**20
    assert path.with_name("MODEL_CARD.md").is_file()
    meta = segmenter.checkpoint_meta
    assert meta["classes"] == ["road", "wall", "obstacle"]
    assert meta["input_size"] == [512, 256]
    assert set(meta["normalisation"]) == {"mean", "std"}
    assert len(meta["data_manifest_sha256"]) == 64
    assert meta["train_config"]["ohem_thresh"] == 0.7
    assert meta["stage"] == "student" and meta["teacher"]["params"] > meta["params"]


def test_shipped_weights_reach_the_targets_on_a_fixed_test_set(segmenter, fixed_test_set):
    rgb, labels, inst = fixed_test_set
    s = evaluate(segmenter, rgb, labels, inst)
    for name, p in zip(s.classes, s.precision, strict=True):
        assert p >= PRECISION_TARGET, f"precision {name} {p:.4f}"
    assert s.iou[s.classes.index("obstacle")] >= OBSTACLE_IOU_TARGET
    assert s.instances_total >= 10
    # the 98 %: the shipped weights find 55 of these 56 (test split 633/644); the
    # weights before the small-instance fine-tuning found 54, so such a retrain fails here
    assert INSTANCE_RECALL_TARGET == 0.98 and s.instance_recall >= INSTANCE_RECALL_TARGET


def test_inference_is_deterministic_and_leaves_its_input_alone(segmenter, fixed_test_set):
    img = fixed_test_set[0][1].copy()
    before = img.copy()
    a = segmenter(img)
    b = Segmenter.load()(img)
    assert np.array_equal(img, before)
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.probs, b.probs)
    assert a.labels.shape == (256, 512) and a.labels.dtype == np.uint8
    assert a.probs.shape == (256, 512, 3) and a.probs.dtype == np.float32
    assert np.allclose(a.probs.sum(-1), 1.0, atol=1e-5)
    assert set(np.unique(a.labels)) <= {0, 1, 2}


def test_any_image_size_is_accepted(segmenter, fixed_test_set):
    img = fixed_test_set[0][2]
    small = np.ascontiguousarray(img[::2, ::2])
    assert segmenter(small).labels.shape == (128, 256)
    odd = np.ascontiguousarray(img[:70, :100])
    assert segmenter(odd).probs.shape == (70, 100, 3)
    with pytest.raises(ValueError, match="uint8"):
        segmenter(img.astype(np.float32))


def test_missing_or_corrupt_weights_raise_model_error_naming_the_file(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(ModelError, match="nope.pt: model weights not found"):
        Segmenter.load(missing)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ModelError, match="junk.pt: corrupt or unreadable"):
        Segmenter.load(junk)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(default_weights_path().read_bytes()[:5000])
    with pytest.raises(ModelError, match="cut.pt: corrupt or unreadable"):
        Segmenter.load(cut)
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(ModelError, match="other.pt: not a hetnav-seg-model"):
        Segmenter.load(other)
    from hetnav.perception.model_io import load_checkpoint

    blob = load_checkpoint(default_weights_path())
    blob["state_dict"] = {k: v[:1] if v.ndim else v for k, v in blob["state_dict"].items()}
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(ModelError, match="bad.pt: weights do not fit"):
        Segmenter.load(bad)
    assert "\n" not in str(ModelError(f"{bad}: x"))
