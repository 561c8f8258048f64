"""The global costmap server: updates at update_frequency on its own thread, the grid
handed over at a time the clock names, clearing and failures."""

from __future__ import annotations

import numpy as np
import pytest

from navexec import missions
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE
from navexec.nav_stack.costmap.layered import GlobalCostmap
from navexec.nav_stack.costmap.server import CostmapServer
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import load_map
from navexec.nav_stack.scan import LaserScan

PROFILE = load_profile(missions.path("robots", "reference.yaml"))
ROBOT = Pose2D(-2.0, -0.5, 0.0)  # free in the sandbox map
WALL = 1.0  # a return 1 m ahead of the robot, where the map is free


def server(update_frequency: float = 5.0, latency: float | None = 0.05) -> CostmapServer:
    grid = load_map("tests/data/maps/tb3_sandbox.yaml")
    gc = GlobalCostmap.from_params(PROFILE.nav.global_costmap, grid, rolling_window=False)
    return CostmapServer(gc, update_frequency=update_frequency, latency=latency)


def scan(t: float) -> LaserScan:
    angles = np.linspace(-0.05, 0.05, 5)
    return LaserScan(t, angles, np.full(5, WALL))


def lethal_ahead(cm) -> bool:
    c = cm.world_to_cell([[ROBOT.x + WALL, ROBOT.y]])[0]
    return bool(cm.data[c[1], c[0]] == LETHAL_OBSTACLE)


def test_updates_run_at_update_frequency_with_the_latest_scan():
    """Scans at 10 Hz, update_frequency 5 Hz: every other scan is used (costmap_2d's
    buffer keeps only the latest), so 2 s of scans make 10 updates, not 20."""
    s = server(5.0)
    try:
        for k in range(21):
            t = 0.1 * k
            s.offer(t, scan(t), ROBOT, ROBOT)
            s.poll(t)
        assert s.updates == 10
        s0 = server(0.0)  # 0: every scan offered
        for k in range(21):
            t = 0.1 * k
            s0.offer(t, scan(t), ROBOT, ROBOT)
            s0.poll(t)
        assert s0.updates == 20
        s0.close()
    finally:
        s.close()


def marked(s: CostmapServer, t: float) -> float:
    """Offer the wall until the obstacle layer marks it (the reference profile wants
    more than one sighting); the clock time after."""
    for _ in range(5):
        s.offer(t, scan(t), ROBOT, ROBOT)
        s.poll(t)
        t += 0.05
        s.poll(t)
        if lethal_ahead(s.costmap):
            return t
        t += 0.05
    raise AssertionError("the wall was never marked")


def test_the_grid_is_handed_over_after_the_modelled_latency_and_then_kept():
    s = server(0.0, latency=0.05)
    try:
        before = s.costmap
        assert not lethal_ahead(before)
        t = marked(s, 0.0)
        handed = s.costmap
        assert handed is not before and not lethal_ahead(before)  # a copy each time
        s.clear_outside(0.5, (ROBOT.x, ROBOT.y))  # 0.25 m each way: the mark 1 m off goes
        cleared = s.costmap
        assert not lethal_ahead(cleared) and lethal_ahead(handed)
        t = marked(s, t + 0.05)
        # the next update starts at once (update_frequency 0) and is not handed over
        # before its latency: the grid stays the one handed over
        s.offer(t, LaserScan(t, np.linspace(-0.05, 0.05, 5), np.full(5, 3.0)), ROBOT, ROBOT)
        kept = s.costmap
        assert not s.poll(t + 0.04) and s.costmap is kept
        assert s.poll(t + 0.05) and s.costmap is not kept
    finally:
        s.close()


def test_clearing_waits_for_the_update_under_way():
    s = server(0.0, latency=0.05)
    try:
        t = marked(s, 0.0)
        s.offer(t, scan(t), ROBOT, ROBOT)  # an update under way, marking the wall again
        s.clear_outside(0.5, (ROBOT.x, ROBOT.y))
        assert not lethal_ahead(s.costmap)  # the update ran first, then the clearing
        s.poll(t + 0.05)
        assert not lethal_ahead(s.costmap)
    finally:
        s.close()


def test_a_failing_update_keeps_the_grid_before_and_says_why():
    s = server(0.0, latency=0.0)
    try:
        before = s.costmap
        s.offer(0.0, "not a scan", ROBOT, ROBOT)
        assert not s.poll(0.0)
        assert s.costmap is before
        assert s.error is not None and s.error.startswith("the costmap update failed")
    finally:
        s.close()


def test_bad_update_frequency_is_refused():
    with pytest.raises(ValueError, match="update_frequency"):
        server(-1.0)
