"""Settle after a recovery that moved: hold still until the estimate is refined.

A spin or a back-up spreads AMCL's particles by centimetres, and the next move near
a corner needs the pose, not the spread (:mod:`nav_stack.recovery.settle`).
"""

from __future__ import annotations

from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.nav_stack.recovery import SETTLE_TIME, STOP, Settle


class SettleAfterMove(NavBehaviour):
    """After ``after`` (the round robin before it in a sequence) ran a recovery that
    moved the robot, command zero until the estimate reports itself refined at rest,
    or ``settle_time`` s have passed (default
    :data:`~nav_stack.recovery.settle.SETTLE_TIME`); otherwise SUCCESS
    at once.

    Blackboard Variables: reads ``now``, ``pose`` (its ``settled`` flag); writes
    ``cmd_vel``.
    """

    READS = ("now", "pose")
    WRITES = ("cmd_vel",)

    def __init__(self, after: RecoveryRoundRobin, name: str = "SettleAfterMove",
                 settle_time: float = SETTLE_TIME) -> None:
        super().__init__(name)
        self.after = after
        self.settle = Settle(settle_time)
        self._holding = False

    def initialise(self) -> None:
        self._holding = False

    def update(self) -> Status:
        if not self._holding:
            if not self.after.moved:
                return Status.SUCCESS
            self._holding = True
            self.settle.start(self.get("now", 0.0))
        self.set("cmd_vel", STOP)
        est = self.get("pose")
        if not self.settle.done(self.get("now", 0.0), getattr(est, "settled", True)):
            return Status.RUNNING
        return Status.SUCCESS
