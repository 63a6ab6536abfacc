"""A few training steps on synthetic images lower the loss; a resumed run equals an
uninterrupted one."""

import dataclasses

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from hetnav.config import SegModelConfig, SegTrainConfig
from hetnav.errors import UsageError
from hetnav.perception.model_io import load_checkpoint, model_from_checkpoint
from hetnav.perception.train_seg import TrainData, _Batches, seg_loss, train_stage

pytestmark = pytest.mark.train

TINY = SegModelConfig(stem=(8, 8, 16), widths=(16, 16, 24), depths=(1, 1, 1), head=16)


def _data(n: int = 8) -> TrainData:
    """Wall above, floor below, one bright box per image: renders 96x72, input 64x64."""
    rng = np.random.default_rng(0)
    rgb = np.zeros((n, 72, 96, 3), np.uint8)
    lab = np.zeros((n, 72, 96), np.uint8)
    rgb[:, :36] = (180, 180, 200)
    lab[:, :36] = 1
    rgb[:, 36:] = (90, 60, 90)
    for i in range(n):
        r, c = rng.integers(10, 40), rng.integers(0, 70)
        rgb[i, r : r + 20, c : c + 20] = rng.integers(0, 256, 3)
        lab[i, r : r + 20, c : c + 20] = 2
    rgb = np.clip(rgb + rng.integers(-10, 10, rgb.shape), 0, 255).astype(np.uint8)
    return TrainData(rgb, lab, rgb[:2, 4:68, 16:80], lab[:2, 4:68, 16:80], (64, 64), "x", {})


def _cfg(**kw) -> SegTrainConfig:
    base = dict(
        student=TINY,
        teacher=TINY,
        batch_size=4,
        crop_width=64,
        lr=1e-2,
        warmup_steps=0,
        threads=1,
        checkpoint_every=5,
        val_every=1000,
    )
    base.update(kw)
    return SegTrainConfig(**base)


def _fixed_loss(model, data, cfg) -> float:
    """Mean cross-entropy over all labelled pixels of a fixed batch (the OHEM loss itself
    only sees the hardest pixels, so it falls slowly by design)."""
    x, y = _Batches(data, cfg, "teacher").batch(0)
    model.eval()
    with torch.no_grad():
        return float(F.cross_entropy(model(x)["main"], y, ignore_index=255))


def test_a_few_steps_lower_the_loss(tmp_path):
    torch.set_num_threads(1)
    data = _data()
    cfg = _cfg(teacher_steps=60)
    from hetnav.perception.model_io import build_model

    torch.manual_seed(cfg.seed * 1000 + 1)
    before = _fixed_loss(build_model(TINY), data, cfg)
    summary = train_stage("teacher", TINY, data, cfg, tmp_path, progress=False)
    blob = load_checkpoint(tmp_path / "teacher.pt")
    after = _fixed_loss(model_from_checkpoint(blob), data, cfg)
    assert after < 0.5 * before
    assert summary.steps == 60 and (tmp_path / "teacher_log.csv").is_file()
    assert blob["input_size"] == [64, 64] and blob["data_manifest_sha256"] == "x"
    assert blob["classes"] == ["road", "wall", "obstacle"]
    assert blob["train_config"]["teacher_steps"] == 60


def test_resumed_training_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    torch.set_num_threads(1)
    data = _data()
    cfg = _cfg(teacher_steps=10)
    train_stage("teacher", TINY, data, cfg, tmp_path / "a", progress=False)
    # the same run, interrupted at step 7 (its last checkpoint is at step 5), then resumed
    real = _Batches.batch

    def interrupt(self, step):
        if step == 7:
            raise KeyboardInterrupt
        return real(self, step)

    monkeypatch.setattr(_Batches, "batch", interrupt)
    (tmp_path / "b").mkdir()
    with pytest.raises(KeyboardInterrupt):
        train_stage("teacher", TINY, data, cfg, tmp_path / "b", progress=False)
    assert torch.load(tmp_path / "b" / "teacher_last.pt", weights_only=True)["step"] == 5
    monkeypatch.setattr(_Batches, "batch", real)
    train_stage("teacher", TINY, data, cfg, tmp_path / "b", resume=True, progress=False)
    a = load_checkpoint(tmp_path / "a" / "teacher.pt")["state_dict"]
    b = load_checkpoint(tmp_path / "b" / "teacher.pt")["state_dict"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    # other options cannot resume this run, and a run folder is not overwritten by accident
    with pytest.raises(UsageError, match="other training options"):
        other = dataclasses.replace(cfg, lr=0.5)
        train_stage("teacher", TINY, data, other, tmp_path / "b", resume=True, progress=False)
    with pytest.raises(UsageError, match="checkpoint is already there"):
        train_stage("teacher", TINY, data, cfg, tmp_path / "b", progress=False)


def test_student_distils_from_a_teacher(tmp_path):
    torch.set_num_threads(1)
    data = _data()
    cfg = _cfg(teacher_steps=3, student_steps=3)
    train_stage("teacher", TINY, data, cfg, tmp_path, progress=False)
    teacher = model_from_checkpoint(load_checkpoint(tmp_path / "teacher.pt"))
    x, y = _Batches(data, cfg, "student").batch(0)
    _, parts = seg_loss(build(TINY)(x), y, cfg, teacher(x)["main"])
    assert parts["kd"] > 0.0
    train_stage("student", TINY, data, cfg, tmp_path, teacher=teacher, progress=False)
    assert (tmp_path / "student.pt").is_file()


def build(cfg):
    from hetnav.perception.model_io import build_model

    return build_model(cfg).train()
