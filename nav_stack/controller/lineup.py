"""The controller's two modes: DWA on the path, and the straight drive of a tight place.

The long reference robot turns about an axle near its front and trails its body
like a trailer, so a sampling controller swings its rear into the side of a passage
barely wider than the body, or parks its front against a corner the grid path cuts.
:class:`LineUpController` follows the global path with DWA, and where a tight
passage or corner lies ahead (:mod:`nav_stack.approach`) it first drives to the
approach pose before the mouth and turns to face along the axis; then it follows the
axis at ``line_up.speed`` (at most DWA's ``max_vel_x``) until the tail is out of
the passage (on the centre line between the walls the local costmap shows, each
command checked with the footprint over the next 1.5 s of the law in closed loop; it
waits while that would touch something), and DWA takes over again. A corner is driven
the same way: up to it, a turn in place there to face the way out, and out along the
part of it that was checked. A robot that gets no command toward its approach pose for
``patience`` s drives on without lining up, and a drive ends early where the
replanned path leaves its axis. The thresholds are :class:`LineUpParams`, the
profile's ``navigation.navexec.line_up``; those that depend on the robot's size are
margins beside its footprint.

Nav2's split: this is the controller server's work (the path to follow in, a
command out); the tree node that runs it only moves blackboard values
(:mod:`behaviours.follow_path`).

At the goal's position, when the turn in place to the goal's heading would touch
something, the controller plans the rest as a manoeuvre to the goal pose
(:class:`~nav_stack.manoeuvre.ManoeuvrePlanner` with a ``goal``: short moves forward
and back and turns, each checked with the footprint, ending where the pose is taken
or the turn to it is free), searched over a few cycles with the robot held still
and then driven move by move. When none reaches the pose on the local costmap, the
same search on the map alone (``static_map``: what the building allows, without
people or marks) decides: if it finds none either, the step says the goal pose
cannot be taken (``infeasible``) and the leg fails at once with that reason, not
after every recovery; if it finds one, something not on the map is in the way and
the usual patience and recoveries apply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.approach import (
    Approach,
    axis_offsets,
    axis_rollout,
    centre_line,
    find_approach,
    find_pivot,
    follow_axis,
    lined_up,
    prepare_rasters,
)
from navexec.nav_stack.controller.follow import dwa_step
from navexec.nav_stack.dwa.planner import ROTATE_BLOCKED
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.kinematics import arc_pose
from navexec.nav_stack.manoeuvre import ALREADY_THERE, ManoeuvreDrive, ManoeuvrePlanner, primitives

#: Manoeuvres to the goal pose tried per leg before it is called impossible.
POSE_TRIES = 2
#: Batches of that search per cycle, the robot held still (about 8 ms each here).
POSE_SEARCH_BATCHES = 4
#: Heading step (rad) of the footprint checks along a turn in place.
TURN_STEP = 0.03
#: Half the side (m) of the map's square round the goal that the verdict searches
#: (a manoeuvre's moves stay within a metre or two of where they start).
VERDICT_WINDOW = 3.0


@dataclass(frozen=True)
class LineUpParams:
    """The straight drive's thresholds (``navigation.navexec.line_up``; the meanings
    and units are :data:`nav_stack.config.tuning.LINE_UP`'s)."""

    tight_margin: float = 0.12  # m beside the body: less to spare is a tight passage
    corner_margin: float = 0.15  # m beyond the body's reach: a corner rounded nearer is tight
    speed: float = 0.25  # m/s along the axis
    look_ahead: float = 4.0  # m along the path
    patience: float = 3.0  # s without a command toward an approach pose: drive on
    blocked_patience: float = 10.0  # s blocked on the axis: hand back to DWA
    horizon: float = 1.5  # s of the law checked with the footprint per command
    pivot_margin: float = 0.07  # m round the body for the turn at a corner
    exit_margin: float = 0.10  # m past where the rear leaves the passage
    lateral_tolerance: float = 0.03  # m off the axis, still lined up
    heading_tolerance: float = 0.05  # rad off the axis, still lined up

    @classmethod
    def from_section(cls, section: Any) -> LineUpParams:
        """From the profile's ``navexec.line_up`` section (a mapping)."""
        return cls(**{k: section[k] for k in cls.__dataclass_fields__})


