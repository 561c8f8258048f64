"""Occupancy grid mapping with log-odds from scans at known poses.

Each scan adds evidence to the cells its rays cross (free) and end in (occupied), as in
*Probabilistic Robotics* (Thrun et al., ch. 9): ``L += l_occ`` for a cell holding an end
point, ``L += l_free`` for a cell a ray passed through, at most once per scan per cell
(a cell that a scan both hit and crossed counts as hit). With these fixed increments the
order of the scans does not matter, so ``L = hits · l_occ + passes · l_free`` is
computed from counts, in one compiled pass over the scans
(:func:`~nav_stack.slam.kernels.log_odds_counts`: a per-cell mark of the last scan that
counted the cell keeps it to once per scan). The
probability is ``p = 1 − 1 / (1 + exp L)``; the map is written as map_saver does:
occupied if ``p > occupied_thresh`` (0.65), free if ``p < free_thresh`` (0.196),
unknown otherwise or if never seen.

Rays are traced by sampling every ``ray_step`` × resolution along them (default half a
cell, which visits every cell a ray crosses except where it only clips a corner); the
cell of the end point itself is not cleared. Returns farther than ``max_range`` clear
their ray up to ``max_range`` without marking a hit; rays without a return are not
cleared unless ``clear_no_return`` (m) is set.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from navexec.nav_stack.scan import LaserScan
from navexec.nav_stack.slam.kernels import log_odds_counts

#: Largest map built (cells).
MAX_CELLS = 100_000_000


@dataclass(frozen=True)
class GridParams:
    """Log-odds mapping settings; metres, log-odds units (see the module docstring)."""

    resolution: float = 0.05
    max_range: float = 30.0
    l_occ: float = 0.85
    l_free: float = -0.4
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    margin: float = 1.0
    ray_step: float = 0.5
    clear_no_return: float = 0.0

    def __post_init__(self) -> None:
        problems = []
        if not self.resolution > 0:
            problems.append(f"resolution must be > 0, got {self.resolution}")
        if not self.max_range > 0:
            problems.append(f"max_range must be > 0, got {self.max_range}")
        if not (self.l_occ > 0 > self.l_free):
            problems.append("need l_occ > 0 > l_free")
        if not (0 < self.free_thresh < self.occupied_thresh < 1):
            problems.append("need 0 < free_thresh < occupied_thresh < 1")
        if not (0 < self.ray_step <= 1):
            problems.append(f"ray_step must be in (0, 1], got {self.ray_step}")
        if problems:
            raise ValueError("GridParams: " + "; ".join(problems))


@dataclass(eq=False)
class LogOddsGrid:
    """Hit and pass counts per cell and the log-odds they give.

    ``origin`` (x, y) lower-left corner of cell (0, 0); arrays ``[row, col]``.
    """

    origin: tuple[float, float]
    resolution: float
    hits: NDArray[np.int32]
    passes: NDArray[np.int32]
    params: GridParams

    @property
    def log_odds(self) -> NDArray[np.float64]:
        return self.hits * self.params.l_occ + self.passes * self.params.l_free

    @property
    def probability(self) -> NDArray[np.float64]:
        """Occupancy probability per cell (0.5 where never seen)."""
        return 1.0 - 1.0 / (1.0 + np.exp(self.log_odds))

    def to_occupancy(self) -> OccupancyGrid:
        """A trinary map_server grid (0 free, 100 occupied, −1 unknown)."""
        p = self.probability
        seen = (self.hits + self.passes) > 0
        data = np.full(p.shape, UNKNOWN, dtype=np.int8)
        data[seen & (p < self.params.free_thresh)] = FREE
        data[seen & (p > self.params.occupied_thresh)] = OCCUPIED
        return OccupancyGrid(data, self.resolution, (self.origin[0], self.origin[1], 0.0))


def _rays(
    scan: LaserScan, pose: Pose2D, mount: Pose2D, p: GridParams
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Sensor origin (2,), ray end points (R, 2) to trace, and whether each is a hit."""
    sensor = pose.compose(mount)
    r = np.asarray(scan.ranges, dtype=float)
    a = np.asarray(scan.angles, dtype=float)
    valid = scan.valid
    hit = valid & (r <= p.max_range)
    trace = valid | (p.clear_no_return > 0)
    length = np.where(valid, np.minimum(r, p.max_range), p.clear_no_return)
    keep = trace & (length > 0)
    ox, oy = scan.origin
    local = np.stack(
        [ox + length[keep] * np.cos(a[keep]), oy + length[keep] * np.sin(a[keep])], axis=1
    )
    origin = sensor.transform_points(np.array([ox, oy]))
    return origin, sensor.transform_points(local), hit[keep]


def build_log_odds(
    scans: Sequence[LaserScan],
    poses: ArrayLike,
    mount: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
    params: GridParams | None = None,
) -> LogOddsGrid:
    """Counts of hits and passes of all ``scans`` taken at ``poses`` (``(N, 3)``,
    ``map_T_base_link``) with the lidar at ``mount``."""
    p = params if params is not None else GridParams()
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(P) != len(scans):
        raise ValueError(f"build_log_odds: {len(scans)} scans but {len(P)} poses")
    if len(scans) == 0:
        raise ValueError("build_log_odds: no scans")
    rays = [_rays(s, Pose2D(*P[k]), mount, p) for k, s in enumerate(scans)]
    allpts = np.vstack([np.vstack([o[None, :], e]) for o, e, _ in rays])
    res = p.resolution
    lo = np.floor((allpts.min(axis=0) - p.margin) / res) * res
    hi = allpts.max(axis=0) + p.margin
    w = math.ceil((hi[0] - lo[0]) / res)
    h = math.ceil((hi[1] - lo[1]) / res)
    if w * h > MAX_CELLS:
        raise ValueError(
            f"build_log_odds: the map would be {w} x {h} cells at {res} m (more than "
            f"{MAX_CELLS}); use a coarser resolution or a shorter max_range"
        )
    ncell = w * h
    hits = np.zeros(ncell, dtype=np.int64)
    passes = np.zeros(ncell, dtype=np.int64)
    origins = np.array([o for o, _, _ in rays]).reshape(-1, 2)
    counts = np.array([len(e) for _, e, _ in rays], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    ends = np.ascontiguousarray(np.vstack([e.reshape(-1, 2) for _, e, _ in rays]))
    is_hit = np.concatenate([hh for _, _, hh in rays]).astype(np.bool_)
    log_odds_counts(ends, is_hit, np.ascontiguousarray(origins), start, float(lo[0]),
                    float(lo[1]), float(res), float(p.ray_step * res), h, w, hits, passes)
    return LogOddsGrid(
        (float(lo[0]), float(lo[1])),
        res,
        hits.reshape(h, w).astype(np.int32),
        passes.reshape(h, w).astype(np.int32),
        p,
    )


def build_map(
    scans: Sequence[LaserScan],
    poses: ArrayLike,
    mount: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
    params: GridParams | None = None,
) -> OccupancyGrid:
    """The trinary map of ``scans`` at ``poses`` (see :func:`build_log_odds`)."""
    return build_log_odds(scans, poses, mount, params).to_occupancy()
