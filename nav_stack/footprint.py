"""The robot's footprint polygon: radii, padding, placement and rasterising on a grid.

A footprint is an ``(N, 2)`` polygon in ``base_link`` (metres), N >= 3, vertices in
order (either winding). The rules follow costmap_2d (``footprint.cpp``,
``costmap_math.cpp``, ``costmap_2d.cpp``):

* inscribed radius = min over edges of the distance from ``base_link`` to the edge
  *segment*; circumscribed radius = max over the vertices of their distance
  (``calculateMinAndMaxDistances``);
* padding moves each vertex outward along both axes: ``x += sign(x)·p``,
  ``y += sign(y)·p`` with ``sign(0) = 0`` (``padFootprint``), so a vertex on an axis
  only moves off that axis;
* a robot without a footprint is a 16-gon of ``robot_radius`` (``makeFootprintFromRadius``).

Rasterising (:func:`rasterise`) gives the cells *under* a polygon: every cell whose
centre lies inside it by the even-odd rule (:func:`polygon_contains`, the crossing
test of costmap_2d's ``intersects``), plus the outline cells, i.e. the Bresenham
lines between the cells of consecutive vertices, as costmap_2d's
``polygonOutlineCells``. Unlike costmap_2d's ``convexFillCells``, which fills each
column between the lowest and highest outline cell and so also fills the notches of
a non-convex shape, the inside test here is exact for any simple polygon: the robot's
footprint is not convex.

:func:`bresenham` is costmap_2d's ``raytraceLine`` for many lines at once; the obstacle
layer traces its rays with it. :class:`FootprintMasks` holds, for a number of heading
bins, the cell offsets of the rasterised footprint relative to ``base_link``'s cell, so
that a footprint check at a pose is a gather.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.planner.search import jit, once

#: Points of the polygon costmap_2d makes for a round robot.
RADIUS_POLYGON_POINTS = 16


# --------------------------------------------------------------------------- polygons


def as_polygon(fp: ArrayLike, name: str = "footprint") -> NDArray[np.float64]:
    """``fp`` as a float ``(N, 2)`` array, N >= 3, finite; else :class:`InputError`."""
    try:
        arr = np.array(fp, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a list of [x, y] points, got {fp!r:.80}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{name}: must have shape (N, 2), got {arr.shape}")
    if arr.shape[0] < 3:
        raise InputError(f"{name}: needs at least 3 points, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InputError(f"{name}: point {bad} is not finite: {arr[bad].tolist()}")
    return arr


def edge_distance(polygon: ArrayLike, pts: ArrayLike) -> NDArray[np.float64]:
    """Distance from each point ``(..., 2)`` to the nearest edge of ``polygon`` (closed).

    The projection of ``p`` on edge ``a -> b`` is ``a + t·(b - a)`` with
    ``t = clip((p - a)·(b - a) / |b - a|², 0, 1)``; the distance is the least over edges.
    A zero-length edge is its vertex; a point with a NaN coordinate is NaN away. The
    loop over points and edges is a compiled kernel (the simulator's people and the
    unmapped-points test call it every cycle); it does numpy's operations in numpy's
    order, so it gives the vectorised formula's results bit for bit.
    """
    poly = np.ascontiguousarray(as_polygon(polygon, "polygon"))
    p = np.asarray(pts, dtype=float)
    shape = p.shape[:-1]
    flat = np.ascontiguousarray(p.reshape(-1, 2))
    out = np.empty(len(flat))
    if len(flat):
        warm_up()
        _edge_distance_kernel(poly, flat, out)
    return out.reshape(shape)


def signed_distance(polygon: ArrayLike, pts: ArrayLike) -> NDArray[np.float64]:
    """Distance from each point ``(..., 2)`` to the outline, negative inside the polygon."""
    d = edge_distance(polygon, pts)
    return np.where(polygon_contains(polygon, pts), -d, d)


def inscribed_radius(fp: ArrayLike) -> float:
    """Smallest distance from ``base_link`` (the origin) to the footprint's edges."""
    return float(edge_distance(fp, np.zeros(2)))


def circumscribed_radius(fp: ArrayLike) -> float:
    """Largest distance from ``base_link`` (the origin) to the footprint's vertices."""
    poly = as_polygon(fp)
    return float(np.hypot(poly[:, 0], poly[:, 1]).max())


