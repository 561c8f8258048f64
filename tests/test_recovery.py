"""Recoveries are blind moves: the long robot checks its sweep before it turns or backs up;
the tree runs them round robin within the mission's budget."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from navexec.behaviours.blackboard import Goal, LegRecord, MissionState, PoseEstimate
from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.behaviours.recovery_settle import SettleAfterMove
from navexec.executive.mission import RecoveryPolicy
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.costmap.layered import LocalCostmap, ObstacleParams
from navexec.nav_stack.footprint_check import FootprintChecker
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.kinematics import arc_pose
from navexec.nav_stack.recovery import (
    SETTLE_TIME,
    BackUp,
    ClosestReachable,
    RecoveryContext,
    Spin,
    Wait,
)

PROFILE = load_profile(Path(__file__).parent / "data" / "reference_params.yaml")
ODO = SimpleNamespace(pose=Pose2D(0.0, 0.0, 0.0))


def wall(distance: float, behind: bool = False) -> RecoveryContext:
    """A context whose local costmap has a wall ``distance`` m to the robot's left
    (or behind it), the robot at the origin."""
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
    return RecoveryContext(now=0.0, odometry=ODO, local_costmap=local.costmap, checker=checker)


def spin(kind: str = "spin_90") -> Spin:
    return Spin(math.pi / 2 if kind == "spin_90" else 2 * math.pi, 0.4, kind)


@pytest.mark.parametrize("action", [lambda: spin("spin_360"), lambda: ClosestReachable(0.4)],
                         ids=["spin_360", "closest_reachable"])
def test_no_full_turn_next_to_a_wall(action):
    # The tail sweeps a circle of about 0.76 m: a wall 0.5 m away is in the way,
    # one 1.0 m away is not (closest_reachable without a planner only looks around).
    assert action().start(wall(0.5)) == "no room to turn in place"
    assert action().start(wall(1.0)) is None


def test_spin_90_turns_the_way_that_is_free():
    # Wall 0.5 m to the left: turning clockwise would swing the tail (behind base_link)
    # into it; counter-clockwise swings it away.
    ctx = wall(0.5)
    steps = np.arange(0.0, math.pi / 2 + 0.05, 0.05)
    ctx.checker.prepare(ctx.local_costmap)
    sweep = lambda sign: np.column_stack([0 * steps, 0 * steps, sign * steps])  # noqa: E731
    assert ctx.checker.collides(sweep(-1.0)).any()
    assert not ctx.checker.collides(sweep(1.0)).any()
    s = spin()
    assert s.start(ctx) is None
    done, (v, w) = s.step(ctx)
    assert not done and v == 0.0 and w > 0.0


def test_no_backing_into_a_wall_behind():
    # base_link is at the front: the tail is 0.75 m behind it.
    assert BackUp(0.3, 0.1).start(wall(0.85, behind=True)) == "no room behind the robot"
    assert BackUp(0.3, 0.1).start(wall(1.3, behind=True)) is None
    assert Wait(5.0).start(wall(0.5)) is None  # waiting needs no room


def test_a_robot_touching_a_wall_ahead_may_still_back_away():
    """Stuck against a wall (its own pose collides): backing up leaves the wall, so it
    is allowed; the pose it starts from is not held against it."""
    footprint = fpt.from_params(PROFILE.nav.local_costmap)
    local = LocalCostmap(4.0, 4.0, 0.025, footprint=footprint,
                         obstacle=ObstacleParams(footprint_clearing_enabled=False))
    robot = Pose2D(0.0, 0.0, 0.0)
    ys = np.linspace(-0.12, 0.12, 25)
    front = np.column_stack([np.full_like(ys, 0.19), ys])  # just inside the padded front
    local.update(front, robot, robot, stamp=0.0)
    checker = FootprintChecker(footprint, local.costmap.resolution)
    checker.prepare(local.costmap)
    assert checker.collides(np.zeros((1, 3)))[0]  # touching
    ctx = RecoveryContext(now=0.0, odometry=ODO, local_costmap=local.costmap, checker=checker)
    assert BackUp(0.3, 0.1).start(ctx) is None


def drive(action, ctx: RecoveryContext, dt: float = 0.1, ticks: int = 400):
    """Start ``action`` and step it on odometry integrated from its commands; returns
    the poses driven (start first) and the number of steps to done."""
    pose = np.asarray(ctx.odometry.pose.as_array(), dtype=float)
    poses = [pose]
    assert action.start(ctx) is None
    for tick in range(ticks):
        odo = SimpleNamespace(pose=Pose2D(*poses[-1]))
        done, cmd = action.step(replace(ctx, now=tick * dt, odometry=odo))
        if done:
            return np.array(poses), tick
        poses.append(arc_pose(*cmd, [dt], tuple(poses[-1]))[0])
    raise AssertionError(f"{action.kind} did not end")


@pytest.mark.parametrize("kind, angle", [("spin_90", math.pi / 2), ("spin_360", 2 * math.pi)])
def test_a_spin_stops_after_its_angle(kind, angle):
    poses, _ = drive(spin(kind), wall(3.0))
    turned = np.abs(np.diff(np.unwrap(poses[:, 2]))).sum()
    assert angle - 0.05 <= turned <= angle + 0.05
    assert np.allclose(poses[:, :2], 0.0)  # in place


def test_back_up_reverses_its_distance_and_stops():
    poses, _ = drive(BackUp(0.3, 0.1), wall(3.0))
    assert 0.3 <= -poses[-1, 0] < 0.32 and np.allclose(poses[:, 1:], 0.0)


def test_wait_holds_still_for_its_time():
    poses, steps = drive(Wait(2.0), RecoveryContext(now=0.0, odometry=ODO))
    assert steps == 20 and np.allclose(poses, 0.0)


def test_the_closest_reachable_point_is_in_the_robots_region_nearest_the_goal():
    from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
    from navexec.nav_stack.recovery.closest import closest_reachable

    cm = Costmap2D.empty(6.0, 4.0, 0.05, origin=(0.0, 0.0))
    cm.data[:, 60:64] = LETHAL_OBSTACLE  # a wall at x = 3.0-3.2 m: the goal beyond it
    target, off = closest_reachable(cm, Pose2D(1.0, 2.0, 0.0), Pose2D(5.0, 2.0, 0.0))
    assert 2.8 < target.x < 3.0 and abs(target.y - 2.0) < 0.05 and abs(target.theta) < 0.05
    assert off == pytest.approx(5.0 - target.x, abs=0.03)
    assert closest_reachable(cm, Pose2D(2.9, 2.0, 0.0), Pose2D(5.0, 2.0, 0.0)) is None  # there



def test_closest_reachable_drives_there_then_looks_round_within_its_own_time():
    """With a point to go to, it drives there (DWA calls it reached here at once),
    then turns in place; wheels that do not turn give the look up after
    closest_look_timeout (40 s), not after a plain spin's twice-the-time-plus-5 s (36.4 s)."""
    from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
    from navexec.nav_stack.recovery import RecoveryParams

    LOOK_TIMEOUT = RecoveryParams().closest_look_timeout

    cm = Costmap2D.empty(6.0, 4.0, 0.05, origin=(0.0, 0.0))
    cm.data[:, 60:64] = LETHAL_OBSTACLE  # the goal beyond a wall
    planner = SimpleNamespace(make_plan=lambda c, s, g: SimpleNamespace(
        found=True, path=np.array([s.as_array(), g.as_array()])))
    dwa = SimpleNamespace(reset=lambda: None, compute=lambda *a: SimpleNamespace(
        goal_reached=True, reason=None, cmd=(0.0, 0.0)))
    odo = SimpleNamespace(pose=Pose2D(0.0, 0.0, 0.0), vx=0.0, vy=0.0, vth=0.0)
    ctx = replace(wall(3.0), odometry=odo, pose=Pose2D(1.0, 2.0, 0.0),
                  goal=Pose2D(5.0, 2.0, 0.0), global_costmap=cm, planner=planner, dwa=dwa)
    action = ClosestReachable(0.4)
    assert action.start(ctx) is None
    assert action.take_notes()[0].startswith("closest reachable point 2.9")
    assert action.step(ctx) == (False, (0.0, 0.4))  # there: the look begins at once
    for t in np.arange(1.0, 60.0, 1.0):  # the wheels do not turn
        done, cmd = action.step(replace(ctx, now=float(t)))
        if done:
            break
    assert t == pytest.approx(LOOK_TIMEOUT + 1.0) and cmd == (0.0, 0.0)

