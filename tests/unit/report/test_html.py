"""``hetnav report``: the self-contained HTML page of a suite folder and its episode pages."""

from __future__ import annotations

import argparse
import base64
import json
import math
import re
import shutil

import pytest

from hetnav.errors import UsageError
from hetnav.report.html import ReportInputError, write_report

SECTION_HEADINGS = (
    "Summary by sensor configuration",
    "Failures",
    "Fusion: error versus distance (Fig. 7)",
    "Fusion: fused versus ground-truth point clouds (Fig. 8)",
    "Maps, roadmaps and paths (Fig. 9/10)",
    "Obstacle-height stress",
    "Segmentation and depth quality",
    "All episodes",
)
ESCAPED_DETAIL = "stalled &lt;script&gt;alert(1)&lt;/script&gt; &amp; gave up"


@pytest.fixture(scope="module")
def report(tmp_path_factory, make_report_suite):
    suite = make_report_suite(tmp_path_factory.mktemp("suite") / "smoke")
    index = write_report(suite["dir"])
    return {**suite, "index": index, "html": index.read_text(encoding="utf-8")}


@pytest.fixture
def suite_copy(report, tmp_path):
    """A fresh copy of the module's suite folder (its cached episode pictures included)."""
    dst = tmp_path / "copy"
    shutil.copytree(report["dir"], dst)
    (dst / "index.html").unlink()
    return dst


def ok_lines(report, config: str) -> list[dict]:
    return [d for d in report["final"].values() if d["status"] == "ok" and d["config"] == config]


def test_every_section_and_the_summary_table(report, parse_html):
    assert report["index"] == report["dir"] / "index.html"
    page = parse_html(report["html"])
    for h in SECTION_HEADINGS:
        assert h in page.headings, h
    ids = [a.get("id") for _, a in page.tags]
    for table in ("summary", "failures", "errored", "heights", "episodes", "js-errors"):
        assert table in ids
    rows = re.findall(r'<tr data-config="([^"]+)">', report["html"])
    assert rows == ["oracle", "lidar"]


def test_self_contained_and_offline(report, parse_html):
    html = report["html"]
    page = parse_html(html)
    assert page.external_refs() == []
    assert page.text["js-errors"] == ""
    tags = page.tags
    assert not [a for t, a in tags if t == "script" and "src" in a]
    assert not [a for t, a in tags if t == "link"]
    imgs = [a["src"] for t, a in tags if t == "img"]
    assert len(imgs) >= 5 and all(s.startswith("data:image/png;base64,") for s in imgs)
    for s in imgs:
        assert base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    from plotly.offline import get_plotlyjs

    assert html.count(get_plotlyjs()[-2000:]) == 1  # plotly.js inlined once
    assert html.count("Plotly.newPlot(") == 2  # error vs distance, one cloud figure
    assert 'window.addEventListener("error"' in html


def test_cause_detail_is_escaped(report):
    html = report["html"]
    assert report["hostile"] not in html and "<script>alert(1)" not in html
    assert ESCAPED_DETAIL in html
    page = (report["dir"] / "episodes" / "corridor-3__lidar__r001.html").read_text()
    assert "<script>alert(1)" not in page and ESCAPED_DETAIL in page


def test_deltas_against_the_baseline(report):
    base = report["baseline"]["configs"]
    found = {
        (c, m): float(d) if d else None
        for c, m, d in re.findall(
            r'data-config="([^"]+)" data-metric="([^"]+)" data-delta="([^"]*)"', report["html"]
        )
    }
    assert "report-test-baseline" in report["html"]
    for cfg in ("oracle", "lidar"):
        rows = ok_lines(report, cfg)
        n = len(rows)
        band = [o for r in rows for o in r["obstacles"] if o["in_band"]]
        expect = {
            "episodes": n,
            "success_rate": sum(r["success"] for r in rows) / n,
            "collision_rate": sum(r["collision"] for r in rows) / n,
            "spl_mean": sum(r["spl"] for r in rows) / n,
            "barn_mean": sum(r["barn_score"] for r in rows) / n,
            "min_clearance_m": sum(r["min_clearance_m"] for r in rows) / n,
            "detection_rate": sum(o["detected"] for o in band) / len(band),
            "obstacle_error_m": sum(r["obstacle_error_m"] for r in rows) / n,
        }
        for metric, value in expect.items():
            assert found[(cfg, metric)] == pytest.approx(value - base[cfg][metric], abs=1e-9)
    # the error line of oracle/r001 was superseded by its second attempt: two oracle episodes
    assert len(ok_lines(report, "oracle")) == 2 and found[("oracle", "episodes")] == 0


