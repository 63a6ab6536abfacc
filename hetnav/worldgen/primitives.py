"""Geometric primitives a world is made of, and exact 2D queries on them.

Every body of a world (walls and the parts of each obstacle) decomposes into upright
primitives: yaw-rotated boxes, vertical cylinders and spheres. The same primitives build the
PyBullet scene, rasterise ground-truth occupancy grids for any height band, and give the
robot's ground-truth clearance, so there is one geometry and no sensor in the loop.

A height band ``[z_lo, z_hi]`` cuts each primitive into a 2D shape: a rotated rectangle for a
box, a disc for a cylinder, and for a sphere the disc of its widest cross-section inside the
band. A vertical cylinder (the robot) meets a primitive in 3D exactly when, in the band of its
own height, its disc meets that 2D shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["BOX", "CYLINDER", "SPHERE", "PrimitiveSet", "Shapes2D"]

BOX, CYLINDER, SPHERE = 0, 1, 2


@dataclass(frozen=True)
class Shapes2D:
    """2D cut of primitives: rotated rectangles (``kind == BOX``) and discs (``CYLINDER``).

    All arrays are ``(S,) float64`` except ``kind``/``owner`` ``(S,) int``. A disc uses ``hx``
    as its radius. ``owner`` is -1 for walls, the obstacle index otherwise.
    """

    kind: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    yaw: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    owner: np.ndarray

    def __len__(self) -> int:
        return int(self.kind.size)

    @cached_property
    def _rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(1, S)`` rows of ``cos(yaw)``, ``sin(yaw)`` and the box mask, which every
        distance and ray query needs: computed once (the arrays are not to change after
        construction)."""
        return np.cos(self.yaw)[None, :], np.sin(self.yaw)[None, :], (self.kind == BOX)[None, :]

    def select(self, mask: np.ndarray) -> Shapes2D:
        return Shapes2D(*(getattr(self, f)[mask] for f in _SHAPE_FIELDS))

    def bounds(self) -> np.ndarray:
        """``(S, 4)`` axis-aligned bounds ``[x_min, y_min, x_max, y_max]`` of each shape."""
        c, s = np.abs(np.cos(self.yaw)), np.abs(np.sin(self.yaw))
        is_box = self.kind == BOX
        ex = np.where(is_box, c * self.hx + s * self.hy, self.hx)
        ey = np.where(is_box, s * self.hx + c * self.hy, self.hx)
        return np.stack([self.cx - ex, self.cy - ey, self.cx + ex, self.cy + ey], axis=-1)

    def signed_distance(self, pts: np.ndarray, *, chunk: int = 4096) -> np.ndarray:
        """Signed distance [m] from points ``(N, 2)`` to the nearest shape (negative inside).

        Returns ``(N,) float64``; ``inf`` when there are no shapes.
        """
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        out = np.full(pts.shape[0], np.inf)
        if len(self) == 0:
            return out
        for i in range(0, pts.shape[0], chunk):
            out[i : i + chunk] = self.signed_distance_each(pts[i : i + chunk]).min(axis=1)
        return out

    def signed_distance_each(self, pts: np.ndarray) -> np.ndarray:
        """``(N, S)`` signed distance from every point to every shape."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        dx = pts[:, None, 0] - self.cx[None, :]
        dy = pts[:, None, 1] - self.cy[None, :]
        c, s, is_box = self._rows
        qx = np.abs(c * dx + s * dy) - self.hx[None, :]
        qy = np.abs(-s * dx + c * dy) - self.hy[None, :]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        box_d = outside + inside
        disc_d = np.hypot(dx, dy) - self.hx[None, :]
        return np.where(is_box, box_d, disc_d)

    def ray_distance(self, origin: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Exact distance [m] along rays from ``origin (2,)`` at ``angles (B,)`` [rad] to the
        first shape they enter (``inf`` for a miss; 0 for an origin inside a shape)."""
        o = np.asarray(origin, dtype=np.float64)
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        out = np.full(a.size, np.inf)
        if len(self) == 0 or a.size == 0:
            return out
        dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
        px, py = o[0] - self.cx[None, :], o[1] - self.cy[None, :]
        # discs: |p + t d|^2 = r^2
        b = px * dx + py * dy
        cc = px * px + py * py - self.hx[None, :] ** 2
        disc = b * b - cc
        sq = np.sqrt(np.maximum(disc, 0.0))
        t_disc = np.where(cc <= 0, 0.0, -b - sq)
        t_disc = np.where((disc >= 0) & (t_disc >= 0), t_disc, np.inf)
        # boxes: slabs in the box frame
        c, s, is_box = self._rows
        lx, ly = c * px + s * py, -s * px + c * py
        ux, uy = c * dx + s * dy, -s * dx + c * dy
        # a subnormal direction component overflows to inf: a ray parallel to those sides
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t1x, t2x = (-self.hx - lx) / ux, (self.hx - lx) / ux
            t1y, t2y = (-self.hy - ly) / uy, (self.hy - ly) / uy
        inside_x = np.abs(lx) <= self.hx
        inside_y = np.abs(ly) <= self.hy
        tminx = np.where(ux == 0, np.where(inside_x, -np.inf, np.inf), np.minimum(t1x, t2x))
        tmaxx = np.where(ux == 0, np.where(inside_x, np.inf, -np.inf), np.maximum(t1x, t2x))
        tminy = np.where(uy == 0, np.where(inside_y, -np.inf, np.inf), np.minimum(t1y, t2y))
        tmaxy = np.where(uy == 0, np.where(inside_y, np.inf, -np.inf), np.maximum(t1y, t2y))
        tin = np.maximum(tminx, tminy)
        tout = np.minimum(tmaxx, tmaxy)
        t_box = np.where((tin <= tout) & (tout >= 0), np.maximum(tin, 0.0), np.inf)
        t = np.where(is_box, t_box, t_disc)
        return t.min(axis=1)

    def overlaps(self, other: Shapes2D, k: int, tol: float = 0.0) -> np.ndarray:
        """``(S,) bool``: which of these shapes overlap shape ``k`` of ``other`` by more than
        ``tol`` [m] (exact: separating axes for box pairs, distances for discs)."""
        ok, ocx, ocy = other.kind[k], other.cx[k], other.cy[k]
        oyaw, ohx, ohy = other.yaw[k], other.hx[k], other.hy[k]
        if ok != BOX:
            return self.signed_distance_each(np.array([[ocx, ocy]]))[0] < ohx - tol
        single = Shapes2D(*(np.array([v]) for v in (ok, ocx, ocy, oyaw, ohx, ohy, -1)))
        out = np.zeros(len(self), dtype=bool)
        discs = self.kind != BOX
        if discs.any():
            d = single.signed_distance_each(np.stack([self.cx[discs], self.cy[discs]], -1))
            out[discs] = d[:, 0] < self.hx[discs] - tol
        boxes = ~discs
        if boxes.any():
            out[boxes] = _box_box_overlap(
                self.cx[boxes],
                self.cy[boxes],
                self.yaw[boxes],
                self.hx[boxes],
                self.hy[boxes],
                ocx,
                ocy,
                oyaw,
                ohx,
                ohy,
                tol,
            )
        return out

    def rasterize(
        self, x0: float, y0: float, resolution: float, width: int, height: int
    ) -> np.ndarray:
        """Cells ``(height, width)`` of a grid (lower-left corner ``(x0, y0)``, rows = y) that
        any shape intersects (exact square-vs-shape test, so thin legs are never lost)."""
        out = np.zeros((height, width), dtype=bool)
        if len(self) == 0:
            return out
        h = resolution / 2.0
        b = self.bounds()
        for k in range(len(self)):
            ix0 = max(int(np.floor((b[k, 0] - x0) / resolution)), 0)
            iy0 = max(int(np.floor((b[k, 1] - y0) / resolution)), 0)
            ix1 = min(int(np.floor((b[k, 2] - x0) / resolution)) + 1, width)
            iy1 = min(int(np.floor((b[k, 3] - y0) / resolution)) + 1, height)
            if ix0 >= ix1 or iy0 >= iy1:
                continue
            xs = x0 + (np.arange(ix0, ix1) + 0.5) * resolution
            ys = y0 + (np.arange(iy0, iy1) + 0.5) * resolution
            px, py = np.meshgrid(xs - self.cx[k], ys - self.cy[k])
            if self.kind[k] == BOX:
                c, s = np.cos(self.yaw[k]), np.sin(self.yaw[k])
                # separating axis test: world axes, then the box's own axes
                ex = abs(c) * self.hx[k] + abs(s) * self.hy[k]
                ey = abs(s) * self.hx[k] + abs(c) * self.hy[k]
                hit = (np.abs(px) <= ex + h) & (np.abs(py) <= ey + h)
                proj = h * (abs(c) + abs(s))
                hit &= np.abs(c * px + s * py) <= self.hx[k] + proj
                hit &= np.abs(-s * px + c * py) <= self.hy[k] + proj
            else:
                qx = np.maximum(np.abs(px) - h, 0.0)
                qy = np.maximum(np.abs(py) - h, 0.0)
                hit = qx * qx + qy * qy <= self.hx[k] ** 2
            out[iy0:iy1, ix0:ix1] |= hit
        return out


