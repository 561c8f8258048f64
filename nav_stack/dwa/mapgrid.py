"""base_local_planner's ``MapGrid``: grid distances to the global path and the local goal.

The path and goal critics of DWA score a trajectory by a wavefront distance, in
cells, over the local costmap: a 4-connected breadth-first search from target cells
(the path's cells, or the local goal's one cell) through cells whose cost is below
INSCRIBED (253); LETHAL, INSCRIBED and NO_INFORMATION cells stop it (the source
cells themselves always propagate). A cell the search never reaches is
*unreachable*; a blocked cell holds the *obstacle* value. ROS's values are kept:
obstacle = number of cells of the map, unreachable = that + 1.

Targets (``setTargetCells`` / ``setLocalGoal``): the plan is first densified so
consecutive points are at most one cell apart (``adjustPlanResolution``); the targets
are the cells of its first run of points that are on the map with a known cost, up
to where it next leaves the map or meets an unknown cell; the local goal is the last
cell of that run.

The search is not run cell by cell. A cell's grid distance equals the obstacle-free
taxicab distance ``d₀`` to its nearest target whenever an L-shaped path of free
cells joins the two (row then column, or column then row), which row and column
prefix sums answer in O(1); ``d₀`` comes from OpenCV's L1 distance transform
(with the nearest target's label) or, for one target, from the coordinates.
Reachability comes from 4-connected components. Only when some queried cell fails
the L test is the exact distance computed for the whole map, by repeated
row and column min-plus sweeps (``minimum.accumulate`` within runs of passable
cells) until nothing changes. Either way the values are ROS's; the one difference:
a blocked cell always reads *obstacle*, where ROS leaves blocked cells that no
search step touched at *unreachable* (both reject a trajectory; the numbers differ
by one).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE, NO_INFORMATION, Costmap2D

#: failure codes of :meth:`DistanceField.failures` (ROS's critic return values)
OK = 0
BLOCKED = -3
UNREACHABLE = -2


def densify(plan_xy: NDArray[np.float64], resolution: float) -> NDArray[np.float64]:
    """``adjustPlanResolution``: insert points so no two neighbours are more than one
    cell apart (a segment of length ``d > res`` gets ``ceil(d/res) − 1`` inner points)."""
    pts = np.asarray(plan_xy, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts.copy()
    seg = pts[1:] - pts[:-1]
    d2 = np.einsum("ij,ij->i", seg, seg)
    steps = np.where(d2 > resolution * resolution, np.ceil(np.sqrt(d2) / resolution), 1.0)
    steps = steps.astype(np.int64)
    owner = np.repeat(np.arange(len(seg)), steps)
    first = np.cumsum(steps) - steps
    j = np.arange(owner.size) - first[owner] + 1  # 1..steps within each segment
    frac = (j / steps[owner])[:, None]
    out = pts[owner] + seg[owner] * frac
    ends = j == steps[owner]
    out[ends] = pts[owner[ends] + 1]  # ROS pushes the plan point itself
    return np.concatenate([pts[:1], out])


class MapGrid:
    """Blocked cells, reachability and blocked-cell prefix sums of one local costmap."""

    def __init__(self, costmap: Costmap2D) -> None:
        self.costmap = costmap
        data = costmap.data
        self.shape = data.shape
        self.ncells = int(data.size)
        self.obstacle_value = float(self.ncells)
        self.unreachable_value = float(self.ncells + 1)
        self.blocked = data >= INSCRIBED_INFLATED_OBSTACLE
        self.unknown = data == NO_INFORMATION
        passable = (~self.blocked).astype(np.uint8)
        _, labels = cv2.connectedComponents(passable, connectivity=4, ltype=cv2.CV_32S)
        self.labels = labels  # 0 on blocked cells
        b = self.blocked.astype(np.int32)
        h, w = self.shape
        self._row_prefix = np.zeros((h, w + 1), dtype=np.int32)
        np.cumsum(b, axis=1, out=self._row_prefix[:, 1:])
        self._col_prefix = np.zeros((h + 1, w), dtype=np.int32)
        np.cumsum(b, axis=0, out=self._col_prefix[1:, :])

    def plan_run(self, plan_xy: NDArray[np.float64]) -> NDArray[np.int64]:
        """Cells ``(K, 2)`` as ``[col, row]`` of the densified plan's first run on the
        map with a known cost (``setTargetCells``); empty when none."""
        cm = self.costmap
        pts = densify(plan_xy, cm.resolution)
        if len(pts) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        cells = cm.world_to_cell(pts)
        ok = cm.in_bounds(cells)
        ok[ok] = ~self.unknown[cells[ok, 1], cells[ok, 0]]
        if not ok.any():
            return np.zeros((0, 2), dtype=np.int64)
        i0 = int(np.argmax(ok))
        after = np.flatnonzero(~ok[i0:])
        i1 = i0 + int(after[0]) if after.size else len(ok)
        return cells[i0:i1]

    def field(self, cells: NDArray[np.int64]) -> DistanceField:
        """The distance field of target cells ``[col, row]`` (may be empty)."""
        return DistanceField(self, np.asarray(cells, dtype=np.int64).reshape(-1, 2))

    def monotone_free(
        self, c0: NDArray[np.int64], r0: NDArray[np.int64], c1: NDArray[np.int64],
        r1: NDArray[np.int64],
    ) -> NDArray[np.bool_]:
        """Whether an L-shaped path of free cells joins each pair of cells: along the
        row of the first then the column of the second, or the column of the first
        then the row of the second (both ends included). Such a path is as short as the
        obstacle-free taxicab distance."""
        rp, cp = self._row_prefix, self._col_prefix
        lo_c, hi_c = np.minimum(c0, c1), np.maximum(c0, c1) + 1
        lo_r, hi_r = np.minimum(r0, r1), np.maximum(r0, r1) + 1
        row_a = rp[r0, hi_c] - rp[r0, lo_c]  # row of the first cell
        col_b = cp[hi_r, c1] - cp[lo_r, c1]  # column of the second
        col_a = cp[hi_r, c0] - cp[lo_r, c0]  # column of the first
        row_b = rp[r1, hi_c] - rp[r1, lo_c]  # row of the second
        return ((row_a + col_b) == 0) | ((col_a + row_b) == 0)


@dataclass
class _Exact:
    dist: NDArray[np.int64]


class DistanceField:
    """Wavefront distance (cells) to a set of target cells, evaluated where asked."""

    def __init__(self, grid: MapGrid, targets: NDArray[np.int64]) -> None:
        self.grid = grid
        h, w = grid.shape
        if len(targets):
            flat = np.unique(targets[:, 1] * w + targets[:, 0])
            targets = np.stack([flat % w, flat // w], axis=1)
        self.targets = targets
        self.empty = len(self.targets) == 0
        reached = np.zeros(int(grid.labels.max()) + 1, dtype=bool)
        if not self.empty:
            tc, tr = self.targets[:, 0], self.targets[:, 1]
            reached[grid.labels[tr, tc]] = True
            # A blocked target still reaches its passable 4-neighbours.
            bt = grid.blocked[tr, tc]
            if bt.any():
                for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    nc, nr = tc[bt] + dc, tr[bt] + dr
                    ok = (nc >= 0) & (nc < w) & (nr >= 0) & (nr < h)
                    reached[grid.labels[nr[ok], nc[ok]]] = True
        reached[0] = False  # label 0 is the blocked background
        self._reached = reached
        self._l1: tuple[NDArray, NDArray, NDArray, NDArray] | None = None
        self._exact: _Exact | None = None
        self.used_exact = False

    def unreached_labels(self) -> NDArray[np.bool_]:
        """Per component label: True where the search never reaches it (label 0, the
        blocked cells, is False)."""
        out = ~self._reached
        out[0] = False
        return out

    def unreached_map(self) -> NDArray[np.bool_]:
        """``(H, W)``: passable cells the search from the targets never reaches."""
        return self.unreached_labels()[self.grid.labels]

    def failures(self, cols: NDArray[np.int64], rows: NDArray[np.int64]) -> NDArray[np.int8]:
        """Per on-map cell: :data:`OK`, :data:`BLOCKED` or :data:`UNREACHABLE`."""
        g = self.grid
        out = np.zeros(np.shape(cols), dtype=np.int8)
        blocked = g.blocked[rows, cols]
        out[blocked] = BLOCKED
        unreached = ~self._reached[g.labels[rows, cols]] & ~blocked
        out[unreached] = UNREACHABLE
        return out

    def values(self, cols: NDArray[np.int64], rows: NDArray[np.int64]) -> NDArray[np.float64]:
        """``target_dist`` at on-map cells: hops, or the obstacle / unreachable value."""
        g = self.grid
        cols = np.asarray(cols, dtype=np.int64)
        rows = np.asarray(rows, dtype=np.int64)
        fail = self.failures(cols, rows)
        out = np.where(fail == BLOCKED, g.obstacle_value, g.unreachable_value)
        ok = fail == OK
        if not ok.any():
            return out
        c, r = cols[ok], rows[ok]
        if self._exact is not None:
            out[ok] = self._exact.dist[r, c]
            return out
        if len(self.targets) == 1:
            sc = np.full(c.shape, self.targets[0, 0])
            sr = np.full(r.shape, self.targets[0, 1])
            d0 = np.abs(c - sc) + np.abs(r - sr)
            good = g.monotone_free(c, r, sc, sr)
        else:
            dist, labels, zc, zr = self._nearest()
            d0 = np.rint(dist[r, c]).astype(np.int64)
            lab = labels[r, c] - 1
            sc, sr = zc[lab], zr[lab]
            good = g.monotone_free(c, r, sc, sr) & (np.abs(c - sc) + np.abs(r - sr) == d0)
        if good.all():
            out[ok] = d0
            return out
        ex = self._full()
        out[ok] = ex.dist[r, c]
        return out

    def _nearest(self) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray, NDArray]:
        """Obstacle-free L1 distance to the nearest target (float32 grid), the label
        grid, and the targets' columns and rows by label − 1."""
        if self._l1 is None:
            h, w = self.grid.shape
            img = np.ones((h, w), dtype=np.uint8)
            img[self.targets[:, 1], self.targets[:, 0]] = 0
            dist, labels = cv2.distanceTransformWithLabels(
                img, cv2.DIST_L1, 3, labelType=cv2.DIST_LABEL_PIXEL
            )
            zr, zc = np.nonzero(img == 0)  # labels number the zero pixels in raster order
            self._l1 = (dist, labels, zc, zr)
        return self._l1

    def _full(self) -> _Exact:
        """The exact wavefront over the whole map (row/column min-plus sweeps)."""
        if self._exact is None:
            self.used_exact = True
            self._exact = _Exact(wavefront(self.grid.blocked, self.targets))
        return self._exact


