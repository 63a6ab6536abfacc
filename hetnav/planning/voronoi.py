"""A generalized Voronoi roadmap of the free space (the paper's Fig. 9a) and planning on it.

Construction (:func:`build_roadmap`):

1. the robot's free space is the costmap's: cells whose centre is more than the inscribed
   radius from every lethal cell (cost < 253); clearance is the distance transform
   (:attr:`Costmap.distance_m`);
2. its skeleton, ``skimage.morphology.skeletonize`` (one pixel wide, 8-connected, the same
   topology as the free space);
3. the skeleton becomes a graph: pixels with other than two skeleton neighbours are node
   pixels, 8-connected clusters of them one node each; the pixel chains between nodes are
   edges with their length [m] and minimum clearance [m]; a closed loop with no node gets
   one; an edge with a diagonal step between two blocked cells (a pinch that grid A* may
   not pass) is kept but marked ``pinched`` and never used (a diagonal step past one blocked
   cell is walked round it, through the free side cell);
4. spurs pruned: a leaf edge shorter than ``spur_length_m`` that hangs off a junction is
   removed, and nodes left with two edges are merged away, until nothing changes.

Planning (:meth:`VoronoiRoadmap.plan`): start and goal are joined to the nearest skeleton
pixel that a free segment reaches without coming closer to obstacles than either end (else
the nearest one a free segment reaches); A* on the graph (Euclidean heuristic); then
line-of-sight shortcuts that never lower the path's minimum clearance. Grid A* on the same
free space is run too: where the skeleton does not connect start and goal but the free space
does, or where the roadmap path would come closer to obstacles than the grid A* path (a
shorter roadmap route through a narrower gap; rare), the grid A* path, shortened the same
way, is returned. So planning is complete and the path's minimum clearance is never below
grid A*'s; the result says which planner answered and why.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy.spatial import cKDTree
from skimage.morphology import skeletonize

from hetnav.config import PlannerConfig
from hetnav.errors import (
    GoalOccupied,
    NoPathFound,
    OutOfBounds,
    PlanningTimeout,
    StartOccupied,
)
from hetnav.planning.astar import astar
from hetnav.planning.costmap import Costmap
from hetnav.planning.segments import path_clearance, segment_check, shortcut_polyline
from hetnav.types import OccupancyGrid, Path, Roadmap

__all__ = ["PlanResult", "VoronoiRoadmap", "build_roadmap", "skeleton_graph"]


# -- skeleton -> graph (compiled) ---------------------------------------------------------


@numba.njit(cache=True)
def _skeleton_graph(skel, free):  # pragma: no cover - compiled
    """Nodes and pixel chains of a one-pixel-wide skeleton.

    Returns ``(node_of (H, W) int32, node_pixel (K,) int64, edge_a, edge_b, edge_start,
    chain, pinched)``: ``node_of`` the node id of node pixels (-1 elsewhere); edge ``e`` runs
    from node ``edge_a[e]`` to ``edge_b[e]`` through flat pixels
    ``chain[edge_start[e]:edge_start[e + 1]]`` (both node pixels included).
    """
    H, W = skel.shape
    deg = np.zeros((H, W), dtype=np.int8)
    n_skel = 0
    for r in range(H):
        for c in range(W):
            if not skel[r, c]:
                continue
            n_skel += 1
            k = 0
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    if dr == 0 and dc == 0:
                        continue
                    rr = r + dr
                    cc = c + dc
                    if 0 <= rr < H and 0 <= cc < W and skel[rr, cc]:
                        k += 1
            deg[r, c] = k
    node_of = np.full((H, W), -1, dtype=np.int32)
    node_pixel = np.empty(n_skel + 1, dtype=np.int64)
    n_nodes = 0
    stack = np.empty(n_skel + 1, dtype=np.int64)
    # clusters of node pixels (degree != 2), 8-connected
    for r in range(H):
        for c in range(W):
            if skel[r, c] and deg[r, c] != 2 and node_of[r, c] < 0:
                node_of[r, c] = n_nodes
                node_pixel[n_nodes] = r * W + c
                top = 0
                stack[top] = r * W + c
                top += 1
                while top > 0:
                    top -= 1
                    p = stack[top]
                    pr = p // W
                    pc = p % W
                    for dr in range(-1, 2):
                        for dc in range(-1, 2):
                            rr = pr + dr
                            cc = pc + dc
                            if (
                                0 <= rr < H
                                and 0 <= cc < W
                                and skel[rr, cc]
                                and deg[rr, cc] != 2
                                and node_of[rr, cc] < 0
                            ):
                                node_of[rr, cc] = n_nodes
                                stack[top] = rr * W + cc
                                top += 1
                n_nodes += 1
    visited = np.zeros((H, W), dtype=np.bool_)
    cap = 2 * n_skel + 16
    chain = np.empty(cap, dtype=np.int64)
    e_a = np.empty(n_skel + 1, dtype=np.int64)
    e_b = np.empty(n_skel + 1, dtype=np.int64)
    e_start = np.empty(n_skel + 2, dtype=np.int64)
    pinched = np.zeros(n_skel + 1, dtype=np.bool_)
    n_edges = 0
    used = 0
    # two passes: chains leaving node pixels, then closed loops with no node
    for sweep in range(2):
        for r in range(H):
            for c in range(W):
                if not skel[r, c]:
                    continue
                if sweep == 0 and node_of[r, c] < 0:
                    continue
                if sweep == 1:
                    if node_of[r, c] >= 0 or visited[r, c]:
                        continue
                    node_of[r, c] = n_nodes  # a loop: this pixel becomes its node
                    node_pixel[n_nodes] = r * W + c
                    n_nodes += 1
                a = node_of[r, c]
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        if dr == 0 and dc == 0:
                            continue
                        rr = r + dr
                        cc = c + dc
                        if not (0 <= rr < H and 0 <= cc < W) or not skel[rr, cc]:
                            continue
                        if node_of[rr, cc] >= 0 or visited[rr, cc]:
                            continue
                        # walk the chain
                        if used + 2 * n_skel + 4 > chain.shape[0]:
                            bigger = np.empty(chain.shape[0] * 2 + 2 * n_skel, dtype=np.int64)
                            bigger[:used] = chain[:used]
                            chain = bigger
                        e_start[n_edges] = used
                        chain[used] = r * W + c
                        used += 1
                        pr, pc = r, c
                        cr, cc2 = rr, cc
                        pin = False
                        b = -1
                        while True:
                            chain[used] = cr * W + cc2
                            used += 1
                            if cr != pr and cc2 != pc:
                                if not free[pr, cc2] and not free[cr, pc]:
                                    pin = True
                            if node_of[cr, cc2] >= 0:
                                b = node_of[cr, cc2]
                                break
                            visited[cr, cc2] = True
                            nr = -1
                            nc = -1
                            for er in range(-1, 2):
                                for ec in range(-1, 2):
                                    if er == 0 and ec == 0:
                                        continue
                                    qr = cr + er
                                    qc = cc2 + ec
                                    if not (0 <= qr < H and 0 <= qc < W) or not skel[qr, qc]:
                                        continue
                                    if qr == pr and qc == pc:
                                        continue
                                    if node_of[qr, qc] < 0 and visited[qr, qc]:
                                        continue
                                    if nr < 0 or node_of[qr, qc] >= 0:
                                        nr = qr
                                        nc = qc
                            if nr < 0:
                                b = -1
                                break
                            pr, pc = cr, cc2
                            cr, cc2 = nr, nc
                        if b < 0:
                            # a dead end that is not a node pixel cannot occur on a
                            # skeleton; drop the partial chain
                            used = e_start[n_edges]
                            continue
                        e_a[n_edges] = a
                        e_b[n_edges] = b
                        pinched[n_edges] = pin
                        n_edges += 1
    e_start[n_edges] = used
    return (
        node_of,
        node_pixel[:n_nodes].copy(),
        e_a[:n_edges].copy(),
        e_b[:n_edges].copy(),
        e_start[: n_edges + 1].copy(),
        chain[:used].copy(),
        pinched[:n_edges].copy(),
    )


@dataclass
class _Graph:
    """Mutable graph used while pruning: chains are flat pixel indices."""

    node_pixel: list[int]
    edges: dict[int, tuple[int, int, np.ndarray, bool]]  # id -> (a, b, chain, pinched)
    incident: dict[int, list[int]] = field(default_factory=dict)
    next_id: int = 0

    def build_incidence(self) -> None:
        self.next_id = max(self.edges, default=-1) + 1
        self.incident = {n: [] for n in range(len(self.node_pixel))}
        for eid, (a, b, _, _) in self.edges.items():
            self.incident[a].append(eid)
            self.incident[b].append(eid)

    def degree(self, n: int) -> int:
        return len(self.incident[n])


def _chain_length(chain: np.ndarray, W: int) -> float:
    r = chain // W
    c = chain % W
    return float(np.hypot(np.diff(r), np.diff(c)).sum())


def _prune(g: _Graph, W: int, spur_cells: float) -> None:
    g.build_incidence()
    changed = True
    while changed:
        changed = False
        # spurs: a leaf edge hanging off a junction (degree >= 3 counting loops twice)
        for n in list(g.incident):
            inc = g.incident.get(n)
            if inc is None or len(inc) != 1:
                continue
            eid = inc[0]
            a, b, chain, _ = g.edges[eid]
            other = b if a == n else a
            if other == n or g.degree(other) < 3:
                continue
            if _chain_length(chain, W) < spur_cells:
                del g.edges[eid]
                g.incident[other].remove(eid)
                del g.incident[n]
                changed = True
        # merge nodes joining exactly two distinct edges
        for n in list(g.incident):
            inc = g.incident.get(n)
            if inc is None or len(inc) != 2 or inc[0] == inc[1]:
                continue
            e1, e2 = inc
            a1, b1, c1, p1 = g.edges[e1]
            a2, b2, c2, p2 = g.edges[e2]
            if b1 != n:  # orient e1 to end at n
                a1, b1, c1 = b1, a1, c1[::-1]
            if a2 != n:  # orient e2 to start at n
                a2, b2, c2 = b2, a2, c2[::-1]
            merged = np.concatenate([c1, c2[1:]])
            del g.edges[e1]
            del g.edges[e2]
            new_id = g.next_id
            g.next_id += 1
            g.edges[new_id] = (a1, b2, merged, p1 or p2)
            for end, old in ((a1, e1), (b2, e2)):
                g.incident[end] = [new_id if x == old else x for x in g.incident[end]]
            del g.incident[n]
            changed = True


def skeleton_graph(
    skeleton: np.ndarray, free: np.ndarray, *, spur_length_cells: float = 0.0
) -> tuple[np.ndarray, list[tuple[int, int, np.ndarray, bool]]]:
    """Turn a one-pixel-wide skeleton into a graph, spurs pruned.

    Parameters
    ----------
    skeleton : (H, W) ndarray of bool
    free : (H, W) ndarray of bool
        Free space, to mark pinched edges.
    spur_length_cells : float
        Leaf edges shorter than this (in cells) hanging off a junction are pruned.

    Returns
    -------
    node_pixels : (K,) ndarray of int64
        Flat pixel index ``iy * W + ix`` of each node.
    edges : list of (a, b, chain, pinched)
        ``chain`` is ``(M,) int64`` flat pixels from node ``a`` to node ``b``, both included.
    """
    sk = np.ascontiguousarray(np.asarray(skeleton, dtype=np.bool_))
    fr = np.ascontiguousarray(np.asarray(free, dtype=np.bool_))
    H, W = sk.shape
    _, node_pixel, e_a, e_b, e_start, chain, pinched = _skeleton_graph(sk, fr)
    edges: dict[int, tuple[int, int, np.ndarray, bool]] = {}
    for e in range(len(e_a)):
        c = chain[e_start[e] : e_start[e + 1]]
        if e_a[e] == e_b[e] and len(c) <= 4:
            continue  # a tiny loop through a node cluster's own pixels
        edges[e] = (int(e_a[e]), int(e_b[e]), c, bool(pinched[e]))
    g = _Graph(node_pixel=[int(p) for p in node_pixel], edges=edges)
    _prune(g, W, spur_length_cells)
    # renumber the nodes still in use (isolated nodes stay: a free component of one pixel)
    alive = sorted(n for n in g.incident)
    remap = {n: i for i, n in enumerate(alive)}
    nodes = np.array([g.node_pixel[n] for n in alive], dtype=np.int64)
    out = [(remap[a], remap[b], c, p) for _, (a, b, c, p) in sorted(g.edges.items())]
    return nodes, out


# -- the roadmap ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanResult:
    """A planned path and how it was found.

    path : Path, world points [m] from start to goal; ``cost`` is its length [m]
    planner : ``"roadmap"`` or ``"grid_astar"`` (the fallback)
    reason : why the fallback was used (empty for the roadmap)
    clearance_m : minimum distance from the path's cells to the nearest lethal cell [m]
    """

    path: Path
    planner: str
    reason: str
    clearance_m: float


class VoronoiRoadmap:
    """A generalized Voronoi roadmap over a costmap's free space (see the module docstring).

    Attributes
    ----------
    roadmap : Roadmap
        Nodes, edges, weights [m], clearance [m] and each edge's world points.
    skeleton : (H, W) ndarray of bool, the pruned skeleton (every pixel free)
    free : (H, W) ndarray of bool, the free space it was built on
    distance_m : (H, W) ndarray of float64, clearance of each cell [m]
    pinched : (E,) ndarray of bool, edges not used for planning
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        free: np.ndarray,
        distance_m: np.ndarray,
        skeleton_raw: np.ndarray,
        config: PlannerConfig,
    ) -> None:
        self.grid = grid
        self.config = config
        self.free = free
        self.distance_m = distance_m
        H, W = free.shape
        self._W = W
        spur_cells = config.spur_length_m / grid.resolution
        node_pix, edges = skeleton_graph(skeleton_raw, free, spur_length_cells=spur_cells)
        self._node_pix = node_pix
        self._edges = edges
        skel = np.zeros(H * W, dtype=bool)
        skel[node_pix] = True
        for _, _, c, _ in edges:
            skel[c] = True
        self.skeleton = skel.reshape(H, W)

        # Roadmap in world coordinates
        def to_world(flat: np.ndarray) -> np.ndarray:
            cells = np.stack([flat % W, flat // W], axis=-1)
            return grid.cell_to_world(cells)

        res = grid.resolution
        edge_arr = np.array([[a, b] for a, b, _, _ in edges], dtype=np.int64).reshape(-1, 2)
        weights = np.array([_chain_length(c, W) * res for _, _, c, _ in edges], dtype=np.float64)
        dflat = distance_m.reshape(-1)
        clearance = np.array([float(dflat[c].min()) for _, _, c, _ in edges], dtype=np.float64)
        self.pinched = np.array([p for _, _, _, p in edges], dtype=bool)
        self.roadmap = Roadmap(
            nodes=to_world(node_pix),
            edges=edge_arr,
            weights=weights,
            clearance=clearance,
            edge_points=tuple(to_world(c) for _, _, c, _ in edges),
        )
        # where each skeleton pixel sits: (edge, index along its chain) or a node
        pix = []
        where_edge = []
        where_pos = []
        for e, (_, _, c, _) in enumerate(edges):
            pix.append(c)
            where_edge.append(np.full(len(c), e, dtype=np.int64))
            where_pos.append(np.arange(len(c), dtype=np.int64))
        # nodes with no edge
        on_edges = np.concatenate(pix) if pix else np.empty(0, np.int64)
        lone_ids = np.nonzero(~np.isin(node_pix, on_edges))[0]
        pix.append(node_pix[lone_ids])
        where_edge.append(np.full(len(lone_ids), -1, dtype=np.int64))
        where_pos.append(lone_ids.astype(np.int64))  # for a lone node: its node id
        self._pix = np.concatenate(pix)
        self._pix_edge = np.concatenate(where_edge)
        self._pix_pos = np.concatenate(where_pos)
        pts = np.stack([self._pix % W, self._pix // W], axis=-1).astype(np.float64) + 0.5
        self._tree = cKDTree(pts) if len(pts) else None
        self._pix_cf = pts
        # adjacency for graph search (pinched edges left out)
        self._adj: list[list[tuple[int, int]]] = [[] for _ in range(len(node_pix))]
        for e, (a, b, _, p) in enumerate(edges):
            if p:
                continue
            self._adj[a].append((b, e))
            if b != a:
                self._adj[b].append((a, e))
        self._cum = [self._cumlen(c) for _, _, c, _ in edges]

    def _cumlen(self, chain: np.ndarray) -> np.ndarray:
        r = chain // self._W
        c = chain % self._W
        steps = np.hypot(np.diff(r), np.diff(c))
        return np.concatenate([[0.0], np.cumsum(steps)])

    # -- joining start and goal ---------------------------------------------------------
    def _attach(self, p_cf: np.ndarray) -> int | None:
        """Index into the skeleton pixels of the point to join ``p_cf`` (cell coordinates)."""
        if self._tree is None:
            return None
        n = len(self._pix)
        k = min(n, 64)
        ix, iy = int(math.floor(p_cf[0])), int(math.floor(p_cf[1]))
        d_here = float(self.distance_m[iy, ix])
        fallback = None
        while True:
            _, idx = self._tree.query(p_cf, k=k)
            idx = np.atleast_1d(idx)
            for i in idx:
                if i >= n:
                    continue
                q = self._pix_cf[i]
                ok, m = segment_check(self.free, self.distance_m, p_cf, q)
                if not ok:
                    continue
                qd = float(self.distance_m[int(q[1]), int(q[0])])
                if m >= min(d_here, qd) - 1e-9:
                    return int(i)
                if fallback is None:
                    fallback = int(i)
            if fallback is not None or k >= n or k >= 1024:
                return fallback
            k = min(n, k * 4)

    def _endpoints(self, i: int) -> list[tuple[int, float, np.ndarray]]:
        """Graph nodes reachable from skeleton pixel ``i`` along its edge: (node, cost in
        cells, flat pixels from the pixel to the node)."""
        e = int(self._pix_edge[i])
        pos = int(self._pix_pos[i])
        if e < 0:
            return [(pos, 0.0, self._node_pix[pos : pos + 1])]
        a, b, chain, pinched = self._edges[e]
        if pinched:
            return []
        cum = self._cum[e]
        return [
            (a, float(cum[pos]), chain[: pos + 1][::-1]),
            (b, float(cum[-1] - cum[pos]), chain[pos:]),
        ]

    # -- planning ----------------------------------------------------------------------------
    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> PlanResult:
        """A path from ``start_xy`` to ``goal_xy`` [m] (see the module docstring).

        Raises
        ------
        OutOfBounds, StartOccupied, GoalOccupied, NoPathFound
        """
        grid = self.grid
        s_xy = np.asarray(start_xy, dtype=np.float64).reshape(2)
        g_xy = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        s_c = grid.world_to_cell(s_xy)
        g_c = grid.world_to_cell(g_xy)
        for name, c, xy in (("start", s_c, s_xy), ("goal", g_c, g_xy)):
            if not grid.in_bounds(c):
                raise OutOfBounds(
                    f"{name} ({xy[0]:.3f}, {xy[1]:.3f}) m lies outside the map "
                    f"{tuple(round(v, 3) for v in grid.extent)}"
                )
        if not self.free[s_c[1], s_c[0]]:
            raise StartOccupied(
                f"start ({s_xy[0]:.3f}, {s_xy[1]:.3f}) m is not free for the robot's footprint"
            )
        if not self.free[g_c[1], g_c[0]]:
            raise GoalOccupied(
                f"goal ({g_xy[0]:.3f}, {g_xy[1]:.3f}) m is not free for the robot's footprint"
            )
        s_cf = grid.world_to_cell_float(s_xy)
        g_cf = grid.world_to_cell_float(g_xy)
        reason = ""
        pts = None
        if np.array_equal(s_c, g_c):
            pts = np.stack([s_cf, g_cf])
        else:
            si = self._attach(s_cf)
            gi = self._attach(g_cf)
            if si is None or gi is None:
                reason = "no free segment joins the " + ("start" if si is None else "goal")
            else:
                chain = self._graph_path(si, gi)
                if chain is None:
                    reason = "the roadmap does not connect start and goal"
                else:
                    cells = np.stack([chain % self._W, chain // self._W], axis=-1) + 0.5
                    pts = self._repair(np.concatenate([s_cf[None], cells, g_cf[None]]))
                    if pts is None:
                        reason = "a roadmap segment is not free"
        planner = "roadmap"
        clear = -math.inf
        if pts is not None:
            pts = _dedupe(pts)
            pts = pts[shortcut_polyline(self.free, self.distance_m, pts)]
            _, clear = path_clearance(self.free, self.distance_m, pts)
        # grid A* on the same free space: the fallback, and the clearance to match
        try:
            gp = astar(self.free, tuple(s_c), tuple(g_c), connectivity=8)
        except NoPathFound:
            raise NoPathFound(
                f"start ({s_xy[0]:.3f}, {s_xy[1]:.3f}) m and goal "
                f"({g_xy[0]:.3f}, {g_xy[1]:.3f}) m are not connected in the free space"
            ) from None
        grid_pts = _dedupe(np.concatenate([s_cf[None], gp.cells + 0.5, g_cf[None]]))
        _, clear_grid = path_clearance(self.free, self.distance_m, grid_pts)
        if pts is not None and clear < clear_grid:
            reason = (
                f"the roadmap path's clearance {clear:.3f} m is below grid A*'s {clear_grid:.3f} m"
            )
            pts = None
        if pts is None:
            planner = "grid_astar"
            pts = grid_pts[shortcut_polyline(self.free, self.distance_m, grid_pts)]
            _, clear = path_clearance(self.free, self.distance_m, pts)
        world = _cells_to_world(grid, pts)
        path = Path(world, float(np.linalg.norm(np.diff(world, axis=0), axis=1).sum()))
        return PlanResult(path=path, planner=planner, reason=reason, clearance_m=clear)

    def _repair(self, pts: np.ndarray) -> np.ndarray | None:
        """Replace any vertex-to-vertex step that is not a free segment (a jump across a
        junction's pixel cluster) by a grid A* path; None if one cannot be repaired."""
        cells = np.floor(pts).astype(np.int64)
        d = np.diff(cells, axis=0)
        far = np.abs(d).max(axis=1) > 1
        diag = (np.abs(d) == 1).all(axis=1)
        x, y = cells[:-1, 0], cells[:-1, 1]
        H, W = self.free.shape
        xs = np.clip(x + d[:, 0], 0, W - 1)
        ys = np.clip(y + d[:, 1], 0, H - 1)
        side_ok = self.free[y, xs] & self.free[ys, x]
        suspect = far | (diag & ~side_ok)
        suspect[0] = suspect[-1] = True  # the joins to start and goal are not pixel steps
        out = [pts[:1]]
        last = 0
        for k in np.nonzero(suspect)[0]:
            out.append(pts[last + 1 : k + 1])
            a, b = pts[k], pts[k + 1]
            ok, _ = segment_check(self.free, self.distance_m, a, b)
            if not ok:
                ca = (int(cells[k, 0]), int(cells[k, 1]))
                cb = (int(cells[k + 1, 0]), int(cells[k + 1, 1]))
                try:
                    gp = astar(self.free, ca, cb, connectivity=8, max_expansions=10_000)
                except (NoPathFound, PlanningTimeout):
                    return None
                out.append(gp.cells[1:-1] + 0.5)
            out.append(pts[k + 1 : k + 2])
            last = k + 1
        out.append(pts[last + 1 :])
        return np.concatenate(out)

    def _graph_path(self, si: int, gi: int) -> np.ndarray | None:
        """Flat pixels from skeleton pixel ``si`` to ``gi`` along the roadmap, or None."""
        s_links = self._endpoints(si)
        g_links = self._endpoints(gi)
        best_direct = None
        es, eg = int(self._pix_edge[si]), int(self._pix_edge[gi])
        if es >= 0 and es == eg and not self._edges[es][3]:
            ps, pg = int(self._pix_pos[si]), int(self._pix_pos[gi])
            chain = self._edges[es][2]
            cum = self._cum[es]
            seg = chain[ps : pg + 1] if ps <= pg else chain[pg : ps + 1][::-1]
            best_direct = (abs(float(cum[pg] - cum[ps])), seg)
        if not s_links or not g_links:
            return None if best_direct is None else best_direct[1]
        goal_cost: dict[int, tuple[float, np.ndarray]] = {}
        for n, c, pix in g_links:
            if n not in goal_cost or c < goal_cost[n][0]:
                goal_cost[n] = (c, pix)
        W = self._W
        node_cf = np.stack([self._node_pix % W, self._node_pix // W], axis=-1).astype(float)
        gx, gy = self._pix_cf[gi] - 0.5
        h = np.hypot(node_cf[:, 0] - gx, node_cf[:, 1] - gy)
        dist: dict[int, float] = {}
        prev: dict[int, tuple[int, int] | None] = {}
        heap: list[tuple[float, float, int]] = []
        start_pix: dict[int, np.ndarray] = {}
        for n, c, pix in s_links:
            if c < dist.get(n, math.inf):
                dist[n] = c
                prev[n] = None
                start_pix[n] = pix
                heapq.heappush(heap, (c + h[n], c, n))
        best = best_direct[0] if best_direct else math.inf
        best_end = -1
        closed: set[int] = set()
        while heap:
            f, c, n = heapq.heappop(heap)
            if f >= best:
                break
            if n in closed:
                continue
            closed.add(n)
            if n in goal_cost:
                total = c + goal_cost[n][0]
                if total < best:
                    best = total
                    best_end = n
            for m, e in self._adj[n]:
                nc = c + self._cum[e][-1]
                if nc < dist.get(m, math.inf):
                    dist[m] = nc
                    prev[m] = (n, e)
                    heapq.heappush(heap, (nc + h[m], nc, m))
        if best_end < 0:
            return None if best_direct is None else best_direct[1]
        # rebuild: start pixel -> first node -> ... -> best_end -> goal pixel
        pieces = [goal_cost[best_end][1][::-1]]
        n = best_end
        while prev[n] is not None:
            p, e = prev[n]
            a, b, chain, _ = self._edges[e]
            pieces.append(chain if b == n and a == p else chain[::-1])
            n = p
        pieces.append(start_pix[n])
        return np.concatenate(pieces[::-1])


def _dedupe(pts: np.ndarray) -> np.ndarray:
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
    out = pts[keep]
    if len(out) == 1:
        out = np.concatenate([out, out])
    return out


def _cells_to_world(grid: OccupancyGrid, cf: np.ndarray) -> np.ndarray:
    o = np.array([grid.origin.x, grid.origin.y])
    return o + cf * grid.resolution


def build_roadmap(
    source: Costmap | OccupancyGrid, config: PlannerConfig | None = None
) -> VoronoiRoadmap:
    """The Voronoi roadmap of a costmap's free space (an OccupancyGrid is inflated first,
    with ``config``)."""
    cm = source if isinstance(source, Costmap) else Costmap(source, config)
    free = cm.free()
    dist = np.array(cm.distance_m)
    skel = skeletonize(free)
    return VoronoiRoadmap(cm.grid, free, dist, skel, cm.config)
