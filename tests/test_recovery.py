"""Recoveries are blind moves: the long robot checks its sweep before it turns or backs up."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from behaviours.recovery import Recover
from executive.mission import RecoveryPolicy
from nav_stack import footprint as fpt
from nav_stack.config import load_profile
from nav_stack.costmap import LocalCostmap, ObstacleParams
from nav_stack.footprint_check import FootprintChecker
from nav_stack.geometry import Pose2D

PROFILE = load_profile(Path(__file__).parent / "data" / "reference_params.yaml")


def recover_with_wall(distance: float, behind: bool = False) -> Recover:
    """A Recover whose local costmap has a wall ``distance`` m to the robot's left
    (or behind it)."""
    py_trees.blackboard.Blackboard.clear()
    local = LocalCostmap.from_params(PROFILE.nav.local_costmap)
    robot = Pose2D(0.0, 0.0, 0.0)
    # A full turn of rays (so the space around is seen free), ending on the wall or
    # at 1.8 m.
    a = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    c, si = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        r = np.where(c < 0, -distance / c, np.inf) if behind else np.where(si > 0, distance / si,
                                                                             np.inf)
    r = np.minimum(r, 1.8)
    local.update(np.column_stack([r * c, r * si]), robot, robot, stamp=0.0)
    checker = FootprintChecker(fpt.from_params(PROFILE.nav.local_costmap), local.costmap.resolution)
    return Recover(RecoveryPolicy(), local, None, checker=checker)


ODO = SimpleNamespace(pose=Pose2D(0.0, 0.0, 0.0))


@pytest.mark.parametrize("kind", ["spin_360", "closest_reachable"])
def test_no_full_turn_next_to_a_wall(kind):
    # The tail sweeps a circle of about 0.76 m: a wall 0.5 m away is in the way,
    # one 1.0 m away is not.
    assert recover_with_wall(0.5)._room(kind, ODO) == "no room to turn in place"
    assert recover_with_wall(1.0)._room(kind, ODO) is None


def test_spin_90_turns_the_way_that_is_free():
    # Wall 0.5 m to the left: turning clockwise would swing the tail (behind base_link)
    # into it; counter-clockwise swings it away.
    r = recover_with_wall(0.5)
    steps = np.arange(0.0, math.pi / 2 + 0.05, 0.05)
    r.checker.prepare(r.local.costmap)
    sweep = lambda sign: np.column_stack([0 * steps, 0 * steps, sign * steps])  # noqa: E731
    assert r.checker.collides(sweep(-1.0)).any()
    assert not r.checker.collides(sweep(1.0)).any()
    assert r._room("spin_90", ODO) is None and r._sign == 1.0


def test_no_backing_into_a_wall_behind():
    # base_link is at the front: the tail is 0.75 m behind it.
    assert recover_with_wall(0.85, behind=True)._room("back_up", ODO) == "no room behind the robot"
    assert recover_with_wall(1.3, behind=True)._room("back_up", ODO) is None
    assert recover_with_wall(0.5)._room("wait", ODO) is None  # waiting needs no room


def test_a_robot_touching_a_wall_ahead_may_still_back_away():
    """Stuck against a wall (its own pose collides): backing up leaves the wall, so it
    is allowed; the pose it starts from is not held against it."""
    py_trees.blackboard.Blackboard.clear()
    footprint = fpt.from_params(PROFILE.nav.local_costmap)
    local = LocalCostmap(4.0, 4.0, 0.025, footprint=footprint,
                         obstacle=ObstacleParams(footprint_clearing_enabled=False))
    robot = Pose2D(0.0, 0.0, 0.0)
    ys = np.linspace(-0.12, 0.12, 25)
    wall = np.column_stack([np.full_like(ys, 0.19), ys])  # just inside the padded front
    local.update(wall, robot, robot, stamp=0.0)
    checker = FootprintChecker(footprint, local.costmap.resolution)
    r = Recover(RecoveryPolicy(), local, None, checker=checker)
    checker.prepare(local.costmap)
    assert checker.collides(np.zeros((1, 3)))[0]  # touching
    assert r._room("back_up", ODO) is None
