"""``hetnav report DIR``: one self-contained HTML page for a suite's output folder.

The page (``DIR/index.html`` unless told otherwise) reads ``suite.json`` and ``results.jsonl``
and whatever optional inputs the folder holds, and shows

* a summary table per sensor configuration: success and collision rates with their Wilson 95 %
  intervals (:func:`hetnav.metrics.wilson_interval`), SPL with a normal 95 % interval, BARN
  score, minimum clearance, the detection rate of the new obstacles in the robot's height
  band, obstacle localization error, replans and outcome counts, each against a baseline
  when there is one (``--baseline`` or the suite's own);
* every failed episode with its outcome and cause, and every episode whose attempts all
  ended in an error;
* the fusion evaluation (``fusion/fusion_eval.json``): error versus distance (the paper's
  Fig. 7) and fused against ground-truth clouds (Fig. 8), as pictures and as interactive
  plotly figures (plotly.js inlined once);
* maps with the roadmap and the initial and replanned paths (Fig. 9/10) of representative
  episodes;
* the obstacle-height stress curves (``heights.png``, ``heights_bins.json``);
* the segmentation and depth metrics of the shipped models' cards;

and one page per finished episode (``DIR/episodes/<file>.html``): its scalars, the cause of a
failure, its plans with the reasons for replanning, its obstacles and what perception made of
them, and its picture (:func:`hetnav.report.episodeplot.plot_episode`, cached beside the log as
``<file>.png``).

Every page is self-contained: pictures are PNG data URIs, styles and scripts are inline, and
nothing refers to a URL outside the page. Pages are written atomically (a temporary file,
then a rename), the episode pages first and the summary last. A missing or corrupt input
raises :class:`ReportInputError` naming the file and the line or field; only a last line of
``results.jsonl`` that does not parse (a run killed while writing it) is skipped, with a note.
"""

from __future__ import annotations

import base64
import io
import json
import math
import os
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup, escape

from hetnav import __version__
from hetnav.episode import OUTCOMES
from hetnav.errors import UsageError
from hetnav.fileio import atomic_write
from hetnav.metrics import WILSON_Z95, wilson_interval
from hetnav.paths import PathEscape, resolve_inside
from hetnav.values import finite_mean, is_finite_number

__all__ = [
    "BASELINE_METRICS",
    "ReportInputError",
    "load_baseline",
    "read_results",
    "summarize",
    "write_report",
]

TEMPLATES = Path(__file__).with_name("templates")
ASSETS = Path(__file__).resolve().parents[1] / "assets"
#: the configuration whose episodes stand for each world in the maps section
REPRESENTATIVE_CONFIG = "fusion"
#: at most this many failed episodes get their map on the summary page
MAX_FAILURE_MAPS = 12
#: the metrics a baseline holds, in the summary's order, and whether more is better
#: (None: neither)
BASELINE_METRICS: tuple[tuple[str, bool | None], ...] = (
    ("episodes", None),
    ("success_rate", True),
    ("collision_rate", False),
    ("spl_mean", True),
    ("barn_mean", True),
    ("min_clearance_m", True),
    ("detection_rate", True),
    ("obstacle_error_m", False),
)
#: the keys an ``ok`` line of results.jsonl must have
_OK_KEYS = ("log", "config", "world", "outcome", "success", "collision")
_OBSTACLE_KEYS = (
    "index",
    "kind",
    "z_min_m",
    "z_max_m",
    "in_band",
    "detected",
    "detection_time_s",
    "detection_distance_m",
    "detected_by",
    "localization_error_m",
    "localization_samples",
)
_HEIGHT_KEYS = (
    "config",
    "kind",
    "bin",
    "z_lo_m",
    "z_hi_m",
    "relation",
    "n",
    "detection_rate",
    "detection_lo",
    "detection_hi",
    "collision_rate",
    "collision_lo",
    "collision_hi",
    "min_clearance_m",
    "obstacle_error_m",
)
_SOURCE_ORDER = ("trained", "noise_model", "ground_truth")
#: key in a fusion_eval bin -> (colour, label, matplotlib format, plotly dash, plotly marker).
#: LiDAR and fused errors are both about a centimetre: the LiDAR's dashed line with square
#: markers stays visible where the fused line runs on top of it.
_SENSOR_STYLE = {
    "camera_err_m": ("#e67e22", "camera only", "o-", "solid", "circle-open"),
    "lidar_err_m": ("#2e8b57", "LiDAR only", "s--", "dash", "square-open"),
    "fused_err_m": ("#1f5fa8", "fused", "^-", "solid", "triangle-up-open"),
}
#: the scalars an episode page lists, with their labels
_EPISODE_SCALARS = (
    ("world", "world"),
    ("seed", "seed"),
    ("config", "sensor configuration"),
    ("outcome", "outcome"),
    ("success", "success"),
    ("collision", "collision"),
    ("collided_with", "collided with (-1 a wall, else new obstacle)"),
    ("spl", "SPL"),
    ("barn_score", "BARN score"),
    ("path_length_m", "path length [m]"),
    ("shortest_path_m", "shortest path [m]"),
    ("time_s", "time [s]"),
    ("min_clearance_m", "min clearance [m]"),
    ("mean_clearance_m", "mean clearance [m]"),
    ("collisions", "collisions"),
    ("replans", "replans"),
    ("recoveries", "recoveries"),
    ("amcl_rmse_m", "AMCL RMSE [m]"),
    ("amcl_max_m", "AMCL max error [m]"),
    ("perception_gap_m", "perception gap [m]"),
    ("perception_overestimate_m", "perception overestimate [m]"),
    ("obstacle_error_m", "obstacle localization error [m]"),
    ("detected", "new obstacles detected"),
    ("new_obstacles", "new obstacles"),
    ("wall_s", "wall time [s]"),
    ("loop_wall_s", "loop wall time [s]"),
)


