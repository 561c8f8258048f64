"""The manoeuvre search: back onto the path past a pinch, every pose clear of walls."""

from __future__ import annotations

import math

import numpy as np

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.footprint_check import FootprintChecker
from navexec.nav_stack.geometry import angle_diff
from navexec.nav_stack.kinematics import arc_pose
from navexec.nav_stack.manoeuvre import ManoeuvrePlanner, primitives

# robot.md's footprint: base_link at the front, the tail 0.75 m behind.
FOOTPRINT = [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
             [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
             [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
             [-0.662, 0.115], [-0.662, 0.32]]
RES = 0.025


def corridor(width: float, dead_end: float | None = None) -> FootprintChecker:
    """A checker on a 4 m window with a corridor along x of ``width`` (centred on
    y = 0), closed at x = ``dead_end`` if given."""
    cm = Costmap2D.empty(4.0, 4.0, RES, origin=(-2.0, -2.0))
    centres = -2.0 + (np.arange(cm.data.shape[0]) + 0.5) * RES
    cm.data[np.abs(centres) > width / 2, :] = LETHAL_OBSTACLE
    if dead_end is not None:
        cm.data[:, centres > dead_end] = LETHAL_OBSTACLE
    checker = FootprintChecker(FOOTPRINT, RES)
    checker.prepare(cm)
    return checker


PATH = np.column_stack([np.linspace(-0.5, 1.9, 49), np.zeros(49)])


def test_a_robot_against_a_corridor_wall_gets_back_onto_the_path():
    checker = corridor(1.1)
    start = (0.0, 0.17, 0.15)  # 5 cm from the wall, nose turned toward it
    # the pinch is real: straight on touches the wall, and so does turning away
    # (the tail swings into it)
    assert checker.collides(arc_pose(0.1, 0.0, [6.0], start))[0]
    assert checker.collides(arc_pose(0.0, -0.3, [1.0], start))[0]
    search = ManoeuvrePlanner(start, PATH, checker.costs)
    m = search.solve()
    assert m is not None, search.reason
    assert not checker.collides(m.poses).any()
    end = m.poses[-1]
    assert abs(end[1]) <= 0.10 + 1e-9
    assert abs(float(angle_diff(end[2], 0.0))) <= 0.35 + 1e-9
    assert end[0] >= start[0] + 0.75  # past the pinch, not just beside it
    assert any(p.reverse for p in m.moves)  # it had to back away first


def test_the_moves_drive_to_the_poses_found():
    # Replaying the moves with the kinematics from the start lands where the search says.
    checker = corridor(1.1)
    start = np.array([0.0, 0.17, 0.15])
    m = ManoeuvrePlanner(start, PATH, checker.costs).solve()
    assert m is not None
    pose = start
    for p in m.moves:
        pose = arc_pose(p.v, p.w, [p.duration], tuple(pose))[0]
    np.testing.assert_allclose(pose[:2], m.poses[-1][:2], atol=1e-9)
    assert abs(float(angle_diff(pose[2], m.poses[-1][2]))) < 1e-9


def test_a_robot_touching_a_wall_gets_no_manoeuvre():
    checker = corridor(1.1)
    search = ManoeuvrePlanner((0.0, 0.25, 0.0), PATH, checker.costs)
    assert search.result is None and search.done
    assert "touches an obstacle" in search.reason


def test_a_dead_end_gives_up_with_a_reason():
    # The path runs on through a wall 0.4 m ahead: there is no way to stand on it
    # 0.8 m further on.
    checker = corridor(1.1, dead_end=0.6)
    search = ManoeuvrePlanner((0.0, 0.0, 0.0), PATH, checker.costs, max_nodes=3000)
    assert search.solve() is None
    assert "no way back onto the path" in search.reason


def test_near_the_goal_the_manoeuvre_ends_on_it():
    checker = corridor(1.1)
    path = np.column_stack([np.linspace(0.0, 0.6, 13), np.zeros(13), np.zeros(13)])
    m = ManoeuvrePlanner((0.0, 0.17, 0.15), path, checker.costs).solve()
    assert m is not None
    assert math.hypot(m.poses[-1][0] - 0.6, m.poses[-1][1]) <= 0.10 + 1e-9


def test_the_move_set_is_symmetric():
    moves = primitives()
    assert len(moves) == 12
    assert sorted((p.v, p.w) for p in moves) == sorted((-p.v, -p.w) for p in moves)
    assert all(abs(p.length - 0.15) < 1e-9 for p in moves if p.v)
