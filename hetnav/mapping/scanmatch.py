"""Scan matching of a particle's pose against its own map, in the manner of GMapping.

For a candidate pose, each beam's end point is compared with the nearest occupied cell in a
``(2k + 1)^2`` window around it whose cell one step back along the beam is not occupied (a
beam must not end behind a wall it would have hit); the distance is measured to the mean hit
point of that cell, which is known to better than a cell. The match score is
``sum exp(-d^2 / (2 sigma^2))`` over beams; the scan log-likelihood is
``sum max(-d^2 / (2 sigma_l^2), null)``, with ``null`` for a beam that finds no cell.

The pose search is hill climbing with step halving (Grisetti et al.'s ``optimize``): from the
start pose, try one step along +-x, +-y and +-theta, move to the best improvement, and halve the
steps when none improves, until they have been halved ``iterations`` times. A coarse pass with
a wider window and a broader kernel can run first, to pull in poses whose odometry was further
off than the fine window reaches.

All lengths inside are in cells of the :class:`~hetnav.mapping.tilemap.TiledMaps` frame.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hetnav.mapping.tilemap import HITS, SUM_X, SUM_Y, VISITS, tile_at, tile_shift

__all__ = ["match_particles", "scan_normals", "score_pose"]


@numba.njit(cache=True, nogil=True, inline="always")
def _occupied(pool: np.ndarray, t: int, ly: int, lx: int, fullness: float) -> bool:
    v = pool[t, ly, lx, VISITS]
    return v > 0.0 and pool[t, ly, lx, HITS] > fullness * v


@numba.njit(cache=True, nogil=True, inline="always")
def _cell_data(
    table: np.ndarray, pool: np.ndarray, p: int, ix: int, iy: int, sh: int, fullness: float
) -> tuple[bool, float, float]:
    """``(occupied, mean hit x, mean hit y)`` of cell ``(ix, iy)`` (cells)."""
    t = tile_at(table, p, ix, iy, sh)
    if t < 0:
        return False, 0.0, 0.0
    mask = (1 << sh) - 1
    lx = ix & mask
    ly = iy & mask
    if not _occupied(pool, t, ly, lx, fullness):
        return False, 0.0, 0.0
    h = pool[t, ly, lx, HITS]
    return True, ix + pool[t, ly, lx, SUM_X] / h, iy + pool[t, ly, lx, SUM_Y] / h


def _ring_offsets(k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Window offsets ``(n, 2)`` ordered by Chebyshev ring, and ``ends (k_max + 1,)``: ring
    ``r`` is ``offsets[ends[r - 1]:ends[r]]``."""
    rings = [
        [
            (dx, dy)
            for dy in range(-r, r + 1)
            for dx in range(-r, r + 1)
            if max(abs(dx), abs(dy)) == r
        ]
        for r in range(k_max + 1)
    ]
    offs = np.array([o for ring in rings for o in ring], dtype=np.int64)
    ends = np.cumsum([len(ring) for ring in rings]).astype(np.int64)
    return offs, ends


#: the largest window half width the matcher supports
MAX_KERNEL_CELLS = 8
_RING_OFFS, _RING_ENDS = _ring_offsets(MAX_KERNEL_CELLS)


