"""Named random streams spawned from one episode seed.

One integer seed per episode (like procgen's level id). :func:`streams` spawns independent
``numpy.random.Generator`` objects for the named purposes through ``SeedSequence.spawn``-style
keys, so adding a new stream never changes the draws of an existing one. No global
``np.random``, no clock seeds.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["STREAMS", "make_rng", "stream", "streams"]

#: The streams an episode uses. Their order does not matter: each is keyed by its name.
#: Injected faults draw from their own (:data:`hetnav.faults.FAULT_STREAMS`), only when on.
STREAMS = ("world", "sensor_noise", "motion_noise", "particles", "perception")


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator for stream ``name`` of episode ``seed`` (independent of other names)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(_name_key(name),))
    return np.random.Generator(np.random.PCG64(ss))


def streams(seed: int, names: tuple[str, ...] = STREAMS) -> dict[str, np.random.Generator]:
    """All named generators of an episode seed."""
    return {name: stream(seed, name) for name in names}


def make_rng(
    rng: np.random.Generator | int | None, *, default_seed: int = 0
) -> np.random.Generator:
    """Accept a Generator or an integer seed; ``None`` means ``default_seed`` (never the clock)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng(default_seed)
    if isinstance(rng, bool) or not isinstance(rng, int | np.integer) or rng < 0:
        raise ValueError(f"rng must be a numpy Generator or a non-negative int, got {rng!r}")
    return np.random.default_rng(int(rng))
