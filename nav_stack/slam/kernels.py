"""The SLAM's compiled kernels (numba): the hot loops of matching and mapping.

* :func:`score_blocks` — the branch-and-bound search's scores
  (:mod:`nav_stack.slam.matcher`): for each candidate ``(heading, ox, oy)`` the mean of
  one pyramid level over the scan's points at that heading, shifted by the offset, the
  look-ups clipped into the zero border, summed in float64.
* :func:`capped_distance` — the match grid's distance field
  (:mod:`nav_stack.slam.field`): the distance is capped a few cells out, so stamping a
  disc around each occupied cell is cheaper than a whole-grid distance transform.
* :func:`surface_cells`, :func:`nearest_surface`, :func:`surfaces_near` — the
  surfaces (centroid and normal per cell) and the nearest one to a point within a
  radius, found on a lattice of cells instead of a k-d tree.
* :func:`refine_system` — one Gauss–Newton linearisation of the point-to-surface
  refinement (:func:`nav_stack.slam.matcher._refine`).
* :func:`edge_errors`, :func:`graph_system` — the pose graph's edge errors and its
  normal equations as 3 × 3 blocks (:mod:`nav_stack.slam.posegraph`).
* :func:`log_odds_counts` — the hit and pass counts of the log-odds map
  (:mod:`nav_stack.slam.grid`), scan by scan, with a per-cell mark of the last scan
  that counted it instead of sorting cell keys.

They are compiled (or loaded from numba's disk cache) on first use, with
:class:`nav_stack.planner.search.jit`; :func:`warm_up` does that ahead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.planner.search import jit, once

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I32 = NDArray[np.int32]
I64 = NDArray[np.int64]


@jit
def score_blocks(table: F32, cx: I32, cy: I32, cand: I64, out: F64) -> None:
    """``out[k]`` = mean over points i of ``table[cy[a, i] + oy, cx[a, i] + ox]`` for
    ``cand[k] = (a, ox, oy)``, row and column clipped into the table."""
    h, w = table.shape
    n = cx.shape[1]
    inv = 1.0 / max(n, 1)
    for k in range(cand.shape[0]):
        a = cand[k, 0]
        ox = cand[k, 1]
        oy = cand[k, 2]
        acc = 0.0
        for i in range(n):
            c = cx[a, i] + ox
            r = cy[a, i] + oy
            if c < 0:
                c = 0
            elif c > w - 1:
                c = w - 1
            if r < 0:
                r = 0
            elif r > h - 1:
                r = h - 1
            acc += table[r, c]
        out[k] = acc * inv


@jit
def capped_distance(ci: I64, cj: I64, h: int, w: int, resolution: float, cap: float) -> F32:
    """(h, w) float32: the distance (m, between cell centres) from each cell to the
    nearest of the cells ``(cj[k], ci[k])`` (row, column), capped at ``cap``.

    Each listed cell stamps the disc of radius ``cap`` around it; the values are
    ``sqrt(di² + dj²) · resolution`` as a Euclidean distance transform gives them, so
    the field equals ``min(EDT · resolution, cap)``.
    """
    out = np.full((h, w), np.float32(cap))
    best = np.full((h, w), cap)
    rad = int(np.ceil(cap / resolution))
    for k in range(ci.shape[0]):
        c0 = ci[k]
        r0 = cj[k]
        for dr in range(-rad, rad + 1):
            r = r0 + dr
            if r < 0 or r >= h:
                continue
            for dc in range(-rad, rad + 1):
                c = c0 + dc
                if c < 0 or c >= w:
                    continue
                d = np.sqrt(float(dr * dr + dc * dc)) * resolution
                if d < best[r, c]:
                    best[r, c] = d
    for r in range(h):
        for c in range(w):
            out[r, c] = np.float32(best[r, c])
    return out


@jit
def surface_cells(rel: F64, resolution: float, h: int, w: int) -> tuple[F64, I32]:
    """Surfaces of points ``rel`` (M, 2), relative to the lower-left corner of an
    (h, w) lattice of ``resolution`` cells (every point inside it).

    Returns ``(K, 4)``: per occupied cell (in the order the points first reach them) the
    centroid of its points (relative, like ``rel``) and the unit normal of the points
    of its 3 × 3 neighbourhood (zero where fewer than three or no clear direction), and
    the (h, w) index of each cell's row in it (−1: no points).
    """
    idx = np.full((h, w), -1, np.int32)
    m = rel.shape[0]
    sums = np.zeros((m, 6))
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    k = 0
    for p in range(m):
        x = rel[p, 0]
        y = rel[p, 1]
        i = int(np.floor(x / resolution))
        j = int(np.floor(y / resolution))
        i = min(max(i, 0), w - 1)
        j = min(max(j, 0), h - 1)
        c = idx[j, i]
        if c < 0:
            c = k
            idx[j, i] = k
            ci[k] = i
            cj[k] = j
            k += 1
        sums[c, 0] += 1.0
        sums[c, 1] += x
        sums[c, 2] += y
        sums[c, 3] += x * x
        sums[c, 4] += x * y
        sums[c, 5] += y * y
    out = np.empty((k, 4))
    nb = np.empty(6)
    for c in range(k):
        nb[:] = 0.0
        for dj in range(-1, 2):
            jj = cj[c] + dj
            if jj < 0 or jj >= h:
                continue
            for di in range(-1, 2):
                ii = ci[c] + di
                if ii < 0 or ii >= w:
                    continue
                q = idx[jj, ii]
                if q >= 0:
                    for t in range(6):
                        nb[t] += sums[q, t]
        n = nb[0]
        bx = nb[1] / n
        by = nb[2] / n
        cxx = nb[3] / n - bx * bx
        cxy = nb[4] / n - bx * by
        cyy = nb[5] / n - by * by
        phi = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
        tr = cxx + cyy
        gap = np.sqrt(max((cxx - cyy) ** 2 + 4.0 * cxy * cxy, 0.0))
        out[c, 0] = sums[c, 1] / sums[c, 0]
        out[c, 1] = sums[c, 2] / sums[c, 0]
        if n >= 3 and gap > 0.5 * max(tr, 1e-12):
            out[c, 2] = -np.sin(phi)
            out[c, 3] = np.cos(phi)
        else:
            out[c, 2] = 0.0
            out[c, 3] = 0.0
    return out, idx


@jit
def nearest_surface(x: float, y: float, surf: F64, idx: I32, ox: float, oy: float,
                    resolution: float, radius: float) -> int:
    """Row of ``surf`` whose centroid (same frame as (x, y)) is nearest to (x, y) and
    nearer than ``radius``; −1 if none. ``idx`` is the lattice of :func:`surface_cells`
    with its lower-left corner at ``(ox, oy)``: only its cells within ``radius`` of the
    point's cell are looked at, which holds every centroid that near."""
    h, w = idx.shape
    u = x - ox
    v = y - oy
    i0 = int(np.floor(u / resolution))
    j0 = int(np.floor(v / resolution))
    m = int(np.ceil(radius / resolution))
    best = radius * radius
    found = -1
    for j in range(max(j0 - m, 0), min(j0 + m + 1, h)):
        for i in range(max(i0 - m, 0), min(i0 + m + 1, w)):
            q = idx[j, i]
            if q < 0:
                continue
            ex = x - surf[q, 0]
            ey = y - surf[q, 1]
            d2 = ex * ex + ey * ey
            if d2 < best:
                best = d2
                found = q
    return found