@numba.njit(cache=True, nogil=True, inline="always")
def _nearest(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    ex: float,
    ey: float,
    ux: float,
    uy: float,
    k: int,
    sh: int,
    fullness: float,
) -> tuple[float, float, float]:
    """``(d^2, mx, my)``: the mean hit point nearest the beam end ``(ex, ey)`` among the
    occupied cells of the ``(2k + 1)^2`` window about it whose cell one step back along the
    beam ``(ux, uy)`` is not occupied; ``d^2 = inf`` when there is none. Cell units.

    The window is searched ring by ring (Chebyshev distance ``r`` from the end's cell); a
    cell of ring ``r + 1`` is at least ``r`` away from the end, so the search stops once the
    best distance is at most ``r``: the result is that of the whole window.
    """
    offs = _RING_OFFS
    ends = _RING_ENDS
    cx = int(math.floor(ex))
    cy = int(math.floor(ey))
    fx = int(math.floor(ex - ux))
    fy = int(math.floor(ey - uy))
    best = np.inf
    bmx = 0.0
    bmy = 0.0
    x0 = cx - k
    y0 = cy - k
    r = 0
    # fast path: the whole window lies in one tile, looked up once (t >= 0)
    t = -1
    bx = 0
    by = 0
    if x0 >= 0 and y0 >= 0 and (cx + k) >> sh == x0 >> sh and (cy + k) >> sh == y0 >> sh:
        t = tile_at(table, p, x0, y0, sh)
        if t < 0:
            return best, bmx, bmy
        bx = (x0 >> sh) << sh
        by = (y0 >> sh) << sh
    for j in range(ends[k]):
        if j == ends[r]:
            if best <= r * r:
                break
            r += 1
        ix = cx + offs[j, 0]
        iy = cy + offs[j, 1]
        if t >= 0:
            lx = ix - bx
            ly = iy - by
            v = pool[t, ly, lx, VISITS]
            h = pool[t, ly, lx, HITS]
            if not (v > 0.0 and h > fullness * v):
                continue
            mx = ix + pool[t, ly, lx, SUM_X] / h
            my = iy + pool[t, ly, lx, SUM_Y] / h
        else:
            occ, mx, my = _cell_data(table, pool, p, ix, iy, sh, fullness)
            if not occ:
                continue
        d2 = (ex - mx) * (ex - mx) + (ey - my) * (ey - my)
        if d2 >= best:
            continue
        occ_f, _, _ = _cell_data(table, pool, p, fx + offs[j, 0], fy + offs[j, 1], sh, fullness)
        if occ_f:
            continue
        best = d2
        bmx = mx
        bmy = my
    return best, bmx, bmy


@numba.njit(cache=True, nogil=True)
def _score(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    px: float,
    py: float,
    pth: float,
    rc: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    beams: np.ndarray,
    k: int,
    sigma2: float,
    lsigma2: float,
    null_ll: float,
    fullness: float,
) -> tuple[float, float, int]:
    """``(score, log_likelihood, matched beams)`` of the pose ``(px, py, pth)`` (cells, rad)."""
    sh = tile_shift(pool)
    c = math.cos(pth)
    sn = math.sin(pth)
    score = 0.0
    ll = 0.0
    matched = 0
    # only mean points closer than the window's half width r count: the window around
    # floor(e) always holds the whole disc of radius r about e, so a beam's share of the
    # score is continuous in the pose (zero at distance r), whatever cells the window spans
    r = max(float(k), 0.5)
    r2 = r * r
    floor_score = math.exp(-0.5 * r2 / sigma2)
    for j in range(beams.shape[0]):
        b = beams[j]
        ux = ca[b] * c - sa[b] * sn
        uy = sa[b] * c + ca[b] * sn
        best, _, _ = _nearest(
            table, pool, p, px + rc[b] * ux, py + rc[b] * uy, ux, uy, k, sh, fullness
        )
        if best < r2:
            matched += 1
            score += math.exp(-0.5 * best / sigma2) - floor_score
            ll += max(-0.5 * best / lsigma2, null_ll)
        else:
            ll += null_ll
    return score, ll, matched


