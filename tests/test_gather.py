"""The scan on the blackboard follows the robot: points moved by the odometry since."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from navexec.behaviours.gather import ScanToBlackboard
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan import LaserScan

OFFSET = -0.05  # half a 10 Hz turn


def scan_ahead(stamp: float) -> LaserScan:
    """A wall 1 m ahead of the lidar (lidar_frame = base_link here), 61 rays."""
    a = np.linspace(-0.3, 0.3, 61)
    return LaserScan(stamp, a, 1.0 / np.cos(a))


def odometry(x: float, stamp: float, epoch: int = 0) -> SimpleNamespace:
    return SimpleNamespace(pose=Pose2D(x, 0.0, 0.0), stamp=stamp, epoch=epoch)


@pytest.fixture
def gather():
    py_trees.blackboard.Blackboard.clear()
    robot = SimpleNamespace(lidar_mount=Pose2D(), scan=None)
    robot.latest_scan = lambda: robot.scan
    b = ScanToBlackboard(robot, scan_time_offset=OFFSET)

    def tick(odo, scan):
        py_trees.blackboard.Blackboard.set("/odometry", odo)
        robot.scan = scan
        b.update()
        return py_trees.blackboard.Blackboard.get("/scan_base")

    return tick


def test_scan_points_are_moved_to_where_the_robot_is_now(gather) -> None:
    scan = scan_ahead(1.0)  # its points stand for t = 0.95
    gather(odometry(0.00, 0.8), None)
    gather(odometry(0.10, 1.0), None)
    # at 0.95 the robot was at x = 0.075; now, at 1.2, it is at 0.15
    pts = gather(odometry(0.15, 1.2), scan)
    assert np.median(pts[:, 0]) == pytest.approx(1.0 - 0.075)
    # the same scan a tick later, the robot 6 cm on: the wall 6 cm nearer
    pts = gather(odometry(0.21, 1.4), scan)
    assert np.median(pts[:, 0]) == pytest.approx(1.0 - 0.135)


def test_without_odometry_back_to_the_scan_points_stay_as_measured(gather) -> None:
    # no odometry at 0.95 (the history starts at 1.2), and after a PLC restart
    pts = gather(odometry(0.5, 1.2), scan_ahead(1.0))
    assert np.median(pts[:, 0]) == pytest.approx(1.0)
    gather(odometry(0.0, 1.0), None)
    pts = gather(odometry(0.3, 1.2, epoch=1), scan_ahead(1.1))
    assert np.median(pts[:, 0]) == pytest.approx(1.0)


def test_no_scan_no_points(gather) -> None:
    gather(odometry(0.0, 1.0), scan_ahead(1.0))
    assert gather(odometry(0.0, 1.2), None) is None
