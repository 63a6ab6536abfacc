"""ROS map_server maps: a YAML file beside a PGM (or PNG) image.

Semantics follow map_server: the YAML gives ``image``, ``resolution`` [m/cell], ``origin``
``[x, y, yaw]`` (world pose of the lower-left pixel), ``negate``, ``occupied_thresh``,
``free_thresh`` and ``mode`` (``trinary``, default, or ``scale``). A pixel value ``v`` becomes
``p = (255 - v) / 255`` (or ``v / 255`` with ``negate: 1``); in trinary mode ``p >
occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown. In scale mode
values in between keep their probability ``(p - free) / (occupied - free)``. Image row 0 is
the top of the map, so rows are flipped into the grid's ``[row=iy]`` order.

Every malformed input raises :class:`~hetnav.errors.MapFormatError`: one line naming the file
and what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hetnav.errors import MapFormatError
from hetnav.fileio import atomic_write
from hetnav.paths import PathEscape, resolve_inside
from hetnav.types import OccupancyGrid, Pose2D
from hetnav.values import is_finite_number, short_repr

__all__ = ["MapMeta", "read_map", "read_pgm", "write_map", "write_pgm"]

#: log-odds given to occupied / free cells read from a trinary map
LOG_ODDS_KNOWN = 4.0
MAX_MAP_CELLS = 10_000 * 10_000


@dataclass(frozen=True)
class MapMeta:
    """What a map's YAML said (kept so a map can be written back the way it was read)."""

    image: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


def _fail(path: Path | str, problem: str) -> MapFormatError:
    return MapFormatError(f"{path}: {problem}")


