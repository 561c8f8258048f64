"""Build the behaviour tree of a mission.

Every tick runs, in order::

    Root (sequence)
    ├── Gather                 hardware → blackboard
    ├── Refresh (sequence)     last tick's command, checked on this tick's scan, to the PLC
    │   ├── RefreshMonitor
    │   └── RefreshCommand
    ├── UpdateLocalisation     AMCL
    ├── UpdateCostmaps         local (odom) and global (map)
    └── Run (parallel)
        ├── Watch (sequence)
        │   ├── RelocaliseFromCode  an unsure localisation re-anchored on a code in view
        │   ├── LostTimeout    FAILURE (the mission ends) when lost past lost_timeout
        │   └── Safety (selector)
        │       ├── SafeStop   RUNNING while a guard trips: hold at zero
        │       └── Mission    the mission's steps (sequence with memory)
        └── Output (sequence)
            ├── CollisionMonitor
            └── SendCommand

The mission's steps keep their progress on the blackboard, so after a safe stop
interrupts them they resume where they were. Each navigation leg is::

    NavigateLeg (retry: the recovery budget + 1 tries)
    └── NavigateOrRecover (selector)
        ├── Navigate (parallel)        as Nav2's navigate-with-replanning
        │   ├── ComputePath            the planner server, at planner_frequency
        │   └── FollowPath             the controller, every tick
        └── RecoverThenRetry (sequence)
            ├── RecoveryRoundRobin     the mission's recoveries, the next one each time
            ├── SettleAfterMove
            └── Retry

A leg's plan, passage drive and timers survive a safe stop (:mod:`behaviours.leg`);
a recovery or a new leg starts them afresh.

``Refresh`` sends the command the last tick decided (``cmd_out``), passed through the
collision monitor on the scan just gathered (which may only lower it), before this
tick's slow work: the PLC link then gets a command a few milliseconds after every
deadline of the fixed-rate loop, however long the rest of the tick takes, and its 250
ms deadline still stops the wheels when the control thread hangs. It changes nothing
the wheels do (the PLC keeps the last command until a new one comes); without it a
tick of 30 ms more than the one before left a gap of more than 230 ms between
commands, and the link zeroed one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.common import ParallelPolicy

from navexec.behaviours.base import StepTimer
from navexec.behaviours.blackboard import MissionState
from navexec.behaviours.command import CollisionMonitor, RefreshMonitor, SendCommand
from navexec.behaviours.costmaps import UpdateCostmaps
from navexec.behaviours.gather import gather
from navexec.behaviours.goals import CompleteLeg, FetchGoal, RepeatUntilTourDone, SetGoal
from navexec.behaviours.leg import RetryLeg
from navexec.behaviours.localise import LocaliseFromQR, RelocaliseFromCode, UpdateLocalisation
from navexec.behaviours.navigate import navigate
from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.behaviours.recovery_settle import SettleAfterMove
from navexec.behaviours.watch import GuardLimits, LostTimeout, SafeStop
from navexec.executive.mission import Mission, Step, check_use
from navexec.executive.recoveries import effective_policy
from navexec.nav_stack.controller.lineup import LineUpParams
from navexec.nav_stack.localisation import scan_time_offset
from navexec.nav_stack.recovery.params import RecoveryParams
from navexec.nav_stack.route import RouteKeeper
from navexec.nav_stack.unmapped import WaitParams


@dataclass
class Stack:
    """The navigation modules the behaviours delegate to."""

    robot: object
    localiser: object
    local_costmap: object
    global_costmap: object
    planner: object
    dwa: object
    profile: object
    detect_latency: float | None = None  # modelled QR decode latency (lockstep sim)
    operator_hold: Any = None  # () -> why the operator pauses the robot, or None


class _Hold(py_trees.behaviour.Behaviour):
    """Wait ``duration`` seconds of the mission clock (a ``wait`` step); a safe stop on
    the way does not start the wait again."""

    def __init__(self, clock, duration: float) -> None:
        super().__init__(f"Wait({duration:g} s)")
        self.clock = clock
        self.duration = duration
        self._timer = StepTimer()
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key("mission", access=py_trees.common.Access.READ)

    def update(self):
        m = self.bb.get("mission") if self.bb.exists("mission") else MissionState()
        done = self._timer.elapsed(m, self.clock.now()) >= self.duration
        return py_trees.common.Status.SUCCESS if done else py_trees.common.Status.RUNNING

    def terminate(self, new_status) -> None:
        if new_status != py_trees.common.Status.INVALID:
            self._timer.finish()


def _static_map(global_costmap: object) -> object:
    """The global costmap's map alone (its static layer), or None."""
    layered = getattr(global_costmap, "layered", global_costmap)
    static = getattr(layered, "static_costmap", None)
    return static() if static is not None else None