@dataclass
class ControlStep:
    """One cycle's outcome: the command, and what the caller should know of it.

    ``mode``: ``"dwa"``, ``"approach"`` (DWA toward an approach pose), ``"axis"``
    (the straight drive), ``"pose"`` (a manoeuvre to the goal pose) or ``"aside"``
    (stepping aside for someone in the way: :meth:`LineUpController.give_way`).
    ``dwa``: the DWA result (None on the axis). ``reached``:
    DWA calls the goal reached. ``reason``: why there was no valid command (None if
    there was one). ``replan``: the controller wants a fresh global plan now (a drive
    has ended). ``moving``: the command counts toward the progress check.
    ``lined_up``: the robot has just reached an approach pose and stands still
    (the drive starts next cycle). ``infeasible``: the goal pose cannot be taken from
    here (``reason`` says why): recovering would not help. ``message``: for the tree's
    feedback.
    """

    cmd: tuple[float, float]
    mode: str
    message: str
    dwa: Any = None
    reached: bool = False
    reason: str | None = None
    replan: bool = False
    moving: bool = False
    lined_up: bool = False
    infeasible: bool = False


@dataclass
class LineUpState:
    """What the controller remembers along one leg (it survives a safe stop)."""

    approach: Approach | None = None
    approach_path: NDArray[np.float64] | None = None
    approach_since: float = -math.inf
    lined_up: list[Approach] = field(default_factory=list)  # driven (or given up) on this leg
    traverse: Approach | None = None
    blocked_since: float | None = None
    pose_search: ManoeuvrePlanner | None = None  # to the goal pose, over several cycles
    pose_drive: ManoeuvreDrive | None = None  # the manoeuvre found, being driven
    pose_tries: int = 0  # manoeuvres to the goal pose started on this leg
    pose_verdict: ManoeuvrePlanner | None = None  # the same search on the map alone
    pose_verdict_why: str = ""  # why the search on the local costmap found none
    aside_search: ManoeuvrePlanner | None = None  # to a spot out of someone's way
    aside_drive: ManoeuvreDrive | None = None
    aside_blocked: float = 1.0  # s the step aside may be blocked before it is given up


