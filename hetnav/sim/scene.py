"""Build a :class:`~hetnav.worldgen.spec.WorldSpec` into a PyBullet client.

* floor: one textured quad (label ``road``) with a thin collision box under it;
* walls: triangle meshes with tiled texture coordinates (label ``wall``), visual and
  collision (static concave trimesh), chunked below PyBullet's vertex limit;
* obstacles: one body each, a compound of its primitives (label ``obstacle``); each body maps
  to its obstacle's index so camera frames carry instance masks.

The robot itself is not a body: it moves kinematically and its sensors are placed from its
pose, so no sensor ever sees or hits the robot.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import cv2
import numpy as np

from hetnav.geometry import rot_z
from hetnav.sim.client import BulletClient, p
from hetnav.sim.meshes import box_mesh, cylinder_mesh, sphere_mesh, transform_mesh
from hetnav.types import Label
from hetnav.worldgen.obstacles import obstacle_primitives
from hetnav.worldgen.primitives import BOX, CYLINDER
from hetnav.worldgen.spec import Obstacle, TextureSpec, Wall, WorldSpec
from hetnav.worldgen.textures import render_texture, texture_key

__all__ = ["Scene"]

MAX_MESH_VERTICES = 32_768
FLOOR_THICKNESS_M = 0.05


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _wall_faces(w: Wall, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices ``(20, 3)``, uvs ``(20, 2)``, normals ``(20, 3)``, indices ``(30,)`` of a wall's
    four sides and top, counter-clockwise seen from outside."""
    dx, dy = w.x1 - w.x0, w.y1 - w.y0
    L = math.hypot(dx, dy)
    ux, uy = dx / L, dy / L  # along
    nx, ny = -uy, ux  # left normal
    t = w.thickness / 2
    h = w.height
    a = np.array([w.x0, w.y0])
    b = np.array([w.x1, w.y1])
    n = np.array([nx, ny])
    c = [a - n * t, b - n * t, b + n * t, a + n * t]  # footprint corners, CCW from above
    verts, uvs, norms, idx = [], [], [], []

    def quad(p0, p1, p2, p3, normal, uv) -> None:
        base = len(verts)
        verts.extend([p0, p1, p2, p3])
        uvs.extend(uv)
        norms.extend([normal] * 4)
        idx.extend([base, base + 1, base + 2, base, base + 2, base + 3])

    for k in range(4):
        p0, p1 = c[k], c[(k + 1) % 4]
        edge = p1 - p0
        el = float(np.linalg.norm(edge))
        normal = (edge[1] / el, -edge[0] / el, 0.0)  # outward for a CCW footprint
        quad(
            (p0[0], p0[1], 0.0),
            (p1[0], p1[1], 0.0),
            (p1[0], p1[1], h),
            (p0[0], p0[1], h),
            normal,
            [(0, 0), (el / scale, 0), (el / scale, h / scale), (0, h / scale)],
        )
    quad(
        (c[0][0], c[0][1], h),
        (c[1][0], c[1][1], h),
        (c[2][0], c[2][1], h),
        (c[3][0], c[3][1], h),
        (0.0, 0.0, 1.0),
        [(0, 0), (L / scale, 0), (L / scale, 2 * t / scale), (0, 2 * t / scale)],
    )
    return (
        np.asarray(verts, float),
        np.asarray(uvs, float),
        np.asarray(norms, float),
        np.asarray(idx, int),
    )


