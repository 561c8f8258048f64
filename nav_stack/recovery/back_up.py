"""Back up a short way: out of a corner the robot drove into nose first."""

from __future__ import annotations

from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext
from navexec.nav_stack.recovery.room import backup_room


class BackUp(RecoveryAction):
    """Reverse ``distance`` (m) straight back at ``speed`` (m/s), when the body has
    room behind (:func:`~nav_stack.recovery.room.backup_room`); given up after twice
    the time it takes, plus 3 s."""

    kind = "back_up"
    moves = True

    def __init__(self, distance: float, speed: float) -> None:
        super().__init__()
        self.distance = distance
        self.speed = speed
        self._t0 = 0.0
        self._start: Pose2D | None = None

    def start(self, ctx: RecoveryContext) -> str | None:
        super().start(ctx)
        odo = ctx.odometry
        self._t0 = ctx.now
        self._start = odo.pose if odo is not None else None
        if odo is None:
            return None
        return backup_room(ctx.checker, ctx.local_costmap, odo.pose, self.distance)

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        elapsed = ctx.now - self._t0
        odo = ctx.odometry
        if odo is None:
            return elapsed > 5.0, None
        moved = odo.pose.distance_to(self._start) if self._start is not None else 0.0
        if moved >= self.distance or elapsed > self.distance / self.speed * 2 + 3:
            return True, STOP
        return False, (-self.speed, 0.0)
