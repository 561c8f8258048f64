"""Footprint tests for the global planner: does the real (long) body fit along a path?

The robot's rotation axis sits near its front edge (inscribed radius ≈ 0.18 m,
circumscribed ≈ 0.76 m), so a path that the centre-point planner finds through an
inflated costmap can still be impossible for the body. Two tools:

* :func:`check_path`: place the footprint at every pose of a path (and at the headings
  swept while turning in place between poses) and report the poses where it covers a
  lethal, unknown or off-map cell.
* :func:`fit_maps`: for each of the 8 move headings, which cells the footprint fits at
  with that heading, a dilation of the obstacle cells by the rotated footprint; the
  planner uses them to search again so that the body fits (see
  :mod:`nav_stack.planner.global_planner`).

The footprint is rasterised once per heading bin (:class:`FootprintRaster`), with
``base_link`` at a cell's centre: a cell belongs to it when its centre lies inside the
polygon or the polygon's outline passes through it, so obstacles thinner than a cell
between two outline samples are still caught.

The per-cell loops (the polygon test of the raster, the worst cell under each pose)
are compiled with numba, as the search is (:mod:`nav_stack.planner.search`, which
also says where the compiled code is cached); :func:`warm_up` compiles them ahead.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.planner.search import jit, once


class FootprintConflict(NamedTuple):
    """A path pose where the footprint does not fit: path index, pose, worst cell cost."""

    index: int
    pose: Pose2D
    max_cost: int


def _points_in_polygon(px: NDArray, py: NDArray, poly: NDArray) -> NDArray[np.bool_]:
    """Even-odd rule for points against a closed polygon ``(N, 2)``, or against each of
    K polygons ``(K, N, 2)`` (the result then has a leading axis of K)."""
    polys = np.ascontiguousarray(np.asarray(poly, dtype=np.float64).reshape(-1, *poly.shape[-2:]))
    x = np.ascontiguousarray(np.broadcast_to(px, np.broadcast_shapes(px.shape, py.shape)),
                             dtype=np.float64)
    y = np.ascontiguousarray(np.broadcast_to(py, x.shape), dtype=np.float64)
    inside = _inside_kernel(x.reshape(-1), y.reshape(-1), polys)
    shape = x.shape if np.asarray(poly).ndim == 2 else (len(polys), *x.shape)
    return inside.reshape(shape)


@jit
def _inside_kernel(px, py, polys):  # type: ignore[no-untyped-def]
    """``inside[k, i]``: point i inside polygon k (even-odd; an edge ``(a, b) → (c, d)``
    is crossed where ``(b > y) != (d > y)`` and ``x < a + (y − b)(c − a)/(d − b)``)."""
    k_n, n = polys.shape[0], polys.shape[1]
    inside = np.zeros((k_n, px.size), np.bool_)
    for k in range(k_n):
        for e in range(n):
            a = polys[k, e, 0]
            b = polys[k, e, 1]
            c = polys[k, (e + 1) % n, 0]
            d = polys[k, (e + 1) % n, 1]
            for i in range(px.size):
                y = py[i]
                if (b > y) != (d > y) and px[i] < a + (y - b) * (c - a) / (d - b):
                    inside[k, i] = not inside[k, i]
    return inside


class FootprintRaster:
    """Cells covered by a footprint at ``n_headings`` evenly spaced headings.

    ``offsets[k]`` holds ``(d_row, d_col)`` of the cells covered with heading
    ``k · 2π / n_headings`` when ``base_link`` is at the centre of cell (0, 0).
    """

    def __init__(self, footprint: ArrayLike, resolution: float, n_headings: int = 72) -> None:
        poly = np.asarray(footprint, dtype=float)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise ValueError(f"footprint must be an (N >= 3, 2) polygon, got shape {poly.shape}")
        if not np.all(np.isfinite(poly)):
            raise ValueError("footprint has non-finite coordinates")
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        self.footprint = poly
        self.resolution = float(resolution)
        self.n_headings = int(n_headings)
        self.step = 2.0 * math.pi / self.n_headings
        radius = float(np.max(np.hypot(poly[:, 0], poly[:, 1])))
        self.radius_cells = math.ceil(radius / resolution) + 1
        self.offsets: list[NDArray[np.int64]] = self._rasterise(
            np.arange(self.n_headings) * self.step
        )
        self.max_len = max(len(o) for o in self.offsets)
        self.counts = np.array([len(o) for o in self.offsets], np.int64)
        self.table = np.zeros((self.n_headings, self.max_len, 2), np.int64)
        for k, off in enumerate(self.offsets):
            self.table[k, : len(off)] = off

    def _rasterise(self, thetas: NDArray[np.float64]) -> list[NDArray[np.int64]]:
        """The covered cells at each heading (all headings at once, array operations)."""
        res, r = self.resolution, self.radius_cells
        k = len(thetas)
        polys = np.stack([  # (K, N, 2); math.cos/sin: the very rotations of each heading
            self.footprint @ np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
            for t in thetas.tolist()
        ])
        grid = np.arange(-r, r + 1)
        dc, dr = np.meshgrid(grid, grid)
        mark = _points_in_polygon(dc * res, dr * res, polys)  # (K, 2r+1, 2r+1)
        # outline samples, a quarter cell apart: (heading, point) for every sample; the
        # count per edge is worked out per heading (its rotated length rounds apart)
        a = polys
        b = np.roll(polys, -1, axis=1)
        which = [np.repeat(np.arange(k), a.shape[1])]
        pts = [a.reshape(-1, 2)]
        for i in range(polys.shape[1]):
            length = np.hypot(b[:, i, 0] - a[:, i, 0], b[:, i, 1] - a[:, i, 1])
            counts = [max(2, math.ceil(float(v) / (0.25 * res)) + 1) for v in length]
            for n in sorted(set(counts)):
                sel = np.flatnonzero(np.array(counts) == n)
                t = np.linspace(0.0, 1.0, n)[None, :, None]
                p, q = a[sel, i][:, None], b[sel, i][:, None]
                pts.append((p + t * (q - p)).reshape(-1, 2))
                which.append(np.repeat(sel, n))
        outline = np.concatenate(pts)
        cells = np.floor(outline / res + 0.5).astype(np.int64)  # base_link at a cell centre
        mark[np.concatenate(which), cells[:, 1] + r, cells[:, 0] + r] = True
        which, rows, cols = np.nonzero(mark)
        split = np.searchsorted(which, np.arange(1, k))
        return [np.stack([rr - r, cc - r], axis=1)
                for rr, cc in zip(np.split(rows, split), np.split(cols, split), strict=True)]

    def bin(self, theta: ArrayLike) -> NDArray[np.int64]:
        """Heading bin of angles (nearest)."""
        k = np.rint(np.asarray(theta, dtype=float) / self.step).astype(np.int64)
        return np.mod(k, self.n_headings)

    def kernel(self, theta: float) -> NDArray[np.uint8]:
        """The footprint at ``theta`` as a square uint8 kernel centred on base_link's cell."""
        r = self.radius_cells
        k = np.zeros((2 * r + 1, 2 * r + 1), np.uint8)
        off = self.offsets[int(self.bin(theta))]
        k[off[:, 0] + r, off[:, 1] + r] = 1
        return k


