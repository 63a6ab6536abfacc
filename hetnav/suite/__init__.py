"""Suites of closed-loop episodes: TOML matrices (:mod:`hetnav.suite.spec`), run in worker
processes or on Ray with resumable results (:mod:`hetnav.suite.runner`), the obstacle-height
stress sweep (:mod:`hetnav.suite.heights`) and the paper's static experiment
(:mod:`hetnav.suite.paper`)."""

from hetnav.suite.runner import final_results, read_results, run_suite
from hetnav.suite.spec import PRESETS, EpisodeTask, Suite, load_suite, resolve_suite

__all__ = [
    "PRESETS",
    "EpisodeTask",
    "Suite",
    "final_results",
    "load_suite",
    "read_results",
    "resolve_suite",
    "run_suite",
]
