"""2-D graph SLAM from scans and odometry: scan-to-map matching, loop closing, pose graph.

:class:`GraphSlam` takes the scans one at a time with the odometry pose at each
(``add``) and keeps a pose graph with one node per scan:

1. **Prediction.** ``guess = poseₖ₋₁ ∘ (odomₖ₋₁⁻¹ ∘ odomₖ)``.
2. **Scan-to-map matching.** The scan's points (within ``match_range``, one per
   ``voxel`` square) are matched (:func:`~nav_stack.slam.matcher.match_scan`) against a
   local map: the points of the last ``submap_scans`` keyframes at their current
   estimates, as a likelihood field (kept from scan to scan until a keyframe is added
   or the graph is optimised). A node is a keyframe when it lies at least
   ``keyframe_distance`` or ``keyframe_angle`` from the last keyframe (so a robot
   scanning at 10 Hz matches against scans spread over metres, not the last second).
   If the score reaches ``min_match_score`` the node goes where the match put it and
   gets a "match" edge from the newest keyframe of that submap with the matcher's
   information (eigenvalues clamped to ``info_min``..``info_max``); otherwise it stays
   at the guess. The scans matched against one submap are so tied to it, not to each
   other in a chain: as k−1 → k edges their small errors added up like a random walk
   over the seconds between keyframes, which on fr079 made the optimised poses worse
   than the front end's over 1–5 s (rotation error 0.78° against 0.52°; anchored: 0.58°,
   and the whole benchmark 0.0373 m / 0.543° → 0.0330 m / 0.477°). Every
   node also gets an odometry edge from k−1 with σ_t = ``odom_trans_sigma`` · d +
   ``odom_trans_floor``, σ_θ = ``odom_rot_sigma`` · |dθ| + ``odom_rot_per_m`` · d +
   ``odom_rot_floor``, which keeps directions the scans cannot fix (a long corridor)
   where the odometry says.
3. **Loop closure** (every ``loop_every``-th keyframe). Old keyframes whose estimate
   lies within ``loop_radius`` (plus the search window) of the new one and at least
   ``loop_min_path`` metres of driving back are candidates; the closest few
   (``loop_candidates``, at least ``2 · loop_submap_scans`` keyframes apart) are tried.
   Each is a match of the new scan against a submap of the candidate's neighbours
   (± ``loop_submap_scans`` keyframes) in a window that grows with the distance driven
   since the last accepted closure (``loop_window_xy`` + ``loop_window_growth`` ·
   path, at most ``loop_window_max``; for the heading ``loop_window_theta`` +
   ``loop_theta_growth`` · path, at most ``loop_theta_max``). A match scoring at least
   ``loop_min_score`` with at least ``loop_min_hits`` of its points near the submap
   becomes a robust edge (kernel ``kernel`` with parameter ``kernel_k``) whose
   information is the match's times ``loop_info_scale``.
4. **Optimisation.** After a closure, at most every ``optimise_every`` nodes, the
   graph is optimised (:meth:`~nav_stack.slam.posegraph.PoseGraph.optimise`); every
   later prediction and submap uses the corrected poses. :meth:`finish` optimises
   once more.

:func:`run_slam` runs a whole :class:`~nav_stack.drivelog.DriveLog` through it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.drivelog import DriveLog
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.scan import LaserScan
from navexec.nav_stack.slam.field import build_match_grid
from navexec.nav_stack.slam.matcher import MatchParams, MatchResult, match_scan, voxel_filter
from navexec.nav_stack.slam.posegraph import KERNELS, OptimiseResult, PoseGraph, relative_pose


@dataclass(frozen=True)
class SlamParams:
    """Settings of :class:`GraphSlam` (module docstring); metres, radians.

    The front end's search runs on ``match_resolution`` cells (0.1 m, likelihood σ
    ``match_sigma`` 0.1 m); the refinement compares points with surfaces grouped in
    ``surface_resolution`` cells (0.05 m), so the pose is not bound to the search's
    lattice. Measured on intel (first 300 scans, noisy odometry seed 1): against a 0.05 m
    search grid, the same relative error (k = 10: 0.054 m against 0.068 m) in less than
    half the time (2.3 s against 5.0 s). Loop closures search on finer cells
    (``loop_resolution`` 0.05 m, ``loop_sigma`` 0.05 m): on aces the coarse grid missed
    the closure of the north corridor and left it doubled.
    """

    match_resolution: float = 0.1
    match_sigma: float = 0.1
    surface_resolution: float = 0.05
    match_range: float = 20.0
    voxel: float = 0.1
    map_voxel: float = 0.05
    submap_scans: int = 15
    keyframe_distance: float = 0.25
    keyframe_angle: float = 0.2
    window_xy: float = 0.5
    window_theta: float = 0.25
    levels: int = 2
    min_match_score: float = 0.25
    info_min: tuple[float, float] = (0.25, 1.0)
    info_max: tuple[float, float] = (1.0e4, 2.5e5)
    odom_trans_sigma: float = 0.1
    odom_trans_floor: float = 0.02
    odom_rot_sigma: float = 0.1
    odom_rot_per_m: float = 0.03
    odom_rot_floor: float = 0.01
    loop_every: int = 3
    loop_min_path: float = 10.0
    loop_radius: float = 3.0
    loop_candidates: int = 3
    loop_submap_scans: int = 5
    loop_window_xy: float = 1.0
    loop_window_theta: float = 0.3
    loop_window_growth: float = 0.03
    loop_window_max: float = 4.0
    loop_theta_growth: float = 0.005
    loop_theta_max: float = 0.8
    loop_levels: int = 4
    loop_resolution: float = 0.05
    loop_sigma: float = 0.05
    loop_min_score: float = 0.5
    loop_min_hits: float = 0.6
    loop_info_scale: float = 0.5
    kernel: str = "cauchy"
    kernel_k: float = 3.0
    optimise_every: int = 5
    optimise_iterations: int = 10
    final_iterations: int = 50

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (str, tuple)):
                continue
            if not (math.isfinite(v) and v >= 0):
                problems.append(f"{f.name} must be finite and >= 0, got {v}")
        for name in ("match_resolution", "match_sigma", "match_range", "voxel", "map_voxel"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0")
        if self.submap_scans < 1:
            problems.append("submap_scans must be >= 1")
        if self.kernel not in KERNELS:
            problems.append(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        if problems:
            raise ValueError("SlamParams: " + "; ".join(problems))


@dataclass
class Loop:
    """An accepted loop closure: node ``j`` (old) to ``k`` (new)."""

    j: int
    k: int
    score: float
    hits: float


@dataclass
class SlamStats:
    """Counts and timings of a run (seconds)."""

    matches_ok: int = 0
    matches_failed: int = 0
    loop_tries: int = 0
    loops: int = 0
    optimisations: int = 0
    match_time: float = 0.0
    loop_time: float = 0.0
    optimise_time: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class SlamResult:
    """Poses (N, 3) after the final optimisation, the front end's poses as they were
    when each scan came in, the accepted loops, the graph and the statistics."""

    poses: NDArray[np.float64]
    frontend: NDArray[np.float64]
    loops: list[Loop]
    graph: PoseGraph
    stats: SlamStats
    final: OptimiseResult | None = None


def _clamp_information(info: NDArray[np.float64], lo: tuple[float, float],
                       hi: tuple[float, float]) -> NDArray[np.float64]:
    """Clamp the eigenvalues of the translation block and the heading term."""
    out = np.array(info, dtype=float)
    out = 0.5 * (out + out.T)
    lam, vec = np.linalg.eigh(out[:2, :2])
    lam = np.clip(lam, lo[0], hi[0])
    t = (vec * lam) @ vec.T
    th = float(np.clip(out[2, 2], lo[1], hi[1]))
    # Keep the cross terms only as far as they leave the matrix positive definite.
    cross = out[:2, 2]
    lim = math.sqrt(th * float(lam.min())) * 0.9
    nrm = float(np.linalg.norm(cross))
    if nrm > lim:
        cross = cross * (lim / nrm)
    res = np.zeros((3, 3))
    res[:2, :2] = t
    res[:2, 2] = res[2, :2] = cross
    res[2, 2] = th
    return res


@dataclass
class _Node:
    match_points: NDArray[np.float64]  # base_link, for matching this scan
    map_points: NDArray[np.float64]  # base_link, for submaps
    path: float  # odometry path length up to here


@dataclass
class GraphSlam:
    """Incremental graph SLAM (module docstring). ``mount`` is base_link_T_lidar."""

    params: SlamParams = field(default_factory=SlamParams)
    mount: Pose2D = field(default_factory=Pose2D)

    def __post_init__(self) -> None:
        self.graph = PoseGraph()
        self.nodes: list[_Node] = []
        self.odom: list[NDArray[np.float64]] = []
        self.frontend: list[NDArray[np.float64]] = []
        self.loops: list[Loop] = []
        self.stats = SlamStats()
        self._last_opt = 0
        self._pending = False
        self._path_at_loop = 0.0
        self.keyframes: list[int] = []
        self._version = 0  # bumped when the optimisation moves the nodes
        self._grids: dict[tuple, Any] = {}  # recent submaps by (ids, settings, version)

    # -- helpers ------------------------------------------------------------------------
    def _points(self, scan: LaserScan) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        p = self.params
        pts = scan.points()
        if len(pts):
            r = np.hypot(pts[:, 0] - scan.origin[0], pts[:, 1] - scan.origin[1])
            pts = pts[r <= p.match_range]
        pts = self.mount.transform_points(pts) if len(pts) else np.zeros((0, 2))
        return voxel_filter(pts, p.voxel), voxel_filter(pts, p.map_voxel)

    def _submap(self, ids: list[int], margin: float, levels: int, resolution: float,
                sigma: float):
        # The grid of the same keyframes at the same estimates is the same grid: the
        # front end matches scan after scan against one until a keyframe is added or the
        # graph is optimised (which bumps the version), so it is kept.
        key = (tuple(ids), margin, levels, resolution, sigma, self._version)
        if key in self._grids:
            return self._grids[key]
        grid = self._build_submap(ids, margin, levels, resolution, sigma)
        self._grids[key] = grid
        while len(self._grids) > 4:
            del self._grids[next(iter(self._grids))]
        return grid

    def _build_submap(self, ids: list[int], margin: float, levels: int, resolution: float,
                      sigma: float):
        poses = self.graph.nodes[ids]
        world = [Pose2D(*poses[n]).transform_points(self.nodes[i].map_points)
                 for n, i in enumerate(ids) if len(self.nodes[i].map_points)]
        if not world:
            return None
        return build_match_grid(np.vstack(world), resolution, sigma, margin, levels=levels,
                                surface_resolution=self.params.surface_resolution)

    def _odom_information(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self.params
        d = math.hypot(u[0], u[1])
        st = p.odom_trans_sigma * d + p.odom_trans_floor
        sr = p.odom_rot_sigma * abs(u[2]) + p.odom_rot_per_m * d + p.odom_rot_floor
        return np.diag([1.0 / st**2, 1.0 / st**2, 1.0 / sr**2])

    # -- the steps ----------------------------------------------------------------------
    def add(self, scan: LaserScan, odom: Pose2D | NDArray[np.float64]) -> int:
        """Add one scan with the odometry pose at its stamp; returns the node index."""
        p = self.params
        o = odom.as_array() if isinstance(odom, Pose2D) else np.asarray(odom, float).reshape(3)
        mpts, spts = self._points(scan)
        k = len(self.nodes)
        if k == 0:
            self.graph.add_node(o)
            self.nodes.append(_Node(mpts, spts, 0.0))
            self.odom.append(o)
            self.frontend.append(o.copy())
            self.keyframes.append(0)
            return 0
        u = relative_pose(self.odom[-1], o)
        prev = Pose2D(*self.graph.nodes[k - 1])
        guess = prev.compose(Pose2D(*u))
        pose = guess
        result: MatchResult | None = None
        t0 = time.perf_counter()
        if len(mpts) >= 10:
            ids = self.keyframes[-p.submap_scans:]
            grid = self._submap(ids, 0.5, p.levels, p.match_resolution, p.match_sigma)
            if grid is not None:
                result = match_scan(
                    grid, mpts, guess,
                    MatchParams(window_xy=p.window_xy, window_theta=p.window_theta,
                                levels=p.levels),
                )
        self.stats.match_time += time.perf_counter() - t0
        ok = result is not None and result.score >= p.min_match_score
        if ok:
            pose = result.pose
            self.stats.matches_ok += 1
        else:
            self.stats.matches_failed += 1
        path = self.nodes[-1].path + math.hypot(u[0], u[1])
        self.graph.add_node(pose.as_array())
        self.nodes.append(_Node(mpts, spts, path))
        self.odom.append(o)
        self.graph.add_edge(k - 1, k, u, self._odom_information(u), kind="odometry")
        if ok:
            a = self.keyframes[-1]  # the newest keyframe of the submap (docstring)
            z = relative_pose(self.graph.nodes[a], pose.as_array())
            info = _clamp_information(result.information, p.info_min, p.info_max)
            self.graph.add_edge(a, k, z, info, kind="match")
        self.frontend.append(pose.as_array())
        last = Pose2D(*self.graph.nodes[self.keyframes[-1]])
        if (last.distance_to(pose) >= p.keyframe_distance
                or abs(float(wrap_angle(pose.theta - last.theta))) >= p.keyframe_angle):
            self.keyframes.append(k)
            t0 = time.perf_counter()
            if len(mpts) >= 10 and len(self.keyframes) % max(1, p.loop_every) == 0:
                self._close_loops(k, mpts)
            self.stats.loop_time += time.perf_counter() - t0
        if self._pending and k - self._last_opt >= p.optimise_every:
            self.optimise(p.optimise_iterations)
        return k

    def _close_loops(self, k: int, mpts: NDArray[np.float64]) -> None:
        p = self.params
        since = self.nodes[k].path - self._path_at_loop
        win = min(p.loop_window_max, p.loop_window_xy + p.loop_window_growth * since)
        win_th = min(p.loop_theta_max, p.loop_window_theta + p.loop_theta_growth * since)
        kf = np.array(self.keyframes[:-1], dtype=np.intp)  # keyframes before this one
        paths = np.array([self.nodes[i].path for i in kf])
        here = self.nodes[k].path
        old = np.flatnonzero(here - paths >= p.loop_min_path)  # positions in kf
        if len(old) == 0:
            return
        est = self.graph.nodes
        d = np.hypot(est[kf[old], 0] - est[k, 0], est[kf[old], 1] - est[k, 1])
        close = d <= p.loop_radius + win
        order = old[close][np.argsort(d[close])]
        picked: list[int] = []
        for q in order:
            if all(abs(int(q) - r) >= 2 * p.loop_submap_scans for r in picked):
                picked.append(int(q))
            if len(picked) >= p.loop_candidates:
                break
        guess = Pose2D(*est[k])
        for q in picked:
            j = int(kf[q])
            lo, hi = max(0, q - p.loop_submap_scans), min(len(kf), q + p.loop_submap_scans + 1)
            ids = [int(kf[i]) for i in range(lo, hi) if here - paths[i] >= p.loop_min_path]
            grid = self._submap(ids, 0.5, p.loop_levels, p.loop_resolution, p.loop_sigma)
            if grid is None:
                continue
            self.stats.loop_tries += 1
            res = match_scan(grid, mpts, guess, MatchParams(
                window_xy=win, window_theta=win_th, levels=p.loop_levels,
                prior_weight=0.005))
            if res.score < p.loop_min_score or res.hit_fraction < p.loop_min_hits:
                continue
            z = relative_pose(est[j], res.pose.as_array())
            info = p.loop_info_scale * _clamp_information(res.information, p.info_min,
                                                          p.info_max)
            self.graph.add_edge(j, k, z, info, robust=True, kind="loop")
            self.loops.append(Loop(j, k, res.score, res.hit_fraction))
            self.stats.loops += 1
            self._pending = True
            self._path_at_loop = self.nodes[k].path

    def optimise(self, iterations: int | None = None) -> OptimiseResult:
        """Optimise the graph now (all loop closures so far)."""
        p = self.params
        t0 = time.perf_counter()
        r = self.graph.optimise(iterations or p.optimise_iterations, kernel=p.kernel,
                                k=p.kernel_k)
        self.stats.optimise_time += time.perf_counter() - t0
        self._version += 1
        self._grids.clear()
        self.stats.optimisations += 1
        self._pending = False
        self._last_opt = len(self.nodes) - 1
        return r

    def finish(self) -> SlamResult:
        """Final optimisation; the poses and everything the run recorded."""
        final = self.optimise(self.params.final_iterations) if self.loops else None
        poses = self.graph.nodes.copy()
        poses[:, 2] = wrap_angle(poses[:, 2])
        return SlamResult(poses, np.array(self.frontend).reshape(-1, 3), list(self.loops),
                          self.graph, self.stats, final)


def run_slam(
    log: DriveLog,
    params: SlamParams | None = None,
    odom: NDArray[np.float64] | None = None,
    progress: Callable[[int, int, GraphSlam], None] | None = None,
) -> SlamResult:
    """SLAM over a whole log (``odom`` overrides the log's odometry); ``progress(k, n,
    slam)`` is called after every scan."""
    slam = GraphSlam(params if params is not None else SlamParams(), log.mount)
    o = log.odom if odom is None else np.asarray(odom, dtype=float).reshape(-1, 3)
    if len(o) != len(log):
        raise ValueError(f"run_slam: {len(log)} scans but {len(o)} odometry poses")
    n = len(log)
    for k, scan in enumerate(log.scans):
        slam.add(scan, o[k])
        if progress is not None:
            progress(k, n, slam)
    return slam.finish()
