"""Reports and plots."""

from __future__ import annotations

from typing import Any

__all__ = ["write_report"]


def __getattr__(name: str) -> Any:
    # lazy, so that importing the plotting helpers does not pull in the HTML report
    if name == "write_report":
        from hetnav.report.html import write_report

        return write_report
    raise AttributeError(f"module 'hetnav.report' has no attribute {name!r}")