class LineUpController:
    """DWA on the global path, with tight passages and corners driven straight.

    ``dwa``: a :class:`~nav_stack.dwa.planner.DWAPlanner`; ``planner``: makes the
    plan to an approach pose (``make_plan(costmap, start, goal)``); ``footprint``
    ``(N, 2)``: the body in base_link, or None for DWA alone; ``params``: the
    thresholds (:class:`LineUpParams`). A place is a tight passage where the path's
    clearance is less than the body's widest half-width plus ``tight_margin``, and a
    corner is tight where the path rounds it within the body's reach plus
    ``corner_margin``. ``resolution`` (m): the global costmap's, to make the
    footprint's rasters for it now rather than at the first passage.
    """

    def __init__(self, dwa: Any, planner: Any, footprint: Any = None,
                 params: LineUpParams | None = None, *,
                 resolution: float | None = None, static_map: Any = None) -> None:
        self.dwa = dwa
        self.planner = planner
        self.static_map = static_map  # Costmap2D of the map alone (map frame), or None
        self.params = p = params or LineUpParams()
        self.footprint = None if footprint is None else np.asarray(footprint, dtype=float)
        self.tight: float | None = None
        # never faster than DWA may drive the robot: a small robot's limit (0.22 m/s)
        # is below the drive's default, and the PLC link would cut v but not ω
        limits = getattr(dwa, "params", None)
        top = [getattr(limits, k, None) for k in ("max_vel_x", "max_vel_trans")]
        top = [float(v) for v in top if isinstance(v, int | float) and v > 0]
        self.speed = min([p.speed, *top])
        if self.footprint is not None:
            fp = self.footprint
            self.tight = float(np.max(np.abs(fp[:, 1]))) + p.tight_margin
            self._tail = float(-np.min(fp[:, 0]))  # base_link to the rear (m)
            self._corner_near = float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) + p.corner_margin
            if resolution is not None:
                prepare_rasters(fp, resolution, p.pivot_margin)
        self.state = LineUpState()
        self.path: NDArray[np.float64] | None = None
        self.events: list[tuple[float, str]] = []  # drained by the caller
        self._static: Any = None  # the footprint checker on static_map
        self._verdict_args: tuple[NDArray, NDArray] = (np.zeros(3), np.zeros(3))
        self._verdict_map: Any = None  # the map round the goal the verdict searches

    # -- the leg ------------------------------------------------------------------

    def reset(self) -> None:
        """A new leg (or a retry after recovery): forget the path and the passages."""
        self.state = LineUpState()
        self.path = None
        self.dwa.reset()

    def resume(self, pause: float) -> None:
        """Go on with the leg after ``pause`` s stopped (a safe stop): the passage drive
        and the passages done stay, the remembered times move on, DWA starts again."""
        s = self.state
        s.approach_since += pause
        if s.blocked_since is not None:
            s.blocked_since += pause
        self.dwa.reset()

    @property
    def display_path(self) -> NDArray[np.float64] | None:
        """The path being followed now: the plan to the approach pose, or the plan."""
        return self.state.approach_path if self.state.approach_path is not None else self.path

    def set_path(self, path: NDArray[np.float64], pose: Pose2D, costmap: Any,
                 now: float) -> None:
        """A new global plan (``map``): follow it, and look for a tight place ahead."""
        self.path = np.asarray(path)
        self.dwa.new_plan()
        self._plan_approach(pose, costmap, now)

    # -- one cycle ----------------------------------------------------------------

    def step(self, now: float, pose: Pose2D, odo: Any, map_to_odom: Pose2D, goal: Pose2D,
             local_costmap: Any) -> ControlStep:
        """One control cycle for the estimate ``pose`` (``map``), the odometry sample
        ``odo`` (``odom``) and the goal (``map``); a path must have been set."""
        s = self.state
        assert self.path is not None, "step() before set_path()"
        if s.aside_search is not None or s.aside_drive is not None:
            out = self._aside(now, odo, local_costmap)
            if out is not None:
                return out
            self.dwa.reset()  # stood aside: a fresh plan from here
            return ControlStep((0.0, 0.0), "aside", "stood aside", replan=True)
        if s.pose_search is not None or s.pose_drive is not None or s.pose_verdict is not None:
            out = self._pose_manoeuvre(now, odo, local_costmap)
            if out is not None:
                return out
        if s.approach is not None and self._lined_up(pose, s.approach):
            self._done_lining_up(now)
        replan = False  # a drive that has just ended wants a fresh plan
        if s.traverse is not None:
            if self._traversing(pose, goal, now):
                return self._drive_axis(odo, map_to_odom, local_costmap, now)
            replan = True
        approaching = s.approach is not None and s.approach_path is not None
        target, path = (s.approach.pose, s.approach_path) if approaching else (goal, self.path)
        res = dwa_step(self.dwa, map_to_odom, odo, path, target, local_costmap)
        mode = "approach" if approaching else "dwa"
        if res.goal_reached and approaching:
            self._done_lining_up(now)
            return ControlStep((0.0, 0.0), mode, "lined up with the passage", res,
                               replan=replan, lined_up=True)
        if res.goal_reached:
            return ControlStep((0.0, 0.0), mode, "goal reached", res, reached=True,
                               replan=replan)
        if res.reason == ROTATE_BLOCKED and not approaching and self.footprint is not None:
            return self._start_pose_manoeuvre(now, odo, map_to_odom, goal, local_costmap, res)
        if res.reason is not None:
            return ControlStep((0.0, 0.0), mode, f"no valid command: {res.reason}", res,
                               reason=res.reason, replan=replan)
        cmd = (float(res.cmd[0]), float(res.cmd[1]))
        return ControlStep(cmd, mode, f"{res.state}: v {cmd[0]:+.2f} w {cmd[1]:+.2f}", res,
                           replan=replan, moving=res.state == "driving")

    def no_command_for(self, seconds: float, now: float, why: str) -> bool:
        """Told that no valid command has come for ``seconds``: toward an approach
        pose, after ``params.patience`` s give up lining up (True: handled)."""
        s = self.state
        if s.approach is None or s.approach_path is None or seconds <= self.params.patience:
            return False
        e = s.approach.entry
        self.events.append((now, f"no lining up for the {s.approach.kind} at "
                                 f"{e[0]:.2f} {e[1]:.2f}: {why}"))
        s.lined_up.append(s.approach)
        s.approach, s.approach_path = None, None
        self.dwa.reset()
        return True

    # -- out of someone's way -----------------------------------------------------

    def give_way(self, now: float, odo: Any, map_to_odom: Pose2D, points: NDArray[np.float64],
                 local: Any, *, reach: float, room: float, gap: float, blocked: float,
                 line: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None) -> bool:
        """Start stepping aside for what is in the way (``points`` (M, 2), map; their
        ``line``: origin and direction in map, or None): a manoeuvre (on the local
        costmap, in ``odom``) to a spot within ``reach`` with more room beside their
        line (:func:`nav_stack.give_way.aside_spots`), given up when its next move has
        been blocked ``blocked`` s (someone walking on into the room it was making:
        the caller may search again from there). False when there is no such spot, or
        the robot is already stepping aside."""
        s = self.state
        if self.footprint is None or s.aside_search is not None or s.aside_drive is not None:
            return False
        from navexec.nav_stack.give_way import aside_spots

        checker = self.dwa.checker
        checker.prepare(local)
        start = odo.pose.as_array()
        to_odom = map_to_odom.inverse()
        pts = to_odom.transform_points(np.asarray(points, dtype=float))
        if line is not None:
            line = (to_odom.transform_points(np.asarray(line[0], dtype=float)),
                    to_odom.rotate_vectors(np.asarray(line[1], dtype=float)))
        spots = aside_spots(start, pts, self.footprint, checker.costs, reach=reach,
                            room=room, gap=gap, line=line)
        if not len(spots):
            return False
        # at the robot's own speeds: someone is walking toward it
        turn = min(1.0, float(getattr(self.dwa.params, "max_vel_theta", 1.0)))
        search = ManoeuvrePlanner(start, np.zeros((0, 3)), checker.costs, lateral=0.05,
                                  heading=math.pi, goal=spots,
                                  moves=primitives(speed=self.speed, turn_speed=turn))
        if search.done:
            return False
        s.aside_search, s.aside_blocked = search, blocked
        self.events.append((now, f"stepping aside for what is in the way: {len(spots)} "
                                 "spots with room beside its line"))
        return True

    def _aside(self, now: float, odo: Any, local: Any) -> ControlStep | None:
        """One cycle of the search or the drive to the spot aside; None when over."""
        s = self.state
        if s.aside_search is not None:
            search = s.aside_search
            if not search.step(POSE_SEARCH_BATCHES):
                return ControlStep((0.0, 0.0), "aside", "searching a way aside")
            s.aside_search = None
            if search.result is None:
                self.events.append((now, f"no way aside: {search.reason}"))
                return None
            self.events.append((now, f"stepping aside: {search.result.describe()}"))
            s.aside_drive = ManoeuvreDrive(search.result, odo.pose, now)
        assert s.aside_drive is not None
        state, cmd = self._drive(s.aside_drive, now, odo, local, s.aside_blocked)
        if state == "over":
            s.aside_drive = None
            return None
        if state == "blocked":
            return ControlStep((0.0, 0.0), "aside", "stepping aside: blocked, waiting")
        return ControlStep(cmd, "aside", f"stepping aside: v {cmd[0]:+.2f} w {cmd[1]:+.2f}")

    def _drive(self, drive: ManoeuvreDrive, now: float, odo: Any, local: Any,
               patience: float) -> tuple[str, tuple[float, float]]:
        """One cycle of a manoeuvre's drive on the local costmap: its state and
        command, ``"over"`` when done, overdue, or blocked ``patience`` s."""
        checker = self.dwa.checker
        checker.prepare(local)
        state, cmd = drive.step(odo.pose, now, checker.costs)
        overdue = now - drive.t0 > 2.0 * drive.duration + 10.0
        if state == "done" or overdue or (
                state == "blocked" and now - drive.blocked_since > patience):
            return "over", (0.0, 0.0)
        return state, cmd

    @property
    def giving_way(self) -> bool:
        """Whether the robot is stepping aside (searching or driving)."""
        return self.state.aside_search is not None or self.state.aside_drive is not None

    # -- the goal pose ------------------------------------------------------------

    def _start_pose_manoeuvre(self, now: float, odo: Any, map_to_odom: Pose2D, goal: Pose2D,
                              local: Any, res: Any) -> ControlStep:
        """The turn in place to the goal's heading is blocked: search a manoeuvre to
        the goal pose (in ``odom``, on the local costmap), at most ``POSE_TRIES`` per leg."""
        s = self.state
        if s.pose_tries >= POSE_TRIES:  # patience and the recoveries take it from here
            why = f"{ROTATE_BLOCKED} (a manoeuvre to the goal pose tried {POSE_TRIES} times)"
            return ControlStep((0.0, 0.0), "pose", f"no valid command: {why}", res,
                               reason=ROTATE_BLOCKED)
        s.pose_tries += 1
        checker = self.dwa.checker
        checker.prepare(local)
        search = self._pose_search(odo.pose.as_array(), (map_to_odom.inverse() @ goal).as_array(),
                                   checker.costs)
        if self.static_map is not None:  # the verdict's start and goal, in map
            self._verdict_args = ((map_to_odom @ odo.pose).as_array(), goal.as_array())
        if search.done:  # touching already, or there
            s.pose_search = None
            why = search.reason or "no manoeuvre needed"
            return ControlStep((0.0, 0.0), "pose", f"no valid command: {ROTATE_BLOCKED} "
                               f"({why})", res, reason=ROTATE_BLOCKED)
        s.pose_search = search
        self.events.append((now, "the turn to the goal heading is blocked: searching a "
                                 "manoeuvre to the goal pose"))
        return ControlStep((0.0, 0.0), "pose", "searching a manoeuvre to the goal pose", res)

    def _pose_search(self, start: NDArray[np.float64], goal: NDArray[np.float64],
                     costs: Any) -> ManoeuvrePlanner:
        p = self.dwa.params
        return ManoeuvrePlanner(start, np.zeros((0, 3)), costs, lateral=p.xy_goal_tolerance,
                                heading=p.yaw_goal_tolerance, goal=goal,
                                turn_free=_turn_free(costs))

    def _pose_manoeuvre(self, now: float, odo: Any, local: Any) -> ControlStep | None:
        """One cycle of the search or the drive to the goal pose; None when it is over
        and DWA takes the goal again."""
        s = self.state
        if s.pose_verdict is not None:
            return self._pose_verdict(now)
        if s.pose_search is not None:
            search = s.pose_search
            if not search.step(POSE_SEARCH_BATCHES):
                return ControlStep((0.0, 0.0), "pose", "searching a manoeuvre to the goal pose")
            s.pose_search = None
            if search.result is None:
                return self._no_pose_manoeuvre(now, search.reason or "none found")
            self.events.append((now, f"manoeuvre to the goal pose: {search.result.describe()}"))
            s.pose_drive = ManoeuvreDrive(search.result, odo.pose, now)
        assert s.pose_drive is not None
        state, cmd = self._drive(s.pose_drive, now, odo, local, self.params.blocked_patience)
        if state == "over":
            s.pose_drive = None
            self.dwa.reset()
            return None
        if state == "blocked":
            return ControlStep((0.0, 0.0), "pose", "manoeuvre to the goal pose: blocked, waiting")
        return ControlStep(cmd, "pose", f"manoeuvre to the goal pose: v {cmd[0]:+.2f} "
                                        f"w {cmd[1]:+.2f}", moving=True)

    def _no_pose_manoeuvre(self, now: float, why: str) -> ControlStep:
        """No manoeuvre to the goal pose on the local costmap: ask the map alone."""
        s = self.state
        if self.static_map is None:
            msg = f"no valid command: {ROTATE_BLOCKED} (no manoeuvre to the goal pose: {why})"
            return ControlStep((0.0, 0.0), "pose", msg, reason=ROTATE_BLOCKED)
        start, goal = self._verdict_args
        self._verdict_map = _window(self.static_map, goal[:2], VERDICT_WINDOW)
        checker = self._static_checker()
        checker.prepare(self._verdict_map)
        if checker.costs(goal[None])[0] < 0.0:
            return self._infeasible(now, "the body at the goal pose would touch the map's "
                                         "walls or unknown space")
        s.pose_verdict = self._pose_search(start, goal, checker.costs)
        s.pose_verdict_why = why
        return self._pose_verdict(now)

    def _pose_verdict(self, now: float) -> ControlStep:
        """One cycle of the search on the map alone: none there either, the pose cannot
        be taken; one there, something the map lacks is in the way."""
        s = self.state
        verdict = s.pose_verdict
        assert verdict is not None
        self._static_checker().prepare(self._verdict_map)
        if not verdict.step(POSE_SEARCH_BATCHES):
            return ControlStep((0.0, 0.0), "pose", "checking the goal pose on the map")
        s.pose_verdict = None
        if verdict.result is None and verdict.reason != ALREADY_THERE:
            return self._infeasible(now, f"{verdict.reason} on the map")
        msg = (f"no valid command: {ROTATE_BLOCKED} (something not on the map is in the way "
               f"of a manoeuvre to the goal pose: {s.pose_verdict_why})")
        return ControlStep((0.0, 0.0), "pose", msg, reason=ROTATE_BLOCKED)

    def _infeasible(self, now: float, why: str) -> ControlStep:
        msg = f"the goal pose cannot be taken: {why}"
        self.events.append((now, msg))
        return ControlStep((0.0, 0.0), "pose", msg, reason=msg, infeasible=True)

    def _static_checker(self) -> Any:
        """A footprint checker like DWA's, at the map's resolution (made once)."""
        from navexec.nav_stack.footprint_check import FootprintChecker

        res = self.static_map.resolution
        if self._static is None or self._static.resolution != res:
            self._static = FootprintChecker(self.dwa.checker.footprint, res)
        return self._static

    # -- lining up ----------------------------------------------------------------

    def _plan_approach(self, pose: Pose2D, costmap: Any, now: float) -> None:
        """On a new plan: the approach pose of a tight passage or corner ahead, and a
        plan to it (none when the robot is lined up already, then it drives it from
        where it is; none if it lined up for it before). One found is kept while the
        new path still passes its mouth or corner (near a corner its incoming leg is
        too short to find it again); a passage's takes the axis of the new path when
        that finds the same mouth along another axis."""
        s = self.state
        s.approach_path = None
        if self.footprint is None:
            return
        path = self.path
        a = s.approach
        # a corner's path from a pose the controller has swung wide of it may round it
        # half a metre off: still the same corner
        keep = 1.0 if a is not None and a.kind == "corner" else 0.3
        if a is not None and not np.any(
            np.hypot(path[:, 0] - a.entry[0], path[:, 1] - a.entry[1]) < keep
        ):
            a = None
        fp = self.footprint
        if a is not None and a.kind == "passage":
            # the same mouth (within keep) on the new path along another axis: the axis
            # came from a path bent round marks since cleared (a cart just gone), so
            # take the new one
            fresh = self._find_approach(path, costmap)
            if (fresh is not None and math.dist(fresh.entry, a.entry) < keep
                    and abs(angle_diff(fresh.pose.theta, a.pose.theta)) > 0.15):
                a = fresh
        if a is None:
            a = self._find_approach(path, costmap)
            if a is None:  # a tight corner: up to it, turn there, out straight
                a = find_pivot(path, costmap, fp, near=self._corner_near,
                               horizon=self.params.look_ahead, margin=self.params.pivot_margin)
        if a is None or any(same_passage(a, done) for done in s.lined_up):
            s.approach = None
            return
        if a is not s.approach:
            s.approach, s.approach_since = a, now
            self.dwa.reset()
        if self._lined_up(pose, a):  # drive it from here (step() starts the drive)
            return
        res = self.planner.make_plan(costmap, pose, a.pose)
        if res.found:
            s.approach_path = res.path
        else:
            s.approach = None

    def _find_approach(self, path: NDArray[np.float64], costmap: Any) -> Approach | None:
        return find_approach(path, costmap, self.footprint, tight=self.tight,
                             horizon=self.params.look_ahead)

    def _lined_up(self, pose: Pose2D, a: Approach) -> bool:
        p = self.params
        return lined_up(pose, a, lateral=p.lateral_tolerance, heading=p.heading_tolerance)

    def _done_lining_up(self, now: float) -> None:
        """The robot stands on the passage's axis: drive it."""
        s = self.state
        assert s.approach is not None
        e = s.approach.entry
        self.events.append((now, f"lined up for the {s.approach.kind} at {e[0]:.2f} "
                                 f"{e[1]:.2f} ({now - s.approach_since:.1f} s)"))
        s.lined_up.append(s.approach)
        s.traverse, s.blocked_since = s.approach, None
        s.approach, s.approach_path = None, None

    # -- the straight drive -------------------------------------------------------

    def _traversing(self, pose: Pose2D, goal: Pose2D, now: float) -> bool:
        """Whether the drive goes on: until the tail is out of a passage's straight
        part (a corner: to the end of its way out), or 0.3 m before a goal on the
        axis, or after ``params.blocked_patience`` s blocked."""
        s = self.state
        a = s.traverse
        assert a is not None
        # a passage: until the tail is out; a corner: to the end of the way out that
        # find_pivot checked (beyond it the leg may run along a wall)
        end = a.length + (self._tail + self.params.exit_margin if a.kind == "passage" else 0.0)
        g_along, g_across, _ = axis_offsets(goal, a)
        if abs(g_across) < 0.3 and g_along < end + 0.3:
            end = g_along - 0.3
        along, _, _ = axis_offsets(pose, a)
        blocked = (s.blocked_since is not None
                   and now - s.blocked_since > self.params.blocked_patience)
        if along < end and not blocked and not self._path_leaves_axis(a, along):
            return True
        s.traverse = None
        self.dwa.reset()
        return False

    def _path_leaves_axis(self, a: Approach, along: float) -> bool:
        """Whether the path replanned since the drive began strays more than 0.25 m
        from its axis within the next metre (a corner found on an older path, whose
        new path from the corner goes another way: driving on along the old leg would
        take the robot off it)."""
        if self.path is None:
            return False
        al, ac = a.pose.inverse().transform_points(self.path[:, :2]).T
        ahead = (al > along + 0.1) & (al < along + 1.0)
        return bool(ahead.any() and np.abs(ac[ahead]).max() > 0.25)

    def _drive_axis(self, odo: Any, map_to_odom: Pose2D, local: Any, now: float) -> ControlStep:
        """One cycle of the drive, on the centre line between the walls as the local
        costmap shows them where it can (:func:`centre_line`; the map's axis
        otherwise), checked with the footprint on the local costmap: the line-following
        law driven in closed loop over the next ``params.horizon`` s, else straight on
        for as long, else wait."""
        s = self.state
        a = s.traverse
        assert a is not None
        o2m = map_to_odom.inverse()
        axis = o2m @ a.pose  # the map's axis, in odom
        by_map = Approach(axis, (axis.x, axis.y), -1)
        seen = centre_line(local, odo.pose, axis.theta)
        # not this passage's walls (a corner's way out is a straight leg fitted to the
        # grid path: up to 0.2 m beside the corridor's centre line)
        if seen is not None and abs(axis_offsets(seen.pose, by_map)[1]) > 0.25:
            seen = None
        line = seen or by_map
        v, w = follow_axis(odo.pose, line, self.speed)
        checker = self.dwa.checker
        checker.prepare(local)
        horizon = self.params.horizon
        ahead = axis_rollout(odo.pose, line, v, horizon)
        straight = arc_pose(v, 0.0, np.arange(0.1, horizon + 0.01, 0.1),
                            (odo.pose.x, odo.pose.y, odo.pose.theta))
        cmd = (0.0, 0.0)
        for c, poses in (((v, w), ahead), ((v, 0.0), straight)):
            if not checker.collides(poses).any():
                cmd = c
                break
        s.blocked_since = None if cmd[0] else (s.blocked_since or now)
        by = "walls" if seen is not None else "map"
        msg = (f"passage ({by}): v {cmd[0]:+.2f} w {cmd[1]:+.2f}" if cmd[0]
               else "passage: blocked ahead, waiting")
        return ControlStep(cmd, "axis", msg)


