"""The manoeuvre recovery: a searched way out of a pinch, driven from odometry.

Beside a wall or at a corner the long body cannot turn away (the tail swings into
the wall) and DWA only creeps. This recovery searches a short sequence of forward,
reverse and turning moves back onto a fresh global path past the place it stuck
(:mod:`nav_stack.manoeuvre`), spread over control cycles with the robot held still,
then drives each move until odometry shows it done, checking the rest of it on the
newest local costmap first.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.dwa.escape import EscapeGuard, escape_costmap
from navexec.nav_stack.footprint_check import FootprintChecker
from navexec.nav_stack.geometry import compose_arrays
from navexec.nav_stack.manoeuvre import ManoeuvreDrive, ManoeuvrePlanner
from navexec.nav_stack.recovery.action import STOP, Cmd, RecoveryAction, RecoveryContext
from navexec.nav_stack.recovery.params import RecoveryParams

#: Batches of the search run per cycle (:meth:`ManoeuvrePlanner.step`; about 8 ms
#: each here), the robot held still meanwhile: the worst case, its whole ``max_nodes``
#: (``manoeuvre.dead_end`` in ``navexec bench``), is spread over about 11 cycles
#: instead of stalling one.
SEARCH_BATCHES = 4



class ManoeuvreOut(RecoveryAction):
    """Search a manoeuvre onto a fresh global path, then drive it.

    The footprint is checked on both costmaps: the local one sees people now, the
    global one keeps what the rolling window has not seen or has forgotten. From a
    pose that touches already, the touched cells may be left, never approached
    (:func:`~nav_stack.dwa.escape.escape_costmap`). Skipped (``skipped``) when the
    search finds nothing; ``path`` is the manoeuvre in ``map`` once found.
    """

    kind = "manoeuvre"
    moves = True

    def __init__(self, params: RecoveryParams | None = None) -> None:
        super().__init__()
        self.params = params or RecoveryParams()
        self._global_checker: FootprintChecker | None = None  # the footprint on the global map
        self._guard: EscapeGuard | None = None
        self._search: ManoeuvrePlanner | None = None  # while it runs, over several cycles
        self._to_map: NDArray | None = None
        self._found: Any = None  # the nav_stack.manoeuvre.Manoeuvre being driven
        self._drive_state: ManoeuvreDrive | None = None  # the moves, driven on odometry
        self._t0 = 0.0

    def start(self, ctx: RecoveryContext) -> str | None:
        super().start(ctx)
        self._t0, self._search, self._found, self._drive_state = ctx.now, None, None, None
        odo, est, goal, cm = ctx.odometry, ctx.pose, ctx.goal, ctx.global_costmap
        if (goal is None or est is None or cm is None or odo is None or ctx.planner is None
                or ctx.checker is None):
            return "no pose, goal, costmap or planner"
        plan = ctx.planner.make_plan(cm, est, goal)
        if not plan.found:
            return f"no global plan: {plan.reason}"
        m2o = est.compose(odo.pose.inverse())
        o2m = m2o.inverse()
        path = compose_arrays(o2m.as_array(), np.asarray(plan.path)[:, :3])
        path[-1, 2] = (o2m @ goal).theta
        if self._global_checker is None or self._global_checker.resolution != cm.resolution:
            self._global_checker = FootprintChecker(ctx.checker.footprint, cm.resolution)
            self._guard = EscapeGuard(ctx.checker.footprint,
                                      self.params.manoeuvre_escape_margin + cm.resolution)
        to_map = m2o.as_array()
        here = odo.pose.as_array()
        in_odom = self._guarded_costs(ctx.checker, ctx.local_costmap, here)
        in_map = self._guarded_costs(self._global_checker, cm, compose_arrays(to_map, here))

        def costs(poses: NDArray) -> NDArray:
            a, b = in_odom(poses), in_map(compose_arrays(to_map, poses))
            return np.where((a < 0) | (b < 0), -1.0, np.maximum(a, b))

        search = ManoeuvrePlanner(odo.pose.as_array(), path, costs,
                                  max_nodes=self.params.manoeuvre_max_nodes)
        if search.done:  # nothing to search: touching already, or on the path
            return search.reason
        self._search, self._to_map = search, to_map
        return None

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        elapsed = ctx.now - self._t0
        odo = ctx.odometry
        if odo is None:
            return elapsed > 5.0, None
        if self._search is not None:
            search = self._search
            if not search.step(SEARCH_BATCHES):
                return False, STOP  # held still while it searches
            self._search = None
            if search.result is None:
                self.skipped = search.reason  # nothing moved: no need to settle
                return True, STOP
            found = search.result
            self._found, self._t0 = found, ctx.now
            self._drive_state = ManoeuvreDrive(found, odo.pose, ctx.now)
            self.notes.append(f"manoeuvre: {found.describe()}")
            self.path = compose_arrays(self._to_map, found.poses)
            elapsed = 0.0
        return self._drive(ctx, elapsed)

    def _drive(self, ctx: RecoveryContext, elapsed: float) -> tuple[bool, Cmd]:
        """One cycle of :class:`~nav_stack.manoeuvre.ManoeuvreDrive`, checked on the
        newest local costmap; it gives up after ``manoeuvre_blocked_patience`` blocked,
        or twice the moves' time plus 10 s."""
        drive, odo = self._drive_state, ctx.odometry
        if drive is None or elapsed > 2.0 * drive.duration + 10.0:
            return True, STOP
        here = odo.pose.as_array()
        state, cmd = drive.step(odo.pose, ctx.now,
                                self._guarded_costs(ctx.checker, ctx.local_costmap, here))
        if state == "blocked":
            return ctx.now - drive.blocked_since > self.params.manoeuvre_blocked_patience, STOP
        return state == "done", cmd

    def _guarded_costs(self, checker: Any, costmap: Any,
                       here: NDArray) -> Callable[[NDArray], NDArray]:
        """``checker`` prepared on ``costmap``, as a cost function of poses (negative:
        collision); from a pose ``here`` that touches already, the cells it touches may
        be left, never approached."""
        checker.prepare(costmap)
        if not checker.collides(here[None])[0]:
            return checker.costs
        costmap, (pts, limits) = escape_costmap(costmap, self._guard, here,
                                                self.params.manoeuvre_escape_margin)
        checker.prepare(costmap)
        if not len(pts):
            return checker.costs
        guard = self._guard
        return lambda poses: np.where(guard.violates(poses, pts, limits), -1.0,
                                      checker.costs(poses))
