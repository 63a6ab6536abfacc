"""Security (issue 12): weights and YAML never run code, files stay inside their folders, the
HTML report escapes every string a user supplies, and nothing opens a network connection.

* every ``torch.load`` in hetnav passes ``weights_only=True``, and the real loaders refuse a
  weights file whose pickle would run code (the code never runs);
* YAML is read with ``yaml.safe_load`` only, and a map YAML with a ``!!python/...`` tag is a
  :class:`MapFormatError` (the code never runs);
* a map YAML's ``image``, a suite's world files, ``from-map`` maps and ``baseline``, a
  ``results.jsonl`` line's ``log`` and a fusion cloud's picture cannot name a file outside
  their folder (``..``, an absolute path, a symlink pointing out); a world file names no file
  at all;
* the report escapes world, configuration and suite names, error messages and log notes;
* a LiDAR-only episode and CLI commands run with every socket call raising.
"""

from __future__ import annotations

import ast
import copy
import functools
import json
import os
import socket
from pathlib import Path

import pytest

from hetnav.errors import ConfigError, MapFormatError, ModelError, SpecError

HETNAV = Path(__file__).resolve().parents[2] / "hetnav"
SOURCES = sorted(HETNAV.rglob("*.py"))


@functools.cache
def _trees() -> tuple[tuple[Path, ast.AST], ...]:
    return tuple((p, ast.parse(p.read_text(encoding="utf-8"))) for p in SOURCES)


def _calls(attr: str, owner: str) -> list[tuple[Path, ast.Call]]:
    """Every call ``owner.attr(...)`` in hetnav's sources."""
    out = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            f = node.func if isinstance(node, ast.Call) else None
            if (
                isinstance(f, ast.Attribute)
                and f.attr == attr
                and isinstance(f.value, ast.Name)
                and f.value.id == owner
            ):
                out.append((path, node))
    return out


# -- weights: torch.load(weights_only=True) ---------------------------------------------------
def test_every_torch_load_passes_weights_only_true():
    calls = _calls("load", "torch")
    assert len(calls) >= 2  # model_io.load_blob and the training checkpoints
    for path, call in calls:
        kw = {k.arg: k.value for k in call.keywords}
        ok = isinstance(kw.get("weights_only"), ast.Constant) and kw["weights_only"].value is True
        assert ok, (
            f"{path.relative_to(HETNAV.parent)}:{call.lineno}: torch.load without weights_only=True"
        )


def test_no_pickle_loading_anywhere():
    for path in SOURCES:
        text = path.read_text(encoding="utf-8")
        for bad in (
            "import pickle",
            "pickle.load",
            "allow_pickle=True",
            "dill.",
            "torch.jit.load",
            "marshal.load",
            "torch.serialization.load",
            "from torch import load",
            "weights_only=False",
        ):
            assert bad not in text, f"{path.relative_to(HETNAV.parent)}: {bad}"


