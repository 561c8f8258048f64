"""Reaching the goal pose, not just the place: the controller's manoeuvre to it.

At the goal's position, with the turn in place to the goal's heading blocked, the
controller (:class:`nav_stack.controller.lineup.LineUpController`) searches short moves
to the goal pose and drives them; a pose the map itself does not allow is called
impossible at once (``infeasible``), and the leg fails with that reason instead of
running every recovery. Driven here in closed loop on perfect odometry.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.executive.mission import RecoveryPolicy
from navexec.nav_stack.controller.lineup import ControlStep, LineUpController
from navexec.nav_stack.dwa.planner import ROTATE_BLOCKED, DWAPlanner
from navexec.nav_stack.dwa.scenes import corridor_world
from navexec.nav_stack.footprint_check import InflationCostModel, footprint_radii
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.kinematics import arc_pose
from tests.test_dwa import PADDED, RES, line_plan, params

PERIOD = 0.2  # s: the reference controller_frequency
BOX = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])  # a 0.4 m square robot


def _dwa(footprint=PADDED) -> DWAPlanner:
    inscribed = footprint_radii(footprint)[0]
    return DWAPlanner(params(goal_rotation_check="heading_error"), footprint,
                      cost_model=InflationCostModel(inscribed, 1.0, 6.0))


def _corridor(width: float, size: float = 4.0, footprint=PADDED):
    world = corridor_world(width=width, length=8.0, resolution=RES)
    return world.local_costmap((3.0, 0.0), size, inscribed_radius=footprint_radii(footprint)[0])


def drive(local, goal_heading: float, static=None, footprint=PADDED, cycles: int = 400):
    """Run the controller at the goal position (3, 0), facing +x, toward the heading
    ``goal_heading``; returns (cycles, the last step, the pose, the events)."""
    ctl = LineUpController(_dwa(footprint), None, None, static_map=static)
    ctl.footprint = np.asarray(footprint)  # the goal pose's manoeuvre (no line-up here)
    ctl.path = line_plan((2.0, 0.0), (3.0, 0.0))
    goal = Pose2D(3.0, 0.0, goal_heading)
    pose, vel = Pose2D(3.01, 0.0, 0.0), (0.0, 0.0)
    for k in range(cycles):
        odo = SimpleNamespace(pose=pose, vx=vel[0], vy=0.0, vth=vel[1], stamp=k * PERIOD)
        step = ctl.step(k * PERIOD, pose, odo, Pose2D(), goal, local)
        if step.reached or step.infeasible or (step.reason and step.mode != "pose"):
            return k, step, pose, ctl.events
        vel = step.cmd
        pose = Pose2D(*arc_pose(vel[0], vel[1], np.array([PERIOD]), pose.as_array())[0])
    return cycles, step, pose, ctl.events


def test_a_blocked_turn_at_the_goal_becomes_a_manoeuvre_to_the_goal_pose():
    """1.3 m corridor, 34° to turn: in place the rear corner would touch the wall, but
    a move forward and one back on arcs bring the long body onto the heading."""
    k, step, pose, events = drive(_corridor(1.3), 0.6)
    assert step.reached, (step.message, events)
    assert abs(pose.theta - 0.6) < 0.05 and np.hypot(pose.x - 3.0, pose.y) < 0.06
    assert any("manoeuvre to the goal pose:" in text for _, text in events)
    assert k * PERIOD < 20.0


def test_a_pose_the_map_does_not_allow_is_impossible_at_once():
    """1.2 m corridor, 52° to turn: the long body at that heading is wider than the
    corridor. The verdict on the map alone says so within seconds."""
    local = _corridor(1.2)
    k, step, _, _events = drive(local, 0.9, static=_corridor(1.2, size=10.0))
    assert step.infeasible
    assert step.reason.startswith("the goal pose cannot be taken: the body at the goal pose "
                                  "would touch the map's walls")
    assert k * PERIOD < 10.0


def test_something_not_on_the_map_in_the_way_is_not_called_impossible():
    """The local costmap shows 1.2 m, the map 1.6 m (a cart along one wall): the
    pose is possible on the map, so the usual patience and recoveries apply."""
    _k, step, _, _ = drive(_corridor(1.2), 0.9, static=_corridor(1.6, size=10.0),
                           cycles=150)
    assert not step.infeasible and step.reason == ROTATE_BLOCKED  # patience, then recovery


def test_any_footprint_a_square_robot_that_cannot_turn_in_a_corridor_narrower_than_its_diagonal():
    """A 0.4 m square in a 0.5 m corridor fits at 0° and at 90°, but turning from one
    to the other takes it through 45°, where it is 0.57 m wide: no manoeuvre exists,
    and the search on the map says so."""
    local = _corridor(0.5, footprint=BOX)
    k, step, _, events = drive(local, np.pi / 2, static=_corridor(0.5, size=10.0, footprint=BOX),
                               footprint=BOX)
    assert step.infeasible, (step.message, events)
    assert "on the map" in step.reason and k * PERIOD < 60.0


def test_an_impossible_goal_pose_fails_the_leg_without_recoveries():
    """FollowPath marks the leg infeasible; the round robin then gives up at once."""
    from tests.test_follow_path import _setup, _tick

    class Impossible:
        dwa = SimpleNamespace(reset=lambda: None)
        display_path = None

        def __init__(self) -> None:
            self.events: list = []

        def reset(self) -> None: ...

        def resume(self, pause: float) -> None: ...

        def set_path(self, *args) -> None: ...

        def no_command_for(self, *args) -> bool:
            return False

        def step(self, *args) -> ControlStep:
            why = "the goal pose cannot be taken: the body at the goal pose would touch it"
            return ControlStep((0.0, 0.0), "pose", why, reason=why, infeasible=True)

    node, _, bb, m = _setup(Impossible())
    assert _tick(node, bb, 0.0) == Status.FAILURE
    leg = m.legs[-1]
    assert leg.infeasible and leg.reason.startswith("the goal pose cannot be taken")
    rr = RecoveryRoundRobin(RecoveryPolicy(behaviours=("wait", "clear_costmap"), budget=8))
    bb2 = py_trees.blackboard.Client(name="rr")
    bb2.register_key("mission", access=py_trees.common.Access.WRITE)
    bb2.mission = m
    rr.tick_once()
    assert rr.status == Status.FAILURE and leg.recoveries == []


@pytest.mark.parametrize("heading", [0.157, 0.3])
def test_a_small_turn_is_still_made_in_place(heading):
    _k, step, _, events = drive(_corridor(1.5), heading)
    assert step.reached and not any("manoeuvre" in text for _, text in events)



def test_a_blocked_goal_pose_the_map_allows_goes_to_recovery_after_the_patience():
    """The controller keeps saying the goal pose is blocked by something not on the
    map: FollowPath fails after controller_patience (recovery takes over), it does not
    hold the robot for the leg's whole timeout."""
    from tests.test_follow_path import _setup, _tick

    class Blocked:
        dwa = SimpleNamespace(reset=lambda: None)
        display_path = None

        def __init__(self) -> None:
            self.events: list = []

        def reset(self) -> None: ...

        def resume(self, pause: float) -> None: ...

        def set_path(self, *args) -> None: ...

        def no_command_for(self, *args) -> bool:
            return False

        def step(self, *args) -> ControlStep:
            return ControlStep((0.0, 0.0), "pose", f"no valid command: {ROTATE_BLOCKED}",
                               reason=ROTATE_BLOCKED)

    node, _, bb, m = _setup(Blocked(), controller_patience=5.0)
    failed_at = next(t for t in np.arange(0.0, 8.0, 0.5)
                     if _tick(node, bb, float(t)) == Status.FAILURE)
    assert failed_at == 5.5 and m.reason.startswith("no valid command for 5 s")
    assert not m.legs[-1].infeasible
