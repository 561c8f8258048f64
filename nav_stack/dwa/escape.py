"""Leaving a collision without going deeper: the guard of DWA's ``escape_margin``.

When the robot's own pose overlaps lethal cells (a noisy wall marked a cell in front
of its surface, or the robot stopped touching a corner), every rollout collides and
ROS's DWA stops for good. ``escape_margin`` lets the cells within the margin of the
body count as inscribed for one cycle. Left at that, a rollout may drive *into* those
cells: a corner beside the wheels, which the lidar cannot see, is then pushed into.

The guard keeps the way out a way out. For each suppressed cell centre ``q`` with
distance ``d₀(q)`` to the outline at the start pose (negative inside), every pose of a
rollout must keep ``d(q) ≥ d₀(q)`` when ``d₀(q) < s``, else ``d(q) ≥ s``, where
``s = res/√2 + ε`` (beyond ``res/√2`` the cell's square cannot reach the outline; ``ε``
= 1 mm to spare). So a cell the body overlaps or nearly touches may only be left or
kept, never approached (with no slack, which, granted again every cycle, would let
the robot creep onto it), and the others stay outside the body.

Distances come from the footprint's signed distance field sampled once on a fine
grid in ``base_link`` (bilinear, ~0.1 mm off the exact value); cells off that grid are
farther than the margin and pass. :meth:`EscapeGuard.violates` runs compiled (numba),
pose by pose, stopping at a pose's first cell too near; :func:`warm_up` compiles it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.footprint_check import kernel_array
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.planner.search import jit, once

#: Spacing of the distance field in base_link (metres).
FIELD_RESOLUTION = 0.002
#: How much nearer than allowed a cell may come (metres): interpolation slack.
TOLERANCE = 0.001
#: Float slack on a limit (m): the start pose itself always passes.
_ROUNDING = 1e-9


class EscapeGuard:
    """The footprint's signed distance field in ``base_link`` and the escape rule."""

    def __init__(self, footprint: ArrayLike, reach: float) -> None:
        poly = fpt.as_polygon(footprint)
        pad = float(reach) + 4.0 * FIELD_RESOLUTION
        lo = poly.min(axis=0) - pad
        hi = poly.max(axis=0) + pad
        nx, ny = (np.ceil((hi - lo) / FIELD_RESOLUTION).astype(int) + 1).tolist()
        xs = lo[0] + np.arange(nx) * FIELD_RESOLUTION
        ys = lo[1] + np.arange(ny) * FIELD_RESOLUTION
        grid = np.stack(np.meshgrid(xs, ys), axis=-1)  # (ny, nx, 2)
        self.footprint = poly
        self.origin = lo
        self.shape = (ny, nx)
        self.field = fpt.signed_distance(poly, grid)
        self.far = pad  # what a point off the field reads: farther than the margin

    def distance(self, poses: ArrayLike, pts: ArrayLike) -> NDArray[np.float64]:
        """Signed distance ``(P, K)`` from world points ``(K, 2)`` to the outline at each
        of ``(P, 3)`` poses (points off the field read :attr:`far`)."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        q = np.asarray(pts, dtype=float).reshape(-1, 2)
        c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
        dx = q[None, :, 0] - p[:, 0:1]
        dy = q[None, :, 1] - p[:, 1:2]
        u = (c * dx + s * dy - self.origin[0]) / FIELD_RESOLUTION  # base_link, field units
        v = (-s * dx + c * dy - self.origin[1]) / FIELD_RESOLUTION
        ny, nx = self.shape
        on = (u >= 0.0) & (u < nx - 1) & (v >= 0.0) & (v < ny - 1)
        i = np.clip(np.floor(u), 0, nx - 2).astype(np.intp)
        j = np.clip(np.floor(v), 0, ny - 2).astype(np.intp)
        fu, fv = u - i, v - j
        f = self.field
        d = (
            f[j, i] * (1 - fu) * (1 - fv)
            + f[j, i + 1] * fu * (1 - fv)
            + f[j + 1, i] * (1 - fu) * fv
            + f[j + 1, i + 1] * fu * fv
        )
        return np.where(on, d, self.far)

    def limits(self, pose: ArrayLike, pts: ArrayLike, resolution: float) -> NDArray[np.float64]:
        """Per cell, the least distance the rollouts from ``pose`` may bring it to."""
        d0 = self.distance(np.asarray(pose, dtype=float)[None, :], pts)[0]
        safe = resolution / math.sqrt(2.0) + TOLERANCE
        # No slack for a cell already that near: a slack re-granted every cycle would
        # let the robot creep onto it a millimetre a cycle.
        return np.where(d0 < safe, d0, safe) - _ROUNDING

    def violates(
        self, poses: ArrayLike, pts: ArrayLike, limits: ArrayLike
    ) -> NDArray[np.bool_]:
        """``(P,)`` whether each pose brings a cell nearer than its limit."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        q = np.asarray(pts, dtype=float).reshape(-1, 2)
        lim = kernel_array(np.reshape(limits, -1), np.float64)
        if len(p) == 0 or len(q) == 0:
            return np.zeros(len(p), dtype=bool)
        th = p[:, 2]
        return _violates_kernel(
            p[:, 0].copy(), p[:, 1].copy(), np.cos(th), np.sin(th), q[:, 0].copy(),
            q[:, 1].copy(), lim, kernel_array(self.field, np.float64),
            float(self.origin[0]),
            float(self.origin[1]), float(self.far),
        )