def test_failures_errors_and_notes(report):
    html = report["html"]
    failures = html.split('<table id="failures">', 1)[1].split("</table>", 1)[0]
    failed = [i for i, d in report["final"].items() if d["status"] == "ok" and not d["success"]]
    assert "corridor-3/lidar/r001" in failed
    for rid in failed:
        stem = rid.replace("/", "__")
        assert f'href="episodes/{stem}.html">{rid}</a>' in failures
    assert "timeout" in failures
    errored = html.split('<table id="errored">', 1)[1].split("</table>", 1)[0]
    assert "corridor-3/lidar/r002" in errored and "SimulationError" in errored
    assert "corridor-3/oracle/r001" not in errored
    assert "results.jsonl: line 7 is incomplete" in html
    assert "1 of 6 planned episodes have no result yet (first: corridor-3/lidar/r003)" in html


def test_fusion_heights_and_model_cards(report):
    html = report["html"]
    assert 'id="plot-error-vs-distance"' in html and 'id="plot-clouds-0"' in html
    assert "person, depth noise model" in html
    heights = html.split('<table id="heights">', 1)[1].split("</table>", 1)[0]
    assert heights.count("<tr>") == 4 and "above_in_band" in heights and "25.0 %" in heights
    # the model cards' metric tables
    assert "99.01 %" in html and "obstacle" in html  # segmentation precision (road)
    assert "0.5-1.0" in html and "980922" in html  # depth error versus distance
    assert "<li>Out-of-distribution split:" in html  # a list in the depth card


def test_episode_pages(report, parse_html):
    for rid, d in report["final"].items():
        page = report["dir"] / "episodes" / f"{rid.replace('/', '__')}.html"
        if d["status"] != "ok":
            assert not page.exists()
            continue
        html = page.read_text(encoding="utf-8")
        assert parse_html(html).external_refs() == []
        assert 'id="js-errors"' in html and 'href="../index.html"' in html
        assert f'href="{page.stem}.json"' in html
        assert '<table id="plans">' in html and "initial plan" in html
        assert '<table id="obstacles">' in html and '<table id="scalars">' in html
        assert html.count('src="data:image/png;base64,') == 1
        if d["replans"]:
            assert "replanned" in html
        if not d["success"]:
            assert 'id="cause"' in html and str(d["cause"]) in html
    assert not list((report["dir"] / "episodes").glob(".*.tmp"))


def test_a_corrupt_middle_line_names_file_and_line(suite_copy):
    path = suite_copy / "results.jsonl"
    lines = path.read_text().split("\n")
    lines[2] = lines[2][:40] + "}"  # line 3: broken, not the last line
    path.write_text("\n".join(lines))
    with pytest.raises(ReportInputError) as exc:
        write_report(suite_copy)
    msg = str(exc.value)
    assert "\n" not in msg and f"{path}: line 3: not valid JSON" in msg
    assert not (suite_copy / "index.html").exists()


def test_bad_lines_missing_log_and_bad_baseline(suite_copy):
    results = suite_copy / "results.jsonl"
    text = results.read_text()
    results.write_text('{"id": "x/y/z", "status": "ok", "log": "episodes/x.json"}\n' + text)
    with pytest.raises(ReportInputError, match=r"results\.jsonl: line 1: an 'ok' line needs"):
        write_report(suite_copy)
    results.write_text(text)
    log = suite_copy / "episodes" / "corridor-3__lidar__r000.json"
    log.unlink()
    with pytest.raises(ReportInputError) as exc:
        write_report(suite_copy)
    assert str(exc.value) == (f"{log}: episode log is missing (named by {results}: line 4)")
    bad = suite_copy / "bad.json"
    bad.write_text('{"configs": {"lidar": {"success_rate": 0.5,}}}')
    with pytest.raises(UsageError, match=r"bad\.json: line 1: not valid JSON"):
        write_report(suite_copy, baseline=bad)
    bad.write_text('{"configs": {"lidar": {"success_rate": "high"}}}')
    with pytest.raises(UsageError, match=r"configs\.lidar\.success_rate: expected a number"):
        write_report(suite_copy, baseline=bad)
    (suite_copy / "suite.json").unlink()
    with pytest.raises(UsageError, match=r"suite\.json: suite description \(suite\.json\) is"):
        write_report(suite_copy)
    with pytest.raises(UsageError, match="no such suite folder"):
        write_report(suite_copy / "nowhere")


