"""Path following for the long body: the line-following law on the path's local axis.

DWA scores arcs of constant ``(v, ω)`` held for ``sim_time`` (4 s). Near a wall the
reference robot cannot hold a correcting turn that long: its body trails 0.75 m behind
the axle, so a turn away from the wall swings the tail into it, and every arc that
would steer back toward the path collides. DWA is left with the nearly straight arcs,
and where the robot is a few degrees off, those take it closer to the wall until it is
stuck against it.

The closed-loop law of :func:`nav_stack.approach.follow_axis`, ``ω = −v·(k_e·e +
k_ψ·ψ)``, turns only until the heading is right, so its tail swings little. Here it
is applied to the path's local axis, the chord from the path point nearest the robot
to the point ``lookahead`` metres further on (which smooths the grid path's
staircase). :func:`path_rollout` drives the law in closed loop, re-taking the axis at
every step, to be checked with the footprint before it is used.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nav_stack.approach import Approach, axis_offsets, follow_axis
from nav_stack.geometry import Pose2D
from nav_stack.kinematics import arc_pose


def path_axis(path: ArrayLike, pose: Pose2D, lookahead: float = 0.5) -> Approach | None:
    """The path's local axis at ``pose`` (an :class:`Approach` standing on the path
    point nearest ``pose``, facing the point ``lookahead`` m further along; kind
    ``"path"``), or None when less than 5 cm of path is left."""
    p = np.asarray(path, dtype=float)[:, :2]
    if len(p) < 2:
        return None
    i = int(np.argmin(np.hypot(p[:, 0] - pose.x, p[:, 1] - pose.y)))
    seg = np.hypot(*np.diff(p[i:], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 0.05:
        return None
    j = i + int(np.searchsorted(s, min(lookahead, s[-1])))
    j = min(j, len(p) - 1)
    d = p[j] - p[i]
    h = math.atan2(d[1], d[0])
    return Approach(Pose2D(float(p[i, 0]), float(p[i, 1]), h), (float(p[i, 0]), float(p[i, 1])),
                    i, kind="path")


def follow_path(path: ArrayLike, pose: Pose2D, speed: float, *, lookahead: float = 0.5,
                max_turn: float = 0.5) -> tuple[float, float] | None:
    """``(v, ω)`` that keep the axle on ``path`` at ``speed``, or None at its end."""
    axis = path_axis(path, pose, lookahead)
    if axis is None:
        return None
    return follow_axis(pose, axis, speed, max_turn=max_turn)


def path_offsets(path: ArrayLike, pose: Pose2D, lookahead: float = 0.5
                 ) -> tuple[float, float] | None:
    """How far left of the path's local axis ``pose`` is (m) and its heading error
    (rad), or None at the path's end."""
    axis = path_axis(path, pose, lookahead)
    if axis is None:
        return None
    _, across, psi = axis_offsets(pose, axis)
    return across, psi


def path_rollout(path: ArrayLike, pose: Pose2D, speed: float, horizon: float, *,
                 dt: float = 0.1, lookahead: float = 0.5, max_turn: float = 0.5
                 ) -> NDArray[np.float64]:
    """The poses ``(N, 3)`` of :func:`follow_path` driven in closed loop from ``pose``
    for ``horizon`` s (each step an exact arc; fewer where the path ends)."""
    out = []
    p = pose
    for _ in range(max(1, round(horizon / dt))):  # a short horizon; each step needs the last
        cmd = follow_path(path, p, speed, lookahead=lookahead, max_turn=max_turn)
        if cmd is None:
            break
        q = arc_pose(cmd[0], cmd[1], dt, (p.x, p.y, p.theta))
        out.append(q)
        p = Pose2D(*q)
    return np.array(out).reshape(-1, 3)