def pad(fp: ArrayLike, padding: float) -> NDArray[np.float64]:
    """The footprint grown as costmap_2d's ``padFootprint``: ``x += sign(x)·padding``, same in y."""
    poly = as_polygon(fp)
    if not math.isfinite(padding):
        raise InputError(f"footprint_padding: must be a finite number, got {padding}")
    return poly + np.sign(poly) * float(padding)


def from_radius(radius: float, n: int = RADIUS_POLYGON_POINTS) -> NDArray[np.float64]:
    """The ``n``-gon costmap_2d uses for a round robot of ``radius`` (first vertex on +x)."""
    if not (math.isfinite(radius) and radius >= 0.0):
        raise InputError(f"robot_radius: must be a number >= 0, got {radius}")
    a = np.arange(n) * (2.0 * math.pi / n)
    return np.stack([np.cos(a) * radius, np.sin(a) * radius], axis=1)


def from_params(params: Any) -> NDArray[np.float64]:
    """The padded footprint a costmap uses, from a costmap parameter section.

    ``params`` is a resolved ``CostmapParams`` (or any mapping with ``footprint``,
    ``robot_radius`` and ``footprint_padding``): the footprint, or without one the
    ``robot_radius`` 16-gon, padded by ``footprint_padding`` as Costmap2DROS does.
    """
    pts = params["footprint"]
    fp = as_polygon(pts) if len(pts) else from_radius(float(params["robot_radius"]))
    return pad(fp, float(params["footprint_padding"]))


def transform(fp: ArrayLike, pose: Pose2D | ArrayLike) -> NDArray[np.float64]:
    """The footprint placed at ``pose`` (x, y, theta): (N, 2); or (P, N, 2) for (P, 3) poses."""
    poly = as_polygon(fp)
    if isinstance(pose, Pose2D):
        return pose.transform_points(poly)
    p = np.asarray(pose, dtype=float)
    if p.shape[-1] != 3:
        raise ValueError(f"pose must be (x, y, theta) or (P, 3), got shape {p.shape}")
    c, s = np.cos(p[..., 2])[..., None], np.sin(p[..., 2])[..., None]
    out = np.empty((*p.shape[:-1], poly.shape[0], 2))
    out[..., 0] = p[..., 0:1] + c * poly[:, 0] - s * poly[:, 1]
    out[..., 1] = p[..., 1:2] + s * poly[:, 0] + c * poly[:, 1]
    return out


def polygon_contains(polygon: ArrayLike, pts: ArrayLike) -> NDArray[np.bool_]:
    """Even-odd test: which points ``(..., 2)`` lie inside ``polygon`` ``(N, 2)``.

    A horizontal ray from each point crosses edge (i, j) when
    ``(y_i > y) != (y_j > y)`` and ``x < x_i + (y - y_i)(x_j - x_i)/(y_j - y_i)``; an odd
    number of crossings means inside (costmap_2d's ``intersects``). Points exactly on
    the boundary fall on one side or the other by that half-open rule.

    Only points in the polygon's bounding box are tested edge by edge: outside it no
    edge straddles the point's row, or the ray crosses the whole polygon (an even
    number of edges) or none of it, so those points are outside by the same rule. A
    scan's points are mostly far from the body. The test is a compiled kernel (the
    collision monitor runs it on every scan point, several times a tick).
    """
    poly = as_polygon(polygon, "polygon")
    p = np.asarray(pts, dtype=float)
    shape = p.shape[:-1]
    p = np.ascontiguousarray(p.reshape(-1, 2))
    inside = np.zeros(len(p), dtype=bool)
    if len(p):
        warm_up()
        _contains_kernel(np.ascontiguousarray(poly), p, inside)
    return inside.reshape(shape)


@once
def warm_up() -> None:
    """Compile the point-in-polygon and edge-distance kernels (or load them from
    numba's cache) once, ahead of a control tick."""
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    _contains_kernel(tri, np.zeros((1, 2)), np.zeros(1, dtype=bool))
    _edge_distance_kernel(tri, np.zeros((1, 2)), np.zeros(1))