def test_a_suite_json_of_the_wrong_shape_is_named(suite_copy):
    good = json.loads((suite_copy / "suite.json").read_text())
    for key, value, msg in (
        ("worlds", None, "'worlds' must be a list of names"),
        ("worlds", [1], "'worlds' must be a list of names"),
        ("description", 3, "'description' must be a string"),
    ):
        (suite_copy / "suite.json").write_text(json.dumps({**good, key: value}))
        with pytest.raises(ReportInputError, match=msg):
            write_report(suite_copy)
    (suite_copy / "suite.json").write_text(json.dumps({**good, "name": None}))
    assert "hetnav suite report: copy" in write_report(suite_copy).read_text()  # the folder's


def test_model_card_markdown_blocks():
    from hetnav.report.html import _md_blocks

    blocks = _md_blocks(
        "Intro\n\n### Tried\n- one\n  more\n- two\n\n| a | b |\n|---|--:|\n| 1 | 2 |"
    )
    assert [b["kind"] for b in blocks] == ["p", "h", "ul", "table"]
    assert blocks[1]["html"] == "Tried" and blocks[2]["items"] == ["one more", "two"]
    assert blocks[3]["align"] == ["left", "right"]


def test_an_existing_report_survives_a_failed_rewrite(suite_copy):
    index = write_report(suite_copy)
    pages = sorted((suite_copy / "episodes").glob("*.html"))
    before = [p.read_bytes() for p in [index, *pages]]
    (suite_copy / "heights_bins.json").write_text("[{")
    with pytest.raises(ReportInputError, match=r"heights_bins\.json: line 1"):
        write_report(suite_copy)
    (suite_copy / "heights_bins.json").unlink()
    (suite_copy / "episodes" / "corridor-3__lidar__r001.json").write_text("{")
    with pytest.raises(ReportInputError, match=r"corridor-3__lidar__r001\.json: line 1"):
        write_report(suite_copy)
    # checked before anything was written: the summary and every episode page as they were
    assert [p.read_bytes() for p in [index, *pages]] == before
    assert not list(suite_copy.rglob(".*.tmp"))


def test_no_baseline_and_the_suites_own_pictures(suite_copy, tmp_path):
    suite = json.loads((suite_copy / "suite.json").read_text())
    suite["baseline"] = None
    (suite_copy / "suite.json").write_text(json.dumps(suite))
    from hetnav.report.plotting import plt, save_figure

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    png = save_figure(fig, suite_copy / "fusion" / "error_vs_distance.png")
    shutil.copy(png, suite_copy / "heights.png")
    out = tmp_path / "elsewhere" / "report.html"
    index = write_report(suite_copy, out=out)
    assert index == out
    html = out.read_text()
    assert "no baseline" in html and "data-delta" not in html
    assert html.count(base64.b64encode(png.read_bytes()).decode()) == 2
    # links from a page elsewhere reach the episode pages and back
    link = re.search(r'href="([^"]+corridor-3__oracle__r000\.html)"', html).group(1)
    page = (out.parent / link).resolve()
    assert page == (suite_copy / "episodes" / "corridor-3__oracle__r000.html").resolve()
    back = re.search(r'<a href="([^"]+)">Back to the summary', page.read_text()).group(1)
    assert (page.parent / back).resolve() == out.resolve()


def test_a_folder_without_optional_inputs(suite_copy, parse_html):
    shutil.rmtree(suite_copy / "fusion")
    (suite_copy / "heights_bins.json").unlink()
    html = write_report(suite_copy).read_text()
    assert "Plotly.newPlot" not in html and len(html) < 3_000_000
    assert "no fusion evaluation in this folder" in html
    assert "no obstacle-height stress run in this folder" in html
    for h in SECTION_HEADINGS:
        assert h in parse_html(html).headings