@numba.njit(cache=True, nogil=True)
def _gauss_newton(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    pose: np.ndarray,
    rc: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    nx: np.ndarray,
    ny: np.ndarray,
    beams: np.ndarray,
    k: int,
    iterations: int,
    fullness: float,
    huber: float,
    damping: float,
) -> int:
    """Refine ``pose (3,)`` (cells, rad) in place by Gauss-Newton on point-to-line
    residuals: each beam end against the nearest mean hit point (within ``k`` cells), along
    the scan's own surface normal ``(nx, ny)`` (sensor frame; ``nx = ny = 0``: point-to-point
    instead). Huber weights (``huber`` cells); Levenberg damping ``damping`` times the
    diagonal. Returns the iterations run."""
    sh = tile_shift(pool)
    r2 = max(float(k), 0.5) ** 2
    done = 0
    for it in range(1, iterations + 1):
        done = it
        x, y, th = pose[0], pose[1], pose[2]
        c = math.cos(th)
        sn = math.sin(th)
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        g0 = g1 = g2 = 0.0
        used = 0
        for j in range(beams.shape[0]):
            b = beams[j]
            ux = ca[b] * c - sa[b] * sn
            uy = sa[b] * c + ca[b] * sn
            vx = rc[b] * ux
            vy = rc[b] * uy
            ex = x + vx
            ey = y + vy
            d2, mx, my = _nearest(table, pool, p, ex, ey, ux, uy, k, sh, fullness)
            if not d2 < r2:
                continue
            used += 1
            if nx[b] != 0.0 or ny[b] != 0.0:
                wx = nx[b] * c - ny[b] * sn
                wy = nx[b] * sn + ny[b] * c
                res = wx * (ex - mx) + wy * (ey - my)
                j0, j1, j2 = wx, wy, wx * -vy + wy * vx
                a = abs(res)
                w = 1.0 if a <= huber else huber / a
                h00 += w * j0 * j0
                h01 += w * j0 * j1
                h02 += w * j0 * j2
                h11 += w * j1 * j1
                h12 += w * j1 * j2
                h22 += w * j2 * j2
                g0 += w * j0 * res
                g1 += w * j1 * res
                g2 += w * j2 * res
            else:
                rx = ex - mx
                ry = ey - my
                a = math.sqrt(d2)
                w = 1.0 if a <= huber else huber / a
                # rows (1, 0, -vy) and (0, 1, vx)
                h00 += w
                h02 += w * -vy
                h11 += w
                h12 += w * vx
                h22 += w * (vy * vy + vx * vx)
                g0 += w * rx
                g1 += w * ry
                g2 += w * (-vy * rx + vx * ry)
        if used < 3:
            break
        # (H + damping diag(H)) delta = -g, solved by the 3x3 adjugate
        a00 = h00 * (1.0 + damping) + 1e-9
        a11 = h11 * (1.0 + damping) + 1e-9
        a22 = h22 * (1.0 + damping) + 1e-9
        det = (
            a00 * (a11 * a22 - h12 * h12)
            - h01 * (h01 * a22 - h12 * h02)
            + h02 * (h01 * h12 - a11 * h02)
        )
        if abs(det) < 1e-12:
            break
        i00 = (a11 * a22 - h12 * h12) / det
        i01 = (h02 * h12 - h01 * a22) / det
        i02 = (h01 * h12 - h02 * a11) / det
        i11 = (a00 * a22 - h02 * h02) / det
        i12 = (h01 * h02 - a00 * h12) / det
        i22 = (a00 * a11 - h01 * h01) / det
        dx = -(i00 * g0 + i01 * g1 + i02 * g2)
        dy = -(i01 * g0 + i11 * g1 + i12 * g2)
        dt = -(i02 * g0 + i12 * g1 + i22 * g2)
        step = math.hypot(dx, dy)
        if step > k:  # never jump farther than the correspondences reach
            dx *= k / step
            dy *= k / step
        dt = max(-0.1, min(0.1, dt))
        pose[0] = x + dx
        pose[1] = y + dy
        pose[2] = th + dt
        if step < 1e-3 and abs(dt) < 1e-5:
            break
    return done


