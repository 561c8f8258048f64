"""One DWA cycle for a path and goal given in ``map``.

The global path is planned in ``map``; the local costmap and odometry live in
``odom``. Each cycle moves the path and the goal into ``odom`` with the localiser's
``map`` → ``odom`` transform and runs the DWA local planner there, so a jump of the
estimate moves the path, never the robot's own odometry.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from navexec.nav_stack.geometry import Pose2D, compose_arrays


def dwa_step(dwa: Any, map_to_odom: Pose2D, odo: Any, path_map: ArrayLike, goal_map: Pose2D,
             local_costmap: Any) -> Any:
    """One :meth:`~nav_stack.dwa.planner.DWAPlanner.compute` in ``odom`` for a path
    ``(N, 3)`` and a goal in ``map``; ``odo`` is the newest odometry sample (pose and
    velocity in ``odom``). Returns the :class:`~nav_stack.dwa.planner.DWAResult`."""
    o2m = map_to_odom.inverse()
    path_odom = compose_arrays(o2m.as_array(), np.asarray(path_map))
    th = odo.pose.theta
    v = odo.vx * math.cos(th) + odo.vy * math.sin(th)
    return dwa.compute(odo.pose, (v, odo.vth), path_odom, local_costmap, o2m @ goal_map)
