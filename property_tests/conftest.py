"""Hypothesis profiles for the property suites (``ci`` unless ``HYPOTHESIS_PROFILE`` says
otherwise); see :mod:`hetnav.testing`."""

from hetnav.testing import load_hypothesis_profile

load_hypothesis_profile("ci")