class ReportInputError(UsageError):
    """An input of the report is missing or corrupt; the message names the file and the line
    or field."""


# -- small helpers ---------------------------------------------------------------------------


def _finite(v: Any) -> float | None:
    """``v`` as a float, or None when it is missing, not a number, NaN or infinite."""
    return float(v) if is_finite_number(v) else None  # an int beyond a float's: None


def _normal_interval(values: list[float], lo: float, hi: float) -> tuple[float, float] | None:
    """Normal-approximation 95 % interval of the mean of ``values``, clipped to ``[lo, hi]``
    (None below two values)."""
    n = len(values)
    if n < 2:
        return None
    m = sum(values) / n
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    half = WILSON_Z95 * sd / math.sqrt(n)
    return max(lo, m - half), min(hi, m + half)


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"k": k, "n": n, "rate": k / n if n else None, "lo": lo, "hi": hi}


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _figure_png(fig) -> bytes:
    """A matplotlib figure as PNG bytes (closed afterwards)."""
    from hetnav.report.plotting import plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    finally:
        plt.close(fig)
    return buf.getvalue()


def _href(target: Path, from_dir: Path) -> str:
    """A relative link from a page in ``from_dir`` to ``target``."""
    rel = Path(os.path.relpath(target, from_dir)).as_posix()
    return quote(rel, safe="/._-~")


def _load_json(path: Path, what: str) -> Any:
    """Parse a JSON file; any problem is a one-line :class:`ReportInputError` naming it."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ReportInputError(f"{path}: {what} is missing") from None
    except UnicodeDecodeError as exc:
        raise ReportInputError(f"{path}: {what} is not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise ReportInputError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReportInputError(
            f"{path}: line {exc.lineno}: not valid JSON ({exc.msg} at column {exc.colno})"
        ) from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise ReportInputError(f"{path}: not valid JSON ({str(exc).split(';')[0]})") from None
    except RecursionError:
        raise ReportInputError(f"{path}: not valid JSON (nested too deeply)") from None


def _read_png(path: Path) -> bytes | None:
    """The bytes of a PNG the suite wrote, or None when there is none."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ReportInputError(f"{path}: cannot read: {exc.strerror}") from None
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        raise ReportInputError(f"{path}: not a PNG file")
    return data


# -- reading the folder ----------------------------------------------------------------------


@dataclass
class Result:
    """The line of results.jsonl that counts for one episode (the last one of its id)."""

    id: str
    line: int
    row: dict[str, Any]

    @property
    def ok(self) -> bool:
        return self.row["status"] == "ok"


def read_results(path: Path) -> tuple[dict[str, Result], list[str]]:
    """The last line of every id in ``results.jsonl``, in the order the ids first appear, and
    notes. A last line cut short (a run killed while writing it) is skipped with a note
    (:func:`hetnav.suite.runner.read_results`, the one reader of the format); any other bad
    line raises :class:`ReportInputError` naming the file and line."""
    from hetnav.suite.runner import read_results as read_lines

    if not path.is_file():
        raise ReportInputError(f"{path}: results.jsonl is missing (not a suite folder?)")
    try:
        rows, note = read_lines(path)
    except UsageError as exc:
        raise ReportInputError(str(exc)) from None
    except OSError as exc:
        raise ReportInputError(f"{path}: cannot read: {exc.strerror}") from None
    except (ValueError, RecursionError) as exc:  # a line the JSON parser itself refuses
        reason = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise ReportInputError(f"{path}: not valid JSON ({reason.split(';')[0]})") from None
    final: dict[str, Result] = {}
    for i, row in enumerate(rows, 1):
        final_row = _check_result(row, path, i)
        final[final_row["id"]] = Result(final_row["id"], i, final_row)
    return final, [note] if note else []


def _check_result(row: Any, path: Path, i: int) -> dict[str, Any]:
    where = f"{path}: line {i}"
    if not isinstance(row, dict):
        raise ReportInputError(f"{where}: expected a JSON object, got {type(row).__name__}")
    rid = row.get("id")
    if not isinstance(rid, str) or not rid:
        raise ReportInputError(f"{where}: 'id' must be a non-empty string")
    status = row.get("status")
    if status not in ("ok", "error"):
        raise ReportInputError(f"{where}: 'status' must be 'ok' or 'error', got {status!r}")
    if status == "ok":
        for key in _OK_KEYS:
            if key not in row:
                raise ReportInputError(f"{where}: an 'ok' line needs {key!r}")
        if not isinstance(row["log"], str) or not row["log"]:
            raise ReportInputError(f"{where}: 'log' must be a relative path")
        try:  # the log (and the picture drawn beside it) stays inside the suite folder
            resolve_inside(row["log"], path.parent)
        except PathEscape as exc:
            raise ReportInputError(f"{where}: 'log' {exc}") from None
        obstacles = row.setdefault("obstacles", [])
        if obstacles is None:
            obstacles = row["obstacles"] = []
        if not isinstance(obstacles, list) or not all(isinstance(o, dict) for o in obstacles):
            raise ReportInputError(f"{where}: 'obstacles' must be a list of objects")
    return row