@numba.njit(cache=True, nogil=True)
def _climb(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    pose: np.ndarray,
    rc: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    beams: np.ndarray,
    k: int,
    sigma2: float,
    lstep: float,
    astep: float,
    iterations: int,
    fullness: float,
    max_evals: int,
) -> tuple[float, int]:
    """Hill-climb ``pose (3,)`` (cells, rad) in place; returns ``(score, evaluations)``.

    Moves ``m`` come in pairs ``(2i, 2i + 1)`` along +-x, +-y, +-theta. Right after a move
    its reverse leads back to the pose just left, whose score is known to be lower, so it is
    not evaluated again (this saves work without changing the result).
    """
    x, y, th = pose[0], pose[1], pose[2]
    best, _, _ = _score(table, pool, p, x, y, th, rc, ca, sa, beams, k, sigma2, 1.0, 0.0, fullness)
    refinements = 0
    evals = 1
    ls = lstep
    an = astep
    last = -1
    while refinements < iterations and evals < max_evals:
        move = -1
        mscore = best
        for m in range(6):
            if last >= 0 and m == (last ^ 1):
                continue
            sign = 1.0 if m % 2 == 0 else -1.0
            cx = x + (sign * ls if m < 2 else 0.0)
            cy = y + (sign * ls if 2 <= m < 4 else 0.0)
            ct = th + (sign * an if m >= 4 else 0.0)
            sc, _, _ = _score(
                table, pool, p, cx, cy, ct, rc, ca, sa, beams, k, sigma2, 1.0, 0.0, fullness
            )
            evals += 1
            if sc > mscore:
                mscore = sc
                move = m
        if move < 0:
            refinements += 1
            ls *= 0.5
            an *= 0.5
            last = -1
            continue
        best = mscore
        sign = 1.0 if move % 2 == 0 else -1.0
        x += sign * ls if move < 2 else 0.0
        y += sign * ls if 2 <= move < 4 else 0.0
        th += sign * an if move >= 4 else 0.0
        last = move
    pose[0] = x
    pose[1] = y
    pose[2] = th
    return best, evals


# layout of the ``params`` array of :func:`_match_one`
(
    P_COARSE_K,
    P_COARSE_SIGMA2,
    P_COARSE_LSTEP,
    P_COARSE_ASTEP,
    P_COARSE_ITERS,
    P_K,
    P_SIGMA2,
    P_LSTEP,
    P_ASTEP,
    P_ITERS,
    P_LSIGMA2,
    P_NULL_LL,
    P_FULLNESS,
    P_MAX_EVALS,
    P_GN_ITERS,
    P_GN_COARSE_ITERS,
    P_HUBER,
    P_DAMPING,
    N_PARAMS,
) = range(19)


@numba.njit(cache=True, nogil=True)
def _match_one(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    poses: np.ndarray,
    rc: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    nx: np.ndarray,
    ny: np.ndarray,
    beams: np.ndarray,
    coarse_beams: np.ndarray,
    params: np.ndarray,
    out_score: np.ndarray,
    out_ll: np.ndarray,
    out_matched: np.ndarray,
    out_evals: np.ndarray,
) -> None:
    """Match particle ``p`` from ``poses[p]`` (updated in place); ``params`` is laid out as
    the ``P_*`` indices say.

    Per particle: a coarse hill climb (window ``P_COARSE_K``; skipped when negative), then
    Gauss-Newton refinement (``P_GN_COARSE_ITERS`` iterations with the coarse window, then
    ``P_GN_ITERS`` with the fine one; none when both are 0), then a fine hill climb. The pose
    with the best fine score among the start and the result is kept.
    """
    ck = int(params[P_COARSE_K])
    fk = int(params[P_K])
    fullness = params[P_FULLNESS]
    max_evals = int(params[P_MAX_EVALS])
    sigma2 = params[P_SIGMA2]
    pose = poses[p].copy()
    start_score, _, _ = _score(
        table, pool, p, pose[0], pose[1], pose[2], rc, ca, sa, beams, fk, sigma2, 1.0, 0.0,
        fullness,
    )  # fmt: skip
    evals = 1
    if ck >= 0:
        _, e = _climb(
            table, pool, p, pose, rc, ca, sa, coarse_beams, ck, params[P_COARSE_SIGMA2],
            params[P_COARSE_LSTEP], params[P_COARSE_ASTEP], int(params[P_COARSE_ITERS]),
            fullness, max_evals,
        )  # fmt: skip
        evals += e
    if params[P_GN_COARSE_ITERS] > 0 and ck >= 0:
        evals += _gauss_newton(
            table, pool, p, pose, rc, ca, sa, nx, ny, coarse_beams, ck,
            int(params[P_GN_COARSE_ITERS]), fullness, params[P_HUBER], params[P_DAMPING],
        )  # fmt: skip
    if params[P_GN_ITERS] > 0:
        evals += _gauss_newton(
            table, pool, p, pose, rc, ca, sa, nx, ny, beams, fk, int(params[P_GN_ITERS]),
            fullness, params[P_HUBER], params[P_DAMPING],
        )  # fmt: skip
    sc = start_score
    if params[P_ITERS] > 0:
        sc, e = _climb(
            table, pool, p, pose, rc, ca, sa, beams, fk, sigma2, params[P_LSTEP],
            params[P_ASTEP], int(params[P_ITERS]), fullness, max_evals,
        )  # fmt: skip
        evals += e
    else:
        sc, _, _ = _score(
            table, pool, p, pose[0], pose[1], pose[2], rc, ca, sa, beams, fk, sigma2, 1.0,
            0.0, fullness,
        )  # fmt: skip
        evals += 1
    if sc < start_score:
        pose[:] = poses[p]
        sc = start_score
    _, ll, matched = _score(
        table, pool, p, pose[0], pose[1], pose[2], rc, ca, sa, beams, fk, sigma2,
        params[P_LSIGMA2], params[P_NULL_LL], fullness,
    )  # fmt: skip
    poses[p, 0] = pose[0]
    poses[p, 1] = pose[1]
    poses[p, 2] = pose[2]
    out_score[p] = sc
    out_ll[p] = ll
    out_matched[p] = matched
    out_evals[p] = evals + 1