@jit
def _edge_distance_kernel(poly, p, out):
    n = poly.shape[0]
    for m in range(p.shape[0]):
        px, py = p[m, 0], p[m, 1]
        best = np.inf
        nan = False
        for k in range(n):
            ax, ay = poly[k, 0], poly[k, 1]
            j = k + 1 if k + 1 < n else 0
            dx = poly[j, 0] - ax
            dy = poly[j, 1] - ay
            len_sq = dx * dx + dy * dy
            t = 0.0
            if len_sq > 0.0:
                t = ((px - ax) * dx + (py - ay) * dy) / len_sq
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
            ex = px - ax - t * dx
            ey = py - ay - t * dy
            d2 = ex * ex + ey * ey
            if d2 != d2:
                nan = True
            elif d2 < best:
                best = d2
        out[m] = np.nan if nan else math.sqrt(best)


@jit
def _contains_kernel(poly, p, inside):
    n = poly.shape[0]
    x0, y0 = poly[0, 0], poly[0, 1]
    x1, y1 = x0, y0
    for k in range(1, n):
        x0 = min(x0, poly[k, 0])
        x1 = max(x1, poly[k, 0])
        y0 = min(y0, poly[k, 1])
        y1 = max(y1, poly[k, 1])
    for m in range(p.shape[0]):
        x, y = p[m, 0], p[m, 1]
        if not (x >= x0 and x <= x1 and y >= y0 and y <= y1):
            continue  # outside the box: outside (docstring above)
        hit = False
        xj, yj = poly[n - 1, 0], poly[n - 1, 1]
        for k in range(n):
            xi, yi = poly[k, 0], poly[k, 1]
            if yi != yj and ((yi > y) != (yj > y)) and x < xi + (y - yi) * ((xj - xi) / (yj - yi)):
                hit = not hit
            xj, yj = xi, yi
        inside[m] = hit


# --------------------------------------------------------------------------- grid lines


