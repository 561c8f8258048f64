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

``slam.fr079`` times the whole SLAM (:func:`nav_stack.slam.mapper.run_slam` with the
settings ``map build --poses slam`` uses) over the Freiburg 079 raw log: with
``--quick``, or where the shared data sets are not found, over its first 500 scans
(107 s of driving, 107 of the benchmark's relations; shipped in ``missions/logs``),
otherwise over the whole log (4934 scans, 1061 s), extracted from the shared archive
(or named by ``NAVEXEC_FR079_LOG``) when the entry is set up. Reading the log and
compiling the kernels are not timed. ``cpu_median_ms`` is the SLAM's CPU time; the
report adds the log's length, its CPU real-time factor (``value``), the loop closures
and the relations score (Kümmerle et al. 2009) of the poses.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from navexec.executive.bench import entry


def _scan_match_setup():
    from navexec import missions
    from navexec.hardware.sim.lidar_twin import LidarTwin
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.localisation import profile_mount
    from navexec.nav_stack.slam.field import build_match_grid
    from navexec.nav_stack.slam.mapper import SlamParams
    from navexec.nav_stack.slam.matcher import MatchParams, match_scan, voxel_filter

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
    from navexec.nav_stack.geometry import compose_arrays
    from navexec.nav_stack.slam.posegraph import PoseGraph, relative_pose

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


#: The whole fr079 raw log, where the shared data sets are (``slam.fr079`` without
#: ``--quick``); ``NAVEXEC_FR079_LOG`` names an extracted ``fr079-complete.log`` instead.
FR079_ARCHIVES = ("/work/shared/datasets/freiburg/fr079.log.tar.xz",
                  "../shared/datasets/freiburg/fr079.log.tar.xz")


def _fr079_whole(scratch: str) -> str | None:
    """Path of the whole fr079 raw log (extracted into ``scratch`` from the shared
    archive), or None where neither it nor ``NAVEXEC_FR079_LOG`` is found."""
    import os
    import tarfile

    named = os.environ.get("NAVEXEC_FR079_LOG")
    if named and os.path.isfile(named):
        return named
    for archive in FR079_ARCHIVES:
        if os.path.isfile(archive):
            with tarfile.open(archive) as tar:
                member = next((m for m in tar.getmembers()
                               if m.name.endswith("fr079-complete.log")), None)
                if member is None:
                    continue
                tar.extract(member, scratch, filter="data")
            return os.path.join(scratch, member.name)
    return None


def _fr079_setup(quick: bool = False):
    import shutil
    import tempfile

    from navexec import missions
    from navexec.hardware.logs import read_log
    from navexec.nav_stack.slam import kernels
    from navexec.nav_stack.slam.mapper import SlamParams, run_slam
    from navexec.nav_stack.slam.relations import read_relations, score_relations

    excerpt = missions.path("logs", "fr079-raw-first500.log.gz")
    scratch = tempfile.mkdtemp(prefix="navexec-bench-fr079-")
    try:
        path = None if quick else _fr079_whole(scratch)
        if path is None:
            path, rel_path = str(excerpt), missions.path("logs", "fr079-first500.relations")
        else:
            rel_path = None
            for archive in FR079_ARCHIVES:
                cand = archive.replace("fr079.log.tar.xz", "fr079.relations")
                if Path(cand).is_file():
                    rel_path = Path(cand)
                    break
        log = read_log(path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    relations = read_relations(rel_path) if rel_path is not None else None
    params = SlamParams(match_range=20.0)  # as map build runs it (30 m max range)
    kernels.warm_up()  # compiling (or loading) the kernels is not the SLAM's time
    duration = float(log.stamps[-1] - log.stamps[0])

    def run() -> dict[str, Any]:
        t, c = time.perf_counter(), time.thread_time()
        res = run_slam(log, params)
        elapsed, cpu = time.perf_counter() - t, time.thread_time() - c
        out: dict[str, Any] = {
            "elapsed_s": elapsed, "cpu_s": cpu, "log": Path(path).name, "scans": len(log),
            "log_seconds": round(duration, 3), "value": duration / max(cpu, 1e-9),
            "loops": len(res.loops), "matches_failed": res.stats.matches_failed}
        if relations is not None:
            s = score_relations(log.log_stamps, res.poses, relations)
            out.update(relations_used=s.relations_used,
                       trans_mean_m=round(s.trans_mean_m, 4),
                       trans_std_m=round(s.trans_std_m, 4),
                       rot_mean_deg=round(s.rot_mean_deg, 3),
                       rot_std_deg=round(s.rot_std_deg, 3))
        return out

    return run


@entry(
    "slam.fr079",
    repeats=3,
    quick_repeats=1,
    warmup=0,
    description="graph SLAM (run_slam, map build's settings) over the Freiburg 079 raw log: "
    "the whole log (4934 scans, 1061 s) where the shared data sets are, quick or without "
    "them its first 500 scans (107 s, shipped); value = log seconds per CPU second, with "
    "the benchmark's relations score",
)
def _fr079(quick: bool = False):
    return _fr079_setup(quick)
