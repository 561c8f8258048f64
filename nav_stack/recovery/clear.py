"""Clear the costmaps away from the robot: an obstacle that has gone may still be
remembered (move_base's ``clear_costmap_recovery``)."""

from __future__ import annotations

from typing import Any

from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext


class ClearCostmaps(RecoveryAction):
    """Forget the obstacles outside a square of side ``radius`` (m) round the robot,
    in the local costmap (round the odometry pose) and in the global one (round the
    estimate); ``local`` and ``global_`` are the layered costmaps
    (:meth:`~nav_stack.costmap.layered.LayeredCostmap.clear_outside`)."""

    kind = "clear_costmap"

    def __init__(self, local: Any, global_: Any, radius: float) -> None:
        super().__init__()
        self.local = local
        self.global_ = global_
        self.radius = radius

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        if ctx.odometry is not None:
            pose = ctx.odometry.pose
            self.local.clear_outside(self.radius, (pose.x, pose.y))
        if ctx.pose is not None:
            self.global_.clear_outside(self.radius, (ctx.pose.x, ctx.pose.y))
        return True, STOP
