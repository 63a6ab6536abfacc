"""Exact grid A*: 8-connected octile without corner cutting, 4-connected, cost-aware.

Cells are ``(ix, iy)`` = ``(column, row)`` of a ``(H, W)`` array indexed ``[row=iy, col=ix]``
(the convention of :class:`~hetnav.types.OccupancyGrid` and of the Moving AI benchmarks).

Moves and costs
---------------
* ``connectivity=8``: straight steps cost 1, diagonal steps ``sqrt(2)``; a diagonal step
  ``(dx, dy)`` from ``(x, y)`` is allowed only when both ``(x + dx, y)`` and ``(x, y + dy)`` are
  free (no corner cutting). Heuristic: the octile distance, which is consistent.
* ``connectivity=4``: unit steps; heuristic: the Manhattan distance.
* ``cell_cost`` (optional, ``(H, W)`` float, every free cell ``>= 1``): a step between cells
  ``a`` and ``b`` costs its length times ``(cell_cost[a] + cell_cost[b]) / 2``, so the path cost
  is the same in both directions and the unit-cost heuristics stay consistent.
  :func:`hetnav.planning.costmap.cost_multiplier` turns nav2 costs into such a field.

Queues and tie-breaking (all fixed, so a search is deterministic):

* 4-connected, unit cost: ``f`` is an integer that grows by 0 or 2 per step, so two LIFO
  stacks form an exact priority queue; among equal ``f`` the most recently reached node
  is expanded first.
* 8-connected, unit cost: a circular bucket queue on ``f`` (buckets 1/16 cell wide, LIFO
  inside). Order within a bucket is not exact, so a node whose ``g`` improves after its
  expansion is expanded again, and the search stops only when the lowest non-empty bucket
  starts at or above the goal's ``g``: the returned cost is exact.
* cost-aware: a binary heap on ``(f, h, flat index)``: the smaller ``h`` (the deeper node)
  first among equal ``f``.

Every failure is a typed :class:`~hetnav.errors.PlanningError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from hetnav.errors import GoalOccupied, NoPathFound, OutOfBounds, PlanningTimeout, StartOccupied

__all__ = ["SQRT2", "GridPath", "astar", "dijkstra_costs", "path_cost", "validate_path"]

SQRT2 = math.sqrt(2.0)

# search outcomes returned by the kernels
_FOUND = 0
_EXHAUSTED = 1
_BUDGET = 2

# -- heap over (f, h, node) ------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _less(fa: float, ha: float, na: int, fb: float, hb: float, nb: int) -> bool:
    if fa != fb:
        return fa < fb
    if ha != hb:
        return ha < hb
    return na < nb


@numba.njit(cache=True)
def _heap_push(hf, hh, hn, size, f, h, n):  # pragma: no cover - compiled
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if _less(f, h, n, hf[p], hh[p], hn[p]):
            hf[i] = hf[p]
            hh[i] = hh[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    hf[i] = f
    hh[i] = h
    hn[i] = n
    return size + 1


@numba.njit(cache=True)
def _heap_pop(hf, hh, hn, size):  # pragma: no cover - compiled
    """Remove the root; returns the new size (the root must have been read before)."""
    size -= 1
    f = hf[size]
    h = hh[size]
    n = hn[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _less(hf[c + 1], hh[c + 1], hn[c + 1], hf[c], hh[c], hn[c]):
            c += 1
        if _less(hf[c], hh[c], hn[c], f, h, n):
            hf[i] = hf[c]
            hh[i] = hh[c]
            hn[i] = hn[c]
            i = c
        else:
            break
    hf[i] = f
    hh[i] = h
    hn[i] = n
    return size


@numba.njit(cache=True)
def _grow(a, size):  # pragma: no cover - compiled
    b = np.empty(a.shape[0] * 2, dtype=a.dtype)
    b[:size] = a[:size]
    return b


# -- kernels -----------------------------------------------------------------------------------
# The grid is padded with one blocked cell on every side and flattened, so a neighbour is
# ``u +- 1`` or ``u +- W2`` and needs no bounds check.


@numba.njit(cache=True)
def _heap_search(free_p, cost_p, W2, s, t, diag, max_exp):  # pragma: no cover - compiled
    """Cost-aware A* over a binary heap of ``(f, h, node)`` with lazy deletion."""
    n_cells = free_p.shape[0]
    state = np.zeros(n_cells, dtype=np.uint8)  # 0 unseen, 1 open, 2 closed
    g = np.empty(n_cells, dtype=np.float64)
    parent = np.empty(n_cells, dtype=np.int32)
    cap = 1024
    hf = np.empty(cap, dtype=np.float64)
    hh = np.empty(cap, dtype=np.float64)
    hn = np.empty(cap, dtype=np.int32)
    tx = t % W2
    ty = t // W2
    sq2m2 = math.sqrt(2.0) - 2.0
    sq2 = math.sqrt(2.0)

    g[s] = 0.0
    parent[s] = -1
    state[s] = 1
    dx0 = abs(s % W2 - tx)
    dy0 = abs(s // W2 - ty)
    if diag:
        h0 = (dx0 + dy0) + sq2m2 * min(dx0, dy0)
    else:
        h0 = float(dx0 + dy0)
    size = _heap_push(hf, hh, hn, 0, h0, h0, s)
    expansions = 0
    # neighbour order: E, W, S, N (straight) then the four diagonals
    offs = np.array([1, -1, W2, -W2, 1 + W2, -1 + W2, 1 - W2, -1 - W2], dtype=np.int64)
    ddx = np.array([1, -1, 0, 0, 1, -1, 1, -1], dtype=np.int64)
    ddy = np.array([0, 0, 1, -1, 1, 1, -1, -1], dtype=np.int64)
    nmoves = 8 if diag else 4
    ok = np.zeros(8, dtype=np.bool_)
    while size > 0:
        u = hn[0]
        size = _heap_pop(hf, hh, hn, size)
        if state[u] == 2:
            continue
        state[u] = 2
        if u == t:
            return _FOUND, g, parent, expansions
        expansions += 1
        if max_exp >= 0 and expansions > max_exp:
            return _BUDGET, g, parent, expansions
        gu = g[u]
        ux = u % W2
        uy = u // W2
        for k in range(4):
            ok[k] = free_p[u + offs[k]] != 0
        if diag:
            ok[4] = ok[0] and ok[2]
            ok[5] = ok[1] and ok[2]
            ok[6] = ok[0] and ok[3]
            ok[7] = ok[1] and ok[3]
        for k in range(nmoves):
            if not ok[k]:
                continue
            v = u + offs[k]
            if free_p[v] == 0 or state[v] == 2:
                continue
            step = (1.0 if k < 4 else sq2) * 0.5 * (cost_p[u] + cost_p[v])
            gv = gu + step
            if state[v] == 1 and gv >= g[v]:
                continue
            g[v] = gv
            parent[v] = u
            state[v] = 1
            dx = abs(ux + ddx[k] - tx)
            dy = abs(uy + ddy[k] - ty)
            if diag:
                h = (dx + dy) + sq2m2 * min(dx, dy)
            else:
                h = float(dx + dy)
            if size == hf.shape[0]:
                hf = _grow(hf, size)
                hh = _grow(hh, size)
                hn = _grow(hn, size)
            size = _heap_push(hf, hh, hn, size, gv + h, h, v)
    return _EXHAUSTED, g, parent, expansions


@numba.njit(cache=True)
def _bucket4_search(free_p, W2, s, t, max_exp):  # pragma: no cover - compiled
    """4-connected unit-cost A*: ``f`` is an integer that grows by 0 or 2 per step, so two
    LIFO stacks (``f`` and ``f + 2``) form an exact priority queue."""
    n_cells = free_p.shape[0]
    state = np.zeros(n_cells, dtype=np.uint8)
    g = np.empty(n_cells, dtype=np.float64)
    gi = np.empty(n_cells, dtype=np.int32)
    parent = np.empty(n_cells, dtype=np.int32)
    cap = 1024
    cur = np.empty(cap, dtype=np.int32)
    nxt = np.empty(cap, dtype=np.int32)
    ncur = 0
    nnxt = 0
    tx = t % W2
    ty = t // W2
    gi[s] = 0
    parent[s] = -1
    state[s] = 1
    cur[0] = s
    ncur = 1
    expansions = 0
    offs = np.array([1, -1, W2, -W2], dtype=np.int64)
    while ncur > 0 or nnxt > 0:
        if ncur == 0:
            cur, nxt = nxt, cur
            ncur = nnxt
            nnxt = 0
        ncur -= 1
        u = cur[ncur]
        if state[u] == 2:
            continue
        state[u] = 2
        if u == t:
            g[t] = gi[t]
            return _FOUND, g, parent, expansions
        expansions += 1
        if max_exp >= 0 and expansions > max_exp:
            return _BUDGET, g, parent, expansions
        gv = gi[u] + 1
        hu = abs(u % W2 - tx) + abs(u // W2 - ty)
        for k in range(4):
            v = u + offs[k]
            if free_p[v] == 0:
                continue
            sv = state[v]
            if sv == 2 or (sv == 1 and gv >= gi[v]):
                continue
            gi[v] = gv
            parent[v] = u
            state[v] = 1
            hv = abs(v % W2 - tx) + abs(v // W2 - ty)
            if hv < hu:  # same f: the current bucket
                if ncur == cur.shape[0]:
                    cur = _grow(cur, ncur)
                cur[ncur] = v
                ncur += 1
            else:  # f + 2
                if nnxt == nxt.shape[0]:
                    nxt = _grow(nxt, nnxt)
                nxt[nnxt] = v
                nnxt += 1
    return _EXHAUSTED, g, parent, expansions


#: width of an ``f`` bucket of the octile search [cells]
_BUCKET_WIDTH = 1.0 / 16.0


@numba.njit(cache=True)
def _bucket8_search(free_p, W2, s, t, max_exp):  # pragma: no cover - compiled
    """Octile unit-cost A* over a circular bucket queue on ``f``.

    Buckets are ``_BUCKET_WIDTH`` wide and LIFO inside. Order inside a bucket is not exact,
    so a node whose ``g`` improves after its expansion is opened again (label correcting);
    the search ends once the lowest non-empty bucket starts at or above the goal's ``g``.
    Every open ``f`` lies within ``2 sqrt(2)`` of the lowest (the heuristic is consistent), so
    ``ceil(3 / width) + 2`` buckets suffice.
    """
    n_cells = free_p.shape[0]
    state = np.zeros(n_cells, dtype=np.uint8)  # 0 unseen, 1 reached
    g = np.empty(n_cells, dtype=np.float64)
    hcell = np.empty(n_cells, dtype=np.float64)
    parent = np.empty(n_cells, dtype=np.int32)
    inv_w = 1.0 / _BUCKET_WIDTH
    nb = int(math.ceil(3.0 * inv_w)) + 2
    head = np.full(nb, -1, dtype=np.int32)
    cap = 1 << 12
    e_node = np.empty(cap, dtype=np.int32)
    e_next = np.empty(cap, dtype=np.int32)
    e_f = np.empty(cap, dtype=np.float64)
    used = 0
    recycled = -1
    tx = t % W2
    ty = t // W2
    sq2 = math.sqrt(2.0)
    sq2m2 = sq2 - 2.0
    dx0 = abs(s % W2 - tx)
    dy0 = abs(s // W2 - ty)
    g[s] = 0.0
    parent[s] = -1
    state[s] = 1
    hcell[s] = (dx0 + dy0) + sq2m2 * min(dx0, dy0)
    cur = int(hcell[s] * inv_w)
    e_node[0] = s
    e_next[0] = -1
    e_f[0] = hcell[s]
    used = 1
    head[cur % nb] = 0
    count = 1
    g_goal = np.inf
    expansions = 0
    offs = np.array([1, -1, W2, -W2, 1 + W2, -1 + W2, 1 - W2, -1 - W2], dtype=np.int64)
    ddx = np.array([1, -1, 0, 0, 1, -1, 1, -1], dtype=np.int64)
    ddy = np.array([0, 0, 1, -1, 1, 1, -1, -1], dtype=np.int64)
    ok = np.zeros(8, dtype=np.bool_)
    while count > 0:
        while head[cur % nb] < 0:
            cur += 1
        if cur * _BUCKET_WIDTH >= g_goal:
            break
        e = head[cur % nb]
        head[cur % nb] = e_next[e]
        count -= 1
        u = e_node[e]
        fu = e_f[e]
        e_next[e] = recycled
        recycled = e
        gu = g[u]
        if fu != gu + hcell[u] or fu >= g_goal:  # stale entry, or no better than the goal
            continue
        if u == t:
            g_goal = gu
            continue
        expansions += 1
        if max_exp >= 0 and expansions > max_exp:
            return _BUDGET, g, parent, expansions
        ux = u % W2
        uy = u // W2
        for k in range(4):
            ok[k] = free_p[u + offs[k]] != 0
        ok[4] = ok[0] and ok[2]
        ok[5] = ok[1] and ok[2]
        ok[6] = ok[0] and ok[3]
        ok[7] = ok[1] and ok[3]
        for k in range(8):
            if not ok[k]:
                continue
            v = u + offs[k]
            if free_p[v] == 0:
                continue
            gv = gu + (1.0 if k < 4 else sq2)
            if state[v] == 0:
                dx = abs(ux + ddx[k] - tx)
                dy = abs(uy + ddy[k] - ty)
                hcell[v] = (dx + dy) + sq2m2 * min(dx, dy)
                state[v] = 1
            elif gv >= g[v]:
                continue
            g[v] = gv
            parent[v] = u
            fv = gv + hcell[v]
            b = int(fv * inv_w)
            if b < cur:
                b = cur
            if recycled >= 0:
                e = recycled
                recycled = e_next[e]
            else:
                if used == e_node.shape[0]:
                    e_node = _grow(e_node, used)
                    e_next = _grow(e_next, used)
                    e_f = _grow(e_f, used)
                e = used
                used += 1
            e_node[e] = v
            e_f[e] = fv
            e_next[e] = head[b % nb]
            head[b % nb] = e
            count += 1
    if g_goal < np.inf:
        return _FOUND, g, parent, expansions
    return _EXHAUSTED, g, parent, expansions


@numba.njit(cache=True)
def _trace(parent, W2, t):  # pragma: no cover - compiled
    n = 1
    v = t
    while parent[v] >= 0:
        v = parent[v]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    v = t
    for i in range(n - 1, -1, -1):
        out[i, 0] = v % W2 - 1
        out[i, 1] = v // W2 - 1
        v = parent[v]
    return out


@numba.njit(cache=True)
def _pad_flat_u8(free):  # pragma: no cover - compiled
    H, W = free.shape
    out = np.zeros((H + 2) * (W + 2), dtype=np.uint8)
    W2 = W + 2
    for r in range(H):
        base = (r + 1) * W2 + 1
        for c in range(W):
            if free[r, c]:
                out[base + c] = 1
    return out


# -- public API -----------------------------------------------------------------------------


@dataclass(frozen=True)
class GridPath:
    """A grid path.

    cells : (K, 2) ndarray of int64, ``(ix, iy)`` from start to goal (both included)
    cost : float, path cost in cell units (a straight step costs 1, or ``cell_cost`` weighted)
    expansions : int, nodes the search expanded
    """

    cells: np.ndarray
    cost: float
    expansions: int


def _as_cell(name: str, cell: tuple[int, int] | np.ndarray) -> tuple[int, int]:
    c = np.asarray(cell).reshape(-1)
    if c.shape != (2,) or not np.all(np.isfinite(c)) or np.any(c != np.round(c)):
        raise ValueError(f"{name} must be an integer cell (ix, iy), got {cell!r}")
    return int(c[0]), int(c[1])


def _check_endpoints(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> None:
    H, W = free.shape
    for name, (x, y) in (("start", start), ("goal", goal)):
        if not (0 <= x < W and 0 <= y < H):
            raise OutOfBounds(f"{name} cell ({x}, {y}) lies outside the {W}x{H} grid")
    if not free[start[1], start[0]]:
        raise StartOccupied(f"start cell ({start[0]}, {start[1]}) is not free")
    if not free[goal[1], goal[0]]:
        raise GoalOccupied(f"goal cell ({goal[0]}, {goal[1]}) is not free")


def astar(
    free: np.ndarray,
    start: tuple[int, int] | np.ndarray,
    goal: tuple[int, int] | np.ndarray,
    *,
    connectivity: int = 8,
    cell_cost: np.ndarray | None = None,
    max_expansions: int | None = None,
) -> GridPath:
    """Shortest path between two cells of a grid.

    Parameters
    ----------
    free : (H, W) ndarray of bool
        Traversable cells, indexed ``[row=iy, col=ix]``. Not modified.
    start, goal : (2,) int
        Cells ``(ix, iy)``.
    connectivity : {8, 4}
        8: octile moves without corner cutting; 4: unit moves.
    cell_cost : (H, W) ndarray of float, optional
        Cost multipliers, ``>= 1`` on free cells (see the module docstring).
    max_expansions : int, optional
        Give up with :class:`~hetnav.errors.PlanningTimeout` after this many expansions.

    Returns
    -------
    GridPath

    Raises
    ------
    OutOfBounds, StartOccupied, GoalOccupied, NoPathFound, PlanningTimeout
    """
    free_a = np.asarray(free)
    if free_a.ndim != 2:
        raise ValueError(f"free must be a 2-D array, got shape {free_a.shape}")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    if free_a.dtype != np.bool_:
        free_a = free_a != 0
    s = _as_cell("start", start)
    t = _as_cell("goal", goal)
    _check_endpoints(free_a, s, t)
    H, W = free_a.shape
    W2 = W + 2
    si = (s[1] + 1) * W2 + s[0] + 1
    ti = (t[1] + 1) * W2 + t[0] + 1
    budget = -1 if max_expansions is None else int(max_expansions)
    free_p = _pad_flat_u8(np.ascontiguousarray(free_a))
    if cell_cost is None and connectivity == 4:
        status, g, parent, exp = _bucket4_search(free_p, W2, si, ti, budget)
    elif cell_cost is None:
        status, g, parent, exp = _bucket8_search(free_p, W2, si, ti, budget)
    else:
        cc = np.asarray(cell_cost, dtype=np.float64)
        if cc.shape != free_a.shape:
            raise ValueError(f"cell_cost shape {cc.shape} differs from free {free_a.shape}")
        if np.any(cc[free_a] < 1.0) or not np.all(np.isfinite(cc[free_a])):
            raise ValueError("cell_cost must be finite and >= 1 on free cells")
        cost_p = np.pad(np.where(free_a, cc, 1.0), 1, constant_values=1.0).ravel()
        status, g, parent, exp = _heap_search(free_p, cost_p, W2, si, ti, connectivity == 8, budget)
    if status == _BUDGET:
        raise PlanningTimeout(f"A* gave up after {budget} expansions")
    if status == _EXHAUSTED:
        raise NoPathFound(
            f"no path from cell ({s[0]}, {s[1]}) to cell ({t[0]}, {t[1]}) ({exp} cells reachable)"
        )
    cells = _trace(parent, W2, ti)
    return GridPath(cells=cells, cost=float(g[ti]), expansions=int(exp))


# -- references and checks ---------------------------------------------------------------------


def dijkstra_costs(
    free: np.ndarray,
    start: tuple[int, int],
    *,
    connectivity: int = 8,
    cell_cost: np.ndarray | None = None,
) -> np.ndarray:
    """Exact cost from ``start`` to every cell by plain Dijkstra (heapq; small grids only).

    A reference for tests: same moves and costs as :func:`astar`, no heuristic.

    Returns
    -------
    (H, W) ndarray of float64
        ``inf`` where unreachable.
    """
    import heapq

    fr = np.asarray(free, dtype=bool)
    H, W = fr.shape
    cc = None if cell_cost is None else np.asarray(cell_cost, dtype=np.float64)
    dist = np.full((H, W), np.inf)
    sx, sy = int(start[0]), int(start[1])
    dist[sy, sx] = 0.0
    heap = [(0.0, sx, sy)]
    while heap:
        d, x, y = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        for dx, dy in _moves(connectivity):
            nx, ny = x + dx, y + dy
            if not (0 <= nx < W and 0 <= ny < H) or not fr[ny, nx]:
                continue
            if dx and dy and not (fr[y, nx] and fr[ny, x]):
                continue
            step = SQRT2 if dx and dy else 1.0
            if cc is not None:
                step *= 0.5 * (cc[y, x] + cc[ny, nx])
            nd = d + step
            if nd < dist[ny, nx]:
                dist[ny, nx] = nd
                heapq.heappush(heap, (nd, nx, ny))
    return dist


def _moves(connectivity: int) -> list[tuple[int, int]]:
    straight = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    if connectivity == 4:
        return straight
    return straight + [(1, 1), (-1, 1), (1, -1), (-1, -1)]


def path_cost(cells: np.ndarray, cell_cost: np.ndarray | None = None) -> float:
    """Cost of a cell path ``(K, 2)`` ``(ix, iy)`` under :func:`astar`'s cost model."""
    c = np.asarray(cells, dtype=np.int64)
    if len(c) < 2:
        return 0.0
    d = np.abs(np.diff(c, axis=0)).sum(axis=1)
    step = np.where(d == 2, SQRT2, 1.0)
    if cell_cost is not None:
        cc = np.asarray(cell_cost, dtype=np.float64)
        v = cc[c[:, 1], c[:, 0]]
        step = step * 0.5 * (v[:-1] + v[1:])
    return float(step.sum())


