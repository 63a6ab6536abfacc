"""Where the canonical worlds are.

In a checkout (and an editable install) they are the repository's top-level ``worlds/``. A
wheel installs a copy as data files under the environment's ``share/hetnav/worlds``
(``[tool.setuptools.data-files]`` in pyproject.toml), so the pytest plugin's
``world="corridor-3"``, the benches and the evaluations find them in a user's own project too.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

__all__ = ["installed_worlds_dirs", "worlds_dir", "worlds_folder"]

#: the checkout's folder (beside the ``hetnav`` package)
CHECKOUT_WORLDS = Path(__file__).resolve().parents[2] / "worlds"
#: where a wheel's data files put them, under an installation scheme's data path
SHARE = ("share", "hetnav", "worlds")


def installed_worlds_dirs() -> list[Path]:
    """The folders a wheel may have installed the worlds into: the running environment's
    data path, then the user scheme's (``pip install --user``), without duplicates."""
    bases = [sysconfig.get_paths()["data"], sys.prefix]
    try:
        bases.append(sysconfig.get_paths(f"{sysconfig.get_default_scheme()}_user")["data"])
    except KeyError:  # pragma: no cover - a platform without a user scheme
        pass
    out: list[Path] = []
    for b in bases:
        p = Path(b).joinpath(*SHARE)
        if p not in out:
            out.append(p)
    return out


def worlds_dir() -> Path:
    """The canonical worlds' folder: the checkout's ``worlds/`` when it holds world files,
    else the first installed copy that does; else the checkout's path (so that an error names
    where they were looked for first)."""
    for d in (CHECKOUT_WORLDS, *installed_worlds_dirs()):
        if any(d.glob("*.json")):
            return d
    return CHECKOUT_WORLDS


def worlds_folder(given: str | Path | None) -> Path:
    """``given`` (a ``--worlds`` argument, a ``worlds_dir=`` parameter) as a path, or the
    canonical worlds' folder when it is None or empty."""
    return Path(given) if given else worlds_dir()
