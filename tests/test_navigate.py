"""The controller's passage and corner drive: when it ends, and giving up lining up."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from navexec.nav_stack.approach import Approach
from navexec.nav_stack.controller.lineup import LineUpController, LineUpParams, same_passage
from navexec.nav_stack.geometry import Pose2D

LINE_UP_PATIENCE = LineUpParams().patience

BODY = np.array(
    [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325], [0.123, -0.1325],
     [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675], [-0.662, -0.3675], [-0.662, -0.115],
     [-0.752, -0.115], [-0.752, 0.115], [-0.662, 0.115], [-0.662, 0.32]]
)
FAR_GOAL = Pose2D(20.0, 20.0, 0.0)  # off every axis: it does not end a drive


def navigator() -> LineUpController:
    dwa = SimpleNamespace(reset=lambda: None)
    return LineUpController(dwa, None, BODY)


def driving(kind: str, path: np.ndarray) -> LineUpController:
    """A controller in the middle of the drive along +x from the origin, 1.5 m long."""
    nav = navigator()
    nav.state.traverse = Approach(Pose2D(0.0, 0.0, 0.0), (0.0, 0.0), 0, 1.5, kind)
    nav.path = path
    return nav


STRAIGHT = np.column_stack([np.linspace(0.0, 4.0, 81), np.zeros(81)])


def test_a_passage_drive_ends_with_the_tail_out_a_corner_drive_at_its_checked_end():
    """The passage: on until the tail (0.752 m) is 0.1 m past the straight part; the
    corner: only as far as find_pivot checked its way out."""
    at = lambda x: Pose2D(x, 0.0, 0.0)  # noqa: E731
    nav = driving("passage", STRAIGHT)
    assert nav._traversing(at(2.2), FAR_GOAL, 0.0)
    assert not nav._traversing(at(2.4), FAR_GOAL, 0.0)
    nav = driving("corner", STRAIGHT)
    assert nav._traversing(at(1.4), FAR_GOAL, 0.0)
    assert not nav._traversing(at(1.6), FAR_GOAL, 0.0)


def test_the_drive_ends_when_the_replanned_path_leaves_its_axis():
    """A new path turning south 0.5 m ahead of the robot (0.3 m off the axis within
    the next metre) ends the corner drive half way; one that stays within 0.25 m
    does not."""
    turn = np.vstack([np.column_stack([np.linspace(0.0, 1.0, 21), np.zeros(21)]),
                      np.column_stack([np.full(20, 1.0), -np.linspace(0.05, 1.0, 20)])])
    assert not driving("corner", turn)._traversing(Pose2D(0.5, 0.0, 0.0), FAR_GOAL, 0.0)
    wavy = np.column_stack([STRAIGHT[:, 0], 0.2 * np.sin(STRAIGHT[:, 0])])
    assert driving("corner", wavy)._traversing(Pose2D(0.5, 0.0, 0.0), FAR_GOAL, 0.0)


def test_giving_up_lining_up_drops_the_approach_and_does_not_pick_it_again():
    nav = navigator()
    a = Approach(Pose2D(0.0, 0.0, math.pi / 2), (0.0, 0.0), 0, 1.2, "corner")
    nav.state.approach, nav.state.approach_path = a, STRAIGHT
    why = "rotating in place toward the goal heading would collide"
    assert not nav.no_command_for(LINE_UP_PATIENCE, 12.0, why)  # not for long enough yet
    assert nav.state.approach is a
    assert nav.no_command_for(LINE_UP_PATIENCE + 0.1, 12.0, why)
    assert nav.state.approach is None and nav.state.approach_path is None
    assert nav.state.lined_up == [a]
    assert same_passage(a, nav.state.lined_up[0])  # what _plan_approach skips
    (t, text), = nav.events
    assert t == 12.0 and text.startswith("no lining up for the corner at 0.00 0.00")


def test_a_kept_passage_approach_takes_the_axis_the_new_path_shows():
    """An approach found on a path bent round marks since cleared (a cart just gone)
    faces into the passage at a slant; the next plan runs straight through the same
    mouth, and the approach is replaced by one on the passage's axis. Kept as it was,
    the robot lined up at the slant and wedged itself in the passage."""
    from navexec.nav_stack.approach import find_approach
    from navexec.nav_stack.dwa.scenes import corridor_world

    costmap = corridor_world(width=0.95, length=6.0, resolution=0.05).local_costmap(
        (3.0, 0.0), 12.0)
    down = np.column_stack([np.full(30, -0.8), np.linspace(1.5, 0.05, 30)])
    along = np.column_stack([np.linspace(-0.75, 6.5, 146), np.zeros(146)])
    path = np.column_stack([np.vstack([down, along]), np.zeros(176)])
    nav = navigator()
    fresh = find_approach(path, costmap, BODY, tight=nav.tight)
    assert fresh is not None and abs(fresh.pose.theta) < 0.05
    slant = -0.5
    u = np.array([math.cos(slant), math.sin(slant)])
    p = np.asarray(fresh.entry) - u
    nav.state.approach = Approach(Pose2D(p[0], p[1], slant), fresh.entry, fresh.index, 1.5)
    nav.path = path
    nav.planner = SimpleNamespace(make_plan=lambda cm, start, goal: SimpleNamespace(
        found=True, path=np.array([start.as_array(), goal.as_array()])))
    nav._plan_approach(Pose2D(-0.8, 1.5, -math.pi / 2), costmap, 5.0)
    assert nav.state.approach is not None and abs(nav.state.approach.pose.theta) < 0.05
    assert nav.state.approach_path is not None