class Scene:
    """The bodies of one world in one client, with label and instance lookup tables."""

    def __init__(self, client: BulletClient, spec: WorldSpec) -> None:
        self.client = client
        self.spec = spec
        self._textures: dict[str, int] = {}
        self._labels: dict[int, int] = {}
        self._instances: dict[int, int] = {}
        self.obstacle_bodies: dict[int, int] = {}  # obstacle index -> body uid
        self._lut_label = np.zeros(0, np.uint8)
        self._lut_instance = np.zeros(0, np.int32)
        self._vertices: dict[tuple[str, int], np.ndarray] = {}
        self._local_vertices: dict[int, np.ndarray] = {}
        self._all_vertices: np.ndarray | None = None
        self._build_floor()
        self._build_walls()
        for i, o in enumerate(spec.obstacles):
            self.add_obstacle(o, i)

    # -- textures ---------------------------------------------------------------------------
    def texture(self, t: TextureSpec) -> int:
        key = texture_key(t)
        if key not in self._textures:
            # PyBullet loads a texture only from a file, and keeps it in memory once loaded:
            # the file lives just for the call, so nothing is left behind in the temporary
            # folder by a process that never closes its scene (a pool worker, a killed run)
            with tempfile.TemporaryDirectory(prefix="hetnav-tex-") as tmp:
                path = Path(tmp) / f"{key}.png"
                cv2.imwrite(str(path), render_texture(t)[:, :, ::-1])
                self._textures[key] = self.client.call(p.loadTexture, str(path))
        return self._textures[key]

    # -- static bodies ----------------------------------------------------------------------
    def _register(self, uid: int, label: Label, instance: int = -1) -> None:
        self._labels[uid] = int(label)
        self._instances[uid] = int(instance)
        n = max(self._labels) + 2
        lut_l = np.full(n, Label.VOID, np.uint8)
        lut_i = np.full(n, -1, np.int32)
        for u, lab in self._labels.items():
            lut_l[u] = lab
            lut_i[u] = self._instances[u]
        self._lut_label, self._lut_instance = lut_l, lut_i

    def _build_floor(self) -> None:
        e = self.spec.extent
        s = self.spec.floor_texture.scale_m
        verts = [
            [e.x_min, e.y_min, 0.0],
            [e.x_max, e.y_min, 0.0],
            [e.x_max, e.y_max, 0.0],
            [e.x_min, e.y_max, 0.0],
        ]
        uvs = [
            [e.x_min / s, e.y_min / s],
            [e.x_max / s, e.y_min / s],
            [e.x_max / s, e.y_max / s],
            [e.x_min / s, e.y_max / s],
        ]
        vis = self.client.call(
            p.createVisualShape,
            p.GEOM_MESH,
            vertices=verts,
            indices=[0, 1, 2, 0, 2, 3],
            uvs=uvs,
            normals=[[0, 0, 1]] * 4,
        )
        self._vertices[("floor", 0)] = np.asarray(verts, dtype=np.float64)
        sx, sy = e.size
        cx, cy = (e.x_min + e.x_max) / 2, (e.y_min + e.y_max) / 2
        col = self.client.call(
            p.createCollisionShape,
            p.GEOM_BOX,
            halfExtents=[sx / 2, sy / 2, FLOOR_THICKNESS_M / 2],
            collisionFramePosition=[cx, cy, -FLOOR_THICKNESS_M / 2],
        )
        uid = self.client.call(p.createMultiBody, 0, col, vis, [0, 0, 0])
        self.client.call(
            p.changeVisualShape,
            uid,
            -1,
            textureUniqueId=self.texture(self.spec.floor_texture),
            rgbaColor=[1, 1, 1, 1],
        )
        self._register(uid, Label.ROAD)

    def _build_walls(self) -> None:
        scale = self.spec.wall_texture.scale_m
        tex = self.texture(self.spec.wall_texture)
        chunk: list[tuple] = []
        count = 0
        for w in self.spec.walls:
            faces = _wall_faces(w, scale)
            if count + len(faces[0]) > MAX_MESH_VERTICES:
                self._wall_body(chunk, tex)
                chunk, count = [], 0
            chunk.append(faces)
            count += len(faces[0])
        if chunk:
            self._wall_body(chunk, tex)

    def _wall_body(self, chunk: list[tuple], tex: int) -> None:
        verts, uvs, norms, idx = [], [], [], []
        base = 0
        for v, uv, nrm, ix in chunk:
            verts.append(v)
            uvs.append(uv)
            norms.append(nrm)
            idx.append(ix + base)
            base += len(v)
        vertices = np.concatenate(verts).tolist()
        indices = np.concatenate(idx).tolist()
        vis = self.client.call(
            p.createVisualShape,
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            uvs=np.concatenate(uvs).tolist(),
            normals=np.concatenate(norms).tolist(),
        )
        col = self.client.call(
            p.createCollisionShape,
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
        )
        uid = self.client.call(p.createMultiBody, 0, col, vis, [0, 0, 0])
        self.client.call(p.changeVisualShape, uid, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])
        self._register(uid, Label.WALL)
        self._vertices[("walls", uid)] = np.asarray(vertices, dtype=np.float64)

    # -- obstacles --------------------------------------------------------------------------
    def add_obstacle(self, o: Obstacle, index: int) -> int:
        """Create obstacle ``o`` as a body labelled ``obstacle``, instance ``index``.

        Collision: a compound of the exact primitives (what the LiDAR's rays hit). Visual:
        one mesh per part (:mod:`hetnav.sim.meshes`), the first as the base and the others as
        fixed links, so every rendered vertex is known to the camera's eye-plane check.
        """
        prims = obstacle_primitives(o, index)
        c, s = math.cos(-o.yaw), math.sin(-o.yaw)
        scale = o.texture.scale_m if o.texture is not None else 1.0
        types, half, radii, lengths, pos, orn = [], [], [], [], [], []
        visuals: list[int] = []
        local_meshes = []
        for k in range(len(prims)):
            dx, dy = prims.cx[k] - o.x, prims.cy[k] - o.y
            lp = [c * dx - s * dy, s * dx + c * dy, prims.cz[k]]
            lyaw = prims.yaw[k] - o.yaw
            pos.append(lp)
            orn.append(_yaw_quat(lyaw))
            hx, hy, hz = prims.hx[k], prims.hy[k], prims.hz[k]
            if prims.kind[k] == BOX:
                types.append(p.GEOM_BOX)
                half.append([hx, hy, hz])
                radii.append(0.0)
                lengths.append(0.0)
                mesh = box_mesh(hx, hy, hz, scale)
            elif prims.kind[k] == CYLINDER:
                types.append(p.GEOM_CYLINDER)
                half.append([0.0, 0.0, 0.0])
                radii.append(hx)
                lengths.append(2 * hz)
                mesh = cylinder_mesh(hx, hz, scale)
            else:
                types.append(p.GEOM_SPHERE)
                half.append([0.0, 0.0, 0.0])
                radii.append(hx)
                lengths.append(0.0)
                mesh = sphere_mesh(hx, scale)
            # bake the part's pose into its mesh: links then sit at the body origin
            mesh = transform_mesh(mesh, rot_z(lyaw), np.asarray(lp))
            local_meshes.append(mesh)
            v, n, uv, ix = mesh
            visuals.append(
                self.client.call(
                    p.createVisualShape,
                    p.GEOM_MESH,
                    vertices=v.tolist(),
                    indices=ix.tolist(),
                    normals=n.tolist(),
                    uvs=uv.tolist(),
                    rgbaColor=prims.rgba[k].tolist(),
                )
            )
        col = self.client.call(
            p.createCollisionShapeArray,
            types,
            halfExtents=half,
            radii=radii,
            lengths=lengths,
            collisionFramePositions=pos,
            collisionFrameOrientations=orn,
        )
        n_links = len(visuals) - 1
        uid = self.client.call(
            p.createMultiBody,
            0,
            col,
            visuals[0],
            [o.x, o.y, 0.0],
            _yaw_quat(o.yaw),
            linkMasses=[0.0] * n_links,
            linkCollisionShapeIndices=[-1] * n_links,
            linkVisualShapeIndices=visuals[1:],
            linkPositions=[[0, 0, 0]] * n_links,
            linkOrientations=[[0, 0, 0, 1]] * n_links,
            linkInertialFramePositions=[[0, 0, 0]] * n_links,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n_links,
            linkParentIndices=[0] * n_links,
            linkJointTypes=[p.JOINT_FIXED] * n_links,
            linkJointAxis=[[0, 0, 1]] * n_links,
        )
        if o.texture is not None:
            tex = self.texture(o.texture)
            for link in range(-1, n_links):
                self.client.call(p.changeVisualShape, uid, link, textureUniqueId=tex)
        self._register(uid, Label.OBSTACLE, index)
        self.obstacle_bodies[index] = uid
        self._local_vertices[index] = np.concatenate([m[0] for m in local_meshes])
        self._set_obstacle_vertices(index, o.x, o.y, o.yaw)
        return uid

    def _set_obstacle_vertices(self, index: int, x: float, y: float, yaw: float) -> None:
        self._vertices[("obstacle", index)] = self._local_vertices[index] @ rot_z(yaw).T + [
            x,
            y,
            0.0,
        ]
        self._all_vertices = None

    def vertices(self) -> np.ndarray:
        """``(V, 3)`` world coordinates of every rendered vertex."""
        if self._all_vertices is None:
            self._all_vertices = np.concatenate(list(self._vertices.values()))
        return self._all_vertices

    def remove_obstacle(self, index: int) -> None:
        uid = self.obstacle_bodies.pop(index)
        self.client.call(p.removeBody, uid)
        self._vertices.pop(("obstacle", index), None)
        self._local_vertices.pop(index, None)
        self._all_vertices = None
        self._labels.pop(uid, None)
        self._instances.pop(uid, None)
        if uid < len(self._lut_label):
            self._lut_label[uid] = Label.VOID
            self._lut_instance[uid] = -1

    def move_obstacle(self, index: int, x: float, y: float, yaw: float) -> None:
        self.client.call(
            p.resetBasePositionAndOrientation,
            self.obstacle_bodies[index],
            [x, y, 0.0],
            _yaw_quat(yaw),
        )
        self._set_obstacle_vertices(index, x, y, yaw)

    # -- lookups ----------------------------------------------------------------------------
    def labels_of(self, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Labels ``(H, W) uint8`` and instances ``(H, W) int32`` of a segmentation image of
        body uids (-1 for background)."""
        seg = np.asarray(seg)
        lut_l = np.append(self._lut_label, np.uint8(Label.VOID))  # index -1 -> void
        lut_i = np.append(self._lut_instance, np.int32(-1))
        idx = np.where((seg >= 0) & (seg < len(self._lut_label)), seg, -1)
        return lut_l[idx], lut_i[idx]
