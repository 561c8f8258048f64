"""Data gathering: copy fresh hardware data onto the blackboard at the top of a tick.

The py_trees_ros "to blackboard" pattern: these behaviours are the only ones that
read the robot; everything below them in the tree reads the blackboard. Each always
returns SUCCESS, so the tick goes on even when a device is silent — the watchdogs
judge freshness from the stamps.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours.base import NavBehaviour
from behaviours.blackboard import Sighting


class ClockToBlackboard(NavBehaviour):
    """Blackboard Variables: writes ``now``."""

    WRITES = ("now",)

    def __init__(self, robot, name: str = "Clock2BB") -> None:
        super().__init__(name)
        self.robot = robot

    def update(self) -> Status:
        self.set("now", self.robot.clock.now())
        return Status.SUCCESS


class OdometryToBlackboard(NavBehaviour):
    """Blackboard Variables: writes ``odometry`` (the PLC's newest sample)."""

    WRITES = ("odometry",)

    def __init__(self, robot, name: str = "Odometry2BB") -> None:
        super().__init__(name)
        self.robot = robot

    def update(self) -> Status:
        self.set("odometry", self.robot.link.odometry)
        return Status.SUCCESS


class ScanToBlackboard(NavBehaviour):
    """Blackboard Variables: writes ``scan`` (lidar_frame) and ``scan_base`` (the
    valid points in base_link, for the collision monitor, after a 5-ray range median:
    with the LD06's ±45 mm a lone short return must not stop the robot in a passage,
    and a surface's points must say where it really is)."""

    WRITES = ("scan", "scan_base")

    def __init__(self, robot, name: str = "Scan2BB") -> None:
        super().__init__(name)
        self.robot = robot
        self._last = None

    def update(self) -> Status:
        scan = self.robot.latest_scan()
        self.set("scan", scan)
        if scan is not None and scan is not self._last:
            self.set("scan_base",
                     scan.median_filtered(5).to_base_link(self.robot.lidar_mount))
            self._last = scan
        elif scan is None:
            self.set("scan_base", None)
        return Status.SUCCESS


class CameraToBlackboard(NavBehaviour):
    """Blackboard Variables: writes ``detections`` (QR codes read this tick, each
    parsed and, where the corners allow, with its pose in base_link)."""

    WRITES = ("detections",)
    READS = ("odometry",)

    def __init__(self, robot, name: str = "Camera2BB") -> None:
        super().__init__(name)
        self.robot = robot
        self._last_frame = None
        self.frame = None  # the newest frame, for display

    def update(self) -> Status:
        frame = self.robot.latest_frame()
        if frame is None or frame is self._last_frame:
            self.set("detections", [])
            return Status.SUCCESS
        self._last_frame = frame
        self.frame = frame
        odo = self.get("odometry")
        out = []
        for det in self.robot.detect_codes(frame):
            reading = det.read(self.robot.camera_model)
            out.append(Sighting(reading, frame.stamp, odo.pose if odo is not None else None))
        self.set("detections", out)
        return Status.SUCCESS


class HealthToBlackboard(NavBehaviour):
    """Blackboard Variables: writes ``health`` (every device) and ``link_events``."""

    WRITES = ("health", "link_events")

    def __init__(self, robot, name: str = "Health2BB") -> None:
        super().__init__(name)
        self.robot = robot
        self._next_event = 0

    def update(self) -> Status:
        self.set("health", self.robot.health())
        events, self._next_event = self.robot.link.events(self._next_event)
        self.set("link_events", events)
        return Status.SUCCESS


def gather(robot) -> py_trees.composites.Sequence:
    """The data-gathering sequence that heads every tick."""
    return py_trees.composites.Sequence(
        "Gather",
        memory=False,
        children=[
            ClockToBlackboard(robot),
            OdometryToBlackboard(robot),
            ScanToBlackboard(robot),
            CameraToBlackboard(robot),
            HealthToBlackboard(robot),
        ],
    )
