"""Bench entries of the people rules (see :mod:`executive.bench`).

The scene: the reference robot in a 3 m corridor (0.05 m map), a 450-beam LD06 scan
at 10 Hz, two people walking toward it and a box the map does not have; 50 scans
are made before timing, and each call takes the next, so the tracks move as they
would on the robot.

* ``people.track``: what FollowPath does with every scan: the points the map does not
  have and their distance from the body (:func:`nav_stack.unmapped.unmapped_in_scan`),
  added to the track of who is walking (:meth:`nav_stack.give_way.WayTrack.add`).
* ``people.keep_out``: what ComputePath does before a plan: the warehouse's global
  costmap (1.7 M cells) copied with room kept round those points
  (:func:`nav_stack.unmapped.keep_out`, ``people.pass_gap``).
* ``monitor.people``: one collision monitor check of a command at full speed toward
  them, with the people rule (``people_speed``): which points the map does not have,
  then the rules (:meth:`nav_stack.collision_monitor.CollisionRules.clamp`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from navexec.executive.bench import entry

_HALF = 1.5  # the corridor's half width (m)
_LENGTH = 20.0
_RES = 0.05
_BEAMS = 450
_SCAN_DT = 0.1  # s


def _corridor_map() -> Any:
    """The corridor as a static Costmap2D: free inside, lethal walls 0.1 m thick."""
    from navexec.nav_stack.costmap.grid import FREE_SPACE, LETHAL_OBSTACLE, Costmap2D

    cm = Costmap2D.empty(_LENGTH, 2 * _HALF + 0.2, _RES, origin=(-2.0, -_HALF - 0.1),
                         value=FREE_SPACE)
    wall = round(0.1 / _RES)
    cm.data[:wall, :] = LETHAL_OBSTACLE
    cm.data[-wall:, :] = LETHAL_OBSTACLE
    return cm


def _ranges(pose: tuple[float, float, float], discs: np.ndarray) -> np.ndarray:
    """Ranges of a full turn from ``pose`` to the walls y = ±_HALF and to ``discs``
    (K, 3: x, y, radius), in base_link's angles."""
    x, y, th = pose
    a = np.linspace(-math.pi, math.pi, _BEAMS, endpoint=False)
    c, s = np.cos(a + th), np.sin(a + th)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(s > 0, (_HALF - y) / s, (-_HALF - y) / s)
    r = np.where(np.isfinite(r) & (r > 0), r, 12.0)
    for dx, dy, rad in discs:
        px, py = dx - x, dy - y
        b = px * c + py * s
        disc = b * b - (px * px + py * py - rad * rad)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        r = np.where((disc > 0) & (t > 0), np.minimum(r, t), r)
    return np.minimum(r, 12.0), a


def _scene() -> tuple[Any, Any, list[np.ndarray], Any]:
    """(reference profile, watch on the corridor map, 50 scans in base_link, pose)."""
    from navexec import missions
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.unmapped import UnmappedWatch

    profile = load_profile(missions.path("robots", "reference.yaml"))
    people = profile.navexec.people
    watch = UnmappedWatch(_corridor_map(), profile.footprint, near=people["near"],
                          map_tolerance=people["map_tolerance"],
                          min_points=people["min_points"])
    pose = (2.0, 0.3, 0.0)
    rng = np.random.default_rng(7)
    scans = []
    for k in range(50):
        t = k * _SCAN_DT
        discs = np.array([[5.0 - 0.9 * t, -0.5, 0.25],   # walking toward the robot
                          [7.0 - 0.6 * t, 0.6, 0.25],
                          [3.6, -1.2, 0.25]])            # the box, standing
        r, a = _ranges(pose, discs)
        r = r + rng.normal(0.0, 0.02, r.shape)
        scans.append(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    return profile, watch, scans, Pose2D(*pose)


@entry(
    "people.track",
    repeats=300,
    quick_repeats=100,
    description="one scan's unmapped points and the walker tracks (FollowPath, per tick)",
)
def _people_track():
    from navexec.nav_stack.give_way import WayTrack
    from navexec.nav_stack.unmapped import unmapped_in_scan

    _, watch, scans, pose = _scene()
    track = WayTrack()
    state = {"k": 0, "now": 0.0}

    def run() -> dict[str, Any]:
        k = state["k"]
        state["k"] = (k + 1) % len(scans)
        if k == 0:  # the scene starts again: so do the tracks
            track.tracks.clear()
        state["now"] += _SCAN_DT
        xy, gap = unmapped_in_scan(watch, scans[k], pose)
        track.add(state["now"], xy, gap)
        return {"unmapped_points": len(xy), "tracks": len(track.tracks)}

    return run


@entry(
    "people.keep_out",
    repeats=50,
    quick_repeats=20,
    description="the warehouse costmap copied with room kept round the unmapped points",
)
def _people_keep_out():
    from navexec.executive.bench_planner import _setup
    from navexec.nav_stack.footprint import inscribed_radius
    from navexec.nav_stack.unmapped import keep_out, unmapped_in_scan

    profile, watch, scans, pose = _scene()
    costmap, _, footprint = _setup()
    xy, gap = unmapped_in_scan(watch, scans[10], pose)
    # the same points, moved to a free stretch of the warehouse
    free = np.argwhere(costmap.data == 0)
    row, col = free[len(free) // 2]
    origin = np.array(costmap.cell_to_world(np.array([col, row])), float)
    pts = xy - np.array([pose.x, pose.y]) + origin
    inscribed = inscribed_radius(footprint)
    pass_gap = float(profile.navexec.people["pass_gap"])

    def run() -> dict[str, Any]:
        out = keep_out(costmap, pts, inscribed, pass_gap, gap)
        return {"points": len(pts), "cells": int(out.data.size)}

    return run


@entry(
    "monitor.people",
    repeats=300,
    quick_repeats=100,
    description="one collision monitor check with the people rule (people walking toward it)",
)
def _monitor_people():
    from navexec.executive.tree import monitor_limits
    from navexec.nav_stack.collision_monitor import CollisionRules

    profile, watch, scans, pose = _scene()
    rules = CollisionRules(profile.footprint, **dict(profile.navexec.collision_monitor),
                           **monitor_limits(profile))
    scan = scans[25]  # the nearer walker 1.9 m ahead
    state = {"now": 0.0}

    def run() -> dict[str, Any]:
        state["now"] += _SCAN_DT
        movable = watch.unmapped(pose.transform_points(scan))
        out, action = rules.clamp((0.3, 0.0), scan, movable, state["now"])
        return {"v": float(out[0]), "action": action}

    return run
