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
the map alone (``static_map``: the walls the building has, without what the sensors
saw): when the map itself certainly leaves no way there (the goal inside a desk; no
passage wide enough for the largest disc inside the body,
:mod:`nav_stack.reachability`: a door narrower than the robot), no recovery can help,
and the leg fails at once with that reason instead of after its recoveries.

With a ``watch`` (:class:`nav_stack.unmapped.UnmappedWatch`), plans are made round
what the scan sees that the map does not have with ``people.pass_gap`` to spare
(:func:`nav_stack.unmapped.keep_out`), so that the robot passes a person with room
for both, and round where the nearest of them is walking over the next
``people.predict`` s (:meth:`nav_stack.give_way.WayTrack.lane`), so that the robot
keeps out of the way of someone walking toward it in good time; when no such plan
exists, the plan is made again on the costmap as it is.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.blackboard import PlanRecord
from navexec.behaviours.leg import LegResume, fail_leg, leg_tick
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE
from navexec.nav_stack.footprint import inscribed_radius, polygon_contains, signed_distance
from navexec.nav_stack.give_way import WayTrack
from navexec.nav_stack.planner.server import as_server
from navexec.nav_stack.reachability import DiscReach
from navexec.nav_stack.route import RouteKeeper
from navexec.nav_stack.unmapped import UnmappedWatch, keep_out, unmapped_in_scan


def _failed_plan(reason: str) -> Any:
    """A plan result that found nothing, for a planner that raised."""
    from navexec.nav_stack.planner.global_planner import PlanResult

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
    ``current_goal``, ``global_costmap``, ``replan_requested``, ``scan_base`` (what
    the map does not have, to plan round with room); writes ``global_plan``,
    ``replan_requested``, ``mission``.
    """

    READS = ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_costmap",
             "replan_requested", "scan_base")
    WRITES = ("global_plan", "replan_requested", "mission")

    def __init__(self, planner: Any, *, planner_frequency: float = 1.0,
                 planner_patience: float = 5.0, max_planning_retries: int = -1,
                 timeout: float = 300.0, route: RouteKeeper | None = None,
                 static_map: Any = None, footprint: Any = None,
                 watch: UnmappedWatch | None = None, pass_gap: float = 0.0,
                 track: WayTrack | None = None, predict: float = 0.0,
                 name: str = "ComputePath") -> None:
        super().__init__(name)
        self.planner = planner
        self.planner_period = 1.0 / planner_frequency if planner_frequency > 0 else math.inf
        self.planner_patience = planner_patience
        self.max_planning_retries = int(max_planning_retries)
        self.timeout = timeout
        self.route = route if route is not None else RouteKeeper()
        self.static_map = static_map  # Costmap2D of the map alone (map frame), or None
        self.footprint = None if footprint is None else np.asarray(footprint, dtype=float)
        # base_link inside the body: a goal whose base_link is in a wall cannot be taken
        self._origin_inside = self.footprint is not None and bool(
            polygon_contains(self.footprint, np.zeros((1, 2)))[0])
        self._reach: DiscReach | None = None  # built at the first verdict (the map once)
        self.watch = watch  # what the map does not have (None: plan on the costmap as is)
        self.pass_gap = float(pass_gap)
        self.track = track  # whoever is nearest in the way, walking (FollowPath adds scans)
        self.predict = float(predict)  # s of their walk ahead planned round too
        self._inscribed = (inscribed_radius(watch.footprint) if watch is not None else 0.0)
        self.resume = LegResume()
        self._reset()

    def _reset(self) -> None:
        self._path = None
        self._planned_at = -math.inf
        self._plan_failing_since: float | None = None
        self._plan_failures = 0  # failed plans in a row (max_planning_retries)
        self._plan_reason = ""
        self._map_judged = False  # the goal was judged on the map alone (once a goal)
        self._plain_next = False  # the plan with room failed: the next one without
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
        if (due or asked or self._plain_next) and not server.busy:
            costmap, room = self._costmap(est.pose)
            server.request(now, costmap, est.pose, goal.pose, tag=(goal.pose, room))
            self._planned_at = now
            self.set("replan_requested", None)
        done = server.result(now)
        if done is not None and done.tag[0] == goal.pose:
            res = done.value
            if done.error is not None:
                res = _failed_plan(f"the planner failed: {type(done.error).__name__}: "
                                   f"{done.error}")
            if done.tag[1] and (not res.found or getattr(res, "footprint_conflicts", None)):
                # no way with room (or none the body fits on): plan as it is, at once
                self._plain_next = True
                return Status.RUNNING
            if not res.found or getattr(res, "footprint_conflicts", None):
                # no plan, or none the body fits on: is it the map, or what the sensors saw?
                why = self._closed_on_map(est.pose, goal.pose)
                if why is not None:
                    leg.infeasible = True
                    return self._fail(leg, f"the goal cannot be reached on the map: {why}")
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

    def _costmap(self, pose: Any) -> tuple[Any, bool]:
        """The costmap to plan on, and whether it keeps room round what the map does
        not have (not right after such a plan failed)."""
        costmap = self.get("global_costmap")
        plain, self._plain_next = self._plain_next, False
        scan = self.get("scan_base")
        if (plain or self.watch is None or self.pass_gap <= 0.0 or costmap is None
                or scan is None):
            return costmap, False
        pts, gap = unmapped_in_scan(self.watch, scan, pose)
        if self.track is not None and len(pts):
            lane = self.track.lane(self.predict)
            if len(lane):  # where they are walking: the plan leaves them their way
                local = pose.inverse().transform_points(lane)
                pts = np.vstack([pts, lane])
                gap = np.concatenate([gap, signed_distance(self.watch.footprint, local)])
        if len(pts) == 0:
            return costmap, False
        return keep_out(costmap, pts, self._inscribed, self.pass_gap, gap), True

    def _closed_on_map(self, start: Any, goal: Any) -> str | None:
        """Why the map alone leaves the body no way from ``start`` to ``goal`` (judged
        once a goal; certain, :mod:`nav_stack.reachability`), or None when it may."""
        if self.static_map is None or self.footprint is None or self._map_judged:
            return None
        self._map_judged = True
        cm = self.static_map
        cell = cm.world_to_cell([goal.x, goal.y])
        if (self._origin_inside and bool(cm.in_bounds(cell))
                and cm.data[int(cell[1]), int(cell[0])] == LETHAL_OBSTACLE):
            return f"the goal ({goal.x:.2f}, {goal.y:.2f}) lies in a wall or obstacle of the map"
        if self._reach is None:
            self._reach = DiscReach(cm, self.footprint)
        if self._reach.connected(start, goal) is False:
            return (f"no way on the map is wide enough for the body (a "
                    f"{2 * self._reach.radius:.2f} m disc inside it cannot pass)")
        return None

    def _fail(self, leg: Any, reason: str) -> Status:
        self.set("global_plan", None)  # the controller holds still, then stops
        fail_leg(self, leg, reason)
        return Status.FAILURE
