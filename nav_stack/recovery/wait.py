"""Stand still a while: a person in the way may walk off."""

from __future__ import annotations

from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext


class Wait(RecoveryAction):
    """Hold at zero for ``duration`` seconds."""

    kind = "wait"

    def __init__(self, duration: float) -> None:
        super().__init__()
        self.duration = duration
        self._t0 = 0.0

    def start(self, ctx: RecoveryContext) -> str | None:
        super().start(ctx)
        self._t0 = ctx.now
        return None

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        return ctx.now - self._t0 >= self.duration, STOP
