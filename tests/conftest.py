"""Shared fixtures: small hand-built worlds with known geometry, and hypothesis profiles."""

from __future__ import annotations

import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from hetnav.testing import keep_fault_handler, load_hypothesis_profile
from hetnav.types import Pose2D
from hetnav.worldgen.spec import Extent, GeneratorInfo, Obstacle, Wall, WorldSpec

load_hypothesis_profile("dev")


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config) -> None:
    keep_fault_handler()


REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def room(
    size_m: float = 10.0,
    obstacles: tuple[Obstacle, ...] = (),
    *,
    start: Pose2D | None = None,
    goal: Pose2D | None = None,
    thickness: float = 0.2,
    height: float = 2.5,
) -> WorldSpec:
    """A square room ``[-size/2, size/2]^2`` (inner faces) with four walls."""
    h = size_m / 2
    t = thickness
    walls = (
        Wall(-h - t, -h - t / 2, h + t, -h - t / 2, t, height),
        Wall(-h - t, h + t / 2, h + t, h + t / 2, t, height),
        Wall(-h - t / 2, -h, -h - t / 2, h, t, height),
        Wall(h + t / 2, -h, h + t / 2, h, t, height),
    )
    return WorldSpec(
        name="test-room",
        generator=GeneratorInfo("hand", 0, {}),
        extent=Extent(-h - t - 0.1, -h - t - 0.1, h + t + 0.1, h + t + 0.1),
        walls=walls,
        obstacles=tuple(obstacles),
        start=start or Pose2D(0.0, 0.0, 0.0),
        goal=goal or Pose2D(h - 1.0, h - 1.0, 0.0),
    )


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"external data folder {SHARED_DATA} is absent (see shared/data/SOURCES.md)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def map_cache(tmp_path_factory) -> Path:
    """One SLAM map cache for the whole run (tests never write to the user's own)."""
    return tmp_path_factory.mktemp("hetnav-maps")


@pytest.fixture
def hetnav_cache(map_cache) -> str:
    """The pytest plugin's episodes use the run's own map cache too."""
    return str(map_cache)


