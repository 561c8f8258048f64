"""Data gathering: copy fresh hardware data onto the blackboard at the top of a tick.

The py_trees_ros "to blackboard" pattern: these behaviours are the only ones that
read the robot; everything below them in the tree reads the blackboard. Each always
returns SUCCESS, so the tick goes on even when a device is silent — the watchdogs
judge freshness from the stamps.
"""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np
import py_trees
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.blackboard import Sighting
from navexec.nav_stack.errors import FrameError
from navexec.nav_stack.frames import BASE_LINK, ODOM, FrameTree
from navexec.nav_stack.scan import surface_gate
from navexec.nav_stack.worker import Worker

log = logging.getLogger(__name__)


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
    """Blackboard Variables: reads ``odometry``; writes ``scan`` (lidar_frame) and
    ``scan_base`` (the valid points in base_link, for the collision monitor).

    ``scan_base`` is the scan after a 5-ray range median (with the LD06's ±45 mm a
    surface's points must say where it really is) over the rays within
    ``median_gate`` (m) of each ray's range, so that an object's edge keeps its place
    (:meth:`~nav_stack.scan.LaserScan.median_filtered`), and, with ``median_scans`` > 1
    (the profile's ``lidar.median_scans``, 1 by default), over the same rays of the
    ``median_scans - 1`` scans before it, their returns moved by the odometry to where
    this scan was taken (:meth:`~nav_stack.scan.LaserScan.rays_of`): a standing
    surface seen three times is placed √3 times better than seen once, and a walking
    person is seen on average half the pooled span late (the collision monitor allows
    for that with them, :func:`executive.tree.monitor_limits`).
    The points are then moved every tick to where the robot is now, as Nav2's
    collision monitor does with ``base_shift_correction``: they were measured around
    ``stamp + scan_time_offset`` and the robot has driven on since, by the odometry.
    At 0.3 m/s a scan 0.15 s old is 4.5 cm behind, more than the stop margin. Without
    odometry that far back (start, a PLC restart) the points stay as measured and the
    earlier scans are not used.
    """

    READS = ("odometry",)
    WRITES = ("scan", "scan_base")

    #: Odometry kept to place a scan (s): several scan periods.
    HISTORY = 2.0

    def __init__(self, robot, scan_time_offset: float, median_gate: float = math.inf,
                 median_scans: int = 1, name: str = "Scan2BB") -> None:
        super().__init__(name)
        self.robot = robot
        self.scan_time_offset = float(scan_time_offset)
        self.median_gate = float(median_gate)
        if int(median_scans) < 1:
            raise ValueError(f"median_scans: must be an integer >= 1, got {median_scans}")
        self._earlier: deque = deque(maxlen=int(median_scans) - 1)  # (scan, its time)
        self._last = None
        self._points = None  # base_link at the scan's time
        self._scan_t = 0.0
        self._odom = FrameTree(buffer_duration=self.HISTORY)
        self._epoch: int | None = None

    def update(self) -> Status:
        odo = self.get("odometry")
        if odo is not None:
            if odo.epoch != self._epoch:  # the PLC restarted its odometry: a new frame
                self._odom = FrameTree(buffer_duration=self.HISTORY)
                self._epoch = odo.epoch
                self._earlier.clear()
            self._odom.set(ODOM, BASE_LINK, odo.pose, odo.stamp)
        scan = self.robot.latest_scan()
        self.set("scan", scan)
        if scan is None:
            self._last = self._points = None
            self._earlier.clear()
            self.set("scan_base", None)
            return Status.SUCCESS
        if scan is not self._last:
            self._last = scan
            self._scan_t = scan.stamp + self.scan_time_offset
            history = self._history(scan)
            self._points = scan.median_filtered(
                5, gate=self.median_gate, history=history).to_base_link(self.robot.lidar_mount)
            if self._earlier.maxlen:
                self._earlier.append((scan, self._scan_t))
        self.set("scan_base", self._moved(odo))
        return Status.SUCCESS

    def _history(self, scan) -> list[np.ndarray]:
        """The earlier scans' returns on ``scan``'s rays, moved by the odometry to where
        ``scan`` was taken (``lidar_now_T_lidar_then``); none without that odometry."""
        if not self._earlier:
            return []
        try:
            now = self._odom.lookup(ODOM, BASE_LINK, self._scan_t)
        except FrameError:
            return []
        mount = self.robot.lidar_mount
        out = []
        for old, t in self._earlier:
            if t >= self._scan_t:
                continue
            try:
                then = self._odom.lookup(ODOM, BASE_LINK, t)
            except FrameError:
                continue
            rel = mount.inverse().compose(now.between(then)).compose(mount)
            out.append(scan.rays_of(old.points_in(rel)))
        return out

    def _moved(self, odo) -> np.ndarray:
        """The scan's points in base_link now: ``base_now_T_base_then`` applied."""
        if odo is None or len(self._points) == 0:
            return self._points
        try:
            then = self._odom.lookup(ODOM, BASE_LINK, self._scan_t)
        except FrameError:
            return self._points
        return odo.pose.between(then).transform_points(self._points)