def escape_costmap(
    costmap: Costmap2D, guard: EscapeGuard, pose: ArrayLike, margin: float
) -> tuple[Costmap2D, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """A copy of ``costmap`` where the lethal cells within ``margin`` of the footprint
    at ``pose`` count as inscribed, so moves out of a collision become valid; with
    those cells' centres and how near each may come (:meth:`EscapeGuard.limits`),
    for :meth:`EscapeGuard.violates` to keep the moves from going deeper."""
    poly = Pose2D(*np.asarray(pose, dtype=float)).transform_points(fpt.pad(guard.footprint, margin))
    cells = fpt.rasterise(poly, costmap)
    out = costmap.copy()
    sub = out.data[cells[:, 1], cells[:, 0]]
    lethal = sub == LETHAL_OBSTACLE
    sub[lethal] = INSCRIBED_INFLATED_OBSTACLE - 1
    out.data[cells[:, 1], cells[:, 0]] = sub
    pts = costmap.cell_to_world(cells[lethal])
    return out, (pts, guard.limits(pose, pts, costmap.resolution))


@jit
def _violates_kernel(px, py, c, s, qx, qy, lim, field, o0, o1, far):  # type: ignore[no-untyped-def]
    """:meth:`EscapeGuard.violates`, pose by pose, stopping at a pose's first cell
    nearer than its limit: :meth:`EscapeGuard.distance`'s arithmetic, operation for
    operation (``c, s``: the poses' heading cosines and sines, from numpy)."""
    ny, nx = field.shape
    out = np.zeros(px.size, np.bool_)
    for a in range(px.size):
        for b in range(qx.size):
            dx = qx[b] - px[a]
            dy = qy[b] - py[a]
            u = (c[a] * dx + s[a] * dy - o0) / FIELD_RESOLUTION
            v = (-s[a] * dx + c[a] * dy - o1) / FIELD_RESOLUTION
            d = far
            if u >= 0.0 and u < nx - 1 and v >= 0.0 and v < ny - 1:
                i = np.int64(min(max(np.floor(u), 0.0), nx - 2.0))
                j = np.int64(min(max(np.floor(v), 0.0), ny - 2.0))
                fu = u - i
                fv = v - j
                d = (
                    field[j, i] * (1 - fu) * (1 - fv)
                    + field[j, i + 1] * fu * (1 - fv)
                    + field[j + 1, i] * (1 - fu) * fv
                    + field[j + 1, i + 1] * fu * fv
                )
            if d < lim[b]:
                out[a] = True
                break
    return out


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`_violates_kernel` once per process
    (the DWA planner calls it when constructed, so no escape pays for it)."""
    guard = EscapeGuard([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]], 0.01)
    guard.violates(np.zeros((1, 3)), np.array([[0.1, 0.0]]), np.zeros(1))
