"""Navigation to the current goal: compute the path and follow it, side by side.

As Nav2's navigate-with-replanning tree, a parallel of two thin nodes over the
navigation servers: :class:`~behaviours.compute_path.ComputePath` keeps a plan to the
goal on the blackboard (the planner server, at ``planner_frequency``), and
:class:`~behaviours.follow_path.FollowPath` drives along the newest plan with the
controller (:class:`~nav_stack.controller.lineup.LineUpController`) every tick. It
succeeds when the controller reaches the goal, and fails when either fails (no plan
in time, no valid command, no progress, the leg's timeout); recovery then takes over.
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import ParallelPolicy

from navexec.behaviours.compute_path import ComputePath
from navexec.behaviours.follow_path import FollowPath
from navexec.nav_stack.controller.lineup import LineUpController, LineUpParams
from navexec.nav_stack.give_way import WayTrack
from navexec.nav_stack.route import RouteKeeper
from navexec.nav_stack.unmapped import UnmappedWatch, WaitParams


def navigate(planner: Any, dwa: Any, localiser: Any, *, planner_frequency: float = 1.0,
             planner_patience: float = 5.0, controller_patience: float = 15.0,
             progress_distance: float = 0.2, progress_time: float = 20.0,
             timeout: float = 300.0, settle_timeout: float = 4.0,
             line_up_footprint: Any = None, line_up: LineUpParams | None = None,
             line_up_resolution: float | None = None,
             route: RouteKeeper | None = None, static_map: Any = None, body: Any = None,
             max_planning_retries: int = -1, people: WaitParams | None = None,
             name: str = "Navigate") -> py_trees.composites.Parallel:
    """The subtree that drives to ``current_goal`` (parameters: move_base's, the
    line-up of :mod:`nav_stack.controller.lineup` and the route keeping of
    :mod:`nav_stack.route`; ``static_map``: the map alone as a costmap, for the
    verdict on a goal no plan reaches and on a goal pose the controller cannot take;
    ``body``: the robot's own footprint, unpadded, for the first and for what is in
    the way of it; ``people``: how the robot waits for the way to clear)."""
    controller = LineUpController(dwa, planner, line_up_footprint, line_up,
                                  resolution=line_up_resolution, static_map=static_map)
    settings = getattr(localiser, "settings", None)
    people = people or WaitParams()
    watch = None
    fp = body if body is not None else line_up_footprint
    if static_map is not None and fp is not None:
        watch = UnmappedWatch(static_map, fp, near=people.near,
                              map_tolerance=people.map_tolerance,
                              min_points=people.min_points)
    track = WayTrack() if watch is not None else None  # FollowPath adds each scan
    compute = ComputePath(planner, planner_frequency=planner_frequency,
                          planner_patience=planner_patience,
                          max_planning_retries=max_planning_retries, timeout=timeout,
                          route=route, static_map=static_map, footprint=fp,
                          watch=watch, pass_gap=people.pass_gap, track=track,
                          predict=people.predict)
    follow = FollowPath(controller, controller_patience=controller_patience,
                        progress_distance=progress_distance, progress_time=progress_time,
                        refine_at_rest=bool(getattr(settings, "refine_at_rest", False)),
                        settle_timeout=settle_timeout, watch=watch, people=people,
                        track=track)
    return py_trees.composites.Parallel(
        name, policy=ParallelPolicy.SuccessOnSelected([follow], synchronise=False),
        children=[compute, follow])
