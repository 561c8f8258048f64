"""Turn in place to look around: the lidar sees what the costmaps missed."""

from __future__ import annotations

import math

from navexec.nav_stack.kinematics import TurnCounter
from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext
from navexec.nav_stack.recovery.room import turn_room

#: The spins a mission's policy may name, and their angles (rad).
ANGLES = {"spin_90": math.pi / 2, "spin_360": 2 * math.pi}


class Spin(RecoveryAction):
    """Turn ``angle`` (rad) in place at ``speed`` (rad/s), the way the body has room
    for (:func:`~nav_stack.recovery.room.turn_room`); given up after ``timeout`` s
    (default: twice the time it takes, plus 5 s). ``kind`` names it (``spin_90``,
    ``spin_360``: :data:`ANGLES`)."""

    moves = True

    def __init__(self, angle: float, speed: float, kind: str = "spin",
                 timeout: float | None = None) -> None:
        super().__init__()
        self.angle = angle
        self.speed = speed
        self.timeout = angle / speed * 2 + 5 if timeout is None else timeout
        self.kind = kind
        self._t0 = 0.0
        self._sign = 1.0
        self._turn = TurnCounter()

    def start(self, ctx: RecoveryContext) -> str | None:
        super().start(ctx)
        odo = ctx.odometry
        self._t0, self._sign = ctx.now, 1.0
        self._turn.reset(odo.pose.theta if odo is not None else 0.0)
        if odo is None:
            return None
        why, self._sign = turn_room(ctx.checker, ctx.local_costmap, odo.pose, self.angle)
        return why

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        elapsed = ctx.now - self._t0
        if ctx.odometry is None:
            return elapsed > 5.0, None
        turned = self._turn.update(ctx.odometry.pose.theta)
        if turned >= self.angle - 0.05 or elapsed > self.timeout:
            return True, STOP
        return False, (0.0, self._sign * self.speed)
