"""Path following with the closed-loop line-following law (nav_stack.follow)."""

from __future__ import annotations

import math

import numpy as np

from nav_stack.follow import follow_path, path_axis, path_offsets, path_rollout
from nav_stack.geometry import Pose2D


def staircase() -> np.ndarray:
    """A grid path along a 30 degree line: 5 cm steps east and north-east, as an
    8-connected planner makes it."""
    pts = [(0.0, 0.0)]
    for i in range(60):
        x, y = pts[-1]
        pts.append((x + 0.05, y + (0.05 if i % 2 == 0 else 0.0)))
    return np.array(pts)


def test_the_local_axis_smooths_the_grid_staircase():
    """Each grid step points east or north-east (0 or 45 degrees); the axis, a chord
    half a metre long, points along the line they make (26.6 degrees) to within 3."""
    a = path_axis(staircase(), Pose2D(0.6, 0.3, 0.0))
    assert a is not None and a.kind == "path"
    assert abs(a.pose.theta - math.atan2(1.0, 2.0)) < math.radians(3.0)
    assert path_axis(staircase(), Pose2D(3.0, 1.5, 0.0)) is None  # at its end


def test_off_the_path_it_steers_back_and_settles_without_overshoot():
    """0.1 m right of a straight path, heading along it: driven in closed loop at
    0.3 m/s for 5 s, the axle comes within 5 mm of the path, never crosses it by more
    than 5 mm, and the heading never gets more than 0.3 rad off."""
    path = np.column_stack([np.linspace(0.0, 4.0, 81), np.zeros(81)])
    start = Pose2D(0.2, -0.1, 0.0)
    v, w = follow_path(path, start, 0.3)
    assert v == 0.3 and w > 0.0  # turns left, toward the path
    poses = path_rollout(path, start, 0.3, 5.0)
    assert len(poses) == 50
    assert abs(poses[-1, 1]) < 0.005 and poses[:, 1].max() < 0.005
    assert np.abs(poses[:, 2]).max() < 0.3
    across, psi = path_offsets(path, Pose2D(*poses[-1]))
    assert abs(across) < 0.005 and abs(psi) < 0.02


def test_the_rollout_stops_where_the_path_ends():
    path = np.column_stack([np.linspace(0.0, 0.5, 11), np.zeros(11)])
    poses = path_rollout(path, Pose2D(0.0, 0.0, 0.0), 0.3, 5.0)
    assert 0 < len(poses) < 50 and poses[-1, 0] < 0.6
    assert follow_path(path, Pose2D(0.5, 0.0, 0.0), 0.3) is None