def _load_suite(suite_dir: Path) -> dict[str, Any]:
    path = suite_dir / "suite.json"
    suite = _load_json(path, "suite description (suite.json)")
    if not isinstance(suite, dict):
        raise ReportInputError(f"{path}: expected a JSON object")
    if isinstance(suite.get("suite"), dict):  # {"suite": {name, configs, ...}, "episodes"}
        suite = {**suite["suite"], "episodes": suite.get("episodes", [])}
    configs = suite.get("configs", [])
    if not isinstance(configs, list) or not all(isinstance(c, str) for c in configs):
        raise ReportInputError(f"{path}: 'configs' must be a list of names")
    episodes = suite.get("episodes", [])
    if not isinstance(episodes, list):
        raise ReportInputError(f"{path}: 'episodes' must be a list")
    for k, e in enumerate(episodes):
        if not isinstance(e, dict) or not isinstance(e.get("id"), str):
            raise ReportInputError(f"{path}: episodes[{k}]: needs an 'id' string")
    baseline = suite.get("baseline")
    if baseline is not None and not isinstance(baseline, str):
        raise ReportInputError(f"{path}: 'baseline' must be a path or null")
    worlds = suite.get("worlds", [])
    if not isinstance(worlds, list) or not all(isinstance(w, str) for w in worlds):
        raise ReportInputError(f"{path}: 'worlds' must be a list of names")
    for key in ("name", "description", "source"):
        if not isinstance(suite.get(key, ""), str | None):
            raise ReportInputError(f"{path}: {key!r} must be a string")
    return suite


def _baseline_path(arg: str | Path | None, suite: dict[str, Any], suite_dir: Path) -> Path | None:
    if arg is not None:
        return Path(arg)
    named = suite.get("baseline")
    if not named:
        return None
    p = Path(named)
    if p.is_absolute():
        return p
    # relative to the suite folder first, then to where the command runs
    inside = suite_dir / p
    return inside if inside.exists() or not p.exists() else p


def load_baseline(path: Path) -> dict[str, Any]:
    """A baseline file: ``{"name", "configs": {config: {metric: number}}}``."""
    data = _load_json(path, "baseline")
    if not isinstance(data, dict) or not isinstance(data.get("configs"), dict):
        raise ReportInputError(f"{path}: a baseline needs a 'configs' object")
    for cfg, metrics in data["configs"].items():
        if not isinstance(metrics, dict):
            raise ReportInputError(f"{path}: configs.{cfg}: expected an object of metrics")
        for key, value in metrics.items():
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                raise ReportInputError(
                    f"{path}: configs.{cfg}.{key}: expected a number, got {value!r}"
                )
    name = data.get("name", "")
    return {"name": name if isinstance(name, str) else str(name), "configs": data["configs"]}


# -- the summary -----------------------------------------------------------------------------


def summarize(rows: list[dict[str, Any]], errors: int = 0) -> dict[str, Any]:
    """The summary of one sensor configuration's finished episodes (their result lines)."""
    n = len(rows)
    succ = sum(bool(r["success"]) for r in rows)
    coll = sum(bool(r["collision"]) for r in rows)
    spl_vals = [f for f in (_finite(r.get("spl")) for r in rows) if f is not None]
    in_band = [o for r in rows for o in r.get("obstacles", []) if o.get("in_band")]
    seen = sum(bool(o.get("detected")) for o in in_band)
    replans = [int(r.get("replans") or 0) for r in rows]
    counts = Counter(str(r["outcome"]) for r in rows)
    order = [o for o in OUTCOMES if counts[o]] + sorted(o for o in counts if o not in OUTCOMES)
    return {
        "episodes": n,
        "errors": errors,
        "success": _rate(succ, n),
        "collision": _rate(coll, n),
        "spl_mean": sum(spl_vals) / len(spl_vals) if spl_vals else None,
        "spl_ci": _normal_interval(spl_vals, 0.0, 1.0),
        "barn_mean": finite_mean((r.get("barn_score") for r in rows), None),
        "min_clearance_m": finite_mean((r.get("min_clearance_m") for r in rows), None),
        "detection": _rate(seen, len(in_band)) if in_band else None,
        "obstacle_error_m": finite_mean((r.get("obstacle_error_m") for r in rows), None),
        "replans_mean": sum(replans) / n if n else None,
        "replans_total": sum(replans),
        "outcomes": [(o, counts[o]) for o in order],
    }


def _metric_values(s: dict[str, Any]) -> dict[str, float | None]:
    """A summary's figures under the baseline's metric names."""
    return {
        "episodes": float(s["episodes"]),
        "success_rate": s["success"]["rate"],
        "collision_rate": s["collision"]["rate"],
        "spl_mean": s["spl_mean"],
        "barn_mean": s["barn_mean"],
        "min_clearance_m": s["min_clearance_m"],
        "detection_rate": s["detection"]["rate"] if s["detection"] else None,
        "obstacle_error_m": s["obstacle_error_m"],
    }


def _deltas(s: dict[str, Any], base: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """``{metric: {"delta", "base", "class"}}`` against one configuration of a baseline."""
    out: dict[str, dict[str, Any]] = {}
    if base is None:
        return out
    current = _metric_values(s)
    for key, higher_better in BASELINE_METRICS:
        b, c = _finite(base.get(key)), current[key]
        if b is None or c is None:
            out[key] = {"delta": None, "base": b, "class": "delta-none", "raw": ""}
            continue
        d = c - b
        if abs(d) < 1e-12 or higher_better is None:
            cls = "delta-zero"
        else:
            cls = "delta-good" if (d > 0) == higher_better else "delta-bad"
        out[key] = {"delta": d, "base": b, "class": cls, "raw": repr(d)}
    return out


# -- figures ---------------------------------------------------------------------------------


def _plotly_div(fig, div_id: str, height: str = "460px") -> Markup:
    """A plotly figure as a ``<div>`` and its call (plotly.js itself goes in once, apart)."""
    html = fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        div_id=div_id,
        default_height=height,
        default_width="100%",
        config={"displaylogo": False, "responsive": True},
    )
    # plotly escapes '<' and '/' in its JSON, so the figure's data cannot close the script
    return Markup(html)


