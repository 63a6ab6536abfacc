"""The ``hetnav`` command.

Sub-commands live in their own modules; each exposes ``register(subparsers)`` and is listed in
:data:`COMMAND_MODULES`. Every error a user can cause prints one line
``hetnav: error: ...`` on stderr and exits with code 2 (``--debug`` shows the traceback); so
does an ``OSError`` on a path no reader or writer turned into a :class:`HetnavError` first
(an output under a file, a folder that cannot be created).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from hetnav import __version__
from hetnav.errors import HetnavError, UsageError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: modules that add sub-commands; a new command group is one new module plus one line here
COMMAND_MODULES = (
    "hetnav.worldgen.cli",
    "hetnav.bench.cli",
    "hetnav.planning.cli",
    "hetnav.mapping.cli",
    "hetnav.perception.cli",
    "hetnav.episode_cli",
    "hetnav.suite.cli",
    "hetnav.report.cli",
)

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hetnav: error: {self.prog}: {message}\n")
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hetnav", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"hetnav {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _forget_caught_interrupts() -> None:
    """Undo CPython's mark that a KeyboardInterrupt went unhandled, once this module has
    handled every one.

    CPython (3.11, ``Python/pythonrun.c``) sets that mark whenever a KeyboardInterrupt leaves
    code run from source (``exec`` of a string, and C code that runs source), even when an
    outer ``except`` catches it later; at exit the mark makes the process kill itself with
    SIGINT instead of returning its exit code. A Ctrl-C during the imports of ``python -m
    hetnav.cli`` (measured: interrupts that landed inside scipy's and charset_normalizer's
    compiled modules) thus printed "interrupted" and then exited as killed by SIGINT, not
    with 130. Running source that succeeds clears the mark; an interrupt that escapes
    :func:`main` sets it again.
    """
    exec("None")  # noqa: S102 - a constant: run only for its effect on that mark


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    finally:
        _forget_caught_interrupts()


def _main(argv: Sequence[str] | None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args_list
    try:
        parser = build_parser()
        args = parser.parse_args(args_list)
        rc = args.func(args)
        return int(rc or 0)
    except HetnavError as exc:
        if debug:
            raise
        sys.stderr.write(f"hetnav: error: {exc}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("hetnav: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # a path given that cannot be read or written (a reader or writer
        if debug:  # that names it better raises a HetnavError before this)
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"hetnav: error: {UsageError(where + (exc.strerror or str(exc)))}\n")
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