def _match_loop(table: np.ndarray, pool: np.ndarray, poses: np.ndarray, *rest: np.ndarray) -> None:
    """Match every particle (``prange``: in parallel where compiled so); ``rest`` are the
    arguments of :func:`_match_one` after ``poses``."""
    for p in numba.prange(poses.shape[0]):
        _match_one(table, pool, p, poses, *rest)


#: the particle loop, one thread (prange runs as range) and on numba's thread pool
_match_serial = numba.njit(cache=True, nogil=True)(_match_loop)
_match_parallel = numba.njit(cache=True, parallel=True)(_match_loop)


def scan_normals(
    ranges: np.ndarray, angles: np.ndarray, *, max_gap_m: float = 0.15, window: int = 2
) -> np.ndarray:
    """Surface normals ``(M, 2)`` of a scan's end points, in the sensor frame, pointing back
    at the sensor; ``(0, 0)`` where the neighbourhood is too small or not a line.

    The normal of beam ``i`` is the direction of least spread of the end points of beams
    ``i - window .. i + window`` that lie within ``max_gap_m`` of beam ``i``'s (at least 3
    points, and the spread across at most a third of that along).
    """
    r = np.asarray(ranges, dtype=np.float64)
    ok = np.isfinite(r)
    pts = np.stack(
        [np.where(ok, r, 0.0) * np.cos(angles), np.where(ok, r, 0.0) * np.sin(angles)], 1
    )
    m = r.size
    out = np.zeros((m, 2))
    offs = np.arange(-window, window + 1)
    idx = np.clip(np.arange(m)[:, None] + offs[None, :], 0, m - 1)  # (M, 2w+1)
    nb = pts[idx]  # (M, 2w+1, 2)
    near = ok[idx] & (np.linalg.norm(nb - pts[:, None, :], axis=2) <= max_gap_m)
    near &= (np.arange(m)[:, None] + offs[None, :] >= 0) & (
        np.arange(m)[:, None] + offs[None, :] < m
    )
    cnt = near.sum(axis=1)
    w = near[..., None].astype(np.float64)
    mean = (nb * w).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    d = (nb - mean[:, None, :]) * w
    cxx = (d[..., 0] ** 2).sum(1)
    cxy = (d[..., 0] * d[..., 1]).sum(1)
    cyy = (d[..., 1] ** 2).sum(1)
    # smallest eigenvector of [[cxx, cxy], [cxy, cyy]]
    tr = cxx + cyy
    disc = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4.0 + cxy**2, 0.0))
    lmin = tr / 2.0 - disc
    lmax = tr / 2.0 + disc
    nxv = cxy
    nyv = lmin - cxx
    deg = np.hypot(nxv, nyv) < 1e-12
    nxv = np.where(deg, lmin - cyy, nxv)
    nyv = np.where(deg, cxy, nyv)
    norm = np.hypot(nxv, nyv)
    good = ok & (cnt >= 3) & (lmax > 0) & (lmin <= lmax / 9.0) & (norm > 1e-12)
    n = np.zeros((m, 2))
    n[good, 0] = nxv[good] / norm[good]
    n[good, 1] = nyv[good] / norm[good]
    flip = (n * pts).sum(axis=1) > 0
    n[flip] *= -1.0
    out[good] = n[good]
    return out


