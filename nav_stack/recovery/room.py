"""Room for a blind move: whether the long body can turn or back up here.

Recoveries do not look where they go, and the robot's tail sweeps a large area
(base_link is near the front edge). Each move is checked with the footprint on the
newest local costmap before it starts. The pose it starts from is not checked: a
robot touching a wall (the reason it is stuck) may still back or turn away from it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from navexec.nav_stack.geometry import Pose2D

NO_ROOM_TO_TURN = "no room to turn in place"
NO_ROOM_BEHIND = "no room behind the robot"


def turn_room(checker: Any, costmap: Any, pose: Pose2D, angle: float) -> tuple[str | None, float]:
    """Whether a turn in place through ``angle`` (rad) is free, counter-clockwise
    first, then clockwise: ``(None, sign)`` with the free way's sign (+1 CCW, -1 CW),
    or ``(reason, 1.0)``. Without a checker every turn is allowed (CCW)."""
    if checker is None:
        return None, 1.0
    x, y, th = pose
    checker.prepare(costmap)
    steps = np.arange(0.05, angle + 0.05, 0.05)
    for sign in (1.0, -1.0):
        poses = np.column_stack([np.full_like(steps, x), np.full_like(steps, y),
                                 th + sign * steps])
        if not checker.collides(poses).any():
            return None, sign
    return NO_ROOM_TO_TURN, 1.0


def backup_room(checker: Any, costmap: Any, pose: Pose2D, distance: float) -> str | None:
    """Why the robot cannot reverse ``distance`` (m) straight back from ``pose``
    (None: it can, or there is no checker)."""
    if checker is None:
        return None
    x, y, th = pose
    checker.prepare(costmap)
    d = np.arange(0.02, distance + 0.02, 0.02)
    poses = np.column_stack([x - d * math.cos(th), y - d * math.sin(th), np.full_like(d, th)])
    if checker.collides(poses).any():
        return NO_ROOM_BEHIND
    return None
