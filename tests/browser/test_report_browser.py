"""The suite report in a real browser: headless Chromium, offline, loads the page without a
script error or a console message, renders the summary table and the plotly figures, and
paints the table where a reader looks first."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hetnav.report.html import write_report

pytestmark = pytest.mark.browser

#: the summary table's header colour (``--head`` in hetnav/report/templates/base.html)
HEADER_RGB = (0x17, 0x5C, 0x8C)
WINDOW = (1280, 1600)
#: console lines the browser itself logs about the software WebGL it draws plotly's 3D
#: scenes with (GPU readback performance notices, not messages from the page's code)
BROWSER_NOTICES = (
    "GL Driver Message",
    "GPU stall due to ReadPixels",
    "Canvas2D: Multiple readback operations using getImageData",
    "Automatic fallback to software WebGL has been deprecated",
)
_CONSOLE = re.compile(r':CONSOLE[:(]?\d*\)?\] "(?P<msg>.*)", source: (?P<src>\S*)')


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium or chromium-browser on PATH (Debian: apt-get install chromium)")
    return exe


@pytest.fixture(scope="module")
def report(tmp_path_factory, make_report_suite) -> Path:
    suite = make_report_suite(tmp_path_factory.mktemp("browser") / "suite")
    return write_report(suite["dir"])


def run_chromium(exe: str, page: Path, tmp: Path, *mode: str) -> subprocess.CompletedProcess:
    """One headless Chromium run on ``page`` with the network blocked; its stderr carries
    the page's console (``--enable-logging=stderr``)."""
    tmp.mkdir(parents=True, exist_ok=True)
    args = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # software WebGL for plotly's 3D scenes
        "--disable-dev-shm-usage",
        f"--user-data-dir={tmp / 'profile'}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=127.0.0.1:9",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--enable-logging=stderr",
        "--v=0",
        *mode,
        page.resolve().as_uri(),
    ]
    env = {**os.environ, "HOME": str(tmp)}
    try:
        proc = subprocess.run(args, capture_output=True, text=True, timeout=180, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"chromium did not finish on {page} within 180 s")
    assert proc.returncode == 0, f"chromium exited {proc.returncode}: {proc.stderr[-2000:]}"
    return proc


def console_messages(stderr: str, page: Path) -> list[str]:
    """The console lines of ``page`` (any level: a clean page logs nothing), less the
    browser's own WebGL notices."""
    url = page.resolve().as_uri()
    out = []
    for line in stderr.splitlines():
        m = _CONSOLE.search(line)
        if not m or (m["src"] and not m["src"].startswith(url)):
            continue
        if not any(n in m["msg"] for n in BROWSER_NOTICES):
            out.append(m["msg"])
    return out


def test_the_capture_sees_script_errors(chromium, tmp_path, parse_html):
    """A page made from the report's own base template with a failing script: the error
    reaches ``#js-errors`` and the console capture (so the checks below can fail)."""
    from hetnav.report.html import _environment

    tpl = _environment().from_string(
        '{% extends "base.html" %}{% block content %}<p>canary</p>'
        '<script>console.error("canary-console"); undefinedCall();</script>{% endblock %}'
    )
    page = tmp_path / "canary.html"
    page.write_text(tpl.render(title="canary", version="test"), encoding="utf-8")
    proc = run_chromium(chromium, page, tmp_path / "c", "--dump-dom")
    dom = parse_html(proc.stdout)
    assert "undefinedCall is not defined" in dom.text["js-errors"]
    console = console_messages(proc.stderr, page)
    assert any("canary-console" in m for m in console), proc.stderr[-3000:]
    assert any("undefinedCall" in m for m in console)


def test_the_report_loads_offline_without_errors(chromium, report, tmp_path, parse_html):
    proc = run_chromium(chromium, report, tmp_path / "dom", "--dump-dom")
    dom = parse_html(proc.stdout)
    assert dom.text.get("js-errors", None) == "", dom.text.get("js-errors")
    assert console_messages(proc.stderr, report) == []
    summary = [a for t, a in dom.tags if t == "table" and a.get("id") == "summary"]
    assert len(summary) == 1
    rows = [a["data-config"] for t, a in dom.tags if t == "tr" and "data-config" in a]
    assert rows == ["oracle", "lidar"]
    assert "100.0 %" in dom.text["summary"]
    # plotly.js ran (offline, from the page itself) and drew both figures
    plots = [a for t, a in dom.tags if t == "div" and "plotly-graph-div" in a.get("class", "")]
    assert len(plots) == 2
    assert sum(1 for t, a in dom.tags if "main-svg" in a.get("class", "")) >= 2
    # nothing the scripts added points off the page
    assert dom.external_refs() == []


def test_an_episode_page_loads_offline(chromium, report, tmp_path, parse_html):
    page = report.parent / "episodes" / "corridor-3__lidar__r001.html"
    proc = run_chromium(chromium, page, tmp_path / "ep", "--dump-dom")
    dom = parse_html(proc.stdout)
    assert dom.text["js-errors"] == ""
    assert console_messages(proc.stderr, page) == []
    assert "<script>alert(1)</script>" in dom.text["cause-detail"]  # shown as text
    assert not [a for t, a in dom.tags if t == "script" and "alert" in str(a)]


def test_the_screenshot_shows_the_summary_table(chromium, report, tmp_path):
    from PIL import Image

    shot = tmp_path / "shot.png"
    run_chromium(
        chromium,
        report,
        tmp_path / "shot",
        f"--screenshot={shot}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
    )
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=np.int16)
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3), axis=0)) > 100  # not blank
    head = np.all(np.abs(img - np.array(HEADER_RGB)) <= 8, axis=2)
    rows = np.flatnonzero(head.sum(axis=1) > WINDOW[0] // 3)  # rows across most of the width
    assert len(rows) > 0, "the summary table's header colour is not in the screenshot"
    assert rows.min() < WINDOW[1] // 2, f"the summary table starts at row {rows.min()}"
    assert head.sum() > 10_000
