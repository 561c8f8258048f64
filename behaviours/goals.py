"""Goals: fetch the next goal from a QR code or the mission, and close each leg.

A goal code's frame is resolved at the moment it was read: ``base_link`` relative
to where the robot was then, ``odom`` through the ``map`` → ``odom`` transform,
``map`` as it is. Only a text different from the last one acted on is a new goal.
Malformed texts, and goals off the map (:func:`nav_stack.bounds.outside_map`), are
ignored with a warning (once per text): a code on the floor can say anything.

When no goal code can be read at a goal — the camera sees little of the floor, so a
code is often only partly in view (``mission.md``, limitation 4) — the robot
creeps forwards and back and turns a little, within ``search_distance``, until it
reads one.
"""

from __future__ import annotations

import logging
import math

import py_trees
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour, StepTimer, mission_state, report_once
from navexec.behaviours.blackboard import Goal, LegRecord, MissionState
from navexec.nav_stack.bounds import outside_map
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.qr import QrGoal

log = logging.getLogger(__name__)

# Search moves relative to where the search began: (forward m, turn rad).
SEARCH_PATTERN = ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.0), (0.0, 0.35), (0.0, -0.35), (0.0, 0.0),
                  (0.5, 0.35), (0.5, -0.35), (-0.5, 0.0))


def goal_to_map(goal: QrGoal, m2o: Pose2D | None, odom_at_read: Pose2D | None) -> Pose2D:
    """A goal code's pose in ``map``, resolved with the transforms at read time."""
    local = Pose2D(goal.x, goal.y, goal.theta)
    if goal.frame == "map":
        return local
    if m2o is None:
        raise ValueError(f"goal in {goal.frame} needs the map -> odom transform")
    if goal.frame == "odom":
        return m2o @ local
    if odom_at_read is None:
        raise ValueError("goal in base_link needs the robot's odometry when it was read")
    return m2o @ odom_at_read @ local


def _off_map(localiser, pose: Pose2D) -> str | None:
    """Why a goal cannot be driven to: it lies off the localiser's map (None: it can)."""
    grid = getattr(localiser, "grid", None)
    return None if grid is None else outside_map(pose.x, pose.y, grid, "the goal")


class FetchGoal(NavBehaviour):
    """Take the next goal from a code (``source`` "floor" or "shown").

    SUCCESS when a goal is set (or one is already pending); FAILURE after
    ``timeout`` s without a new goal code (the reason goes into the mission state).

    Blackboard Variables: reads ``now``, ``detections``, ``odometry``; writes
    ``current_goal``, ``cmd_vel``, ``mission``.
    """

    READS = ("now", "detections", "odometry")
    WRITES = ("current_goal", "cmd_vel", "mission")

    def __init__(self, localiser, source: str = "floor", timeout: float = 30.0,
                 search_distance: float = 0.25, search: bool = True,
                 name: str | None = None) -> None:
        super().__init__(name or f"FetchGoal({source})")
        self.localiser = localiser
        self.source = source
        self.timeout = timeout
        self.search_distance = search_distance
        self.search = search and source == "floor"
        self._timer = StepTimer()  # a safe stop neither restarts the timeout nor the search
        self._anchor = None
        self._step = 0
        self._warned: set[str] = set()

    def terminate(self, new_status: Status) -> None:
        if new_status in (Status.SUCCESS, Status.FAILURE):  # the next fetch starts afresh
            self._timer.finish()
            self._anchor = None
            self._step = 0

    def update(self) -> Status:
        m = mission_state(self)
        if self.get("current_goal") is not None:
            return Status.SUCCESS
        now = self.get("now", 0.0)
        elapsed = self._timer.elapsed(m, now)
        m.phase = f"fetching goal ({self.source})"
        for s in self.get("detections", []) or []:
            r = s.reading
            if r.value is None:
                report_once(self._warned, m, now, r.text,
                            f"ignored QR text {r.text!r}: {r.error}")
                continue
            if r.kind != "goal" or r.text == m.last_goal_text:
                continue
            try:
                pose = goal_to_map(r.value, self.localiser.map_to_odom(), s.odom_at_read)
            except ValueError as exc:
                log.warning("goal code %r: %s", r.text, exc)
                continue
            off = _off_map(self.localiser, pose)
            if off:
                report_once(self._warned, m, now, r.text,
                            f"ignored goal code {r.text!r}: {off}")
                continue
            goal = Goal(pose, self.source, r.text, s.stamp, len(m.legs))
            self.set("current_goal", goal)
            self.set("cmd_vel", (0.0, 0.0))
            m.last_goal_text = r.text
            m.events.append((now, f"goal {pose.x:.2f} {pose.y:.2f} {pose.theta:.2f} from "
                                  f"{self.source} code {r.text!r}"))
            self.feedback_message = f"goal from {r.text!r}"
            return Status.SUCCESS
        if elapsed > self.timeout:
            self.set("cmd_vel", (0.0, 0.0))
            m.reason = f"no new goal code ({self.source}) within {self.timeout:.0f} s"
            self.feedback_message = m.reason
            return Status.FAILURE
        self.set("cmd_vel", self._search(elapsed) if self.search else (0.0, 0.0))
        return Status.RUNNING

    def _search(self, elapsed: float) -> tuple[float, float]:
        """Creep and turn through :data:`SEARCH_PATTERN` around the arrival pose,
        ``elapsed`` s into the fetch."""
        odo = self.get("odometry")
        if odo is None or elapsed < 1.5:  # give the still camera a chance first
            return (0.0, 0.0)
        if self._anchor is None:
            self._anchor = odo.pose
            self.feedback_message = "goal code not readable: searching around the goal"
        fwd, turn = SEARCH_PATTERN[self._step % len(SEARCH_PATTERN)]
        target = self._anchor @ Pose2D(fwd * self.search_distance, 0.0, turn)
        rel = odo.pose.between(target)
        dist, dth = rel.x, math.atan2(math.sin(rel.theta), math.cos(rel.theta))
        if abs(dist) < 0.01 and abs(dth) < 0.03:
            self._step += 1
            return (0.0, 0.0)
        if abs(dist) >= 0.01:
            return (math.copysign(min(0.05, 0.5 * abs(dist) + 0.01), dist), 0.0)
        return (0.0, math.copysign(min(0.2, abs(dth) + 0.05), dth))


