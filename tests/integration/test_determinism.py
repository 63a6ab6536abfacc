"""Same suite, same seed, same metrics: the ``smoke`` preset (LiDAR-only and the full fusion
stack with the shipped nets) run with one worker, two workers and on Ray gives the same result
lines and the same episode logs, bit for bit, wall times aside."""

from __future__ import annotations

import json

import pytest

from hetnav.episode import EpisodeLog
from hetnav.suite import resolve_suite, run_suite
from hetnav.suite.runner import TIMING_KEYS, final_results

RUNS = {
    "one worker": {"workers": 1},
    "two workers": {"workers": 2},
    "Ray, two workers": {"workers": 2, "backend": "ray"},
}


def _what_counts(out) -> tuple[list[dict], dict[str, dict]]:
    """The final result lines and the full logs of a run, with every wall time removed."""
    lines = [
        {k: v for k, v in d.items() if k not in (*TIMING_KEYS, "attempt")}
        for d in final_results(out)
    ]
    logs = {}
    for d in lines:
        raw = json.loads((out / d["log"]).read_text(encoding="utf-8"))
        logs[d["id"]] = EpisodeLog.from_dict(raw).to_dict(timings=False)
    return lines, logs


@pytest.mark.slow
def test_the_smoke_suite_is_the_same_across_reruns_worker_counts_and_backends(tmp_path, map_cache):
    suite = resolve_suite("smoke")
    got = {}
    for name, kw in RUNS.items():
        if kw.get("backend") == "ray":
            pytest.importorskip("ray", reason="Ray is the optional `ray` extra")
        out = tmp_path / name.replace(" ", "-").replace(",", "")
        run = run_suite(suite, out, progress=False, cache_dir=str(map_cache), **kw)
        assert run.ok == run.total == len(suite.episodes()), name
        got[name] = _what_counts(out)
    ref_lines, ref_logs = got["one worker"]
    assert {d["config"] for d in ref_lines} == {"lidar", "fusion"}
    for name, (lines, logs) in list(got.items())[1:]:
        assert lines == ref_lines, f"{name}: result lines differ from one worker's"
        for eid, log in ref_logs.items():
            assert logs[eid] == log, f"{name}: the log of {eid} differs from one worker's"
