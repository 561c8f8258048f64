"""Compute the path to the current goal, on the planner server, as move_base does.

Plans are made in ``map`` on the global costmap by the planner server
(:class:`nav_stack.planner.server.PlannerServer`) on its own thread, requested at
``planner_frequency`` (0: only for a new goal, or when the controller asks) and
handed back at a later tick; the path followed meanwhile stays on the blackboard.
Like move_base, a plan that cannot be made for ``planner_patience`` seconds (or
after ``max_planning_retries`` failed attempts, when that is 0 or more) fails the
node, and recovery takes over; so does a leg that takes longer than its timeout. A
replanned path that is a long detour from the current route replaces it only after
detours have been offered for the route's ``patience`` seconds (:mod:`nav_stack.route`):
people who block the short way for a moment do not send the robot the long way
round.

A goal no plan reaches (or only a path the body does not fit on) is judged once on
the map alone (``static_map``: the walls the
building has, without what the sensors saw): when the map itself leaves no way there
(a door narrower than the robot, a goal inside a desk), no recovery can help, and
the leg fails at once with that reason instead of after its recoveries.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.base import NavBehaviour
from behaviours.blackboard import PlanRecord
from behaviours.leg import LegResume, fail_leg, leg_tick
from nav_stack.planner.server import as_server
from nav_stack.route import RouteKeeper


def _failed_plan(reason: str) -> Any:
    """A plan result that found nothing, for a planner that raised."""
    from nav_stack.planner.global_planner import PlanResult

    return PlanResult(found=False, path=np.zeros((0, 3)), cost=math.inf, length_m=0.0,
                      expansions=0, time_ms=0.0, planner="?", reason=reason)


class ComputePath(NavBehaviour):
    """Keep a global plan to ``current_goal`` on the blackboard; RUNNING while there is
    a goal, FAILURE when no plan comes in time or the leg times out.

    The controller asks for a plan at once through ``replan_requested``: always for
    ``"drive ended"`` (a passage drive handed back to DWA), and for ``"no valid
    command"`` only with ``planner_frequency`` 0, as move_base replans when its
    controller fails.

    Blackboard Variables: reads ``now``, ``pose``, ``odometry``, ``map_to_odom``,
    ``current_goal``, ``global_costmap``, ``replan_requested``; writes
    ``global_plan``, ``replan_requested``, ``mission``.
    """

    READS = ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_costmap",
             "replan_requested")
    WRITES = ("global_plan", "replan_requested", "mission")

    def __init__(self, planner: Any, *, planner_frequency: float = 1.0,
                 planner_patience: float = 5.0, max_planning_retries: int = -1,
                 timeout: float = 300.0, route: RouteKeeper | None = None,
                 static_map: Any = None, start_reach: float = 1.0,
                 name: str = "ComputePath") -> None:
        super().__init__(name)
        self.planner = planner
        self.planner_period = 1.0 / planner_frequency if planner_frequency > 0 else math.inf
        self.planner_patience = planner_patience
        self.max_planning_retries = int(max_planning_retries)
        self.timeout = timeout
        self.route = route if route is not None else RouteKeeper()
        self.static_map = static_map  # Costmap2D of the map alone (map frame), or None
        # m: a body that does not fit this near its start is the robot touching what is
        # round it now (it drives off), not the map leaving no room
        self.start_reach = start_reach
        self.resume = LegResume()
        self._reset()

    def _reset(self) -> None:
        self._path = None
        self._planned_at = -math.inf
        self._plan_failing_since: float | None = None
        self._plan_failures = 0  # failed plans in a row (max_planning_retries)
        self._plan_reason = ""
        self._map_verdict: Any = None  # the goal judged on the map alone: None, "asked", "ok"
        as_server(self.planner).cancel()
        self.route.reset()

    def initialise(self) -> None:
        now = self.get("now", 0.0)
        pause = self.resume.entered(self.get("mission"), self.get("current_goal"), now)
        if pause is None:
            self._reset()
            self.set("global_plan", None)
            return
        # a safe stop interrupted the leg: go on, the timers moved on, a fresh plan now
        if self._plan_failing_since is not None:
            self._plan_failing_since += pause
        if self.route.waiting_since is not None:
            self.route.waiting_since += pause
        self._planned_at = -math.inf

    def update(self) -> Status:
        tick = leg_tick(self, self.resume)
        if tick is None:
            return Status.SUCCESS
        goal, now, m, leg = tick
        est = self.get("pose")
        if est is None or self.get("odometry") is None or self.get("map_to_odom") is None:
            return Status.RUNNING
        leg.timeout = self.timeout
        if leg.overdue(m.clock(now)):  # recoveries and safe stops count
            leg.timed_out = True
            return self._fail(leg, f"leg timed out after {self.timeout:.0f} s")

        server = as_server(self.planner)
        asked = self.get("replan_requested")
        if asked == "no valid command" and not math.isinf(self.planner_period):
            asked = None  # replanning runs at planner_frequency anyway
        due = now - self._planned_at >= self.planner_period or self._path is None
        if (due or asked) and not server.busy:
            server.request(now, self.get("global_costmap"), est.pose, goal.pose, tag=goal.pose)
            self._planned_at = now
            self.set("replan_requested", None)
        done = server.result(now)
        if done is not None and done.tag == ("map", goal.pose):
            verdict = self._judge_on_map(leg, done)
            if verdict is not None:
                return verdict
            done = None
        if done is not None and done.tag == goal.pose:
            res = done.value
            if done.error is not None:
                res = _failed_plan(f"the planner failed: {type(done.error).__name__}: "
                                   f"{done.error}")
            if res.found and self._misfit(res) is not None:
                # a path the body does not fit on: is it the map, or what the sensors saw?
                self._ask_the_map(server, now, est.pose, goal.pose)
            if res.found:
                self._plan_failing_since, self._plan_failures = None, 0
                # a long detour replaces the route only after route_patience s of them
                if self.route.take(self._path, res.length_m, est.pose.as_array(), now):
                    self._path = res.path
                    self.set("global_plan", PlanRecord(res.path, goal.pose, done.submitted,
                                                       float(res.length_m)))
            else:
                self._plan_failing_since = self._plan_failing_since or done.submitted
                self._plan_failures += 1
                self._plan_reason = res.reason
                self._ask_the_map(server, now, est.pose, goal.pose)
                if 0 <= self.max_planning_retries < self._plan_failures:
                    return self._fail(leg, f"no global plan after {self._plan_failures} "
                                           f"attempts: {res.reason}")
        if self._plan_failing_since is not None:
            # without a path the leg fails at planner_patience; with one the controller
            # follows it until then, and the leg fails just after
            failing = now - self._plan_failing_since
            if failing > self.planner_patience or (
                    self._path is None and failing >= self.planner_patience):
                return self._fail(leg, f"no global plan for {self.planner_patience:.0f} s: "
                                       f"{self._plan_reason}")
        self.feedback_message = "planning" if self._path is None else "following the plan"
        if self.route.waiting_since is not None:
            self.feedback_message += (f" (keeping the route: a detour offered for "
                                      f"{self.route.waited(now):.0f} of "
                                      f"{self.route.patience:.0f} s)")
        return Status.RUNNING

    def _ask_the_map(self, server: Any, now: float, start: Any, goal: Any) -> None:
        """Plan once more on the map alone (the server is idle: its result was taken)."""
        if self.static_map is not None and self._map_verdict is None:
            server.request(now, self.static_map, start, goal, tag=("map", goal))
            self._map_verdict = "asked"

    def _misfit(self, res: Any) -> str | None:
        """Where a found path's body does not fit and no way round was found, farther
        than ``start_reach`` from its start; None when it fits."""
        if not getattr(res, "footprint_replanned", False):
            return None
        start = res.path[0, :2]
        far = [c for c in res.footprint_conflicts
               if math.dist((c.pose.x, c.pose.y), start) > self.start_reach]
        if not far:
            return None
        return (f"the body does not fit the map at ({far[0].pose.x:.2f}, {far[0].pose.y:.2f}) "
                "and no way round fits")

    def _judge_on_map(self, leg: Any, done: Any) -> Status | None:
        """The plan on the map alone came back: none there either fails the leg at
        once (no recovery clears a wall); one there leaves it to the recoveries."""
        res = done.value
        why = None
        if done.error is None and not res.found and "start" not in (res.reason or ""):
            why = res.reason
        elif done.error is None and res.found:
            why = self._misfit(res)
        if why is None:
            self._map_verdict = "ok"  # what blocks the way is not the map's
            return None
        leg.infeasible = True
        return self._fail(leg, f"the goal cannot be reached on the map: {why}")

    def _fail(self, leg: Any, reason: str) -> Status:
        self.set("global_plan", None)  # the controller holds still, then stops
        fail_leg(self, leg, reason)
        return Status.FAILURE