def validate_path(free: np.ndarray, cells: np.ndarray, *, connectivity: int = 8) -> str | None:
    """Why the cell path is not valid on ``free``, or ``None`` when it is.

    Valid: every cell free and in bounds, every step a legal move of ``connectivity``, no
    diagonal step past a blocked orthogonal neighbour.
    """
    fr = np.asarray(free, dtype=bool)
    H, W = fr.shape
    c = np.asarray(cells, dtype=np.int64)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) == 0:
        return "empty or malformed path"
    inb = (c[:, 0] >= 0) & (c[:, 0] < W) & (c[:, 1] >= 0) & (c[:, 1] < H)
    if not inb.all():
        return f"cell {tuple(c[~inb][0])} out of bounds"
    if not fr[c[:, 1], c[:, 0]].all():
        bad = c[~fr[c[:, 1], c[:, 0]]][0]
        return f"cell {tuple(bad)} is blocked"
    d = np.diff(c, axis=0)
    ad = np.abs(d)
    if np.any(ad.max(axis=1) != 1):
        return "a step is not to a neighbouring cell"
    diag = (ad[:, 0] == 1) & (ad[:, 1] == 1)
    if connectivity == 4 and diag.any():
        return "diagonal step in a 4-connected path"
    for i in np.nonzero(diag)[0]:
        x, y = c[i]
        dx, dy = d[i]
        if not (fr[y, x + dx] and fr[y + dy, x]):
            return f"corner cut at cell ({x}, {y})"
    return None