# -- the tree nodes ---------------------------------------------------------------------


def recovery_subtree(policy, local=None, glob=None, planner=None, checker=None):
    """The recovery part of a leg as :func:`executive.tree.navigate_leg` builds it."""
    py_trees.blackboard.Blackboard.clear()
    rr = RecoveryRoundRobin(policy, local, glob, planner, checker)
    return py_trees.composites.Sequence("RecoverThenRetry", memory=True,
                                        children=[rr, SettleAfterMove(rr)]), rr


def board(*keys: str):
    bb = py_trees.blackboard.Client(name="test")
    for key in ("now", "odometry", "pose", "current_goal", "local_costmap", "global_costmap",
                "mission", *keys):
        bb.register_key(key, access=Access.WRITE)
    bb.register_key("cmd_vel", access=Access.READ)
    bb.mission = MissionState()
    return bb


def test_the_round_robin_runs_the_next_recovery_of_the_leg_then_gives_up():
    policy = RecoveryPolicy(behaviours=("clear_costmap", "code_search", "wait"), budget=3,
                            wait_time=0.0)
    tree, rr = recovery_subtree(policy)
    assert [c.name for c in rr.children] == ["clear_costmap", "wait"]  # no code_search
    bb = board()
    goal = Goal(Pose2D(1.0, 0.0, 0.0), "mission")
    bb.current_goal, bb.odometry, bb.pose = goal, None, None
    leg = LegRecord(0, goal.pose, "mission", 0.0, reason="no valid command")
    bb.mission.legs.append(leg)
    clear = SimpleNamespace(clear_outside=lambda *a: None)
    rr.children[0].action.local = rr.children[0].action.global_ = clear
    kinds = []
    for tick in range(3):
        bb.now = float(tick)
        tree.tick_once()
        assert tree.status == Status.SUCCESS
        kinds.append(bb.mission.recoveries[-1][1])
    assert kinds == ["clear_costmap", "wait", "clear_costmap"] == leg.recoveries
    assert bb.mission.phase == "recovering: clear_costmap"
    assert [e for _, e in bb.mission.events] == [
        "recovery 1/3: clear_costmap", "recovery 2/3: wait", "recovery 3/3: clear_costmap"]
    bb.now = 3.0
    tree.tick_once()
    assert tree.status == Status.FAILURE and bb.cmd_vel == (0.0, 0.0)
    assert bb.mission.reason == ("no valid command; gave up after 3 recoveries "
                                 "(clear_costmap, wait, clear_costmap)")
    assert len(bb.mission.recoveries) == 3