def test_the_cli_command(suite_copy, capsys):
    from hetnav.report.cli import register

    parser = argparse.ArgumentParser(prog="hetnav")
    register(parser.add_subparsers(dest="command"))
    out = suite_copy / "r.html"
    args = parser.parse_args(["report", str(suite_copy), "--out", str(out)])
    assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert out.exists() and not (suite_copy / "index.html").exists()
    base = suite_copy / "baseline.json"
    args = parser.parse_args(["report", str(suite_copy), "--baseline", str(base)])
    assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == str(suite_copy / "index.html")


def test_summary_figures(report):
    from hetnav.metrics import wilson_interval

    html = report["html"]
    row = html.split('<tr data-config="lidar">', 1)[1].split("</tr>", 1)[0]
    rows = ok_lines(report, "lidar")
    k = sum(r["success"] for r in rows)
    lo, hi = wilson_interval(k, len(rows))
    assert f"{k}/{len(rows)}, [{100 * lo:.1f} %, {100 * hi:.1f} %]" in row
    assert "timeout 1" in row
    assert math.isfinite(rows[0]["spl"])


def test_maps_section(report):
    maps = report["html"].split('id="sec-maps"', 1)[1].split("</section>", 1)[0]
    # no fusion episodes here: the first configuration stands for each world
    assert "corridor-3/oracle/r000</a>: success; first oracle episode in corridor-3" in maps
    assert "corridor-3/oracle/r001</a>" not in maps
    for rid, d in report["final"].items():
        if d["status"] == "ok" and not d["success"]:
            assert f"{rid}</a>: {d['outcome']}" in maps
    assert maps.count('src="data:image/png;base64,') == 1 + sum(
        1 for d in report["final"].values() if d["status"] == "ok" and not d["success"]
    )


def test_summarize_skips_missing_values():
    from hetnav.report.html import summarize

    nan = float("nan")
    rows = [
        {
            "success": True,
            "collision": False,
            "outcome": "success",
            "spl": 0.8,
            "barn_score": 0.2,
            "min_clearance_m": 0.1,
            "obstacle_error_m": nan,
            "replans": 2,
            "obstacles": [{"in_band": True, "detected": True}, {"in_band": False}],
        },
        {
            "success": False,
            "collision": True,
            "outcome": "collision",
            "spl": 0.0,
            "barn_score": nan,
            "min_clearance_m": nan,
            "obstacle_error_m": 0.3,
            "replans": 0,
            "obstacles": [{"in_band": True, "detected": False}],
        },
        {
            "success": True,
            "collision": False,
            "outcome": "success",
            "spl": nan,
            "barn_score": 0.4,
            "min_clearance_m": 0.3,
            "obstacle_error_m": None,
            "replans": 1,
        },
    ]
    s = summarize(rows, errors=1)
    assert s["episodes"] == 3 and s["errors"] == 1
    assert s["success"]["k"] == 2 and s["collision"]["rate"] == pytest.approx(1 / 3)
    assert s["spl_mean"] == pytest.approx(0.4) and s["spl_ci"][0] == 0.0
    assert s["barn_mean"] == pytest.approx(0.3)
    assert s["min_clearance_m"] == pytest.approx(0.2)
    assert s["obstacle_error_m"] == pytest.approx(0.3)
    assert (s["detection"]["k"], s["detection"]["n"]) == (1, 2)
    assert s["replans_mean"] == 1 and s["replans_total"] == 3
    assert s["outcomes"] == [("success", 2), ("collision", 1)]
    empty = summarize([])
    assert empty["success"]["rate"] is None and empty["spl_mean"] is None
    assert empty["detection"] is None and empty["spl_ci"] is None


def test_a_nested_suite_json(suite_copy):
    """suite.json as ``{"suite": {name, configs, ...}, "episodes": [...]}`` reads the same."""
    flat = json.loads((suite_copy / "suite.json").read_text())
    episodes = flat.pop("episodes")
    nested = {"suite": {**flat, "name": "nested-name"}, "episodes": episodes}
    (suite_copy / "suite.json").write_text(json.dumps(nested))
    html = write_report(suite_copy).read_text()
    assert "hetnav suite report: nested-name" in html and "report-test-baseline" in html
    assert "1 of 6 planned episodes have no result yet" in html
