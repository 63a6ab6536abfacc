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


# -- hetnav data seg --------------------------------------------------------------------------
def _data_seg_args(p: argparse.ArgumentParser) -> None:
    from hetnav.config import SegDataConfig

    d = SegDataConfig()
    p.add_argument(
        "--out", default=str(DEFAULT_SEG_DATA), metavar="DIR", help=f"(default {DEFAULT_SEG_DATA})"
    )
    p.add_argument("--config", metavar="TOML", help="SegDataConfig keys (n_train, seed, ...)")
    for split in ("train", "val", "test", "ood"):
        p.add_argument(
            f"--n-{split}",
            type=_nonneg_int,
            metavar="N",
            help=f"{split} images (default {getattr(d, 'n_' + split)})",
        )
    p.add_argument("--seed", type=_nonneg_int, help=f"data set seed (default {d.seed})")
    p.add_argument(
        "--splits",
        default="train,val,test,ood",
        help="comma-separated splits to render (default all)",
    )
    p.add_argument("--workers", type=_pos_int, help="rendering processes (default: CPUs, max 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def seg_data_config(args: argparse.Namespace):
    """The :class:`SegDataConfig` of ``--config`` overridden by the command-line options."""
    from hetnav.config import SegDataConfig, load_toml

    cfg = load_toml(args.config, SegDataConfig) if args.config else SegDataConfig()
    over = {f"n_{s}": getattr(args, f"n_{s}") for s in ("train", "val", "test", "ood")}
    over["seed"] = args.seed
    over = {k: v for k, v in over.items() if v is not None}
    return dataclasses.replace(cfg, **over) if over else cfg


def _data_seg_run(args: argparse.Namespace) -> int:
    import time

    from hetnav.perception.datasets import SPLITS, build_dataset, default_workers, manifest_hash

    cfg = seg_data_config(args)
    splits = tuple(s.strip() for s in args.splits.split(",") if s.strip())
    t0 = time.perf_counter()
    m = build_dataset(
        args.out,
        cfg,
        splits=splits,
        workers=args.workers or default_workers(),
        progress=not args.no_progress,
    )
    # the canonical split order, whether the manifest was just written or read back (sorted)
    sizes = ", ".join(f"{s} {len(m['splits'][s])}" for s in SPLITS if s in m["splits"])
    print(
        f"{args.out}: {sizes} images; manifest sha256 {manifest_hash(args.out)[:16]} "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    return 0


# -- hetnav train seg -------------------------------------------------------------------------
def _train_seg_args(p: argparse.ArgumentParser) -> None:
    from hetnav.config import SegTrainConfig

    d = SegTrainConfig()
    p.add_argument(
        "--data",
        default=str(DEFAULT_SEG_DATA),
        metavar="DIR",
        help=f"data set from 'hetnav data seg' (default {DEFAULT_SEG_DATA}; rendered if absent)",
    )
    p.add_argument(
        "--out",
        default=str(DEFAULT_SEG_RUN),
        metavar="DIR",
        help=f"run folder: checkpoints, weights, options, log (default {DEFAULT_SEG_RUN})",
    )
    p.add_argument("--config", metavar="TOML", help="SegTrainConfig keys ([student], lr, ...)")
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
        "--resume",
        action="store_true",
        help="continue from the run folder's last checkpoint (same options)",
    )
    p.add_argument(
        "--export",
        metavar="FILE",
        help="also copy the trained student's weights to FILE (e.g. hetnav/assets/seg/...)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def seg_train_config(args: argparse.Namespace):
    from hetnav.config import SegTrainConfig, load_toml

    cfg = load_toml(args.config, SegTrainConfig) if args.config else SegTrainConfig()
    over = {
        "teacher_steps": args.teacher_steps,
        "student_steps": args.student_steps,
        "seed": args.seed,
    }
    over = {k: v for k, v in over.items() if v is not None}
    return dataclasses.replace(cfg, **over) if over else cfg


def _train_seg_run(args: argparse.Namespace) -> int:
    from hetnav.perception.datasets import build_dataset, default_workers
    from hetnav.perception.train_seg import train

    cfg = seg_train_config(args)
    data = Path(args.data)
    if not (data / "manifest.json").is_file():
        if data.exists() and (not data.is_dir() or any(data.iterdir())):
            raise UsageError(f"{data}: not a segmentation data set (no manifest.json)")
        print(f"{data}: no data set yet; rendering the default one first")
        build_dataset(
            data, splits=("train", "val"), workers=default_workers(), progress=not args.no_progress
        )
    summary = train(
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


#: ``hetnav data NAME``
DATA_COMMANDS: dict[str, Command] = {
    "seg": Command(
        "render the segmentation data set (train, val, test, out-of-distribution)",
        _data_seg_args,
        _data_seg_run,
    ),
}

#: ``hetnav train NAME``
TRAIN_COMMANDS: dict[str, Command] = {
    "seg": Command(
        "train the segmentation teacher, then distil the student from it",
        _train_seg_args,
        _train_seg_run,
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