@pytest.fixture
def ray_installed() -> bool:
    """Whether the optional ``ray`` extra is installed, without importing it here (Ray runs
    in child processes only: see tests/integration/test_suite.py)."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


@pytest.fixture
def cli_process():
    """Run ``python -m hetnav.cli ARGV...`` in a child process from the repository root:
    returns its ``subprocess.CompletedProcess`` (text, stdout and stderr captured)."""

    def run(*argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "hetnav.cli", *argv],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )

    return run


@pytest.fixture
def make_room():
    """Factory for :func:`room` worlds."""
    return room


@pytest.fixture
def cli(capsys):
    """Run ``hetnav ARGV...`` in-process: returns ``(exit code, stdout, stderr)``."""
    from hetnav.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        rc = main(list(argv))
        out, err = capsys.readouterr()
        return rc, out, err

    return run


# -- a small suite output folder for the HTML report (tests/unit/report, tests/browser) -------

#: a cause_detail that must come out escaped in every page
REPORT_HOSTILE_DETAIL = "stalled <script>alert(1)</script> & gave up"
#: the baseline the report suite names in its suite.json (a file inside the folder)
REPORT_BASELINE = {
    "name": "report-test-baseline",
    "configs": {
        "oracle": {
            "success_rate": 0.5,
            "collision_rate": 0.0,
            "spl_mean": 0.9,
            "barn_mean": 0.2,
            "min_clearance_m": 0.05,
            "obstacle_error_m": 0.02,
            "detection_rate": 1.0,
            "episodes": 2,
        },
        "lidar": {
            "success_rate": 0.25,
            "collision_rate": 0.5,
            "spl_mean": 0.2,
            "barn_mean": 0.05,
            "min_clearance_m": 0.01,
            "obstacle_error_m": 0.1,
            "detection_rate": 0.5,
            "episodes": 4,
        },
    },
}


@pytest.fixture(scope="session")
def report_episode_logs(map_cache) -> dict[str, dict]:
    """Two real episode logs (``EpisodeLog.to_dict()``) on corridor-3 with the ground-truth
    map, keyed by sensor configuration: ``oracle`` and ``lidar`` (a few seconds each)."""
    from hetnav.config import EpisodeConfig
    from hetnav.episode import run_episode

    world = REPO / "worlds" / "corridor-3.json"
    return {
        s: run_episode(
            world, EpisodeConfig(sensors=s, map="ground_truth"), 0, cache_dir=map_cache
        ).to_dict()
        for s in ("oracle", "lidar")
    }


@pytest.fixture(scope="session")
def make_report_suite(report_episode_logs):
    """Factory: ``make(root) -> dict`` lays out a suite output folder in ``root`` the way
    ``hetnav suite`` writes one (suite.json, results.jsonl, episodes/*.json) plus a baseline,
    a tiny fusion_eval.json and heights_bins.json. Its results.jsonl holds a superseded error
    line, an episode whose only line is an error, a failure whose cause_detail is
    :data:`REPORT_HOSTILE_DETAIL`, and a truncated last line. Returns ``{"dir", "final": {id:
    line that counts}, "lines": [every line], "baseline", "hostile": the cause_detail}``."""
    import copy
    import json

    def make(root: Path) -> dict:
        root.mkdir(parents=True, exist_ok=True)
        oracle, lidar = report_episode_logs["oracle"], report_episode_logs["lidar"]
        forced = copy.deepcopy(lidar)  # a second lidar episode, made a timeout on purpose
        forced.update(
            seed=1,
            outcome="timeout",
            success=False,
            collision=False,
            spl=0.0,
            barn_score=0.0,
            cause="timeout",
            cause_detail=REPORT_HOSTILE_DETAIL,
        )
        oracle1 = {**copy.deepcopy(oracle), "seed": 1}
        logs = [
            ("corridor-3/oracle/r000", oracle),
            ("corridor-3/oracle/r001", oracle1),
            ("corridor-3/lidar/r000", lidar),
            ("corridor-3/lidar/r001", forced),
        ]
        planned = [i for i, _ in logs] + ["corridor-3/lidar/r002", "corridor-3/lidar/r003"]
        suite = {
            "name": "report-test",
            "description": "a hand-made folder for the report's tests",
            "source": "tests/conftest.py",
            "configs": ["oracle", "lidar"],
            "worlds": ["corridor-3"],
            "baseline": "baseline.json",
            "episodes": [
                {
                    "id": i,
                    "world": "corridor-3",
                    "world_file": str(REPO / "worlds" / "corridor-3.json"),
                    "config": i.split("/")[1],
                    "seed": int(i[-3:]),
                    "variant": {},
                    "settings": {"sensors": i.split("/")[1], "map": "ground_truth"},
                }
                for i in planned
            ],
        }
        (root / "suite.json").write_text(json.dumps(suite, indent=1))
        (root / "baseline.json").write_text(json.dumps(REPORT_BASELINE))
        lines: list[dict] = []
        ok_lines: dict[str, dict] = {}
        for k, (rid, log) in enumerate(logs):
            rel = f"episodes/{rid.replace('/', '__')}.json"
            (root / "episodes").mkdir(exist_ok=True)
            (root / rel).write_text(json.dumps(log, allow_nan=True))
            summary = {key: v for key, v in log.items() if not isinstance(v, dict | list)}
            summary["stand_ins"] = log["stand_ins"]
            ok_lines[rid] = {
                **summary,
                "obstacles": log["obstacles"],
                "id": rid,
                "index": k,
                "variant": {},
                "status": "ok",
                "error": None,
                "attempt": 1,
                "log": rel,
            }
        err = {"status": "error", "world": "corridor-3", "attempt": 1, "variant": {}}
        lines.append(ok_lines["corridor-3/oracle/r000"])
        lines.append(
            {
                **err,
                "id": "corridor-3/oracle/r001",
                "index": 1,
                "config": "oracle",
                "seed": 1,
                "error": "RuntimeError: worker died",
            }
        )
        lines.append({**ok_lines["corridor-3/oracle/r001"], "attempt": 2})
        lines.append(ok_lines["corridor-3/lidar/r000"])
        lines.append(ok_lines["corridor-3/lidar/r001"])
        lines.append(
            {
                **err,
                "id": "corridor-3/lidar/r002",
                "index": 4,
                "config": "lidar",
                "seed": 2,
                "error": "SimulationError: could not build the world",
            }
        )
        text = "".join(json.dumps(d, allow_nan=True, sort_keys=True) + "\n" for d in lines)
        cut = json.dumps({**ok_lines["corridor-3/lidar/r000"], "id": "corridor-3/lidar/r003"})
        (root / "results.jsonl").write_text(text + cut[: len(cut) // 2])  # killed mid-write
        final = {d["id"]: d for d in lines}

        fusion = {
            "sources": {
                "noise_model": {
                    "bins": [
                        {
                            "distance_m": d,
                            "n": 20,
                            "camera_err_m": {
                                "mean": 0.05 * d,
                                "std": 0.02 * d,
                                "p25": 0.03 * d,
                                "p75": 0.07 * d,
                            },
                            "lidar_err_m": {"mean": 0.02, "std": 0.01, "p25": 0.015, "p75": 0.025},
                            "fused_err_m": {
                                "mean": 0.015 + 0.002 * d,
                                "std": 0.008,
                                "p25": 0.01,
                                "p75": 0.02,
                            },
                        }
                        for d in (1.0, 2.0, 3.0)
                    ]
                }
            },
            "clouds": [
                {
                    "source": "noise_model",
                    "kind": "person",
                    "distance_m": d,
                    "fused": [[d + 0.01 * k, 0.02 * k, 0.1 * k] for k in range(12)],
                    "gt": [[d, 0.02 * k, 0.1 * k] for k in range(12)],
                }
                for d in (1.0, 2.0)
            ],
        }
        (root / "fusion").mkdir(exist_ok=True)
        (root / "fusion" / "fusion_eval.json").write_text(json.dumps(fusion))
        heights = [
            {
                "config": "lidar",
                "kind": "slab",
                "bin": f"{z:.2f}-{z + 0.1:.2f}",
                "z_lo_m": z,
                "z_hi_m": z + 0.1,
                "relation": rel,
                "n": 4,
                "detection_rate": det,
                "detection_lo": max(0.0, det - 0.3),
                "detection_hi": min(1.0, det + 0.3),
                "collision_rate": 1 - det,
                "collision_lo": max(0.0, 0.7 - det),
                "collision_hi": min(1.0, 1.3 - det),
                "min_clearance_m": 0.05,
                "obstacle_error_m": float("nan"),
            }
            for z, rel, det in (
                (0.05, "across", 1.0),
                (0.35, "above_in_band", 0.25),
                (1.2, "above_robot", 0.0),
            )
        ]
        (root / "heights_bins.json").write_text(json.dumps(heights, allow_nan=True))
        return {
            "dir": root,
            "final": final,
            "lines": lines,
            "baseline": REPORT_BASELINE,
            "hostile": REPORT_HOSTILE_DETAIL,
        }

    return make


class ParsedHTML(HTMLParser):
    """A page's start tags with their attributes, its headings' text and the text of every
    element with an id (what the report's tests and the browser test inspect)."""

    VOID = frozenset("area base br col embed hr img input link meta source track wbr".split())

    def __init__(self, html: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.headings: list[str] = []
        self.text: dict[str, str] = {}
        self._open: list[tuple[str, str | None]] = []
        self.feed(html)
        self.close()
        self.headings = [" ".join(h.split()) for h in self.headings]

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        self.tags.append((tag, a))
        if tag in self.VOID:
            return
        if tag in ("h1", "h2", "h3"):
            self.headings.append("")
        if a.get("id"):
            self.text.setdefault(a["id"], "")
        self._open.append((tag, a.get("id")))

    def handle_endtag(self, tag):
        while self._open:
            t, _ = self._open.pop()
            if t == tag:
                break

    def handle_data(self, data):
        for _, ident in self._open:
            if ident:
                self.text[ident] += data
        if any(t in ("h1", "h2", "h3") for t, _ in self._open):
            self.headings[-1] += data

    def external_refs(self) -> list[str]:
        """Attributes that would make the browser fetch (or link to) something off the page."""
        bad = []
        for tag, attrs in self.tags:
            for name, value in attrs.items():
                if name in ("src", "href", "xlink:href", "srcset", "action", "data", "poster"):
                    if value.strip().lower().startswith(("http://", "https://", "//", "ftp:")):
                        bad.append(f"<{tag} {name}={value!r}>")
        return bad


@pytest.fixture(scope="session")
def parse_html():
    """``parse_html(text) -> ParsedHTML``."""
    return ParsedHTML
