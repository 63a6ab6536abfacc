"""``hetnav report DIR``: the HTML report of a suite's output folder (``hetnav.report.html``)."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="write the HTML report of a suite's output folder",
        description=(
            "Write the self-contained HTML report of a suite's output folder: DIR/index.html "
            "(summary, failures, fusion, maps, height stress, model quality) and one page per "
            "episode under DIR/episodes/. Prints the path of the summary page."
        ),
    )
    p.add_argument("dir", metavar="DIR", help="the suite's output folder (what hetnav suite wrote)")
    p.add_argument(
        "--baseline",
        metavar="FILE",
        help="baseline JSON to compare against (default the one suite.json names, if any)",
    )
    p.add_argument("--out", metavar="FILE", help="the page to write (default DIR/index.html)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hetnav.report.html import write_report

    path = write_report(args.dir, baseline=args.baseline, out=args.out)
    print(path)
    return 0
