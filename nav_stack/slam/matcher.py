"""Scan-to-map matching: a correlative branch-and-bound search, then Gauss–Newton.

:func:`match_scan` finds the pose of a scan (its points in ``base_link``) against a
:class:`~nav_stack.slam.field.MatchGrid` near a guess:

1. **Search** (correlative, exact over a lattice). Candidate poses are every heading in
   ``guess.θ ± window_theta`` at a step small enough that the farthest point moves
   about one cell (``resolution / r``, r the 90th-percentile point range), times every
   translation in ``± window_xy`` on the grid's cells. A candidate's score is the mean
   likelihood of its points, minus a small prior ``prior_weight · (Δxy² / window_xy² +
   Δθ² / window_theta²)`` that breaks ties towards the guess (corridors). The search is
   branch and bound over the likelihood pyramid: a block of ``2^ℓ × 2^ℓ`` translations
   is bounded by the pyramid's level ``ℓ`` (the max over the block) and the smallest
   prior in it. It runs level by level, vectorised: the best coarse block is first
   followed down greedily to get a score to beat, then every level keeps only the blocks
   whose bound beats it, and their children are scored together. With at most
   ``max_candidates`` blocks kept per level the result is exact (that cap only bites on
   featureless grids). The scoring of a level's blocks is one compiled loop over
   candidates and points (:func:`nav_stack.slam.kernels.score_blocks`).
2. **Refinement** (sub-cell). Gauss–Newton from the lattice optimum on the distances
   of the points within ``refine_max_distance`` of the map to the map's surfaces
   (point to line along the local normal, point to point where the surface has no
   direction; see :mod:`nav_stack.slam.field`), Huber-weighted; kept only if it moves
   at most two cells / angle steps (more would mean it slid along a degenerate
   direction).

The result carries the score at the final pose, the share of points within 2 σ of the
map, and ``information`` = ``JᵀJ / σ_r²`` of the refinement (3×3 over x, y, θ), scaled
by ``effective_points / n`` because neighbouring scan points are not independent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.slam.field import MatchGrid
from navexec.nav_stack.slam.kernels import refine_system, score_blocks


@dataclass(frozen=True)
class MatchParams:
    """Settings of one search. Distances in metres, angles in radians.

    ``window_xy`` / ``window_theta`` half-widths of the search around the guess;
    ``angle_step`` (None: from the scan's extent, see the module docstring);
    ``levels`` pyramid levels used (the grid must have at least that many);
    ``prior_weight`` the tie-breaking prior; ``max_candidates`` blocks kept per level;
    ``refine`` whether to run Gauss–Newton; ``refine_iterations``;
    ``refine_max_distance`` points farther from the map are left out of it;
    ``point_sigma`` σ_r (m) of a point's distance for the information matrix;
    ``effective_points`` how many independent points a scan is worth.
    """

    window_xy: float = 0.3
    window_theta: float = math.radians(10.0)
    angle_step: float | None = None
    levels: int = 3
    prior_weight: float = 0.02
    max_candidates: int = 20000
    refine: bool = True
    refine_iterations: int = 8
    refine_max_distance: float = 0.2
    point_sigma: float = 0.03
    effective_points: float = 30.0


@dataclass(frozen=True)
class MatchResult:
    """The matched pose of a scan and how well it fits.

    ``score`` mean likelihood of the points at ``pose`` (0..1); ``hit_fraction`` the
    share within 2 σ of a map point; ``information`` 3×3; ``search_pose`` the lattice
    optimum before refinement; ``candidates`` how many were scored.
    """

    pose: Pose2D
    score: float
    hit_fraction: float
    information: NDArray[np.float64]
    search_pose: Pose2D
    candidates: int


def angle_step_for(points: NDArray[np.float64], resolution: float) -> float:
    """Heading step that moves the far points (90th-percentile range) by about a cell."""
    if len(points) == 0:
        return math.radians(1.0)
    r = float(np.percentile(np.hypot(points[:, 0], points[:, 1]), 90))
    r = max(r, 2.0 * resolution)
    return float(min(math.radians(2.0), math.acos(max(-1.0, 1.0 - resolution**2 / (2 * r * r)))))


def voxel_filter(points: ArrayLike, size: float) -> NDArray[np.float64]:
    """One point per ``size`` × ``size`` square (the first in scan order), order kept."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or size <= 0:
        return pts
    keys = np.floor(pts / size).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return pts[np.sort(first)]


class _Search:
    """The branch-and-bound search of one scan (see the module docstring)."""

    def __init__(
        self, grid: MatchGrid, points: NDArray[np.float64], guess: Pose2D, p: MatchParams
    ) -> None:
        if p.levels >= len(grid.pyramid):
            raise ValueError(
                f"match_scan: {p.levels} levels asked, the grid has {len(grid.pyramid) - 1}"
            )
        self.grid, self.p, self.guess = grid, p, guess
        res = grid.resolution
        self.step = p.angle_step if p.angle_step else angle_step_for(points, res)
        n_th = math.ceil(p.window_theta / self.step)
        self.dth = np.arange(-n_th, n_th + 1) * self.step
        self.w = math.ceil(p.window_xy / res)
        thetas = guess.theta + self.dth
        c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
        x = guess.x + c * points[None, :, 0] - s * points[None, :, 1]
        y = guess.y + s * points[None, :, 0] + c * points[None, :, 1]
        # Cell of each point at each heading, in array indices (with the +1 border).
        self.cx = (np.floor((x - grid.origin[0]) / res) + 1).astype(np.int32)
        self.cy = (np.floor((y - grid.origin[1]) / res) + 1).astype(np.int32)
        self.h, self.wd = grid.distance.shape
        self.n = points.shape[0]
        self.scored = 0
        # Prior: per heading, and per unit of translation offset (cells).
        self.prior_th = p.prior_weight * (self.dth / max(p.window_theta, 1e-9)) ** 2
        self.prior_xy = p.prior_weight / max(self.w, 1) ** 2

    def _min_abs(self, o: NDArray[np.int64], size: int) -> NDArray[np.int64]:
        """Smallest |offset| in [o, o + size)."""
        hi = o + size - 1
        return np.where((o <= 0) & (hi >= 0), 0, np.minimum(np.abs(o), np.abs(hi)))

    def score(self, cand: NDArray[np.int64], level: int) -> NDArray[np.float64]:
        """Bound (level > 0) or exact score (level 0) of candidates ``[a, ox, oy]``."""
        out = np.empty(len(cand))
        size = 1 << level
        score_blocks(self.grid.pyramid[level], self.cx, self.cy,
                     np.ascontiguousarray(cand, dtype=np.int64), out)
        mx = self._min_abs(cand[:, 1], size)
        my = self._min_abs(cand[:, 2], size)
        out -= self.prior_th[cand[:, 0]] + self.prior_xy * (mx * mx + my * my)
        self.scored += len(cand)
        return out

    def children(self, cand: NDArray[np.int64], level: int) -> NDArray[np.int64]:
        """The four sub-blocks at ``level − 1`` of blocks at ``level``, inside the window."""
        h = 1 << (level - 1)
        d = np.array([[0, 0, 0], [0, h, 0], [0, 0, h], [0, h, h]], dtype=np.int64)
        kids = (cand[:, None, :] + d[None, :, :]).reshape(-1, 3)
        keep = (kids[:, 1] <= self.w) & (kids[:, 2] <= self.w)
        return kids[keep]

    def run(self) -> tuple[int, int, int, float]:
        """The best lattice pose as (heading index, ox, oy) and its score."""
        top = self.p.levels
        size = 1 << top
        offs = np.arange(-self.w, self.w + 1, size, dtype=np.int64)
        a, ox, oy = np.meshgrid(np.arange(len(self.dth)), offs, offs, indexing="ij")
        cand = np.stack([a.ravel(), ox.ravel(), oy.ravel()], axis=1)
        bound = self.score(cand, top)
        # Greedy descent from the best top block: a first score to beat.
        node = cand[np.argmax(bound)][None, :]
        for lev in range(top, 0, -1):
            kids = self.children(node, lev)
            s = self.score(kids, lev - 1)
            node = kids[np.argmax(s)][None, :]
        best_s = float(s.max()) if top > 0 else float(bound.max())
        best = node[0] if top > 0 else cand[np.argmax(bound)]
        # Level-synchronous branch and bound.
        alive = cand[bound > best_s]
        alive_b = bound[bound > best_s]
        for lev in range(top, 0, -1):
            if len(alive) == 0:
                break
            if len(alive) > self.p.max_candidates:
                keep = np.argpartition(-alive_b, self.p.max_candidates)[: self.p.max_candidates]
                alive = alive[keep]
            kids = self.children(alive, lev)
            s = self.score(kids, lev - 1)
            if lev - 1 == 0:
                i = int(np.argmax(s))
                if s[i] > best_s:
                    best_s, best = float(s[i]), kids[i]
            else:
                alive, alive_b = kids[s > best_s], s[s > best_s]
        return int(best[0]), int(best[1]), int(best[2]), best_s


def _refine(
    grid: MatchGrid, points: NDArray[np.float64], start: Pose2D, p: MatchParams
) -> tuple[Pose2D, NDArray[np.float64]]:
    """Gauss–Newton, point to surface; returns the pose and JᵀWJ (unscaled).

    Each point within ``refine_max_distance`` of its nearest surface (the grid's
    :meth:`~nav_stack.slam.field.MatchGrid.surfaces`) contributes its distance along the
    surface's normal (point to line) or, where the surface has no clear direction, its
    offset to the centroid (point to point), Huber-weighted beyond 2 σ_r. Each
    linearisation is one compiled pass over the points
    (:func:`~nav_stack.slam.kernels.refine_system`).
    """
    x = start.as_array().astype(float)
    H = np.zeros((3, 3))
    g = np.zeros(3)
    Hk = np.zeros((3, 3))
    huber = 2.0 * p.point_sigma
    surf, idx = grid.surfaces()
    res = float(grid.surface_resolution or grid.resolution)
    pts = np.ascontiguousarray(points, dtype=float)
    ox, oy = grid.origin
    for _ in range(max(1, p.refine_iterations)):
        used = refine_system(pts, x[0], x[1], x[2], surf, idx, ox, oy, res,
                             float(p.refine_max_distance), huber, Hk, g)
        if used < 3:
            break
        H = Hk.copy()
        try:
            delta = -np.linalg.solve(H + 1e-9 * np.eye(3), g)
        except np.linalg.LinAlgError:
            break
        x += delta
        if abs(delta[0]) + abs(delta[1]) < 1e-4 and abs(delta[2]) < 1e-5:
            break
    return Pose2D(float(x[0]), float(x[1]), float(wrap_angle(x[2]))), H


def score_at(grid: MatchGrid, points: NDArray[np.float64], pose: Pose2D) -> tuple[float, float]:
    """Mean likelihood and the share of points within 2 σ of the map, at ``pose``."""
    world = pose.transform_points(points)
    d = grid.distance_at(world)
    like = np.exp(-(d**2) / (2 * grid.sigma**2))
    c = grid.cells(world)
    h, w = grid.shape
    inside = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
    like = np.where(inside, like, 0.0)
    return float(like.mean()), float(np.mean(inside & (d < 2 * grid.sigma)))


def match_scan(
    grid: MatchGrid, points: ArrayLike, guess: Pose2D, params: MatchParams | None = None
) -> MatchResult:
    """Pose of a scan (points ``(M, 2)`` in base_link) in the grid's frame near ``guess``."""
    p = params if params is not None else MatchParams()
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        raise ValueError(f"match_scan: need at least 3 points, got {len(pts)}")
    search = _Search(grid, pts, guess, p)
    a, ox, oy, _ = search.run()
    res = grid.resolution
    found = Pose2D(
        guess.x + ox * res, guess.y + oy * res, float(wrap_angle(guess.theta + search.dth[a]))
    )
    pose = found
    H = np.zeros((3, 3))
    if p.refine:
        refined, H = _refine(grid, pts, found, p)
        moved = math.hypot(refined.x - found.x, refined.y - found.y)
        turned = abs(float(wrap_angle(refined.theta - found.theta)))
        if moved <= 2.0 * res and turned <= 2.0 * search.step:
            pose = refined
    score, hits = score_at(grid, pts, pose)
    n_used = max(1, len(pts))
    info = H / (p.point_sigma**2) * min(1.0, p.effective_points / n_used)
    return MatchResult(pose, score, hits, info, found, search.scored)