#: Internal value of off-map cells in :func:`footprint_costs` (reported as 255).
OFF_MAP = 256


def footprint_costs(
    costmap: Costmap2D, poses: ArrayLike, raster: FootprintRaster
) -> NDArray[np.int16]:
    """Worst costmap value under the footprint at each pose ``(N, 3)``.

    Off-map cells count as :data:`OFF_MAP` (256), above every costmap value (a pose
    off the map is OFF_MAP). Compiled: one pass over each pose's cells, stopping at
    the first off-map one.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(poses) == 0:
        return np.full(0, OFF_MAP, dtype=np.int16)
    cell = costmap.world_to_cell(poses[:, :2])
    bins = raster.bin(poses[:, 2])
    return _worst_kernel(
        np.ascontiguousarray(costmap.data), np.ascontiguousarray(cell[:, 1], np.int64),
        np.ascontiguousarray(cell[:, 0], np.int64), np.ascontiguousarray(bins, np.int64),
        raster.table, raster.counts,
    )


@jit
def _worst_kernel(data, rows, cols, bins, table, counts):  # type: ignore[no-untyped-def]
    h, w = data.shape
    out = np.empty(rows.size, np.int16)
    for i in range(rows.size):
        r0 = rows[i]
        c0 = cols[i]
        worst = 0
        if r0 < 0 or r0 >= h or c0 < 0 or c0 >= w:
            worst = OFF_MAP
        else:
            k = bins[i]
            for j in range(counts[k]):
                r = r0 + table[k, j, 0]
                c = c0 + table[k, j, 1]
                if r < 0 or r >= h or c < 0 or c >= w:
                    worst = OFF_MAP
                    break
                v = data[r, c]
                if v > worst:
                    worst = v
        out[i] = worst
    return out


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) this module's kernels, on a tiny footprint,
    once per process (:class:`~nav_stack.planner.global_planner.GlobalPlanner` calls it)."""
    raster = FootprintRaster(np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1]]), 0.1, 4)
    footprint_costs(Costmap2D(np.zeros((4, 4), np.uint8), 0.1), [[0.2, 0.2, 0.0]], raster)


