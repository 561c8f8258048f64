"""Refine a pose by fitting scan points to the map's walls (Gauss-Newton on a distance field).

AMCL's estimate is good to a few centimetres; the goal tolerance of the reference robot
is 5 cm and 0.05 rad, so the estimate alone cannot say whether the robot really is
there. Standing still, a handful of scans fix the pose to millimetres: the points
``p_i`` (base_link) should lie on the map's occupied surfaces, so the pose
``T = (x, y, θ)`` minimises

    E(T) = Σ_i w_i · s(T · p_i)²

where ``s`` is the map's signed distance to the boundary of its occupied cells
(positive in free space, negative inside; bilinear between cell centres, so it is
zero on the cell edges that are the walls' surfaces). Each Gauss-Newton step solves
``(Jᵀ W J) δ = −Jᵀ W r`` with ``J_i = ∇s · [I | R'(θ) p_i]``; the weights ``w_i`` are
Huber's (``huber`` m), and points farther than ``max_distance`` from any wall (people,
carts, things the map does not have) are left out. The covariance is
``σ² (Jᵀ W J)⁻¹`` with σ² the weighted residual variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OccupancyGrid


class SignedDistanceField:
    """``s(x, y)``: metres to the nearest occupied-cell edge, negative inside (map frame)."""

    def __init__(self, grid: OccupancyGrid, occupied_threshold: int = 65) -> None:
        occ = np.asarray(grid.data) >= occupied_threshold
        res = grid.resolution
        d_free = ndimage.distance_transform_edt(~occ) * res  # free cell -> nearest occupied
        d_occ = ndimage.distance_transform_edt(occ) * res  # occupied cell -> nearest free
        self.field = np.where(occ, -(d_occ - 0.5 * res), d_free - 0.5 * res)
        if not occ.any():
            self.field = np.full(occ.shape, np.inf)
        self.gy, self.gx = np.gradient(self.field, res)
        self.resolution = res
        ox, oy, yaw = grid.origin
        if abs(yaw) > 1e-9:
            raise ValueError("SignedDistanceField: rotated map origins are not supported")
        self.origin = (ox, oy)

    def sample(self, xy: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
        """``s`` and its gradient at map points ``xy`` (M, 2), bilinear; inf off the map."""
        res = self.resolution
        u = (xy[:, 0] - self.origin[0]) / res - 0.5  # cell-centre coordinates
        v = (xy[:, 1] - self.origin[1]) / res - 0.5
        h, w = self.field.shape
        i0 = np.floor(u).astype(np.int64)
        j0 = np.floor(v).astype(np.int64)
        ok = (i0 >= 0) & (j0 >= 0) & (i0 < w - 1) & (j0 < h - 1)
        i0c, j0c = np.clip(i0, 0, w - 2), np.clip(j0, 0, h - 2)
        fu, fv = u - i0c, v - j0c

        def bilinear(f: NDArray) -> NDArray:
            return ((1 - fu) * (1 - fv) * f[j0c, i0c] + fu * (1 - fv) * f[j0c, i0c + 1]
                    + (1 - fu) * fv * f[j0c + 1, i0c] + fu * fv * f[j0c + 1, i0c + 1])

        s = np.where(ok, bilinear(self.field), np.inf)
        return s, bilinear(self.gx), bilinear(self.gy)


@dataclass(frozen=True)
class RefineResult:
    """The fitted pose, its covariance and how well the points fit."""

    pose: Pose2D
    cov: NDArray[np.float64]
    inliers: float  # fraction of the points used (near a wall)
    rms: float  # weighted RMS residual of the inliers (m)
    iterations: int
    converged: bool

    @property
    def ok(self) -> bool:
        """Converged on enough points with a well-determined pose."""
        return (self.converged and self.inliers >= 0.5 and self.rms < 0.08
                and bool(np.all(np.isfinite(self.cov)))
                and float(np.sqrt(max(self.cov[0, 0], self.cov[1, 1]))) < 0.02
                and float(np.sqrt(self.cov[2, 2])) < 0.02)


def refine_pose(
    sdf: SignedDistanceField,
    points_base: ArrayLike,
    initial: Pose2D,
    *,
    max_distance: float = 0.15,
    huber: float = 0.05,
    iterations: int = 15,
    tolerance: float = 1e-4,
) -> RefineResult:
    """The pose near ``initial`` that puts ``points_base`` (base_link) on the map's walls."""
    p = np.asarray(points_base, dtype=float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    x = initial.as_array().astype(float)
    bad = RefineResult(initial, np.full((3, 3), np.inf), 0.0, math.inf, 0, False)
    if len(p) < 10:
        return bad
    converged = False
    it = 0
    h = np.eye(3)
    r = w = np.zeros(0)
    for it in range(1, iterations + 1):  # noqa: B007 - the count is reported
        c, s_ = math.cos(x[2]), math.sin(x[2])
        q = np.stack([x[0] + c * p[:, 0] - s_ * p[:, 1], x[1] + s_ * p[:, 0] + c * p[:, 1]], 1)
        r, gx, gy = sdf.sample(q)
        use = np.abs(r) < max_distance
        if use.sum() < 10:
            return bad
        r, gx, gy = r[use], gx[use], gy[use]
        px, py = p[use, 0], p[use, 1]
        dth = gx * (-s_ * px - c * py) + gy * (c * px - s_ * py)
        jac = np.stack([gx, gy, dth], axis=1)
        a = np.abs(r)
        w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
        h = jac.T @ (jac * w[:, None])
        g = jac.T @ (w * r)
        try:
            step = -np.linalg.solve(h + 1e-9 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return bad
        x = x + step
        if abs(step[0]) < tolerance and abs(step[1]) < tolerance and abs(step[2]) < tolerance:
            converged = True
            break
    n = len(r)
    sigma2 = float(np.sum(w * r * r) / max(np.sum(w) - 3.0, 1.0))
    try:
        cov = sigma2 * np.linalg.inv(h)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    pose = Pose2D(float(x[0]), float(x[1]), float(x[2])).normalized()
    return RefineResult(pose, cov, n / len(p), math.sqrt(sigma2), it, converged)
