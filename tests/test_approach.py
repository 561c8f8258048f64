"""Approach poses before tight passages (nav_stack.approach)."""

from __future__ import annotations

import math

import numpy as np

from navexec.nav_stack.approach import (
    Approach,
    axis_offsets,
    axis_rollout,
    centre_line,
    clearance,
    find_approach,
    find_pivot,
    follow_axis,
    lined_up,
)
from navexec.nav_stack.dwa.scenes import World, corridor_world
from navexec.nav_stack.geometry import Pose2D

BODY = np.array(
    [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325], [0.123, -0.1325],
     [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675], [-0.662, -0.3675], [-0.662, -0.115],
     [-0.752, -0.115], [-0.752, 0.115], [-0.662, 0.115], [-0.662, 0.32]]
)
TIGHT = 0.3675 + 0.15


def passage():
    """A 0.95 m passage along +x from x = 0 to 6 (walls 0.1 m thick, open rooms of 3 m
    at both ends), as the global costmap holds it (5 cm cells)."""
    world = corridor_world(width=0.95, length=6.0, resolution=0.05)
    return world.local_costmap((3.0, 0.0), 12.0)


def bent_path():
    """From the north-west room down to the mouth, then straight through."""
    down = np.column_stack([np.full(30, -0.8), np.linspace(1.5, 0.05, 30)])
    turn = np.column_stack([np.linspace(-0.8, -0.55, 6), np.zeros(6)])
    along = np.column_stack([np.linspace(-0.5, 6.5, 141), np.zeros(141)])
    return np.vstack([down, turn, along])


def test_clearance_is_the_distance_to_the_nearest_wall():
    cm = passage()
    c = clearance(cm, [[3.0, 0.0], [3.0, 0.2], [-2.0, 0.0]])
    assert abs(c[0] - 0.475) < 0.05 and abs(c[1] - 0.275) < 0.05
    assert c[2] > 1.5


def test_the_approach_stands_on_the_axis_before_the_mouth_facing_in():
    cm = passage()
    a = find_approach(bent_path(), cm, BODY, tight=TIGHT)
    assert a is not None
    assert -0.35 < a.entry[0] < 0.0 and abs(a.entry[1]) < 0.03  # the mouth
    assert abs(a.pose.theta) < 0.05 and abs(a.pose.y) < 0.03  # on the axis, facing in
    assert 0.9 < a.entry[0] - a.pose.x < 1.1  # 1 m before it: the body has room to turn
    assert not lined_up(Pose2D(-0.8, 0.6, -math.pi / 2), a)  # coming down from the north
    assert lined_up(Pose2D(-2.0, 0.02, 0.05), a)  # already on the axis, facing in
    assert not lined_up(Pose2D(-2.0, 0.2, 0.0), a)  # beside it
    assert not lined_up(Pose2D(1.0, 0.0, 0.0), a)  # past the mouth


def test_no_approach_without_a_passage_or_from_inside_one():
    cm = passage()
    assert find_approach(bent_path(), cm, BODY, tight=0.2) is None  # nothing that tight
    inside = np.column_stack([np.linspace(1.0, 6.5, 111), np.zeros(111)])
    assert find_approach(inside, cm, BODY, tight=TIGHT) is None
    far = np.column_stack([np.linspace(-2.9, 6.5, 189), np.zeros(189)])
    assert find_approach(far, cm, BODY, tight=TIGHT, horizon=2.0) is None  # mouth 2.7 m on
    assert find_approach(far, cm, BODY, tight=TIGHT) is not None


def test_a_mouth_with_no_room_before_it_has_no_approach():
    cm = passage()
    box = cm.world_to_cell([[-1.6, -1.0], [-1.2, 1.0]])  # a wall 0.4 m before the mouth
    cm.data[box[0, 1]: box[1, 1] + 1, box[0, 0]: box[1, 0] + 1] = 254
    path = np.column_stack([np.linspace(-1.0, 6.5, 151), np.zeros(151)])
    assert find_approach(path, cm, BODY, tight=TIGHT, distances=(1.0, 0.8)) is None


