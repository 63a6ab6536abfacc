"""``hetnav data NAME`` and ``hetnav train NAME``: render perception data sets, train models.

Each group is a registry (:data:`DATA_COMMANDS`, :data:`TRAIN_COMMANDS`) of
:class:`Command` entries; a new data set or model is one entry (the depth model adds
``data stereo`` and ``train depth``). Options are parsed here and the heavy modules (torch,
the simulator) are imported only when a command runs.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hetnav.errors import UsageError

__all__ = ["DATA_COMMANDS", "TRAIN_COMMANDS", "Command", "register"]

DEFAULT_SEG_DATA = Path(".cache") / "seg-data"
DEFAULT_SEG_RUN = Path(".cache") / "seg-run"
DEFAULT_STEREO_DATA = Path(".cache") / "stereo-data"
DEFAULT_DEPTH_RUN = Path(".cache") / "depth-run"


@dataclass(frozen=True)
class Command:
    """One sub-command: its one-line help, its options and what it runs."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _pos_int(text: str) -> int:
    v = _nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


# -- hetnav data NAME ------------------------------------------------------------------------
@dataclass(frozen=True)
class _DataSet:
    """A data set command: its config class (in :mod:`hetnav.config`), the ``n_*`` counts it
    takes on the command line, where it lands by default, its
    :class:`~hetnav.perception.datasets.DatasetKind` (``module:NAME``) and what it counts."""

    config: str
    counts: tuple[tuple[str, str], ...]  # (name, help) of each --n-NAME
    default_out: Path
    kind: str
    unit: str

    def config_class(self):
        import hetnav.config

        return getattr(hetnav.config, self.config)

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        d = self.config_class()()
        p.add_argument(
            "--out",
            default=str(self.default_out),
            metavar="DIR",
            help=f"(default {self.default_out})",
        )
        keys = ", ".join(f"n_{n}" for n, _ in self.counts[:1])
        p.add_argument("--config", metavar="TOML", help=f"{self.config} keys ({keys}, seed, ...)")
        for name, what in self.counts:
            p.add_argument(
                f"--n-{name}",
                type=_nonneg_int,
                metavar="N",
                help=f"{what} (default {getattr(d, 'n_' + name)})",
            )
        p.add_argument("--seed", type=_nonneg_int, help=f"data set seed (default {d.seed})")
        p.add_argument(
            "--splits",
            default="train,val,test,ood",
            help="comma-separated splits to render (default all)",
        )
        p.add_argument(
            "--workers", type=_pos_int, help="rendering processes (default: CPUs, max 2)"
        )
        p.add_argument("--no-progress", action="store_true", help="no progress bars")

    def config_of(self, args: argparse.Namespace):
        """The config of ``--config`` overridden by the command-line options."""
        from hetnav.config import load_toml

        cls = self.config_class()
        cfg = load_toml(args.config, cls) if args.config else cls()
        over = {f"n_{n}": getattr(args, f"n_{n}") for n, _ in self.counts}
        over["seed"] = args.seed
        over = {k: v for k, v in over.items() if v is not None}
        return dataclasses.replace(cfg, **over) if over else cfg

    def run(self, args: argparse.Namespace) -> int:
        import importlib
        import time

        from hetnav.perception.datasets import build, default_workers, manifest_hash

        mod, name = self.kind.split(":")
        kind = getattr(importlib.import_module(mod), name)
        cfg = self.config_of(args)
        splits = tuple(s.strip() for s in args.splits.split(",") if s.strip())
        t0 = time.perf_counter()
        m = build(
            args.out,
            cfg,
            kind,
            splits=splits,
            workers=args.workers or default_workers(),
            progress=not args.no_progress,
        )
        # the canonical split order, whether the manifest was just written or read back (sorted)
        sizes = ", ".join(f"{s} {len(m['splits'][s])}" for s in kind.splits if s in m["splits"])
        print(
            f"{args.out}: {sizes} {self.unit}; manifest sha256 {manifest_hash(args.out)[:16]} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
        return 0

    def command(self, help_: str) -> Command:
        return Command(help_, self.add_arguments, self.run)


SEG_DATA = _DataSet(
    "SegDataConfig",
    tuple((s, f"{s} images") for s in ("train", "val", "test", "ood")),
    DEFAULT_SEG_DATA,
    "hetnav.perception.datasets:SEG",
    "images",
)
STEREO_DATA = _DataSet(
    "DepthDataConfig",
    (
        *((g, f"train pairs of {g} scenes") for g in ("corridor", "people", "chairs")),
        *((s, f"{s} pairs") for s in ("val", "test", "ood")),
    ),
    DEFAULT_STEREO_DATA,
    "hetnav.perception.stereo_data:STEREO",
    "pairs",
)


# -- hetnav train NAME -----------------------------------------------------------------------
def _train_common_args(
    p: argparse.ArgumentParser, data: _DataSet, run_default: Path, config_keys: str, export: str
) -> None:
    """The options every training command has: data, run folder, config, resume, export."""
    cmd = data.kind.split(":")[1].lower()
    p.add_argument(
        "--data",
        metavar="DIR",
        help=f"data set from 'hetnav data {cmd}' (default {data.default_out}, rendered there "
        "if absent; a DIR given here must hold one)",
    )
    p.add_argument(
        "--out",
        default=str(run_default),
        metavar="DIR",
        help=f"run folder: checkpoints, weights, options, log (default {run_default})",
    )
    p.add_argument("--config", metavar="TOML", help=f"{config_keys} keys")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue from the run folder's last checkpoint (same options)",
    )
    p.add_argument(
        "--export", metavar="FILE", help=f"also copy the trained weights to FILE (e.g. {export})"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _train_config(args: argparse.Namespace, cls_name: str, over: dict):
    """The ``cls_name`` of ``--config`` with the command-line options ``over`` (None: unset)."""
    import hetnav.config
    from hetnav.config import load_toml

    cls = getattr(hetnav.config, cls_name)
    cfg = load_toml(args.config, cls) if args.config else cls()
    over = {k: v for k, v in over.items() if v is not None}
    return dataclasses.replace(cfg, **over) if over else cfg


def _ensure_data(
    args: argparse.Namespace,
    data_set: _DataSet,
    what: str,
    splits: tuple[str, ...] = ("train", "val"),
) -> Path:
    """``--data``; the default folder is rendered (``splits``, default config) if absent, a
    folder named on the command line must hold a data set (a typo must not start an hour of
    rendering)."""
    import importlib

    from hetnav.perception.datasets import build, default_workers

    data = Path(args.data) if args.data is not None else Path(data_set.default_out)
    if not (data / "manifest.json").is_file():
        if data.exists() and (not data.is_dir() or any(data.iterdir())):
            raise UsageError(f"{data}: not a {what} data set (no manifest.json)")
        if args.data is not None:
            cmd = data_set.kind.split(":")[1].lower()
            raise UsageError(
                f"{data}: no {what} data set there (render one with "
                f"'hetnav data {cmd} --out {data}', or leave --data out for the default)"
            )
        print(f"{data}: no data set yet; rendering the default one first")
        mod, name = data_set.kind.split(":")
        build(
            data,
            data_set.config_class()(),
            getattr(importlib.import_module(mod), name),
            splits=splits,
            workers=default_workers(),
            progress=not args.no_progress,
        )
    return data


def _train_seg_args(p: argparse.ArgumentParser) -> None:
    from hetnav.config import SegTrainConfig

    d = SegTrainConfig()
    _train_common_args(
        p, SEG_DATA, DEFAULT_SEG_RUN, "SegTrainConfig ([student], lr, ...)", "hetnav/assets/seg/..."
    )
    p.add_argument(
        "--stage",
        choices=("both", "teacher", "student"),
        default="both",
        help="train the teacher, the student (needs the teacher) or both (default)",
    )
    p.add_argument("--teacher-steps", type=_nonneg_int, help=f"default {d.teacher_steps}")
    p.add_argument("--student-steps", type=_nonneg_int, help=f"default {d.student_steps}")
    p.add_argument("--seed", type=_nonneg_int, help=f"default {d.seed}")
    p.add_argument(
        "--init",
        metavar="FILE",
        help="start the trained stage from these weights (fine-tuning, e.g. --stage student "
        "from the shipped student; with kd_weight = 0 it needs no teacher)",
    )


def _train_seg_run(args: argparse.Namespace) -> int:
    from hetnav.perception.train_seg import train

    cfg = _train_config(
        args,
        "SegTrainConfig",
        {
            "teacher_steps": args.teacher_steps,
            "student_steps": args.student_steps,
            "seed": args.seed,
            "init": args.init,
        },
    )
    data = _ensure_data(args, SEG_DATA, "segmentation")
    return _train_and_report(train, data, args, cfg)


def _train_and_report(train_fn, data, args: argparse.Namespace, cfg) -> int:
    """Run a model's ``train_fn`` with the common arguments and print its summary."""
    summary = train_fn(
        data,
        args.out,
        cfg,
        stage=args.stage,
        resume=args.resume,
        progress=not args.no_progress,
        export=args.export,
    )
    for line in summary.lines():
        print(line)
    return 0


def _train_depth_args(p: argparse.ArgumentParser) -> None:
    from hetnav.config import DepthTrainConfig

    d = DepthTrainConfig()
    _train_common_args(
        p,
        STEREO_DATA,
        DEFAULT_DEPTH_RUN,
        "DepthTrainConfig ([model], lr, ...)",
        "hetnav/assets/depth/monodepth.pt",
    )
    p.add_argument(
        "--stage",
        choices=("both", "stereo", "distil"),
        default="both",
        help="stereo: self-supervised training on the pairs; distil: the one-pass net learns "
        "the post-processed output (from --init or the run folder's depth_stereo.pt; needs "
        "--distil-steps); both (default): stereo, then distil where distil_steps > 0",
    )
    p.add_argument("--steps", type=_nonneg_int, help=f"stereo steps (default {d.steps})")
    p.add_argument(
        "--distil-steps", type=_nonneg_int, help=f"distil steps (default {d.distil_steps})"
    )
    p.add_argument("--batch-size", type=_pos_int, help=f"default {d.batch_size}")
    p.add_argument("--seed", type=_nonneg_int, help=f"default {d.seed}")
    p.add_argument("--threads", type=_pos_int, help=f"torch CPU threads (default {d.threads})")
    p.add_argument(
        "--init",
        metavar="FILE",
        help="weights to start from: stage 1 fine-tunes them (e.g. the shipped "
        "hetnav/assets/depth/monodepth.pt); --stage distil distils them (e.g. a "
        "depth_stereo.pt)",
    )


def _train_depth_run(args: argparse.Namespace) -> int:
    from hetnav.perception.train_depth import train_depth

    over = {"steps": args.steps, "batch_size": args.batch_size, "seed": args.seed}
    over |= {"distil_steps": args.distil_steps, "threads": args.threads, "init": args.init}
    cfg = _train_config(args, "DepthTrainConfig", over)
    data = _ensure_data(args, STEREO_DATA, "stereo")
    return _train_and_report(train_depth, data, args, cfg)


def _splits(text: str, option: str, known: tuple[str, ...]) -> tuple[str, ...]:
    """Comma-separated distinct names among the data set's ``known`` splits."""
    names = tuple(t.strip() for t in text.split(","))
    if any(n not in known for n in names) or len(set(names)) != len(names):
        raise UsageError(
            f"{option}: expected distinct splits among {', '.join(known)}, comma-separated; "
            f"got {text!r}"
        )
    return names


def _train_noise_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        metavar="DIR",
        help=f"data set from 'hetnav data stereo' (default {STEREO_DATA.default_out}, "
        "rendered there if absent; a DIR given here must hold one)",
    )
    p.add_argument("--weights", metavar="FILE", help="depth weights (default: the shipped ones)")
    p.add_argument(
        "--split",
        default="val,test",
        help="split(s) measured on, comma-separated and pooled (default val,test: the shipped "
        "calibration's; neither trains the net)",
    )
    p.add_argument(
        "--check",
        default="ood",
        help="held-out split on which the fitted model is compared with the net (default "
        "ood, where the data set has it; none: skip)",
    )
    p.add_argument(
        "--min-pixels",
        type=_pos_int,
        default=50,
        help="smallest obstacle region counted as an object, in the net's pixels (default 50)",
    )
    p.add_argument(
        "--out",
        default=str(DEFAULT_DEPTH_RUN / "noise_model.json"),
        metavar="FILE",
        help=f"calibration file (default {DEFAULT_DEPTH_RUN / 'noise_model.json'}; the shipped "
        "one is hetnav/assets/depth/noise_model.json)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _train_noise_run(args: argparse.Namespace) -> int:
    from hetnav.fileio import atomic_json, preflight
    from hetnav.perception.depth_noise import calibrate_noise
    from hetnav.perception.stereo_data import STEREO

    splits = _splits(args.split, "--split", STEREO.splits)
    if args.check not in (*STEREO.splits, "none"):
        raise UsageError(
            f"--check: expected one of {', '.join(STEREO.splits)} or none; got {args.check!r}"
        )
    preflight(Path(args.out))
    if args.weights is not None:  # a bad file fails before any data set is rendered
        from hetnav.perception.depth import DepthModel

        DepthModel.load(args.weights)
    need = splits + ((args.check,) if args.check not in ("none", *splits) else ())
    data = _ensure_data(args, STEREO_DATA, "stereo", need)
    calib = calibrate_noise(
        args.weights,
        data,
        split=splits,
        check_split=None if args.check == "none" else args.check,
        min_pixels=args.min_pixels,
        progress=not args.no_progress,
    )
    atomic_json(args.out, calib)
    c = calib["config"]
    print(
        f"- {calib['objects']} objects in {calib['pairs']} {calib['split']} pairs of {data}, "
        f"weights {calib['weights']['file']} ({calib['weights']['sha256'][:12]})"
    )
    print(
        f"- scale error per object: bias {c['bias_rel']:+.4f}, spread sigma(z) = "
        f"{c['abs_sigma_m']:.4f} + {c['rel_sigma_0']:.4f} z + {c['rel_sigma_per_m']:.4f} z^2 m"
    )
    print(
        f"- shape error: spread {c['shape_abs_sigma_m']:.4f} + {c['shape_rel_sigma']:.4f} z m, "
        f"correlated over {c['shape_corr_frac']:.4f} of the image width; independent pixel "
        f"noise {c['pixel_rel_sigma']:.4f}"
    )
    tables = [(f"fitted on {calib['split']}", calib["bins"])]
    if "check" in calib:
        ch = calib["check"]
        tables.append(
            (f"held out: {ch['objects']} objects in {ch['pairs']} {ch['split']} pairs", ch["bins"])
        )
    for title, bins in tables:
        print(f"\n{title}:\n")
        print("| true depth [m] | objects | median scale error | MAE [m] | model MAE [m] |")
        print("|---|---:|---:|---:|---:|")
        for b in bins:
            print(
                f"| {b['lo_m']:.1f}-{b['hi_m']:.1f} | {b['n']} | {b['median_scale_err']:+.3f} "
                f"| {b['mae_m']:.3f} | {b['model_mae_m']:.3f} |"
            )
    print(f"\nwrote {args.out}")
    return 0


#: ``hetnav data NAME``
DATA_COMMANDS: dict[str, Command] = {
    "seg": SEG_DATA.command(
        "render the segmentation data set (train, val, test, out-of-distribution)"
    ),
    "stereo": STEREO_DATA.command(
        "render the stereo data set of the depth model (train, val, test, out-of-distribution)"
    ),
}

#: ``hetnav train NAME``
TRAIN_COMMANDS: dict[str, Command] = {
    "seg": Command(
        "train the segmentation teacher, then distil the student from it",
        _train_seg_args,
        _train_seg_run,
    ),
    "depth": Command(
        "train the depth model self-supervised on stereo pairs, then fit its depth conversion",
        _train_depth_args,
        _train_depth_run,
    ),
    "noise": Command(
        "fit the depth-noise model to the depth model's measured error on the stereo pairs",
        _train_noise_args,
        _train_noise_run,
    ),
}


def _group(sub, name: str, help_: str, commands: dict[str, Command]) -> None:
    p = sub.add_parser(name, help=help_, description=help_)
    gsub = p.add_subparsers(dest=f"{name}_name", metavar="NAME", parser_class=type(p))
    gsub.required = True
    for key, cmd in commands.items():
        cp = gsub.add_parser(key, help=cmd.help, description=cmd.help)
        cmd.add_arguments(cp)
        cp.set_defaults(func=cmd.run)


def register(sub) -> None:
    _group(sub, "data", "render data sets for the perception models", DATA_COMMANDS)
    _group(sub, "train", "train the perception models", TRAIN_COMMANDS)
