"""Record a run as a ROS bag: ``navexec run --record PATH``, ``teleop --record``, ``record``.

The tick loop drives one :class:`BagRecorder` the way it drives the Rerun logger::

    recorder = BagRecorder(path, ros1=False, profile=profile)
    recorder.tick(stack, root, tick_count)   # after every tree tick
    recorder.close()                         # at the end (also after an error)

Each tick writes what is fresh on the blackboard (:mod:`behaviours.blackboard`):
every lidar turn completed since the last tick (the lidar turns at 10 Hz, the tree
may tick at 5 Hz: a robot with ``add_scan_listener`` hands over each scan as it
completes; on one without, the blackboard's newest scan when its stamp changed), the
PLC odometry when its stamp changed (as
``/odom`` and as the ``odom`` → ``base_link`` transform on ``/tf``), the velocity
sent to the PLC (``cmd_out``) on ``/cmd_vel``, the QR codes read this tick on
``/qr``, the localiser's estimate on ``/amcl_pose`` with its ``map`` → ``odom`` on
``/tf``, and, when the robot is simulated (it has a ``true_pose``), the true pose
on ``/truth``. The lidar mount goes once on ``/tf_static``. Loops without a tree
(teleop, ``navexec record``) call :meth:`BagRecorder.poll` with the robot instead.

Stamps are the robot clock's: simulated seconds from 0 in simulation; on the real
robot the monotonic clock is moved to Unix time (the offset taken at the first
sample), as ROS tools expect. Recording must not stop the robot: an error while
writing is logged once, the bag is closed with what it has, and the run goes on.

A recorder killed outright (SIGKILL, a crash) never reaches ``close``, so every
``flush_every`` seconds (1 s by default) of stamps or of wall time, whichever comes
first, the data written so far goes to the OS as a whole chunk (MCAP, ROS 1) or a
commit (sqlite3): see :meth:`hardware.logs.bag.BagWriter.flush`. A killed recording
then loses about that much; it reads as it is (``navexec log info`` says it was not
closed) and ``navexec log repair PATH`` finishes it.
See :mod:`hardware.logs.bag` for the messages and topics.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections import deque
from pathlib import Path
from typing import Any

import py_trees

from navexec.hardware.logs.bag import BagWriter
from navexec.nav_stack.clock import SimClock
from navexec.nav_stack.geometry import Pose2D

log = logging.getLogger(__name__)

#: The most scans kept between two samples (100 s of a 10 Hz lidar).
_SCAN_BACKLOG = 1000


def _bb(key: str) -> Any:
    return py_trees.blackboard.Blackboard.storage.get(f"/{key}")


class BagRecorder:
    """Writes a run's data into a ROS bag (see the module docstring).

    ``path``: the bag to create (a ROS 2 bag directory, or with ``ros1`` a ``.bag``
    file); ``storage``: ``"mcap"`` or ``"sqlite3"`` for ROS 2; ``profile``: the robot
    profile, for the lidar's full 3-D mount and frame name; ``time_offset`` (s) added
    to every stamp (None: 0 in simulation, Unix time minus the clock on a real robot);
    ``flush_every`` (s): the longest time, in stamps or on the wall clock, that written
    data may wait in memory before it goes to the file (0: only on close).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        ros1: bool = False,
        storage: str = "mcap",
        profile: Any = None,
        time_offset: float | None = None,
        flush_every: float = 1.0,
    ) -> None:
        if not flush_every >= 0.0:
            raise ValueError(f"flush_every must be >= 0 s, got {flush_every}")
        self.writer = BagWriter(path, ros1=ros1, storage=storage)
        self.flush_every = float(flush_every)
        self._flushed_stamp: float | None = None
        self._flushed_wall = time.monotonic()
        self.path: Path = self.writer.path
        self.profile = profile
        self.time_offset = time_offset
        self.error: str | None = None
        self.samples = 0
        self.tick_seconds: list[float] = []
        self._static_done = False
        self._last_scan: float | None = None
        #: scans the robot handed over since the last sample (bounded: a recorder whose
        #: ticks stop must not grow without end); None until listening to a robot
        self._scans: deque[Any] | None = None
        self._last_odom: float | None = None
        self._last_epoch: int | None = None
        self._last_estimate: float | None = None
        self._last_frame: Any = None
        self._seen_codes: set[tuple[float, str]] = set()
        self._last_truth: float | None = None
        self.writer.open()  # a bad path is reported before the run starts

    # -- the interface -----------------------------------------------------------------
    def tick(self, stack: Any, root: Any = None, tick_count: int = 0) -> None:
        """Write what this tick made fresh (blackboard, localiser, simulated truth)."""
        robot = getattr(stack, "robot", None)
        localiser = getattr(stack, "localiser", None)
        now = _bb("now")
        if now is None and robot is not None:
            now = robot.clock.now()
        estimate = _bb("pose")
        m2o = None
        if estimate is not None and localiser is not None and hasattr(localiser, "map_to_odom"):
            m2o = localiser.map_to_odom()
        cmd = _bb("cmd_out")
        self._sample(
            robot, now,
            odometry=_bb("odometry"),
            scan=_bb("scan"),
            cmd=cmd,
            codes=[(s.stamp, s.reading.text) for s in (_bb("detections") or [])],
            estimate=estimate,
            map_to_odom=m2o,
        )

    def poll(self, robot: Any, cmd: tuple[float, float] | None = None,
             detect: bool = False) -> None:
        """Without a tree: read the robot directly (odometry, newest scan, truth, and with
        ``detect`` the codes in a new camera frame) and write what is fresh; ``cmd`` is
        the velocity being commanded."""
        codes: list[tuple[float, str]] = []
        if detect:
            frame = robot.latest_frame()
            if frame is not None and frame is not self._last_frame:
                self._last_frame = frame
                codes = [(frame.stamp, d.text) for d in robot.detect_codes(frame)]
        self._sample(robot, robot.clock.now(), odometry=robot.link.odometry,
                     scan=robot.latest_scan(), cmd=cmd, codes=codes)

    def close(self) -> None:
        """Finish the bag (idempotent), with the scans completed since the last tick."""
        if self.error is None and self.writer.is_open and self._scans:
            try:
                self._write_scans(None)
            except Exception as e:  # the recording must not stop the robot
                self._fail(e)
        try:
            self.writer.close()
        except Exception as e:  # a failed close must not hide the run's own outcome
            self._fail(e)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self.writer.counts)

    def describe(self) -> str:
        """One line for the terminal: where, how much, how long."""
        n = sum(self.writer.counts.values())
        w = self.writer
        span = (w.last_stamp - w.first_stamp) if w.first_stamp is not None else 0.0
        scans = self.writer.counts.get("/scan", 0)
        text = f"recorded {self.path}: {n} messages ({scans} scans) over {span:.1f} s"
        if self.error:
            text += f"; recording stopped early: {self.error}"
        return text

    # -- inside --------------------------------------------------------------------------
    def _fail(self, e: BaseException) -> None:
        if self.error is None:
            self.error = f"{type(e).__name__}: {e}"
            log.warning("bag %s: recording stopped after an error: %s", self.path, self.error)
        try:
            self.writer.close()
        except Exception as e2:  # already failing; keep the first error
            log.debug("bag %s: close after error: %s", self.path, e2)

    def _offset(self, robot: Any) -> float:
        if self.time_offset is None:
            clock = getattr(robot, "clock", None)
            self.time_offset = (0.0 if clock is None or isinstance(clock, SimClock)
                                else time.time() - clock.now())
            self.writer.time_offset = self.time_offset
        return self.time_offset

    def _static(self, robot: Any, stamp: float, frame: str | None) -> None:
        self._static_done = True
        lidar = getattr(self.profile, "lidar", None)
        name = frame or (lidar["frame"] if lidar is not None else "lidar_frame")
        mount: Any = getattr(robot, "lidar_mount", None)
        if lidar is not None:
            m = lidar["mount"]
            mount = (tuple(m["translation"]), tuple(m["rotation_xyzw"]))
        if mount is not None:
            self.writer.write_static_tf(stamp, [("base_link", name, mount)])

    def _sample(self, robot: Any, now: float | None, *, odometry: Any = None, scan: Any = None,
                cmd: Any = None, codes: list[tuple[float, str]] | None = None,
                estimate: Any = None, map_to_odom: Pose2D | None = None) -> None:
        if self.error is not None or not self.writer.is_open or now is None:
            return
        t0 = time.perf_counter()
        try:
            self._offset(robot)
            w = self.writer
            if not self._static_done:
                self._static(robot, now, getattr(scan, "frame_id", None))
            if odometry is not None and (self._last_odom is None
                                         or odometry.stamp > self._last_odom):
                self._write_odometry(odometry)
            self._write_scans(scan, robot)
            if cmd is not None:
                w.write_cmd_vel(now, float(cmd[0]), float(cmd[1]))
            for stamp, text in codes or ():
                if (stamp, text) not in self._seen_codes:
                    self._seen_codes.add((stamp, text))
                    w.write_qr(stamp, text)
            if estimate is not None:
                if estimate.stamp != self._last_estimate:
                    self._last_estimate = estimate.stamp
                    w.write_pose_estimate(estimate.stamp, estimate.pose, estimate.cov)
                if map_to_odom is not None:
                    w.write_tf(now, [("map", "odom", map_to_odom)])
            true_pose = getattr(robot, "true_pose", None)
            if isinstance(true_pose, Pose2D):
                t = robot.clock.now()
                if self._last_truth is None or t > self._last_truth:
                    self._last_truth = t
                    w.write_truth(t, true_pose)
            self.samples += 1
            self._maybe_flush(now)
        except Exception as e:  # the recording must not stop the robot
            self._fail(e)
        self.tick_seconds.append(time.perf_counter() - t0)

    def _listen(self, robot: Any) -> None:
        """Ask ``robot`` for every scan as it completes, once (if it can)."""
        add = getattr(robot, "add_scan_listener", None)
        if callable(add):
            self._scans = deque(maxlen=_SCAN_BACKLOG)
            add(self._scans.append)  # deque.append: safe from the lidar reader's thread

    def _write_scans(self, scan: Any, robot: Any = None) -> None:
        """Write every scan not yet written, oldest first, each once (by its stamp):
        the robot's since the last call, else ``scan`` (the blackboard's newest)."""
        if self._scans is None and robot is not None:
            self._listen(robot)
        pending = [scan] if scan is not None else []  # the newest at the first tick
        if self._scans is not None:
            pending = [*pending, *(self._scans.popleft() for _ in range(len(self._scans)))]
        for s in sorted(pending, key=lambda s: s.stamp):
            if self._last_scan is None or s.stamp > self._last_scan:
                self._last_scan = s.stamp
                self.writer.write_scan(s)

    def _maybe_flush(self, now: float) -> None:
        """Flush when ``flush_every`` has passed in stamps (the robot's clock, which the
        simulator may run faster than real time) or on the wall clock (a slow machine),
        so that neither a fast nor a slow run keeps more than that in memory."""
        if self.flush_every <= 0.0:
            return
        if self._flushed_stamp is None:
            self._flushed_stamp = now
        wall = time.monotonic()
        if (now - self._flushed_stamp >= self.flush_every
                or wall - self._flushed_wall >= self.flush_every):
            self.writer.flush()
            self._flushed_stamp, self._flushed_wall = now, wall

    def _write_odometry(self, odo: Any) -> None:
        if self._last_epoch and odo.epoch != self._last_epoch:  # 0 -> 1 is the first start
            log.warning("bag %s: the PLC restarted its odometry at zero (epoch %d -> %d); "
                        "the recorded odometry jumps at %.3f s", self.path, self._last_epoch,
                        odo.epoch, odo.stamp)
        self._last_epoch = odo.epoch
        self._last_odom = odo.stamp
        th = odo.pose.theta
        c, s = math.cos(th), math.sin(th)
        # The PLC gives velocities in odom; a ROS Odometry twist is in the child frame.
        vx, vy = c * odo.vx + s * odo.vy, -s * odo.vx + c * odo.vy
        self.writer.write_odometry(odo.stamp, odo.pose, (vx, vy, odo.vth))
        self.writer.write_tf(odo.stamp, [("odom", "base_link", odo.pose)])
