"""The recoveries' own thresholds: the profile's ``navigation.navexec.recovery``.

Meanings and units are :data:`nav_stack.config.tuning.RECOVERY`'s; the defaults here
are the same (``tests/test_tuning.py`` holds them equal), so an action can be made
without a profile.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class RecoveryParams:
    """Thresholds of the recovery actions (s, m, or a cost 0-252)."""

    settle_time: float = 2.0  # s: longest hold after a move for the estimate
    closest_near_enough: float = 0.3  # m: nearer than this, only look round
    closest_progress: float = 0.2  # m nearer resets the stuck timer
    closest_stuck_after: float = 20.0  # s without progress: stop driving
    closest_drive_timeout: float = 90.0  # s: longest drive to the point
    closest_look_timeout: float = 40.0  # s: longest look round there
    closest_comfortable_cost: int = 128  # costliest cell counted as room for the body
    manoeuvre_escape_margin: float = 0.05  # m beyond the touched cells a move may go
    manoeuvre_blocked_patience: float = 5.0  # s waiting for a move's way to clear
    manoeuvre_max_nodes: int = 12000  # poses the search may expand

    @classmethod
    def from_section(cls, section: Any) -> RecoveryParams:
        """From the profile's ``navexec.recovery`` section (a mapping)."""
        return cls(**{k: section[k] for k in cls.__dataclass_fields__})
