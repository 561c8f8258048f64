"""Follow the global plan to the current goal, as Nav2's FollowPath over its controller.

The controller (:class:`nav_stack.controller.lineup.LineUpController`: DWA on the
path, tight passages and corners lined up for and driven straight) runs once per
tick, the tick running at ``controller_frequency``. This node only moves blackboard
values to it and back and keeps move_base's checks: no valid command for
``controller_patience`` seconds, or no progress (``progress_distance`` in
``progress_time``: move_base's ``oscillation_distance`` and ``oscillation_timeout``,
0 s for never), fails it and recovery takes over.

When the localiser refines its estimate at rest (``refine_at_rest``), a goal the
controller calls reached is confirmed only on a settled estimate: the robot holds
still (up to ``settle_timeout`` s) until the scans taken there have been fitted to
the map; if the refined pose is outside the tolerances the controller drives on.

A robot among people waits for them: blocked (no valid command, or no progress) with
something the map does not have within ``people.near`` of the body
(:class:`nav_stack.unmapped.UnmappedWatch`: a person, a trolley), it holds still up to
``people.wait`` s for the way to clear, its patience and progress clocks stopped;
the map's own walls never make it wait, nor does someone its plan goes round with
room (:func:`nav_stack.unmapped.plan_goes_round`, ``people.pass_gap``) while the
controller has a command. Once the way is clear it drives on; when the wait runs out,
the clocks run and recovery follows as before.

A robot gets out of the way of someone walking their line, as one person does for
another in a hallway (:mod:`nav_stack.give_way`; for someone seen walking, never for a
box): it steps aside (:meth:`~nav_stack.controller.lineup.LineUpController.give_way`:
a manoeuvre to a spot off their line within ``people.aside_reach``) when a walker
comes head on and will reach the body within ``people.predict`` s, and holds there
until they have passed; and when it has been held ``people.aside_after`` s by someone
who walked and now stands. A step aside they walk into is searched again from where
it stopped, ``people.aside_tries`` in all; with nowhere to step aside to it drives on.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.leg import LegResume, fail_leg, leg_tick
from navexec.nav_stack.give_way import WayTrack
from navexec.nav_stack.unmapped import UnmappedWatch, WaitParams, plan_goes_round, unmapped_in_scan


class FollowPath(NavBehaviour):
    """Drive along ``global_plan`` to ``current_goal``; SUCCESS within the goal
    tolerances, RUNNING (holding still) until the first plan of the leg comes.

    Blackboard Variables: reads ``now``, ``pose``, ``odometry``, ``map_to_odom``,
    ``current_goal``, ``global_plan``, ``local_costmap``, ``global_costmap``,
    ``scan_base`` (for what is in the way); writes
    ``path`` (what is followed: the plan, or the plan to an approach pose), ``dwa``,
    ``cmd_vel``, ``replan_requested``, ``mission``.
    """

    READS = ("now", "pose", "odometry", "map_to_odom", "current_goal", "global_plan",
             "local_costmap", "global_costmap", "scan_base")
    WRITES = ("path", "dwa", "cmd_vel", "replan_requested", "mission")

    def __init__(self, controller: Any, *, controller_patience: float = 15.0,
                 progress_distance: float = 0.2, progress_time: float = 20.0,
                 refine_at_rest: bool = False, settle_timeout: float = 4.0,
                 watch: UnmappedWatch | None = None, people: WaitParams | None = None,
                 track: WayTrack | None = None, name: str = "FollowPath") -> None:
        super().__init__(name)
        self.controller = controller
        self.controller_patience = controller_patience
        self.progress_distance = progress_distance
        self.progress_time = progress_time
        self.refine_at_rest = refine_at_rest
        self.settle_timeout = settle_timeout
        self.watch = watch  # what the map does not have near the body (None: never wait)
        self._half_width = (float(abs(watch.footprint[:, 1]).max()) if watch is not None
                            else 0.0)
        self.people = people or WaitParams()
        self.resume = LegResume()
        # since when something is in the way; kept through the recoveries of a leg, so
        # the leg waits people.wait s for one obstacle, not that much per recovery
        self._way_since: float | None = None
        self._way_leg: Any = None
        self._asides = 0  # steps aside started in this wait
        self._track = track or WayTrack()  # the line of whoever is in the way
        self._oncoming_since: float | None = None  # someone walking toward the robot
        self._aside_for_walker = False  # the robot stepped aside for them: it waits there
        self._frames: tuple[Any, Any] | None = None  # this tick's odometry and map_to_odom
        self._reset()

    def _reset(self) -> None:
        self._plan = None
        self._valid_at: float | None = None
        self._started: float | None = None
        self._progress_pose = None
        self._progress_at: float | None = None
        self._settling_since: float | None = None
        self._holding = False  # holding still for the way to clear

    def initialise(self) -> None:
        now = self.get("now", 0.0)
        pause = self.resume.entered(self.get("mission"), self.get("current_goal"), now)
        if pause is None:
            self._reset()
            self.controller.reset()
            return
        # a safe stop interrupted the leg: the passage drive, the passages done and the
        # timers go on where they were (the DWA's own state starts again)
        for name in ("_valid_at", "_started", "_progress_at", "_settling_since", "_way_since"):
            if getattr(self, name) is not None:
                setattr(self, name, getattr(self, name) + pause)
        self.controller.resume(pause)

    def update(self) -> Status:
        tick = leg_tick(self, self.resume)
        if tick is None:
            return Status.SUCCESS
        goal, now, m, leg = tick
        if leg is not self._way_leg:
            self._way_leg, self._way_since, self._asides = leg, None, 0
        est, odo, m2o = self.get("pose"), self.get("odometry"), self.get("map_to_odom")
        if est is None or odo is None or m2o is None:
            self.set("cmd_vel", (0.0, 0.0))
            return Status.RUNNING
        if self._started is None:
            self._started, self._valid_at = now, now
            self._progress_pose, self._progress_at = est.pose, now
        plan = self.get("global_plan")
        if plan is None or plan.goal != goal.pose:  # the first plan is under way
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "planning"
            return Status.RUNNING
        ctl = self.controller
        if plan is not self._plan:
            self._plan = plan
            ctl.set_path(plan.path, est.pose, self.get("global_costmap"), now)
            self.set("path", ctl.display_path)

        step = ctl.step(now, est.pose, odo, m2o, goal.pose, self.get("local_costmap"))
        m.events.extend(ctl.events)
        ctl.events.clear()
        if step.replan:
            self.set("replan_requested", "drive ended")
        if step.infeasible:  # the goal pose cannot be taken: no recovery would help
            leg.infeasible = True
            return self._fail(leg, step.reason or step.message)
        if step.mode == "aside":  # stepping aside: a hold, the robot moving
            self._valid_at, self._progress_pose, self._progress_at = now, est.pose, now
            self.set("cmd_vel", step.cmd)
            self.feedback_message = step.message
            return Status.RUNNING
        self._frames = (odo, m2o)
        self._follow_track(now, est.pose)
        if self._in_their_way(now, est.pose):
            return Status.RUNNING
        drives = step.reason is None and not step.reached and not step.lined_up
        if self._holding and self._hold(now, est.pose, drives):
            return Status.RUNNING
        if step.mode == "axis" or (step.mode == "pose" and step.reason is None):
            if step.mode == "pose":  # searching or driving a manoeuvre to the goal pose
                self._valid_at = now
            self.set("cmd_vel", step.cmd)
            self._note_progress(est.pose, now)
            self.feedback_message = step.message
            return Status.RUNNING
        self.set("dwa", step.dwa)
        if step.lined_up:
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = step.message
            return Status.RUNNING
        if step.reached and self._must_settle(est, now):
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "at the goal: settling the estimate"
            return Status.RUNNING
        if step.reached:
            self.set("cmd_vel", (0.0, 0.0))
            err = est.pose.between(goal.pose)
            leg.reached, leg.end_time = True, now
            leg.error_xy = math.hypot(err.x, err.y)
            leg.error_yaw = abs(err.theta)
            self.feedback_message = "goal reached"
            return Status.SUCCESS
        if step.reason is not None:
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = step.message
            if not step.replan:  # move_base's replan when its controller fails
                self.set("replan_requested", "no valid command")
            if self._hold(now, est.pose):
                return Status.RUNNING
            if ctl.no_command_for(now - self._valid_at, now, step.reason):
                self._valid_at = now
            elif now - self._valid_at > self.controller_patience:
                return self._fail(leg, f"no valid command for {self.controller_patience:.0f}"
                                       f" s: {step.reason}")
            return Status.RUNNING
        self._valid_at = now
        self.set("cmd_vel", step.cmd)
        if self._note_progress(est.pose, now):
            self._way_since = None  # whatever was in the way is behind
        elif step.moving and (
                self.progress_time > 0 and now - self._progress_at > self.progress_time):
            if self._hold(now, est.pose, drives=True):
                return Status.RUNNING
            return self._fail(leg, f"no progress ({self.progress_distance:.2f} m in "
                                   f"{self.progress_time:.0f} s)")
        self.feedback_message = step.message
        return Status.RUNNING

    def _note_progress(self, pose: Any, now: float) -> bool:
        """Whether the robot has moved ``progress_distance`` since the last progress
        (then that is now)."""
        if pose.distance_to(self._progress_pose) >= self.progress_distance:
            self._progress_pose, self._progress_at = pose, now
            return True
        return False

    def _hold(self, now: float, pose: Any, drives: bool = False) -> bool:
        """Blocked: hold still (True) while something the map does not have is within
        ``people.near`` of the body and ``people.wait`` has not run out since it came;
        the patience and progress clocks start again from now meanwhile. Not while the
        controller ``drives`` (has a command) on a plan that goes round it."""
        way = None
        if self.watch is not None and self.people.wait > 0.0:
            pts = self.get("scan_base")
            way = self.watch.check(pts, pose) if pts is not None else None
        if not way:
            self._holding, self._way_since, self._asides = False, None, 0
            return False
        if drives and self._plan is not None and plan_goes_round(
                self._plan.path, pose, way, self.watch.reach + self.people.pass_gap,
                self._half_width, self.people.pass_gap):
            self._holding = False  # room to pass: drive on (the wait's clock keeps running)
            return False
        if self._way_since is None:
            self._way_since = now
        waited = now - self._way_since
        if waited > self.people.wait:
            self._holding = False  # the clocks run on; the way still counts as blocked
            return False
        self._holding = True
        self._valid_at, self._progress_pose, self._progress_at = now, pose, now
        self.set("cmd_vel", (0.0, 0.0))
        if (waited >= self.people.aside_after > 0.0 and self._asides < self.people.aside_tries
                and not self.controller.giving_way):
            self._asides += 1
            self._step_aside(now, way)
        self.feedback_message = (f"waiting for the way to clear ({waited:.0f} of "
                                 f"{self.people.wait:.0f} s): {way.points} points the map "
                                 f"does not have within {way.nearest:.2f} m of the body")
        return True

    def _follow_track(self, now: float, pose: Any) -> None:
        """Add this scan to the track of what is in the way (shared with ComputePath,
        which plans round where they walk)."""
        pts = self.get("scan_base")
        if self.watch is None or pts is None:
            return
        xy, gap = unmapped_in_scan(self.watch, pts, pose)
        self._track.add(now, xy, gap)

    def _in_their_way(self, now: float, pose: Any) -> bool:
        """Someone walks toward the robot and will be where it stands within
        ``people.predict`` s: step aside for them and hold still there (True) until
        they have passed (up to ``people.wait`` s), whatever the controller would do.
        With nowhere to step aside to, the controller drives on as before (holding
        would only let them walk up to the body)."""
        p = self.people
        if self.watch is None or p.predict <= 0.0:
            return False
        walker = self._track.oncoming(pose, self.watch.footprint, p.predict, p.pass_gap,
                                      p.head_on)
        if walker is None:
            self._oncoming_since, self._aside_for_walker = None, False
            return False
        if self._oncoming_since is None:
            self._oncoming_since = now
        if now - self._oncoming_since > p.wait:
            return False
        if self._asides < p.aside_tries:
            self._asides += 1
            if self._give_way(now, walker.points, (walker.where, walker.heading)):
                self._aside_for_walker = True
        if not self._aside_for_walker:
            return False
        self._valid_at, self._progress_pose, self._progress_at = now, pose, now
        self.set("cmd_vel", (0.0, 0.0))
        self.feedback_message = (f"giving way to someone walking toward the robot "
                                 f"({np.hypot(*walker.velocity):.1f} m/s)")
        return True

    def _step_aside(self, now: float, way: Any) -> None:
        """Start the controller's step aside for ``way`` (from the next cycle on)."""
        if self._frames is None:
            return
        est = self.get("pose")
        line = self._track.line((est.pose.x, est.pose.y), way.where) if est is not None else None
        if line is None:  # nobody who has walked: a box, or a person standing all along
            return
        self._give_way(now, way.where, line)

    def _give_way(self, now: float, points: Any, line: Any) -> bool:
        """The controller's step aside from ``points`` (map) off ``line`` (origin,
        direction), with the people parameters; whether it found a spot."""
        odo, m2o = self._frames
        p = self.people
        return bool(self.controller.give_way(now, odo, m2o, points, self.get("local_costmap"),
                                             reach=p.aside_reach, room=p.aside_room,
                                             gap=p.pass_gap, blocked=p.aside_blocked,
                                             line=line))

    def _must_settle(self, est: Any, now: float) -> bool:
        """True while a reached goal waits for the estimate refined at rest."""
        if not self.refine_at_rest or getattr(est, "settled", True):
            self._settling_since = None
            return False
        if self._settling_since is None:
            self._settling_since = now
        return now - self._settling_since < self.settle_timeout

    def _fail(self, leg: Any, reason: str) -> Status:
        self.set("cmd_vel", (0.0, 0.0))
        fail_leg(self, leg, reason)
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status != Status.RUNNING:
            self.set("cmd_vel", (0.0, 0.0))
