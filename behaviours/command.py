"""The last stage of a tick: the collision monitor, then the command to the PLC.

:class:`CollisionMonitor` passes the wanted velocity through the collision monitor's
rules (:mod:`nav_stack.collision_monitor`, like Nav2's: stop, slow down, time to
collision, on the raw scan points in ``base_link`` after the self-filter, moved to
where the robot is now: see :class:`~behaviours.gather.ScanToBlackboard`); it only
ever lowers a command. :class:`SendCommand` is the only behaviour that commands the
robot.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.nav_stack.collision_monitor import CollisionRules

log = logging.getLogger(__name__)


class CollisionMonitor(NavBehaviour):
    """Clamp ``cmd_vel`` to ``cmd_out`` by the stop, slow-down and approach rules of
    :class:`nav_stack.collision_monitor.CollisionRules` on the newest scan points;
    with a ``watch`` (:class:`nav_stack.unmapped.UnmappedWatch`), the points the map
    does not have may walk toward the robot (``people_speed``).

    Blackboard Variables: reads ``cmd_vel``, ``scan_base``, ``safety``, ``pose`` (which
    points the map has), ``now`` (how long a stop holds); writes ``cmd_out``,
    ``mission``.
    """

    READS = ("cmd_vel", "scan_base", "safety", "pose", "now")
    WRITES = ("cmd_out", "mission")

    def __init__(self, footprint, params: Mapping[str, Any] | None = None,
                 watch: Any = None, name: str = "CollisionMonitor", **limits: float) -> None:
        super().__init__(name)
        # params: the profile's navexec.collision_monitor (CollisionRules' keywords);
        # limits: the robot's braking (m/s²) and latency (s)
        self.rules = CollisionRules(footprint, **dict(params or {}), **limits)
        self.watch = watch
        self.last_action = "none"
        self._warned = False  # logged the stop for want of scan points it still holds

    def clamp(
        self, cmd: tuple[float, float], pts: np.ndarray | None, movable: Any = None,
        now: float | None = None,
    ) -> tuple[tuple[float, float], str]:
        """The command allowed by the points, and which rule acted."""
        return self.rules.clamp(cmd, pts, movable, now)

    def _movable(self, pts: np.ndarray | None) -> np.ndarray | None:
        """Which scan points the map does not have (None: not known)."""
        est = self.get("pose") if self.watch is not None else None
        if est is None or pts is None:
            return None
        p = np.asarray(pts, float).reshape(-1, 2)
        return self.watch.unmapped(est.pose.transform_points(p))

    #: The key of the command to clamp: the wanted one.
    SOURCE = "cmd_vel"

    def update(self) -> Status:
        cmd = self.get(self.SOURCE) or (0.0, 0.0)
        safety = self.get("safety")
        if safety is not None and safety.stopped:
            cmd = (0.0, 0.0)
        pts = self.get("scan_base")
        out, action = self.clamp(cmd, pts, self._movable(pts), self.get("now"))
        # No scan points (or an invalid command): say so once while it holds a motion.
        stopping, moving = action.endswith(": stopping"), bool(cmd[0] or cmd[1])
        if stopping and moving and not self._warned:
            log.warning("%s: %s", self.name, action)
        self._warned = stopping and (self._warned or moving)
        self.last_action = action
        self.set("cmd_out", (float(out[0]), float(out[1])))
        self.feedback_message = action
        return Status.SUCCESS


class RefreshMonitor(CollisionMonitor):
    """:class:`CollisionMonitor` on the command the last tick sent, ``cmd_out``, for the
    tree's Refresh: resent at the start of a tick, it may only be lowered by the new
    scan, never raised back toward the wanted ``cmd_vel``. The two monitors keep
    their stops apart (each its own ``stop_hold``), so from ``cmd_vel`` the refresh
    would send, until the tick's own command replaces it, a motion the last tick's
    monitor had stopped or is holding: a pulse of a few tens of milliseconds on the
    wall clock each tick (lockstep simulation, sending both at one instant, hides it).

    Blackboard Variables: reads ``cmd_out``, ``scan_base``, ``safety``, ``pose``,
    ``now``; writes ``cmd_out``, ``mission``.
    """

    READS = ("cmd_out", "scan_base", "safety", "pose", "now")
    SOURCE = "cmd_out"

    def __init__(self, footprint, params: Mapping[str, Any] | None = None,
                 watch: Any = None, name: str = "RefreshMonitor", **limits: float) -> None:
        super().__init__(footprint, params, watch, name, **limits)


class SendCommand(NavBehaviour):
    """Send ``cmd_out`` to the PLC link every tick (which keeps its deadline fresh).

    Blackboard Variables: reads ``cmd_out``.
    """

    READS = ("cmd_out",)

    def __init__(self, robot, name: str = "SendCommand") -> None:
        super().__init__(name)
        self.robot = robot

    def update(self) -> Status:
        v, w = self.get("cmd_out") or (0.0, 0.0)
        self.robot.link.command(v, w)
        return Status.SUCCESS

