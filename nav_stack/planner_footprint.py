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
  :mod:`nav_stack.planner`).

The footprint is rasterised once per heading bin (:class:`FootprintRaster`), with
``base_link`` at a cell's centre: a cell belongs to it when its centre lies inside the
polygon or the polygon's outline passes through it, so obstacles thinner than a cell
between two outline samples are still caught.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from nav_stack.costmap2d import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from nav_stack.geometry import Pose2D, wrap_angle


class FootprintConflict(NamedTuple):
    """A path pose where the footprint does not fit: path index, pose, worst cell cost."""

    index: int
    pose: Pose2D
    max_cost: int


def _points_in_polygon(px: NDArray, py: NDArray, poly: NDArray) -> NDArray[np.bool_]:
    """Even-odd rule for points against a closed polygon ``(N, 2)``; vectorised."""
    inside = np.zeros(px.shape, dtype=bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for a, b, c, d in zip(x0, y0, x1, y1, strict=True):
        crosses = (b > py) != (d > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = a + (py - b) * (c - a) / (d - b)
        inside ^= crosses & (px < xint)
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
        self.offsets: list[NDArray[np.int64]] = [
            self._rasterise(k * self.step) for k in range(self.n_headings)
        ]
        self.max_len = max(len(o) for o in self.offsets)

    def _rasterise(self, theta: float) -> NDArray[np.int64]:
        res, r = self.resolution, self.radius_cells
        c, s = math.cos(theta), math.sin(theta)
        poly = self.footprint @ np.array([[c, s], [-s, c]])
        grid = np.arange(-r, r + 1)
        dc, dr = np.meshgrid(grid, grid)
        inside = _points_in_polygon(dc * res, dr * res, poly)
        # outline samples, a quarter cell apart
        a = poly
        b = np.roll(poly, -1, axis=0)
        pts = [a]
        for p, q in zip(a, b, strict=True):
            n = max(2, math.ceil(float(np.hypot(*(q - p))) / (0.25 * res)) + 1)
            t = np.linspace(0.0, 1.0, n)[:, None]
            pts.append(p + t * (q - p))
        outline = np.concatenate(pts)
        cells = np.floor(outline / res + 0.5).astype(np.int64)  # base_link at a cell centre
        mark = inside.copy()
        mark[cells[:, 1] + r, cells[:, 0] + r] = True
        rows, cols = np.nonzero(mark)
        return np.stack([rows - r, cols - r], axis=1)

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
    costmap: Costmap2D, poses: ArrayLike, raster: FootprintRaster, chunk: int = 4096
) -> NDArray[np.int16]:
    """Worst costmap value under the footprint at each pose ``(N, 3)``.

    Off-map cells count as :data:`OFF_MAP` (256), above every costmap value. The costmap
    is padded by the footprint's radius so that one flat gather per pose does it.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    out = np.full(len(poses), OFF_MAP, dtype=np.int16)
    if len(poses) == 0:
        return out
    r = raster.radius_cells
    h, w = costmap.height, costmap.width
    wp = w + 2 * r
    padded = np.full((h + 2 * r, wp), OFF_MAP, dtype=np.int16)
    padded[r:-r, r:-r] = costmap.data
    flat = padded.reshape(-1)
    table = np.zeros((raster.n_headings, raster.max_len), np.int64)
    for k, off in enumerate(raster.offsets):
        f = off[:, 0] * wp + off[:, 1]
        table[k, : len(f)] = f
        table[k, len(f) :] = f[0]
    cell = costmap.world_to_cell(poses[:, :2])
    on_map = (cell[:, 0] >= 0) & (cell[:, 0] < w) & (cell[:, 1] >= 0) & (cell[:, 1] < h)
    idx = np.flatnonzero(on_map)
    base = (cell[idx, 1] + r) * wp + (cell[idx, 0] + r)
    bins = raster.bin(poses[idx, 2])
    for lo in range(0, len(idx), chunk):
        sl = slice(lo, lo + chunk)
        vals = flat[base[sl, None] + table[bins[sl]]]
        out[idx[sl]] = vals.max(axis=1)
    return out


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