@jit
def surfaces_near(xy: F64, surf: F64, idx: I32, ox: float, oy: float, resolution: float,
                  radius: float) -> I64:
    """:func:`nearest_surface` of every point of ``xy`` (M, 2)."""
    out = np.empty(xy.shape[0], np.int64)
    for p in range(xy.shape[0]):
        out[p] = nearest_surface(xy[p, 0], xy[p, 1], surf, idx, ox, oy, resolution, radius)
    return out


@jit
def refine_system(points: F64, x: float, y: float, th: float, surf: F64, idx: I32, ox: float,
                  oy: float, resolution: float, radius: float, huber: float,
                  H: F64, g: F64) -> int:
    """One Gauss–Newton linearisation of the point-to-surface refinement
    (:func:`nav_stack.slam.matcher._refine`) at pose (x, y, θ): fills ``H`` (3, 3) =
    JᵀWJ and ``g`` (3,) = JᵀWr over the points (base_link) whose nearest surface lies
    within ``radius``; returns how many there are."""
    c = np.cos(th)
    s = np.sin(th)
    H[:, :] = 0.0
    g[:] = 0.0
    used = 0
    J = np.empty(3)
    for p in range(points.shape[0]):
        px = points[p, 0]
        py = points[p, 1]
        wx = x + c * px - s * py
        wy = y + s * px + c * py
        q = nearest_surface(wx, wy, surf, idx, ox, oy, resolution, radius)
        if q < 0:
            continue
        used += 1
        ex = wx - surf[q, 0]
        ey = wy - surf[q, 1]
        tx = -s * px - c * py
        ty = c * px - s * py
        nx = surf[q, 2]
        ny = surf[q, 3]
        line = nx != 0.0 or ny != 0.0
        for t in range(1 if line else 2):
            if line:
                r = nx * ex + ny * ey
                J[0] = nx
                J[1] = ny
                J[2] = nx * tx + ny * ty
            elif t == 0:
                r = ex
                J[0] = 1.0
                J[1] = 0.0
                J[2] = tx
            else:
                r = ey
                J[0] = 0.0
                J[1] = 1.0
                J[2] = ty
            a = abs(r)
            wgt = 1.0 if a <= huber else huber / max(a, 1e-12)
            for u in range(3):
                g[u] += wgt * J[u] * r
                for v in range(3):
                    H[u, v] += wgt * J[u] * J[v]
    return used


