"""Fuzzing the weights files (issue 12, bad input): a damaged segmentation or depth weights
file makes the real loaders (:meth:`Segmenter.load`, :meth:`DepthModel.load`) raise
:class:`~hetnav.errors.ModelError` with a one-line message naming the file, or load a model
that then predicts; never a raw exception.

Damage: the file's bytes (truncated, bytes inserted or changed, random bytes, empty), or one
entry of the saved dictionary (top level or one level down, the weights included) replaced
by a value of another type, NaN / inf, a huge number or a list of the wrong length.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hetnav.errors import ModelError
from property_tests.fuzz_support import expect_user_error

torch = pytest.importorskip("torch")

BAD_VALUES = st.sampled_from(
    [
        None,
        True,
        "x",
        "",
        [],
        {},
        [1],
        [1, 2, 3, 4],
        {"a": 1},
        0,
        -1,
        2**63,
        10**30,
        0.5,
        math.nan,
        math.inf,
        -math.inf,
    ]
)


def _models():
    from hetnav.perception import depth, segmentation

    return {
        "seg": (segmentation.Segmenter, segmentation.default_weights_path()),
        "depth": (depth.DepthModel, depth.default_weights_path()),
    }


@pytest.fixture(scope="module")
def blobs():
    return {
        k: torch.load(p, map_location="cpu", weights_only=True) for k, (_, p) in _models().items()
    }


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz-models")


def _predicts(model) -> None:
    """A loaded model must work: one small image through it (and the depth conversions)."""
    rgb = np.full((64, 128, 3), 120, np.uint8)
    out = model(rgb)
    if hasattr(model, "sigma_m"):
        assert out.shape == (64, 128)
        model.sigma_m(3.0)
        for conv in ("geometric", "eq4"):
            try:
                model.to_depth(np.full((2, 2), 0.05, np.float32), conv)
            except ModelError:
                pass  # weights without an Eq. 4 fit say so


def _load_and_use(cls, path: Path) -> None:
    _predicts(cls.load(path))


@st.composite
def entry_damage(draw, blob: dict) -> tuple[dict, str]:
    """``blob`` (shallow copies) with one drawn entry replaced; returns it and the key."""
    keys = sorted(blob)
    key = draw(st.sampled_from(keys))
    out = dict(blob)
    inner = out[key]
    if isinstance(inner, dict) and inner and draw(st.booleans()):
        sub = draw(st.sampled_from(sorted(inner)))
        out[key] = {**inner, sub: draw(BAD_VALUES)}
        return out, f"{key}.{sub}"
    if isinstance(inner, list) and inner and draw(st.booleans()):
        i = draw(st.integers(0, len(inner) - 1))
        out[key] = [*inner[:i], draw(BAD_VALUES), *inner[i + 1 :]]
        return out, f"{key}[{i}]"
    if draw(st.booleans()) and key != "state_dict":
        del out[key]
        return out, f"-{key}"
    out[key] = draw(BAD_VALUES)
    return out, key


@given(st.sampled_from(["seg", "depth"]), st.data())
def test_weights_entries(blobs, work, which, data):
    cls, _ = _models()[which]
    blob, _ = data.draw(entry_damage(blobs[which]))
    p = work / f"{which}.pt"
    torch.save(blob, p)
    expect_user_error(lambda: _load_and_use(cls, p), ModelError, p)


@given(st.sampled_from(["seg", "depth"]), st.data())
def test_weights_bytes(work, which, data):
    cls, shipped = _models()[which]
    raw = shipped.read_bytes()
    n = len(raw)
    damaged = data.draw(
        st.one_of(
            st.integers(0, n - 1).map(lambda i: raw[:i]),
            st.tuples(st.integers(0, n - 1), st.binary(min_size=1, max_size=64)).map(
                lambda t: raw[: t[0]] + t[1] + raw[t[0] + len(t[1]) :]
            ),
            st.binary(max_size=512),
            st.just(b""),
            st.just(b"PK\x03\x04" + bytes(100)),
        )
    )
    p = work / f"{which}-bytes.pt"
    p.write_bytes(damaged)
    expect_user_error(lambda: _load_and_use(cls, p), ModelError, p)


def test_weights_not_a_file(work):
    for cls, _ in _models().values():
        folder = work / "folder.pt"
        folder.mkdir(exist_ok=True)
        for p in (work / "missing.pt", folder):
            assert expect_user_error(lambda p=p, c=cls: c.load(p), ModelError, p) is not None


def test_weights_of_the_other_kind(blobs, work):
    """Each loader refuses the other's file: the format is checked before anything is built."""
    models = _models()
    for which, other in (("seg", "depth"), ("depth", "seg")):
        cls, _ = models[which]
        p = work / f"{which}-given-{other}.pt"
        torch.save(blobs[other], p)
        assert expect_user_error(lambda p=p, c=cls: c.load(p), ModelError, p, "not a")


# -- the depth-noise calibration (JSON) --------------------------------------------------------
def _noise_load_and_use(path: Path) -> None:
    from hetnav.perception.depth_noise import DepthNoiseModel

    m = DepthNoiseModel.load(path)
    depth = np.full((8, 8), 2.0, np.float32)
    out = m.apply(depth, np.zeros((8, 8), np.int64), np.random.default_rng(0))
    assert out.shape == (8, 8) and np.isfinite(out).all()
    assert math.isfinite(m.sigma_m(3.0))


@given(st.data())
def test_noise_calibration_fields(work, data):
    from hetnav.perception.depth_noise import default_noise_path
    from property_tests.fuzz_support import json_field_damage

    doc = json.loads(default_noise_path().read_text())
    text, key, typed = data.draw(json_field_damage(doc))
    p = work / "noise.json"
    p.write_text(text)
    exc = expect_user_error(lambda: _noise_load_and_use(p), ModelError, p)
    if exc is not None and typed and key in doc["config"]:
        assert key in str(exc)


@given(st.data())
def test_noise_calibration_bytes(work, data):
    from hetnav.perception.depth_noise import default_noise_path
    from property_tests.fuzz_support import byte_damage

    p = work / "noise-bytes.json"
    p.write_bytes(data.draw(byte_damage(default_noise_path().read_bytes())))
    expect_user_error(lambda: _noise_load_and_use(p), ModelError, p)
