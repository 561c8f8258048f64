"""The costmap's compiled kernels (numba): ray tracing, marking, footprint clearing,
layer combination, map sampling and the inflation's distance transform.

Each kernel does in one pass over its cells what :mod:`nav_stack.costmap.layers`
otherwise did in a dozen numpy passes with temporaries, and each gives the same
cells bit for bit: the same float operations in the same order (no fastmath, so no
fused multiply-adds), the same truncations, the same integer Bresenham steps.

* :func:`raytrace` is costmap_2d's ``raytraceFreespace`` for one scan: end points
  clipped onto the grid in ROS's order, Bresenham lines capped at ``max_cells``, FREE
  along them; with ``marking_confirmations`` the pass counts per cell are kept in a
  scratch grid (all zero between calls) instead of sorting the visited cells.
* :func:`edt_inflate` is the inflation: an exact squared Euclidean distance
  transform in integers (a column pass, then per row the lower envelope of parabolas
  of Felzenszwalb & Huttenlocher), cut at R² + 1, looked up in the cost table and
  combined with the old costs, only in the box, and only for the cells within R of a
  LETHAL cell. It equals OpenCV's and SciPy's transforms after their rounding (both
  are exact on these grids). Given the costs of a fixed set of LETHAL cells (a fixed
  costmap's map walls, made once), only the other LETHAL cells are transformed.
* :func:`grid_cells`, :func:`confirm_marks`, :func:`fill_polygon`, :func:`combine`,
  :func:`write_sampled` and :func:`shift` are the obstacle layer's marking, the
  footprint clearing (:func:`nav_stack.footprint.rasterise`'s cells), the layers'
  combination, the rolling static layer's sampling and the rolling window's move.

Kernels take whole C-contiguous grids and a half-open box ``(c0, r0, c1, r1)``, so
one compiled version serves every box. They are compiled (or loaded from numba's
disk cache) on first use; :func:`warm_up` does that ahead, and the layers call it
when they are made, so the compile never lands in a control tick.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.planner.search import jit, once

_FREE = 0
_LETHAL = 254
_UNKNOWN = 255

U8 = NDArray[np.uint8]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


@jit
def raytrace(data: U8, hits: U8, passes: NDArray[np.int32], ends: F64, ox: float, oy: float,
             gx: float, gy: float, res: float, x0: int, y0: int, max_cells: int,
             backoff: float, returns: I64, lethal_at: int, box: I64) -> int:
    """FREE along the rays from cell ``(x0, y0)`` to ``ends`` ((M, 2) world points).

    ``data`` (H, W) uint8 is the obstacle layer's grid. ``hits`` (H, W) uint8 and
    ``passes`` (H·W,) int32 (zero on entry and on return) are used when ``hits.size``
    is not 0 (marking_confirmations > 1): each ray through a cell takes one unit of
    evidence away, at most two a scan, not counting the rays ending on one of
    ``returns`` (flat cells of the returns, one entry per return); a cell left with
    ``lethal_at`` units stays LETHAL (the cells passed are found again by a sweep of
    the rays' box, which holds every line, instead of a list of them). ``max_cells``
    < 0: no cap. ``box`` (4,) int64 gets the box of the end cells and the start cell.
    Returns the number of rays traced (0: nothing was done, ``box`` untouched).
    """
    h, w = data.shape
    flat = data.ravel()
    use_hits = hits.size == h * w
    end_x = gx + w * res
    end_y = gy + h * res
    n_rays = 0
    bc0, br0, bc1, br1 = x0, y0, x0, y0
    ex = np.empty(ends.shape[0], np.int64)
    ey = np.empty(ends.shape[0], np.int64)
    for j in range(ends.shape[0]):
        # an end off the grid moves onto its edge along the ray, in ROS's order
        wx, wy = ends[j, 0], ends[j, 1]
        a, b = wx - ox, wy - oy
        if wx < gx:
            wx, wy = gx, oy + b * ((gx - ox) / a)
        if wy < gy:
            wx, wy = ox + a * ((gy - oy) / b), gy
        if wx > end_x:
            wx, wy = end_x - backoff, oy + b * ((end_x - ox) / a)
        if wy > end_y:
            wx, wy = ox + a * ((end_y - oy) / b), end_y - backoff
        if not (wx >= gx and wy >= gy):
            continue
        cx = int((wx - gx) / res)  # trunc, as the C++ int cast
        cy = int((wy - gy) / res)
        if cx >= w or cy >= h:
            continue
        ex[n_rays] = cx
        ey[n_rays] = cy
        n_rays += 1
        bc0, br0 = min(bc0, cx), min(br0, cy)
        bc1, br1 = max(bc1, cx), max(br1, cy)
    if n_rays == 0:
        return 0
    start = y0 * w + x0
    tc0, tr0, tc1, tr1 = x0, y0, x0, y0  # the box of the lines as traced (capped)
    for j in range(n_rays):
        dx = ex[j] - x0
        dy = ey[j] - y0
        adx, ady = abs(dx), abs(dy)
        sx = 1 if dx > 0 else -1
        sy = w if dy > 0 else -w
        if adx >= ady:
            da, db, step_a, step_b = adx, ady, sx, sy
        else:
            da, db, step_a, step_b = ady, adx, sy, sx
        end = da
        if max_cells >= 0:
            dist = math.hypot(float(dx), float(dy))
            scale = 1.0 if dist == 0.0 else min(1.0, max_cells / dist)
            end = min(int(scale * da), da)
        off = start
        rem = da // 2
        if use_hits:
            last = off
            for _ in range(end + 1):
                flat[off] = _FREE
                passes[off] = (passes[off] + 2) | 1  # two per pass, bit 0: passed
                last = off
                off += step_a
                rem += db
                if rem >= da:
                    rem -= da
                    off += step_b
            # the line lies in the box of its two end cells
            lr, lc = last // w, last % w
            tc0, tr0 = min(tc0, lc), min(tr0, lr)
            tc1, tr1 = max(tc1, lc), max(tr1, lr)
        else:
            for _ in range(end + 1):
                flat[off] = _FREE
                off += step_a
                rem += db
                if rem >= da:
                    rem -= da
                    off += step_b
    if use_hits:
        for j in range(returns.size):  # a ray ending in a return's cell does not count
            f = returns[j]
            if passes[f] > 1:
                passes[f] -= 2
        # every cell passed (even if only by rays ending in it): its passes (at most
        # two) taken from its evidence, LETHAL again if enough is left; the cells are
        # independent, so a sweep of the lines' box in selects
        for r in range(tr0, tr1 + 1):
            prow = passes[r * w + tc0:r * w + tc1 + 1]
            hrow = hits[r, tc0:tc1 + 1]
            drow = data[r, tc0:tc1 + 1]
            for c in range(prow.size):
                p = prow[c]
                passed = (p & 1) != 0
                old = np.int32(hrow[c])
                left = max(old - min(p >> 1, 2), 0)
                hrow[c] = left if passed else old
                drow[c] = _LETHAL if passed & (left >= lethal_at) else drow[c]
                prow[c] = 0
    box[0], box[1], box[2], box[3] = bc0, br0, bc1 + 1, br1 + 1
    return n_rays


@jit
def grid_cells(points: F64, ox: float, oy: float, range_sq: float, gx: float, gy: float,
               res: float, h: int, w: int, floor_cells: bool) -> I64:
    """Flat cells (K,) of the ``points`` ((M, 2) world) on an (h, w) grid at ``(gx, gy)``.

    ``floor_cells``: every point on the grid, cell = floor (the returns' cells);
    otherwise the obstacle layer's marking rule: points closer than ``sqrt(range_sq)``
    to ``(ox, oy)``, at or past the origin, cell = trunc (the C++ int cast).
    """
    out = np.empty(points.shape[0], np.int64)
    n = 0
    for j in range(points.shape[0]):
        px, py = points[j, 0], points[j, 1]
        if floor_cells:
            fx, fy = (px - gx) / res, (py - gy) / res
            if not (fx >= 0.0 and fy >= 0.0 and fx < w and fy < h):
                continue
            out[n] = math.floor(fy) * w + math.floor(fx)
        else:
            dx, dy = px - ox, py - oy
            if not (dx * dx + dy * dy < range_sq and px >= gx and py >= gy):
                continue
            fx, fy = (px - gx) / res, (py - gy) / res
            if not (fx < w and fy < h):
                continue
            out[n] = int(fy) * w + int(fx)
        n += 1
    return out[:n]


@jit
def shift(grid: NDArray[Any], dcol: int, drow: int, fill: Any) -> None:
    """:func:`nav_stack.costmap.layers.shift_grid` on a 2-D grid: rows and columns
    walked in the order that reads every cell before it is overwritten."""
    h, w = grid.shape
    if abs(dcol) >= w or abs(drow) >= h:
        grid[:, :] = fill
        return
    for i in range(h):
        r = i if drow >= 0 else h - 1 - i
        sr = r + drow
        dst = grid[r]
        if sr < 0 or sr >= h:
            dst[:] = fill
            continue
        src = grid[sr]
        if dcol >= 0:
            for c in range(w - dcol):
                dst[c] = src[c + dcol]
            for c in range(w - dcol, w):
                dst[c] = fill
        else:
            for c in range(w - 1, -dcol - 1, -1):
                dst[c] = src[c + dcol]
            for c in range(-dcol):
                dst[c] = fill


@jit
def confirm_marks(data: U8, hits: U8, last_hit: F64, last_marked: F64, cells: I64,
                  stamp: float, window: float, weight: int, cap: int, lethal_at: int,
                  box: I64) -> int:
    """navexec's marking_confirmations: ``weight`` units of evidence per return.

    ``cells`` (K,) flat cells of the returns to mark (one entry per return). Per
    cell: evidence older than ``window`` is forgotten, then ``weight ×`` returns are
    added (at most ``cap``); a cell with ``lethal_at`` units is set LETHAL (and its
    ``last_marked``, when that has cells, to ``stamp``). ``box`` gets the box of the
    cells set LETHAL. Returns how many were.
    """
    w = data.shape[1]
    flat = data.ravel()
    hf = hits.ravel()
    lf = last_hit.ravel()
    mf = last_marked.ravel()
    use_marked = mf.size == flat.size
    order = np.sort(cells)
    n_ok = 0
    c0, r0, c1, r1 = w, data.shape[0], -1, -1
    j = 0
    while j < order.size:
        f = order[j]
        n = 0
        while j < order.size and order[j] == f:  # the returns in this cell
            n += 1
            j += 1
        if stamp - lf[f] > window:
            hf[f] = 0
        hf[f] = min(np.int32(hf[f]) + weight * n, cap)
        lf[f] = stamp
        if hf[f] >= lethal_at:
            flat[f] = _LETHAL
            if use_marked:
                mf[f] = stamp
            c, r = f % w, f // w
            c0, r0, c1, r1 = min(c0, c), min(r0, r), max(c1, c), max(r1, r)
            n_ok += 1
    box[0], box[1], box[2], box[3] = c0, r0, c1 + 1, r1 + 1
    return n_ok


@jit
def fill_polygon(data: U8, poly: F64, ox: float, oy: float, res: float, value: int,
                 box: I64) -> int:
    """Set ``value`` in the cells of ``data`` under ``poly`` ((N, 2) world), as
    :func:`nav_stack.footprint.rasterise` with its outline picks them (cells off the
    grid dropped). ``box`` gets the box of the cells set; returns how many were.
    """
    h, w = data.shape
    n = poly.shape[0]
    vc = np.empty(n, np.int64)
    vr = np.empty(n, np.int64)
    for i in range(n):
        vc[i] = math.floor((poly[i, 0] - ox) / res)
        vr[i] = math.floor((poly[i, 1] - oy) / res)
    c0, c1, r0, r1 = vc.min(), vc.max(), vr.min(), vr.max()
    nc, nr = c1 - c0 + 1, r1 - r0 + 1
    mask = np.zeros((nr, nc), np.bool_)
    # inside: the even-odd crossings of each row of centres (edge j-1 -> j)
    xi = np.empty(n)
    yi = np.empty(n)
    xj = np.empty(n)
    yj = np.empty(n)
    slope = np.empty(n)
    m = 0
    for i in range(n):
        k = (i - 1) % n
        if poly[i, 1] != poly[k, 1]:
            xi[m], yi[m], xj[m], yj[m] = poly[i, 0], poly[i, 1], poly[k, 0], poly[k, 1]
            slope[m] = (xj[m] - xi[m]) / (yj[m] - yi[m])
            m += 1
    xc = np.empty(m)
    for rr in range(nr):
        y = oy + ((r0 + rr) + 0.5) * res
        nx = 0
        for e in range(m):
            if (yi[e] > y) != (yj[e] > y):
                xc[nx] = xi[e] + (y - yi[e]) * slope[e]
                nx += 1
        if nx == 0:
            continue
        for cc in range(nc):
            x = ox + ((c0 + cc) + 0.5) * res
            odd = False
            for e in range(nx):
                if x < xc[e]:
                    odd = not odd
            mask[rr, cc] = odd
    # outline: costmap_2d's Bresenham lines between consecutive vertex cells
    for i in range(n):
        k = (i + 1) % n
        dx, dy = vc[k] - vc[i], vr[k] - vr[i]
        adx, ady = abs(dx), abs(dy)
        sx = 1 if dx > 0 else -1
        sy = 1 if dy > 0 else -1
        x_dom = adx >= ady
        da = adx if x_dom else ady
        db = ady if x_dom else adx
        half = da // 2
        for s in range(da + 1):
            kk = (half + s * db) // max(da, 1)
            if x_dom:
                mask[vr[i] + sy * kk - r0, vc[i] + sx * s - c0] = True
            else:
                mask[vr[i] + sy * s - r0, vc[i] + sx * kk - c0] = True
    count = 0
    bc0, br0, bc1, br1 = w, h, -1, -1
    for rr in range(max(0, -r0), min(nr, h - r0)):
        r = r0 + rr
        for cc in range(max(0, -c0), min(nc, w - c0)):
            if mask[rr, cc]:
                c = c0 + cc
                data[r, c] = value
                count += 1
                bc0, br0, bc1, br1 = min(bc0, c), min(br0, r), max(bc1, c), max(br1, r)
    box[0], box[1], box[2], box[3] = bc0, br0, bc1 + 1, br1 + 1
    return count


@jit
def combine(master: U8, layer: U8, c0: int, r0: int, c1: int, r1: int, use_max: bool) -> None:
    """costmap_2d's ``updateWithMax`` (``use_max``) or ``updateWithOverwrite`` in a box:
    the layer's NO_INFORMATION is skipped; with max, anything beats a master 255.
    (Row slices indexed from 0 and branch-free selects, so the rows vectorise.)"""
    for r in range(r0, r1):
        mrow = master[r, c0:c1]
        lrow = layer[r, c0:c1]
        if use_max:
            for c in range(mrow.size):
                v = lrow[c]
                old = mrow[c]
                take = (v != _UNKNOWN) & ((old == _UNKNOWN) | (old < v))
                mrow[c] = v if take else old
        else:
            for c in range(mrow.size):
                v = lrow[c]
                mrow[c] = mrow[c] if v == _UNKNOWN else v


@jit
def write_sampled(dst: U8, costs: U8, ox: float, oy: float, res: float, c0: int, r0: int,
                  c1: int, r1: int, tx: float, ty: float, cs: float, sn: float,
                  use_max: bool) -> None:
    """The rolling static layer's write: map cells sampled at the window's centres.

    The centres of box ``(c0, r0, c1, r1)`` of a grid at ``(ox, oy)`` with cells of
    ``res`` are ``x = ox + (c + 0.5)·res``, ``y = oy + (r + 0.5)·res``; cell (r, c)
    reads map cell ``(floor(tx + cs·x - sn·y), floor(ty + sn·x + cs·y))`` (grid
    coordinates in map cells, as :meth:`~nav_stack.costmap.layers.StaticLayer.sample`
    computes them, term by term); cells off the map are not written; ``use_max``
    keeps the larger of map and master.
    """
    mh, mw = costs.shape
    nc, nr = c1 - c0, r1 - r0
    col_a = np.empty(nc)
    row_a = np.empty(nc)
    for c in range(nc):
        x = ox + (float(c0 + c) + 0.5) * res
        col_a[c] = tx + cs * x
        row_a[c] = ty + sn * x
    col_b = np.empty(nr)
    row_b = np.empty(nr)
    for r in range(nr):
        y = oy + (float(r0 + r) + 0.5) * res
        col_b[r] = sn * y
        row_b[r] = cs * y
    for r in range(nr):
        for c in range(nc):
            mc = math.floor(col_a[c] - col_b[r])
            mr = math.floor(row_a[c] + row_b[r])
            if mc < 0 or mc >= mw or mr < 0 or mr >= mh:
                continue
            v = costs[mr, mc]
            if use_max:
                v = max(v, dst[r0 + r, c0 + c])
            dst[r0 + r, c0 + c] = v


@jit
def write_sampled_aligned(dst: U8, costs: U8, cols: I64, rows: I64, c0: int, r0: int,
                          use_max: bool) -> None:
    """As :func:`write_sampled` for an axis-aligned map: map column ``cols[c]``, row ``rows[r]``."""
    mh, mw = costs.shape
    for r in range(rows.size):
        mr = rows[r]
        if mr < 0 or mr >= mh:
            continue
        for c in range(cols.size):
            mc = cols[c]
            if mc < 0 or mc >= mw:
                continue
            v = costs[mr, mc]
            if use_max:
                v = max(v, dst[r0 + r, c0 + c])
            dst[r0 + r, c0 + c] = v


@jit
def _edt_stretches(grid: U8, dist_out: NDArray[np.int32], write: bool, rr: int, wc0: int,
                   lo: int, hi: int, k: int, v: I64, gv: I64, zn: I64, zd: I64, cap: int,
                   table: U8, threshold: int) -> None:
    """Row ``rr`` of :func:`edt_inflate` from its envelope ``v[:k + 1]``, stretch by
    stretch: stretch j is the whole cells x with start_j <= x < start_(j+1), and of
    those only the ones nearer than ``cap`` are written."""
    x1 = lo
    for j in range(k + 1):
        x0 = x1
        # ceil(zn / zd); exact: a quotient off an integer is at least 1 / zd from
        # it, more than its rounding error |zn / zd|·2^-53
        x1 = min(max(math.ceil(zn[j + 1] / zd[j + 1]), lo), hi) if j < k else hi
        q = v[j]
        gq2 = gv[j]
        room = cap - 1 - gq2
        if room < 0:
            continue
        reach = np.int64(math.sqrt(room))
        while reach * reach > room:
            reach -= 1
        while (reach + 1) * (reach + 1) <= room:
            reach += 1
        xa, xb = max(x0, q - reach), min(x1, q + reach + 1)
        if xb <= xa:
            continue
        if not write:
            for x in range(xa, xb):
                dist_out[rr, wc0 + x] = (x - q) * (x - q) + gq2
            continue
        row = grid[rr, wc0 + xa:wc0 + xb]
        for i in range(row.size):  # selects, no branches
            dq = xa + i - q
            new = table[dq * dq + gq2]
            old = row[i]
            unknown = new if new >= threshold else old
            row[i] = unknown if old == _UNKNOWN else max(old, new)


@jit
def edt_inflate(grid: U8, base: U8, wc0: int, wr0: int, wc1: int, wr1: int, c0: int, r0: int,
                c1: int, r1: int, radius: int, cap: int, table: U8, threshold: int,
                dist_out: NDArray[np.int32]) -> int:
    """The inflation of ``grid`` in box ``(c0, r0, c1, r1)``, in place.

    LETHAL cells of the window ``(wc0, wr0, wc1, wr1)`` (the box grown by ``radius``)
    count. Per box cell: ``n`` = squared distance in cells to the nearest one, cut to
    ``cap`` (``radius² + 1`` for the inflation); exact below ``(radius + 1)²``, as
    columns farther than ``radius`` from every LETHAL cell are left out, so ``cap``
    must be at most that. ``new = table[n]``; the cell takes ``max(old, new)``,
    except that an old NO_INFORMATION only takes a ``new >= threshold``; cells at
    ``cap`` are skipped (``table[cap]`` must be 0 and ``threshold`` >= 1: they keep
    their value). The distances are all found before a cell is written. With cells
    in ``dist_out`` ((H, W) int32) ``n`` goes there for the box instead and ``grid``
    is not written. ``radius`` < 32766.

    ``base`` (with cells: same shape as ``grid``) is what a fixed set S of LETHAL
    cells gives, made once: ``table`` of the distance to S, 254 exactly on S. The
    table falls with the distance, so when S ⊆ M (the LETHAL cells) in the window,
    the cost from M is ``max(base, cost from M \\ S)``, and the combination with the
    old cell can take the two in turn (the NO_INFORMATION rule included): the box
    takes ``base`` in one pass, then only the cells near the LETHAL cells outside S
    (obstacles off the map's walls, usually few) are transformed.

    Returns 1 when done, 0 when the window has no LETHAL cell (outside S with a
    ``base``; then nothing more is written), -1 when a cell of S in the window is
    not LETHAL (nothing is written: call again without ``base``).
    """
    hh, ww = wr1 - wr0, wc1 - wc0
    far = radius + 1  # a column distance past the radius: that column cannot matter
    use_base = base.size > 0
    if use_base:
        bad = 0
        for r in range(hh):
            src = grid[wr0 + r, wc0:wc1]
            sb = base[wr0 + r, wc0:wc1]
            for c in range(ww):
                bad += (sb[c] == _LETHAL) & (src[c] != _LETHAL)
            if bad:
                return -1
        for r in range(r0, r1):  # the costs from S
            row = grid[r, c0:c1]
            sb = base[r, c0:c1]
            for c in range(row.size):
                old = row[c]
                new = sb[c]
                unknown = new if new >= threshold else old
                row[c] = unknown if old == _UNKNOWN else max(old, new)
    g = np.empty((hh, ww), np.int16)
    # column pass: distance along the column to the nearest LETHAL cell (outside S
    # with a base), at most far (row slices indexed from 0 and selects: they vectorise)
    n_lethal = 0
    prev = np.full(ww, np.int16(far - 1))
    for r in range(hh):
        src = grid[wr0 + r, wc0:wc1]
        sb = base[wr0 + r, wc0:wc1] if use_base else src
        dst = g[r]
        for c in range(ww):
            lethal = (src[c] == _LETHAL) & ((sb[c] != _LETHAL) | (not use_base))
            n_lethal += lethal
            dst[c] = 0 if lethal else min(prev[c] + 1, far)
        prev = dst
    if n_lethal == 0:
        return 0
    for r in range(hh - 2, -1, -1):
        below = g[r + 1]
        dst = g[r]
        for c in range(ww):
            dst[c] = min(dst[c], below[c] + 1)
    # row pass over the box rows: lower envelope of the parabolas (x - q)² + g(q)² of
    # the columns q within the radius (Felzenszwalb & Huttenlocher), exact: each
    # parabola's start is kept as a fraction zn / zd (where it meets the one before),
    # compared by cross-multiplying, so the envelope needs no division
    v = np.empty(ww + 1, np.int64)  # the envelope's columns
    gv = np.empty(ww + 1, np.int64)  # their g(q)²
    fv = np.empty(ww + 1, np.int64)  # their q² + g(q)²
    zn = np.empty(ww + 1, np.int64)  # where each starts to be the lowest: zn / zd
    zd = np.empty(ww + 1, np.int64)
    write = dist_out.size == 0
    lo, hi = c0 - wc0, c1 - wc0
    n_row = np.empty(hi - lo, np.int64)  # the row's distances, cut at cap
    for r in range(r0 - wr0, r1 - wr0):
        rr = wr0 + r
        grow = g[r]
        k = -1
        for q in range(ww):
            gq = np.int64(grow[q])
            if gq >= far:
                continue
            fq = q * q + gq * gq
            num, den = lo, 1
            while k >= 0:
                # q and v[k] are equal at x = num / den and q is below after it: v[k]
                # is hidden when that is at or before its own start
                num = fq - fv[k]
                den = 2 * (q - v[k])
                if num * zd[k] <= zn[k] * den:
                    k -= 1
                    num, den = lo, 1
                    continue
                break
            if k >= 0 and num >= (hi - 1) * den:
                continue  # never below inside the box: leaving it out changes nothing
            k += 1
            v[k], gv[k], fv[k], zn[k], zd[k] = q, gq * gq, fq, num, den
        if not write:
            dist_out[rr, c0:c1] = cap
        # cells more than radius columns from every parabola's are past cap
        xa = max(lo, v[0] - radius) if k >= 0 else hi
        xb = min(hi, v[k] + radius + 1) if k >= 0 else hi
        if xb <= xa:
            continue  # nothing within reach in this row: every cell keeps its value
        if 4 * (k + 1) < xb - xa:
            # few parabolas for the cells: stretch by stretch, only the cells in reach
            # (the gaps between sparse obstacles are skipped)
            _edt_stretches(grid, dist_out, write, rr, wc0, lo, hi, k, v, gv, zn, zd, cap,
                           table, threshold)
            continue
        # many: one sweep; cell x takes the parabola j with start_j <= x < start_(j+1)
        # (x·zd >= zn, in integers); where two are equal either gives the same distance
        j = 0
        for x in range(xa, xb):
            while j < k and x * zd[j + 1] >= zn[j + 1]:
                j += 1
            dq = x - v[j]
            n_row[x - xa] = min(dq * dq + gv[j], cap)
        if not write:
            dist_out[rr, wc0 + xa:wc0 + xb] = n_row[:xb - xa]
            continue
        # table[cap] is 0 and threshold >= 1: a cell at cap keeps its value
        row = grid[rr, wc0 + xa:wc0 + xb]
        for i in range(row.size):  # selects, no branches
            new = table[n_row[i]]
            old = row[i]
            unknown = new if new >= threshold else old
            row[i] = unknown if old == _UNKNOWN else max(old, new)
    return 1


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel on tiny grids, once per process.

    The scan's median filter (:mod:`nav_stack.scan`) is warmed here too: every scan
    that feeds the costmaps is filtered, and the costmaps are made before the control
    loop runs."""
    from navexec.nav_stack import scan

    scan.warm_up()
    data = np.zeros((6, 6), np.uint8)
    hits = np.zeros((6, 6), np.uint8)
    box = np.zeros(4, np.int64)
    ends = np.array([[0.5, 0.55], [0.05, 0.1]])
    returns = np.array([3], np.int64)
    none8 = np.zeros((0, 0), np.uint8)
    passes = np.zeros(36, np.int32)
    raytrace(data, hits, passes, ends, 0.25, 0.25, 0.0, 0.0, 0.1, 2, 2, 3, 0.001, returns, 6,
             box)
    raytrace(data, none8, passes[:0], ends, 0.25, 0.25, 0.0, 0.0, 0.1, 2, 2, -1, 0.001,
             returns[:0], 6, box)
    pts = np.array([[0.31, 0.22], [-1.0, 0.3], [0.5, 0.05]])
    grid_cells(pts, 0.25, 0.25, 4.0, 0.0, 0.0, 0.1, 6, 6, True)
    shift(data, 1, -1, np.uint8(0))
    last = np.zeros((6, 6))
    shift(last, -1, 2, -np.inf)
    confirm_marks(data, hits, last, last, returns, 1.0, 1.0, 2, 10, 6, box)
    confirm_marks(data, hits, last, np.zeros((0, 0)), returns, 1.0, 1.0, 2, 10, 6, box)
    poly = np.array([[0.1, 0.1], [0.4, 0.12], [0.3, 0.45]])
    fill_polygon(data, poly, 0.0, 0.0, 0.1, 0, box)
    combine(data, hits, 0, 0, 6, 6, True)
    i1 = np.zeros(6, np.int64)
    write_sampled(data, hits, 0.0, 0.0, 0.1, 0, 0, 6, 6, 0.5, 0.5, 1.0, 0.0, False)
    write_sampled_aligned(data, hits, i1, i1, 0, 0, False)
    table = np.zeros(6, np.uint8)
    data[2, 2] = _LETHAL
    no_dist = np.zeros((0, 0), np.int32)
    edt_inflate(data, none8, 0, 0, 6, 6, 1, 1, 5, 5, 2, 5, table, 253, no_dist)
    edt_inflate(data, none8, 0, 0, 6, 6, 1, 1, 5, 5, 2, 5, table, 253,
                np.zeros((6, 6), np.int32))
    ro = hits.copy()
    ro.flags.writeable = False
    combine(data, ro, 0, 0, 6, 6, True)
    write_sampled(data, ro, 0.0, 0.0, 0.1, 0, 0, 6, 6, 0.5, 0.5, 1.0, 0.0, False)
    write_sampled_aligned(data, ro, i1, i1, 0, 0, False)
    table.flags.writeable = False
    edt_inflate(data, none8, 0, 0, 6, 6, 1, 1, 5, 5, 2, 5, table, 253, no_dist)
    edt_inflate(data, data.copy(), 0, 0, 6, 6, 1, 1, 5, 5, 2, 5, table, 253, no_dist)
