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
    x, y, _ = _Batches(data, cfg, "teacher").batch(0)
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
    x, y, _ = _Batches(data, cfg, "student").batch(0)
    _, parts = seg_loss(build(TINY)(x), y, cfg, teacher(x)["main"])
    assert parts["kd"] > 0.0
    train_stage("student", TINY, data, cfg, tmp_path, teacher=teacher, progress=False)
    assert (tmp_path / "student.pt").is_file()


def build(cfg):
    from hetnav.perception.model_io import build_model

    return build_model(cfg).train()


def test_small_instance_weights_follow_area_and_cap():
    from hetnav.perception.train_seg import small_instance_weights

    inst = np.full((1, 40, 60), -1, np.int32)
    inst[0, :25, :4] = 0  # 100 px: weight sqrt(400 / 100) = 2
    inst[0, :20, 10:30] = 1  # 400 px: not small, weight 1
    inst[0, 30, 40] = 2  # 1 px: sqrt(400) = 20, capped at 3
    w = small_instance_weights(inst, 400, 3.0)
    assert w.dtype == np.float16 and w.shape == inst.shape
    assert np.all(w[0][inst[0] == 0] == 2.0)
    assert np.all(w[0][inst[0] == 1] == 1.0)
    assert w[0, 30, 40] == 3.0
    assert np.all(w[0][inst[0] < 0] == 1.0)


def test_weighted_batches_carry_the_weight_with_the_crop_and_flip():
    data = _data()
    # a weight map that encodes the label, so a mismatched crop or flip shows
    wmap = (1.0 + data.target.astype(np.float16)).astype(np.float16)
    data = dataclasses.replace(data, weight=wmap)
    cfg = _cfg(crop_width=32)  # crops narrower than the render: offsets and flips vary
    for step in range(6):
        x, y, w = _Batches(data, cfg, "teacher").batch(step)
        assert w is not None and w.shape == y.shape
        assert torch.equal(w, 1.0 + y.float())
    assert _Batches(_data(), cfg, "teacher").batch(0)[2] is None


def test_weighted_loss_moves_with_the_weights():
    from hetnav.perception.losses import ohem_cross_entropy

    torch.manual_seed(0)
    logits = torch.randn(2, 3, 8, 8)
    target = torch.randint(0, 3, (2, 8, 8))
    target[0, 0, 0] = 255
    plain = ohem_cross_entropy(logits, target, thresh=1.0)
    ones = ohem_cross_entropy(logits, target, thresh=1.0, weight=torch.ones(2, 8, 8))
    assert torch.allclose(plain, ones)
    ce = F.cross_entropy(logits, target, ignore_index=255, reduction="none")
    w = torch.rand(2, 8, 8) * 3
    want = (ce * w * (target != 255)).sum() / (w * (target != 255)).sum()
    got = ohem_cross_entropy(logits, target, thresh=1.0, weight=w)
    assert torch.allclose(got, want)
    # all weight on one pixel: the loss is that pixel's cross-entropy
    one = torch.zeros(2, 8, 8)
    one[1, 3, 4] = 5.0
    got = ohem_cross_entropy(logits, target, thresh=1.0, weight=one)
    assert torch.allclose(got, ce[1, 3, 4])
    assert float(ohem_cross_entropy(logits, target, weight=torch.zeros(2, 8, 8))) == 0.0


def test_a_stage_can_start_from_earlier_weights(tmp_path):
    torch.set_num_threads(1)
    data = _data()
    cfg = _cfg(teacher_steps=3, student_steps=0)
    train_stage("teacher", TINY, data, cfg, tmp_path / "a", progress=False)
    init = str(tmp_path / "a" / "teacher.pt")
    # zero steps from init: the weights are init's, and the file says where they came from
    tuned = dataclasses.replace(cfg, init=init, kd_weight=0.0)
    train_stage("student", TINY, data, tuned, tmp_path / "b", progress=False)
    a = load_checkpoint(init)["state_dict"]
    b = load_checkpoint(tmp_path / "b" / "student.pt")["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = SegModelConfig(stem=(8, 8, 8), widths=(16, 16, 24), depths=(1, 1, 1), head=16)
    with pytest.raises(UsageError, match="not this stage's architecture"):
        train_stage("student", other, data, tuned, tmp_path / "c", progress=False)


def test_fine_tuning_a_student_needs_no_teacher(tmp_path, monkeypatch):
    from hetnav.perception import train_seg

    torch.set_num_threads(1)
    data = _data()
    cfg = _cfg(teacher_steps=2, student_steps=2)
    train_stage("teacher", TINY, data, cfg, tmp_path / "a", progress=False)
    monkeypatch.setattr(train_seg.TrainData, "load", classmethod(lambda cls, *a, **k: data))
    tuned = dataclasses.replace(
        cfg, init=str(tmp_path / "a" / "teacher.pt"), kd_weight=0.0, small_instance_px=300
    )
    train_seg.train("unused", tmp_path / "b", tuned, stage="student", progress=False)
    blob = load_checkpoint(tmp_path / "b" / "student.pt")
    assert blob["init"]["stage"] == "teacher" and len(blob["init"]["sha256"]) == 64
    assert blob["train_config"]["small_instance_px"] == 300
    with pytest.raises(UsageError, match="init"):
        bad = dataclasses.replace(tuned, student=SegModelConfig())
        train_seg.train("unused", tmp_path / "c", bad, stage="student", progress=False)
