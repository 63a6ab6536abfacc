"""Files that an input file names: each must stay inside the folder it is read from.

A map YAML's ``image``, a suite's world files, its ``from-map`` maps and its ``baseline``, a
``results.jsonl`` line's ``log`` and a data set manifest's images are all relative paths.
:func:`resolve_inside` resolves one against its folder (symlinks followed) and refuses an
absolute path, ``..`` that climbs out, a symlink that points out, and a name the operating
system cannot take (a NUL byte), so a file from elsewhere cannot make hetnav read (or write
beside) arbitrary files. A reader turns the :class:`PathEscape` into its own one-line error,
naming the file and the field.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["PathEscape", "resolve_inside"]


class PathEscape(ValueError):
    """A referenced path leaves the folders it may name; ``str()`` says why, in one line."""


def resolve_inside(
    ref: str | os.PathLike[str], folder: str | Path, *, also: Iterable[str | Path] = ()
) -> Path:
    """The file ``ref`` names, relative to ``folder`` (then to each of ``also``, in order: the
    first candidate that exists wins, else the first), fully resolved.

    Raises :class:`PathEscape` when ``ref`` is empty, absolute, holds a NUL byte, or resolves
    (``..``, symlinks) outside the folder it was joined to.
    """
    text = os.fspath(ref)
    if not text:
        raise PathEscape("is empty")
    if "\x00" in text:
        raise PathEscape("holds a NUL byte")
    rel = Path(text)
    if rel.is_absolute() or rel.drive or text.startswith(("/", "\\")):
        raise PathEscape(f"must be a path relative to {Path(folder)}, got the absolute {text!r}")
    candidates = []
    for base in (folder, *also):
        root = Path(base).resolve()
        try:
            target = (root / rel).resolve()
            exists = target.exists()
        except (OSError, RuntimeError) as exc:  # a symlink loop, a name too long
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "a loop"
            raise PathEscape(f"cannot be resolved ({reason})") from None
        candidates.append((root, target, exists))
    root, target, _ = next((c for c in candidates if c[2]), candidates[0])
    if not target.is_relative_to(root):
        raise PathEscape(f"{text!r} leads outside {root} (it must stay inside that folder)")
    return target
