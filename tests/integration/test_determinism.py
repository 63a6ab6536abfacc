"""Same suite, same seed, same metrics: the ``smoke`` preset (LiDAR-only and the full fusion
stack with the shipped nets) run in this process with one worker and on Ray with two worker
processes (on the local pool where Ray is not installed) gives the same result lines and the
same episode logs, bit for bit, wall times aside.

The local pool with two workers against one is tests/integration/test_suite.py's
``test_two_workers_give_the_same_results``. Ray runs through the CLI in a child process, so
this process never starts (and never shuts down) Ray's core worker: see test_suite.py."""

from __future__ import annotations

import json

import pytest

from hetnav.episode import EpisodeLog
from hetnav.suite import resolve_suite, run_suite
from hetnav.suite.runner import TIMING_KEYS, final_results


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
def test_the_smoke_suite_is_the_same_across_reruns_worker_counts_and_backends(
    tmp_path, map_cache, cli_process, ray_installed
):
    suite = resolve_suite("smoke")
    one = tmp_path / "one-worker"
    run = run_suite(suite, one, progress=False, cache_dir=str(map_cache), workers=1)
    assert run.ok == run.total == len(suite.episodes())
    # two worker processes on Ray (the optional `ray` extra), else on the local pool
    backend = "ray" if ray_installed else "local"
    two = tmp_path / f"{backend}-two-workers"
    args = ["suite", "smoke", "--out", str(two), "--workers", "2", "--backend", backend]
    r = cli_process(*args, "--cache", str(map_cache), "--quiet", timeout=900)
    assert r.returncode == 0, r.stderr
    ref_lines, ref_logs = _what_counts(one)
    assert {d["config"] for d in ref_lines} == {"lidar", "fusion"}
    lines, logs = _what_counts(two)
    assert lines == ref_lines, f"{backend}: result lines differ from one worker's"
    for eid, log in ref_logs.items():
        assert logs[eid] == log, f"{backend}: the log of {eid} differs from one worker's"
