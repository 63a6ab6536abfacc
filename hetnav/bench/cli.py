"""``hetnav bench NAME`` and ``hetnav eval NAME``: one module per benchmark or evaluation.

A module listed in :data:`BENCHES` or :data:`EVALS` defines ``add_arguments(parser)`` and
``run(args) -> BenchResult``; the group adds ``--json FILE`` (flat JSON figures) and
``--out DIR`` (where the table lands, ``reports/bench`` or ``reports/eval``) to each.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from hetnav.bench.common import emit, preflight

__all__ = ["BENCHES", "EVALS", "register"]

#: ``hetnav bench NAME`` -> module
BENCHES: dict[str, str] = {
    "sensors": "hetnav.bench.sensors",
    "fusion": "hetnav.bench.fusion",
    "planning": "hetnav.bench.planning",
    "mapping": "hetnav.bench.mapping",
    "localization": "hetnav.bench.localization",
    "perception": "hetnav.bench.perception",
    "episode": "hetnav.bench.episode",
    "suite": "hetnav.bench.suite",
}

#: ``hetnav eval NAME`` -> module
EVALS: dict[str, str] = {
    "fusion": "hetnav.fusion.evaluate",
    "placement": "hetnav.fusion.placement",
    "mapping": "hetnav.mapping.evaluate_sim",
    "localization": "hetnav.localization.evaluate",
    "seg": "hetnav.perception.evaluate_seg",
    "depth": "hetnav.perception.evaluate_depth",
    "depth-ceiling": "hetnav.perception.depth_ceiling",
    "episodes": "hetnav.episode_eval",
}


def _group(sub, name: str, help_: str, modules: dict[str, str], default_out: str) -> None:
    p = sub.add_parser(name, help=help_, description=help_)
    gsub = p.add_subparsers(dest=f"{name}_name", metavar="NAME", parser_class=type(p))
    gsub.required = True
    for key, modname in modules.items():
        mod = importlib.import_module(modname)
        doc = (mod.__doc__ or key).strip().splitlines()[0]
        bp = gsub.add_parser(key, help=doc, description=doc)
        bp.add_argument("--json", metavar="FILE", help="write the figures as flat JSON")
        bp.add_argument(
            "--out",
            metavar="DIR",
            default=default_out,
            help=f"folder for the table (default {default_out})",
        )
        mod.add_arguments(bp)
        bp.set_defaults(func=_runner(mod, name))


def _runner(mod, command: str):
    def run(args: argparse.Namespace) -> int:
        preflight(Path(args.out), *([Path(args.json)] if args.json else []))
        result = mod.run(args)
        emit(result, json_path=args.json, out_dir=Path(args.out), command=command)
        return 0

    return run


def register(sub) -> None:
    _group(
        sub, "bench", "speed benchmarks against reference implementations", BENCHES, "reports/bench"
    )
    if EVALS:
        _group(sub, "eval", "accuracy evaluations against ground truth", EVALS, "reports/eval")
