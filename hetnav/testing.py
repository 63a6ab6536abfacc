"""Test support shared by hetnav's suites (and usable from users' own): hypothesis profiles
and a fault handler that outlives the session.

* ``ci``: derandomized, enough examples to matter, within CI's budget;
* ``dev``: a fast local loop;
* ``thorough``: nightly-sized.

Choose with ``HYPOTHESIS_PROFILE``; each suite names its own default.
"""

from __future__ import annotations

import faulthandler
import os
import sys

__all__ = ["keep_fault_handler", "load_hypothesis_profile"]


def load_hypothesis_profile(default: str) -> str:
    """Register the profiles once and load ``$HYPOTHESIS_PROFILE`` (else ``default``)."""
    from hypothesis import HealthCheck, settings

    slow = [HealthCheck.too_slow]
    settings.register_profile(
        "ci", max_examples=50, deadline=None, derandomize=True, suppress_health_check=slow
    )
    settings.register_profile("dev", max_examples=20, deadline=None)
    settings.register_profile(
        "thorough", max_examples=2000, deadline=None, suppress_health_check=slow
    )
    name = os.environ.get("HYPOTHESIS_PROFILE", default)
    settings.load_profile(name)
    return name


def keep_fault_handler() -> None:
    """Print every thread's stack on a native crash from now to the process's end. pytest's
    own fault handler stops with the session, so a native library that crashes while the
    interpreter tears down would otherwise leave nothing but the exit status; call this
    from a ``trylast`` ``pytest_unconfigure`` hook."""
    if sys.__stderr__ is not None:
        faulthandler.enable(file=sys.__stderr__, all_threads=True)
