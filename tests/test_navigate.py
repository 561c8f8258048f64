"""NavigateToGoal's replanning rule: keep the path being followed unless the new plan
is about as short or the old one is blocked (no driving back and forth)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees

from behaviours.navigate import NavigateToGoal
from nav_stack.costmap2d import LETHAL_OBSTACLE, Costmap2D
from nav_stack.geometry import Pose2D

GOAL = Pose2D(4.8, 1.0, 0.0)


def following_a_straight_path() -> tuple[NavigateToGoal, Costmap2D]:
    """A NavigateToGoal following a 4.6 m path east along y = 1, at x = 2."""
    py_trees.blackboard.Blackboard.clear()
    nav = NavigateToGoal(None, SimpleNamespace(), None)
    cm = Costmap2D(np.zeros((40, 100), dtype=np.uint8), 0.05, (0.0, 0.0))
    py_trees.blackboard.Blackboard.set("/global_costmap", cm)
    nav._path = np.column_stack([np.linspace(0.2, 4.8, 47), np.full(47, 1.0), np.zeros(47)])
    nav._path_goal = GOAL
    return nav, cm


def test_a_much_longer_new_plan_does_not_replace_the_path_being_followed():
    nav, _ = following_a_straight_path()
    at = Pose2D(2.0, 1.0, 0.0)  # 2.8 m left: a new plan over 5.2 m is a detour
    assert nav._keeps_path(SimpleNamespace(length_m=8.0), at, GOAL)
    assert not nav._keeps_path(SimpleNamespace(length_m=4.0), at, GOAL)


def test_the_new_plan_is_taken_when_the_old_path_is_blocked_or_for_another_goal():
    nav, cm = following_a_straight_path()
    at = Pose2D(2.0, 1.0, 0.0)
    assert not nav._keeps_path(SimpleNamespace(length_m=8.0), at, Pose2D(1.0, 1.0, 0.0))
    cm.data[20, 70] = LETHAL_OBSTACLE  # seen on the path at x = 3.5
    assert not nav._keeps_path(SimpleNamespace(length_m=8.0), at, GOAL)
