"""Navigation to the current goal: plan, replan while following, control with DWA.

The global path is planned in ``map`` on the global costmap
(:class:`nav_stack.planner.GlobalPlanner`), replanned at ``planner_frequency``
(and whenever the plan is older than the map it was made on would allow), moved
into ``odom`` with the localiser's ``map`` → ``odom`` transform and followed by the
DWA local planner (:class:`nav_stack.dwa.DWAPlanner`) on the local costmap, once
per tick (the tick runs at ``controller_frequency``). Like move_base, a plan that
cannot be made for ``planner_patience`` seconds, no valid command for
``controller_patience`` seconds, or no progress (``progress_distance`` in
``progress_time``) fails the behaviour, and recovery takes over.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.base import NavBehaviour, mission_state
from behaviours.blackboard import LegRecord
from nav_stack.geometry import Pose2D, compose_arrays


def dwa_step(dwa: Any, map_to_odom: Pose2D, odo: Any, path_map: Any, goal_map: Pose2D,
             local_costmap: Any) -> Any:
    """One DWA cycle in ``odom`` (the local costmap's frame) for a path and a goal
    given in ``map``; ``odo`` is the newest odometry sample (its velocity in odom)."""
    o2m = map_to_odom.inverse()
    path_odom = compose_arrays(o2m.as_array(), np.asarray(path_map))
    th = odo.pose.theta
    v = odo.vx * math.cos(th) + odo.vy * math.sin(th)
    return dwa.compute(odo.pose, (v, odo.vth), path_odom, local_costmap, o2m @ goal_map)


class NavigateToGoal(NavBehaviour):
    """Drive to ``current_goal``; SUCCESS within the goal tolerances.

    When the localiser refines its estimate at rest (``refine_at_rest``), a goal the
    controller calls reached is confirmed only on a settled estimate: the robot holds
    still (up to ``settle_timeout`` s) until the scans taken there have been fitted to
    the map; if the refined pose is outside the tolerances the controller drives on.

    Blackboard Variables: reads ``now``, ``pose``, ``odometry``, ``current_goal``,
    ``local_costmap``, ``global_costmap``; writes ``path``, ``dwa``, ``cmd_vel``,
    ``mission``.
    """

    READS = ("now", "pose", "odometry", "current_goal", "local_costmap", "global_costmap")
    WRITES = ("path", "dwa", "cmd_vel", "mission")

    def __init__(self, planner, dwa, localiser, *, planner_frequency: float = 1.0,
                 planner_patience: float = 5.0, controller_patience: float = 15.0,
                 progress_distance: float = 0.2, progress_time: float = 20.0,
                 xy_tolerance: float = 0.05, yaw_tolerance: float = 0.05,
                 timeout: float = 300.0, settle_timeout: float = 4.0,
                 name: str = "NavigateToGoal") -> None:
        super().__init__(name)
        self.planner = planner
        self.dwa = dwa
        self.localiser = localiser
        self.planner_period = 1.0 / planner_frequency if planner_frequency > 0 else math.inf
        self.planner_patience = planner_patience
        self.controller_patience = controller_patience
        self.progress_distance = progress_distance
        self.progress_time = progress_time
        self.xy_tolerance = xy_tolerance
        self.yaw_tolerance = yaw_tolerance
        self.timeout = timeout
        self.settle_timeout = settle_timeout
        self._reset()

    def _reset(self) -> None:
        self._path = None
        self._planned_at = -math.inf
        self._plan_failing_since = None
        self._valid_at = None
        self._started = None
        self._progress_pose = None
        self._progress_at = None
        self._goal = None
        self._settling_since = None

    def initialise(self) -> None:
        self._reset()
        self.dwa.reset()

    def _leg(self, m, goal, now) -> LegRecord:
        if not m.legs or m.legs[-1].reached or m.legs[-1].goal != goal.pose:
            m.legs.append(LegRecord(len(m.legs), goal.pose, goal.source, now))
        return m.legs[-1]

    def _fail(self, leg: LegRecord, reason: str) -> Status:
        self.set("cmd_vel", (0.0, 0.0))
        leg.reason = reason
        mission_state(self).reason = reason
        self.feedback_message = reason
        return Status.FAILURE

    def update(self) -> Status:
        goal = self.get("current_goal")
        if goal is None:
            return Status.SUCCESS
        now = self.get("now", 0.0)
        m = mission_state(self)
        m.phase = f"navigating to {goal.pose.x:.2f} {goal.pose.y:.2f}"
        leg = self._leg(m, goal, now)
        est, odo = self.get("pose"), self.get("odometry")
        m2o = self.localiser.map_to_odom()
        if est is None or odo is None or m2o is None:
            self.set("cmd_vel", (0.0, 0.0))
            return Status.RUNNING
        if self._started is None:
            self._started, self._valid_at = now, now
            self._progress_pose, self._progress_at = est.pose, now
        if now - self._started > self.timeout:
            return self._fail(leg, f"leg timed out after {self.timeout:.0f} s")

        # Global plan, replanned at planner_frequency.
        if now - self._planned_at >= self.planner_period or self._path is None:
            res = self.planner.make_plan(self.get("global_costmap"), est.pose, goal.pose)
            self._planned_at = now
            if res.found:
                self._path = res.path
                self.dwa.new_plan()
                self._plan_failing_since = None
                self.set("path", res.path)
            else:
                self._plan_failing_since = self._plan_failing_since or now
                if self._path is None or now - self._plan_failing_since > self.planner_patience:
                    if now - self._plan_failing_since >= self.planner_patience:
                        return self._fail(leg, f"no global plan for {self.planner_patience:.0f}"
                                               f" s: {res.reason}")
                    self.set("cmd_vel", (0.0, 0.0))
                    return Status.RUNNING

        res = dwa_step(self.dwa, m2o, odo, self._path, goal.pose, self.get("local_costmap"))
        self.set("dwa", res)
        if res.goal_reached and self._must_settle(est, now):
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "at the goal: settling the estimate"
            return Status.RUNNING
        if res.goal_reached:
            self.set("cmd_vel", (0.0, 0.0))
            err = est.pose.between(goal.pose)
            leg.reached, leg.end_time = True, now
            leg.error_xy = math.hypot(err.x, err.y)
            leg.error_yaw = abs(err.theta)
            self.feedback_message = "goal reached"
            return Status.SUCCESS
        if res.reason is not None:
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = f"no valid command: {res.reason}"
            if now - self._valid_at > self.controller_patience:
                return self._fail(leg, f"no valid command for {self.controller_patience:.0f} s: "
                                       f"{res.reason}")
            return Status.RUNNING
        self._valid_at = now
        self.set("cmd_vel", tuple(float(c) for c in res.cmd))
        if est.pose.distance_to(self._progress_pose) >= self.progress_distance:
            self._progress_pose, self._progress_at = est.pose, now
        elif res.state == "driving" and now - self._progress_at > self.progress_time:
            return self._fail(leg, f"no progress ({self.progress_distance:.2f} m in "
                                   f"{self.progress_time:.0f} s)")
        self.feedback_message = f"{res.state}: v {res.cmd[0]:+.2f} w {res.cmd[1]:+.2f}"
        return Status.RUNNING

    def _must_settle(self, est, now: float) -> bool:
        """True while a reached goal waits for the estimate refined at rest."""
        settings = getattr(self.localiser, "settings", None)
        if not getattr(settings, "refine_at_rest", False) or getattr(est, "settled", True):
            self._settling_since = None
            return False
        if self._settling_since is None:
            self._settling_since = now
        return now - self._settling_since < self.settle_timeout

    def terminate(self, new_status: Status) -> None:
        if new_status != Status.RUNNING:
            self.set("cmd_vel", (0.0, 0.0))
