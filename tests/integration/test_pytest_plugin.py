"""The pytest plugin as a user's repository sees it: fixtures, the marker, --hetnav-report
and pytest-html extras, in a pytest run of its own (pytester)."""

from __future__ import annotations

import base64
import json
import re
from html import unescape

import pytest

pytest_plugins = ["pytester"]

USER_TESTS = """
import pytest

SHORT = {world!r}


@pytest.mark.hetnav_episode(world=SHORT, config="oracle", seed=3, map="ground_truth")
def test_oracle_reaches_the_goal(run_episode, hetnav_world):
    log = run_episode()
    assert hetnav_world.name == "corridor-100"
    assert log.success, log.summary_line()


@pytest.mark.hetnav_episode(world=SHORT, map="ground_truth")
def test_two_configurations(run_episode):
    a = run_episode(config="lidar", seed=1)
    b = run_episode(config="oracle", seed=1)
    assert a.config == "lidar" and b.config == "oracle" and a.seed == b.seed == 1


def test_plain():
    assert True
"""


@pytest.fixture
def short_world(tmp_path):
    from hetnav.worldgen.generators import generate

    spec = generate(
        "corridor", 100, layout="straight", length_m=10.0, width_m=2.0, doors=0, alcoves=0
    )
    p = tmp_path / "short.json"
    spec.save(p)
    return p


def test_fixtures_marker_and_report(pytester, short_world, tmp_path):
    pytester.makepyfile(test_user=USER_TESTS.format(world=str(short_world)))
    out = tmp_path / "report"
    r = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", f"--hetnav-report={out}")
    r.assert_outcomes(passed=3)
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    ids = [d["id"] for d in lines]
    assert len(lines) == 3 and ids[1].endswith("test_two_configurations")
    assert ids[2].endswith("test_two_configurations#2")
    for d in lines:
        assert (out / d["log"]).is_file()
        for k in ("success", "collision", "spl", "barn_score", "cause", "config", "world", "seed"):
            assert k in d
    assert (out / "index.html").is_file()
    assert "hetnav report:" in r.stdout.str()
    # the marker selects the episode tests
    r = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", "-m", "hetnav_episode")
    r.assert_outcomes(passed=2, deselected=1)


def test_pytest_html_rows_carry_the_episode(pytester, short_world, tmp_path):
    pytest.importorskip("pytest_html", reason="pytest-html is optional")
    pytester.makepyfile(test_user=USER_TESTS.format(world=str(short_world)))
    html = tmp_path / "pytest.html"
    r = pytester.runpytest_subprocess(
        "-q", "-p", "no:cacheprovider", "-k", "oracle", f"--html={html}", "--self-contained-html"
    )
    r.assert_outcomes(passed=1, deselected=2)
    page = html.read_text(encoding="utf-8")
    blob = json.loads(unescape(re.search(r'data-jsonblob="([^"]*)"', page).group(1)))
    (run,) = next(v for k, v in blob["tests"].items() if k.endswith("test_oracle_reaches_the_goal"))
    kinds = {e["format_type"]: e["content"] for e in run["extras"]}
    text = base64.b64decode(kinds["text"].split("base64,", 1)[1]).decode("utf-8")
    assert text.startswith("corridor-100 seed 3 oracle: success")
    assert kinds["image"].startswith("data:image/png;base64,")


def test_a_bad_world_is_a_usage_error(pytester):
    pytester.makepyfile(
        test_bad="""
import pytest

@pytest.mark.hetnav_episode(world="atlantis")
def test_x(run_episode):
    run_episode()
"""
    )
    r = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    r.assert_outcomes(errors=1)
    assert "not a canonical world" in r.stdout.str()
