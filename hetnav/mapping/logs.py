"""Laser logs: CARMEN logs, the Intel Research Lab scan set (JSON), Kuemmerle relations, and
trajectory files.

Every reader returns plain arrays (a :class:`ScanLog`) and raises
:class:`~hetnav.errors.LogFormatError` on malformed input, one line naming the file and the
line (or JSON key) at fault.

CARMEN (``FLASER`` lines; Montemerlo et al., the CARMEN toolkit's log format)::

    FLASER n r_1 ... r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp
    ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp

A scan's odometry is its ``odom_*`` fields; ``ODOM`` lines are read into a separate stream.
Lines of other types (``PARAM``, ``NEFF``, ``#`` comments, ...) are skipped. ``FLASER`` has no
field for the scanner's geometry: its beams start at ``angle_min`` (default -90 deg) and are
``fov / n`` apart (default 180 deg; GMapping's convention, so 180 beams end at +89 deg).
Ranges at or above ``range_max_m`` (default 80 m; the Intel logs write 81.83 m for no return)
become ``inf`` (REP-117).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hetnav.errors import LogFormatError
from hetnav.types import LaserScan
from hetnav.values import is_finite_number, short_repr

__all__ = [
    "LaserGeometry",
    "Relation",
    "ScanLog",
    "read_carmen",
    "read_intel_json",
    "read_log",
    "read_relations",
    "read_trajectory",
    "write_trajectory",
]

#: range [m] at and above which a CARMEN / Intel reading means "no return"
RANGE_MAX_M = 80.0


@dataclass(frozen=True, eq=False)
class ScanLog:
    """A sequence of laser scans with the wheel odometry of each.

    stamps : (N,) ndarray of float64, time of each scan [s]
    odometry : (N, 3) ndarray of float64, raw odometry pose ``[x, y, theta]`` of each scan
    ranges : (N, M) ndarray of float32, ranges [m], ``inf`` = no return
    angle_min, angle_increment : beam geometry [rad], as in :class:`LaserScan`
    range_min, range_max : valid range [m]
    source : where it came from (a file name)
    odometry_stream : (K, 4) ndarray of float64 ``[t, x, y, theta]``, odometry messages
        logged apart from the scans (CARMEN ``ODOM`` lines), possibly empty
    """

    stamps: np.ndarray
    odometry: np.ndarray
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    source: str = ""
    odometry_stream: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def __post_init__(self) -> None:
        n = len(self.stamps)
        if self.odometry.shape != (n, 3) or self.ranges.ndim != 2 or len(self.ranges) != n:
            raise ValueError(
                f"ScanLog: {n} stamps need odometry (N, 3) and ranges (N, M), got "
                f"{self.odometry.shape} and {self.ranges.shape}"
            )

    def __len__(self) -> int:
        return int(len(self.stamps))

    def scan(self, i: int) -> LaserScan:
        """Scan ``i`` as a :class:`LaserScan` (frame ``lidar``)."""
        return LaserScan(
            self.ranges[i],
            self.angle_min,
            self.angle_increment,
            self.range_min,
            self.range_max,
            stamp=float(self.stamps[i]),
        )

    def subset(self, n: int) -> ScanLog:
        """The first ``n`` scans."""
        return ScanLog(
            self.stamps[:n],
            self.odometry[:n],
            self.ranges[:n],
            self.angle_min,
            self.angle_increment,
            self.range_min,
            self.range_max,
            self.source,
            self.odometry_stream,
        )


def _to_ranges(values: np.ndarray, range_max_m: float) -> np.ndarray:
    # compared in float64: a reading beyond float32's range is no return, not an overflow
    r = np.asarray(values, dtype=np.float64)
    cap = min(float(range_max_m), float(np.finfo(np.float32).max))
    return np.where(r < cap, r, np.inf).astype(np.float32)


def _number(token: str, path: Path, lineno: int, what: str) -> float:
    try:
        v = float(token)
    except ValueError:
        raise LogFormatError(f"{path}:{lineno}: {what} is not a number: {token!r}") from None
    if not math.isfinite(v):
        raise LogFormatError(f"{path}:{lineno}: {what} is not finite: {token!r}")
    return v


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogFormatError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read: {exc.strerror}") from None


@dataclass(frozen=True)
class LaserGeometry:
    """What a log does not say about its scanner: where the first beam points, the field of
    view the beams split evenly, and the valid range (readings at or above ``range_max_m``
    mean no return)."""

    angle_min_deg: float = -90.0
    fov_deg: float = 180.0
    range_min_m: float = 0.0
    range_max_m: float = RANGE_MAX_M

    def log(self, **fields) -> ScanLog:
        """A :class:`ScanLog` of this geometry; ``fields`` hold ``stamps``, ``odometry``,
        ``ranges`` (raw, ``(N, M)``), ``source`` and optionally ``odometry_stream``."""
        raw = fields.pop("ranges")
        return ScanLog(
            ranges=_to_ranges(raw, self.range_max_m),
            angle_min=math.radians(self.angle_min_deg),
            angle_increment=math.radians(self.fov_deg) / raw.shape[1],
            range_min=self.range_min_m,
            range_max=self.range_max_m,
            **fields,
        )


def read_carmen(path: str | Path, geometry: LaserGeometry | None = None) -> ScanLog:
    """Read the ``FLASER`` scans and ``ODOM`` messages of a CARMEN log.

    The time of a scan is its ``ipc_timestamp``. All scans must have the same beam count.
    """
    geo = geometry if geometry is not None else LaserGeometry()
    p = Path(path)
    stamps: list[float] = []
    odom: list[tuple[float, float, float]] = []
    ranges: list[np.ndarray] = []
    stream: list[tuple[float, float, float, float]] = []
    n_beams: int | None = None
    for lineno, line in enumerate(_read_text(p).splitlines(), start=1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        kind = tok[0]
        if kind == "FLASER":
            if len(tok) < 2:
                raise LogFormatError(f"{p}:{lineno}: FLASER line without a beam count")
            try:
                n = int(tok[1])
            except ValueError:
                raise LogFormatError(
                    f"{p}:{lineno}: FLASER beam count is not an integer: {tok[1]!r}"
                ) from None
            if n < 1:
                raise LogFormatError(f"{p}:{lineno}: FLASER beam count must be >= 1, got {n}")
            need = 2 + n + 6 + 1
            if len(tok) < need:
                raise LogFormatError(
                    f"{p}:{lineno}: FLASER with {n} beams needs at least {need} fields "
                    f"(ranges, pose, odometry, timestamp), got {len(tok)}"
                )
            if n_beams is None:
                n_beams = n
            elif n != n_beams:
                raise LogFormatError(
                    f"{p}:{lineno}: FLASER has {n} beams, earlier scans had {n_beams}"
                )
            vals = [_number(t, p, lineno, f"field {i + 3}") for i, t in enumerate(tok[2:need])]
            r = np.array(vals[:n])
            if (r < 0).any():
                raise LogFormatError(f"{p}:{lineno}: FLASER has a negative range")
            ranges.append(r)
            ox, oy, oth = vals[n + 3 : n + 6]
            odom.append((ox, oy, oth))
            stamps.append(vals[n + 6])
        elif kind == "ODOM":
            if len(tok) < 8:
                raise LogFormatError(
                    f"{p}:{lineno}: ODOM needs x y theta tv rv accel timestamp, got "
                    f"{len(tok) - 1} fields"
                )
            v = [_number(t, p, lineno, f"field {i + 2}") for i, t in enumerate(tok[1:8])]
            stream.append((v[6], v[0], v[1], v[2]))
    if not ranges:
        raise LogFormatError(f"{p}: no FLASER lines (not a CARMEN laser log?)")
    return geo.log(
        stamps=np.array(stamps),
        odometry=np.array(odom, dtype=np.float64),
        ranges=np.stack(ranges),
        source=str(p),
        odometry_stream=np.array(stream, dtype=np.float64).reshape(-1, 4),
    )


def read_intel_json(path: str | Path, geometry: LaserGeometry | None = None) -> ScanLog:
    """Read a scan set ``{"map": {"<timestamp>": {"x", "y", "theta", "range": [...]}}}``
    (the Intel Research Lab files of ``shared/data/slam/intel``), sorted by time.

    The poses become the log's odometry (raw wheel odometry in ``*.raw_odometry.json``,
    GMapping's estimate in ``*.gmapping_poses.json``).
    """
    geo = geometry if geometry is not None else LaserGeometry()
    p = Path(path)
    text = _read_text(p)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LogFormatError(f"{p}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise LogFormatError(f"{p}: invalid JSON: {str(exc).split(';')[0]}") from None
    except RecursionError:
        raise LogFormatError(f"{p}: invalid JSON: nested too deeply") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("map"), dict):
        raise LogFormatError(f'{p}: expected an object with a "map" object of scans')
    entries = []
    n_beams: int | None = None
    for key, rec in doc["map"].items():
        where = f'{p}: map["{key}"]'
        try:
            t = float(key)
        except ValueError:
            raise LogFormatError(f"{where}: key is not a timestamp") from None
        if not math.isfinite(t):
            raise LogFormatError(f"{where}: key is not a finite timestamp")
        if not isinstance(rec, dict):
            raise LogFormatError(f"{where}: must be an object")
        pose = []
        for name in ("x", "y", "theta"):
            v = rec.get(name)
            if not is_finite_number(v):
                raise LogFormatError(
                    f"{where}.{name}: must be a finite number, got {short_repr(v)}"
                )
            pose.append(float(v))
        r = rec.get("range")
        if not isinstance(r, list) or not r:
            raise LogFormatError(f"{where}.range: must be a non-empty list of ranges")
        if not all(is_finite_number(v) for v in r):
            raise LogFormatError(f"{where}.range: holds a non-number or a non-finite value")
        arr = np.array(r, dtype=np.float64)
        if (arr < 0).any():
            raise LogFormatError(f"{where}.range: ranges must be finite and >= 0")
        if n_beams is None:
            n_beams = arr.size
        elif arr.size != n_beams:
            raise LogFormatError(f"{where}.range: {arr.size} beams, earlier scans had {n_beams}")
        entries.append((t, pose, arr))
    if not entries:
        raise LogFormatError(f'{p}: "map" holds no scans')
    entries.sort(key=lambda e: e[0])
    return geo.log(
        stamps=np.array([e[0] for e in entries]),
        odometry=np.array([e[1] for e in entries], dtype=np.float64),
        ranges=np.stack([e[2] for e in entries]),
        source=str(p),
    )


def read_log(path: str | Path, geometry: LaserGeometry | None = None) -> ScanLog:
    """A CARMEN log (``.log``, ``.clf``, or anything else) or a JSON scan set (``.json``)."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        return read_intel_json(p, geometry)
    return read_carmen(p, geometry)