def wavefront(blocked: NDArray[np.bool_], targets: NDArray[np.int64]) -> NDArray[np.int64]:
    """4-connected BFS hop counts from ``targets`` ``[col, row]`` through unblocked
    cells (targets always pass); cells never reached get a value above ``H·W``.

    Each sweep relaxes ``d[i] = min_j (d[j] + |i − j|)`` over the run of passable cells
    holding ``i`` in one row (or column) and one direction, with
    ``minimum.accumulate`` on ``d − i`` offset per run so that no value crosses a
    blocked cell. Rows then columns, both ways, repeated to a fixed point: the BFS
    distance, which is the fixed point of ``d = min(d, d_neighbour + 1)``.
    """
    h, w = blocked.shape
    big_u = h * w + 2  # "unreached" before offsets
    stride = np.int64(big_u + h + w + 2)
    barrier = blocked.copy()
    d = np.full((h, w), big_u, dtype=np.int64)
    if len(targets):
        barrier[targets[:, 1], targets[:, 0]] = False
        d[targets[:, 1], targets[:, 0]] = 0
    ar = np.arange(w, dtype=np.int64)[None, :]
    ac = np.arange(h, dtype=np.int64)[:, None]
    rf = np.cumsum(barrier, axis=1, dtype=np.int64) * stride + ar
    rb = np.cumsum(barrier[:, ::-1], axis=1, dtype=np.int64) * stride + ar
    cf = np.cumsum(barrier, axis=0, dtype=np.int64) * stride + ac
    cb = np.cumsum(barrier[::-1], axis=0, dtype=np.int64) * stride + ac
    g = np.empty_like(d)
    while True:
        old = d.copy()
        for view, offs, axis in (
            (d, rf, 1),
            (d[:, ::-1], rb, 1),
            (d, cf, 0),
            (d[::-1], cb, 0),
        ):
            np.subtract(view, offs, out=g)
            np.minimum.accumulate(g, axis=axis, out=g)
            g += offs
            np.minimum(view, g, out=view)
        if np.array_equal(d, old):
            break
    d[blocked & (d >= big_u)] = big_u
    d[~barrier & (d > big_u)] = big_u
    return np.minimum(d, big_u)