@jit
def _wrap(a: float) -> float:
    """Wrap to [−π, π) as :func:`nav_stack.geometry.wrap_angle` does."""
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi


@jit
def _edge_error(x: F64, z: F64, a: int, b: int, k: int) -> tuple:
    """Edge ``k`` from node ``a`` to ``b``: its error ``(e0, e1, e2)`` and the terms its
    Jacobian needs: cos and sin of θ_a and of the measured turn, and the nodes'
    offset (dx, dy)."""
    ci = np.cos(x[a, 2])
    si = np.sin(x[a, 2])
    cz = np.cos(z[k, 2])
    sz = np.sin(z[k, 2])
    dx = x[b, 0] - x[a, 0]
    dy = x[b, 1] - x[a, 1]
    ux = ci * dx + si * dy - z[k, 0]
    uy = -si * dx + ci * dy - z[k, 1]
    e0 = cz * ux + sz * uy
    e1 = -sz * ux + cz * uy
    e2 = _wrap(x[b, 2] - x[a, 2] - z[k, 2])
    return e0, e1, e2, ci, si, cz, sz, dx, dy


@jit
def edge_errors(x: F64, i: I64, j: I64, z: F64, info: F64, e: F64, m2: F64) -> None:
    """Errors ``e`` (E, 3) of the pose graph's edges at nodes ``x`` and their squared
    Mahalanobis distances ``m2`` (E,) (:mod:`nav_stack.slam.posegraph`)."""
    for k in range(i.shape[0]):
        e0, e1, e2 = _edge_error(x, z, i[k], j[k], k)[:3]
        e[k, 0] = e0
        e[k, 1] = e1
        e[k, 2] = e2
        acc = 0.0
        for r in range(3):
            er = e0 if r == 0 else (e1 if r == 1 else e2)
            acc += er * (info[k, r, 0] * e0 + info[k, r, 1] * e1 + info[k, r, 2] * e2)
        m2[k] = acc


@jit
def graph_system(x: F64, i: I64, j: I64, z: F64, info: F64, w: F64, col: I64, slot: I64,
                 D: F64, Off: F64, rhs: F64) -> None:
    """The normal equations of the pose graph at ``x``: ``D`` (F, 3, 3) the diagonal
    blocks of the free nodes, ``Off`` (P, 3, 3) the off-diagonal blocks (row block <
    column block; ``slot[k]`` the one of edge k, −1 if a node is fixed) and ``rhs``
    (3F,) = Σ JᵀΩe, with each edge's information times its weight ``w``."""
    D[:] = 0.0
    Off[:] = 0.0
    rhs[:] = 0.0
    A = np.zeros((3, 3))
    B = np.zeros((3, 3))
    Wk = np.empty((3, 3))
    AtW = np.empty((3, 3))
    BtW = np.empty((3, 3))
    e = np.empty(3)
    for k in range(i.shape[0]):
        a = i[k]
        b = j[k]
        e[0], e[1], e[2], ci, si, cz, sz, dx, dy = _edge_error(x, z, a, b, k)
        # M = R_zᵀ R_iᵀ = R(−(θ_i + θ_z)); B = [[M, 0], [0, 1]], A = −B but column 2.
        cm = np.cos(x[a, 2] + z[k, 2])
        sm = np.sin(x[a, 2] + z[k, 2])
        B[0, 0] = cm
        B[0, 1] = sm
        B[1, 0] = -sm
        B[1, 1] = cm
        B[2, 2] = 1.0
        A[0, 0] = -cm
        A[0, 1] = -sm
        A[1, 0] = sm
        A[1, 1] = -cm
        gx = -si * dx + ci * dy
        gy = -ci * dx - si * dy
        A[0, 2] = cz * gx + sz * gy
        A[1, 2] = -sz * gx + cz * gy
        A[2, 2] = -1.0
        for r in range(3):
            for c in range(3):
                Wk[r, c] = info[k, r, c] * w[k]
        for r in range(3):
            for c in range(3):
                sa = 0.0
                sb = 0.0
                for t in range(3):
                    sa += A[t, r] * Wk[t, c]
                    sb += B[t, r] * Wk[t, c]
                AtW[r, c] = sa
                BtW[r, c] = sb
        pa = col[a]
        pb = col[b]
        if pa >= 0:
            for r in range(3):
                acc = 0.0
                for t in range(3):
                    acc += AtW[r, t] * e[t]
                rhs[3 * pa + r] += acc
                for c in range(3):
                    acc = 0.0
                    for t in range(3):
                        acc += AtW[r, t] * A[t, c]
                    D[pa, r, c] += acc
        if pb >= 0:
            for r in range(3):
                acc = 0.0
                for t in range(3):
                    acc += BtW[r, t] * e[t]
                rhs[3 * pb + r] += acc
                for c in range(3):
                    acc = 0.0
                    for t in range(3):
                        acc += BtW[r, t] * B[t, c]
                    D[pb, r, c] += acc
        q = slot[k]
        if q >= 0:
            for r in range(3):
                for c in range(3):
                    acc = 0.0
                    if pa < pb:  # block (a, b) = AᵀΩB
                        for t in range(3):
                            acc += AtW[r, t] * B[t, c]
                    else:  # block (b, a) = BᵀΩA
                        for t in range(3):
                            acc += BtW[r, t] * A[t, c]
                    Off[q, r, c] += acc


