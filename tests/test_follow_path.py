"""FollowPath and ComputePath around a safe stop: the leg resumes where it was; a
recovery or a new leg starts afresh."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import py_trees
from py_trees.common import Status

from navexec.behaviours.blackboard import Goal, LegRecord, MissionState, PlanRecord
from navexec.behaviours.follow_path import FollowPath
from navexec.nav_stack.controller.lineup import ControlStep
from navexec.nav_stack.geometry import Pose2D

GOAL = Goal(Pose2D(5.0, 0.0, 0.0), "test")


class _Controller:
    """Records what FollowPath asks of it; drives at 0.3 m/s without moving."""

    def __init__(self) -> None:
        self.dwa = SimpleNamespace(reset=lambda: self.calls.append("dwa.reset"))
        self.events: list = []
        self.calls: list[str] = []
        self.display_path = None
        self.shifted = 0.0

    def reset(self) -> None:
        self.calls.append("reset")

    def resume(self, pause: float) -> None:
        self.shifted += pause
        self.dwa.reset()

    def set_path(self, path, pose, costmap, now) -> None:
        self.calls.append("set_path")

    def step(self, now, pose, odo, m2o, goal, local) -> ControlStep:
        return ControlStep((0.3, 0.0), "dwa", "driving", SimpleNamespace(), moving=True)


def _setup(ctl=None, here: Pose2D | None = None, **options):
    """FollowPath over ``ctl`` (default: :class:`_Controller`) on a fresh blackboard
    with a pose (``here``, default the origin), odometry, a goal 5 m ahead and a plan
    to it; ``scan_base`` and ``cmd_vel`` writable too."""
    py_trees.blackboard.Blackboard.clear()
    ctl = ctl or _Controller()
    node = FollowPath(ctl, **{"progress_time": 20.0, **options})
    bb = py_trees.blackboard.Client(name="test")
    for key in ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_plan",
                "local_costmap", "global_costmap", "mission", "scan_base", "cmd_vel"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    here = here or Pose2D(0.0, 0.0, 0.0)
    bb.pose = SimpleNamespace(pose=here, settled=True)
    bb.odometry = SimpleNamespace(pose=here, vx=0.0, vy=0.0, vth=0.0)
    bb.map_to_odom = Pose2D()
    bb.current_goal = GOAL
    bb.local_costmap = bb.global_costmap = None
    bb.global_plan = PlanRecord(np.zeros((2, 3)), GOAL.pose, 0.0, 5.0)
    m = MissionState()
    m.legs.append(LegRecord(0, GOAL.pose, "test", 0.0))
    bb.mission = m
    return node, ctl, bb, m


def _tick(node, bb, now: float) -> Status:
    bb.now = now
    node.tick_once()
    return node.status


def test_a_safe_stop_resumes_the_leg_with_its_timers_moved_on():
    """The robot drives without progress for 15 s, a safe stop holds it 30 s, and it
    drives on: the no-progress check (20 s) fails 5 s after the stop, not at once."""
    node, ctl, bb, m = _setup()
    for t in np.arange(0.0, 15.01, 1.0):
        assert _tick(node, bb, float(t)) == Status.RUNNING
    assert ctl.calls == ["reset", "set_path"]
    node.stop(Status.INVALID)  # the safe stop interrupts the tree
    assert _tick(node, bb, 45.0) == Status.RUNNING
    assert ctl.shifted == 30.0 and ctl.calls == ["reset", "set_path", "dwa.reset"]
    for t in (46.0, 49.0):
        assert _tick(node, bb, t) == Status.RUNNING
    assert _tick(node, bb, 51.0) == Status.FAILURE
    assert m.reason.startswith("no progress")


def test_a_recovery_or_a_new_leg_starts_afresh():
    node, ctl, bb, m = _setup()
    _tick(node, bb, 0.0)
    node.stop(Status.INVALID)
    m.legs[-1].recoveries.append("wait")  # a recovery ran in between
    _tick(node, bb, 10.0)
    assert ctl.calls.count("reset") == 2 and ctl.shifted == 0.0
    node.stop(Status.INVALID)
    m.legs[-1].reached = True
    bb.current_goal = Goal(Pose2D(0.0, 5.0, math.pi / 2), "test")
    _tick(node, bb, 20.0)
    assert ctl.calls.count("reset") == 3
    assert node.feedback_message == "planning"  # the plan on the board is the old goal's