_SHAPE_FIELDS = ("kind", "cx", "cy", "yaw", "hx", "hy", "owner")


def _box_box_overlap(cx, cy, yaw, hx, hy, ocx, ocy, oyaw, ohx, ohy, tol) -> np.ndarray:
    """Separating-axis test of boxes ``(S,)`` against one box; overlap deeper than ``tol``."""
    dx, dy = ocx - cx, ocy - cy
    ax = [np.cos(yaw), np.sin(yaw)]
    ay = [-np.sin(yaw), np.cos(yaw)]
    bx = [np.cos(oyaw), np.sin(oyaw)]
    by = [-np.sin(oyaw), np.cos(oyaw)]
    ok = np.ones(np.shape(cx), dtype=bool)
    for u in (
        ax,
        ay,
        [np.full_like(cx, bx[0]), np.full_like(cx, bx[1])],
        [np.full_like(cx, by[0]), np.full_like(cx, by[1])],
    ):
        ra = hx * np.abs(ax[0] * u[0] + ax[1] * u[1]) + hy * np.abs(ay[0] * u[0] + ay[1] * u[1])
        rb = ohx * np.abs(bx[0] * u[0] + bx[1] * u[1]) + ohy * np.abs(by[0] * u[0] + by[1] * u[1])
        dist = np.abs(dx * u[0] + dy * u[1])
        ok &= dist < ra + rb - tol
    return ok