@jit
def log_odds_counts(ends: F64, is_hit: NDArray[np.bool_], origins: F64, start: I64,
                    lo_x: float, lo_y: float, res: float, step: float, h: int, w: int,
                    hits: I64, passes: I64) -> None:
    """Hit and pass counts of scans (:func:`nav_stack.slam.grid.build_log_odds`).

    Scan ``s`` has the rays ``start[s]:start[s + 1]`` of ``ends`` (R, 2) from its sensor
    origin ``origins[s]``; ``hits`` and ``passes`` (h·w,) are added to. A cell counts
    at most once per scan, as a hit if a returned ray ends in it, else as a pass if a
    ray's samples (every ``step`` up to, not into, its end cell) visit it.
    """
    ncell = h * w
    hit_mark = np.full(ncell, -1, np.int64)
    pass_mark = np.full(ncell, -1, np.int64)
    for s in range(start.shape[0] - 1):
        for r in range(start[s], start[s + 1]):
            if is_hit[r]:
                cx = int(np.floor((ends[r, 0] - lo_x) / res))
                cy = int(np.floor((ends[r, 1] - lo_y) / res))
                cell = cy * w + cx
                if hit_mark[cell] != s:
                    hit_mark[cell] = s
                    hits[cell] += 1
        sx = origins[s, 0]
        sy = origins[s, 1]
        ox = np.float32((sx - lo_x) / res)
        oy = np.float32((sy - lo_y) / res)
        for r in range(start[s], start[s + 1]):
            vx64 = ends[r, 0] - sx
            vy64 = ends[r, 1] - sy
            length = np.hypot(vx64, vy64)
            n = int(np.ceil((length - 0.5 * res) / step))
            inv = np.float32(step / max(length, 1e-12))
            vx = np.float32(vx64 / res)
            vy = np.float32(vy64 / res)
            last = -1
            for k in range(n):
                frac = np.float32(k) * inv
                cx = int(ox + frac * vx)
                cy = int(oy + frac * vy)
                cell = cy * w + cx
                if cell == last:
                    continue
                last = cell
                if hit_mark[cell] != s and pass_mark[cell] != s:
                    pass_mark[cell] = s
                    passes[cell] += 1


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel on tiny inputs, once per process."""
    table = np.zeros((4, 4), np.float32)
    cx = np.zeros((1, 2), np.int32)
    cand = np.zeros((1, 3), np.int64)
    score_blocks(table, cx, cx, cand, np.zeros(1))
    ij = np.zeros(1, np.int64)
    capped_distance(ij, ij, 3, 3, 0.1, 0.25)
    pts = np.array([[0.05, 0.05], [0.12, 0.07], [0.15, 0.18]])
    surf, idx = surface_cells(pts, 0.1, 3, 3)
    surfaces_near(pts, surf, idx, 0.0, 0.0, 0.1, 0.2)
    refine_system(pts, 0.0, 0.0, 0.0, surf, idx, 0.0, 0.0, 0.1, 0.2, 0.06, np.zeros((3, 3)),
                  np.zeros(3))
    x = np.zeros((2, 3))
    i = np.zeros(1, np.int64)
    j = np.ones(1, np.int64)
    z = np.zeros((1, 3))
    info = np.eye(3)[None]
    edge_errors(x, i, j, z, info, np.zeros((1, 3)), np.zeros(1))
    graph_system(x, i, j, z, info, np.ones(1), np.array([-1, 0]), np.array([-1]),
                 np.zeros((1, 3, 3)), np.zeros((0, 3, 3)), np.zeros(3))
    counts = np.zeros(16, np.int64)
    log_odds_counts(np.array([[0.3, 0.3]]), np.ones(1, np.bool_), np.array([[0.05, 0.05]]),
                    np.array([0, 1]), 0.0, 0.0, 0.1, 0.05, 4, 4, counts, counts.copy())
