"""Closest reachable point: when the goal cannot be reached, get as near as the
map allows and look around there (``mission.md``, limitation 2).

The point is the free cell of the robot's own connected region of the global
costmap nearest the goal (preferring cells with room for the body, away from the
walls); the robot plans there, drives with DWA, then turns 360° in place.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from navexec.nav_stack.controller.follow import dwa_step
from navexec.nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext
from navexec.nav_stack.recovery.params import RecoveryParams
from navexec.nav_stack.recovery.spin import Spin


def closest_reachable(costmap: Any, here: Pose2D, goal: Pose2D,
                      params: RecoveryParams | None = None) -> tuple[Pose2D, float] | None:
    """The reachable point nearest ``goal`` from ``here`` on ``costmap`` (``map``),
    preferring cells no costlier than ``closest_comfortable_cost`` (room for the body,
    not against a wall), facing the goal, and its distance from the goal; None when
    ``here`` is off the map or in an obstacle, or the point is within
    ``closest_near_enough`` of ``here`` (it is as close as it gets)."""
    p = params or RecoveryParams()
    data = costmap.data
    col, row = (int(v) for v in costmap.world_to_cell([here.x, here.y]).reshape(-1)[:2])
    if not (0 <= row < data.shape[0] and 0 <= col < data.shape[1]):
        return None
    labels, _ = ndimage.label(data < INSCRIBED_INFLATED_OBSTACLE)
    mine = labels == labels[row, col]
    if labels[row, col] == 0:
        return None
    comfy = mine & (data <= p.closest_comfortable_cost)
    rows, cols = np.nonzero(comfy if comfy.any() else mine)
    xy = costmap.cell_to_world(np.stack([cols, rows], axis=1))
    g = np.array([goal.x, goal.y])
    k = int(np.argmin(np.hypot(*(xy - g).T)))
    if np.hypot(*(xy[k] - [here.x, here.y])) < p.closest_near_enough:
        return None
    target = Pose2D(float(xy[k, 0]), float(xy[k, 1]),
                    math.atan2(g[1] - xy[k, 1], g[0] - xy[k, 0]))
    return target, float(np.hypot(*(xy[k] - g)))


class ClosestReachable(RecoveryAction):
    """Drive to the :func:`closest_reachable` point with DWA (given up after
    ``closest_stuck_after`` s without ``closest_progress`` m of progress, or after
    ``closest_drive_timeout``), then turn 360° at ``spin_speed`` where there is room;
    without a point (or a plan there) only the turn. ``params``: :class:`RecoveryParams`."""

    kind = "closest_reachable"
    moves = True

    def __init__(self, spin_speed: float, params: RecoveryParams | None = None) -> None:
        super().__init__()
        self.spin_speed = spin_speed
        self.params = p = params or RecoveryParams()
        self._phase = "look"
        self._target: Pose2D | None = None
        self._path: Any = None
        self._best: tuple[float, float] | None = None  # (distance left, when) of the last progress
        self._t0 = 0.0
        self._look = Spin(2 * math.pi, spin_speed, "look", timeout=p.closest_look_timeout)

    def start(self, ctx: RecoveryContext) -> str | None:
        super().start(ctx)
        self._t0 = ctx.now
        self._plan(ctx)
        if self._phase == "drive":
            return None
        return self._look.start(ctx)

    def _plan(self, ctx: RecoveryContext) -> None:
        """Choose the point and plan there (phase ``drive``), or only look around."""
        self._phase, self._target, self._path = "look", None, None
        est, cm, goal = ctx.pose, ctx.global_costmap, ctx.goal
        if goal is None or est is None or cm is None or ctx.planner is None or ctx.dwa is None:
            return
        found = closest_reachable(cm, est, goal, self.params)
        if found is None:
            return
        target, off = found
        plan = ctx.planner.make_plan(cm, est, target)
        if not plan.found:
            return
        self._target, self._path, self._phase = target, np.asarray(plan.path), "drive"
        self._best = None
        ctx.dwa.reset()
        self.notes.append(f"closest reachable point {target.x:.2f} {target.y:.2f}, "
                          f"{off:.2f} m from the goal")

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        if self._phase == "drive":
            elapsed = ctx.now - self._t0
            if ctx.odometry is None:
                return elapsed > 5.0, None
            done, cmd = self._drive(ctx, elapsed)
            if not done:
                return False, cmd
            self._phase = "look"
            if self._look.start(ctx) is not None:
                return True, STOP  # no room to turn there
        return self._look.step(ctx)

    def _drive(self, ctx: RecoveryContext, elapsed: float) -> tuple[bool, Cmd]:
        """One DWA cycle toward the point: done when there, stuck or out of time."""
        est, local, odo = ctx.pose, ctx.local_costmap, ctx.odometry
        if est is None or local is None:
            return elapsed > 10.0, STOP
        m2o = est.compose(odo.pose.inverse())  # the estimate is map_T_odom ∘ odometry
        res = dwa_step(ctx.dwa, m2o, odo, self._path, self._target, local)
        self.dwa_result = res
        left = est.distance_to(self._target)
        p = self.params
        if self._best is None or left < self._best[0] - p.closest_progress:
            self._best = (left, ctx.now)
        stuck = ctx.now - self._best[1] > p.closest_stuck_after  # a person, a ghost
        if res.goal_reached or stuck or elapsed > p.closest_drive_timeout:
            return True, STOP
        return False, STOP if res.reason else tuple(float(c) for c in res.cmd)
