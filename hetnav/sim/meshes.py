"""Triangle meshes of the primitives, for rendering.

Every rendered surface is a mesh whose vertices hetnav knows, because PyBullet's tiny
renderer hangs when a vertex lies on the camera's eye plane (depth 0 along the optical axis,
to float32 precision): :class:`~hetnav.sim.sensors.Camera` checks all vertices before each
frame and nudges the eye along its axis when one is that close. PyBullet's own tessellation of
cylinders and spheres would hide vertices from that check.

Each mesh is ``(vertices (V, 3), normals (V, 3), uvs (V, 2), indices (3T,))`` in the part's
own frame, triangles counter-clockwise seen from outside; ``uvs`` are in metres divided by
``scale_m`` so textures tile at a fixed physical size.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Mesh", "box_mesh", "cylinder_mesh", "sphere_mesh", "transform_mesh"]

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

CYLINDER_SEGMENTS = 16
SPHERE_RINGS = 8


def box_mesh(hx: float, hy: float, hz: float, scale_m: float = 1.0) -> Mesh:
    """A box centred on the origin, six faces of four vertices each."""
    verts, norms, uvs, idx = [], [], [], []
    h = np.array([hx, hy, hz])
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_ax, v_ax = (axis + 1) % 3, (axis + 2) % 3
            if sign < 0:
                u_ax, v_ax = v_ax, u_ax  # keep the winding counter-clockwise from outside
            base = len(verts)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = n * h
                p[u_ax] = su * h[u_ax]
                p[v_ax] = sv * h[v_ax]
                verts.append(p)
                norms.append(n)
                uvs.append(((su + 1) * h[u_ax] / scale_m, (sv + 1) * h[v_ax] / scale_m))
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return _arrays(verts, norms, uvs, idx)


def cylinder_mesh(
    r: float, hz: float, scale_m: float = 1.0, segments: int = CYLINDER_SEGMENTS
) -> Mesh:
    """An upright cylinder of radius ``r`` and half-height ``hz``, centred on the origin."""
    verts, norms, uvs, idx = [], [], [], []
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    for k in range(segments):
        c0, s0, c1, s1 = math.cos(a[k]), math.sin(a[k]), math.cos(a[k + 1]), math.sin(a[k + 1])
        base = len(verts)
        for c, s, z in ((c0, s0, -hz), (c1, s1, -hz), (c1, s1, hz), (c0, s0, hz)):
            verts.append((r * c, r * s, z))
            norms.append((c, s, 0.0))
        u0, u1 = r * a[k] / scale_m, r * a[k + 1] / scale_m
        uvs += [(u0, 0.0), (u1, 0.0), (u1, 2 * hz / scale_m), (u0, 2 * hz / scale_m)]
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    for z, nz in ((hz, 1.0), (-hz, -1.0)):
        centre = len(verts)
        verts.append((0.0, 0.0, z))
        norms.append((0.0, 0.0, nz))
        uvs.append((0.0, 0.0))
        ring = []
        for k in range(segments):
            ring.append(len(verts))
            verts.append((r * math.cos(a[k]), r * math.sin(a[k]), z))
            norms.append((0.0, 0.0, nz))
            uvs.append((r * math.cos(a[k]) / scale_m, r * math.sin(a[k]) / scale_m))
        for k in range(segments):
            i, j = ring[k], ring[(k + 1) % segments]
            idx += [centre, i, j] if nz > 0 else [centre, j, i]
    return _arrays(verts, norms, uvs, idx)


def sphere_mesh(r: float, scale_m: float = 1.0, rings: int = SPHERE_RINGS) -> Mesh:
    """A UV sphere of radius ``r`` centred on the origin."""
    seg = 2 * rings
    verts, norms, uvs, idx = [], [], [], []
    for i in range(rings + 1):
        phi = math.pi * i / rings
        for j in range(seg + 1):
            th = 2.0 * math.pi * j / seg
            n = (math.sin(phi) * math.cos(th), math.sin(phi) * math.sin(th), math.cos(phi))
            verts.append(tuple(r * c for c in n))
            norms.append(n)
            uvs.append((r * th / scale_m, r * phi / scale_m))
    for i in range(rings):
        for j in range(seg):
            a = i * (seg + 1) + j
            b = a + seg + 1
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return _arrays(verts, norms, uvs, idx)


def transform_mesh(mesh: Mesh, R: np.ndarray, t: np.ndarray) -> Mesh:
    v, n, uv, i = mesh
    return v @ R.T + t, n @ R.T, uv, i


def _arrays(verts, norms, uvs, idx) -> Mesh:
    return (
        np.asarray(verts, float).reshape(-1, 3),
        np.asarray(norms, float).reshape(-1, 3),
        np.asarray(uvs, float).reshape(-1, 2),
        np.asarray(idx, np.int64),
    )
