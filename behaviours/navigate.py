"""Navigation to the current goal: plan, replan while following, control with DWA.

The global path is planned in ``map`` on the global costmap by the planner server
(:class:`nav_stack.planner.server.PlannerServer` over
:class:`nav_stack.planner.global_planner.GlobalPlanner`) on its own thread, requested at
``planner_frequency`` (0: only for a new goal or when DWA finds no valid command,
as move_base) and handed back at a later tick; meanwhile the newest path is moved
into ``odom`` with the localiser's ``map`` → ``odom`` transform and followed by the
DWA local planner (:class:`nav_stack.dwa.planner.DWAPlanner`) on the local costmap, once
per tick (the tick runs at ``controller_frequency``). Like move_base, a plan that
cannot be made for ``planner_patience`` seconds (or after ``max_planning_retries``
failed attempts, when that is 0 or more), no valid command for
``controller_patience`` seconds, or no progress (``progress_distance`` in
``progress_time``) fails the behaviour, and recovery takes over. A replanned path
that is a long detour from the current route replaces it only after detours have
been offered for ``route_patience`` seconds (:mod:`nav_stack.route`): people who
block the short way for a moment do not send the robot the long way round.

With a ``line_up_footprint``, a tight passage ahead on the path
(:mod:`nav_stack.approach`) is driven straight: unless the robot is already on its
axis, DWA first drives to the approach pose before the mouth and turns to face
along the axis; then the robot follows the axis at ``line_up_speed`` until its tail
is out of the passage (on the centre line between the walls the local costmap
shows; each command checked with the footprint over the next ``1.5 s`` of the law in
closed loop; it waits while that would touch something), and DWA takes over again.
A tight corner (:func:`nav_stack.approach.find_pivot`) is driven the same way: up
to the corner, a turn in place there to face the way out, and out along the part of
it that was checked. A robot that gets no command toward its approach pose for 3 s
drives on without lining up, and a drive ends early where the replanned path leaves
its axis.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.base import NavBehaviour, mission_state
from behaviours.blackboard import LegRecord
from nav_stack.approach import (
    Approach,
    axis_offsets,
    axis_rollout,
    centre_line,
    find_approach,
    find_pivot,
    follow_axis,
    lined_up,
)
from nav_stack.controller.follow import dwa_step
from nav_stack.geometry import Pose2D, angle_diff
from nav_stack.kinematics import arc_pose
from nav_stack.planner.server import as_server
from nav_stack.route import RouteKeeper


def _failed_plan(reason: str) -> Any:
    """A plan result that found nothing, for a planner that raised."""
    from nav_stack.planner.global_planner import PlanResult

    return PlanResult(found=False, path=np.zeros((0, 3)), cost=math.inf, length_m=0.0,
                      expansions=0, time_ms=0.0, planner="?", reason=reason)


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
                 line_up_footprint: Any = None, line_up_tight: float | None = None,
                 line_up_speed: float = 0.25, route_patience: float = 10.0,
                 max_planning_retries: int = -1,
                 name: str = "NavigateToGoal") -> None:
        super().__init__(name)
        self.planner = planner
        self.dwa = dwa
        self.localiser = localiser
        self.planner_period = 1.0 / planner_frequency if planner_frequency > 0 else math.inf
        self.planner_patience = planner_patience
        self.max_planning_retries = int(max_planning_retries)
        self.controller_patience = controller_patience
        self.progress_distance = progress_distance
        self.progress_time = progress_time
        self.xy_tolerance = xy_tolerance
        self.yaw_tolerance = yaw_tolerance
        self.timeout = timeout
        self.settle_timeout = settle_timeout
        self.line_up_footprint = None if line_up_footprint is None else np.asarray(
            line_up_footprint, dtype=float)
        if line_up_tight is None and self.line_up_footprint is not None:
            # a passage: less than 12 cm to spare beside the body on either side (the
            # lab's 0.95 m passage, not its 1.25 m corridors)
            line_up_tight = float(np.max(np.abs(self.line_up_footprint[:, 1]))) + 0.12
        self.line_up_tight = line_up_tight
        self.line_up_speed = line_up_speed
        self.route = RouteKeeper(patience=route_patience)
        if self.line_up_footprint is not None:
            fp = self.line_up_footprint
            self._tail = float(-np.min(fp[:, 0]))  # base_link to the rear (m)
            # a tight corner: rounded within the body's reach + 15 cm of an obstacle
            self._corner_near = float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) + 0.15
        self._reset()

    def _reset(self) -> None:
        self._path = None
        self._planned_at = -math.inf
        self._plan_failing_since = None
        self._plan_failures = 0  # failed plans in a row (max_planning_retries)
        self._plan_reason = ""
        self._replan_asked = False  # the controller asks (planner_frequency 0)
        as_server(self.planner).cancel()
        self._valid_at = None
        self._started = None
        self._progress_pose = None
        self._progress_at = None
        self._goal = None
        self._settling_since = None
        self._approach: Approach | None = None
        self._approach_path = None
        self._approach_since = -math.inf
        self._lined_up: list[Approach] = []  # passages driven on this leg
        self._traverse: Approach | None = None
        self._blocked_since: float | None = None
        self.route.reset()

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

        # Global plan, replanned at planner_frequency on the planner server's thread;
        # DWA follows the newest plan meanwhile.
        server = as_server(self.planner)
        due = now - self._planned_at >= self.planner_period or self._path is None
        if (due or self._replan_asked) and not server.busy:
            server.request(now, self.get("global_costmap"), est.pose, goal.pose, tag=goal.pose)
            self._planned_at, self._replan_asked = now, False
        done = server.result(now)
        if done is not None and done.tag == goal.pose:
            res = done.value
            if done.error is not None:
                res = _failed_plan(f"the planner failed: {type(done.error).__name__}: "
                                   f"{done.error}")
            if res.found:
                self._plan_failing_since, self._plan_failures = None, 0
                # a long detour replaces the route only after route_patience s of them
                if self.route.take(self._path, res.length_m, est.pose.as_array(), now):
                    self._path = res.path
                    self.dwa.new_plan()
                    self._plan_approach(est.pose, now)
                    self.set("path", res.path if self._approach_path is None
                             else self._approach_path)
            else:
                self._plan_failing_since = self._plan_failing_since or done.submitted
                self._plan_failures += 1
                self._plan_reason = res.reason
                if 0 <= self.max_planning_retries < self._plan_failures:
                    return self._fail(leg, f"no global plan after {self._plan_failures} "
                                           f"attempts: {res.reason}")
        if self._plan_failing_since is not None and (
                self._path is None or now - self._plan_failing_since > self.planner_patience):
            if now - self._plan_failing_since >= self.planner_patience:
                return self._fail(leg, f"no global plan for {self.planner_patience:.0f}"
                                       f" s: {self._plan_reason}")
            self.set("cmd_vel", (0.0, 0.0))
            return Status.RUNNING
        if self._path is None:  # the first plan is under way
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "planning"
            return Status.RUNNING

        target, path = goal.pose, self._path
        if self._approach is not None and lined_up(est.pose, self._approach):
            self._done_lining_up(m, now)
        if self._traverse is not None and self._traversing(est.pose, goal.pose, now):
            return self._drive_axis(est.pose, odo, m2o, now)
        approaching = self._approach is not None and self._approach_path is not None
        if approaching:
            target, path = self._approach.pose, self._approach_path
        res = dwa_step(self.dwa, m2o, odo, path, target, self.get("local_costmap"))
        self.set("dwa", res)
        if res.goal_reached and approaching:
            self._done_lining_up(m, now)
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "lined up with the passage"
            return Status.RUNNING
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
            # planner_frequency 0: plans come only for a new goal or when the controller
            # asks, as move_base's does when it finds no valid command
            self._replan_asked = math.isinf(self.planner_period)
            if approaching and now - self._valid_at > 3.0:
                self._give_up_lining_up(m, now, res.reason)
            elif now - self._valid_at > self.controller_patience:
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
        if self.route.waiting_since is not None:
            self.feedback_message += (f" (keeping the route: a detour offered for "
                                      f"{self.route.waited(now):.0f} of "
                                      f"{self.route.patience:.0f} s)")
        return Status.RUNNING

    def _plan_approach(self, pose: Pose2D, now: float) -> None:
        """On a new plan: the approach pose of a tight passage or corner ahead, and a
        plan to it (none when the robot is lined up already, then it drives it from
        where it is; none if it lined up for it before). One found is kept while the
        new path still passes its mouth or corner (near a corner its incoming leg is
        too short to find it again); a passage's takes the axis of the new path when
        that finds the same mouth along another axis."""
        self._approach_path = None
        if self.line_up_footprint is None:
            return
        costmap = self.get("global_costmap")
        a = self._approach
        # a corner's path from a pose the controller has swung wide of it may round it
        # half a metre off: still the same corner
        keep = 1.0 if a is not None and a.kind == "corner" else 0.3
        if a is not None and not np.any(
            np.hypot(self._path[:, 0] - a.entry[0], self._path[:, 1] - a.entry[1]) < keep
        ):
            a = None
        fp = self.line_up_footprint
        if a is not None and a.kind == "passage":
            # the same mouth (within keep) on the new path along another axis: the axis
            # came from a path bent round marks since cleared (a cart just gone), so
            # take the new one
            fresh = find_approach(self._path, costmap, fp, tight=self.line_up_tight)
            if (fresh is not None and math.dist(fresh.entry, a.entry) < keep
                    and abs(angle_diff(fresh.pose.theta, a.pose.theta)) > 0.15):
                a = fresh
        if a is None:
            a = find_approach(self._path, costmap, fp, tight=self.line_up_tight)
            if a is None:  # a tight corner: up to it, turn there, out straight
                a = find_pivot(self._path, costmap, fp, near=self._corner_near)
        if a is None or any(_same_passage(a, done) for done in self._lined_up):
            self._approach = None
            return
        if a is not self._approach:
            self._approach, self._approach_since = a, now
            self.dwa.reset()
        if lined_up(pose, a):  # drive it from here (update() starts the drive)
            return
        res = self.planner.make_plan(costmap, pose, a.pose)
        if res.found:
            self._approach_path = res.path
        else:
            self._approach = None

    def _done_lining_up(self, m: Any, now: float) -> None:
        """The robot stands on the passage's axis: drive it."""
        assert self._approach is not None
        e = self._approach.entry
        m.events.append((now, f"lined up for the {self._approach.kind} at {e[0]:.2f} {e[1]:.2f}"
                              f" ({now - self._approach_since:.1f} s)"))
        self._lined_up.append(self._approach)
        self._traverse, self._blocked_since = self._approach, None
        self._approach, self._approach_path = None, None

    def _give_up_lining_up(self, m: Any, now: float, why: str) -> None:
        """DWA has found no command toward the approach pose for 3 s (the turn in
        place there is blocked from where it stopped, say): drive on without it, and
        do not choose this passage or corner again on this leg."""
        assert self._approach is not None
        e = self._approach.entry
        m.events.append((now, f"no lining up for the {self._approach.kind} at "
                              f"{e[0]:.2f} {e[1]:.2f}: {why}"))
        self._lined_up.append(self._approach)
        self._approach, self._approach_path = None, None
        self._valid_at = now
        self.dwa.reset()

    def _traversing(self, pose: Pose2D, goal: Pose2D, now: float) -> bool:
        """Whether the passage drive goes on: until the tail is out of its straight
        part (a corner: to the end of its way out), or 0.3 m before a goal on the axis,
        or after 10 s blocked."""
        a = self._traverse
        assert a is not None
        # a passage: until the tail is out; a corner: to the end of the way out that
        # find_pivot checked (beyond it the leg may run along a wall)
        end = a.length + (self._tail + 0.1 if a.kind == "passage" else 0.0)
        g_along, g_across, _ = axis_offsets(goal, a)
        if abs(g_across) < 0.3 and g_along < end + 0.3:
            end = g_along - 0.3
        along, _, _ = axis_offsets(pose, a)
        blocked = self._blocked_since is not None and now - self._blocked_since > 10.0
        if along < end and not blocked and not self._path_leaves_axis(a, along):
            return True
        self._traverse = None
        self.dwa.reset()
        self._planned_at = -math.inf  # replan now
        return False

    def _path_leaves_axis(self, a: Approach, along: float) -> bool:
        """Whether the path replanned since the drive began strays more than 0.25 m
        from its axis within the next metre (a corner found on an older path, whose
        new path from the corner goes another way: driving on along the old leg would
        take the robot off it)."""
        if self._path is None:
            return False
        al, ac = a.pose.inverse().transform_points(self._path[:, :2]).T
        ahead = (al > along + 0.1) & (al < along + 1.0)
        return bool(ahead.any() and np.abs(ac[ahead]).max() > 0.25)

    def _drive_axis(self, pose: Pose2D, odo: Any, m2o: Pose2D, now: float) -> Status:
        """One cycle of the passage drive, on the centre line between the walls as the
        local costmap shows them where it can (:func:`centre_line`; the map's axis
        otherwise), checked with the footprint on the local costmap: the line-following
        law driven in closed loop over the next 1.5 s, else straight on for 1.5 s, else
        wait."""
        a = self._traverse
        assert a is not None
        local = self.get("local_costmap")
        o2m = m2o.inverse()
        axis = o2m @ a.pose  # the map's axis, in odom
        by_map = Approach(axis, (axis.x, axis.y), -1)
        seen = centre_line(local, odo.pose, axis.theta)
        # not this passage's walls (a corner's way out is a straight leg fitted to the
        # grid path: up to 0.2 m beside the corridor's centre line)
        if seen is not None and abs(axis_offsets(seen.pose, by_map)[1]) > 0.25:
            seen = None
        line = seen or by_map
        v, w = follow_axis(odo.pose, line, self.line_up_speed)
        checker = self.dwa.checker
        checker.prepare(local)
        ahead = axis_rollout(odo.pose, line, v, 1.5)
        straight = arc_pose(v, 0.0, np.arange(0.1, 1.51, 0.1),
                            (odo.pose.x, odo.pose.y, odo.pose.theta))
        cmd = (0.0, 0.0)
        for c, poses in (((v, w), ahead), ((v, 0.0), straight)):
            if not checker.collides(poses).any():
                cmd = c
                break
        self._blocked_since = None if cmd[0] else (self._blocked_since or now)
        self.set("cmd_vel", cmd)
        if pose.distance_to(self._progress_pose) >= self.progress_distance:
            self._progress_pose, self._progress_at = pose, now
        by = "walls" if seen is not None else "map"
        self.feedback_message = (f"passage ({by}): v {cmd[0]:+.2f} w {cmd[1]:+.2f}" if cmd[0]
                                 else "passage: blocked ahead, waiting")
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


def _same_passage(a: Approach, done: Approach) -> bool:
    """Whether ``a`` starts in the passage ``done`` was lined up for: its mouth on that
    axis, between that mouth and the end of its straight part (a lidar mark or a
    person makes the clearance dip back under the threshold inside a passage)."""
    along, across, _ = axis_offsets(Pose2D(a.entry[0], a.entry[1], 0.0), done)
    return abs(across) < 0.15 and done.mouth - 0.5 <= along <= done.length + 0.5
