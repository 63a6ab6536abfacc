"""Hypothesis profiles for the property suites, chosen by ``HYPOTHESIS_PROFILE``.

* ``ci``: derandomized, enough examples to matter, fits CI's budget (the default here);
* ``dev``: a fast local loop;
* ``thorough``: nightly-sized.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=50,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=10, deadline=None)
settings.register_profile(
    "thorough", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