def test_a_recovery_without_room_is_skipped_and_not_settled():
    ctx = wall(0.5)
    tree, _ = recovery_subtree(RecoveryPolicy(behaviours=("spin_360",), budget=2),
                               checker=ctx.checker)
    bb = board()
    bb.now, bb.odometry, bb.local_costmap = 0.0, ODO, ctx.local_costmap
    bb.pose = PoseEstimate(ODO.pose, np.eye(3) * 1e-4, 0.0)  # never settled
    tree.tick_once()
    assert tree.status == Status.SUCCESS and bb.cmd_vel == (0.0, 0.0)
    assert bb.mission.events[-1] == (0.0, "recovery spin_360 skipped: no room to turn in place")


def test_navexec_tree_shows_each_recovery_as_its_own_node():
    from navexec import missions
    from navexec.executive.mission import load_mission
    from navexec.executive.tree import describe, describe_mission

    m = load_mission(missions.path("recoveries.yaml"))
    text = describe(describe_mission(m))
    assert "RecoveryRoundRobin(budget 9)" in text and "SettleAfterMove" in text
    for kind in m.recovery.behaviours:
        assert f"--> {kind}\n" in text


def drive_manoeuvre(start) -> tuple:
    """Run the ``manoeuvre`` recovery in a 1.1 m corridor along x (walls at |y| > 0.55,
    the path on its centre line) from ``start``, integrating its commands as odometry
    at 10 Hz; returns the status, the poses driven (start first), the events and a
    footprint checker on the walls."""
    from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D

    footprint = fpt.from_params(PROFILE.nav.local_costmap)
    local = LocalCostmap.from_params(PROFILE.nav.local_costmap)
    xs = np.arange(-1.9, 1.9, 0.01)
    ends = np.arange(-0.55, 0.56, 0.01)
    walls = np.vstack([np.column_stack([xs, np.full_like(xs, 0.56)]),
                       np.column_stack([xs, np.full_like(xs, -0.56)]),
                       np.column_stack([np.full_like(ends, 1.9), ends]),  # rays along
                       np.column_stack([np.full_like(ends, -1.9), ends])])  # the corridor
    origin = Pose2D(0.0, 0.0, 0.0)
    local.update(walls, origin, origin, stamp=0.0)
    glob = Costmap2D.empty(6.0, 4.0, 0.05, origin=(-3.0, -2.0))
    ys = -2.0 + (np.arange(glob.data.shape[0]) + 0.5) * 0.05
    glob.data[np.abs(ys) > 0.55, :] = LETHAL_OBSTACLE
    path = np.column_stack([np.linspace(-0.5, 1.7, 45), np.zeros(45), np.zeros(45)])
    planner = SimpleNamespace(make_plan=lambda cm, a, b: SimpleNamespace(found=True, path=path))
    checker = FootprintChecker(footprint, local.costmap.resolution)
    tree, _ = recovery_subtree(RecoveryPolicy(behaviours=("manoeuvre",), budget=1), local, glob,
                               planner=planner, checker=checker)
    bb = board()
    bb.global_costmap, bb.local_costmap = glob, local.costmap
    bb.current_goal = Goal(Pose2D(1.7, 0.0, 0.0), "mission")
    poses = [np.asarray(start, dtype=float)]
    for tick in range(600):
        p = Pose2D(*poses[-1])
        bb.now, bb.odometry = tick * 0.1, SimpleNamespace(pose=p)
        bb.pose = PoseEstimate(p, np.eye(3) * 1e-4, tick * 0.1)
        tree.tick_once()
        if tree.status != Status.RUNNING:
            break
        v, w = bb.cmd_vel
        poses.append(arc_pose(v, w, [0.1], tuple(poses[-1]))[0])
    wall_check = FootprintChecker(footprint, 0.05)
    wall_check.prepare(glob)
    return tree.status, np.array(poses), [e for _, e in bb.mission.events], wall_check


