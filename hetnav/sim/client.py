"""A PyBullet DIRECT client owned by one world object.

There is no global connection: every call passes ``physicsClientId``. :class:`BulletClient`
binds the id so callers write ``client.call(p.rayTestBatch, ...)`` and closes it exactly once
(explicitly, as a context manager, or when garbage collected before interpreter exit).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

from hetnav.errors import SimulationError

__all__ = ["BulletClient", "quiet_stdout"]


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence what PyBullet's C code prints on import and connect (a build-time banner on
    stderr, loader chatter on stdout)."""
    saved: list[tuple[int, int]] = []
    try:
        for fd in (1, 2):
            saved.append((fd, os.dup(fd)))
    except OSError:  # pragma: no cover - no such descriptors
        for _, dup in saved:
            os.close(dup)
        yield
        return
    try:
        with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(io.StringIO()):
            for fd, _ in saved:
                os.dup2(devnull.fileno(), fd)
            yield
            _flush_c_stdio()  # C's buffers would otherwise print after the restore
    finally:
        for fd, dup in saved:
            os.dup2(dup, fd)
            os.close(dup)


def _flush_c_stdio() -> None:
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


with quiet_stdout():
    import pybullet as p


class BulletClient:
    """One PyBullet DIRECT connection."""

    def __init__(self) -> None:
        with quiet_stdout():
            cid = p.connect(p.DIRECT)
        if cid < 0:  # pragma: no cover - DIRECT never fails in practice
            raise SimulationError("PyBullet could not open a DIRECT connection")
        self._id: int | None = cid

    @property
    def id(self) -> int:
        if self._id is None:
            raise SimulationError("the PyBullet client is closed")
        return self._id

    @property
    def closed(self) -> bool:
        return self._id is None

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs, physicsClientId=self.id)``."""
        return fn(*args, physicsClientId=self.id, **kwargs)

    def close(self) -> None:
        if self._id is not None:
            with contextlib.suppress(Exception):
                p.disconnect(physicsClientId=self._id)
            self._id = None

    def __enter__(self) -> BulletClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # At interpreter exit PyBullet's module may already be torn down: the process ends
        # the connection itself then, and calling into a finalized extension can crash.
        if not sys.is_finalizing():
            self.close()