def bresenham(
    starts: ArrayLike, ends: ArrayLike, max_cells: int | None = None
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Cells of costmap_2d's ``raytraceLine`` from each start cell to each end cell.

    ``starts`` and ``ends`` are ``(M, 2)`` integer cells ``[col, row]``. For each line
    the dominant axis has ``|da|`` steps, the other ``|db|``; the error term starts at
    ``|da| // 2``, so step ``i`` is at ``a0 + i·sa``, ``b0 + sb·floor((|da|//2 + i·|db|)/|da|)``.
    With ``max_cells`` (costmap_2d's ``max_length``) the dominant steps are cut to
    ``trunc(|da| · min(1, max_cells / hypot(da, db)))``. Steps 0..end are returned, both
    ends included, as costmap_2d's ``bresenham2D`` visits them.

    Returns ``(cells (K, 2), line (K,))``: the cells in order along each line, and
    the index of the line each belongs to.
    """
    s = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    e = np.asarray(ends, dtype=np.int64).reshape(-1, 2)
    d = e - s
    adx, ady = np.abs(d[:, 0]), np.abs(d[:, 1])
    x_dom = adx >= ady
    da = np.where(x_dom, adx, ady)
    db = np.where(x_dom, ady, adx)
    end = da.copy()
    if max_cells is not None:
        dist = np.hypot(d[:, 0], d[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(dist == 0.0, 1.0, np.minimum(1.0, max_cells / dist))
        end = np.minimum((scale * da).astype(np.int64), da)
    counts = end + 1
    line = np.repeat(np.arange(len(s)), counts)
    first = np.cumsum(counts) - counts
    i = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(first, counts)
    # costmap_2d's sign(): x > 0 ? 1 : -1 (the b step never happens when db == 0)
    sx = np.where(d[:, 0] > 0, 1, -1)
    sy = np.where(d[:, 1] > 0, 1, -1)
    da_l, db_l = da[line], db[line]
    k = (da_l // 2 + i * db_l) // np.maximum(da_l, 1)
    dom = x_dom[line]
    cells = np.empty((len(i), 2), dtype=np.int64)
    cells[:, 0] = s[line, 0] + sx[line] * np.where(dom, i, k)
    cells[:, 1] = s[line, 1] + sy[line] * np.where(dom, k, i)
    return cells, line


def bresenham_flat(
    start: Sequence[int], ends: ArrayLike, width: int, max_cells: int | None = None
) -> NDArray[np.int64]:
    """Flat indices ``row·width + col`` of :func:`bresenham`'s cells for rays from one cell.

    The same cells as ``bresenham(start, ends, max_cells)`` (in no useful order), laid
    out as costmap_2d walks them: ``offset = start + i·step_a + k_i·step_b`` with the
    steps ±1 and ±width. Rays by steps as a 2-D broadcast, so no per-cell gathers.
    """
    e = np.asarray(ends, dtype=np.int64).reshape(-1, 2)
    if len(e) == 0:
        return np.empty(0, dtype=np.int64)
    dx = e[:, 0] - int(start[0])
    dy = e[:, 1] - int(start[1])
    adx, ady = np.abs(dx), np.abs(dy)
    x_dom = adx >= ady
    da = np.where(x_dom, adx, ady)
    db = np.where(x_dom, ady, adx)
    end = da
    if max_cells is not None:
        dist = np.hypot(dx, dy)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(dist == 0.0, 1.0, np.minimum(1.0, max_cells / dist))
        end = np.minimum((scale * da).astype(np.int64), da)
    step_x = np.where(dx > 0, 1, -1)
    step_y = np.where(dy > 0, width, -width)
    # int32 where the indices fit (the usual case): half the memory traffic
    it = np.int32 if (abs(int(start[1])) + int(da.max()) + 2) * (width + 1) < 2**31 else np.int64
    step_a = np.where(x_dom, step_x, step_y).astype(it)[:, None]
    step_b = np.where(x_dom, step_y, step_x).astype(it)[:, None]
    i = np.arange(int(end.max()) + 1, dtype=it)[None, :]
    k = (da.astype(it)[:, None] // 2 + i * db.astype(it)[:, None]) // np.maximum(da, 1).astype(
        it
    )[:, None]
    flat = it(int(start[1]) * width + int(start[0])) + i * step_a + k * step_b
    return flat[i <= end[:, None]].astype(np.int64, copy=False)


# --------------------------------------------------------------------------- rasterising


def _grid_geometry(
    grid: Any, resolution: float | None, origin: Sequence[float] | None, shape: Any
) -> tuple[float, tuple[float, float], tuple[int, int] | None]:
    """(resolution, origin, shape (height, width) or None) from a Costmap2D or keywords."""
    if grid is not None:
        return float(grid.resolution), (float(grid.origin[0]), float(grid.origin[1])), (
            int(grid.data.shape[0]),
            int(grid.data.shape[1]),
        )
    if resolution is None or not resolution > 0:
        raise ValueError("rasterise: give a grid, or resolution > 0 (and origin, shape)")
    o = (0.0, 0.0) if origin is None else (float(origin[0]), float(origin[1]))
    return float(resolution), o, (None if shape is None else (int(shape[0]), int(shape[1])))


def rasterise(
    polygon: ArrayLike,
    grid: Any = None,
    *,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    shape: Sequence[int] | None = None,
    include_outline: bool = True,
) -> NDArray[np.int64]:
    """Cells ``[col, row]`` (K, 2) under ``polygon`` (world coordinates, (N, 2)).

    The grid is a :class:`~nav_stack.costmap.grid.Costmap2D` (``grid``) or ``resolution``,
    ``origin`` (world position of cell (0, 0)'s lower-left corner) and optionally
    ``shape`` (height, width). A cell is taken when its centre is inside the polygon
    (even-odd rule) or, with ``include_outline``, when it is on the Bresenham outline
    between the cells of consecutive vertices (costmap_2d's ``polygonOutlineCells``).
    With a shape, cells off the grid are dropped. Cells are unique, in row-major order.
    """
    poly = as_polygon(polygon, "polygon")
    res, (ox, oy), hw = _grid_geometry(grid, resolution, origin, shape)
    vcells = np.floor((poly - (ox, oy)) / res).astype(np.int64)
    c0, r0 = vcells.min(axis=0)
    c1, r1 = vcells.max(axis=0)
    xs = ox + (np.arange(c0, c1 + 1) + 0.5) * res
    ys = oy + (np.arange(r0, r1 + 1) + 0.5) * res
    # polygon_contains on the lattice: a row of centres shares y, so each edge's
    # crossing abscissa is computed once per row, (rows, edges), then compared.
    xi, yi = poly[:, 0], poly[:, 1]
    xj, yj = np.roll(xi, 1), np.roll(yi, 1)
    keep = yi != yj
    xi, yi, xj, yj = xi[keep], yi[keep], xj[keep], yj[keep]
    y = ys[:, None]
    straddles = (yi > y) != (yj > y)
    x_cross = np.where(straddles, xi + (y - yi) * ((xj - xi) / (yj - yi)), -np.inf)
    crossings = np.count_nonzero(xs[None, :, None] < x_cross[:, None, :], axis=2)
    mask = (crossings & 1).astype(bool)
    if include_outline:
        outline, _ = bresenham(vcells, np.roll(vcells, -1, axis=0))
        mask[outline[:, 1] - r0, outline[:, 0] - c0] = True
    rr, cc = np.nonzero(mask)
    cells = np.stack([cc + c0, rr + r0], axis=1)
    if hw is not None:
        ok = (cells[:, 0] >= 0) & (cells[:, 0] < hw[1]) & (cells[:, 1] >= 0) & (cells[:, 1] < hw[0])
        cells = cells[ok]
    return cells


class FootprintMasks:
    """The rasterised footprint's cells for ``n_headings`` heading bins, precomputed.

    Bin ``k`` holds the footprint turned by ``k · 2π/n`` with ``base_link`` at the
    centre of cell (0, 0), rasterised as :func:`rasterise` does; its cells are the
    offsets ``[dcol, drow]`` from ``base_link``'s cell. A pose's footprint is then
    ``cell(x, y) + offsets[bin(theta)]``; the approximation is at most half a cell in
    position plus half a bin in heading (at the circumscribed radius).
    """

    def __init__(
        self,
        footprint: ArrayLike,
        resolution: float,
        n_headings: int = 72,
        include_outline: bool = True,
    ) -> None:
        if not (resolution > 0 and math.isfinite(resolution)):
            raise InputError(f"FootprintMasks: resolution must be > 0, got {resolution}")
        if int(n_headings) < 1:
            raise InputError(f"FootprintMasks: n_headings must be >= 1, got {n_headings}")
        self.footprint = as_polygon(footprint)
        self.resolution = float(resolution)
        self.n_headings = int(n_headings)
        self.bin_width = 2.0 * math.pi / self.n_headings
        self.headings = np.arange(self.n_headings) * self.bin_width
        half = -0.5 * self.resolution
        self.offsets: tuple[NDArray[np.int64], ...] = tuple(
            rasterise(
                transform(self.footprint, Pose2D(0.0, 0.0, float(th))),
                resolution=self.resolution,
                origin=(half, half),
                include_outline=include_outline,
            )
            for th in self.headings
        )
        for off in self.offsets:
            off.flags.writeable = False
        self.counts = np.array([len(o) for o in self.offsets], dtype=np.int64)
        #: (n, Kmax, 2) offsets, each bin padded by repeating its first cell.
        kmax = int(self.counts.max())
        padded = np.empty((self.n_headings, kmax, 2), dtype=np.int64)
        for k, off in enumerate(self.offsets):  # once per bin at construction
            padded[k, : len(off)] = off
            padded[k, len(off) :] = off[0]
        padded.flags.writeable = False
        self.padded = padded

    def bin(self, theta: ArrayLike) -> NDArray[np.int64] | int:
        """Nearest heading bin of ``theta`` (radians, any range)."""
        k = np.rint(np.asarray(theta, dtype=float) / self.bin_width).astype(np.int64)
        k %= self.n_headings
        return int(k) if k.ndim == 0 else k

    def offsets_for(self, theta: float) -> NDArray[np.int64]:
        """(K, 2) cell offsets of the footprint at heading ``theta``."""
        return self.offsets[self.bin(theta)]

    def cells(
        self, pose: Pose2D | ArrayLike, grid: Any = None, *, origin: Sequence[float] | None = None
    ) -> NDArray[np.int64]:
        """(K, 2) cells ``[col, row]`` under the footprint at ``pose`` (may be off the grid).

        ``grid`` (a Costmap2D, same resolution) or ``origin`` places the cells.
        """
        x, y, th = pose if isinstance(pose, Pose2D) else np.asarray(pose, dtype=float).reshape(3)
        if grid is not None:
            if not math.isclose(float(grid.resolution), self.resolution, rel_tol=1e-9):
                raise ValueError(
                    f"FootprintMasks at resolution {self.resolution} used on a grid at "
                    f"{grid.resolution}"
                )
            origin = grid.origin
        ox, oy = (0.0, 0.0) if origin is None else origin
        base = np.array(
            [math.floor((x - ox) / self.resolution), math.floor((y - oy) / self.resolution)],
            dtype=np.int64,
        )
        return self.offsets_for(float(th)) + base
