"""Bench entries of the costmaps (see :mod:`executive.bench`).

* ``costmap.local_update``: one cycle of the robot's local costmap (reference profile:
  4 m x 4 m at 0.025 m, inflation 1.0 m / 6.0, the real footprint) from one 450-point
  LD06 scan: move the window, clear and mark, footprint clearing, inflate.
* ``costmap.inflate_warehouse``: the ROS inflation of the whole warehouse map
  (1006 x 1674 cells at 0.03 m) with the reference parameters.
* ``costmap.global_scan_update``: one scan into a fixed global costmap of the
  warehouse: only the changed box (plus the inflation radius) is redone.

OpenCV runs single-threaded while timing (the targets are for one thread).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from navexec import missions
from navexec.executive.bench import entry

_WAREHOUSE = missions.path("maps", "warehouse.yaml")
_LD06_MOUNT = (0.0958, 0.0, math.pi)


def _one_thread():
    """Make OpenCV single-threaded; returns the teardown that restores it."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    return lambda: cv2.setNumThreads(before)


def _room_ranges(pose: tuple[float, float, float], angles: np.ndarray) -> np.ndarray:
    """Ranges from a sensor at ``pose`` to the walls of a 6 m x 3 m room with a pillar."""
    x, y, th = pose
    a = angles + th
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (3.0 - x) / c, (-3.0 - x) / c)
        ty = np.where(s > 0, (1.5 - y) / s, (-1.5 - y) / s)
        r = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
        # a round pillar of radius 0.3 m at (1.2, 0.6)
        px, py = 1.2 - x, 0.6 - y
        b = px * c + py * s
        disc = b * b - (px * px + py * py - 0.09)
        hit = (disc > 0) & (b - np.sqrt(np.maximum(disc, 0)) > 0)
        r = np.where(hit, np.minimum(r, b - np.sqrt(np.maximum(disc, 0))), r)
    return r


def _room_map():
    """The room of :func:`_room_ranges` as a 0.05 m map (walls 0.1 m thick)."""
    from navexec.nav_stack.maps import OccupancyGrid

    res = 0.05
    xs = -3.2 + (np.arange(128) + 0.5) * res
    ys = -1.7 + (np.arange(68) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)
    occupied = (np.abs(X) > 3.0) | (np.abs(Y) > 1.5) | ((X - 1.2) ** 2 + (Y - 0.6) ** 2 < 0.09)
    return OccupancyGrid(np.where(occupied, 100, 0), res, (-3.2, -1.7, 0.0))


@entry(
    "costmap.local_update",
    repeats=500,
    quick_repeats=60,
    description="local costmap cycle from one 450-point scan (4 m x 4 m at 0.025 m, "
    "with the map placed through map -> odom)",
)
def _local_update():
    from navexec import missions
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.costmap.layered import LocalCostmap
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.scan import LaserScan

    profile = load_profile(missions.path("robots", "reference.yaml"))
    costmap = LocalCostmap.from_params(profile.nav.local_costmap, _room_map())
    # odom a little off map, as after some driving
    costmap.set_map_pose(Pose2D(0.03, -0.02, 0.01))
    mount = Pose2D(*_LD06_MOUNT)
    rng = np.random.default_rng(5)
    angles = np.linspace(-math.pi, math.pi, 450, endpoint=False)
    steps = []
    for k in range(40):  # a slow drive across the room, turning
        robot = Pose2D(-2.0 + 0.05 * k, -0.4 + 0.01 * k, 0.02 * k)
        sensor = robot.compose(mount)
        ranges = _room_ranges((sensor.x, sensor.y, sensor.theta), angles)
        ranges = ranges + rng.normal(0.0, 0.04, 450)
        ranges[rng.random(450) < 0.08] = np.nan  # blind sectors and dropouts
        steps.append((LaserScan(0.1 * k, angles, ranges), sensor, robot, 0.1 * k))
    state = {"i": 0}

    def cycle() -> None:
        scan, sensor, robot, stamp = steps[state["i"] % len(steps)]
        state["i"] += 1
        costmap.update(scan, sensor, robot, stamp)

    return cycle, _one_thread()


def _warehouse():
    from navexec.nav_stack.errors import MapError
    from navexec.nav_stack.maps import load_map

    if not _WAREHOUSE.exists():
        raise MapError(f"{_WAREHOUSE}: the warehouse map is needed (shipped in missions/maps)")
    return load_map(_WAREHOUSE)


@entry(
    "costmap.inflate_warehouse",
    repeats=40,
    quick_repeats=10,
    description="ROS inflation of the warehouse map (1006 x 1674 cells, 1.0 m at 0.03 m)",
)
def _inflate_warehouse():
    from navexec.nav_stack import footprint as fpt
    from navexec.nav_stack.costmap.layers import StaticParams, inflate, interpret_map

    grid = _warehouse()
    static = interpret_map(grid.data, StaticParams(track_unknown_space=True))
    inscribed = fpt.inscribed_radius(fpt.pad(np.array(_reference_footprint()), 0.01))
    out = np.empty_like(static)

    def run() -> dict:
        np.copyto(out, static)
        inflate(out, grid.resolution, 1.0, inscribed, 6.0, out=out)
        return {"cells": int(out.size)}

    return run, _one_thread()


@entry(
    "costmap.global_scan_update",
    repeats=100,
    quick_repeats=20,
    description="one 450-point scan into the fixed warehouse global costmap (bounded update)",
)
def _global_scan_update():
    from navexec import missions
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.costmap.layered import GlobalCostmap
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.scan import LaserScan

    grid = _warehouse()
    profile = load_profile(missions.path("robots", "reference.yaml"))
    costmap = GlobalCostmap.from_params(profile.nav.global_costmap, grid, rolling_window=False)
    mount = Pose2D(*_LD06_MOUNT)
    rng = np.random.default_rng(6)
    angles = np.linspace(-math.pi, math.pi, 450, endpoint=False)
    free = np.argwhere(costmap.costmap.data == 0)
    steps = []
    for k in range(20):
        row, col = free[rng.integers(len(free))]
        x, y = costmap.costmap.cell_to_world([col, row])
        robot = Pose2D(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        ranges = rng.uniform(0.5, 6.0, 450)
        steps.append((LaserScan(float(k), angles, ranges), robot.compose(mount), robot, float(k)))
    state = {"i": 0}

    def cycle() -> None:
        scan, sensor, robot, stamp = steps[state["i"] % len(steps)]
        state["i"] += 1
        costmap.update(scan, sensor, robot, stamp)

    return cycle, _one_thread()


def _reference_footprint() -> list[list[float]]:
    from navexec import missions
    from navexec.nav_stack.config import load_profile

    return load_profile(missions.path("robots", "reference.yaml")).footprint.tolist()
