"""Route keeping: a blocked route is kept for a while before a long detour is taken."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from navexec.behaviours.blackboard import Goal
from navexec.behaviours.compute_path import ComputePath
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.route import RouteKeeper, is_detour, rest_of_path

WEST = np.column_stack([np.linspace(9.0, 0.0, 181), np.full(181, 5.0)])  # 9 m due west


def test_rest_of_path_counts_from_the_nearest_point_plus_the_way_to_it():
    assert rest_of_path(WEST, (9.0, 5.0)) == pytest.approx(9.0)
    assert rest_of_path(WEST, (4.0, 5.3)) == pytest.approx(4.0 + 0.3)
    assert rest_of_path(WEST[:1], (0.0, 0.0)) == pytest.approx(math.hypot(9.0, 5.0))
    assert rest_of_path(np.empty((0, 2)), (0.0, 0.0)) == math.inf


def test_a_detour_is_longer_than_ratio_times_the_rest_plus_the_margin():
    assert not is_detour(11.0, 9.0, 1.25, 1.0)  # 12.25 allowed
    assert is_detour(15.0, 9.0, 1.25, 1.0)      # the long way round the middle block


def test_a_detour_is_taken_only_after_patience_seconds_of_detours_on_end():
    k = RouteKeeper(patience=10.0)
    assert k.take(None, 15.0, (9.0, 5.0), 0.0)  # no route yet: any plan
    for t in range(10):
        assert not k.take(WEST, 15.0, (9.0, 5.0), float(t)), t
    assert k.waited(9.0) == pytest.approx(9.0)
    assert k.take(WEST, 15.0, (9.0, 5.0), 10.0)
    assert k.waiting_since is None


def test_an_ordinary_plan_is_taken_at_once_and_ends_the_wait():
    """The person stepped on: the short way came back, and the next blockage starts a
    new wait of its own (the old one does not carry over)."""
    k = RouteKeeper(patience=10.0)
    assert not k.take(WEST, 15.0, (9.0, 5.0), 0.0)
    assert not k.take(WEST, 15.0, (9.0, 5.0), 8.0)
    assert k.take(WEST, 9.3, (9.0, 5.0), 9.0)  # a sidestep: at once
    assert not k.take(WEST, 15.0, (9.0, 5.0), 12.0)
    assert not k.take(WEST, 15.0, (9.0, 5.0), 21.0)
    assert k.take(WEST, 15.0, (9.0, 5.0), 22.0)


def test_bad_parameters_are_refused_with_their_values():
    with pytest.raises(ValueError, match="ratio >= 1"):
        RouteKeeper(ratio=0.5)


# ------------------------------------------------------------- in ComputePath


class _Planner:
    """Plans whatever route it is told to (the short way or the long way round)."""

    def __init__(self) -> None:
        self.route = WEST

    def make_plan(self, costmap, start, goal):
        path = np.column_stack([self.route, np.zeros(len(self.route))])
        return SimpleNamespace(found=True, path=path,
                               length_m=rest_of_path(self.route, self.route[0]))


def _navigator() -> tuple[ComputePath, _Planner, py_trees.blackboard.Client]:
    py_trees.blackboard.Blackboard.clear()
    planner = _Planner()
    nav = ComputePath(planner, planner_frequency=1.0, route=RouteKeeper(patience=10.0))
    bb = py_trees.blackboard.Client(name="test")
    for key in ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_costmap",
                "global_plan"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    here = Pose2D(9.0, 5.0, math.pi)
    bb.pose = SimpleNamespace(pose=here)
    bb.odometry = SimpleNamespace(pose=here, vx=0.0, vy=0.0, vth=0.0)
    bb.map_to_odom = Pose2D(0.0, 0.0, 0.0)
    bb.current_goal = Goal(Pose2D(0.0, 5.0, math.pi), "test")
    bb.global_costmap = None
    nav.initialise()
    return nav, planner, bb


def test_the_navigator_keeps_a_blocked_route_then_takes_the_detour():
    """The short way is planned; then only the long way round (15 m) is offered: the
    navigator follows the short way for the route's patience (s), then the long way."""
    nav, planner, bb = _navigator()
    bb.now = 0.0
    nav.update()
    assert nav._path[0, 0] == 9.0 and len(nav._path) == len(WEST)
    long_way = np.vstack([np.column_stack([np.linspace(9.0, 12.0, 61), np.full(61, 5.0)]),
                          np.column_stack([np.full(61, 12.0), np.linspace(5.0, 2.0, 61)]),
                          np.column_stack([np.linspace(12.0, 0.0, 241), np.full(241, 2.0)])])
    planner.route = long_way
    for t in range(1, 11):
        bb.now = float(t)
        nav.update()
        assert len(nav._path) == len(WEST), t
        assert "keeping the route" in nav.feedback_message
    bb.now = 11.0
    nav.update()
    assert len(nav._path) == len(long_way)
    planner.route = WEST  # the way is clear again: back at once
    bb.now = 12.0
    nav.update()
    assert len(nav._path) == len(WEST)


def test_the_navigator_holds_still_until_the_servers_first_plan_then_follows_the_newest():
    """Plans come from the planner server's thread a while after the request (0.5 s
    here, simulated): no plan on the blackboard before the first one (the controller
    holds still); afterwards the newest path stays there while the next is made."""
    from navexec.nav_stack.planner.server import PlannerServer

    nav, planner, bb = _navigator()
    server = PlannerServer(planner, latency=0.5)
    nav.planner = server
    try:
        bb.now = 0.0
        nav.update()
        assert nav._path is None and nav.feedback_message == "planning"
        assert bb.global_plan is None
        bb.now = 0.4
        nav.update()
        assert nav._path is None
        bb.now = 0.5
        nav.update()
        assert nav._path is not None and len(nav._path) == len(WEST)
        assert bb.global_plan.path is nav._path and bb.global_plan.stamp == 0.0
        planner.route = WEST[:40]  # the next plan (requested at 1.0 s) is shorter
        bb.now = 1.0
        nav.update()
        assert len(nav._path) == len(WEST)  # still the old one: the new is being made
        bb.now = 1.5
        nav.update()
        assert len(nav._path) == 40
    finally:
        server.close()


def test_max_planning_retries_fails_the_leg_after_that_many_failed_plans():
    nav, planner, bb = _navigator()
    nav.max_planning_retries = 2
    planner.make_plan = lambda cm, s, g: SimpleNamespace(found=False, reason="blocked")
    from navexec.behaviours.base import mission_state

    bb.now = 0.0
    nav.update()
    bb.now = 1.0
    assert nav.update() == py_trees.common.Status.RUNNING
    bb.now = 2.0
    assert nav.update() == py_trees.common.Status.FAILURE
    assert "no global plan after 3 attempts: blocked" in mission_state(nav).reason