@dataclass(frozen=True)
class Relation:
    """A ground-truth relation of Kuemmerle et al. 2009: the pose at ``t2`` in the frame of
    the pose at ``t1``, ``delta = [x, y, yaw]`` [m, m, rad]."""

    t1: float
    t2: float
    delta: tuple[float, float, float]


def read_relations(path: str | Path) -> list[Relation]:
    """Read ``t1 t2 x y z roll pitch yaw`` lines (blank lines and ``#`` comments skipped)."""
    p = Path(path)
    out = []
    for lineno, line in enumerate(_read_text(p).splitlines(), start=1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if len(tok) != 8:
            raise LogFormatError(
                f"{p}:{lineno}: a relation needs 8 fields (t1 t2 x y z roll pitch yaw), "
                f"got {len(tok)}"
            )
        names = ("t1", "t2", "x", "y", "z", "roll", "pitch", "yaw")
        v = [_number(t, p, lineno, n) for t, n in zip(tok, names, strict=True)]
        out.append(Relation(v[0], v[1], (v[2], v[3], v[7])))
    if not out:
        raise LogFormatError(f"{p}: no relations")
    return out


def write_trajectory(path: str | Path, stamps: np.ndarray, poses: np.ndarray) -> None:
    """Write ``t x y theta`` lines (``%.6f`` time, ``%.6f`` metres, ``%.8f`` radians)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    lines = ["# t x y theta  (hetnav trajectory: seconds, metres, radians)"]
    for t, (x, y, th) in zip(np.asarray(stamps), np.asarray(poses), strict=True):
        lines.append(f"{t:.6f} {x:.6f} {y:.6f} {th:.8f}")
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    tmp.replace(p)


def read_trajectory(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Stamps ``(N,)`` and poses ``(N, 3)`` from a trajectory: a ``t x y theta`` text file
    (:func:`write_trajectory`), or a JSON scan set (its poses)."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        log = read_intel_json(p)
        return log.stamps, log.odometry
    stamps, poses = [], []
    for lineno, line in enumerate(_read_text(p).splitlines(), start=1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if len(tok) != 4:
            raise LogFormatError(f"{p}:{lineno}: expected 't x y theta', got {len(tok)} fields")
        v = [_number(t, p, lineno, n) for t, n in zip(tok, ("t", "x", "y", "theta"), strict=True)]
        stamps.append(v[0])
        poses.append(v[1:])
    if not stamps:
        raise LogFormatError(f"{p}: no poses")
    return np.array(stamps), np.array(poses, dtype=np.float64)
