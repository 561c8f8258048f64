"""Recovery leaves: one tree node per recovery kind, each over its action.

Each node starts its :mod:`nav_stack.recovery` action on its first tick (a recovery
that cannot run here is skipped: SUCCESS at once, with the reason in the mission's
events), then steps it once per tick, commanding what it asks, until it is done.
Which recovery runs when is :mod:`behaviours.recovery_round_robin`'s choice; the
hold after a move is :mod:`behaviours.recovery_settle`'s.
"""

from __future__ import annotations

import logging
from typing import Any

from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour, mission_state
from navexec.nav_stack.recovery import (
    STOP,
    BackUp,
    ClearCostmaps,
    ClosestReachable,
    ManoeuvreOut,
    RecoveryAction,
    RecoveryContext,
    RecoveryParams,
    Spin,
    Wait,
)
from navexec.nav_stack.recovery.spin import ANGLES as SPIN_ANGLES

log = logging.getLogger(__name__)


class RecoveryNode(NavBehaviour):
    """Run one :class:`~nav_stack.recovery.action.RecoveryAction` to its end.

    The context it hands the action holds the keys the subclass reads (the others
    are None) and the modules given here. ``moved`` says, once it has succeeded,
    whether the robot moved (a recovery that moves and was not skipped).

    Blackboard Variables: reads ``now``; writes ``cmd_vel`` (each kind's node adds
    the keys its action needs).
    """

    READS = ("now",)
    WRITES = ("cmd_vel",)

    def __init__(self, action: RecoveryAction, planner: Any = None, dwa: Any = None,
                 checker: Any = None, name: str | None = None) -> None:
        super().__init__(name or action.kind)
        self.action = action
        self.planner = planner
        self.dwa = dwa
        self.checker = checker  # a nav_stack.footprint_check.FootprintChecker, or None
        self.moved = False
        self._started = False

    @property
    def kind(self) -> str:
        return self.action.kind

    def initialise(self) -> None:
        self._started = False
        self.moved = False

    def _read(self, key: str) -> Any:
        return self.get(key) if key in self.READS else None

    def _context(self) -> RecoveryContext:
        est, goal = self._read("pose"), self._read("current_goal")
        return RecoveryContext(
            now=self.get("now", 0.0), odometry=self._read("odometry"),
            pose=est.pose if est is not None else None,
            goal=goal.pose if goal is not None else None,
            local_costmap=self._read("local_costmap"),
            global_costmap=self._read("global_costmap"),
            planner=self.planner, dwa=self.dwa, checker=self.checker,
        )

    def update(self) -> Status:
        ctx = self._context()
        if not self._started:
            self._started = True
            why = self.action.start(ctx)
            self._publish(ctx.now)
            if why is not None:  # the long robot cannot do this move here: skip it
                self._skipped(ctx.now, why)
                self.set("cmd_vel", STOP)
                return Status.SUCCESS
        done, cmd = self.action.step(ctx)
        self._publish(ctx.now)
        if cmd is not None:
            self.set("cmd_vel", cmd)
        if not done:
            return Status.RUNNING
        self.set("cmd_vel", STOP)
        if self.action.skipped is not None:
            self._skipped(ctx.now, self.action.skipped)
        else:
            self.moved = self.action.moves
        return Status.SUCCESS

    def _publish(self, now: float) -> None:
        """Put what the action has to show on the blackboard: its notes as events."""
        notes = self.action.take_notes()
        if notes:
            mission_state(self).events.extend((now, n) for n in notes)

    def _skipped(self, now: float, why: str) -> None:
        """Record that this recovery could not run here, and why."""
        mission_state(self).events.append((now, f"recovery {self.kind} skipped: {why}"))
        log.warning("recovery %s skipped: %s", self.kind, why)


class ClearCostmapRecovery(RecoveryNode):
    """Clear both costmaps outside ``radius`` round the robot
    (:class:`~nav_stack.recovery.clear.ClearCostmaps`).

    Blackboard Variables: reads ``now``, ``odometry`` (the local costmap is cleared
    round it), ``pose`` (the global one round it); writes ``cmd_vel``.
    """

    READS = ("now", "odometry", "pose")
    WRITES = ("cmd_vel",)

    def __init__(self, local: Any, global_: Any, radius: float) -> None:
        super().__init__(ClearCostmaps(local, global_, radius))


class WaitRecovery(RecoveryNode):
    """Stand still for ``duration`` seconds (:class:`~nav_stack.recovery.wait.Wait`).

    Blackboard Variables: reads ``now``; writes ``cmd_vel``.
    """

    READS = ("now",)
    WRITES = ("cmd_vel",)

    def __init__(self, duration: float) -> None:
        super().__init__(Wait(duration))


