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

The search is not run over the whole map unless needed. A cell's grid distance
equals the obstacle-free taxicab distance ``d₀`` to its nearest target whenever an
L-shaped path of free cells joins the two (row then column, or column then row),
which row and column prefix sums answer in O(1); ``d₀`` comes, for one target, from
the coordinates or, for several, from a two-pass city-block transform that also
names one nearest target. Reachability comes from 4-connected components. Only when
some queried cell fails the L test is the exact distance computed for the whole map,
by a breadth-first search (:func:`wavefront` computes the same by vectorised sweeps).
Either way the values are ROS's; the one difference: a blocked cell always reads
*obstacle*, where ROS leaves blocked cells that no search step touched at
*unreachable* (both reject a trajectory; the numbers differ by one).

The per-cell loops (the targets, the transform, the lookups, the search, the plan's
cells) are compiled with numba, as :mod:`nav_stack.planner.search` is; :func:`warm_up`
compiles them ahead (the DWA planner calls it when constructed).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.footprint_check import kernel_array
from navexec.nav_stack.planner.search import jit, once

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
        self.blocked = blocked = data >= INSCRIBED_INFLATED_OBSTACLE
        self.unknown = data == NO_INFORMATION
        passable = (~blocked).view(np.uint8)
        sat = cv2.integral(blocked.view(np.uint8))  # (H + 1, W + 1) int32, a leading 0
        n_labels, labels = cv2.connectedComponents(passable, connectivity=4, ltype=cv2.CV_32S)
        self.labels = labels  # 0 on blocked cells
        self.n_labels = int(n_labels)  # labels.max() + 1
        self._row_prefix = sat[1:] - sat[:-1]  # (H, W + 1): blocked cells left of each column
        self._col_prefix = sat[:, 1:] - sat[:, :-1]  # (H + 1, W): blocked cells below each row

    def plan_run(self, plan_xy: NDArray[np.float64]) -> NDArray[np.int64]:
        """Cells ``(K, 2)`` as ``[col, row]`` of the densified plan's first run on the
        map with a known cost (``setTargetCells``); empty when none."""
        cm = self.costmap
        pts = kernel_array(np.reshape(plan_xy, (-1, 2)), np.float64)
        return _plan_run(
            pts, float(cm.resolution), float(cm.origin[0]), float(cm.origin[1]), self.unknown
        )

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
        # The distinct targets in raster order, and the components they reach.
        self.targets, self._reached = _field_targets(
            kernel_array(np.reshape(targets, (-1, 2)), np.int64), grid.labels, grid.blocked,
            grid.n_labels,
        )
        self.empty = len(self.targets) == 0
        self._tc = np.ascontiguousarray(self.targets[:, 0])
        self._tr = np.ascontiguousarray(self.targets[:, 1])
        self._l1: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None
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
        shape = np.shape(cols)
        cols = kernel_array(np.reshape(cols, -1), np.int64)
        rows = kernel_array(np.reshape(rows, -1), np.int64)
        for _ in range(2):  # the second time with the exact wavefront
            if self._exact is not None:
                mode, (l1, lab), exact = _EXACT, _NO_L1, self._exact.dist
            elif len(self.targets) > 1:
                mode, (l1, lab), exact = _NEAREST, self._nearest(), _NO_EXACT
            else:
                mode, (l1, lab), exact = _SCAN, _NO_L1, _NO_EXACT
            out, good = _field_values(
                cols, rows, g.blocked, g.labels, self._reached, g._row_prefix, g._col_prefix,
                self._tc, self._tr, l1, lab, exact, mode, g.obstacle_value,
                g.unreachable_value,
            )
            if good:
                break
            self._full()
        return out.reshape(shape)

    def _nearest(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Obstacle-free L1 distance to the nearest target and that target's index."""
        if self._l1 is None:
            self._l1 = _l1_nearest(self.grid.shape[0], self.grid.shape[1], self._tc, self._tr)
        return self._l1

    def _full(self) -> _Exact:
        """The exact wavefront over the whole map (a breadth-first search)."""
        if self._exact is None:
            self.used_exact = True
            self._exact = _Exact(_bfs(self.grid.blocked, self._tc, self._tr))
        return self._exact


def wavefront(blocked: NDArray[np.bool_], targets: NDArray[np.int64]) -> NDArray[np.int64]:
    """4-connected BFS hop counts from ``targets`` ``[col, row]`` through unblocked
    cells (targets always pass); cells never reached get a value above ``H·W``. (The
    field itself uses the compiled search, :func:`_bfs`; this is its vectorised twin.)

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


@jit
def _bfs(blocked, tc, tr):  # type: ignore[no-untyped-def]
    """:func:`wavefront`'s hop counts by a breadth-first search from the targets
    ``tc, tr`` (which pass even when blocked) through unblocked cells; cells never
    reached get ``H·W + 2``."""
    h, w = blocked.shape
    big = h * w + 2
    d = np.full((h, w), big, np.int64)
    queue = np.empty(h * w, np.int64)
    head = 0
    tail = 0
    for k in range(tc.size):
        if d[tr[k], tc[k]] != 0:
            d[tr[k], tc[k]] = 0
            queue[tail] = tr[k] * w + tc[k]
            tail += 1
    while head < tail:
        v = queue[head]
        head += 1
        r, c = v // w, v % w
        nd = d[r, c] + 1
        if c + 1 < w and d[r, c + 1] == big and not blocked[r, c + 1]:
            d[r, c + 1] = nd
            queue[tail] = v + 1
            tail += 1
        if c > 0 and d[r, c - 1] == big and not blocked[r, c - 1]:
            d[r, c - 1] = nd
            queue[tail] = v - 1
            tail += 1
        if r + 1 < h and d[r + 1, c] == big and not blocked[r + 1, c]:
            d[r + 1, c] = nd
            queue[tail] = v + w
            tail += 1
        if r > 0 and d[r - 1, c] == big and not blocked[r - 1, c]:
            d[r - 1, c] = nd
            queue[tail] = v - w
            tail += 1
    return d


@jit
def _field_targets(targets, labels, blocked, n_labels):  # type: ignore[no-untyped-def]
    """:class:`DistanceField`'s targets ``[col, row]`` without repeats, in raster order,
    and per component label whether the search from them reaches it: the components
    of the targets, and for a blocked target (it still propagates) those of its
    passable 4-neighbours; never label 0 (the blocked cells)."""
    h, w = labels.shape
    flat = np.unique(targets[:, 1] * w + targets[:, 0])
    out = np.empty((flat.size, 2), np.int64)
    reached = np.zeros(n_labels, np.bool_)
    for k in range(flat.size):
        c, r = flat[k] % w, flat[k] // w
        out[k, 0] = c
        out[k, 1] = r
        reached[labels[r, c]] = True
        if blocked[r, c]:
            if c + 1 < w:
                reached[labels[r, c + 1]] = True
            if c > 0:
                reached[labels[r, c - 1]] = True
            if r + 1 < h:
                reached[labels[r + 1, c]] = True
            if r > 0:
                reached[labels[r - 1, c]] = True
    reached[0] = False
    return out, reached


@jit
def _plan_run(pts, res, ox, oy, unknown):  # type: ignore[no-untyped-def]
    """:meth:`MapGrid.plan_run` in one pass: :func:`densify`'s points (its arithmetic,
    operation for operation), their cells ``floor((p − origin) / res)``, and the first
    run of them on the map and on known cells."""
    h, w = unknown.shape
    n = pts.shape[0]
    out = np.zeros((0, 2), np.int64)
    if n == 0:
        return out
    steps = np.ones(max(n - 1, 0), np.int64)
    for i in range(n - 1):
        sx = pts[i + 1, 0] - pts[i, 0]
        sy = pts[i + 1, 1] - pts[i, 1]
        d2 = sx * sx + sy * sy
        if d2 > res * res:
            steps[i] = np.int64(np.ceil(np.sqrt(d2) / res))
    total = 1 + steps.sum()
    cells = np.empty((total, 2), np.int64)
    m = 0
    for i in range(-1, n - 1):
        reps = 1 if i < 0 else steps[i]
        for j in range(1, reps + 1):
            if i < 0:
                x, y = pts[0, 0], pts[0, 1]
            elif j == reps:  # ROS pushes the plan point itself
                x, y = pts[i + 1, 0], pts[i + 1, 1]
            else:
                frac = j / reps
                x = pts[i, 0] + (pts[i + 1, 0] - pts[i, 0]) * frac
                y = pts[i, 1] + (pts[i + 1, 1] - pts[i, 1]) * frac
            cells[m, 0] = np.int64(np.floor((x - ox) / res))
            cells[m, 1] = np.int64(np.floor((y - oy) / res))
            m += 1
    i0 = -1
    for m in range(total):
        c, r = cells[m, 0], cells[m, 1]
        ok = c >= 0 and c < w and r >= 0 and r < h and not unknown[r, c]
        if ok and i0 < 0:
            i0 = m
        elif not ok and i0 >= 0:
            return cells[i0:m].copy()
    return cells[i0:].copy() if i0 >= 0 else out


#: :func:`_field_values` modes: scan the targets (one target), read the nearest-target
#: transform (several), read the exact wavefront.
_SCAN, _NEAREST, _EXACT = 0, 1, 2
_NO_L1 = (np.zeros((0, 0), np.int32), np.zeros((0, 0), np.int32))
_NO_EXACT = np.zeros((0, 0), np.int64)


@jit
def _l1_nearest(h, w, tc, tr):  # type: ignore[no-untyped-def]
    """Obstacle-free L1 distance ``(H, W)`` to the nearest of the targets ``tc, tr`` and
    the index of one target that near: the two-pass city-block transform (exact for
    L1), each cell taking its distance and target from the neighbour it improves on."""
    big = h + w + 1
    d = np.full((h, w), big, np.int32)
    lab = np.full((h, w), -1, np.int32)
    for k in range(tc.size):
        d[tr[k], tc[k]] = 0
        lab[tr[k], tc[k]] = k
    for r in range(h):
        for c in range(w):
            if r > 0 and d[r - 1, c] + 1 < d[r, c]:
                d[r, c] = d[r - 1, c] + 1
                lab[r, c] = lab[r - 1, c]
            if c > 0 and d[r, c - 1] + 1 < d[r, c]:
                d[r, c] = d[r, c - 1] + 1
                lab[r, c] = lab[r, c - 1]
    for r in range(h - 1, -1, -1):
        for c in range(w - 1, -1, -1):
            if r < h - 1 and d[r + 1, c] + 1 < d[r, c]:
                d[r, c] = d[r + 1, c] + 1
                lab[r, c] = lab[r + 1, c]
            if c < w - 1 and d[r, c + 1] + 1 < d[r, c]:
                d[r, c] = d[r, c + 1] + 1
                lab[r, c] = lab[r, c + 1]
    return d, lab


@jit
def _field_values(  # type: ignore[no-untyped-def]
    cols, rows, blocked, labels, reached, rp, cp, tc, tr, l1, lab, exact, mode, obstacle,
    unreachable,
):
    """:meth:`DistanceField.values`: per cell the obstacle or unreachable value, else
    the hop count. With ``mode`` :data:`_EXACT` that is the wavefront ``exact``;
    otherwise the obstacle-free taxicab distance ``d₀`` to the nearest target (the
    one target's coordinates, or the transform ``l1`` and its target index ``lab``),
    kept where an L-shaped path of free cells (:meth:`MapGrid.monotone_free`) joins the
    cell to that target: no path is shorter, so ``d₀`` is the wavefront distance.
    Returns the values and whether every reachable cell had one (if not, the caller
    computes the wavefront and asks again)."""
    n = cols.size
    out = np.empty(n)
    good = True
    for i in range(n):
        c, r = cols[i], rows[i]
        if blocked[r, c]:
            out[i] = obstacle
            continue
        if not reached[labels[r, c]]:
            out[i] = unreachable
            continue
        if mode == _EXACT:
            out[i] = exact[r, c]
            continue
        if mode == _SCAN:
            k = 0
            d0 = abs(c - tc[0]) + abs(r - tr[0])
        else:
            k = lab[r, c]
            d0 = np.int64(l1[r, c])
        sc, sr = tc[k], tr[k]
        lo_c, hi_c = min(c, sc), max(c, sc) + 1
        lo_r, hi_r = min(r, sr), max(r, sr) + 1
        row_a = rp[r, hi_c] - rp[r, lo_c]  # the cell's row, then the target's column
        col_b = cp[hi_r, sc] - cp[lo_r, sc]
        col_a = cp[hi_r, c] - cp[lo_r, c]  # the cell's column, then the target's row
        row_b = rp[sr, hi_c] - rp[sr, lo_c]
        if row_a + col_b == 0 or col_a + row_b == 0:
            out[i] = d0
        else:
            good = False
    return out, good


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`_field_values` once per process (the
    DWA planner calls it when constructed)."""
    grid = MapGrid(Costmap2D(np.zeros((3, 3), np.uint8), 1.0))
    cells = np.array([0, 2], np.int64)
    grid.field(np.array([[1, 1], [0, 1]])).values(cells, cells)
    far = grid.field(np.array([[1, 1]]))
    far._full()
    far.values(cells, cells)
    grid.plan_run(np.array([[0.5, 0.5], [2.5, 1.5]]))
