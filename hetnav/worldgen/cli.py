"""``hetnav worlds``: generate, check and show world files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError
from hetnav.worldgen.generators import GENERATORS, generate
from hetnav.worldgen.spec import WorldSpec

__all__ = ["register"]


def _param(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value  # a bare string, e.g. layout=T or a path


def _generate(args: argparse.Namespace) -> int:
    params = dict(args.param or [])
    if args.map is not None:
        params["map"] = args.map
    out = Path(args.output)
    if out.exists() and out.is_dir():
        raise UsageError(f"{out}: is a directory; give the world file's path")
    spec = generate(args.kind, args.seed, **params)
    spec.save(out)
    m = spec.metrics
    print(
        f"{out}: {spec.description}; geodesic {m['geodesic_m']:.1f} m, "
        f"ratio {m['geodesic_euclidean_ratio']:.2f}, {len(spec.walls)} walls, "
        f"{len(spec.obstacles)} obstacles"
    )
    return 0


def _check(args: argparse.Namespace) -> int:
    for f in args.files:
        spec = WorldSpec.load(f)
        m = spec.metrics
        summary = ", ".join(f"{k}={v:.3g}" for k, v in sorted(m.items()))
        print(f"{f}: ok ({spec.generator.name}, seed {spec.generator.seed}) {summary}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from hetnav.report.worldplot import plot_world

    spec = WorldSpec.load(args.file)
    view = None
    if not args.no_camera:
        from hetnav.config import SimConfig
        from hetnav.sim import NavEnv

        with NavEnv(spec, SimConfig()) as env:
            env.reset()
            view = env.render()
    out = plot_world(spec, args.png, view=view)
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("worlds", help="generate, check and show world files")
    wsub = p.add_subparsers(dest="worlds_command", metavar="COMMAND", parser_class=type(p))
    wsub.required = True

    g = wsub.add_parser("generate", help="generate a world from a seed")
    g.add_argument("--kind", required=True, choices=sorted(GENERATORS))
    g.add_argument("--seed", required=True, type=int)
    g.add_argument(
        "--param",
        action="append",
        type=_param,
        metavar="KEY=VALUE",
        help="generator parameter (repeatable), e.g. --param layout=T",
    )
    g.add_argument("--map", help="map_server YAML (for --kind from-map)")
    g.add_argument("-o", "--output", required=True, help="world file to write (JSON)")
    g.set_defaults(func=_generate)

    c = wsub.add_parser("check", help="validate world files and print their metrics")
    c.add_argument("files", nargs="+")
    c.set_defaults(func=_check)

    s = wsub.add_parser("show", help="draw a world: top-down map beside a camera view")
    s.add_argument("file")
    s.add_argument("--png", required=True, help="picture to write")
    s.add_argument("--no-camera", action="store_true", help="skip the camera view")
    s.set_defaults(func=_show)