class SetGoal(NavBehaviour):
    """Set a fixed goal from the mission (``frame`` map, odom or base_link).

    Blackboard Variables: reads ``now``, ``pose``, ``odometry``; writes
    ``current_goal``, ``mission``.
    """

    READS = ("now", "pose", "odometry")
    WRITES = ("current_goal", "mission")

    def __init__(self, localiser, pose: tuple[float, float, float], frame: str = "map",
                 source: str = "mission", name: str | None = None) -> None:
        super().__init__(name or f"SetGoal({pose[0]:g}, {pose[1]:g}, {frame})")
        self.localiser = localiser
        self.pose = Pose2D(*pose)
        self.frame = frame
        self.source = source
        self._done = False

    def initialise(self) -> None:
        self._done = False

    def update(self) -> Status:
        if self.get("current_goal") is not None:
            return Status.SUCCESS
        m = mission_state(self)
        odo = self.get("odometry")
        qr = QrGoal(self.pose.x, self.pose.y, self.pose.theta, self.frame)
        try:
            pose = goal_to_map(qr, self.localiser.map_to_odom(), odo.pose if odo else None)
        except ValueError as exc:
            m.reason = f"cannot set goal: {exc}"
            return Status.FAILURE
        off = _off_map(self.localiser, pose)
        if off:
            m.reason = f"cannot set goal: {off}"
            return Status.FAILURE
        self.set("current_goal", Goal(pose, self.source, "", self.get("now", 0.0), len(m.legs)))
        return Status.SUCCESS


class CompleteLeg(NavBehaviour):
    """Close the leg just driven and decide whether the tour is over.

    ``until``: "return_to_start" (the goal is where the tour began, within
    ``tolerance``), "legs" (after ``legs`` legs), "no_more_codes" (decided by
    FetchGoal timing out), or None (a single goal).

    Blackboard Variables: reads ``now``; writes ``current_goal``, ``mission``.
    """

    READS = ("now",)
    WRITES = ("current_goal", "mission")

    def __init__(self, until: str | None = None, legs: int = 4, tolerance: float = 0.3,
                 name: str = "CompleteLeg") -> None:
        super().__init__(name)
        self.until = until
        self.legs = legs
        self.tolerance = tolerance

    def update(self) -> Status:
        m = mission_state(self)
        goal = self.get("current_goal")
        self.set("current_goal", None)
        done = sum(1 for leg in m.legs if leg.reached)
        back = (
            goal is not None
            and m.start_pose is not None
            and goal.pose.distance_to(m.start_pose) <= self.tolerance
        )
        if (self.until == "legs" and done >= self.legs) or (
            self.until == "return_to_start" and back and done >= 2
        ):
            m.tour_done = True
        return Status.SUCCESS


class RepeatUntilTourDone(py_trees.decorators.Decorator):
    """Run the child again and again until the mission's tour is done.

    A child failure ends the loop with FAILURE, unless the tour is already done
    (``until: no_more_codes`` ends with a goal code that never comes).
    """

    def __init__(self, child: py_trees.behaviour.Behaviour, until: str,
                 name: str = "RepeatUntilTourDone") -> None:
        super().__init__(name=name, child=child)
        self.until = until
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key("mission", access=py_trees.common.Access.WRITE)

    def _state(self) -> MissionState:
        try:
            return self.bb.get("mission")
        except KeyError:
            m = MissionState()
            self.bb.set("mission", m)
            return m

    def tick(self):
        """Check for the end of the tour before ticking the child (a decorator ticks
        its child first), so a finished tour starts no new leg."""
        if self._state().tour_done:
            if self.decorated.status == Status.RUNNING:
                self.decorated.stop(Status.INVALID)
            self.status = Status.SUCCESS
            yield self
            return
        yield from super().tick()

    def update(self) -> Status:
        m = self._state()
        if m.tour_done:
            return Status.SUCCESS
        status = self.decorated.status
        if status == Status.SUCCESS:
            return Status.SUCCESS if m.tour_done else Status.RUNNING
        if status == Status.FAILURE:
            if self.until == "no_more_codes" and any(leg.reached for leg in m.legs):
                m.tour_done = True
                m.reason = None
                return Status.SUCCESS
            return Status.FAILURE
        return Status.RUNNING


__all__ = ["CompleteLeg", "FetchGoal", "LegRecord", "RepeatUntilTourDone", "SetGoal"]
