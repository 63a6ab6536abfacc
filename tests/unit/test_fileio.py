"""hetnav.fileio: a file is replaced whole or not at all, and no temporary stays behind."""

from __future__ import annotations

import errno

import pytest

from hetnav.errors import UsageError
from hetnav.fileio import atomic_json, atomic_path, atomic_write


def test_a_write_replaces_the_file_whole(tmp_path):
    p = tmp_path / "sub" / "f.json"
    atomic_json(p, {"b": 1, "a": float("nan")})
    assert p.read_text() == '{\n "a": NaN,\n "b": 1\n}\n'
    atomic_write(p, b"new")
    assert p.read_bytes() == b"new"
    assert sorted(x.name for x in p.parent.iterdir()) == ["f.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "f.png"
    p.write_bytes(b"old")
    with pytest.raises(UsageError, match=r"f\.png: cannot write: No space left"):
        with atomic_path(p) as tmp:
            assert tmp.suffix == ".png" and tmp.parent == p.parent  # writers read the suffix
            tmp.write_bytes(b"par")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert p.read_bytes() == b"old"
    assert [x.name for x in tmp_path.iterdir()] == ["f.png"]


def test_a_path_under_a_file_is_a_one_line_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match="cannot write") as exc:
        atomic_write(tmp_path / "file" / "out.json", "{}")
    assert "\n" not in str(exc.value)