def same_passage(a: Approach, done: Approach) -> bool:
    """Whether ``a`` starts in the passage ``done`` was lined up for: its mouth on that
    axis, between that mouth and the end of its straight part (a lidar mark or a
    person makes the clearance dip back under the threshold inside a passage)."""
    along, across, _ = axis_offsets(Pose2D(a.entry[0], a.entry[1], 0.0), done)
    return abs(across) < 0.15 and done.mouth - 0.5 <= along <= done.length + 0.5


def _turn_free(costs: Any) -> Any:
    """``turn_free(poses (K, 3), heading)``: whether each pose may turn in place to
    ``heading`` with its footprint clear all the way (checked every ``TURN_STEP``)."""

    def free(poses: NDArray[np.float64], heading: float) -> NDArray[np.bool_]:
        err = angle_diff(heading, poses[:, 2])
        n = max(2, int(np.ceil(np.max(np.abs(err)) / TURN_STEP)) + 1)
        frac = np.linspace(0.0, 1.0, n)
        sweep = np.repeat(poses[:, None, :], n, axis=1)
        sweep[:, :, 2] = poses[:, None, 2] + err[:, None] * frac[None, :]
        return np.all(costs(sweep.reshape(-1, 3)).reshape(len(poses), n) >= 0.0, axis=1)

    return free


def _window(costmap: Any, centre: Any, half: float) -> Any:
    """The part of ``costmap`` within ``half`` m of ``centre`` (a square), as a costmap."""
    from navexec.nav_stack.costmap.grid import Costmap2D

    res, (ox, oy) = costmap.resolution, costmap.origin
    h, w = costmap.data.shape
    c0 = int(np.clip(np.floor((centre[0] - half - ox) / res), 0, w))
    c1 = int(np.clip(np.ceil((centre[0] + half - ox) / res), 0, w))
    r0 = int(np.clip(np.floor((centre[1] - half - oy) / res), 0, h))
    r1 = int(np.clip(np.ceil((centre[1] + half - oy) / res), 0, h))
    data = np.ascontiguousarray(costmap.data[r0:max(r1, r0 + 1), c0:max(c1, c0 + 1)])
    return Costmap2D(data, res, (ox + c0 * res, oy + r0 * res), costmap.frame_id)