def _bins_of(source: dict[str, Any], path: Path, name: str) -> list[dict[str, Any]]:
    bins = source.get("bins") if isinstance(source, dict) else None
    if not isinstance(bins, list):
        raise ReportInputError(f"{path}: sources.{name}.bins: expected a list")
    out = []
    for k, b in enumerate(bins):
        if not isinstance(b, dict) or _finite(b.get("distance_m")) is None:
            raise ReportInputError(f"{path}: sources.{name}.bins[{k}]: needs 'distance_m'")
        for key in _SENSOR_STYLE:
            if key in b and not isinstance(b[key], dict):
                raise ReportInputError(
                    f"{path}: sources.{name}.bins[{k}].{key}: expected an object"
                )
        out.append(b)
    return sorted(out, key=lambda b: b["distance_m"])


def _stat(b: dict[str, Any], key: str, what: str) -> float | None:
    return _finite((b.get(key) or {}).get(what))


def _sensor_series(bins: list[dict[str, Any]]):
    """``(key, style, {stat: values per bin})`` of each sensor the bins hold any mean of."""
    for key, style in _SENSOR_STYLE.items():
        s = {stat: [_stat(b, key, stat) for b in bins] for stat in ("mean", "std", "p25", "p75")}
        if any(m is not None for m in s["mean"]):
            yield key, style, s


