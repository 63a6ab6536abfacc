"""The canonical worlds are found in a checkout and, from a wheel, in their installed copy
(``share/hetnav/worlds``, declared as data files in pyproject.toml)."""

from __future__ import annotations

import glob
import tomllib
from pathlib import Path

import hetnav.worldgen.canonical as canonical

REPO = Path(__file__).resolve().parents[3]


def test_a_checkout_uses_its_own_worlds():
    assert canonical.worlds_dir() == REPO / "worlds"
    assert (canonical.worlds_dir() / "corridor-3.json").is_file()


def test_an_installed_copy_is_found_outside_a_checkout(tmp_path, monkeypatch):
    empty, share = tmp_path / "no-checkout", tmp_path / "share" / "hetnav" / "worlds"
    empty.mkdir()
    share.mkdir(parents=True)
    (share / "corridor-3.json").write_text("{}", encoding="utf-8")
    monkeypatch.setattr(canonical, "CHECKOUT_WORLDS", empty)
    monkeypatch.setattr(canonical, "installed_worlds_dirs", lambda: [tmp_path / "nope", share])
    assert canonical.worlds_dir() == share
    # nowhere: the checkout's path, which errors then name
    monkeypatch.setattr(canonical, "installed_worlds_dirs", lambda: [tmp_path / "nope"])
    assert canonical.worlds_dir() == empty


def test_the_installed_folders_follow_the_environment():
    import sysconfig

    dirs = canonical.installed_worlds_dirs()
    assert dirs[0] == Path(sysconfig.get_paths()["data"], *canonical.SHARE)
    assert len(dirs) == len(set(dirs))


def test_the_wheel_carries_every_canonical_world():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    files = cfg["tool"]["setuptools"]["data-files"]["share/hetnav/worlds"]
    shipped = {Path(f).name for pattern in files for f in glob.glob(str(REPO / pattern))}
    assert {p.name for p in (REPO / "worlds").glob("*.json")} <= shipped
    assert "/".join(canonical.SHARE) == "share/hetnav/worlds"
