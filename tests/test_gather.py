"""The scan on the blackboard follows the robot: points moved by the odometry since."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from navexec import missions
from navexec.behaviours.gather import ScanToBlackboard
from navexec.executive.mission import load_mission
from navexec.executive.tree import describe_mission
from navexec.nav_stack.config import load_config
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan import LaserScan, surface_gate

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


def test_the_gated_median_keeps_a_table_leg_two_rays_wide(gather) -> None:
    """The monitor's points keep an object the plain 5-ray median would erase."""
    a = np.linspace(-0.3, 0.3, 61)
    r = 2.0 / np.cos(a)
    r[30:32] = 0.8  # a leg 0.8 m ahead, two rays wide
    robot = SimpleNamespace(lidar_mount=Pose2D(), scan=LaserScan(1.0, a, r))
    robot.latest_scan = lambda: robot.scan
    for gate, seen in ((math.inf, False), (surface_gate(0.045), True)):
        py_trees.blackboard.Blackboard.clear()
        ScanToBlackboard(robot, scan_time_offset=OFFSET, median_gate=gate).update()
        pts = py_trees.blackboard.Blackboard.get("/scan_base")
        assert bool((np.hypot(*pts.T) < 1.0).sum() == 2) is seen


def tree_scan_node(tmp_path, lidar: str):
    """The profile with the reference robot's lidar section changed by ``lidar`` (YAML
    lines), and the ScanToBlackboard of a one-goal mission's tree on it."""
    f = tmp_path / "lidar.yaml"
    f.write_text("lidar:\n" + lidar)
    profile = load_config([missions.path("robots", "reference.yaml"), f])
    m = tmp_path / "mission.yaml"
    m.write_text("mission: m\nsteps:\n  - goto: {pose: [2.0, 1.5, 0.0]}\n")
    tree = describe_mission(load_mission(m), profile)
    return profile, next(n for n in tree.iterate() if isinstance(n, ScanToBlackboard))


@pytest.mark.parametrize("noise", [0.045, 0.01])
def test_the_tree_gates_the_median_by_the_profiles_range_noise(tmp_path, noise) -> None:
    _, node = tree_scan_node(tmp_path, f"  range_noise: {noise}\n")
    assert node.median_gate == pytest.approx(3 * math.sqrt(2) * noise)


def noisy_wall(stamp: float, x: float, rng, sigma: float = 0.045) -> LaserScan:
    """A wall at x = 2 m seen from (x, 0), with the LD06's range noise."""
    a = np.linspace(-0.3, 0.3, 61)
    return LaserScan(stamp, a, (2.0 - x) / np.cos(a) + rng.normal(0.0, sigma, 61))


def spread_on_the_wall(median_scans: int, speed: float, seed: int = 0) -> tuple[float, float]:
    """The monitor's points on a wall 2 m off as the robot drives toward it at
    ``speed``: their mean and σ of x (base_link, moved to now) about where it is."""
    rng = np.random.default_rng(seed)
    py_trees.blackboard.Blackboard.clear()
    robot = SimpleNamespace(lidar_mount=Pose2D(), scan=None)
    robot.latest_scan = lambda: robot.scan
    b = ScanToBlackboard(robot, scan_time_offset=0.0, median_gate=surface_gate(0.045),
                         median_scans=median_scans)
    errors = []
    for k in range(60):
        t = 0.1 * k
        py_trees.blackboard.Blackboard.set("/odometry", odometry(speed * t, t))
        robot.scan = noisy_wall(t, speed * t, rng)
        b.update()
        if k >= 5:
            pts = py_trees.blackboard.Blackboard.get("/scan_base")
            errors.append(pts[5:-5, 0] - (2.0 - speed * t))
    e = np.concatenate(errors)
    return float(np.mean(e)), float(np.std(e))


@pytest.mark.parametrize("speed", [0.0, 0.3])
def test_three_scans_moved_by_the_odometry_place_the_wall_better(speed) -> None:
    """Driving or standing: the earlier scans' returns are moved to where the newest was
    taken, so the wall is neither smeared nor placed behind where it is."""
    mean1, sd1 = spread_on_the_wall(1, speed)
    mean3, sd3 = spread_on_the_wall(3, speed)
    assert sd3 < 0.7 * sd1
    assert abs(mean3) < 0.004 and abs(mean1) < 0.004


def test_earlier_scans_are_dropped_when_the_odometry_restarts() -> None:
    py_trees.blackboard.Blackboard.clear()
    a = np.linspace(-0.3, 0.3, 61)
    robot = SimpleNamespace(lidar_mount=Pose2D(), scan=None)
    robot.latest_scan = lambda: robot.scan
    b = ScanToBlackboard(robot, scan_time_offset=0.0, median_scans=3)
    for k, (epoch, r) in enumerate([(0, 1.0), (0, 1.0), (1, 1.5)]):
        py_trees.blackboard.Blackboard.set("/odometry", odometry(0.0, 0.1 * k, epoch))
        robot.scan = LaserScan(0.1 * k, a, np.full(61, r))
        b.update()
    pts = py_trees.blackboard.Blackboard.get("/scan_base")
    # in the new odometry frame the old scans' 1 m returns would outvote the 1.5 m
    np.testing.assert_allclose(np.hypot(*pts.T), 1.5)


def test_median_scans_must_be_at_least_one() -> None:
    with pytest.raises(ValueError, match="median_scans"):
        ScanToBlackboard(SimpleNamespace(), scan_time_offset=0.0, median_scans=0)


@pytest.mark.parametrize("scans", [1, 3, 5])
def test_the_tree_takes_median_scans_and_allows_for_their_lag(tmp_path, scans) -> None:
    from navexec.executive.tree import monitor_limits

    profile, node = tree_scan_node(tmp_path, f"  median_scans: {scans}\n  scan_hz: 10.0\n")
    assert node._earlier.maxlen == scans - 1
    assert monitor_limits(profile)["sighting_lag"] == pytest.approx(0.05 * (scans - 1))