def _error_vs_distance_png(sources: dict[str, list[dict[str, Any]]]) -> bytes:
    from hetnav.report.plotting import plt

    names = list(sources)
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 4), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names, strict=True):
        bins = sources[name]
        d = [b["distance_m"] for b in bins]
        nan = float("nan")
        for _key, (colour, label, fmt, _dash, _symbol), s in _sensor_series(bins):
            mean = [nan if m is None else m for m in s["mean"]]
            ax.plot(d, mean, fmt, color=colour, label=label, markerfacecolor="none")
            ax.fill_between(
                d,
                [nan if v is None else v for v in s["p25"]],
                [nan if v is None else v for v in s["p75"]],
                color=colour,
                alpha=0.18,
                lw=0,
            )
        ax.set_xlabel("distance to the obstacle [m]")
        # camera errors of decimetres and fused ones of millimetres: a log axis shows both
        ax.set_yscale("log")
        ax.set_title(f"depth: {name.replace('_', ' ')}", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("range error [m] (mean, band: 25th-75th percentile)")
    axes[0, -1].legend(fontsize=8)
    return _figure_png(fig)


def _error_vs_distance_plotly(sources: dict[str, list[dict[str, Any]]]) -> Markup:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    names = list(sources)
    fig = make_subplots(
        rows=1,
        cols=len(names),
        shared_yaxes=True,
        subplot_titles=[f"depth: {n.replace('_', ' ')}" for n in names],
    )
    for col, name in enumerate(names, 1):
        bins = sources[name]
        d = [b["distance_m"] for b in bins]
        for key, (colour, label, _fmt, dash, symbol), s in _sensor_series(bins):
            mean, std, lo, hi = s["mean"], s["std"], s["p25"], s["p75"]
            group = f"{name}-{key}"
            fig.add_trace(
                go.Scatter(
                    x=d + d[::-1],
                    y=hi + lo[::-1],
                    fill="toself",
                    fillcolor=colour,
                    opacity=0.18,
                    line={"width": 0},
                    hoverinfo="skip",
                    legendgroup=group,
                    showlegend=False,
                    name=f"{label} 25th-75th pct",
                ),
                row=1,
                col=col,
            )
            fig.add_trace(
                go.Scatter(
                    x=d,
                    y=mean,
                    mode="lines+markers",
                    line={"color": colour, "dash": dash},
                    marker={"symbol": symbol, "size": 8},
                    name=label,
                    legendgroup=group,
                    showlegend=col == 1,
                    customdata=[[s, b.get("n")] for s, b in zip(std, bins, strict=True)],
                    hovertemplate=(
                        f"{label}<br>%{{x}} m: mean %{{y:.3f}} m, std %{{customdata[0]:.3f}} m"
                        "<br>n = %{customdata[1]}<extra></extra>"
                    ),
                ),
                row=1,
                col=col,
            )
        fig.update_xaxes(title_text="distance to the obstacle [m]", row=1, col=col)
    fig.update_yaxes(title_text="range error [m]", row=1, col=1)
    fig.update_yaxes(type="log")  # camera errors of decimetres, fused ones of millimetres
    fig.update_layout(template="plotly_white", margin={"l": 60, "r": 20, "t": 50, "b": 50})
    return _plotly_div(fig, "plot-error-vs-distance", "420px")


def _check_cloud(c: Any, path: Path, k: int) -> dict[str, Any]:
    where = f"{path}: clouds[{k}]"
    if not isinstance(c, dict):
        raise ReportInputError(f"{where}: expected an object")
    for key in ("source", "kind"):
        if not isinstance(c.get(key), str):
            raise ReportInputError(f"{where}: needs a {key!r} string")
    if _finite(c.get("distance_m")) is None:
        raise ReportInputError(f"{where}: needs 'distance_m'")
    for key in ("fused", "gt"):
        pts = c.get(key)
        if not isinstance(pts, list) or not all(
            isinstance(p, list) and len(p) == 3 and all(_finite(v) is not None for v in p)
            for p in pts
        ):
            raise ReportInputError(f"{where}.{key}: expected a list of [x, y, z] points")
    return c


def _clouds_png(clouds: list[dict[str, Any]], kind: str, source: str) -> bytes:
    import numpy as np

    from hetnav.report.plotting import plt

    chosen = sorted(clouds, key=lambda c: c["distance_m"])
    fig, axes = plt.subplots(
        1, len(chosen), figsize=(2.3 * len(chosen) + 0.5, 4), squeeze=False, sharey=True
    )
    for ax, c in zip(axes[0], chosen, strict=True):
        g = np.asarray(c["gt"], dtype=np.float64).reshape(-1, 3)
        f = np.asarray(c["fused"], dtype=np.float64).reshape(-1, 3)
        ref = float(np.hypot(g[:, 0], g[:, 1]).min()) if len(g) else 0.0
        # side view: range from the robot against height
        if len(g):
            ax.scatter(np.hypot(g[:, 0], g[:, 1]) - ref, g[:, 2], s=2, c="#2e8b57", label="GT")
        if len(f):
            r = np.hypot(f[:, 0], f[:, 1]) - ref
            ax.scatter(r, f[:, 2], s=2, c="#1f5fa8", alpha=0.6, label="fused")
        ax.set_title(f"{c['distance_m']:g} m", fontsize=9)
        ax.set_xlabel("range - GT nearest [m]", fontsize=7)
    axes[0, 0].set_ylabel("height [m]")
    axes[0, 0].legend(fontsize=7, markerscale=3)
    fig.suptitle(
        f"{kind}: fused (blue) vs ground-truth (green) clouds, depth {source.replace('_', ' ')}",
        fontsize=10,
    )
    return _figure_png(fig)


def _clouds_plotly(clouds: list[dict[str, Any]], kind: str, source: str, div_id: str) -> Markup:
    import plotly.graph_objects as go

    fig = go.Figure()
    for c in sorted(clouds, key=lambda c: c["distance_m"]):
        group = f"{c['distance_m']:g} m"
        for key, colour, label in (
            ("gt", "#2e8b57", "ground truth"),
            ("fused", "#1f5fa8", "fused"),
        ):
            pts = c[key]
            if not pts:
                continue
            fig.add_trace(
                go.Scatter3d(
                    x=[round(p[0], 3) for p in pts],
                    y=[round(p[1], 3) for p in pts],
                    z=[round(p[2], 3) for p in pts],
                    mode="markers",
                    marker={"size": 2, "color": colour, "opacity": 0.7},
                    name=f"{group}: {label}",
                    legendgroup=group,
                )
            )
    fig.update_layout(
        template="plotly_white",
        title={"text": f"{kind}, depth {source.replace('_', ' ')}", "font": {"size": 13}},
        scene={
            "xaxis_title": "x [m]",
            "yaxis_title": "y [m]",
            "zaxis_title": "z [m]",
            "aspectmode": "data",
        },
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
    )
    return _plotly_div(fig, div_id, "520px")


def _fusion_section(suite_dir: Path) -> dict[str, Any] | None:
    path = suite_dir / "fusion" / "fusion_eval.json"
    if not path.exists():
        return None
    data = _load_json(path, "fusion evaluation")
    if not isinstance(data, dict):
        raise ReportInputError(f"{path}: expected a JSON object")
    raw_sources = data.get("sources", {})
    if not isinstance(raw_sources, dict):
        raise ReportInputError(f"{path}: 'sources' must be an object")
    names = [s for s in _SOURCE_ORDER if s in raw_sources] + sorted(
        s for s in raw_sources if s not in _SOURCE_ORDER
    )
    sources = {n: _bins_of(raw_sources[n], path, n) for n in names}
    sources = {n: b for n, b in sources.items() if b}
    raw_clouds = data.get("clouds", [])
    if not isinstance(raw_clouds, list):
        raise ReportInputError(f"{path}: 'clouds' must be a list")
    clouds = [_check_cloud(c, path, k) for k, c in enumerate(raw_clouds)]

    out: dict[str, Any] = {"file": "fusion/fusion_eval.json", "error": None, "clouds": []}
    if sources:
        png = _read_png(suite_dir / "fusion" / "error_vs_distance.png")
        table = [
            {
                "source": name.replace("_", " "),
                "distance_m": b["distance_m"],
                "n": b.get("n"),
                "cells": [(_stat(b, key, "mean"), _stat(b, key, "std")) for key in _SENSOR_STYLE],
            }
            for name, bins in sources.items()
            for b in bins
        ]
        out["error"] = {
            "png": _data_uri(png or _error_vs_distance_png(sources)),
            "from_suite": png is not None,
            "plot": _error_vs_distance_plotly(sources),
            "table": table,
            "columns": [style[1] for style in _SENSOR_STYLE.values()],
        }
    pairs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for c in clouds:
        pairs.setdefault((c["kind"], c["source"]), []).append(c)
    order = {s: k for k, s in enumerate(_SOURCE_ORDER)}
    for k, ((kind, source), group) in enumerate(
        sorted(pairs.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][1]))
    ):
        try:  # the kind names a picture: it must not lead out of the folder
            cloud_png = resolve_inside(f"clouds_{kind}.png", suite_dir / "fusion")
        except PathEscape as exc:
            raise ReportInputError(f"{path}: clouds: kind {exc}") from None
        png = _read_png(cloud_png)
        first_of_kind = all(entry["kind"] != kind for entry in out["clouds"])
        use_suite_png = png is not None and first_of_kind
        out["clouds"].append(
            {
                "kind": kind,
                "source": source.replace("_", " "),
                "distances": ", ".join(f"{c['distance_m']:g}" for c in group),
                "png": _data_uri(png if use_suite_png else _clouds_png(group, kind, source)),
                "from_suite": use_suite_png,
                "plot": _clouds_plotly(group, kind, source, f"plot-clouds-{k}"),
            }
        )
    return out


