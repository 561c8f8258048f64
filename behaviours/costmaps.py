"""Costmap upkeep: every new scan goes into the local (odom) and global (map)
costmaps, through :mod:`nav_stack.costmap.layered`.
"""

from __future__ import annotations

from py_trees.common import Status

from behaviours.base import NavBehaviour


class UpdateCostmaps(NavBehaviour):
    """Mark and clear both costmaps from each new scan at the pose it was taken.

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
                self.global_.update(scan, robot_map @ self.mount, robot_map, now)
        elif odo is not None:
            self.local.update(None, None, odo.pose, now)
        self.set("local_costmap", self.local.costmap)
        self.set("global_costmap", self.global_.costmap)
        return Status.SUCCESS
