"""Shared machinery of ``hetnav bench ...``: timing, the printed table, the files written.

Each benchmark builds a :class:`BenchResult` (rows for the table, flat figures for JSON) and
calls :func:`emit`, which prints the table, writes it to ``reports/bench/<name>.md`` and, with
``--json FILE``, the figures as flat JSON. Speed targets live here as rows with their target,
never as timed asserts in tests.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError
from hetnav.fileio import atomic_write, preflight  # noqa: F401 - preflight: re-exported

__all__ = ["BenchResult", "Row", "emit", "machine_info", "preflight", "time_ms"]

DEFAULT_OUT = Path("reports") / "bench"


def time_ms(fn: Callable[[], Any], *, repeat: int = 20, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` in milliseconds over ``repeat`` calls after ``warmup``."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return float(statistics.median(samples))


@dataclass(frozen=True)
class Row:
    """One line of a benchmark table: what, measured value, unit, target and its sense."""

    name: str
    value: float
    unit: str
    target: float | None = None
    lower_is_better: bool = True
    note: str = ""

    @property
    def status(self) -> str:
        if self.target is None or not math.isfinite(self.value):
            return ""
        ok = self.value <= self.target if self.lower_is_better else self.value >= self.target
        return "ok" if ok else "MISSED"


@dataclass
class BenchResult:
    name: str
    rows: list[Row] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: further markdown (headed tables...) written after the notes, e.g. one row per episode
    sections: list[str] = field(default_factory=list)

    def table(self) -> str:
        head = "| measure | value | unit | target | status | note |\n|---|---:|---|---:|---|---|\n"
        lines = []
        for r in self.rows:
            sense = "<=" if r.lower_is_better else ">="
            tgt = f"{sense} {r.target:g}" if r.target is not None else ""
            cells = (r.name, _fmt(r.value), r.unit, tgt, r.status, r.note)
            lines.append("| " + " | ".join(cells) + " |")
        return head + "\n".join(lines) + "\n"


def _fmt(value: float) -> str:
    """A table cell: whole counts in full (22750, not 2.275e+04), other values to 4 digits."""
    v = float(value)
    if math.isfinite(v) and v == int(v) and abs(v) >= 1e4:
        return str(int(v))
    return f"{v:.4g}"


def machine_info() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }


def emit(
    result: BenchResult,
    *,
    json_path: str | None,
    out_dir: Path | None = None,
    command: str = "bench",
) -> Path:
    """Print the table and write ``<out_dir>/<name>.md`` (and ``json_path``). Both files are
    written atomically; an unwritable path fails before anything is lost."""
    out = out_dir if out_dir is not None else DEFAULT_OUT
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the output folder: {exc.strerror}") from None
    md = out / f"{result.name}.md"
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    info = machine_info()
    text = (
        f"# hetnav {command} {result.name}\n\n{stamp}, Python {info['python']}, "
        f"{info['machine']}, {info['cpus']} CPUs\n\n{result.table()}"
    )
    if result.notes:
        text += "\n" + "\n".join(f"- {n}" for n in result.notes) + "\n"
    for sec in result.sections:
        text += "\n" + sec.rstrip("\n") + "\n"
    atomic_write(md, text)
    print(text, end="")
    if json_path:
        figures = _jsonable(result.figures)
        text = json.dumps(figures, indent=1, sort_keys=True, allow_nan=False) + "\n"
        atomic_write(Path(json_path), text)
    return md


def _jsonable(v: Any) -> Any:
    """Figures as strict JSON: NaN and inf become null, numpy scalars plain numbers."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, str):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