def _heights_png(rows: list[dict[str, Any]]) -> bytes:
    from hetnav.report.plotting import plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    series: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        series.setdefault((str(r.get("config")), str(r.get("kind"))), []).append(r)
    for (cfg, kind), pts in sorted(series.items()):
        pts = sorted(pts, key=lambda r: r["z_mid"])
        z = [r["z_mid"] for r in pts]
        for ax, key in zip(axes, ("detection", "collision"), strict=True):
            nan = float("nan")
            rate = [_finite(r.get(f"{key}_rate")) for r in pts]
            lo = [_finite(r.get(f"{key}_lo")) for r in pts]
            hi = [_finite(r.get(f"{key}_hi")) for r in pts]
            (line,) = ax.plot(
                z, [nan if v is None else v for v in rate], "o-", label=f"{cfg} / {kind}"
            )
            ax.fill_between(
                z,
                [nan if v is None else v for v in lo],
                [nan if v is None else v for v in hi],
                color=line.get_color(),
                alpha=0.15,
                lw=0,
            )
    for ax, title in zip(axes, ("detection rate", "collision rate"), strict=True):
        ax.set_xlabel("obstacle height bin centre [m]")
        ax.set_ylabel(title + " (band: Wilson 95 %)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _figure_png(fig)


def _heights_section(suite_dir: Path) -> dict[str, Any] | None:
    path = suite_dir / "heights_bins.json"
    png = _read_png(suite_dir / "heights.png")
    if not path.exists():
        if png is None:
            return None
        return {"png": _data_uri(png), "from_suite": True, "rows": []}
    data = _load_json(path, "height-stress table")
    if not isinstance(data, list):
        raise ReportInputError(f"{path}: expected a list of rows")
    rows = []
    for k, r in enumerate(data):
        if not isinstance(r, dict):
            raise ReportInputError(f"{path}: row {k}: expected an object")
        lo, hi = _finite(r.get("z_lo_m")), _finite(r.get("z_hi_m"))
        if lo is None or hi is None:
            raise ReportInputError(f"{path}: row {k}: needs numeric 'z_lo_m' and 'z_hi_m'")
        rows.append({**{k: r.get(k) for k in _HEIGHT_KEYS}, "z_mid": (lo + hi) / 2})
    rows.sort(key=lambda r: (str(r.get("config")), str(r.get("kind")), r["z_mid"]))
    if png is None and not rows:
        return {"png": None, "from_suite": False, "rows": []}
    return {
        "png": _data_uri(png or _heights_png(rows)),
        "from_suite": png is not None,
        "rows": rows,
    }


# -- the model cards -------------------------------------------------------------------------


def _inline_md(text: str) -> Markup:
    """Escape ``text``, then turn markdown's ``**bold**`` and ```code``` into tags."""
    s = str(escape(text))
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    s = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)
    return Markup(s)


def _md_blocks(text: str) -> list[dict[str, Any]]:
    """A markdown fragment as paragraphs, sub-headings, bullet lists, pipe tables and indented
    code."""
    blocks: list[dict[str, Any]] = []
    para: list[str] = []
    items: list[str] = []
    table: list[str] = []

    def flush() -> None:
        if para:
            blocks.append({"kind": "p", "html": _inline_md(" ".join(para))})
            para.clear()
        if items:
            blocks.append({"kind": "ul", "items": [_inline_md(i) for i in items]})
            items.clear()
        if table:
            cells = [[c.strip() for c in row.strip().strip("|").split("|")] for row in table]
            sep = cells[1] if len(cells) > 1 else []
            has_sep = bool(sep) and all(re.fullmatch(r":?-+:?", c) for c in sep)
            align = ["right" if c.endswith(":") else "left" for c in sep] if has_sep else []
            body = cells[2:] if has_sep else cells[1:]
            blocks.append(
                {
                    "kind": "table",
                    "header": [_inline_md(c) for c in cells[0]],
                    "rows": [[_inline_md(c) for c in row] for row in body],
                    "align": align,
                }
            )
            table.clear()

    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("|"):
            if not table:
                flush()
            table.append(stripped)
        elif line.startswith("    ") and stripped and not items:
            flush()
            blocks.append({"kind": "pre", "text": stripped})
        elif not stripped:
            flush()
        elif re.match(r"#{3,6} ", stripped):  # a sub-heading inside the section
            flush()
            blocks.append({"kind": "h", "html": _inline_md(stripped.lstrip("#").strip())})
        elif stripped[:2] in ("- ", "* "):
            if not items:
                flush()
            items.append(stripped[2:])
        elif items and line.startswith("  "):
            items[-1] += " " + stripped  # a list item's continuation line
        else:
            if table or items:
                flush()
            para.append(stripped)
    flush()
    return blocks


def _model_card(name: str, label: str) -> dict[str, Any]:
    path = ASSETS / name / "MODEL_CARD.md"
    card: dict[str, Any] = {"label": label, "file": f"hetnav/assets/{name}/MODEL_CARD.md"}
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {**card, "title": None, "heading": None, "blocks": []}
    title = _inline_md(
        next((ln[2:].strip() for ln in text.splitlines() if ln.startswith("# ")), label)
    )
    m = re.search(r"^## (Metrics[^\n]*)\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    if not m:
        return {**card, "title": title, "heading": None, "blocks": []}
    heading = _inline_md(m.group(1).strip())
    return {**card, "title": title, "heading": heading, "blocks": _md_blocks(m.group(2))}


# -- episodes --------------------------------------------------------------------------------


@dataclass
class _Episode:
    id: str
    result: Result
    config: str
    world: str
    log_path: Path | None = None
    page: Path | None = None
    png: bytes | None = None


def _load_log(path: Path, result: Result, results_path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ReportInputError(
            f"{path}: episode log is missing (named by {results_path}: line {result.line})"
        )
    log = _load_json(path, "episode log")
    if not isinstance(log, dict):
        raise ReportInputError(f"{path}: an episode log must be a JSON object")
    return log


def _episode_png(log: dict[str, Any], log_path: Path) -> bytes:
    """The episode's picture, drawn once and cached beside its log (redrawn when the log is
    newer than the picture)."""
    from hetnav.report.episodeplot import plot_episode

    png = log_path.with_suffix(".png")
    try:
        if png.exists() and png.stat().st_mtime >= log_path.stat().st_mtime:
            data = png.read_bytes()
            if data.startswith(b"\x89PNG"):
                return data
    except OSError:
        pass
    try:
        plot_episode(log, png)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ReportInputError(
            f"{log_path}: cannot draw the episode: bad or missing field ({exc})"
        ) from None
    return png.read_bytes()


def _polyline_length(points: list[Any]) -> float | None:
    try:
        pts = [(float(p[0]), float(p[1])) for p in points]
    except (TypeError, ValueError, IndexError):
        return None
    if len(pts) < 2:
        return None
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))


