"""The frame tree: lookups between any frames, time interpolation, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navexec.nav_stack.clock import SimClock
from navexec.nav_stack.errors import FrameError
from navexec.nav_stack.frames import FrameTree
from navexec.nav_stack.geometry import Pose2D, angle_diff


def make_tree(clock=None) -> FrameTree:
    tree = FrameTree(clock=clock)
    tree.set_static("base_link", "lidar_frame", Pose2D(0.0958, 0.0, math.pi))
    tree.set_static("base_link", "camera", Pose2D(0.0, 0.0, 0.0))
    tree.set("map", "odom", Pose2D(1.0, 2.0, math.pi / 2), stamp=0.0)
    tree.set("odom", "base_link", Pose2D(0.0, 0.0, 0.0), stamp=0.0)
    tree.set("odom", "base_link", Pose2D(1.0, 0.0, 0.0), stamp=1.0)
    return tree


def test_chain_map_to_lidar():
    tree = make_tree()
    # base_link at (1, 0) in odom; odom at (1, 2) facing +y in map -> base at (1, 3).
    p = tree.lookup("map", "base_link")
    assert (p.x, p.y) == pytest.approx((1.0, 3.0))
    lidar = tree.lookup("map", "lidar_frame")
    assert (lidar.x, lidar.y) == pytest.approx((1.0, 3.0958))
    assert abs(angle_diff(lidar.theta, -math.pi / 2)) < 1e-12
    # A point 1 m ahead of the lidar (behind the robot) in map.
    pt = tree.transform_points("map", "lidar_frame", [[1.0, 0.0]])
    assert np.allclose(pt, [[1.0, 3.0958 - 1.0]])


def test_lookup_is_consistent_both_ways_and_across_branches():
    tree = make_tree()
    a = tree.lookup("lidar_frame", "map")
    b = tree.lookup("map", "lidar_frame")
    ident = a @ b
    assert abs(ident.x) < 1e-12 and abs(ident.y) < 1e-12 and abs(ident.theta) < 1e-12
    cam_in_lidar = tree.lookup("lidar_frame", "camera")
    assert (cam_in_lidar.x, cam_in_lidar.y) == pytest.approx((0.0958, 0.0))


def test_interpolation_in_time():
    tree = make_tree()
    p = tree.lookup("odom", "base_link", stamp=0.25)
    assert p.x == pytest.approx(0.25)


def test_unknown_unconnected_and_stale():
    tree = make_tree()
    with pytest.raises(FrameError, match="unknown frame 'gps'"):
        tree.lookup("map", "gps")
    tree.set_static("world", "elsewhere", Pose2D())
    with pytest.raises(FrameError, match="not connected"):
        tree.lookup("map", "elsewhere")
    with pytest.raises(FrameError, match="stale"):
        tree.lookup("map", "base_link", stamp=5.0)
    with pytest.raises(FrameError, match="older than the buffer"):
        tree.lookup("map", "base_link", stamp=-3.0)


def test_max_age_uses_the_clock():
    clock = SimClock()
    tree = make_tree(clock)
    clock.set(1.1)
    with pytest.raises(FrameError, match=r"map -> odom is stale: 1.100 s old"):
        tree.lookup("map", "base_link", max_age=0.5)
    tree.set("map", "odom", Pose2D(1.0, 2.0, math.pi / 2), stamp=1.0)
    tree.lookup("map", "base_link", max_age=0.5)
    clock.set(3.0)
    with pytest.raises(FrameError, match=r"odom -> base_link is stale"):
        tree.lookup("map", "base_link", max_age=0.5)


def test_structure_errors():
    tree = make_tree()
    with pytest.raises(FrameError, match="already has parent"):
        tree.set("map", "base_link", Pose2D(), 2.0)
    with pytest.raises(FrameError, match="loop"):
        tree.set_static("base_link", "map", Pose2D())
    with pytest.raises(FrameError, match="static"):
        tree.set("base_link", "lidar_frame", Pose2D(), 1.0)


def test_buffer_is_bounded_and_out_of_order_insert():
    tree = FrameTree(buffer_duration=1.0)
    for k in range(1000):
        tree.set("odom", "base_link", Pose2D(k * 0.01, 0.0, 0.0), stamp=k * 0.01)
    edge = tree._edges["base_link"]
    assert len(edge.stamps) <= 102
    tree.set("odom", "base_link", Pose2D(9.945, 5.0, 0.0), stamp=9.945)
    assert tree.lookup("odom", "base_link", stamp=9.945).y == pytest.approx(5.0)
    assert tree.latest_stamp("odom", "base_link") == pytest.approx(9.99)