class SpinRecovery(RecoveryNode):
    """Turn in place by ``kind`` (``spin_90`` or ``spin_360``) at ``speed``, the way
    the body has room for; skipped without room (:class:`~nav_stack.recovery.spin.Spin`).

    Blackboard Variables: reads ``now``, ``odometry``, ``local_costmap``; writes
    ``cmd_vel``, ``mission`` (a skip's event).
    """

    READS = ("now", "odometry", "local_costmap")
    WRITES = ("cmd_vel", "mission")

    def __init__(self, kind: str, speed: float, checker: Any = None) -> None:
        super().__init__(Spin(SPIN_ANGLES[kind], speed, kind), checker=checker)


class BackUpRecovery(RecoveryNode):
    """Reverse ``distance`` at ``speed``; skipped without room behind
    (:class:`~nav_stack.recovery.back_up.BackUp`).

    Blackboard Variables: reads ``now``, ``odometry``, ``local_costmap``; writes
    ``cmd_vel``, ``mission`` (a skip's event).
    """

    READS = ("now", "odometry", "local_costmap")
    WRITES = ("cmd_vel", "mission")

    def __init__(self, distance: float, speed: float, checker: Any = None) -> None:
        super().__init__(BackUp(distance, speed), checker=checker)


class ManoeuvreRecovery(RecoveryNode):
    """Search a manoeuvre out of a pinch onto a fresh global path, then drive it
    (:class:`~nav_stack.recovery.manoeuvre.ManoeuvreOut`); skipped when there is none.

    Blackboard Variables: reads ``now``, ``odometry``, ``pose``, ``current_goal``,
    ``local_costmap``, ``global_costmap``; writes ``cmd_vel``, ``mission`` (the
    manoeuvre found, or why none), ``path`` (the manoeuvre's poses in ``map``, for
    display).
    """

    READS = ("now", "odometry", "pose", "current_goal", "local_costmap", "global_costmap")
    WRITES = ("cmd_vel", "mission", "path")

    def __init__(self, planner: Any = None, checker: Any = None,
                 params: RecoveryParams | None = None) -> None:
        super().__init__(ManoeuvreOut(params), planner=planner, checker=checker)
        self._shown = None

    def _publish(self, now: float) -> None:
        super()._publish(now)
        if self.action.path is not None and self.action.path is not self._shown:
            self._shown = self.action.path
            self.set("path", self.action.path)


class ClosestReachableRecovery(RecoveryNode):
    """Drive to the reachable point closest to the goal and look around there
    (:class:`~nav_stack.recovery.closest.ClosestReachable`).

    Blackboard Variables: reads ``now``, ``odometry``, ``pose``, ``current_goal``,
    ``local_costmap``, ``global_costmap``; writes ``cmd_vel``, ``mission`` (the point
    chosen, or a skip's event), ``dwa`` (each DWA cycle, for display).
    """

    READS = ("now", "odometry", "pose", "current_goal", "local_costmap", "global_costmap")
    WRITES = ("cmd_vel", "mission", "dwa")

    def __init__(self, spin_speed: float, planner: Any = None, dwa: Any = None,
                 checker: Any = None, params: RecoveryParams | None = None) -> None:
        super().__init__(ClosestReachable(spin_speed, params), planner=planner, dwa=dwa,
                         checker=checker)
        self._shown = None

    def _publish(self, now: float) -> None:
        super()._publish(now)
        res = self.action.dwa_result
        if res is not None and res is not self._shown:
            self._shown = res
            self.set("dwa", res)


def recovery_node(kind: str, policy: Any, local: Any = None, global_: Any = None,
                  planner: Any = None, checker: Any = None, dwa: Any = None,
                  name: str | None = None, options: Any = None,
                  params: RecoveryParams | None = None) -> RecoveryNode:
    """The node for recovery ``kind`` with the parameters of ``policy`` (an
    :class:`executive.mission.RecoveryPolicy`; ``options`` override them for this
    entry) and the robot's thresholds ``params`` over the layered costmaps and
    modules, named ``name`` (default: the kind)."""
    opts = dict(options or {})

    def value(key: str) -> Any:
        return opts.get(key, getattr(policy, key))

    if kind == "clear_costmap":
        node: RecoveryNode = ClearCostmapRecovery(local, global_, value("clear_radius"))
    elif kind == "wait":
        node = WaitRecovery(value("wait_time"))
    elif kind in SPIN_ANGLES:
        node = SpinRecovery(kind, value("spin_speed"), checker)
    elif kind == "back_up":
        node = BackUpRecovery(value("backup_distance"), value("backup_speed"), checker)
    elif kind == "manoeuvre":
        node = ManoeuvreRecovery(planner, checker, params)
    elif kind == "closest_reachable":
        node = ClosestReachableRecovery(value("spin_speed"), planner, dwa, checker, params)
    else:
        raise ValueError(f"unknown recovery {kind!r}")
    if name is not None and name != kind:
        node.name = name
    return node
