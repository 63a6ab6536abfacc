"""Hypothesis profiles for the property suites (``ci`` unless ``HYPOTHESIS_PROFILE`` says
otherwise); see :mod:`hetnav.testing`."""

import pytest

from hetnav.testing import keep_fault_handler, load_hypothesis_profile

load_hypothesis_profile("ci")


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config) -> None:
    keep_fault_handler()
