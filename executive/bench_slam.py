"""Bench entries for map building: one scan-to-map match, one pose-graph optimisation.

``slam.scan_match`` times :func:`nav_stack.slam.matcher.match_scan` as the SLAM front
end calls it for every scan, with :class:`~nav_stack.slam.mapper.SlamParams`' defaults:
branch-and-bound search over ±0.5 m × ±0.25 rad on 0.1 m cells (2 pyramid levels) and
the point-to-surface Gauss–Newton refinement, for one LD06 scan of the lab world (450
points a turn, 0.045 m noise, 0.1 m voxels) against a local map of the ten scans before
it at their true poses, from a guess 0.12 m and 3° off. The local map is built
beforehand; building it is part of the front end's cost but not of this entry
(``submap_ms`` reports it, with the surfaces the refinement builds on first use).

``slam.optimise`` times :meth:`nav_stack.slam.posegraph.PoseGraph.optimise` (Cauchy
kernel, k = 3, at most 20 Levenberg–Marquardt iterations) from the odometry poses of
a 1000-pose graph: five laps of a 200-pose circle (0.5 m, 1.8° steps) with noisy
odometry edges (5 cm, 0.01 rad), a loop edge every third pose to the same place one
and two laps earlier, and 20 false loop edges; the nodes are reset before each call.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from executive.bench import entry


def _scan_match_setup():
    import missions
    from hardware.sim.lidar_twin import LidarTwin
    from hardware.sim.world import load_world
    from nav_stack.config import load_profile
    from nav_stack.geometry import Pose2D
    from nav_stack.localisation import profile_mount
    from nav_stack.slam.field import build_match_grid
    from nav_stack.slam.mapper import SlamParams
    from nav_stack.slam.matcher import MatchParams, match_scan, voxel_filter

    world = load_world(missions.path("worlds", "lab", "lab.yaml"))
    profile = load_profile(missions.path("robots", "reference.yaml"))
    mount = profile_mount(profile)
    lidar = LidarTwin.from_profile(world, profile, seed=3)
    poses = [Pose2D(1.5 + 0.25 * i, 1.2 + 0.02 * i, 0.05 * i) for i in range(11)]
    scans = [lidar.scan_at(0.1 * (i + 1), p) for i, p in enumerate(poses)]

    def base_points(scan):
        return mount.transform_points(scan.points())

    world_pts = np.vstack([p.transform_points(base_points(s))
                           for p, s in zip(poses[:-1], scans[:-1], strict=True)])
    sp = SlamParams()
    pts = voxel_filter(base_points(scans[-1]), sp.voxel)
    t0 = time.perf_counter()
    grid = build_match_grid(voxel_filter(world_pts, sp.map_voxel), sp.match_resolution,
                            sp.match_sigma, 0.5, levels=sp.levels,
                            surface_resolution=sp.surface_resolution)
    grid.surface_at(pts[:1])  # the surfaces are built on first use
    submap_ms = 1e3 * (time.perf_counter() - t0)
    true = poses[-1]
    guess = Pose2D(true.x + 0.1, true.y - 0.07, true.theta + math.radians(3.0))
    params = MatchParams(window_xy=sp.window_xy, window_theta=sp.window_theta,
                         levels=sp.levels)

    def match() -> dict[str, Any]:
        r = match_scan(grid, pts, guess, params)
        return {
            "points": len(pts),
            "candidates": r.candidates,
            "error_m": round(true.distance_to(r.pose), 4),
            "submap_ms": round(submap_ms, 3),
        }

    return match


@entry(
    "slam.scan_match",
    repeats=200,
    quick_repeats=30,
    warmup=3,
    description="one scan-to-map match: branch-and-bound over +-0.5 m x +-0.25 rad on "
    "0.1 m cells, point-to-surface Gauss-Newton (LD06 scan, lab world, 10-scan local map)",
)
def _scan_match():
    return _scan_match_setup()


def _graph_setup(n: int = 1000, lap: int = 200):
    from nav_stack.geometry import compose_arrays
    from nav_stack.slam.posegraph import PoseGraph, relative_pose

    rng = np.random.default_rng(7)
    step = np.array([0.5, 0.0, 2.0 * math.pi / lap])
    truth = np.zeros((n, 3))
    for k in range(1, n):
        truth[k] = compose_arrays(truth[k - 1], step)
    g = PoseGraph()
    odo = truth[0].copy()
    g.add_node(odo)
    info = np.diag([1 / 0.05**2, 1 / 0.05**2, 1 / 0.01**2])
    for k in range(1, n):
        z = relative_pose(truth[k - 1], truth[k]) + rng.normal(0, [0.05, 0.05, 0.01])
        odo = compose_arrays(odo, z)
        g.add_node(odo)
        g.add_edge(k - 1, k, z, info)
    for k in range(lap, n, 3):
        for j in (k - lap, k - 2 * lap):
            if j >= 0:
                z = relative_pose(truth[j], truth[k]) + rng.normal(0, [0.02, 0.02, 0.005])
                g.add_edge(j, k, z, 4 * info, robust=True, kind="loop")
    for _ in range(20):
        a, b = sorted(rng.choice(n, 2, replace=False))
        g.add_edge(int(a), int(b), rng.normal(0, 3, 3), 4 * info, robust=True, kind="loop")
    start = g.nodes.copy()

    def optimise() -> dict[str, Any]:
        g.nodes[:] = start
        r = g.optimise(iterations=20, kernel="cauchy", k=3.0)
        err = float(np.max(np.hypot(*(g.nodes[:, :2] - truth[:, :2]).T)))
        return {"nodes": n, "edges": g.edge_count, "iterations": r.iterations,
                "max_error_m": round(err, 3)}

    return optimise


@entry(
    "slam.optimise",
    repeats=20,
    quick_repeats=5,
    warmup=1,
    description="one pose-graph optimisation, 1000 poses, 1486 edges (20 false loops), "
    "sparse LM with a Cauchy kernel, from odometry",
)
def _optimise():
    return _graph_setup()