def navigate_leg(stack: Stack, mission: Mission, timeout: float) -> py_trees.behaviour.Behaviour:
    """Navigate to the current goal, with the mission's recoveries in between tries."""
    p = stack.profile
    mb, tuning = p.nav.move_base, p.navexec
    policy, _ = effective_policy(mission.recovery, mb)
    nav = navigate(
        stack.planner, stack.dwa, stack.localiser,
        planner_frequency=mb.planner_frequency,
        planner_patience=mb.planner_patience,
        max_planning_retries=mb.max_planning_retries,
        controller_patience=mb.controller_patience,
        progress_distance=mb.oscillation_distance,
        progress_time=mb.oscillation_timeout,
        timeout=timeout,
        settle_timeout=tuning.goal.settle_timeout,
        line_up_footprint=getattr(stack.planner, "footprint", None),
        line_up=LineUpParams.from_section(tuning.line_up),
        line_up_resolution=getattr(stack.global_costmap, "resolution", None),
        route=RouteKeeper.from_section(tuning.route),
        static_map=_static_map(stack.global_costmap),
        body=p.footprint,
        people=WaitParams.from_section(tuning.people),
    )
    checker = None
    if stack.local_costmap is not None:
        from navexec.nav_stack import footprint as fpt
        from navexec.nav_stack.footprint_check import FootprintChecker

        checker = FootprintChecker(fpt.from_params(p.nav.local_costmap),
                                   stack.local_costmap.costmap.resolution)
    thresholds = RecoveryParams.from_section(tuning.recovery)
    recoveries = RecoveryRoundRobin(policy, stack.local_costmap, stack.global_costmap,
                                    stack.planner, checker, dwa=stack.dwa, params=thresholds)
    recover = py_trees.composites.Sequence("RecoverThenRetry", memory=True, children=[
        recoveries, SettleAfterMove(recoveries, settle_time=thresholds.settle_time),
        py_trees.behaviours.Failure("Retry"),
    ])
    tries = py_trees.composites.Selector("NavigateOrRecover", memory=True,
                                         children=[nav, recover])
    return RetryLeg("NavigateLeg", tries, policy.budget + 1)


def build_step(step: Step, stack: Stack, mission: Mission) -> py_trees.behaviour.Behaviour:
    """The subtree of one mission step."""
    o = step.options
    loc = stack.localiser
    if step.kind == "localise_qr":
        return LocaliseFromQR(loc, timeout=o["timeout"], search=o["search"])
    if step.kind == "qr_tour":
        first = FetchGoal(loc, source=o["first_goal"], timeout=o["fetch_timeout"],
                          search_distance=mission.recovery.code_search_distance,
                          name="FetchFirstGoal")
        first_leg = py_trees.composites.Sequence("FirstLeg", memory=True, children=[
            first, navigate_leg(stack, mission, o["leg_timeout"]),
            CompleteLeg(o["until"], o["legs"], o["return_tolerance"]),
        ])
        leg = py_trees.composites.Sequence("Leg", memory=True, children=[
            FetchGoal(loc, source="floor", timeout=o["fetch_timeout"],
                      search_distance=mission.recovery.code_search_distance),
            navigate_leg(stack, mission, o["leg_timeout"]),
            CompleteLeg(o["until"], o["legs"], o["return_tolerance"]),
        ])
        return py_trees.composites.Sequence("QrTour", memory=True, children=[
            _Once(first_leg), RepeatUntilTourDone(leg, o["until"]),
        ])
    if step.kind == "goto":
        return py_trees.composites.Sequence("Goto", memory=True, children=[
            SetGoal(loc, tuple(o["pose"]), o["frame"]),
            navigate_leg(stack, mission, o["timeout"]),
            CompleteLeg(None),
        ])
    if step.kind == "waypoints":
        children = []
        for i, pose in enumerate(o["poses"]):
            children.append(py_trees.composites.Sequence(f"Waypoint{i}", memory=True, children=[
                SetGoal(loc, tuple(pose), o["frame"], source="waypoint"),
                navigate_leg(stack, mission, o["timeout_per_goal"]),
                CompleteLeg(None),
            ]))
        return py_trees.composites.Sequence("Waypoints", memory=True, children=children)
    if step.kind == "repeat":
        body = py_trees.composites.Sequence("RepeatBody", memory=True, children=[
            build_step(s, stack, mission) for s in step.steps
        ])
        return py_trees.decorators.Repeat(f"Repeat×{o['times']}", body, int(o["times"]))
    if step.kind == "wait":
        return _Hold(stack.robot.clock, float(o["duration"]))
    raise ValueError(f"unknown step kind {step.kind!r}")