def test_the_manoeuvre_drives_the_robot_out_of_a_pinch_beside_a_wall():
    """5 cm from a wall with its nose turned toward it (forward touches the wall,
    turning away swings the tail into it), the manoeuvre recovery drives its moves from
    odometry and leaves the robot on the path, lined up, with the footprint clear of
    the walls all the way."""
    start = (0.0, 0.13, 0.15)
    status, poses, events, walls = drive_manoeuvre(start)
    assert walls.collides(arc_pose_of(0.1, 0.0, 6.0, start))[0]  # the pinch is real
    assert walls.collides(arc_pose_of(0.0, -0.3, 1.0, start))[0]
    assert status == Status.SUCCESS
    assert any(e.startswith("manoeuvre:") for e in events)
    assert not walls.collides(poses).any()
    end = poses[-1]
    assert abs(end[1]) < 0.12 and abs(end[2]) < 0.4 and end[0] > 0.7


def test_a_robot_touching_a_wall_manoeuvres_out_never_deeper():
    """The padded body 5 mm into the wall cells (a robot stuck touching): the moves
    may only leave the wall, and the robot ends clear of it, back on the path."""
    start = (0.0, 0.23, 0.05)
    status, poses, events, walls = drive_manoeuvre(start)
    assert walls.collides(np.array([start]))[0]
    assert status == Status.SUCCESS, events
    footprint = fpt.from_params(PROFILE.nav.local_costmap)
    top = [Pose2D(*p).transform_points(footprint)[:, 1].max() for p in poses]
    assert max(top) <= top[0] + 1e-6  # never nearer the wall at y = 0.55 than at the start
    assert not walls.collides(poses[-1:])[0]
    assert abs(poses[-1][1]) < 0.12 and poses[-1][0] > 0.7


