"""Waiting for people: what the map does not have near the body
(:mod:`nav_stack.unmapped`), and FollowPath holding still for it
(``navexec.people``) instead of recovering at once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from py_trees.common import Status
from test_follow_path import GOAL, _setup

from behaviours.blackboard import PlanRecord
from nav_stack.controller.lineup import ControlStep
from nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from nav_stack.geometry import Pose2D
from nav_stack.unmapped import UnmappedWatch, WaitParams

BOX = np.array([[0.3, 0.2], [-0.3, 0.2], [-0.3, -0.2], [0.3, -0.2]])


def _map() -> Costmap2D:
    """A 10 m x 4 m map (5 cm cells): a wall along y = 1.0 (cells from 1.0 up),
    unknown beyond x = 8 m."""
    data = np.zeros((80, 200), np.uint8)
    data[60:, :] = LETHAL_OBSTACLE
    data[:, 160:] = NO_INFORMATION
    return Costmap2D(data, 0.05, (0.0, -2.0))


def _line(x: float, y0: float, y1: float, n: int = 6) -> np.ndarray:
    return np.column_stack([np.full(n, x), np.linspace(y0, y1, n)])


def test_points_on_the_maps_walls_are_the_maps_and_others_near_the_body_in_the_way():
    watch = UnmappedWatch(_map(), BOX, near=0.5, map_tolerance=0.15)
    pose = Pose2D(4.0, 0.5, 0.0)  # the body's left side 0.3 m from the wall's face
    rng = np.random.default_rng(3)
    wall = np.column_stack([np.linspace(-0.5, 0.5, 20), 0.5 + rng.normal(0.0, 0.03, 20)])
    assert not watch.check(wall, pose)  # the wall, seen with the lidar's noise
    person = _line(0.7, -0.1, 0.1)  # 0.4 m ahead of the front
    way = watch.check(np.vstack([wall, person]), pose)
    assert way and way.points == 6 and way.nearest == pytest.approx(0.4)
    assert not watch.check(person + np.array([0.2, 0.0]), pose)  # 0.6 m: beyond near
    assert not watch.check(person[:1], pose)  # one point is noise (min_points 2)
    # near the unknown (x > 8 m) a point is not called in the way either
    assert not watch.check(_line(0.5, -0.1, 0.1), Pose2D(7.6, 0.0, 0.0))


def test_map_tolerance_and_near_act():
    pose = Pose2D(4.0, 0.0, 0.0)
    # six points 0.28 m before the wall's face (at y = 1.0), 0.52 m from the body
    off_wall = np.column_stack([np.linspace(-0.2, 0.2, 6), np.full(6, 0.72)])
    assert UnmappedWatch(_map(), BOX, near=0.6, map_tolerance=0.15).check(off_wall, pose)
    assert not UnmappedWatch(_map(), BOX, near=0.6, map_tolerance=0.35).check(off_wall, pose)
    assert not UnmappedWatch(_map(), BOX, near=0.4, map_tolerance=0.15).check(off_wall, pose)
    assert not UnmappedWatch(_map(), BOX, near=0.6, map_tolerance=0.15,
                             min_points=7).check(off_wall, pose)


# -- FollowPath holds still for the way to clear ----------------------------------

PERSON = _line(0.6, -0.15, 0.15)  # 0.3 m ahead of the front, in free space


class _Blocked:
    """A controller with no valid command (``stuck``) or one that drives without
    getting anywhere."""

    def __init__(self, stuck: bool) -> None:
        self.stuck = stuck
        self.dwa = SimpleNamespace(reset=lambda: None)
        self.events: list = []
        self.display_path = None

    def reset(self) -> None: ...

    def set_path(self, *args) -> None: ...

    def no_command_for(self, *args) -> bool:
        return False

    def step(self, *args) -> ControlStep:
        if self.stuck:
            return ControlStep((0.0, 0.0), "dwa", "no valid command", SimpleNamespace(),
                               reason="no valid trajectory")
        return ControlStep((0.2, 0.0), "dwa", "driving", SimpleNamespace(), moving=True)


def _run(stuck: bool, scan, people: WaitParams, until: float, clear_at: float = 1e9,
         here: Pose2D | None = None, plan: np.ndarray | None = None):
    """Tick FollowPath at 10 Hz; the scan holds ``scan`` until ``clear_at``; ``plan``
    (N, 3) the global plan. Returns (status, when it ended, the commands given, the
    feedback seen)."""
    watch = UnmappedWatch(_map(), BOX, near=people.near, map_tolerance=people.map_tolerance,
                          min_points=people.min_points)
    node, _, bb, _ = _setup(_Blocked(stuck), here=here or Pose2D(2.0, 0.0, 0.0),
                            controller_patience=15.0, watch=watch, people=people)
    if plan is not None:
        bb.global_plan = PlanRecord(plan, GOAL.pose, 0.0, 5.0)
    cmds, said = [], set()
    for t in np.arange(0.0, until, 0.1):
        bb.now = float(t)
        bb.scan_base = scan if t < clear_at else np.empty((0, 2))
        node.tick_once()
        cmds.append(bb.cmd_vel)
        said.add(node.feedback_message.split(" (")[0])
        if node.status != Status.RUNNING:
            return node.status, float(t), cmds, said
    return node.status, until, cmds, said


@pytest.mark.parametrize("stuck, patience", [(True, 15.0), (False, 20.0)])
def test_blocked_by_a_person_the_robot_holds_still_for_the_wait_then_recovers(stuck, patience):
    people = WaitParams(wait=30.0)
    status, ended, cmds, said = _run(stuck, PERSON, people, 200.0)
    assert status == Status.FAILURE
    # the wait starts when the robot finds itself blocked (at once without a valid
    # command, after progress_time without progress), then the patience runs again
    first = 0.0 if stuck else 20.0
    assert ended == pytest.approx(first + 30.0 + patience, abs=0.25)
    assert "waiting for the way to clear" in said
    held = cmds[int(first * 10) + 2:int((first + 30.0) * 10)]
    assert held and all(c == (0.0, 0.0) for c in held)


@pytest.mark.parametrize("stuck", [True, False])
def test_the_maps_wall_or_no_wait_recovers_as_before(stuck):
    # the robot 0.25 m from the map's wall (its face at y = 1.0), seen 2 cm off it
    here = Pose2D(2.0, 0.55, 0.0)
    wall = np.column_stack([np.linspace(-0.3, 0.3, 8), np.full(8, 0.43)])
    patience = 15.0 if stuck else 20.0
    for scan, people in ((wall, WaitParams(wait=30.0)), (PERSON, WaitParams(wait=0.0))):
        status, ended, _, said = _run(stuck, scan, people, 200.0, here=here)
        assert status == Status.FAILURE and ended == pytest.approx(patience, abs=0.25)
        assert "waiting for the way to clear" not in said


def test_when_the_person_goes_the_robot_drives_on():
    status, ended, cmds, said = _run(False, PERSON, WaitParams(wait=30.0), 60.0, clear_at=35.0)
    assert "waiting for the way to clear" in said
    assert cmds[300] == (0.0, 0.0) and cmds[360] == (0.2, 0.0)
    # the no-progress clock starts again when the way clears: 35 + 20 s
    assert status == Status.FAILURE and ended == pytest.approx(55.0, abs=0.25)


def _plan(offset: float) -> np.ndarray:
    """A plan from (1, 0) to the goal (5, 0) that swerves ``offset`` m to the left
    between x = 2.4 and 3.4 (the person stands at x = 2.6-2.7, y = -0.15-0.15)."""
    x = np.arange(1.0, 5.0, 0.05)
    y = offset * np.clip(np.minimum(x - 2.0, 3.8 - x) / 0.4, 0.0, 1.0)
    return np.column_stack([x, y, np.zeros_like(x)])


def test_a_person_the_plan_goes_round_with_room_is_no_reason_to_wait():
    """Driving without progress beside a person: a plan through them (or round them with
    less than the half width and people.pass_gap to spare) waits; one round them
    with room recovers as if nobody were there."""
    people = WaitParams(wait=30.0, pass_gap=0.1)
    half = float(abs(BOX[:, 1]).max())
    for offset, waits in ((0.0, True), (0.15 + half + 0.05, True), (0.15 + half + 0.15, False)):
        status, ended, _, said = _run(False, PERSON, people, 200.0, plan=_plan(offset))
        assert status == Status.FAILURE
        assert ("waiting for the way to clear" in said) == waits, offset
        assert ended == pytest.approx(20.0 + 30.0 + 20.0 if waits else 20.0, abs=0.25)
    # without a command (the controller stuck) the robot waits whatever the plan
    _, _, _, said = _run(True, PERSON, people, 5.0, plan=_plan(1.5))
    assert "waiting for the way to clear" in said
