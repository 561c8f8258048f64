"""Settle after a move: stand still until the localiser has refined its estimate.

A spin or a back-up spreads AMCL's particles by centimetres, and the next move is
often past the corner that stopped the robot: it needs the pose, not the spread.
After a recovery that moved the robot it holds at zero until the estimate reports
itself refined against the map at rest, or ``settle_time`` (the profile's
``navexec.recovery``) has passed: without map features the estimate never settles.
"""

from __future__ import annotations

#: The longest hold after a move (s), without a profile (RecoveryParams.settle_time).
SETTLE_TIME = 2.0


class Settle:
    """The hold after one move: :meth:`start` when the move ends, then :meth:`done`
    each cycle."""

    def __init__(self, limit: float = SETTLE_TIME) -> None:
        self.limit = limit
        self.until = 0.0

    def start(self, now: float) -> None:
        self.until = now + self.limit

    def done(self, now: float, settled: bool) -> bool:
        """Whether the robot may go on: the estimate is refined, or the time is up."""
        return now >= self.until or settled