@dataclass(frozen=True)
class PrimitiveSet:
    """Upright 3D primitives as parallel arrays ``(P,)``.

    kind : BOX, CYLINDER or SPHERE
    cx, cy, cz : centre [m]
    yaw : rotation about z [rad] (boxes)
    hx, hy, hz : half extents; a cylinder has radius ``hx`` (= ``hy``) and half-height ``hz``;
        a sphere has radius ``hx`` (= ``hy`` = ``hz``)
    owner : -1 for walls, else the index of the obstacle in the world spec
    rgba : (P, 4) colour
    """

    kind: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    cz: np.ndarray
    yaw: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    hz: np.ndarray
    owner: np.ndarray
    rgba: np.ndarray

    def __len__(self) -> int:
        return int(self.kind.size)

    @classmethod
    def empty(cls) -> PrimitiveSet:
        z = np.zeros(0)
        return cls(z.astype(int), z, z, z, z, z, z, z, z.astype(int), np.zeros((0, 4)))

    @classmethod
    def from_rows(cls, rows: list[tuple]) -> PrimitiveSet:
        """Rows ``(kind, cx, cy, cz, yaw, hx, hy, hz, owner, (r, g, b, a))``."""
        if not rows:
            return cls.empty()
        cols = list(zip(*rows, strict=True))
        f = [np.asarray(c, dtype=np.float64) for c in cols[1:8]]
        return cls(
            np.asarray(cols[0], dtype=np.int64),
            *f,
            np.asarray(cols[8], dtype=np.int64),
            np.asarray(cols[9], dtype=np.float64).reshape(-1, 4),
        )

    @staticmethod
    def concat(sets: list[PrimitiveSet]) -> PrimitiveSet:
        sets = [s for s in sets if len(s)]
        if not sets:
            return PrimitiveSet.empty()
        return PrimitiveSet(
            *(
                np.concatenate([getattr(s, f) for s in sets])
                for f in ("kind", "cx", "cy", "cz", "yaw", "hx", "hy", "hz", "owner", "rgba")
            )
        )

    def select(self, mask: np.ndarray) -> PrimitiveSet:
        return PrimitiveSet(
            *(
                getattr(self, f)[mask]
                for f in ("kind", "cx", "cy", "cz", "yaw", "hx", "hy", "hz", "owner", "rgba")
            )
        )

    @property
    def z_lo(self) -> np.ndarray:
        return self.cz - self.hz

    @property
    def z_hi(self) -> np.ndarray:
        return self.cz + self.hz

    def band(self, z_lo: float, z_hi: float) -> Shapes2D:
        """The 2D cut of every primitive that reaches into ``[z_lo, z_hi]`` (closed band)."""
        keep = (self.z_hi >= z_lo) & (self.z_lo <= z_hi)
        p = self.select(keep)
        radius = p.hx.copy()
        sph = p.kind == SPHERE
        if np.any(sph):
            # widest cross-section of the sphere inside the band
            gap = np.maximum(np.maximum(z_lo - p.cz[sph], p.cz[sph] - z_hi), 0.0)
            radius[sph] = np.sqrt(np.maximum(p.hx[sph] ** 2 - gap**2, 0.0))
        kind2 = np.where(p.kind == BOX, BOX, CYLINDER)
        return Shapes2D(
            kind=kind2,
            cx=p.cx,
            cy=p.cy,
            yaw=np.where(p.kind == BOX, p.yaw, 0.0),
            hx=np.where(p.kind == BOX, p.hx, radius),
            hy=np.where(p.kind == BOX, p.hy, radius),
            owner=p.owner,
        )