class CameraToBlackboard(NavBehaviour):
    """Codes read from the camera, decoded off the control thread.

    A new frame goes to a :class:`~nav_stack.worker.Worker` that finds and reads its
    codes (18 % of a tick's time when done inside it); its sightings are written at a
    later tick (when the decode is done on the robot; after ``latency`` seconds in
    lockstep simulation), stamped with the frame's time and the odometry of the tick
    that took the frame, so where a code was seen does not depend on the lag.

    Blackboard Variables: reads ``odometry``; writes ``detections`` (the codes handed
    over this tick, each parsed and, where the corners allow, with its pose in
    base_link).
    """

    WRITES = ("detections",)
    READS = ("odometry",)

    def __init__(self, robot, latency: float | None = None, name: str = "Camera2BB") -> None:
        super().__init__(name)
        self.robot = robot
        self._last_frame = None
        self.frame = None  # the frame whose codes were handed over last, for display
        self._worker = Worker("qr-detect", latency)

    def _read(self, frame, odom_pose) -> list[Sighting]:
        return [Sighting(det.read(self.robot.camera_model), frame.stamp, odom_pose)
                for det in self.robot.detect_codes(frame)]

    def update(self) -> Status:
        now = self.robot.clock.now()
        done = self._worker.poll(now)
        out = []
        if done is not None:
            if done.error is not None:
                log.warning("QR detection failed on a frame: %s: %s",
                            type(done.error).__name__, done.error)
            else:
                out = done.value
            self.frame = done.tag
        frame = self.robot.latest_frame()
        if frame is not None and frame is not self._last_frame and not self._worker.busy:
            self._last_frame = frame
            odo = self.get("odometry")
            self._worker.submit(now, self._read, frame, odo.pose if odo is not None else None,
                                tag=frame)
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


def gather(robot, scan_time_offset: float, detect_latency: float | None = None,
           range_noise: float | None = None, median_scans: int = 1
           ) -> py_trees.composites.Sequence:
    """The data-gathering sequence that heads every tick (``scan_time_offset``: from a
    scan's stamp to the time its points stand for: ``localisation.scan_time_offset``;
    ``detect_latency``: the QR decode's modelled latency in lockstep simulation, None
    on the robot; ``range_noise``: the lidar's range error σ (m), for the scan
    median's gate, :func:`nav_stack.scan.surface_gate`; None: no gate;
    ``median_scans``: the scans the median takes each ray's returns from)."""
    gate = math.inf if range_noise is None else surface_gate(range_noise)
    return py_trees.composites.Sequence(
        "Gather",
        memory=False,
        children=[
            ClockToBlackboard(robot),
            OdometryToBlackboard(robot),
            ScanToBlackboard(robot, scan_time_offset, gate, median_scans),
            CameraToBlackboard(robot, detect_latency),
            HealthToBlackboard(robot),
        ],
    )
