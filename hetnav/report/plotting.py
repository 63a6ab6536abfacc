"""Matplotlib helpers shared by every plot: a headless backend and atomic PNG writing."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from hetnav.errors import UsageError  # noqa: E402

__all__ = ["plt", "save_figure"]


def save_figure(fig, path: str | Path, *, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG atomically (temporary file, then rename) and close it."""
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.tmp.png")
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
        tmp.replace(out)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the figure: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return out