def _episode_context(ep: _Episode, log: dict[str, Any]) -> dict[str, Any]:
    row = ep.result.row
    merged = {**log, **{k: v for k, v in row.items() if k not in log}}
    scalars = [(label, merged.get(key)) for key, label in _EPISODE_SCALARS if key in merged]
    scalars.insert(0, ("attempt", row.get("attempt")))
    plans = []
    for k, p in enumerate(log.get("plans", []) or []):
        if not isinstance(p, dict):
            continue
        pts = p.get("points") or []
        plans.append(
            {
                "n": k,
                "t": _finite(p.get("t")),
                "reason": str(p.get("reason", "")),
                "planner": str(p.get("planner", "")),
                "points": len(pts),
                "length_m": _polyline_length(pts),
            }
        )
    obstacles = [
        {k: o.get(k) for k in _OBSTACLE_KEYS}
        for o in (log.get("obstacles") or row.get("obstacles") or [])
        if isinstance(o, dict)
    ]
    tracks = []
    for t in log.get("tracks", []) or []:
        if not isinstance(t, dict):
            continue
        sensors = [s for s in ("lidar", "camera") if t.get(s)]
        xy = t.get("xy") or []
        tracks.append(
            {
                "key": str(t.get("key", "")),
                "xy": ", ".join(f"{v:.2f}" for v in xy if _finite(v) is not None),
                "sensors": " + ".join(sensors) or "-",
                "hits": t.get("hits"),
                "sigma_m": _finite(t.get("sigma_m")),
                "obstacle": t.get("obstacle"),
                "distance_m": _finite(t.get("distance_to_obstacle_m")),
            }
        )
    settings = log.get("settings") if isinstance(log.get("settings"), dict) else {}
    map_info = log.get("map") if isinstance(log.get("map"), dict) else {}
    return {
        "id": ep.id,
        "row": row,
        "outcome": str(merged.get("outcome")),
        "success": bool(merged.get("success")),
        "cause": merged.get("cause"),
        "cause_detail": str(merged.get("cause_detail") or ""),
        "variant": row.get("variant") or {},
        "scalars": scalars,
        "stand_ins": [str(s) for s in merged.get("stand_ins") or []],
        "notes": [str(s) for s in log.get("notes") or []],
        "plans": plans,
        "obstacles": obstacles,
        "tracks": tracks,
        "settings": sorted(settings.items()),
        "map_info": sorted(map_info.items()),
        "png": _data_uri(ep.png) if ep.png else None,
    }


# -- the whole report ------------------------------------------------------------------------


def _environment() -> Environment:
    env = Environment(
        loader=FileSystemLoader(str(TEMPLATES)),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )

    def num(v: Any, digits: int = 3) -> str:
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, int):
            return str(v)
        f = _finite(v)
        return "\u2014" if f is None else f"{f:.{digits}f}"

    def pct(v: Any, digits: int = 1) -> str:
        f = _finite(v)
        return "\u2014" if f is None else f"{100 * f:.{digits}f} %"

    def signed(v: Any, digits: int = 3) -> str:
        f = _finite(v)
        return "\u2014" if f is None else f"{f:+.{digits}f}"

    def plain(v: Any) -> str:
        if v is None:
            return "\u2014"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, dict | list | tuple):
            return json.dumps(v, sort_keys=True)
        if isinstance(v, float):
            return num(v, 4)
        return str(v)

    env.filters.update(num=num, pct=pct, signed=signed, plain=plain)
    return env


def _order_ids(suite: dict[str, Any], results: dict[str, Result]) -> list[str]:
    planned = [e["id"] for e in suite.get("episodes", [])]
    known = set(planned)
    extra = [i for i in results if i not in known]
    extra.sort(key=lambda i: _finite(results[i].row.get("index")) or math.inf)
    return [i for i in planned if i in results] + extra


