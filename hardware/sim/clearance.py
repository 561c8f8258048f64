"""Exact distance from a polygon to the blocked squares near it and to discs
(compiled kernels).

The simulator's collision check (:meth:`hardware.sim.world.World.polygon_clearance`)
runs every few PLC cycles. Each blocked cell is a square of side ``res``; the polygon
(the robot's footprint in the grid's own axes) is at distance 0 from a square it
overlaps, which is when a square's centre lies inside the polygon (even-odd rule), a
vertex lies inside a square, or an edge properly crosses a side of a square; otherwise
the distance is the least of the vertex-to-square distances
(``hypot(max(|v - c| - h, 0))``, ``h = res / 2``) and the square-corner-to-edge
distances (projection clipped to the edge). Cells off the grid count as blocked.

The kernel walks the cells of a window a square at a time with the float operations
of the numpy version it replaced (no fastmath), so it gives the same distances bit
for bit, in a few microseconds instead of a millisecond of numpy calls. People are
discs: a disc's clearance is its centre's signed distance to the polygon's outline
(negative inside) minus its radius.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.planner.search import jit, once


def square_clearance(
    local: NDArray[np.float64], blocked: NDArray[np.bool_], res: float, window: tuple,
    max_d: float,
) -> float:
    """Least distance from polygon ``local`` ((K, 2), the grid's own axes, metres) to
    the blocked squares of ``window`` = ``(col0, row0, col1, row1)`` (inclusive);
    0 on overlap, ``max_d`` when every square is at least that far."""
    _warm_up_window()
    c0, r0, c1, r1 = (int(v) for v in window)
    return float(_square_clearance(np.ascontiguousarray(local[:, 0]),
                                   np.ascontiguousarray(local[:, 1]),
                                   blocked, c0, r0, c1, r1, float(res), float(max_d)))


def map_square_clearance(
    polygon: NDArray[np.float64], blocked: NDArray[np.bool_], res: float,
    origin: tuple[float, float, float], max_d: float,
) -> float:
    """:func:`square_clearance` of ``polygon`` ((K, 2), map frame) in a grid of origin
    ``origin`` (x, y, yaw): the points taken into the grid's axes and the window (the
    polygon's cells grown by ``max_d`` and one cell) worked out in the kernel, with the
    operations of ``world._local_xy`` and the window's numpy expressions. ``max_d``
    must be finite."""
    _warm_up()
    yaw = float(origin[2])
    p = np.asarray(polygon, dtype=np.float64)
    return float(_map_square_clearance(
        np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), blocked,
        float(origin[0]), float(origin[1]), math.cos(yaw), math.sin(yaw), float(res),
        float(max_d)))


@jit
def _map_square_clearance(px, py, blocked, ox, oy, c, s, res, max_d):
    k_n = px.shape[0]
    lx = np.empty(k_n)
    ly = np.empty(k_n)
    for k in range(k_n):
        dx = px[k] - ox
        dy = py[k] - oy
        lx[k] = c * dx + s * dy
        ly[k] = -s * dx + c * dy
    c0 = math.floor((lx.min() - max_d) / res) - 1
    r0 = math.floor((ly.min() - max_d) / res) - 1
    c1 = math.floor((lx.max() + max_d) / res) + 1
    r1 = math.floor((ly.max() + max_d) / res) + 1
    return _square_clearance(lx, ly, blocked, c0, r0, c1, r1, res, max_d)


@once
def _warm_up() -> None:
    """Compile the simulator's kernels (or load them from numba's cache) once."""
    tri = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    _disc_clearance(tri[0], tri[1], np.zeros((1, 3)))
    _map_square_clearance(tri[0], tri[1], np.zeros((2, 2), dtype=bool), 0.0, 0.0, 1.0, 0.0,
                          0.05, 1.0)


@once
def _warm_up_window() -> None:
    """:func:`_warm_up` for :func:`square_clearance`'s own entry point (each entry point
    is a cache load of its own, ~30 ms: the simulator does not need this one)."""
    tri = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    _square_clearance(tri[0], tri[1], np.zeros((2, 2), dtype=bool), 0, 0, 1, 1, 0.05, 1.0)


@jit
def point_in_outline(lx, ly, px, py):
    """Point ``(px, py)`` inside the polygon ``lx, ly`` (even-odd rule)."""
    k_n = len(lx)
    inside = False
    for k in range(k_n):
        ax, ay = lx[k], ly[k]
        bx, by = lx[(k + 1) % k_n], ly[(k + 1) % k_n]
        if (ay > py) != (by > py):
            x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
            if px < x_cross:
                inside = not inside
    return inside


@jit
def _outline_d2(lx, ly, px, py):
    """Squared distance from ``(px, py)`` to the polygon's outline (projection on each
    edge, clipped to it; a zero-length edge is its vertex)."""
    k_n = len(lx)
    d2 = math.inf
    for k in range(k_n):
        ax, ay = lx[k], ly[k]
        dx = lx[(k + 1) % k_n] - ax
        dy = ly[(k + 1) % k_n] - ay
        len_sq = dx * dx + dy * dy
        t = 0.0
        if len_sq > 0.0:
            t = ((px - ax) * dx + (py - ay) * dy) / len_sq
            t = min(max(t, 0.0), 1.0)
        ex = px - ax - t * dx
        ey = py - ay - t * dy
        e2 = ex * ex + ey * ey
        if e2 < d2:
            d2 = e2
    return d2


@jit
def _crosses(lx, ly, qx, qy, sx, sy):
    """An edge of the polygon properly crosses the segment ``q -> s``."""
    k_n = len(lx)
    for k in range(k_n):
        ax, ay = lx[k], ly[k]
        bx, by = lx[(k + 1) % k_n], ly[(k + 1) % k_n]
        o1 = (sx - qx) * (ay - qy) - (sy - qy) * (ax - qx)
        o2 = (sx - qx) * (by - qy) - (sy - qy) * (bx - qx)
        o3 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
        o4 = (bx - ax) * (sy - ay) - (by - ay) * (sx - ax)
        if o1 * o2 < 0.0 and o3 * o4 < 0.0:
            return True
    return False


@jit
def _square_clearance(lx, ly, blocked, c0, r0, c1, r1, res, max_d):
    """The blocked squares of the window nearest first by a lower bound (the distance
    to the polygon's bounding box), each measured exactly, until the bound exceeds the
    best distance found: the least of the same exact distances as measuring them all,
    without the squares that cannot beat it."""
    h = 0.5 * res
    height, width = blocked.shape
    bx0, bx1 = lx.min(), lx.max()
    by0, by1 = ly.min(), ly.max()
    mx, my = 0.5 * (bx0 + bx1), 0.5 * (by0 + by1)
    hx, hy = 0.5 * (bx1 - bx0) + h, 0.5 * (by1 - by0) + h
    n = (r1 - r0 + 1) * (c1 - c0 + 1)
    bound = np.empty(max(n, 0))
    cells = np.empty(max(n, 0), dtype=np.int64)
    m = 0
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            if 0 <= r < height and 0 <= c < width and not blocked[r, c]:
                continue
            gx = max(abs((c + 0.5) * res - mx) - hx, 0.0)
            gy = max(abs((r + 0.5) * res - my) - hy, 0.0)
            lb = math.sqrt(gx * gx + gy * gy)
            if lb < max_d + _SLACK:
                bound[m] = lb
                cells[m] = (r - r0) * (c1 - c0 + 1) + (c - c0)
                m += 1
    order = np.argsort(bound[:m])
    best = max_d
    for j in range(m):
        i = order[j]
        if bound[i] > best + _SLACK:
            break  # this square and all after it are farther than best
        r = r0 + cells[i] // (c1 - c0 + 1)
        c = c0 + cells[i] % (c1 - c0 + 1)
        d = _square_distance(lx, ly, c, r, res, h, best)
        if d <= 0.0:
            return 0.0
        if d < best:
            best = d
    return best


#: A bound this much (m) above the best distance still has its square measured, far
#: more than the rounding of either (coordinates of tens of metres, ~1e-14 m).
_SLACK = 1e-9


@jit
def _square_distance(lx, ly, c, r, res, h, best):
    """Distance from the polygon to the square of cell ``(c, r)`` (0 on overlap), or a
    value >= ``best`` when it is not below ``best``; the float operations of the
    window walk this replaced (the same distances bit for bit)."""
    cx = (c + 0.5) * res
    cy = (r + 0.5) * res
    if point_in_outline(lx, ly, cx, cy):
        return 0.0  # the square's centre inside the polygon: overlap
    # Vertices to the square (a vertex inside it: overlap).
    for k in range(len(lx)):
        gx = abs(lx[k] - cx) - h
        gy = abs(ly[k] - cy) - h
        if gx <= 0.0 and gy <= 0.0:
            return 0.0
        d = math.hypot(max(gx, 0.0), max(gy, 0.0))
        if d < best:
            best = d
    # The square's corners to the edges, and edges crossing its sides.
    for q in range(4):
        qx = cx + (h if q < 2 else -h)  # corners (h, h), (h, -h), (-h, -h), (-h, h)
        qy = cy + (h if q == 0 or q == 3 else -h)
        nq = (q + 1) % 4
        sx = cx + (h if nq < 2 else -h)
        sy = cy + (h if nq == 0 or nq == 3 else -h)
        if _crosses(lx, ly, qx, qy, sx, sy):
            return 0.0
        d = math.sqrt(_outline_d2(lx, ly, qx, qy))
        if d < best:
            best = d
    return best


def disc_clearance(polygon: NDArray[np.float64], discs: NDArray[np.float64]) -> float:
    """Least signed distance from ``polygon`` ((K, 2)) to the discs ``[x, y, radius]``
    ((P, 3), same frame): the centre's distance to the outline (negative inside)
    minus the radius; ``inf`` with no discs."""
    _warm_up()
    return float(_disc_clearance(np.ascontiguousarray(polygon[:, 0]),
                                 np.ascontiguousarray(polygon[:, 1]),
                                 np.ascontiguousarray(discs, dtype=np.float64)))


@jit
def _disc_clearance(lx, ly, discs):
    best = math.inf
    for i in range(discs.shape[0]):
        px, py = discs[i, 0], discs[i, 1]
        d = math.sqrt(_outline_d2(lx, ly, px, py))
        g = (-d if point_in_outline(lx, ly, px, py) else d) - discs[i, 2]
        if g < best:
            best = g
    return best