class _Once(py_trees.decorators.Decorator):
    """Run the child to success once; afterwards succeed at once (after a safe stop
    restarts the mission sequence, a finished first leg stays finished)."""

    def __init__(self, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name=f"Once({child.name})", child=child)
        self.done = False

    def tick(self):
        if self.done:
            self.status = py_trees.common.Status.SUCCESS
            yield self
            return
        yield from super().tick()

    def update(self):
        if self.decorated.status == py_trees.common.Status.SUCCESS:
            self.done = True
        return self.decorated.status


def monitor_limits(profile: Any) -> dict[str, float]:
    """The robot's braking for the collision monitor: the body's deceleration, the
    least of DWAPlannerROS.acc_lim_x and acc_lim_th at the body's farthest point
    (m/s²), the latency before it begins, one control period (s), and how late the
    scan median over ``lidar.median_scans`` scans shows a walking person, half their
    span (s)."""
    from navexec.nav_stack.footprint import circumscribed_radius

    dwa = profile.nav.dwa
    reach = circumscribed_radius(profile.footprint)
    lidar = profile.lidar
    return {"braking": float(min(dwa.acc_lim_x, dwa.acc_lim_th * reach)),
            "latency": 1.0 / float(dwa.controller_frequency),
            "sighting_lag": 0.5 * (int(lidar.median_scans) - 1) / float(lidar.scan_hz)}


def _monitor_inputs(stack: Stack) -> tuple[Any, dict[str, float]]:
    """What the collision monitor needs to tell people from the building (a watch on
    the map, or None) and the robot's braking (:func:`monitor_limits`)."""
    from navexec.nav_stack.unmapped import UnmappedWatch

    p = stack.profile
    limits = monitor_limits(p)
    static = _static_map(stack.global_costmap)
    if static is None:
        return None, limits
    people = p.navexec.people
    return UnmappedWatch(static, p.footprint, near=people["near"],
                         map_tolerance=people["map_tolerance"],
                         min_points=people["min_points"]), limits


def build_tree(mission: Mission, stack: Stack) -> py_trees.behaviour.Behaviour:
    """The whole tree for ``mission`` over the modules in ``stack``; a mission the map
    or the robot cannot do (:func:`~executive.mission.check_use`) raises MissionError."""
    check_use(mission, getattr(stack.localiser, "grid", None), stack.profile)
    robot = stack.robot
    tuning = stack.profile.navexec
    steps = [_Once(build_step(s, stack, mission)) for s in mission.steps]
    mission_seq = py_trees.composites.Sequence("Mission", memory=True, children=steps)
    guards = GuardLimits(**tuning.guards)
    safety = py_trees.composites.Selector("Safety", memory=False, children=[
        SafeStop(guards, hold=stack.operator_hold), mission_seq,
    ])
    watch_all = py_trees.composites.Sequence("Watch", memory=False, children=[
        RelocaliseFromCode(stack.localiser), LostTimeout(guards), safety,
    ])
    watch, limits = _monitor_inputs(stack)
    output = py_trees.composites.Sequence("Output", memory=False, children=[
        CollisionMonitor(stack.profile.footprint, tuning.collision_monitor, watch, **limits),
        SendCommand(robot),
    ])
    run = py_trees.composites.Parallel(
        "Run", policy=ParallelPolicy.SuccessOnSelected([watch_all], synchronise=False),
        children=[watch_all, output],
    )
    refresh = py_trees.composites.Sequence("Refresh", memory=False, children=[
        RefreshMonitor(stack.profile.footprint, tuning.collision_monitor, watch, **limits),
        SendCommand(robot, name="RefreshCommand"),
    ])
    return py_trees.composites.Sequence("Root", memory=False, children=[
        gather(robot, scan_time_offset(stack.profile), stack.detect_latency,
               stack.profile.lidar.range_noise, stack.profile.lidar.median_scans),
        refresh,
        UpdateLocalisation(stack.localiser),
        UpdateCostmaps(stack.local_costmap, stack.global_costmap, stack.localiser,
                       robot.lidar_mount),
        run,
    ])


def describe(tree: py_trees.behaviour.Behaviour) -> str:
    """The tree as text (``navexec tree``)."""
    return py_trees.display.unicode_tree(tree)


def describe_mission(mission: Mission, profile=None) -> py_trees.behaviour.Behaviour:
    """The tree a mission builds, with placeholders for the hardware and modules
    (for ``navexec tree``: the structure does not depend on them)."""
    from types import SimpleNamespace

    from navexec import missions
    from navexec.nav_stack.config import load_config
    from navexec.nav_stack.geometry import Pose2D

    profile = profile or load_config([mission.robot or missions.path("robots", "reference.yaml"),
                                      *mission.params])
    robot = SimpleNamespace(lidar_mount=Pose2D(), clock=None, link=None)
    stack = Stack(robot, None, None, None, None, None, profile)
    return build_tree(mission, stack)
