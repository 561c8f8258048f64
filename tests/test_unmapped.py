"""Waiting for people: what the map does not have near the body
(:mod:`nav_stack.unmapped`), and FollowPath holding still for it
(``navexec.people``) instead of recovering at once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from py_trees.common import Status
from test_follow_path import GOAL, _setup

from navexec.behaviours.blackboard import PlanRecord
from navexec.nav_stack.controller.lineup import ControlStep
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.unmapped import UnmappedWatch, WaitParams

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
        self.giving_way = False
        self.asides: list = []  # give_way calls: (points, line)
        self.aside_ok = False  # whether give_way finds a spot

    def reset(self) -> None: ...

    def give_way(self, now, odo, m2o, points, local, **kw) -> bool:
        self.asides.append((points, kw.get("line")))
        return self.aside_ok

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


# -- plans keep room round what the map does not have -------------------------------


def test_keep_out_marks_the_gap_lethal_and_the_inscribed_ring_beyond():
    from navexec.nav_stack.costmap.grid import FREE_SPACE, INSCRIBED_INFLATED_OBSTACLE
    from navexec.nav_stack.unmapped import keep_out

    cm = Costmap2D.empty(80, 80, 0.05)
    pts = np.array([[2.0, 2.0], [1.0, 1.0]])
    out = keep_out(cm, pts, inscribed=0.1, gap=0.1, body_gap=[0.5, 0.05])
    at = lambda x, y: int(out.cost_at([x, y]))  # noqa: E731
    assert at(2.07, 2.0) == LETHAL_OBSTACLE  # within the gap of the point
    assert at(2.17, 2.0) == INSCRIBED_INFLATED_OBSTACLE  # within inscribed + gap
    assert at(2.27, 2.0) == FREE_SPACE
    assert at(1.0, 1.0) == FREE_SPACE  # nearer the body than the gap now: left alone
    assert (cm.data == FREE_SPACE).all()  # the costmap itself is not changed


def test_a_plan_made_round_a_person_keeps_the_gap_a_plain_one_does_not():
    """global_planner's cost is capped below lethal, so on the inflated costmap the
    plan passes a person's scan points at the inscribed radius; on keep_out's copy it
    keeps pass_gap more (the Burger's inflation and planner defaults)."""
    from navexec.nav_stack.costmap.layers import inflate
    from navexec.nav_stack.planner.global_planner import GlobalPlanner, PlannerParams
    from navexec.nav_stack.unmapped import keep_out

    res, inscribed, gap = 0.05, 0.105, 0.1
    data = np.zeros((40, 160), np.uint8)
    data[:2], data[-2:] = LETHAL_OBSTACLE, LETHAL_OBSTACLE  # a 1.8 m wide corridor
    # a person on the robot's line, their front from the wall up: 1 m to pass them in,
    # every cell of it within the inflation's capped part
    arc = np.column_stack([np.full(17, 4.0), np.linspace(0.1, 0.9, 17)])
    cells = np.floor(arc / res).astype(int)
    data[cells[:, 1], cells[:, 0]] = LETHAL_OBSTACLE
    inflate(data, res, 1.0, inscribed, 3.0, out=data)
    cm = Costmap2D(data, res)
    planner = GlobalPlanner(PlannerParams())
    start, goal = Pose2D(1.0, 0.7, 0.0), Pose2D(7.0, 0.7, 0.0)

    def passes(costmap):
        path = planner.make_plan(costmap, start, goal).path[:, :2]
        return np.hypot(path[:, None, 0] - arc[None, :, 0],
                        path[:, None, 1] - arc[None, :, 1]).min()

    plain, room = passes(cm), passes(keep_out(cm, arc, inscribed, gap))
    assert plain < inscribed + 2 * res  # hugging the person, to the cell
    assert room >= inscribed + gap


class _RoomPlanner:
    """No way with room round the person: fails on a costmap with cells the given one
    did not have LETHAL; finds a straight plan otherwise."""

    def __init__(self, base: Costmap2D) -> None:
        self.lethal = int((base.data == LETHAL_OBSTACLE).sum())
        self.kept: list[bool] = []

    def make_plan(self, costmap, start, goal):
        kept = int((costmap.data == LETHAL_OBSTACLE).sum()) > self.lethal
        self.kept.append(kept)
        path = np.column_stack([np.linspace(start.x, goal.x, 20), np.zeros((20, 2))])
        return SimpleNamespace(found=not kept, path=path, length_m=goal.x - start.x,
                               reason="no path" if kept else "")


def test_with_no_way_round_with_room_the_plan_is_made_as_it_is_at_once():
    import py_trees

    from navexec.behaviours.blackboard import Goal
    from navexec.behaviours.compute_path import ComputePath

    py_trees.blackboard.Blackboard.clear()
    cm = _map()
    planner = _RoomPlanner(cm)
    watch = UnmappedWatch(cm, BOX, near=0.5, map_tolerance=0.15)
    nav = ComputePath(planner, planner_frequency=1.0, watch=watch, pass_gap=0.1)
    bb = py_trees.blackboard.Client(name="test")
    for key in ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_costmap",
                "global_plan", "scan_base"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    here = Pose2D(2.0, 0.0, 0.0)
    bb.pose = SimpleNamespace(pose=here)
    bb.odometry = SimpleNamespace(pose=here, vx=0.0, vy=0.0, vth=0.0)
    bb.map_to_odom = Pose2D()
    bb.current_goal = Goal(Pose2D(5.0, 0.0, 0.0), "test")
    bb.global_costmap = cm
    bb.scan_base = PERSON
    nav.initialise()
    for t in (0.0, 0.1):
        bb.now = t
        assert nav.update() == Status.RUNNING
    assert planner.kept == [True, False]  # round the person with room, then as it is
    assert bb.global_plan is not None and nav._plan_failures == 0
    bb.scan_base = np.empty((0, 2))  # nobody there: as it is, from the first
    bb.now = 1.2
    nav.update()
    assert planner.kept == [True, False, False]


# -- someone walking at the robot: it holds and steps aside --------------------------


def _walker(velocity: float, until: float = 4.0, room: bool = True):
    """FollowPath ticked at 10 Hz with someone walking along the robot's line at
    ``velocity`` m/s (negative: toward it), 2 m ahead of base_link at first, and
    (``room``) a spot aside for the controller to find. Returns the controller, the
    commands and what was said."""
    people = WaitParams(wait=30.0, predict=6.0)  # (off by default: see README)
    watch = UnmappedWatch(_map(), BOX, near=people.near, map_tolerance=people.map_tolerance,
                          min_points=people.min_points)
    ctl = _Blocked(False)
    ctl.aside_ok = room
    node, _, bb, _ = _setup(ctl, here=Pose2D(2.0, 0.0, 0.0), controller_patience=15.0,
                            watch=watch, people=people)
    cmds, said = [], set()
    for t in np.arange(0.0, until, 0.1):
        bb.now = float(t)
        bb.scan_base = _line(2.0 + velocity * t, -0.2, 0.2, n=9)
        node.tick_once()
        cmds.append(bb.cmd_vel)
        said.add(node.feedback_message.split(" (")[0])
    return ctl, cmds, said


def test_someone_walking_at_the_robot_has_it_hold_and_step_aside_off_their_line():
    ctl, cmds, said = _walker(-0.5)
    assert "giving way to someone walking toward the robot" in said
    assert cmds[-1] == (0.0, 0.0) and cmds[0] == (0.2, 0.0)  # drove, then held
    assert ctl.asides  # the step aside was asked for, along their way
    _, line = ctl.asides[0]
    assert line is not None and np.allclose(line[1], (-1.0, 0.0), atol=0.05)


def test_with_nowhere_to_step_aside_the_robot_does_not_stand_in_their_way_waiting():
    ctl, cmds, said = _walker(-0.5, room=False)
    assert ctl.asides  # it looked for a spot (people.aside_tries times)
    assert len(ctl.asides) == WaitParams().aside_tries
    assert "giving way to someone walking toward the robot" not in said
    assert cmds[-1] == (0.2, 0.0)  # the controller drives on (round them, or it waits)


def test_someone_walking_ahead_the_same_way_is_followed_not_given_way_to():
    ctl, cmds, said = _walker(+0.5)
    assert "giving way to someone walking toward the robot" not in said
    assert not ctl.asides and cmds[-1] == (0.2, 0.0)
