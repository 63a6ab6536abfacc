"""Readers for the Moving AI grid path-finding benchmarks (Sturtevant 2012).

``.map``: ``type octile``, ``height H``, ``width W``, ``map``, then ``H`` rows of ``W``
characters; row = y, column = x, ``(0, 0)`` top-left. ``.``, ``G`` and ``S`` are passable;
``@``, ``O``, ``T`` and ``W`` are not. ``.map.scen``: ``version 1`` then one problem per line,
nine tab-separated fields (bucket, map, width, height, start x, start y, goal x, goal y,
optimal length). Optimal lengths are octile costs without corner cutting, the model of
:func:`hetnav.planning.astar.astar` with ``connectivity=8``.

The grid returned keeps the file's row order (row 0 = the file's first row), so a problem's
``(x, y)`` is directly the cell ``(ix, iy)`` that :func:`~hetnav.planning.astar.astar` takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hetnav.errors import MapFormatError

__all__ = ["Problem", "read_movingai_map", "read_scenarios"]

#: the largest side a map may have (the benchmark's largest maps are a few thousand cells)
MAX_SIDE = 100_000
PASSABLE = frozenset(".GS")
BLOCKED = frozenset("@OTW")


@dataclass(frozen=True)
class Problem:
    """One benchmark problem; cells are ``(x, y)`` with ``(0, 0)`` at the top-left."""

    bucket: int
    map_name: str
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def read_movingai_map(path: str | Path) -> np.ndarray:
    """Read a ``.map`` file.

    Returns
    -------
    (H, W) ndarray of bool
        ``True`` where passable, indexed ``[y, x]`` in the file's row order.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{p}: cannot read: {exc}") from None
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        elif parts:
            raise MapFormatError(f"{p}:{i + 1}: unexpected header line {lines[i][:80]!r}")
        i += 1
    if i == len(lines):
        raise MapFormatError(f"{p}: no 'map' line")
    try:
        H = int(header["height"])
        W = int(header["width"])
    except (KeyError, ValueError):
        raise MapFormatError(f"{p}: header needs integer 'height' and 'width'") from None
    if not (1 <= H <= MAX_SIDE and 1 <= W <= MAX_SIDE):
        raise MapFormatError(f"{p}: height and width must be in 1..{MAX_SIDE}, got {H} and {W}")
    if header.get("type", "octile") != "octile":
        raise MapFormatError(f"{p}: type {header['type']!r} is not supported (octile only)")
    rows = lines[i + 1 : i + 1 + H]
    if len(rows) != H:
        raise MapFormatError(f"{p}: expected {H} map rows, got {len(rows)}")
    out = np.zeros((H, W), dtype=bool)
    for r, row in enumerate(rows):
        if len(row) != W:
            raise MapFormatError(f"{p}:{i + 2 + r}: expected {W} characters, got {len(row)}")
        chars = np.frombuffer(row.encode("ascii"), dtype=np.uint8)
        passable = np.isin(chars, np.frombuffer("".join(sorted(PASSABLE)).encode(), np.uint8))
        blocked = np.isin(chars, np.frombuffer("".join(sorted(BLOCKED)).encode(), np.uint8))
        if not np.all(passable | blocked):
            bad = row[int(np.argmin(passable | blocked))]
            raise MapFormatError(f"{p}:{i + 2 + r}: unknown terrain character {bad!r}")
        out[r] = passable
    return out


def read_scenarios(path: str | Path) -> list[Problem]:
    """Read a ``.map.scen`` file (version 1)."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{p}: cannot read: {exc}") from None
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise MapFormatError(f"{p}:1: expected 'version 1'")
    problems = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t")
        if len(f) != 9:
            raise MapFormatError(f"{p}:{n}: expected 9 tab-separated fields, got {len(f)}")
        try:
            prob = Problem(
                bucket=int(f[0]),
                map_name=f[1],
                start=(int(f[4]), int(f[5])),
                goal=(int(f[6]), int(f[7])),
                optimal_length=float(f[8]),
            )
        except ValueError:
            raise MapFormatError(f"{p}:{n}: malformed field in {line[:80]!r}") from None
        if min(*prob.start, *prob.goal) < 0 or not 0 <= prob.optimal_length < math.inf:
            raise MapFormatError(
                f"{p}:{n}: cells must be >= 0 and the optimal length finite and >= 0"
            )
        problems.append(prob)
    return problems
