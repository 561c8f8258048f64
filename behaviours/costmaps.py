"""Costmap upkeep: every new scan goes into the local (odom) and global (map)
costmaps, through :mod:`nav_stack.costmap.layered`.

The local costmap is updated in the tick: the controller needs this scan's marks
now. The global one is offered the scan and updated on its own thread at its
``update_frequency`` (:class:`nav_stack.costmap.server.CostmapServer`), as
costmap_2d does; the grid on the blackboard is the one it last handed over.
"""

from __future__ import annotations

import logging

from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour

log = logging.getLogger(__name__)


class UpdateCostmaps(NavBehaviour):
    """Mark and clear both costmaps from each new scan at the pose it was taken
    (``global_``: a :class:`~nav_stack.costmap.server.CostmapServer`).

    Blackboard Variables: reads ``scan``, ``odometry``, ``pose``, ``now``,
    ``localised``; writes ``local_costmap``, ``global_costmap``.
    """

    READS = ("scan", "odometry", "pose", "now", "localised")
    WRITES = ("local_costmap", "global_costmap")

    def __init__(self, local, global_, localiser, mount, name: str = "UpdateCostmaps") -> None:
        super().__init__(name)
        self.local = local
        self.global_ = global_
        self.localiser = localiser
        self.mount = mount
        self._last_scan = None
        self._error: str | None = None

    def update(self) -> Status:
        scan = self.get("scan")
        odo = self.get("odometry")
        now = self.get("now", 0.0)
        if scan is not None and scan is not self._last_scan and odo is not None:
            self._last_scan = scan
            robot_odom = self.localiser.odometry_at(scan.stamp) or odo.pose
            m2o = self.localiser.map_to_odom() if self.get("localised", False) else None
            self.local.set_map_pose(m2o)  # a static layer in the local costmap follows it
            self.local.update(scan, robot_odom @ self.mount, robot_odom, now)
            if m2o is not None:
                robot_map = m2o @ robot_odom
                self.global_.offer(now, scan, robot_map @ self.mount, robot_map)
        elif odo is not None:
            self.local.update(None, None, odo.pose, now)
        self.global_.poll(now)
        if self.global_.error is not None and self.global_.error != self._error:
            log.error("%s (the grid before it is kept)", self.global_.error)
        self._error = self.global_.error
        self.set("local_costmap", self.local.costmap)
        self.set("global_costmap", self.global_.costmap)
        return Status.SUCCESS
