"""World generators, by name. Each is ``generate(seed, **params) -> WorldSpec``, deterministic
to the byte: the same seed and parameters give the same JSON."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hetnav.errors import SpecError
from hetnav.worldgen.spec import WorldSpec

__all__ = ["GENERATORS", "generate"]


def _corridor(seed: int, **params: Any) -> WorldSpec:
    from hetnav.worldgen.generators import corridor

    return corridor.generate(seed, **params)


def _office(seed: int, **params: Any) -> WorldSpec:
    from hetnav.worldgen.generators import office

    return office.generate(seed, **params)


def _hall(seed: int, **params: Any) -> WorldSpec:
    from hetnav.worldgen.generators import hall

    return hall.generate(seed, **params)


def _from_map(seed: int, **params: Any) -> WorldSpec:
    from hetnav.worldgen.generators import from_map

    return from_map.generate(seed, **params)


GENERATORS: dict[str, Callable[..., WorldSpec]] = {
    "corridor": _corridor,
    "office": _office,
    "hall": _hall,
    "from-map": _from_map,
}


def generate(kind: str, seed: int, **params: Any) -> WorldSpec:
    """Generate world ``seed`` of generator ``kind`` (see :data:`GENERATORS`)."""
    if kind not in GENERATORS:
        raise SpecError("generator.name", f"must be one of {', '.join(GENERATORS)}; got {kind!r}")
    return GENERATORS[kind](seed, **params)
