"""Recovery: what to try when navigation fails, in the mission's order and budget.

Each call of :class:`Recover` runs the next recovery in the policy's list, once:
clear the costmaps outside a radius (an obstacle that has gone may still be
remembered), spin 90° or 360° in place (to look around), back up, wait (a person
may walk away), manoeuvre out of a pinch (a searched sequence of short forward,
reverse and turning moves that puts the long body back on the global path past
the place it stuck, :mod:`nav_stack.manoeuvre`), or drive to the reachable point
closest to the goal and look around there (``mission.md``, limitation 2). After a
recovery that moved the robot it stands still (up to ``SETTLE_TIME``) until the
localiser has refined its estimate against the map at rest: a spin spreads AMCL's
particles by centimetres, and the next move is often past the corner that stopped
it. It returns SUCCESS when the recovery has run, so navigation is tried again, and
FAILURE when the budget for this goal is spent — then the mission fails with the reason.

Blackboard Variables: reads ``now``, ``odometry``, ``pose``, ``current_goal``,
``global_costmap``, ``local_costmap``; writes ``cmd_vel``, ``dwa``, ``mission`` and
``path`` (a manoeuvre's poses in ``map``, for display).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from py_trees.common import Status

from behaviours.base import NavBehaviour, mission_state
from nav_stack.controller.follow import dwa_step
from nav_stack.geometry import angle_diff
from nav_stack.kinematics import arc_pose

log = logging.getLogger(__name__)

#: How far out the cells a robot stuck touching stands on may be left (m): the moves
#: of a manoeuvre may leave them, never go deeper (:mod:`nav_stack.dwa.escape`).
ESCAPE_MARGIN = 0.05

#: Recoveries that move the robot; after them it stands still for up to
#: ``SETTLE_TIME`` seconds until the estimate is refined against the map.
MOVES = ("spin_90", "spin_360", "back_up", "manoeuvre", "closest_reachable")
SETTLE_TIME = 2.0

#: Batches of the manoeuvre search run per tick (:meth:`ManoeuvrePlanner.step`; about
#: 8 ms each here), the robot held still meanwhile: the worst case, its whole
#: ``max_nodes`` (``manoeuvre.dead_end`` in ``navexec bench``), is spread over about
#: 11 ticks instead of stalling one.
SEARCH_BATCHES = 4


class Recover(NavBehaviour):
    """Run the next recovery of ``policy`` (an :class:`executive.mission.RecoveryPolicy`)."""

    READS = ("now", "odometry", "pose", "current_goal", "global_costmap", "local_costmap")
    WRITES = ("cmd_vel", "dwa", "mission", "path")

    def __init__(self, policy, local_costmap, global_costmap, planner=None, checker=None,
                 dwa=None, name: str = "Recover") -> None:
        super().__init__(name)
        self.checker = checker  # a nav_stack.footprint_check.FootprintChecker, or None
        self._sign = 1.0
        self.policy = policy
        self.local = local_costmap
        self.global_ = global_costmap
        self.planner = planner
        self.dwa = dwa  # a DWAPlanner, to drive to the closest reachable point
        self._target = None  # closest_reachable: where to, the path, and the phase
        self._path = None
        self._best = None  # (distance left, when) of the last progress
        self._phase = "look"
        self._kind: str | None = None
        self._t0 = 0.0
        self._start = None
        self._turned = 0.0
        self._last_th = 0.0
        self._global_checker = None  # the footprint on the global costmap (manoeuvre)
        self._guard = None
        self._manoeuvre = None  # manoeuvre: the moves, which one, where it began
        self._move = 0
        self._move_start = None
        self._blocked_since = None
        self._settle_until: float | None = None  # holding still after a move, until then
        self._still = False  # the recovery ended without moving the robot
        self._search = None  # manoeuvre: the search while it runs, over several ticks
        self._to_map = None

    def _used(self, m, goal) -> list[str]:
        if not m.legs:
            return []
        leg = m.legs[-1]
        return leg.recoveries if goal is not None and leg.goal == goal.pose else []

    def initialise(self) -> None:
        self._kind = None
        self._settle_until = None
        self._search = None

    def update(self) -> Status:
        m = mission_state(self)
        now = self.get("now", 0.0)
        goal = self.get("current_goal")
        odo = self.get("odometry")
        if self._kind is None:
            used = self._used(m, goal)
            order = [k for k in self.policy.behaviours if k != "code_search"]
            if len(used) >= self.policy.budget or not order:
                reason = (f"gave up after {len(used)} recoveries "
                          f"({', '.join(used) or 'none allowed'})")
                prev = m.reason or (m.legs[-1].reason if m.legs else None)
                m.reason = f"{prev}; {reason}" if prev else reason
                self.set("cmd_vel", (0.0, 0.0))
                self.feedback_message = m.reason
                return Status.FAILURE
            self._kind = order[len(used) % len(order)]
            used.append(self._kind)
            m.recoveries.append((now, self._kind))
            m.events.append((now, f"recovery {len(used)}/{self.policy.budget}: {self._kind}"))
            log.warning("navigation failed (%s): recovery %s", m.reason, self._kind)
            self._t0, self._still, self._search = now, False, None
            self._start = odo.pose if odo else None
            self._turned = 0.0
            self._last_th = odo.pose.theta if odo else 0.0
            m.phase = f"recovering: {self._kind}"
            if self._kind == "closest_reachable":
                self._plan_closest(goal, m, now)
            if self._kind == "manoeuvre":
                room = self._plan_manoeuvre(goal, odo, m, now)
            else:
                room = None if self._phase == "drive" else self._room(self._kind, odo)
            if room is not None:  # the long robot cannot do this move here: skip it
                self._skipped(m, now, room)
                self.set("cmd_vel", (0.0, 0.0))
                self._kind = None
                return Status.SUCCESS
        if self._settle_until is None:
            if not self._run(self._kind, now, odo):
                return Status.RUNNING
            self.set("cmd_vel", (0.0, 0.0))
            if self._kind not in MOVES or self._still:
                self._kind = None
                return Status.SUCCESS
            self._settle_until = now + SETTLE_TIME
        # Hold still until the localiser has refined the estimate at rest: a spin or a
        # back-up spreads AMCL's particles by centimetres, and the next move near a
        # corner needs the pose, not the spread.
        self.set("cmd_vel", (0.0, 0.0))
        est = self.get("pose")
        if now < self._settle_until and not getattr(est, "settled", True):
            return Status.RUNNING
        self._settle_until = None
        self._kind = None
        return Status.SUCCESS

    def _skipped(self, m, now: float, why: str) -> None:
        """Record that this recovery could not run here, and why."""
        m.events.append((now, f"recovery {self._kind} skipped: {why}"))
        log.warning("recovery %s skipped: %s", self._kind, why)

    def _run(self, kind: str, now: float, odo) -> bool:
        p = self.policy
        elapsed = now - self._t0
        if kind == "clear_costmap":
            pose = odo.pose if odo else None
            if pose is not None:
                self.local.clear_outside(p.clear_radius, (pose.x, pose.y))
            est = self.get("pose")
            if est is not None:
                self.global_.clear_outside(p.clear_radius, (est.pose.x, est.pose.y))
            return True
        if kind == "wait":
            self.set("cmd_vel", (0.0, 0.0))
            return elapsed >= p.wait_time
        if odo is None:
            return elapsed > 5.0
        if kind in ("spin_90", "spin_360"):
            target = math.pi / 2 if kind == "spin_90" else 2 * math.pi
            self._turned += abs(float(angle_diff(odo.pose.theta, self._last_th)))
            self._last_th = odo.pose.theta
            if self._turned >= target - 0.05 or elapsed > target / p.spin_speed * 2 + 5:
                return True
            self.set("cmd_vel", (0.0, self._sign * p.spin_speed))
            return False
        if kind == "back_up":
            moved = odo.pose.distance_to(self._start) if self._start else 0.0
            if moved >= p.backup_distance or elapsed > p.backup_distance / p.backup_speed * 2 + 3:
                return True
            self.set("cmd_vel", (-p.backup_speed, 0.0))
            return False
        if kind == "closest_reachable":
            return self._closest_reachable(now, odo, elapsed)
        if kind == "manoeuvre":
            if self._search is not None:
                found = self._searched(now, odo)
                if found is None:
                    return False
                if not found:
                    self._still = True  # nothing moved: no need to settle
                    return True
                elapsed = 0.0
            return self._drive_manoeuvre(now, odo, elapsed)
        return True

    def _plan_manoeuvre(self, goal, odo, m, now: float) -> str | None:
        """Search a manoeuvre back onto a fresh global path, in ``odom``, with the
        footprint checked on both costmaps (the local one sees people now; the global
        one keeps what the rolling window has not seen or has forgotten); the reason
        when none."""
        from nav_stack.dwa.escape import EscapeGuard
        from nav_stack.footprint_check import FootprintChecker
        from nav_stack.geometry import compose_arrays
        from nav_stack.manoeuvre import ManoeuvrePlanner

        self._manoeuvre = None
        est, cm = self.get("pose"), self.get("global_costmap")
        if (goal is None or est is None or cm is None or odo is None or self.planner is None
                or self.checker is None):
            return "no pose, goal, costmap or planner"
        plan = self.planner.make_plan(cm, est.pose, goal.pose)
        if not plan.found:
            return f"no global plan: {plan.reason}"
        m2o = est.pose.compose(odo.pose.inverse())
        o2m = m2o.inverse()
        path = compose_arrays(o2m.as_array(), np.asarray(plan.path)[:, :3])
        path[-1, 2] = (o2m @ goal.pose).theta
        if self._global_checker is None or self._global_checker.resolution != cm.resolution:
            self._global_checker = FootprintChecker(self.checker.footprint, cm.resolution)
            self._guard = EscapeGuard(self.checker.footprint, ESCAPE_MARGIN + cm.resolution)
        to_map = m2o.as_array()
        here = odo.pose.as_array()
        in_odom = self._guarded_costs(self.checker, self.local.costmap, here)
        in_map = self._guarded_costs(self._global_checker, cm, compose_arrays(to_map, here))

        def costs(poses):
            a, b = in_odom(poses), in_map(compose_arrays(to_map, poses))
            return np.where((a < 0) | (b < 0), -1.0, np.maximum(a, b))

        search = ManoeuvrePlanner(odo.pose.as_array(), path, costs)
        if search.done:  # nothing to search: touching already, or on the path
            return search.reason
        self._search, self._to_map = search, to_map
        return None

    def _searched(self, now: float, odo) -> bool | None:
        """Run ``SEARCH_BATCHES`` more of the manoeuvre search, the robot held still:
        None while it goes on, True when a manoeuvre was found (and is set up to
        drive), False when there is none (the recovery is skipped)."""
        from nav_stack.geometry import compose_arrays

        self.set("cmd_vel", (0.0, 0.0))
        search = self._search
        if not search.step(SEARCH_BATCHES):
            return None
        self._search = None
        m = mission_state(self)
        found = search.result
        if found is None:
            self._skipped(m, now, search.reason)
            return False
        self._manoeuvre, self._move, self._t0 = found, 0, now
        self._move_start, self._turned = odo.pose, 0.0
        self._last_th, self._blocked_since = odo.pose.theta, None
        m.events.append((now, f"manoeuvre: {found.describe()}"))
        self.set("path", compose_arrays(self._to_map, found.poses))
        return True

    def _drive_manoeuvre(self, now: float, odo, elapsed: float) -> bool:
        """One cycle of the manoeuvre: each move at its (v, ω) until odometry shows
        its length (or angle) done; the rest of the move is checked with the footprint
        on the newest local costmap first, and the robot waits while it would touch
        something (it gives up after 5 s). True when done or given up."""
        man = self._manoeuvre
        total = sum(p.duration for p in man.moves) if man else 0.0
        if man is None or elapsed > 2.0 * total + 10.0:
            self.set("cmd_vel", (0.0, 0.0))
            return True
        left = 0.0  # seconds of the current move still to drive
        while self._move < len(man.moves):
            p = man.moves[self._move]
            if p.v != 0.0:
                left = (p.length - odo.pose.distance_to(self._move_start)) / abs(p.v)
            else:
                self._turned += abs(float(angle_diff(odo.pose.theta, self._last_th)))
                self._last_th = odo.pose.theta
                left = (p.angle - self._turned) / abs(p.w)
            if left > 0.05:
                break
            self._move += 1
            self._move_start, self._turned, self._last_th = odo.pose, 0.0, odo.pose.theta
        if self._move >= len(man.moves):
            self.set("cmd_vel", (0.0, 0.0))
            return True
        p = man.moves[self._move]
        poses = arc_pose(p.v, p.w, np.linspace(0.0, left, 8)[1:], tuple(odo.pose.as_array()))
        if self._touches(poses, odo.pose.as_array()):
            if self._blocked_since is None:
                self._blocked_since = now
            self.set("cmd_vel", (0.0, 0.0))
            return now - self._blocked_since > 5.0
        self._blocked_since = None
        self.set("cmd_vel", (p.v, p.w))
        return False

    def _touches(self, poses, here) -> bool:
        """Whether the footprint at ``poses`` (odom) touches something on the newest
        local costmap; from a pose touching already, whether they go deeper."""
        return bool((self._guarded_costs(self.checker, self.local.costmap, here)(poses)
                     < 0.0).any())

    def _guarded_costs(self, checker, costmap, here):
        """``checker`` prepared on ``costmap``, as a cost function of poses (negative:
        collision). From a pose ``here`` that touches already, the cells it touches
        may be left, never approached (:func:`nav_stack.dwa.escape.escape_costmap`)."""
        from nav_stack.dwa.escape import escape_costmap

        checker.prepare(costmap)
        if not checker.collides(here[None])[0]:
            return checker.costs
        costmap, (pts, limits) = escape_costmap(costmap, self._guard, here, ESCAPE_MARGIN)
        checker.prepare(costmap)
        if not len(pts):
            return checker.costs
        return lambda poses: np.where(self._guard.violates(poses, pts, limits), -1.0,
                                      checker.costs(poses))

    def _plan_closest(self, goal, m, now: float) -> None:
        """Choose the reachable point closest to the goal on the global costmap and plan
        there; without one (or already there) only look around."""
        from scipy import ndimage

        from nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE
        from nav_stack.geometry import Pose2D

        self._phase, self._target, self._path = "look", None, None
        est, cm = self.get("pose"), self.get("global_costmap")
        if goal is None or est is None or cm is None or self.planner is None or self.dwa is None:
            return
        data = cm.data
        col, row = (int(v) for v in cm.world_to_cell([est.pose.x, est.pose.y]).reshape(-1)[:2])
        if not (0 <= row < data.shape[0] and 0 <= col < data.shape[1]):
            return
        labels, _ = ndimage.label(data < INSCRIBED_INFLATED_OBSTACLE)
        mine = labels == labels[row, col]
        if labels[row, col] == 0:
            return
        comfy = mine & (data <= 128)  # room for the body, not against a wall
        rows, cols = np.nonzero(comfy if comfy.any() else mine)
        xy = cm.cell_to_world(np.stack([cols, rows], axis=1))
        g = np.array([goal.pose.x, goal.pose.y])
        k = int(np.argmin(np.hypot(*(xy - g).T)))
        if np.hypot(*(xy[k] - [est.pose.x, est.pose.y])) < 0.3:
            return  # already as close as it gets: look around here
        target = Pose2D(float(xy[k, 0]), float(xy[k, 1]),
                        math.atan2(g[1] - xy[k, 1], g[0] - xy[k, 0]))
        plan = self.planner.make_plan(cm, est.pose, target)
        if not plan.found:
            return
        self._target, self._path, self._phase = target, np.asarray(plan.path), "drive"
        self._best = None
        self.dwa.reset()
        m.events.append((now, f"closest reachable point {target.x:.2f} {target.y:.2f}, "
                              f"{float(np.hypot(*(xy[k] - g))):.2f} m from the goal"))

    def _drive_closest(self, now: float, odo, elapsed: float) -> bool:
        """One DWA step toward the closest reachable point; True when there (or stuck)."""
        est, local = self.get("pose"), self.get("local_costmap")
        if est is None or local is None:
            self.set("cmd_vel", (0.0, 0.0))
            return elapsed > 10.0
        m2o = est.pose.compose(odo.pose.inverse())  # the estimate is map_T_odom ∘ odometry
        res = dwa_step(self.dwa, m2o, odo, self._path, self._target, local)
        self.set("dwa", res)
        left = est.pose.distance_to(self._target)
        if self._best is None or left < self._best[0] - 0.2:
            self._best = (left, now)  # progress: 0.2 m nearer
        stuck = now - self._best[1] > 20.0  # no progress for 20 s (a person, a ghost)
        if res.goal_reached or stuck or elapsed > 90.0:
            self.set("cmd_vel", (0.0, 0.0))
            return True
        self.set("cmd_vel", (0.0, 0.0) if res.reason else tuple(float(c) for c in res.cmd))
        return False

    def _closest_reachable(self, now: float, odo, elapsed: float) -> bool:
        """Drive to the reachable point closest to the goal, then look around (360°)."""
        if self._phase == "drive":
            if not self._drive_closest(now, odo, elapsed):
                return False
            self._phase = "look"
            if self._room("spin_360", odo) is not None:
                return True  # no room to turn there
            self._turned, self._last_th, self._t0 = 0.0, odo.pose.theta, now
            elapsed = 0.0
        self._turned += abs(float(angle_diff(odo.pose.theta, self._last_th)))
        self._last_th = odo.pose.theta
        if self._turned >= 2 * math.pi - 0.05 or elapsed > 40.0:
            return True
        self.set("cmd_vel", (0.0, self._sign * self.policy.spin_speed))
        return False

    def _room(self, kind: str, odo) -> str | None:
        """Why ``kind`` cannot be done from here without the footprint touching an
        obstacle on the local costmap (None: it can; the spin direction is chosen).
        Recoveries are blind moves, and the long robot sweeps a large area. The pose
        it starts from is not checked: a robot touching a wall (the reason it is stuck)
        may still back or turn away from it."""
        self._sign = 1.0
        if self.checker is None or odo is None or kind in ("clear_costmap", "wait"):
            return None
        x, y, th = odo.pose
        self.checker.prepare(self.local.costmap)
        if kind in ("spin_90", "spin_360", "closest_reachable"):
            target = math.pi / 2 if kind == "spin_90" else 2 * math.pi
            steps = np.arange(0.05, target + 0.05, 0.05)
            for sign in (1.0, -1.0):
                poses = np.column_stack([np.full_like(steps, x), np.full_like(steps, y),
                                         th + sign * steps])
                if not self.checker.collides(poses).any():
                    self._sign = sign
                    return None
            return "no room to turn in place"
        if kind == "back_up":
            d = np.arange(0.02, self.policy.backup_distance + 0.02, 0.02)
            poses = np.column_stack([x - d * math.cos(th), y - d * math.sin(th),
                                     np.full_like(d, th)])
            if self.checker.collides(poses).any():
                return "no room behind the robot"
        return None
