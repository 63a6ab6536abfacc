"""Writing files so that nothing already written is lost or half-written.

Every file hetnav writes for a user (logs, maps, reports, figures, weights, results) goes
through :func:`atomic_path`: the data goes to a temporary file in the same folder, named after
this process and thread (so two processes writing the same file never share one), which is
then renamed over the target. A reader sees the old file or the new one, never a part; a
crash or a full disk leaves the old file untouched and no temporary behind.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError

__all__ = ["atomic_json", "atomic_path", "atomic_write", "preflight"]


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """``with atomic_path(p) as tmp: write(tmp)``: ``tmp`` replaces ``p`` when the block
    ends without an error (the temporary keeps ``p``'s suffix, for writers that read it).
    An ``OSError`` (a full disk, an unwritable folder) becomes a one-line
    :class:`~hetnav.errors.UsageError` naming ``p``; ``p`` is then as it was."""
    p = Path(path)
    tmp = p.with_name(f".{p.stem}.{os.getpid()}-{threading.get_ident()}.tmp{p.suffix}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        os.replace(tmp, p)
    except OSError as exc:
        raise UsageError(f"{p}: cannot write: {exc.strerror or exc}") from None
    finally:
        try:
            tmp.unlink()
        except OSError:
            pass


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically; returns the path."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def atomic_json(path: str | Path, obj: Any, *, indent: int | None = 1) -> Path:
    """``obj`` as JSON (sorted keys, NaN allowed, a final newline), atomically."""
    text = json.dumps(obj, indent=indent, sort_keys=True, allow_nan=True) + "\n"
    return atomic_write(path, text)


def preflight(*paths: Path) -> None:
    """Fail at once, before any work, if a file could not be written at ``paths``."""
    for path in paths:
        folder = path if path.suffix == "" else path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".hetnav-write-probe-{os.getpid()}"
            probe.write_bytes(b"x")
            probe.unlink()
        except OSError as exc:
            raise UsageError(f"{folder}: output folder is not writable: {exc.strerror}") from None