def arc_pose_of(v: float, w: float, t: float, start) -> np.ndarray:
    return arc_pose(v, w, [t], tuple(start))


def spin_then_settle(settled_after: float | None) -> tuple:
    """Run ``spin_90`` in open space at 10 Hz with integrated odometry; the estimate
    reports itself refined at rest from ``settled_after`` s of standing still (None:
    never). Returns the status, when the recovery ended, when the turn ended, and the
    commands given after the turn."""
    ctx = wall(3.0)
    tree, _ = recovery_subtree(RecoveryPolicy(behaviours=("spin_90",), budget=1),
                               checker=ctx.checker)
    bb = board()
    bb.local_costmap = ctx.local_costmap
    th, turned_at, still_since, after = 0.0, None, None, []
    for tick in range(200):
        now = tick * 0.1
        p = Pose2D(0.0, 0.0, th)
        settled = (settled_after is not None and still_since is not None
                   and now - still_since >= settled_after)
        bb.now, bb.odometry = now, SimpleNamespace(pose=p)
        bb.pose = PoseEstimate(p, np.eye(3) * 1e-4, now, settled)
        tree.tick_once()
        if tree.status != Status.RUNNING:
            return tree.status, now, turned_at, after
        v, w = bb.cmd_vel
        if turned_at is not None:
            after.append((v, w))
        if w == 0.0 and v == 0.0 and turned_at is None and abs(th) > 1.0:
            turned_at = now
        still_since = now if (v or w) else (still_since if still_since is not None else now)
        th += w * 0.1
    raise AssertionError("spin_90 did not end")


def test_after_a_spin_the_robot_stands_still_until_the_estimate_is_refined():
    status, ended, turned, after = spin_then_settle(settled_after=0.6)
    assert status == Status.SUCCESS
    assert turned is not None and ended >= turned + 0.5  # waited for the refinement...
    assert ended < turned + SETTLE_TIME - 0.5  # ...and went on as soon as it came
    assert all(c == (0.0, 0.0) for c in after)
    status, ended, turned, after = spin_then_settle(settled_after=None)
    assert status == Status.SUCCESS  # no refinement (no map features): on after the cap
    assert ended == pytest.approx(turned + SETTLE_TIME, abs=0.15)
    assert all(c == (0.0, 0.0) for c in after)


def test_the_manoeuvre_search_is_spread_over_ticks_with_the_robot_held_still(monkeypatch):
    """No tick runs more than SEARCH_BATCHES batches of the search (the control loop
    keeps its period), the whole search is never run in one call, and the robot is
    commanded to stand still until the manoeuvre is found."""
    import navexec.nav_stack.recovery.manoeuvre as manoeuvre
    from navexec.nav_stack.manoeuvre import ManoeuvrePlanner

    monkeypatch.setattr(manoeuvre, "SEARCH_BATCHES", 1)
    calls = []
    step = ManoeuvrePlanner.step

    def counted(self, batches=1):
        calls.append(batches)
        return step(self, batches)

    monkeypatch.setattr(ManoeuvrePlanner, "step", counted)
    monkeypatch.setattr(ManoeuvrePlanner, "solve", lambda self: pytest.fail("solve() in a tick"))
    start = (0.0, 0.13, 0.15)
    status, poses, events, walls = drive_manoeuvre(start)
    assert status == Status.SUCCESS and any(e.startswith("manoeuvre:") for e in events)
    assert len(calls) >= 2 and set(calls) == {1}
    assert np.allclose(poses[:len(calls)], poses[0])  # held still while it searched
    assert not walls.collides(poses).any()