class _Payload:
    """Unpickling this runs ``exec`` (a real loader must refuse it before it can)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').close()",))


class _ShellPayload(_Payload):
    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _loaders():
    from hetnav.perception import depth, model_io, segmentation

    return [
        ("seg", segmentation.Segmenter.load, model_io.FORMAT, model_io.FORMAT_VERSION),
        ("depth", depth.DepthModel.load, depth.FORMAT, depth.FORMAT_VERSION),
    ]


@pytest.mark.parametrize("payload", [_Payload, _ShellPayload])
@pytest.mark.parametrize("which", ["seg", "depth"])
def test_a_weights_file_with_a_pickle_payload_is_refused_and_never_runs(tmp_path, which, payload):
    import torch

    name, load, fmt, version = next(x for x in _loaders() if x[0] == which)
    marker = tmp_path / "ran"
    weights = tmp_path / f"{name}.pt"
    blob = {"format": fmt, "version": version, "model_config": payload(marker)}
    torch.save(blob, weights)
    with pytest.raises(ModelError, match="corrupt or unreadable weights file") as err:
        load(weights)
    assert str(weights) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists(), "the payload ran"
    # the payload is real: an unsafe load would have run it
    torch.load(weights, weights_only=False)
    assert marker.exists()


# -- YAML: safe_load only ---------------------------------------------------------------------
def test_yaml_is_read_with_safe_load_only():
    for path in SOURCES:
        text = path.read_text(encoding="utf-8")
        for bad in (
            "yaml.load(",
            "yaml.unsafe_load",
            "yaml.Loader",
            "yaml.UnsafeLoader",
            "yaml.FullLoader",
            "full_load",
            "yaml.load_all",
            "yaml.unsafe_load_all",
        ):
            assert bad not in text, f"{path.relative_to(HETNAV.parent)}: {bad}"
    assert _calls("safe_load", "yaml"), "the map reader uses yaml.safe_load"


@pytest.mark.parametrize(
    "tag",
    [
        '!!python/object/apply:os.system ["touch {m}"]',
        "!!python/object/apply:builtins.exec [\"open('{m}', 'w').close()\"]",
        '!!python/object/new:subprocess.Popen [["touch", "{m}"]]',
        "!!python/name:os.system",
    ],
)
def test_a_map_yaml_with_a_python_tag_is_refused_and_never_runs(tmp_path, tag):
    from hetnav.mapping.mapio import read_map

    marker = tmp_path / "ran"
    y = tmp_path / "evil.yaml"
    y.write_text(
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: {tag.format(m=marker)}\n"
    )
    with pytest.raises(MapFormatError, match="invalid YAML at line 7") as err:
        read_map(y)
    assert str(y) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()


# -- files stay inside their folders ----------------------------------------------------------
@pytest.fixture
def map_tree(tmp_path):
    """``outside/o.pgm``, and ``maps/`` with a valid map whose image can be redirected."""
    import numpy as np

    from hetnav.mapping.mapio import write_map, write_pgm
    from hetnav.types import OccupancyGrid, Pose2D

    (tmp_path / "outside").mkdir()
    write_pgm(tmp_path / "outside" / "o.pgm", np.full((4, 4), 254, np.uint8))
    write_map(
        OccupancyGrid(np.zeros((4, 4), np.float32), 0.1, Pose2D(0, 0)), tmp_path / "maps" / "m.yaml"
    )
    return tmp_path


def _map_yaml(folder: Path, image: str) -> Path:
    y = folder / "maps" / "m.yaml"
    text = y.read_text()
    y.write_text(
        "\n".join(f"image: {image}" if ln.startswith("image:") else ln for ln in text.splitlines())
        + "\n"
    )
    return y


@pytest.mark.parametrize(
    "image",
    [
        "../outside/o.pgm",
        "{root}/outside/o.pgm",
        "link.pgm",
        "linkdir/o.pgm",
        "sub/../../outside/o.pgm",
    ],
)
def test_a_map_image_outside_the_yaml_folder_is_refused(map_tree, image):
    from hetnav.mapping.mapio import read_map

    (map_tree / "maps" / "link.pgm").symlink_to(map_tree / "outside" / "o.pgm")
    (map_tree / "maps" / "linkdir").symlink_to(map_tree / "outside")
    y = _map_yaml(map_tree, image.format(root=map_tree))
    with pytest.raises(MapFormatError, match="'image'") as err:
        read_map(y)
    msg = str(err.value)
    assert str(y) in msg and "\n" not in msg
    assert "outside" in msg or "absolute" in msg


def test_a_map_image_inside_the_folder_still_reads(map_tree):
    from hetnav.mapping.mapio import read_map

    sub = map_tree / "maps" / "sub"
    sub.mkdir()
    (sub / "m.pgm").write_bytes((map_tree / "maps" / "m.pgm").read_bytes())
    (map_tree / "maps" / "inner-link.pgm").symlink_to(sub / "m.pgm")
    for image in ("sub/m.pgm", "./m.pgm", "sub/../m.pgm", "inner-link.pgm"):
        grid, _ = read_map(_map_yaml(map_tree, image))
        assert grid.log_odds.shape == (4, 4)


@pytest.fixture
def suite_tree(tmp_path):
    """``suites/`` (where the suite file goes) and ``outside/`` with a world and a baseline."""
    world = Path(__file__).resolve().parents[2] / "worlds" / "corridor-3.json"
    (tmp_path / "suites").mkdir()
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "w.json").write_bytes(world.read_bytes())
    (tmp_path / "outside" / "b.json").write_text('{"name": "b", "configs": {}}')
    (tmp_path / "suites" / "link.json").symlink_to(tmp_path / "outside" / "w.json")
    return tmp_path


def _suite(tree: Path, body: str) -> Path:
    p = tree / "suites" / "s.toml"
    p.write_text('configs = ["lidar"]\n' + body.format(root=tree))
    return p


@pytest.mark.parametrize(
    "body, key",
    [
        ('[[worlds]]\nfile = "../outside/w.json"\n', "worlds[0].file"),
        ('[[worlds]]\nfile = "{root}/outside/w.json"\n', "worlds[0].file"),
        ('[[worlds]]\nfile = "link.json"\n', "worlds[0].file"),
        ('[[worlds]]\nfile = "../../../../../../etc/passwd"\n', "worlds[0].file"),
        ('[[worlds]]\nfile = "/etc/passwd"\n', "worlds[0].file"),
        ('baseline = "../outside/b.json"\n[[worlds]]\nfile = "corridor-3.json"\n', "baseline"),
        ('baseline = "{root}/outside/b.json"\n[[worlds]]\nfile = "corridor-3.json"\n', "baseline"),
        (
            '[[worlds]]\ngenerator = "from-map"\nparams = {{ map = "../outside/m.yaml" }}\n',
            "worlds[0].params.map",
        ),
        (
            '[[worlds]]\ngenerator = "from-map"\nparams = {{ map = "/etc/passwd" }}\n',
            "worlds[0].params.map",
        ),
    ],
)
def test_a_suite_cannot_name_files_outside_its_folder(suite_tree, body, key):
    from hetnav.suite.spec import load_suite

    p = _suite(suite_tree, body)
    with pytest.raises(ConfigError) as err:
        load_suite(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: {key}: ") and "\n" not in msg
    assert "outside" in msg or "absolute" in msg


def test_a_suite_finds_its_own_files(suite_tree):
    from hetnav.suite.spec import load_suite

    d = suite_tree / "suites"
    (d / "w.json").write_bytes((suite_tree / "outside" / "w.json").read_bytes())
    (d / "b.json").write_text('{"name": "b", "configs": {}}')
    s = load_suite(_suite(suite_tree, 'baseline = "b.json"\n[[worlds]]\nfile = "./w.json"\n'))
    assert s.worlds[0].file == str(d / "w.json") and s.baseline == str(d / "b.json")
    # the repository's worlds/ as before
    s = load_suite(_suite(suite_tree, '[[worlds]]\nfile = "corridor-3.json"\n'))
    assert s.worlds[0].name == "corridor-3"


def test_a_from_map_suite_reads_the_map_beside_the_suite_not_beside_the_cwd(
    suite_tree, monkeypatch
):
    from hetnav.suite.spec import load_suite

    monkeypatch.chdir(suite_tree / "outside")
    p = _suite(suite_tree, '[[worlds]]\ngenerator = "from-map"\nparams = {{ map = "m.yaml" }}\n')
    with pytest.raises(ConfigError, match="worlds.0..params") as err:
        load_suite(p)
    assert str(suite_tree / "suites" / "m.yaml") in str(err.value)  # looked beside the suite


def test_a_world_file_names_no_other_file(tmp_path, monkeypatch):
    """A world file has no file references (textures are procedural; a from-map world keeps
    its map's path for provenance only): loading opens the world file and nothing else, and
    a field naming a file is an unknown field."""
    from hetnav.worldgen.spec import WorldSpec

    world = Path(__file__).resolve().parents[2] / "worlds" / "corridor-3.json"
    doc = json.loads(world.read_text())
    doc["generator"] = {"name": "from-map", "seed": 0, "params": {"map": "../../etc/passwd"}}
    p = tmp_path / "w.json"
    p.write_text(json.dumps(doc))
    opened: list[str] = []
    real_open = Path.open

    def spy(self, *a, **k):
        opened.append(str(self))
        return real_open(self, *a, **k)

    monkeypatch.setattr(Path, "open", spy)
    spec = WorldSpec.load(p)
    assert opened == [str(p)] and spec.generator.params["map"] == "../../etc/passwd"
    for field in ("texture_file", "mesh"):
        bad = tmp_path / f"{field}.json"
        bad.write_text(
            json.dumps({**doc, "floor_texture": {"pattern": "plain", field: "/etc/passwd"}})
        )
        with pytest.raises(SpecError, match=f"floor_texture: unknown field '{field}'"):
            WorldSpec.load(bad)


# -- the HTML report escapes what users supply ------------------------------------------------
HOSTILE = {
    "world": "<script>alert(1)</script>",
    "config": "li\"dar'<b>x</b>",
    "suite": "suite \"quoted\" <i>name</i> & 'more'",
    "error": "<img src=x onerror=alert(3)>",
    "note": "<svg onload=alert(4)>",
    "baseline": "<iframe src=javascript:alert(5)>",
}


@pytest.fixture(scope="module")
def hostile_report(tmp_path_factory, make_report_suite):
    from hetnav.report.html import write_report

    suite = make_report_suite(tmp_path_factory.mktemp("hostile") / "s")
    d = suite["dir"]
    sj = json.loads((d / "suite.json").read_text())
    sj.update(name=HOSTILE["suite"], description=HOSTILE["suite"], worlds=[HOSTILE["world"]])
    sj["configs"] = ["oracle", HOSTILE["config"]]
    for e in sj["episodes"]:
        e["world"] = HOSTILE["world"]
        if e["config"] == "lidar":
            e["config"] = HOSTILE["config"]
    (d / "suite.json").write_text(json.dumps(sj))
    lines = []
    for raw in (d / "results.jsonl").read_text().splitlines(keepends=True):
        if not raw.endswith("\n"):
            lines.append(raw)  # the cut last line stays cut
            continue
        row = json.loads(raw)
        row["world"] = HOSTILE["world"]
        if row.get("config") == "lidar":
            row["config"] = HOSTILE["config"]
        if row["status"] == "error":
            row["error"] = HOSTILE["error"]
        lines.append(json.dumps(row) + "\n")
    (d / "results.jsonl").write_text("".join(lines))
    for log_path in (d / "episodes").glob("*.json"):
        log = json.loads(log_path.read_text())
        log.update(world=HOSTILE["world"], notes=[HOSTILE["note"]])
        log_path.write_text(json.dumps(log, allow_nan=True))
    base = copy.deepcopy(suite["baseline"])
    base["name"] = HOSTILE["baseline"]
    base["configs"][HOSTILE["config"]] = base["configs"].pop("lidar")
    (d / "baseline.json").write_text(json.dumps(base))
    index = write_report(d)
    pages = [index.read_text(encoding="utf-8")] + [
        p.read_text(encoding="utf-8") for p in sorted((d / "episodes").glob("*.html"))
    ]
    return pages


def test_every_user_string_is_escaped_in_the_report(hostile_report):
    from markupsafe import escape

    index, *episodes = hostile_report
    assert len(episodes) == 4
    for name, raw in HOSTILE.items():
        for page in hostile_report:
            assert raw not in page, name
        escaped = str(escape(raw))
        assert escaped != raw
        where = (
            [index]
            if name in ("error", "baseline")
            else episodes
            if name == "note"
            else hostile_report
        )
        assert any(escaped in page for page in where), name
    for page in hostile_report:
        for tag in ("<script>alert", "<img src=x", "<svg onload", "<iframe", "<b>x</b>", "<i>name"):
            assert tag not in page


def test_a_result_line_cannot_point_the_report_outside_its_folder(tmp_path):
    from hetnav.report.html import ReportInputError
    from hetnav.report.html import read_results as report_results

    (tmp_path / "secret.json").write_text("{}")
    d = tmp_path / "suite"
    d.mkdir()
    row = {
        "id": "w/lidar/r000",
        "status": "ok",
        "config": "lidar",
        "world": "w",
        "outcome": "success",
        "success": True,
        "collision": False,
    }
    for log in ("../secret.json", str(tmp_path / "secret.json")):
        p = d / "results.jsonl"
        p.write_text(json.dumps({**row, "log": log}) + "\n")
        with pytest.raises(ReportInputError, match="line 1: 'log'"):
            report_results(p)


def test_a_fusion_cloud_kind_cannot_lead_outside_the_folder(tmp_path):
    from hetnav.report.html import ReportInputError, _fusion_section

    (tmp_path / "fusion").mkdir()
    cloud = {
        "source": "noise_model",
        "kind": "../../../../etc/x",
        "distance_m": 1.0,
        "fused": [[1.0, 0.0, 0.0]],
        "gt": [[1.0, 0.0, 0.0]],
    }
    (tmp_path / "fusion" / "fusion_eval.json").write_text(json.dumps({"clouds": [cloud]}))
    with pytest.raises(ReportInputError, match="clouds: kind"):
        _fusion_section(tmp_path)


# -- no network -------------------------------------------------------------------------------
@pytest.fixture
def no_network(monkeypatch):
    """Every way to reach the network raises, and each attempt (and any Internet socket made)
    is recorded."""
    attempts: list[str] = []

    def refuse(what):
        def f(*a, **k):
            attempts.append(f"{what}{a[1:2]}")
            raise OSError(f"network access attempted: {what}")

        return f

    real_init = socket.socket.__init__

    def init(self, family=-1, *a, **k):
        if family in (socket.AF_INET, socket.AF_INET6):
            attempts.append(f"socket({family})")
        real_init(self, family, *a, **k)

    monkeypatch.setattr(socket.socket, "__init__", init)
    for name in ("connect", "connect_ex", "sendto", "bind"):
        monkeypatch.setattr(socket.socket, name, refuse(f"socket.{name}"))
    for name in ("create_connection", "getaddrinfo", "gethostbyname", "gethostbyname_ex"):
        monkeypatch.setattr(socket, name, refuse(name))
    before = _socket_fds()
    yield attempts
    assert _socket_fds() <= before, "a socket was left open"


def _socket_fds() -> set[str]:
    fd_dir = Path("/proc/self/fd")
    if not fd_dir.is_dir():
        return set()
    out = set()
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:"):
            out.add(target)
    return out


def test_a_lidar_episode_runs_without_the_network(no_network, map_cache):
    from hetnav.config import EpisodeConfig
    from hetnav.episode import run_episode

    world = Path(__file__).resolve().parents[2] / "worlds" / "corridor-3.json"
    cfg = EpisodeConfig(sensors="lidar", map="ground_truth", timeout_s=8.0)
    log = run_episode(world, cfg, 0, cache_dir=map_cache)
    assert log.trajectory["t"], "the episode took no step"
    assert no_network == []


def test_cli_commands_run_without_the_network(no_network, cli, tmp_path):
    world = Path(__file__).resolve().parents[2] / "worlds" / "corridor-3.json"
    rc, out, err = cli("worlds", "check", str(world))
    assert rc == 0 and "ok" in out, err
    rc, out, err = cli(
        "worlds", "generate", "--kind", "corridor", "--seed", "1", "-o", str(tmp_path / "w.json")
    )
    assert rc == 0, err
    rc, _, err = cli("worlds", "check", str(tmp_path / "missing.json"))
    assert rc == 2 and err.count("\n") == 1
    assert no_network == []