def test_following_the_axis_settles_onto_it_without_overshoot():
    """The axle starts 5 cm beside the axis and 3° off it, away from it; driven at
    0.15 m/s with :func:`follow_axis` (unicycle steps of 0.1 s), it is within a
    centimetre of the line after 0.6 m, within 3 mm after 0.9 m, and never crosses to
    the other side by more than a few millimetres."""
    a = Approach(Pose2D(0.0, 0.0, 0.3), (1.0 * math.cos(0.3), 1.0 * math.sin(0.3)), 0, 2.0)
    x, y, th = -0.05 * math.sin(0.3), 0.05 * math.cos(0.3), 0.3 + math.radians(3.0)
    errors = []
    for _ in range(60):
        v, w = follow_axis(Pose2D(x, y, th), a, 0.15)
        x, y, th = x + v * 0.1 * math.cos(th), y + v * 0.1 * math.sin(th), th + w * 0.1
        _, e, psi = axis_offsets(Pose2D(x, y, th), a)
        errors.append((e, psi))
    e = np.array(errors)
    assert abs(e[39, 0]) < 0.01 and abs(e[-1, 0]) < 0.003 and abs(e[-1, 1]) < 0.01
    assert e[:, 0].min() > -0.003


def l_corner(north: float = 1.3):
    """A corridor along +x (y from -0.5 to ``north``) whose south side ends at x = 1,
    where a 1.8 m door leads south; an east wall at x = 2.8 (5 cm cells)."""
    world = World(np.zeros((160, 160), dtype=bool), 0.05, (-4.0, -4.0))
    world.add_box(-4.0, -4.0, 1.0, -0.5)  # south of the corridor, up to the door
    world.add_box(2.8, -4.0, 3.2, 2.0)  # east wall
    world.add_box(-4.0, north, 3.2, north + 0.3)  # north wall
    return world.local_costmap((0.0, 0.0), 8.0)


def rounded_path():
    """East along y = 0.25, a 45° diagonal round the corner, south along x = 1.9."""
    east = np.column_stack([np.linspace(-2.0, 1.55, 72), np.full(72, 0.25)])
    diag = np.column_stack([np.linspace(1.6, 1.9, 7), np.linspace(0.2, -0.1, 7)])
    south = np.column_stack([np.full(50, 1.9), np.linspace(-0.15, -2.6, 50)])
    return np.vstack([east, diag, south])


def test_a_tight_corner_is_driven_up_to_where_its_legs_meet():
    a = find_pivot(rounded_path(), l_corner(), BODY, near=0.92)
    assert a is not None and a.kind == "corner"
    assert abs(a.pose.x - 1.9) < 0.05 and abs(a.pose.y - 0.25) < 0.05  # not on the diagonal
    assert abs(a.pose.theta + math.pi / 2) < 0.05  # facing the way out
    assert a.length > 1.0


def test_no_pivot_in_the_open_nor_where_the_body_cannot_turn():
    open_room = World(np.zeros((160, 160), dtype=bool), 0.05, (-4.0, -4.0))
    assert find_pivot(rounded_path(), open_room.local_costmap((0.0, 0.0), 8.0), BODY,
                      near=0.92) is None  # DWA rounds it
    # the north wall 0.65 m from the corner: the tail (0.76 m) would sweep it
    assert find_pivot(rounded_path(), l_corner(north=0.9), BODY, near=0.92) is None


def test_the_centre_line_comes_from_the_walls_not_from_the_pose_guess():
    """Inside the 0.95 m passage (2.5 cm cells, as the local costmap holds it), 4 cm
    right of the centre and 3 degrees off its axis, with an axis guess 0.05 rad off:
    the line found is the passage's centre line to within half a cell and 0.01 rad.
    In the open room before the mouth (walls only far ahead) there is none."""
    cm = corridor_world(width=0.95, length=6.0).local_costmap((3.0, 0.0), 12.0)
    pose = Pose2D(2.0, -0.04, math.radians(3.0))
    line = centre_line(cm, pose, 0.05)
    assert line is not None and line.kind == "measured"
    _, across, psi = axis_offsets(Pose2D(2.0, 0.0, 0.0), line)
    assert abs(across) < 0.0125 and abs(psi) < 0.01
    assert centre_line(cm, Pose2D(-2.5, 0.0, 0.0), 0.0) is None


def test_the_closed_loop_rollout_turns_only_until_the_heading_is_right():
    """5 cm left of the axis, facing along it: the first command is a full turn, which
    held for 1.5 s would swing the tail 0.3 rad; driven in closed loop the heading
    never gets 0.15 rad off and the axle ends nearer the axis."""
    a = Approach(Pose2D(0.0, 0.0, 0.0), (1.0, 0.0), 0, 3.0)
    start = Pose2D(0.5, 0.05, 0.0)
    assert follow_axis(start, a, 0.25)[1] == -0.2
    poses = axis_rollout(start, a, 0.25, 1.5)
    assert poses.shape == (15, 3)
    assert np.abs(poses[:, 2]).max() < 0.15
    assert abs(poses[-1, 1]) < 0.03 and poses[-1, 0] > 0.8
