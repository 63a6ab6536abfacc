"""hetnav's pytest plugin: closed-loop episodes as tests in your own repository.

Installed with hetnav (entry point ``pytest11``), so it is active in any pytest run where
hetnav is importable. It gives

* the fixture ``hetnav_world``: a :class:`~hetnav.worldgen.spec.WorldSpec` from the test's
  ``hetnav_episode`` marker (``world=``: a canonical world's name such as ``"corridor-3"``,
  a world file, or ``"generator:corridor:12"``), or from ``@pytest.mark.parametrize(
  "hetnav_world", [...], indirect=True)``; default ``corridor-3``;
* the fixture ``run_episode``: a function ``run_episode(world=None, config=None, seed=None,
  **settings) -> EpisodeLog`` that runs one episode (missing arguments come from the
  marker, then ``hetnav_world``, ``fusion`` and seed 0; ``settings`` are
  :class:`~hetnav.config.EpisodeConfig` fields) and records it for the report. The nets are
  loaded once per session; SLAM maps are cached where the fixture ``hetnav_cache`` says
  (``--hetnav-cache``, default hetnav's own);
* the marker ``hetnav_episode(world=..., config=..., seed=..., **settings)``, to select
  episode tests (``-m hetnav_episode``) and give them their defaults;
* the option ``--hetnav-report=DIR``: every episode the run executed goes to
  ``DIR/results.jsonl`` (one line each, as it finishes) and ``DIR/episodes/``, and at the
  end the HTML report ``DIR/index.html`` is written (:func:`hetnav.report.write_report`);
  works with pytest-xdist (workers append, the controller writes the report);
* with pytest-html present, each episode test's row in its report carries the episode's
  summary line and its picture (the paper's Fig. 10).

Example::

    import pytest

    @pytest.mark.hetnav_episode(world="corridor-3", config="fusion", seed=7)
    def test_fusion_passes_the_corridor(run_episode):
        log = run_episode(depth="noise_model")
        assert log.success, log.summary_line()
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

__all__ = ["EpisodeRecorder"]

MARKER = "hetnav_episode"
_KEY = pytest.StashKey["EpisodeRecorder"]()


def pytest_addoption(parser) -> None:
    g = parser.getgroup("hetnav", "hetnav closed-loop episodes")
    g.addoption(
        "--hetnav-report",
        metavar="DIR",
        default=None,
        help="write the episodes this run executed to DIR (results.jsonl, logs) and their "
        "HTML report DIR/index.html",
    )
    g.addoption(
        "--hetnav-cache",
        metavar="DIR",
        default=None,
        help="SLAM map cache for hetnav episodes (default: hetnav's, ~/.cache/hetnav)",
    )


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}(world=None, config=None, seed=None, **settings): a hetnav closed-loop "
        "episode test; the run_episode fixture takes its defaults from here",
    )
    out = config.getoption("--hetnav-report", None)
    config.stash[_KEY] = EpisodeRecorder(
        Path(out) if out else None,
        config.getoption("--hetnav-cache", None),
        worker=hasattr(config, "workerinput"),
    )


class EpisodeRecorder:
    """The episodes of a pytest run: appended to ``DIR/results.jsonl`` as they finish."""

    def __init__(self, out: Path | None, cache: str | None, *, worker: bool = False) -> None:
        self.out = out
        self.cache = cache
        self.worker = worker
        self.models: dict[str, Any] = {}
        self.per_test: dict[str, int] = {}  # episodes recorded per test so far
        if out is not None and not worker:
            try:
                (out / "episodes").mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise pytest.UsageError(f"--hetnav-report {out}: {exc.strerror}") from None
            res = out / "results.jsonl"
            if res.exists():  # a report is of one run: the old results move aside, kept
                k = 1
                while (out / f"results.previous-{k}.jsonl").exists():
                    k += 1
                res.replace(out / f"results.previous-{k}.jsonl")

    def record(self, nodeid: str, log) -> dict[str, Any]:
        """Append one episode of test ``nodeid`` (its first is ``nodeid``, then ``#2``...)."""
        from hetnav.suite.spec import log_name

        k = self.per_test[nodeid] = self.per_test.get(nodeid, 0) + 1
        eid = nodeid if k == 1 else f"{nodeid}#{k}"
        line = log.summary()
        line["obstacles"] = log.obstacles
        line.update({"id": eid, "index": None, "status": "ok", "attempt": 1, "variant": {}})
        line["error"] = None
        if self.out is not None:
            rel = f"episodes/{log_name(_safe(eid))}"
            line["log"] = rel
            log.save(self.out / rel)
            data = (json.dumps(line, sort_keys=True, allow_nan=True) + "\n").encode("utf-8")
            fd = os.open(self.out / "results.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, data)
            finally:
                os.close(fd)
        return line

    def finish(self) -> Path | None:
        """Write ``suite.json`` and the HTML report (the controller, once)."""
        if self.out is None or self.worker or not (self.out / "results.jsonl").exists():
            return None
        from hetnav.report import write_report
        from hetnav.suite.runner import read_results

        lines, _ = read_results(self.out / "results.jsonl")
        configs = sorted({d["config"] for d in lines})
        suite = {
            "name": "pytest",
            "description": f"the {len(lines)} hetnav episodes of a pytest run",
            "source": "pytest",
            "configs": configs,
            "worlds": sorted({d["world"] for d in lines}),
            "baseline": None,
            "episodes": [
                {"id": d["id"], "world": d["world"], "config": d["config"], "seed": d["seed"]}
                for d in lines
            ],
        }
        from hetnav.fileio import atomic_write

        atomic_write(self.out / "suite.json", json.dumps(suite, indent=1) + "\n")
        return write_report(self.out)


def _safe(nodeid: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_.#[]=" else "_" for c in nodeid)
    return keep.strip("_")[:180]


def _world(ref: Any):
    from hetnav.worldgen.spec import WorldSpec

    if isinstance(ref, WorldSpec):
        return ref
    if isinstance(ref, Path) or (isinstance(ref, str) and ref.endswith(".json")):
        return WorldSpec.load(ref)
    if isinstance(ref, str) and ref.startswith("generator:"):
        from hetnav.worldgen.generators import generate

        try:
            _, kind, seed = ref.split(":")
            return generate(kind, int(seed))
        except ValueError:
            raise pytest.UsageError(
                f"hetnav world {ref!r}: expected generator:KIND:SEED, e.g. generator:corridor:3"
            ) from None
    from hetnav.suite.spec import WORLDS_DIR

    path = WORLDS_DIR / f"{ref}.json"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in WORLDS_DIR.glob("*.json")))
        raise pytest.UsageError(f"hetnav world {ref!r}: not a canonical world ({known})")
    return WorldSpec.load(path)


def _marker(request) -> dict[str, Any]:
    m = request.node.get_closest_marker(MARKER)
    return dict(m.kwargs) if m is not None else {}


@pytest.fixture
def hetnav_world(request):
    """The episode's world (see the module docstring)."""
    ref = getattr(request, "param", None) or _marker(request).get("world") or "corridor-3"
    return _world(ref)


@pytest.fixture
def hetnav_cache(request) -> str | None:
    """Where SLAM maps are cached (``--hetnav-cache``; override the fixture to choose)."""
    return request.config.stash[_KEY].cache


@pytest.fixture
def run_episode(request, hetnav_world, hetnav_cache):
    """``run_episode(world=None, config=None, seed=None, **settings) -> EpisodeLog``."""
    from hetnav.config import EpisodeConfig
    from hetnav.episode import _load_models
    from hetnav.episode import run_episode as _run

    rec: EpisodeRecorder = request.config.stash[_KEY]
    defaults = _marker(request)

    def run(world=None, config=None, seed=None, **settings):
        spec = _world(world) if world is not None else hetnav_world
        kw = {k: v for k, v in defaults.items() if k not in ("world", "config", "seed")}
        kw.update(settings)
        cfg = EpisodeConfig(sensors=config or defaults.get("config", "fusion"), **kw)
        s = int(seed if seed is not None else defaults.get("seed", 0))
        models = None
        if cfg.uses_camera:
            key = f"{cfg.segmentation}/{cfg.depth}"
            if key not in rec.models:  # once per session (setdefault would load every time)
                rec.models[key] = _load_models(cfg, None)
            models = rec.models[key]
        log = _run(spec, cfg, s, cache_dir=hetnav_cache, models=models)
        rec.record(request.node.nodeid, log)
        request.node.stash.setdefault(_LOGS, []).append(log)
        return log

    return run


_LOGS = pytest.StashKey[list]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.when != "call":
        return
    logs = item.stash.get(_LOGS, [])
    for log in logs:
        report.user_properties.append(("hetnav_episode", log.summary_line()))
    if logs and item.config.pluginmanager.hasplugin("html"):
        _html_extras(item, report, logs)


def _html_extras(item, report, logs) -> None:
    """pytest-html: the summary line and the picture of each episode of the test."""
    import base64
    import tempfile

    try:
        from pytest_html import extras
    except ImportError:  # pragma: no cover - hasplugin said it is there
        return
    from hetnav.report.episodeplot import plot_episode

    extra = list(getattr(report, "extras", []))
    for log in logs:
        extra.append(extras.text(log.summary_line(), name="hetnav episode"))
        with tempfile.TemporaryDirectory() as d:
            png = plot_episode(log, Path(d) / "episode.png", title=log.summary_line()[:90])
            extra.append(extras.png(base64.b64encode(png.read_bytes()).decode("ascii")))
    report.extras = extra


def pytest_sessionfinish(session, exitstatus) -> None:
    rec: EpisodeRecorder | None = session.config.stash.get(_KEY, None)
    if rec is None:
        return
    path = rec.finish()
    if path is not None:
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        if tr is not None:
            tr.write_line(f"hetnav report: {path}")