def sweep_poses(path: ArrayLike, step: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The path's poses plus the in-place turns between them, sampled ``step`` apart.

    A differential-drive robot whose heading changes from pose j−1 to pose j is
    modelled as arriving at pose j with the old heading and turning there. Returns the
    poses and, for each, the index of the path pose it belongs to.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    n = len(path)
    if n < 2:
        return path.copy(), np.arange(n)
    dth = np.concatenate([[0.0], np.asarray(wrap_angle(path[1:, 2] - path[:-1, 2]))])
    # group j: m_j turn samples, then pose j itself; m_j = ceil(|dth_j| / step) - 1
    size = np.maximum(np.ceil(np.abs(dth) / step).astype(np.int64), 1)
    owner = np.repeat(np.arange(n), size)
    first = np.cumsum(size) - size
    frac = (np.arange(owner.size) - first[owner] + 1) / size[owner]  # (0, 1], 1 = the pose
    prev = path[np.maximum(owner - 1, 0), 2]
    out = path[owner].copy()
    out[:, 2] = np.asarray(wrap_angle(prev + frac * dth[owner]))
    out[owner == 0, 2] = path[0, 2]
    return out, owner


def check_path(
    path: ArrayLike,
    costmap: Costmap2D,
    footprint: ArrayLike | FootprintRaster,
    *,
    unknown_is_obstacle: bool = True,
    sweep: bool = True,
    n_headings: int = 72,
) -> list[FootprintConflict]:
    """Poses of ``path`` ``(N, 3)`` where the footprint covers a blocked cell.

    A cell blocks when it is LETHAL, off the map, or (``unknown_is_obstacle``) unknown,
    the same cells that make the local planner reject a trajectory. Inflated cells do
    not block: the footprint itself is the body. With ``sweep`` the in-place turns
    between poses are checked too (reported at the pose the turn leads to). Each path
    index is reported once, with the worst cost found at it (255 for off the map).
    """
    raster = (
        footprint
        if isinstance(footprint, FootprintRaster)
        else FootprintRaster(footprint, costmap.resolution, n_headings)
    )
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) == 0:
        return []
    poses, owner = sweep_poses(path, raster.step) if sweep else (path, np.arange(len(path)))
    worst = footprint_costs(costmap, poses, raster)
    bad = (worst == LETHAL_OBSTACLE) | (worst == OFF_MAP)
    if unknown_is_obstacle:
        bad |= worst == NO_INFORMATION
    if not np.any(bad):
        return []
    per_index = np.full(len(path), -1, np.int64)
    np.maximum.at(per_index, owner[bad], np.minimum(worst[bad], NO_INFORMATION))
    return [
        FootprintConflict(int(i), Pose2D(*(float(v) for v in path[i])), int(per_index[i]))
        for i in np.flatnonzero(per_index >= 0)
    ]


def blocked_cells(costmap: Costmap2D, unknown_is_obstacle: bool = True) -> NDArray[np.bool_]:
    """Cells the body may not cover: LETHAL, and unknown when ``unknown_is_obstacle``."""
    blocked = costmap.data == LETHAL_OBSTACLE
    if unknown_is_obstacle:
        blocked |= costmap.data == NO_INFORMATION
    return blocked


def fit_maps(
    blocked: NDArray[np.bool_],
    raster: FootprintRaster,
    headings: ArrayLike,
    window: tuple[int, int, int, int] | None = None,
) -> NDArray[np.bool_]:
    """``fit[k, row, col]``: the footprint at ``headings[k]`` with base_link at the cell's
    centre covers no blocked cell and stays on the map.

    The obstacle mask is dilated by the rotated footprint (OpenCV, compiled), one
    heading at a time; the map's border counts as blocked. ``window`` (rows
    ``r0:r1``, columns ``c0:c1``) limits the work to those cells: the dilation reads a
    margin of the footprint's radius around them.
    """
    h, w = blocked.shape
    r0, r1, c0, c1 = window if window is not None else (0, h, 0, w)
    m = raster.radius_cells
    a0, a1, b0, b1 = max(r0 - m, 0), min(r1 + m, h), max(c0 - m, 0), min(c1 + m, w)
    src = blocked[a0:a1, b0:b1].astype(np.uint8)
    # A crop edge inside the map is at least the radius away from the window, so the
    # constant border only ever matters at the map's own border.
    headings = np.atleast_1d(np.asarray(headings, dtype=float))
    out = np.empty((len(headings), r1 - r0, c1 - c0), dtype=bool)
    for k, th in enumerate(headings):
        hit = cv2.dilate(
            src, raster.kernel(float(th)), anchor=(m, m),
            borderType=cv2.BORDER_CONSTANT, borderValue=1,
        )
        np.equal(hit[r0 - a0 : r1 - a0, c0 - b0 : c1 - b0], 0, out=out[k])
    return out