def match_particles(
    table: np.ndarray,
    pool: np.ndarray,
    poses_cell: np.ndarray,
    range_cells: np.ndarray,
    angles: np.ndarray,
    beams: np.ndarray,
    params: np.ndarray,
    coarse_beams: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    *,
    parallel: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scan-match all particles (on numba's thread pool when ``parallel``; under CPU
    contention one thread is faster, as a parallel region waits for every thread).

    poses_cell : (P, 3) start poses (cells, rad); not modified
    range_cells : (M,) beam lengths in cells; angles : (M,) beam angles in the sensor frame
    beams : (B,) int64 indices of the beams to use (``coarse_beams`` in the coarse pass,
        default the same)
    normals : (M, 2) scan normals (:func:`scan_normals`) for the Gauss-Newton passes

    Returns ``(poses (P, 3), score (P,), log_likelihood (P,), matched (P,), evaluations
    (P,))``.
    """
    poses = np.array(poses_cell, dtype=np.float64, copy=True)
    n = poses.shape[0]
    score = np.zeros(n)
    ll = np.zeros(n)
    matched = np.zeros(n, dtype=np.int64)
    evals = np.zeros(n, dtype=np.int64)
    nrm = np.zeros((angles.size, 2)) if normals is None else np.asarray(normals, dtype=np.float64)
    (_match_parallel if parallel else _match_serial)(
        table,
        pool,
        poses,
        np.ascontiguousarray(range_cells, dtype=np.float64),
        np.cos(angles),
        np.sin(angles),
        np.ascontiguousarray(nrm[:, 0]),
        np.ascontiguousarray(nrm[:, 1]),
        np.ascontiguousarray(beams, dtype=np.int64),
        np.ascontiguousarray(beams if coarse_beams is None else coarse_beams, dtype=np.int64),
        np.ascontiguousarray(params, dtype=np.float64),
        score,
        ll,
        matched,
        evals,
    )
    return poses, score, ll, matched, evals


def score_pose(
    table: np.ndarray,
    pool: np.ndarray,
    p: int,
    pose_cell: np.ndarray,
    range_cells: np.ndarray,
    angles: np.ndarray,
    *,
    k: int = 1,
    sigma_cells: float = 1.0,
    lsigma_cells: float = 1.5,
    null_ll: float = -0.5,
    fullness: float = 0.1,
) -> tuple[float, float, int]:
    """``(score, log_likelihood, matched)`` of one pose for particle ``p`` (all beams)."""
    beams = np.flatnonzero(np.isfinite(range_cells)).astype(np.int64)
    return _score(
        table,
        pool,
        int(p),
        float(pose_cell[0]),
        float(pose_cell[1]),
        float(pose_cell[2]),
        np.ascontiguousarray(range_cells, dtype=np.float64),
        np.cos(angles),
        np.sin(angles),
        beams,
        int(k),
        sigma_cells**2,
        lsigma_cells**2,
        float(null_ll),
        float(fullness),
    )