# -- PGM ------------------------------------------------------------------------------------
def read_pgm(path: str | Path) -> np.ndarray:
    """Read a binary (P5) or ASCII (P2) PGM into ``(H, W) uint8/uint16``, row 0 at the top."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise _fail(p, "no such file") from None
    except OSError as exc:
        raise _fail(p, f"cannot read: {exc.strerror}") from None
    if len(data) < 2 or data[:1] != b"P" or data[1:2] not in (b"2", b"5"):
        raise _fail(p, "not a PGM image (expected magic P5 or P2)")
    binary = data[1:2] == b"5"
    # header: magic, width, height, maxval, separated by whitespace with # comments
    fields: list[int] = []
    pos = 2
    n = len(data)
    while len(fields) < 3:
        while pos < n and data[pos : pos + 1].isspace():
            pos += 1
        if pos < n and data[pos : pos + 1] == b"#":
            while pos < n and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < n and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            raise _fail(p, "truncated or malformed PGM header")
        if pos - start > 9:
            raise _fail(p, f"PGM header number of {pos - start} digits is too large")
        fields.append(int(data[start:pos]))
    width, height, maxval = fields
    if width <= 0 or height <= 0:
        raise _fail(p, f"PGM size must be positive, got {width}x{height}")
    if width * height > MAX_MAP_CELLS:
        raise _fail(p, f"PGM of {width}x{height} is larger than {MAX_MAP_CELLS} cells")
    if not 0 < maxval < 65536:
        raise _fail(p, f"PGM maxval must be in 1..65535, got {maxval}")
    if binary:
        pos += 1  # exactly one whitespace byte after maxval
        bpp = 1 if maxval < 256 else 2
        need = width * height * bpp
        body = data[pos : pos + need]
        if len(body) < need:
            raise _fail(p, f"PGM data truncated: expected {need} bytes, found {len(body)}")
        dtype = np.uint8 if bpp == 1 else np.dtype(">u2")
        img = np.frombuffer(body, dtype=dtype).reshape(height, width)
    else:
        try:
            vals = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError:
            raise _fail(p, "ASCII PGM data holds a non-integer") from None
        if vals.size < width * height:
            raise _fail(
                p, f"PGM data truncated: expected {width * height} values, found {vals.size}"
            )
        img = vals[: width * height].reshape(height, width)
    if img.max(initial=0) > maxval:
        raise _fail(p, f"PGM value {int(img.max())} exceeds maxval {maxval}")
    if maxval != 255:
        img = np.round(img.astype(np.float64) * (255.0 / maxval))
    return np.asarray(img, dtype=np.uint8)


def write_pgm(path: str | Path, img: np.ndarray) -> None:
    """Write ``(H, W) uint8`` as binary PGM (row 0 at the top), atomically."""
    a = np.ascontiguousarray(img, dtype=np.uint8)
    header = f"P5\n# written by hetnav\n{a.shape[1]} {a.shape[0]}\n255\n".encode("ascii")
    atomic_write(path, header + a.tobytes())


def _read_image(path: Path) -> np.ndarray:
    if path.suffix.lower() in (".pgm", ".pnm"):
        return read_pgm(path)
    if not path.exists():
        raise _fail(path, "no such file")
    if not path.is_file():
        raise _fail(path, "is a folder, not an image")
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise _fail(path, "not a readable image (PGM, PNG or BMP)")
    if img.ndim == 3:
        # map_server averages the colour channels (an alpha channel is ignored)
        img = img[..., :3].mean(axis=2)
    if img.dtype == np.uint16:
        img = img / 257.0
    return np.round(img).astype(np.uint8)


# -- YAML -----------------------------------------------------------------------------------
def _number(meta: dict[str, Any], key: str, path: Path) -> float:
    if key not in meta:
        raise _fail(path, f"missing key '{key}'")
    v = meta[key]
    if not is_finite_number(v):
        raise _fail(path, f"'{key}' must be a finite number, got {short_repr(v)}")
    return float(v)


def _read_meta(path: Path) -> MapMeta:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except UnicodeDecodeError as exc:
        raise _fail(path, f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise _fail(path, f"cannot read: {exc.strerror}") from None
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise _fail(path, f"invalid YAML{where}: {problem}") from None
    except RecursionError:
        raise _fail(path, "invalid YAML: nested too deeply") from None
    if not isinstance(meta, dict):
        raise _fail(path, "must be a YAML mapping with keys image, resolution, origin, ...")
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise _fail(path, "missing or non-string key 'image'")
    resolution = _number(meta, "resolution", path)
    if resolution <= 0:
        raise _fail(path, f"'resolution' must be > 0, got {resolution:g}")
    origin = meta.get("origin")
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(is_finite_number(v) for v in origin)
    ):
        raise _fail(
            path, f"'origin' must be a list [x, y, yaw] of finite numbers, got {short_repr(origin)}"
        )
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise _fail(path, f"'negate' must be 0 or 1, got {short_repr(negate)}")
    occ = _number(meta, "occupied_thresh", path)
    free = _number(meta, "free_thresh", path)
    if not 0.0 <= free < occ <= 1.0:
        raise _fail(path, f"need 0 <= free_thresh < occupied_thresh <= 1, got {free:g} and {occ:g}")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise _fail(path, f"'mode' must be trinary or scale, got {short_repr(mode)}")
    return MapMeta(
        image=image,
        resolution=resolution,
        origin=(float(origin[0]), float(origin[1]), float(origin[2])),
        negate=bool(negate),
        occupied_thresh=occ,
        free_thresh=free,
        mode=str(mode),
    )


def read_map(yaml_path: str | Path) -> tuple[OccupancyGrid, MapMeta]:
    """Read a map_server map; returns the grid (log-odds) and the YAML's metadata.

    Trinary: occupied cells get ``+LOG_ODDS_KNOWN``, free ``-LOG_ODDS_KNOWN``, unknown 0.
    Scale: cells between the thresholds get the log-odds of their scaled probability.
    ``image`` is taken relative to the YAML's folder (as map_server does) and must stay in
    it: an absolute path, ``..`` out of the folder or a symlink pointing out is an error.
    """
    path = Path(yaml_path)
    meta = _read_meta(path)
    if abs(meta.origin[2]) > 1e-9:
        raise _fail(path, f"a rotated origin (yaw {meta.origin[2]:g}) is not supported")
    try:  # like a world file's references: the image lies beside the YAML, never elsewhere
        img_path = resolve_inside(meta.image, path.parent)
    except PathEscape as exc:
        raise _fail(path, f"'image' {exc}") from None
    img = _read_image(img_path)
    v = img.astype(np.float64)
    p = v / 255.0 if meta.negate else (255.0 - v) / 255.0
    lo = np.zeros(p.shape, dtype=np.float32)
    occ = p > meta.occupied_thresh
    free = p < meta.free_thresh
    lo[occ] = LOG_ODDS_KNOWN
    lo[free] = -LOG_ODDS_KNOWN
    if meta.mode == "scale":
        mid = ~(occ | free)
        q = (p[mid] - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh)
        q = np.clip(q, 1e-3, 1 - 1e-3)
        lo[mid] = np.log(q / (1 - q)).astype(np.float32)
    grid = OccupancyGrid(np.flipud(lo).copy(), meta.resolution, Pose2D(*meta.origin[:2], 0.0))
    return grid, meta


def _unknown_value(occupied_thresh: float, free_thresh: float) -> int:
    """map_saver's 205 for unknown, or, where the thresholds would read 205 back as free or
    occupied, the pixel value nearest the middle of the unknown band."""

    def p(v: int) -> float:
        return (255.0 - v) / 255.0

    if free_thresh <= p(205) <= occupied_thresh:
        return 205
    mid = int(round(255.0 * (1.0 - 0.5 * (occupied_thresh + free_thresh))))
    if not free_thresh <= p(mid) <= occupied_thresh:
        raise ValueError(
            f"no 8-bit value reads back as unknown between free_thresh {free_thresh} "
            f"and occupied_thresh {occupied_thresh}"
        )
    return mid


def write_map(
    grid: OccupancyGrid,
    yaml_path: str | Path,
    *,
    mode: str = "trinary",
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> Path:
    """Write ``grid`` as ``<stem>.pgm`` + YAML; returns the YAML path. Both files are written
    atomically.

    Trinary mode uses map_saver's values: 0 occupied, 254 free, 205 unknown (or the value
    nearest the middle of the unknown band where thresholds would read 205 as known). Scale
    mode writes each cell's probability so that :func:`read_map` (and map_server) read the
    same probability back, to 8-bit precision; unknown cells (log-odds 0) come back as 0.
    """
    if mode not in ("trinary", "scale"):
        raise ValueError(f"mode must be trinary or scale, got {mode!r}")
    if not 0.0 < free_thresh < occupied_thresh < 1.0:
        raise ValueError(
            f"need 0 < free_thresh < occupied_thresh < 1, got {free_thresh} and {occupied_thresh}"
        )
    path = Path(yaml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pgm = path.with_suffix(".pgm")
    if mode == "trinary":
        t = grid.trinary(occupied_thresh, free_thresh)
        img = np.full(t.shape, _unknown_value(occupied_thresh, free_thresh), dtype=np.uint8)
        img[t == 1] = 0
        img[t == 0] = 254 if 1.0 / 255.0 < free_thresh else 255
    else:
        # the inverse of the reader: a cell of probability q is written at
        # p = free + q (occupied - free), which map_server's scale mode reads back as q
        q = grid.probabilities().astype(np.float64)
        p = free_thresh + q * (occupied_thresh - free_thresh)
        img = np.clip(np.round(255.0 * (1.0 - p)), 0, 255).astype(np.uint8)
    write_pgm(pgm, np.flipud(img))
    text = (
        f"image: {pgm.name}\n"
        f"mode: {mode}\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{grid.origin.x!r}, {grid.origin.y!r}, 0.0]\n"
        f"negate: 0\n"
        f"occupied_thresh: {occupied_thresh!r}\n"
        f"free_thresh: {free_thresh!r}\n"
    )
    atomic_write(path, text)
    return path