def write_report(
    suite_dir: str | Path,
    *,
    baseline: str | Path | None = None,
    out: str | Path | None = None,
) -> Path:
    """Write the HTML report of a suite's output folder and its episode pages (module
    docstring); returns the summary page's path (``suite_dir/index.html`` unless ``out``)."""
    root = Path(suite_dir)
    if not root.is_dir():
        raise UsageError(f"{root}: no such suite folder")
    index = Path(out) if out is not None else root / "index.html"
    if index.exists() and index.is_dir():
        raise UsageError(f"{index}: is a folder; --out names the HTML file to write")

    suite = _load_suite(root)
    results_path = root / "results.jsonl"
    results, notes = read_results(results_path)
    bpath = _baseline_path(baseline, suite, root)
    base = load_baseline(bpath) if bpath is not None else None
    planned_config = {
        e["id"]: e.get("config") for e in suite.get("episodes", []) if isinstance(e, dict)
    }

    # the episodes, in the suite's order
    episodes: list[_Episode] = []
    errored: list[dict[str, Any]] = []
    for rid in _order_ids(suite, results):
        res = results[rid]
        cfg = str(res.row.get("config") or planned_config.get(rid) or "?")
        if not res.ok:
            errored.append(
                {
                    "id": rid,
                    "config": cfg,
                    "attempt": res.row.get("attempt"),
                    "error": str(res.row.get("error") or "(no message)"),
                    "line": res.line,
                }
            )
            continue
        episodes.append(_Episode(rid, res, cfg, str(res.row.get("world"))))
    missing = [e["id"] for e in suite.get("episodes", []) if e["id"] not in results]
    if missing:
        notes.append(
            f"{len(missing)} of {len(suite.get('episodes', []))} planned episodes have no result "
            f"yet (first: {missing[0]})"
        )

    # which episodes get their map on the summary page
    configs = list(suite.get("configs", []))
    for c in [e.config for e in episodes] + [e["config"] for e in errored]:
        if c not in configs:
            configs.append(c)
    rep_config = (
        REPRESENTATIVE_CONFIG
        if any(e.config == REPRESENTATIVE_CONFIG for e in episodes)
        else next((c for c in configs if any(e.config == c for e in episodes)), None)
    )
    shown: dict[str, str] = {}  # id -> why it is shown
    for e in episodes:
        if e.config == rep_config and f"world:{e.world}" not in shown.values():
            shown[e.id] = f"world:{e.world}"
    failures = [e for e in episodes if not e.result.row["success"]]
    for e in failures[:MAX_FAILURE_MAPS]:
        shown.setdefault(e.id, "failure")

    # every input is read and checked before anything is written: a bad one leaves the
    # report that is there as it was
    fusion = _fusion_section(root)
    heights = _heights_section(root)
    for e in episodes:
        e.log_path = root / e.result.row["log"]
        _load_log(e.log_path, e.result, results_path)

    env = _environment()
    page_tpl = env.get_template("episode.html")
    index_dir = index.parent
    pages_dir = root / "episodes"
    for e in episodes:
        assert e.log_path is not None
        log = _load_log(e.log_path, e.result, results_path)
        e.png = _episode_png(log, e.log_path)
        e.page = pages_dir / f"{Path(e.result.row['log']).stem}.html"
        ctx = _episode_context(e, log)
        html = page_tpl.render(
            title=f"{e.id}: {ctx['outcome']}",
            version=__version__,
            ep=ctx,
            back=_href(index, e.page.parent),
            log_href=_href(e.log_path, e.page.parent),
            suite_name=str(suite.get("name") or root.name),
        )
        atomic_write(e.page, html)
        if e.id not in shown:
            e.png = None  # keep only the pictures the summary shows

    by_config = {c: [e.result.row for e in episodes if e.config == c] for c in configs}
    errors_by_config = Counter(e["config"] for e in errored)
    summary = []
    for c in configs:
        s = summarize(by_config[c], errors_by_config[c])
        bcfg = base["configs"].get(c) if base else None
        summary.append(
            {
                "config": c,
                "s": s,
                "delta": _deltas(s, bcfg),
                "in_baseline": bcfg is not None,
            }
        )
    needs_plotly = bool(fusion and (fusion["error"] or fusion["clouds"]))
    plotly_js = None
    if needs_plotly:
        from plotly.offline import get_plotlyjs

        plotly_js = Markup(get_plotlyjs())

    def link(e: _Episode) -> str:
        assert e.page is not None
        return _href(e.page, index_dir)

    maps = [
        {
            "id": e.id,
            "href": link(e),
            "why": (
                f"first {rep_config} episode in {e.world}"
                if shown[e.id].startswith("world:")
                else "failure"
            ),
            "outcome": e.result.row["outcome"],
            "cause": e.result.row.get("cause"),
            "png": _data_uri(e.png) if e.png else None,
        }
        for e in episodes
        if e.id in shown
    ]
    html = env.get_template("index.html").render(
        title=f"hetnav suite report: {suite.get('name') or root.name}",
        version=__version__,
        suite={
            "name": str(suite.get("name") or root.name),
            "description": str(suite.get("description", "") or ""),
            "source": str(suite.get("source", "") or ""),
            "worlds": [str(w) for w in suite.get("worlds", [])],
            "planned": len(suite.get("episodes", [])),
        },
        notes=notes,
        baseline=(
            {"name": base["name"], "path": str(bpath), "configs": sorted(base["configs"])}
            if base
            else None
        ),
        metrics=[k for k, _ in BASELINE_METRICS],
        summary=summary,
        failures=[
            {
                "id": e.id,
                "href": link(e),
                "world": e.world,
                "seed": e.result.row.get("seed"),
                "config": e.config,
                "outcome": e.result.row["outcome"],
                "cause": e.result.row.get("cause"),
                "cause_detail": str(e.result.row.get("cause_detail") or ""),
            }
            for e in failures
        ],
        errored=errored,
        episodes=[
            {
                "id": e.id,
                "href": link(e),
                "config": e.config,
                "world": e.world,
                "seed": e.result.row.get("seed"),
                "variant": e.result.row.get("variant") or {},
                "outcome": e.result.row["outcome"],
                "success": bool(e.result.row["success"]),
                "spl": e.result.row.get("spl"),
                "time_s": e.result.row.get("time_s"),
                "min_clearance_m": e.result.row.get("min_clearance_m"),
                "replans": e.result.row.get("replans"),
                "detected": e.result.row.get("detected"),
                "new_obstacles": e.result.row.get("new_obstacles"),
            }
            for e in episodes
        ],
        fusion=fusion,
        plotly_js=plotly_js,
        maps=maps,
        maps_config=rep_config,
        max_failure_maps=MAX_FAILURE_MAPS,
        n_failures=len(failures),
        heights=heights,
        cards=[_model_card("seg", "segmentation"), _model_card("depth", "depth")],
    )
    atomic_write(index, html)
    return index
