"""ROS bags without ROS: write a drive as standard messages, read bags into a DriveLog.

Both directions go through the ``rosbags`` library, so nothing of ROS is needed and
the files open in the tools robot people already use (``ros2 bag``, ``rosbag``,
Foxglove, PlotJuggler, rviz).

**Writing** (:class:`BagWriter`): ROS 2 bags by default, stored as MCAP (a bag is a
directory holding ``<name>.mcap`` and ``metadata.yaml``, rosbag2 format version 9,
message definitions of ROS 2 Jazzy), sqlite3 on request, or a ROS 1 ``.bag`` file
(ROS 1 Noetic definitions). Every message is stamped in seconds; the bag's log time
of a message is its header stamp. Default topics and messages:

=============== ==================================================== ==================
topic           message                                              frames
=============== ==================================================== ==================
``/scan``       ``sensor_msgs/msg/LaserScan``                        the scan's frame
``/odom``       ``nav_msgs/msg/Odometry`` (pose and body twist)      odom → base_link
``/tf``         ``tf2_msgs/msg/TFMessage``                           odom → base_link,
                                                                     map → odom
``/tf_static``  ``tf2_msgs/msg/TFMessage`` (transient local/latched) base_link → lidar
``/cmd_vel``    ``geometry_msgs/msg/Twist``                          (base_link)
``/qr``         ``std_msgs/msg/String``: the code's text, log time   -
                = the camera frame's stamp
``/truth``      ``geometry_msgs/msg/PoseStamped`` (simulation)       map
``/amcl_pose``  ``geometry_msgs/msg/PoseWithCovarianceStamped``      map
=============== ==================================================== ==================

Scans: a ROS ``LaserScan`` has evenly spaced rays; a scan whose angles are not
(a real LD06 turn) is put on an even grid of its median spacing, each ray in the
slot nearest its angle (the nearer return wins a shared slot). ``NaN`` stays
``NaN`` (no return).

**Reading** (:func:`read_bag`): ROS 1 ``.bag`` files and ROS 2 bags (the directory,
or the ``.mcap``/``.db3`` file inside it). Scans from a ``LaserScan`` topic;
odometry from a ``nav_msgs/Odometry`` topic or, when there is none, from ``/tf``
(the ``odom`` → ``base_link`` chain, any number of links); the true pose from a
pose topic with "truth" in its name. Odometry and truth are interpolated at each
scan's header stamp as tf does (linear position, shortest-way heading; vectorised),
and a scan is kept only where its odometry is known (inside the samples, across a
gap of at most ``max_gap``, or within ``tolerance`` of either end). The lidar mount
is the tf chain ``base_link`` → the scan's frame (identity, with a warning, when
the bag does not say). Topics not given are picked by type; when that is ambiguous
or nothing fits, the error lists the bag's topics.

Bad, truncated or unusable files raise :class:`~hardware.logs.errors.LogError`
naming the file and, for a bad message, its index in the bag (time order, from 0).

**Unfinished bags** (the recorder killed: no MCAP summary, no ROS 1 index, no
metadata.yaml): :class:`BagWriter` puts whole chunks in the file as it goes
(:meth:`BagWriter.flush`), and the readers read such a bag record by record up to the
first torn or corrupt one (the chunk being written when the recorder died), with a
warning that says so. :func:`repair_bag` (``navexec log repair``) writes them as a
complete bag in place of the old file.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import math
import os
import re
import shutil
import struct
import tempfile
from collections import defaultdict, deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.hardware.logs.errors import LogError
from navexec.nav_stack.drivelog import DriveLog
from navexec.nav_stack.geometry import Pose2D, compose_arrays, inverse_arrays, wrap_angle
from navexec.nav_stack.scan import LaserScan

log = logging.getLogger(__name__)

# -- message types -----------------------------------------------------------------
LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF1_MESSAGE = "tf/msg/tfMessage"  # ROS 1 bags from before tf2
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
STRING = "std_msgs/msg/String"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"

TF_TYPES = (TF_MESSAGE, TF1_MESSAGE)
POSE_TYPES = (POSE_STAMPED, POSE_COV_STAMPED, ODOMETRY, TRANSFORM_STAMPED)
#: Odometry topics with these in their name are not the robot's odometry.
NOT_ODOMETRY = ("truth", "ground")

#: Default topic names, as a ROS user expects them.
TOPICS: dict[str, str] = {
    "scan": "/scan",
    "odom": "/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "cmd_vel": "/cmd_vel",
    "qr": "/qr",
    "truth": "/truth",
    "amcl_pose": "/amcl_pose",
}

ROS2_SUFFIXES = (".mcap", ".db3")
NS = 1_000_000_000

# The ROS 1 Noetic store of rosbags lacks tf2_msgs; its definition is one line.
_TF2_MSG_ROS1 = "geometry_msgs/TransformStamped[] transforms"


@cache
def typestore(ros1: bool) -> Any:
    """The rosbags typestore of the messages written: ROS 2 Jazzy, or ROS 1 Noetic
    (with ``tf2_msgs/msg/TFMessage`` added)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(_TF2_MSG_ROS1, TF_MESSAGE))
    return store


def _split_ns(ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(ns), NS)
    return sec, nsec


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


# =================================================================================
# writing
# =================================================================================


def _tf_static_qos() -> list[Any]:
    """What ROS 2 publishers of /tf_static offer: reliable, transient local, depth 1."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    forever = QosTime(2147483647, 4294967295)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                QosDurability.TRANSIENT_LOCAL, forever, forever, QosLiveliness.AUTOMATIC,
                forever, False)]


class BagWriter:
    """Write a drive as a ROS bag (a context manager; see the module docstring).

    ``path`` is the bag: for ROS 2 a directory to create (``run1`` gives
    ``run1/run1.mcap`` and ``run1/metadata.yaml``); for ROS 1 (``ros1=True``) a file,
    ``.bag`` added when missing. ``storage`` is ``"mcap"`` or ``"sqlite3"`` (ROS 2).
    ``time_offset`` (s) is added to every stamp (0: the stamps are the clock's own).
    An existing path is an error unless ``overwrite``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        ros1: bool = False,
        storage: str = "mcap",
        time_offset: float = 0.0,
        overwrite: bool = False,
    ) -> None:
        path = Path(path)
        if ros1 and path.suffix != ".bag":
            path = path.with_name(path.name + ".bag")
        if not ros1 and path.suffix == ".bag":
            raise LogError(f"{path}: a .bag file is a ROS 1 bag; write it with ROS 1 "
                           f"(--format ros1) or give the ROS 2 bag directory another name")
        if storage not in ("mcap", "sqlite3"):
            raise LogError(f"{path}: storage must be 'mcap' or 'sqlite3', got {storage!r}")
        if not math.isfinite(time_offset):
            raise LogError(f"{path}: time_offset must be finite, got {time_offset}")
        self.path = path
        self.ros1 = ros1
        self.storage = "bag" if ros1 else storage
        self.time_offset = float(time_offset)
        self.overwrite = overwrite
        self.store = typestore(ros1)
        self.counts: dict[str, int] = defaultdict(int)
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._seq: dict[str, int] = defaultdict(int)
        self._last_scan_stamp: dict[str, float] = {}
        self.first_stamp: float | None = None
        self.last_stamp: float | None = None
        self._no_flush = False
        self._lock: int | None = None

    # -- life cycle ------------------------------------------------------------------
    def open(self) -> BagWriter:
        """Create the bag (called by ``with``)."""
        if self._writer is not None:
            return self
        if self.path.exists() or self.path.is_symlink():
            if not self.overwrite:
                raise LogError(f"{self.path} exists already; give another path (a recording "
                               f"never overwrites one)")
            if self.path.is_dir() and not self.path.is_symlink():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        if not self.path.parent.is_dir():
            raise LogError(f"{self.path}: the folder {self.path.parent} does not exist")
        try:
            if self.ros1:
                from rosbags.rosbag1 import Writer as Writer1

                writer = Writer1(self.path)
            else:
                from rosbags.rosbag2 import StoragePlugin
                from rosbags.rosbag2 import Writer as Writer2

                plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
                writer = Writer2(self.path, version=Writer2.VERSION_LATEST,
                                 storage_plugin=plugin)
            writer.open()
        except OSError as e:
            raise LogError(f"{self.path}: cannot create the bag: {e}") from None
        self._writer = writer
        self._lock = _lock_recording(self.storage_file)
        return self

    @property
    def storage_file(self) -> Path:
        """The file the messages go to (a ROS 2 bag's ``.mcap``/``.db3`` in its folder)."""
        if self.ros1:
            return self.path
        return self.path / f"{self.path.name}{'.mcap' if self.storage == 'mcap' else '.db3'}"

    def close(self) -> None:
        """Finish the bag (index, metadata); idempotent."""
        writer, self._writer = self._writer, None
        lock, self._lock = self._lock, None
        try:
            if writer is not None:
                writer.close()
        finally:
            if lock is not None:
                os.close(lock)

    def flush(self) -> None:
        """Put everything written so far into the file, readable, and hand it to the OS.

        rosbags keeps messages in memory until a chunk reaches 1 MiB (MCAP, ROS 1) or
        the bag closes (sqlite3); a recorder killed before that leaves nothing. This
        closes the pending chunk (MCAP, ROS 1: a whole chunk record, which a reader of
        an unfinished bag, or ``navexec log repair``, can use) and flushes the file, or
        commits the sqlite3 transaction. The summary, index and metadata.yaml still
        come only from :meth:`close`. The OS has the bytes, which a killed process
        cannot lose; MCAP and ROS 1 files are not fsynced (a power cut may lose what
        the OS had not written yet; sqlite's commit is durable). It reaches into
        rosbags' writers: with a rosbags that lacks what is used, it warns once and
        does nothing.
        """
        w = self._writer
        if w is None or self._no_flush:
            return
        try:
            if self.ros1:
                chunk = w.chunks[-1]
                if chunk.connections:  # messages pending (not only connection records)
                    w.write_chunk(chunk)
                w.bio.flush()
            elif self.storage == "mcap":
                st = w.storage
                if st.chunk.msgs:
                    st.close_chunk()
                st.bio.flush()
            else:
                w.storage.conn.commit()
        except AttributeError as e:  # another rosbags: its writers' insides differ
            self._no_flush = True
            log.warning("bag %s: cannot flush with this rosbags version (%s); a recording "
                        "cut short by a crash loses what is not yet written", self.path, e)

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # A bag cut short by an error is still finished, so what was written reads back.
        self.close()

    @property
    def is_open(self) -> bool:
        """Whether messages can be written."""
        return self._writer is not None

    # -- low level ---------------------------------------------------------------------
    def _ns(self, stamp: float) -> int:
        t = float(stamp) + self.time_offset
        if not math.isfinite(t) or t < 0.0:
            raise ValueError(f"bag stamps must be finite and >= 0 s, got {stamp} "
                             f"(+ offset {self.time_offset})")
        return round(t * NS)

    def _conn(self, topic: str, msgtype: str) -> Any:
        key = f"{topic} {msgtype}"
        conn = self._conns.get(key)
        if conn is None:
            if self._writer is None:
                raise LogError(f"{self.path}: the bag is not open (use `with BagWriter(...)`)")
            static = topic.endswith("tf_static")
            if self.ros1:
                conn = self._writer.add_connection(topic, msgtype, typestore=self.store,
                                                   callerid="/navexec",
                                                   latching=1 if static else None)
            else:
                conn = self._writer.add_connection(
                    topic, msgtype, typestore=self.store,
                    offered_qos_profiles=_tf_static_qos() if static else ())
            self._conns[key] = conn
        return conn

    def write_message(self, topic: str, msgtype: str, msg: Any, stamp: float) -> None:
        """Serialise one rosbags message object and write it with log time ``stamp``."""
        ns = self._ns(stamp)
        conn = self._conn(topic, msgtype)
        if self.ros1:
            data = self.store.serialize_ros1(msg, msgtype)
        else:
            data = self.store.serialize_cdr(msg, msgtype)
        self._writer.write(conn, ns, data)
        self.counts[topic] += 1
        t = float(stamp)
        self.first_stamp = t if self.first_stamp is None else min(self.first_stamp, t)
        self.last_stamp = t if self.last_stamp is None else max(self.last_stamp, t)

    def _t(self, name: str) -> Any:
        return self.store.types[name]

    def _time(self, stamp: float) -> Any:
        sec, nsec = _split_ns(self._ns(stamp))
        return self._t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)

    def _header(self, stamp: float, frame_id: str, topic: str) -> Any:
        header = self._t("std_msgs/msg/Header")
        if self.ros1:
            seq = self._seq[topic]
            self._seq[topic] = seq + 1
            return header(seq=seq, stamp=self._time(stamp), frame_id=frame_id)
        return header(stamp=self._time(stamp), frame_id=frame_id)

    def _vec(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self._t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))

    def _quat(self, q: Sequence[float]) -> Any:
        x, y, z, w = (float(v) for v in q)
        return self._t("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)

    def _pose(self, pose: Pose2D, z: float = 0.0) -> Any:
        point = self._t("geometry_msgs/msg/Point")(x=float(pose.x), y=float(pose.y), z=float(z))
        return self._t("geometry_msgs/msg/Pose")(position=point,
                                                  orientation=self._quat(
                                                      _yaw_quaternion(pose.theta)))

    @staticmethod
    def _cov6(cov: ArrayLike | None, what: str) -> NDArray[np.float64]:
        """A 6x6 row-major ROS covariance (x y z roll pitch yaw) from a 3x3 (x y yaw)
        or 6x6 one; zeros (unknown) when None."""
        out = np.zeros((6, 6))
        if cov is not None:
            c = np.asarray(cov, dtype=float)
            if c.shape == (3, 3):
                idx = np.array([0, 1, 5])
                out[np.ix_(idx, idx)] = c
            elif c.shape in ((6, 6), (36,)):
                out = c.reshape(6, 6).copy()
            else:
                raise ValueError(f"{what} covariance must be 3x3 (x, y, yaw) or 6x6, "
                                 f"got shape {c.shape}")
        return out.reshape(36)

    # -- messages ------------------------------------------------------------------
    def write_scan(self, scan: LaserScan, topic: str = TOPICS["scan"],
                   frame_id: str | None = None) -> None:
        """A :class:`~nav_stack.scan.LaserScan` (in its own frame, origin at 0) as a
        ``sensor_msgs/msg/LaserScan`` stamped ``scan.stamp``."""
        if scan.origin != (0.0, 0.0):
            raise ValueError(f"write_scan: a ROS LaserScan starts at its frame's origin; "
                             f"this scan's origin is {scan.origin} (write scans in the "
                             f"sensor's frame)")
        a0, inc, ranges, inten = scan_to_ros(scan)
        prev = self._last_scan_stamp.get(topic)
        scan_time = scan.stamp - prev if prev is not None and scan.stamp > prev else 0.0
        self._last_scan_stamp[topic] = scan.stamp
        n = len(ranges)
        msg = self._t(LASER_SCAN)(
            header=self._header(scan.stamp, frame_id or scan.frame_id, topic),
            angle_min=float(a0),
            angle_max=float(a0 + inc * max(n - 1, 0)),
            angle_increment=float(inc),
            time_increment=0.0,
            scan_time=float(scan_time),
            range_min=float(scan.range_min),
            range_max=float(scan.range_max),
            ranges=ranges.astype(np.float32),
            intensities=inten.astype(np.float32),
        )
        self.write_message(topic, LASER_SCAN, msg, scan.stamp)

    def write_odometry(
        self,
        stamp: float,
        pose: Pose2D,
        twist: Sequence[float] = (0.0, 0.0),
        *,
        topic: str = TOPICS["odom"],
        frame_id: str = "odom",
        child_frame_id: str = "base_link",
        pose_covariance: ArrayLike | None = None,
        twist_covariance: ArrayLike | None = None,
    ) -> None:
        """``nav_msgs/msg/Odometry``: ``pose`` = odom_T_base_link; ``twist`` the body
        velocity in base_link, ``(v, w)`` or ``(vx, vy, w)`` (m/s, rad/s)."""
        tw = [float(v) for v in twist]
        if len(tw) == 2:
            vx, vy, w = tw[0], 0.0, tw[1]
        elif len(tw) == 3:
            vx, vy, w = tw
        else:
            raise ValueError(f"write_odometry: twist must be (v, w) or (vx, vy, w), got {twist}")
        t = self._t
        msg = t(ODOMETRY)(
            header=self._header(stamp, frame_id, topic),
            child_frame_id=child_frame_id,
            pose=t("geometry_msgs/msg/PoseWithCovariance")(
                pose=self._pose(pose), covariance=self._cov6(pose_covariance, "pose")),
            twist=t("geometry_msgs/msg/TwistWithCovariance")(
                twist=t(TWIST)(linear=self._vec(vx, vy), angular=self._vec(0.0, 0.0, w)),
                covariance=self._cov6(twist_covariance, "twist")),
        )
        self.write_message(topic, ODOMETRY, msg, stamp)

    def _transform(self, stamp: float, parent: str, child: str, pose: Pose2D | None,
                   translation: Sequence[float] | None, rotation: Sequence[float] | None,
                   topic: str) -> Any:
        if pose is not None:
            translation = (pose.x, pose.y, 0.0 if translation is None else translation[2])
            rotation = _yaw_quaternion(pose.theta) if rotation is None else rotation
        if translation is None or rotation is None:
            raise ValueError(f"transform {parent} -> {child}: give a Pose2D or a translation "
                             f"and a rotation")
        tf = self._t("geometry_msgs/msg/Transform")(translation=self._vec(*translation),
                                                    rotation=self._quat(rotation))
        return self._t(TRANSFORM_STAMPED)(header=self._header(stamp, parent, topic),
                                          child_frame_id=child, transform=tf)

    def write_tf(self, stamp: float, transforms: Iterable[tuple[str, str, Pose2D]],
                 topic: str = TOPICS["tf"]) -> None:
        """One ``tf2_msgs/msg/TFMessage`` of planar transforms ``(parent, child,
        parent_T_child)``, all stamped ``stamp``."""
        items = [self._transform(stamp, p, c, pose, None, None, topic)
                 for p, c, pose in transforms]
        if items:
            self.write_message(topic, TF_MESSAGE, self._t(TF_MESSAGE)(transforms=items), stamp)

    def write_static_tf(
        self,
        stamp: float,
        transforms: Iterable[tuple[str, str, Pose2D | tuple[Sequence[float], Sequence[float]]]],
        topic: str = TOPICS["tf_static"],
    ) -> None:
        """Fixed transforms on ``/tf_static`` (latched): each ``(parent, child, pose)``
        with a Pose2D or ``(translation xyz, rotation xyzw)`` for a full 3-D mount."""
        items = []
        for parent, child, value in transforms:
            if isinstance(value, Pose2D):
                items.append(self._transform(stamp, parent, child, value, None, None, topic))
            else:
                trans, rot = value
                items.append(self._transform(stamp, parent, child, None, trans, rot, topic))
        if items:
            self.write_message(topic, TF_MESSAGE, self._t(TF_MESSAGE)(transforms=items), stamp)

    def write_cmd_vel(self, stamp: float, v: float, w: float,
                      topic: str = TOPICS["cmd_vel"]) -> None:
        """``geometry_msgs/msg/Twist`` (m/s forward, rad/s about z), log time ``stamp``."""
        msg = self._t(TWIST)(linear=self._vec(v), angular=self._vec(0.0, 0.0, w))
        self.write_message(topic, TWIST, msg, stamp)

    def write_qr(self, stamp: float, text: str, topic: str = TOPICS["qr"]) -> None:
        """A QR code read by the camera: ``std_msgs/msg/String`` holding its text, with
        log time ``stamp`` (the camera frame's stamp)."""
        self.write_message(topic, STRING, self._t(STRING)(data=str(text)), stamp)

    def write_truth(self, stamp: float, pose: Pose2D, topic: str = TOPICS["truth"],
                    frame_id: str = "map") -> None:
        """The true pose map_T_base_link (simulation) as ``geometry_msgs/msg/PoseStamped``."""
        msg = self._t(POSE_STAMPED)(header=self._header(stamp, frame_id, topic),
                                    pose=self._pose(pose))
        self.write_message(topic, POSE_STAMPED, msg, stamp)

    def write_pose_estimate(self, stamp: float, pose: Pose2D, covariance: ArrayLike | None,
                            topic: str = TOPICS["amcl_pose"], frame_id: str = "map") -> None:
        """The localiser's estimate as ``geometry_msgs/msg/PoseWithCovarianceStamped``
        (``covariance`` 3x3 in x, y, yaw or 6x6)."""
        t = self._t
        msg = t(POSE_COV_STAMPED)(
            header=self._header(stamp, frame_id, topic),
            pose=t("geometry_msgs/msg/PoseWithCovariance")(
                pose=self._pose(pose), covariance=self._cov6(covariance, "pose estimate")))
        self.write_message(topic, POSE_COV_STAMPED, msg, stamp)


def scan_to_ros(scan: LaserScan) -> tuple[float, float, NDArray[np.float64],
                                            NDArray[np.float64]]:
    """``(angle_min, angle_increment, ranges, intensities)`` of a scan on an even grid.

    Even scans are taken as they are; uneven ones go on a grid of their median
    spacing, each ray in its nearest slot, the nearer return winning a shared slot.
    """
    a = np.asarray(scan.angles, dtype=float)
    r = np.asarray(scan.ranges, dtype=float)
    i = np.asarray(scan.intensities, dtype=float)
    n = len(a)
    if n < 2:
        return (float(a[0]) if n else 0.0), 0.0, r.copy(), i.copy()
    d = np.diff(a)
    inc = float(np.median(d))
    if inc <= 0.0:
        raise ValueError("write_scan: the scan's rays do not spread over any angle")
    if np.max(np.abs(d - inc)) <= 1e-6 * max(inc, 1e-9) + 1e-9:
        return float(a[0]), inc, r.copy(), i.copy()
    slot = np.rint((a - a[0]) / inc).astype(np.int64)
    m = int(slot[-1]) + 1
    # Per slot the ray nearest its angle... unless a nearer return shares it.
    key_r = np.where(np.isfinite(r), r, np.inf)
    order = np.lexsort((key_r, slot))
    first = order[np.unique(slot[order], return_index=True)[1]]
    out_r = np.full(m, np.nan)
    out_i = np.zeros(m)
    out_r[slot[first]] = r[first]
    out_i[slot[first]] = i[first]
    return float(a[0]), inc, out_r, out_i


# =================================================================================
# reading
# =================================================================================


def _sorted_unique(t: ArrayLike, poses: ArrayLike) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
    """Samples sorted by time, one per stamp (the last one of a repeated stamp wins)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(t) == 0:
        return np.zeros(0), np.zeros((0, 3))
    _, idx = np.unique(t[::-1], return_index=True)
    keep = len(t) - 1 - idx  # last occurrence of each stamp, in time order
    return t[keep], p[keep]


@dataclass
class _Series:
    """Stamped planar poses of one tf edge, in arrival order."""

    t: list[float] = field(default_factory=list)
    xyyaw: list[tuple[float, float, float]] = field(default_factory=list)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times sorted and unique, and the poses then."""
        return _sorted_unique(self.t, self.xyyaw)


def interpolate_poses(
    t: ArrayLike,
    poses: ArrayLike,
    query: ArrayLike,
    *,
    max_gap: float = math.inf,
    tolerance: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Poses ``(M, 3)`` sampled at sorted times ``t`` (M,), at the times ``query`` (N,).

    Between two samples: linear position and shortest-way heading, as tf does.
    Returns ``(N, 3)`` poses and an ``(N,)`` mask of where the answer is known: inside
    the samples across a gap of at most ``max_gap`` seconds, or outside them by at
    most ``tolerance`` (the end pose, held).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    q = np.asarray(query, dtype=float).reshape(-1)
    out = np.zeros((len(q), 3))
    if len(t) == 0:
        return out, np.zeros(len(q), dtype=bool)
    if len(t) == 1:
        out[:] = p[0]
        return out, np.abs(q - t[0]) <= tolerance
    i1 = np.clip(np.searchsorted(t, q, side="right"), 1, len(t) - 1)
    i0 = i1 - 1
    t0, t1 = t[i0], t[i1]
    f = np.clip((q - t0) / (t1 - t0), 0.0, 1.0)
    a, b = p[i0], p[i1]
    out[:, 0] = a[:, 0] + f * (b[:, 0] - a[:, 0])
    out[:, 1] = a[:, 1] + f * (b[:, 1] - a[:, 1])
    out[:, 2] = wrap_angle(a[:, 2] + f * wrap_angle(b[:, 2] - a[:, 2]))
    inside = (q >= t[0]) & (q <= t[-1])
    ok = np.where(inside, (t1 - t0) <= max_gap,
                  (q >= t[0] - tolerance) & (q <= t[-1] + tolerance))
    return out, ok


def _yaw(qx: ArrayLike, qy: ArrayLike, qz: ArrayLike, qw: ArrayLike) -> NDArray[np.float64]:
    """Heading (rotation about z, ZYX convention) of quaternions, vectorised."""
    qx, qy, qz, qw = (np.asarray(v, dtype=float) for v in (qx, qy, qz, qw))
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _stamp(header: Any) -> float:
    s = header.stamp
    return (int(s.sec) * NS + int(s.nanosec)) / NS  # exact to the nanosecond


def _pose_msg_xyq(pose: Any) -> tuple[float, float, float, float, float, float]:
    p, o = pose.position, pose.orientation
    return float(p.x), float(p.y), float(o.x), float(o.y), float(o.z), float(o.w)


@dataclass
class _Topic:
    name: str
    msgtype: str
    count: int
    connections: list[Any]


class _Bag:
    """An open bag: its topics, and its messages in time order with their index."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.reader: Any = None
        self.is_ros1 = False
        self.storage = ""
        #: not None for a bag that was not closed (read as it is): what is wrong with it
        self.note: str | None = None
        #: topic -> [first, last] log time (ns) of the messages iterated so far
        self.spans: dict[str, list[int]] = {}

    def __enter__(self) -> _Bag:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        path = self.path
        if not path.exists():
            raise LogError(f"{path}: no such file or folder")
        target = path
        if path.is_file() and path.suffix in ROS2_SUFFIXES:
            if not (path.parent / "metadata.yaml").is_file():
                if path.suffix == ".mcap" and _mcap_has_footer(path):
                    # an MCAP file on its own (copied out, Foxglove)
                    self.reader = _open_lone(path, _LoneMcap)
                    self.storage = "mcap"
                    return self
                return self._unfinished(path)  # a killed recording's, or a cut copy
            target = path.parent
        elif path.is_file() and path.suffix != ".bag":
            raise LogError(f"{path}: not a ROS bag (a ROS 1 bag is a .bag file, a ROS 2 bag a "
                           f"folder with metadata.yaml)")
        elif path.is_dir() and not (path / "metadata.yaml").is_file():
            data = _data_file(path)
            if data is None:
                raise LogError(f"{path}: a folder without metadata.yaml is not a ROS 2 bag")
            return self._unfinished(data)  # a killed recording: no metadata.yaml yet
        self.is_ros1 = target.suffix == ".bag" and target.is_file()
        if self.is_ros1 and _ros1_index_pos(target) == 0:  # a killed ROS 1 recording
            return self._unfinished(target)
        try:
            reader = AnyReader([target], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except Exception as e:  # rosbags raises many types; all mean "not readable"
            raise LogError(f"{path}: not a readable ROS bag ({_why(e)}); `navexec log repair "
                           f"{path}` recovers what it holds") from None
        self.reader = reader
        if self.is_ros1:
            self.storage = "bag"
        else:
            suffixes = {f.suffix for f in target.iterdir()}
            self.storage = ("mcap" if ".mcap" in suffixes
                            else "sqlite3" if ".db3" in suffixes else "other")
        return self

    def _unfinished(self, data: Path) -> _Bag:
        """Read a bag's storage file record by record (see :class:`_Unfinished`)."""
        reader = _open_unfinished(data)
        self.reader, self.is_ros1, self.storage = reader, reader.is_ros1, reader.storage
        self.note = reader.note(self.path)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.reader is not None:
            try:
                self.reader.close()
            except Exception as e:  # closing a broken bag must not hide the first error
                log.debug("closing %s: %s", self.path, e)
            self.reader = None

    def topics(self) -> dict[str, _Topic]:
        """Topics by name (a topic written by several connections is one topic)."""
        out: dict[str, _Topic] = {}
        for c in self.reader.connections:
            t = out.get(c.topic)
            count = max(int(c.msgcount), 0)
            if t is None:
                out[c.topic] = _Topic(c.topic, c.msgtype, count, [c])
            else:
                t.count += count
                t.connections.append(c)
                if t.msgtype != c.msgtype:
                    t.msgtype = f"{t.msgtype}|{c.msgtype}"
        return dict(sorted(out.items()))

    @property
    def start(self) -> float:
        return self.reader.start_time / NS if self.reader.message_count else 0.0

    @property
    def end(self) -> float:
        # rosbags' end time is one nanosecond past the last message
        return (self.reader.end_time - 1) / NS if self.reader.message_count else 0.0

    def messages(self, wanted: set[str],
                 once: set[str] = frozenset()) -> Iterator[tuple[int, str, str, int, Any]]:
        """``(index, topic, type, log time ns, message)`` of the topics ``wanted`` (of
        the topics ``once`` only their first message), in time order; ``index`` counts
        every message of the bag. Bad data raises LogError."""
        it = iter(self.reader.messages())
        index = -1
        seen: set[str] = set()
        while True:
            try:
                conn, ns, raw = next(it)
            except StopIteration:
                return
            except Exception as e:  # a broken chunk or record mid-file
                raise LogError(f"{self.path}: cannot read message {index + 1} (after "
                               f"{index + 1} good ones; truncated or corrupt file?): "
                               f"{_why(e)}") from None
            index += 1
            span = self.spans.get(conn.topic)
            if span is None:
                self.spans[conn.topic] = [ns, ns]
            else:
                span[0], span[1] = min(span[0], ns), max(span[1], ns)
            if conn.topic in once:
                if conn.topic in seen:
                    continue
                seen.add(conn.topic)
            elif conn.topic not in wanted:
                continue
            try:
                msg = self.reader.deserialize(raw, conn.msgtype)
            except Exception as e:
                raise LogError(f"{self.path}: message {index} ({conn.topic}, {conn.msgtype}, "
                               f"t {ns / NS:.3f} s) does not decode: {_why(e)}") from None
            yield index, conn.topic, conn.msgtype, ns, msg


def _open_lone(path: Path, cls: type) -> Any:
    reader = cls(path)
    try:
        reader.open()
    except LogError:
        raise
    except Exception as e:  # rosbags raises many types; all mean "not readable"
        raise LogError(f"{path}: not a readable MCAP file ({_why(e)})") from None
    return reader


class _LoneMcap:
    """An MCAP file without its bag's metadata.yaml, behind the part of rosbags'
    ``AnyReader`` interface that :class:`_Bag` uses."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2.storage_mcap import McapReader

        self.storage = McapReader(path)
        self.store: Any = None

    def open(self) -> None:
        self.storage.open()
        self.store = _typestore_of(self.storage.connections, ros1=False)

    def close(self) -> None:
        self.storage.close()

    @property
    def connections(self) -> list[Any]:
        return list(self.storage.connections)

    @property
    def message_count(self) -> int:
        return int(self.storage.metadata.message_count)

    @property
    def start_time(self) -> int:
        return int(self.storage.metadata.start_time)

    @property
    def end_time(self) -> int:
        return int(self.storage.metadata.end_time)

    def messages(self) -> Iterator[tuple[Any, int, bytes]]:
        return self.storage.messages(self.storage.connections)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        return self.store.deserialize_cdr(raw, msgtype)


# =================================================================================
# unfinished bags: what a killed recorder left, read as it is, and repaired
# =================================================================================

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_MCAP_OPS = {0x01: "header", 0x02: "footer", 0x03: "schema", 0x04: "channel",
             0x05: "message", 0x06: "chunk", 0x07: "message index", 0x08: "chunk index",
             0x09: "attachment", 0x0A: "attachment index", 0x0B: "statistics",
             0x0C: "metadata", 0x0D: "metadata index", 0x0E: "summary offset",
             0x0F: "data end"}
_ROS1_OPS = {2: "message", 3: "bag header", 4: "index", 5: "chunk", 6: "chunk info",
             7: "connection"}
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_NO_TIME = 2**63 - 1


class _TornError(ValueError):
    """A record (or a field in one) that runs past the bytes that hold it."""


def _typestore_of(connections: Iterable[Any], ros1: bool) -> Any:
    """A typestore of the message definitions a bag carries (as rosbags' AnyReader
    builds it), on top of the stock ROS 2 Humble / ROS 1 Noetic one when some
    connection has none."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    types: dict[str, Any] = {}
    fallback = False
    for c in connections:
        fmt, data = c.msgdef.format, c.msgdef.data
        if fmt == MessageDefinitionFormat.MSG and data:
            types.update(get_types_from_msg(data, c.msgtype))
        elif fmt == MessageDefinitionFormat.IDL and data:
            sep = "=" * 80 + "\n"
            parts = data.split(sep)[1:] if data.startswith(f"{sep}IDL: ") else [data]
            for part in parts:
                types.update(get_types_from_idl(part.split("\n", 1)[1]
                                                if part.startswith("IDL: ") else part))
        else:
            fallback = True
    stock = Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE
    store = get_typestore(stock if fallback else Stores.EMPTY)
    store.register(types)
    return store


def _merge(sources: list[Iterator[tuple[int, int, int, Any]]]) -> Iterator[tuple[int, Any]]:
    """``(log time, item)`` of several time-sorted sources, merged in time order.

    Each source yields ``(ns, source, n, item)``, first a marker ``(start, source, -1,
    None)`` so that no chunk is read before its time comes (as rosbags does)."""
    for ns, _, _, item in heapq.merge(*sources):
        if item is not None:
            yield ns, item


class _Unfinished:
    """A bag read record by record in file order, up to the first torn or corrupt
    record, for a bag without its index, summary or metadata.yaml (a recorder killed,
    or still recording), behind the part of rosbags' AnyReader that :class:`_Bag`
    uses. ``problem`` says where and why reading stopped early (None: at the end of
    what was written); ``kept`` is how many bytes of whole records were read of the
    file's ``size``; ``finished`` whether the file itself was closed (only its bag's
    metadata.yaml is missing)."""

    is_ros1 = False
    storage = ""
    unit = "record"  # what holds messages: an MCAP or ROS 1 chunk, an sqlite3 commit

    def __init__(self, path: Path) -> None:
        self.path = path
        self.connections: list[Any] = []
        self.store: Any = None
        self.problem: str | None = None
        self.finished = False
        self.kept = 0
        self.size = 0
        self.spans: dict[int, list[int]] = {}  # connection id -> [first, last] ns
        self.counts: dict[int, int] = defaultdict(int)

    def _saw(self, cid: int, ns: int) -> None:
        self.counts[cid] += 1
        span = self.spans.get(cid)
        if span is None:
            self.spans[cid] = [ns, ns]
        else:
            span[0], span[1] = min(span[0], ns), max(span[1], ns)

    def _done(self, connections: list[Any]) -> None:
        """Keep the connections with their counts and build the typestore."""
        self.connections = [c._replace(msgcount=self.counts.get(c.id, 0)) for c in connections]
        self.store = _typestore_of(self.connections, self.is_ros1)

    @property
    def message_count(self) -> int:
        return int(sum(self.counts.values()))

    @property
    def start_time(self) -> int:
        return min((s[0] for s in self.spans.values()), default=_NO_TIME)

    @property
    def end_time(self) -> int:  # one past the last message, as rosbags gives it
        return max((s[1] for s in self.spans.values()), default=-1) + 1

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        if self.is_ros1:
            return self.store.deserialize_ros1(raw, msgtype)
        return self.store.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        """Release the file (idempotent)."""

    def open(self) -> None:
        raise NotImplementedError

    def messages(self) -> Iterator[tuple[Any, int, bytes]]:
        raise NotImplementedError

    def missing(self) -> str:
        """What the file lacks, for :meth:`note`."""
        raise NotImplementedError

    def note(self, shown: Path) -> str:
        """One paragraph for ``log info`` and read_bag's warnings: what is missing, what
        was read, and the way out."""
        held = "committed" if self.unit == "commit" else f"in its whole {self.unit}s"
        text = (f"not closed cleanly (the recorder was killed, or is still recording): "
                f"{self.missing()}; read the {self.message_count} messages {held}")
        if self.problem:
            text += f", and stopped at byte {self.kept} of {self.size}: {self.problem}"
            if "torn" in self.problem:
                text += " (a torn tail: what was being written when it stopped)"
        return text + f". `navexec log repair {shown}` makes a complete bag of it."


def _mcap_str(b: bytes | memoryview, i: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(b, i)
    i += 4
    if i + n > len(b):
        raise _TornError("a string runs past its record")
    return bytes(b[i:i + n]).decode(), i + n


def _mcap_records(buf: bytes | memoryview) -> Iterator[tuple[int, int, memoryview]]:
    """``(op, offset, body)`` of the MCAP records in a chunk's data."""
    view = memoryview(buf)
    i, n = 0, len(view)
    while i < n:
        if n - i < 9:
            raise _TornError(f"a record header is cut at byte {i} of the chunk's data")
        op = view[i]
        (length,) = _U64.unpack_from(view, i + 1)
        if length > n - i - 9:
            raise _TornError(f"a {_MCAP_OPS.get(op, 'record')} at byte {i} of the chunk's data "
                        f"runs past it")
        yield op, i, view[i + 9:i + 9 + length]
        i += 9 + length


def _mcap_chunk_data(body: bytes | memoryview) -> bytes:
    """The records of an MCAP chunk record's body, decompressed and checked."""
    from rosbags.rosbag2.storage_mcap import decompress

    _, _, size = struct.unpack_from("<QQQ", body, 0)
    (crc,) = _U32.unpack_from(body, 24)
    compression, i = _mcap_str(body, 28)
    (length,) = _U64.unpack_from(body, i)
    i += 8
    if i + length > len(body):
        raise _TornError("its data runs past the record")
    return decompress(bytes(body[i:i + length]), compression, size, crc)


class _ChunkedScan(_Unfinished):
    """An unfinished bag of chunks (MCAP, ROS 1) and messages outside them, read from
    one open file: ``_chunks`` ends each entry with the chunk's first stamp (ns),
    ``_loose`` holds ``(ns, connection, offset, length)``; a subclass decodes one chunk
    (:meth:`_chunk_messages`). Messages come out in time order, a chunk decoded only
    when the merge reaches its first stamp."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._f: Any = None
        self._chunks: list[tuple[Any, ...]] = []
        self._loose: list[tuple[int, int, int, int]] = []

    def _chunk_messages(self, chunk: Any) -> list[tuple[int, int, bytes]]:
        """``(ns, connection, raw)`` of every message in ``chunk``, in file order."""
        raise NotImplementedError

    def messages(self) -> Iterator[tuple[Any, int, bytes]]:
        conns = {c.id: c for c in self.connections}

        def chunk(k: int, c: tuple[Any, ...]) -> Iterator[Any]:
            yield c[-1], k, -1, None
            msgs = sorted(self._chunk_messages(c), key=lambda m: m[0])
            for j, (ns, cid, raw) in enumerate(msgs):
                yield ns, k, j, (cid, raw)

        def loose(k: int) -> Iterator[Any]:
            for j, (ns, cid, offset, length) in enumerate(sorted(self._loose)):
                self._f.seek(offset)
                yield ns, k, j, (cid, self._f.read(length))

        sources = [chunk(k, c) for k, c in enumerate(self._chunks)]
        sources.append(loose(len(sources)))
        for ns, (cid, raw) in _merge(sources):
            conn = conns.get(cid)
            if conn is not None:
                yield conn, ns, raw

    def close(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            f.close()


class _McapScan(_ChunkedScan):
    """An MCAP file without its summary and footer (or without its bag's
    metadata.yaml), read chunk by chunk; see :class:`_Unfinished`."""

    storage = "mcap"
    unit = "chunk"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._chunks: list[tuple[int, int, int]] = []  # (body offset, length, first ns)
        self._schemas: dict[int, tuple[str, str, str]] = {}
        self._channels: dict[int, tuple[int, str, str, bytes]] = {}

    def open(self) -> None:
        f = self._f = self.path.open("rb")
        self.size = os.fstat(f.fileno()).st_size
        if f.read(8) != _MCAP_MAGIC:
            raise LogError(f"{self.path}: not an MCAP file (it does not start with the MCAP "
                           f"magic bytes)")
        pos = self.kept = 8
        while True:
            head = f.read(9)
            if not head:
                break
            op = head[0]
            name = _MCAP_OPS.get(op, f"op 0x{op:02x}")
            if len(head) < 9:
                self.problem = f"the file ends inside the header of the record at byte {pos}"
                break
            (length,) = _U64.unpack_from(head, 1)
            if op == 0:
                self.problem = f"no MCAP record at byte {pos} (zero bytes)"
                break
            if length > self.size - pos - 9:
                self.problem = (f"the {name} record there is torn (it has "
                                f"{self.size - pos - 9} of its {length} bytes)")
                break
            if op in (0x0F, 0x02):  # data end, or a footer: the summary follows
                self.finished = True
                break
            if op in (0x01, 0x03, 0x04, 0x05, 0x06):
                body = f.read(length)
                try:
                    self._record(op, memoryview(body), pos)
                except LogError:
                    raise
                except Exception as e:  # struct, unicode, decompressors: all "corrupt"
                    self.problem = f"the {name} record there is corrupt ({_why(e)})"
                    break
            else:
                f.seek(length, 1)
            pos += 9 + length
            self.kept = pos
        self._done(self._connections())

    def _record(self, op: int, body: memoryview, pos: int) -> None:
        if op == 0x01:
            profile, _ = _mcap_str(body, 0)
            if profile != "ros2":
                raise LogError(f"{self.path}: an MCAP file of profile {profile!r}, not a ROS 2 "
                               f"bag")
        elif op == 0x06:
            data = _mcap_chunk_data(body)
            seen: list[tuple[int, int]] = []
            for inner, _, rec in _mcap_records(data):
                if inner == 0x05:
                    if len(rec) < 22:
                        raise _TornError("a message record is shorter than its header")
                    seen.append((_U16.unpack_from(rec, 0)[0], _U64.unpack_from(rec, 6)[0]))
                elif inner in (0x03, 0x04):
                    self._definition(inner, rec)
            self._chunks.append((pos + 9, len(body), min((ns for _, ns in seen),
                                                         default=0)))
            for cid, ns in seen:
                if cid in self._channels:
                    self._saw(cid, ns)
        elif op == 0x05:
            if len(body) < 22:
                raise _TornError("the message record is shorter than its header")
            cid, ns = _U16.unpack_from(body, 0)[0], _U64.unpack_from(body, 6)[0]
            if cid in self._channels:
                self._loose.append((ns, cid, pos + 9 + 22, len(body) - 22))
                self._saw(cid, ns)
        else:
            self._definition(op, body)

    def _definition(self, op: int, rec: memoryview) -> None:
        (key,) = _U16.unpack_from(rec, 0)
        if op == 0x03:  # schema: id, name, encoding, data
            name, i = _mcap_str(rec, 2)
            encoding, i = _mcap_str(rec, i)
            data, _ = _mcap_str(rec, i)
            self._schemas[key] = (name, encoding, data)
        else:  # channel: id, schema id, topic, message encoding, metadata
            (schema,) = _U16.unpack_from(rec, 2)
            topic, i = _mcap_str(rec, 4)
            encoding, i = _mcap_str(rec, i)
            (n,) = _U32.unpack_from(rec, i)
            if i + 4 + n > len(rec):
                raise _TornError("the channel's metadata runs past its record")
            self._channels[key] = (schema, topic, encoding, bytes(rec[i + 4:i + 4 + n]))

    def _connections(self) -> list[Any]:
        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag2,
            MessageDefinition,
            MessageDefinitionFormat,
        )
        from rosbags.rosbag2.storage_mcap import get_qos

        formats = {"ros2msg": MessageDefinitionFormat.MSG, "ros2idl": MessageDefinitionFormat.IDL,
                   "omgidl": MessageDefinitionFormat.IDL}
        out = []
        for cid, (schema, topic, encoding, meta) in sorted(self._channels.items()):
            name, fmt, data = self._schemas.get(schema, ("__schemaless__", "", ""))
            msgdef = MessageDefinition(formats.get(fmt, MessageDefinitionFormat.NONE), data)
            out.append(Connection(cid, topic, name, msgdef, "", 0,
                                  ConnectionExtRosbag2(encoding, get_qos(meta)), self))
        return out

    def missing(self) -> str:
        if self.finished:
            return "its bag folder has no metadata.yaml"
        return "the MCAP file has no summary and footer"

    def _chunk_messages(self, chunk: tuple[int, int, int]) -> list[tuple[int, int, bytes]]:
        offset, length, _ = chunk
        self._f.seek(offset)
        data = _mcap_chunk_data(memoryview(self._f.read(length)))
        return [(_U64.unpack_from(rec, 6)[0], _U16.unpack_from(rec, 0)[0], bytes(rec[22:]))
                for op, _, rec in _mcap_records(data) if op == 0x05]


def _ros1_fields(header: bytes | memoryview) -> dict[str, bytes]:
    """The ``name=value`` fields of a ROS 1 record header."""
    out: dict[str, bytes] = {}
    i, n = 0, len(header)
    while i < n:
        (size,) = _U32.unpack_from(header, i)
        i += 4
        if i + size > n:
            raise _TornError("a header field runs past its header")
        name, sep, value = bytes(header[i:i + size]).partition(b"=")
        if not sep:
            raise ValueError("a header field has no '='")
        out[name.decode()] = value
        i += size
    return out


def _ros1_records(buf: bytes | memoryview) -> Iterator[tuple[dict[str, bytes], memoryview]]:
    """``(header fields, data)`` of the ROS 1 records in a chunk's data."""
    view = memoryview(buf)
    i, n = 0, len(view)
    while i < n:
        (hlen,) = _U32.unpack_from(view, i)
        if i + 8 + hlen > n:
            raise _TornError(f"a record at byte {i} of the chunk's data runs past it")
        fields = _ros1_fields(view[i + 4:i + 4 + hlen])
        (dlen,) = _U32.unpack_from(view, i + 4 + hlen)
        start = i + 8 + hlen
        if start + dlen > n:
            raise _TornError(f"a record at byte {i} of the chunk's data runs past it")
        yield fields, view[start:start + dlen]
        i = start + dlen


def _ros1_op(fields: dict[str, bytes]) -> int:
    op = fields.get("op", b"")
    if len(op) != 1:
        raise ValueError("a record without its op field")
    return op[0]


def _ros1_time(value: bytes) -> int:
    sec, nsec = struct.unpack("<II", value)
    return sec * NS + nsec


def _ros1_chunk_data(fields: dict[str, bytes], data: bytes | memoryview) -> bytes:
    compression = fields.get("compression", b"none").decode()
    (size,) = _U32.unpack(fields["size"])
    if compression == "none":
        raw = bytes(data)
    elif compression == "bz2":
        import bz2

        raw = bz2.decompress(data)
    elif compression == "lz4":
        from lz4.frame import decompress as lz4_decompress  # type: ignore[import-untyped]

        raw = lz4_decompress(data)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(raw) != size:
        raise ValueError(f"the chunk holds {len(raw)} bytes, its header says {size}")
    return raw


def _ros1_index_pos(path: Path) -> int | None:
    """Where a ROS 1 bag's index starts (0: never written; None: no bag header)."""
    try:
        with path.open("rb") as f:
            if f.read(13) != _ROS1_MAGIC:
                return None
            (hlen,) = _U32.unpack(f.read(4))
            fields = _ros1_fields(f.read(hlen))
        if _ros1_op(fields) != 3:
            return None
        return int(_U64.unpack(fields["index_pos"])[0])
    except (OSError, ValueError, KeyError, struct.error):
        return None


class _Ros1Scan(_ChunkedScan):
    """A ROS 1 bag without its index (or with a broken one), read chunk by chunk up to
    where the index starts; see :class:`_Unfinished`."""

    is_ros1 = True
    storage = "bag"
    unit = "chunk"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._chunks: list[tuple[int, int, dict[str, bytes], int]] = []  # + fields
        self._conns: dict[int, Any] = {}

    def open(self) -> None:
        f = self._f = self.path.open("rb")
        self.size = os.fstat(f.fileno()).st_size
        if f.read(13) != _ROS1_MAGIC:
            raise LogError(f"{self.path}: not a ROS 1 bag (it does not start with "
                           f"'#ROSBAG V2.0')")
        pos = self.kept = 13
        index_pos = 0
        while not (index_pos and pos >= index_pos):
            head = f.read(4)
            if not head:
                break
            op = 0
            try:
                (hlen,) = _U32.unpack(head) if len(head) == 4 else (self.size,)
                if pos + 8 + hlen > self.size:
                    self.problem = "the record there is torn (its header runs past the file's end)"
                    break
                fields = _ros1_fields(f.read(hlen))
                op = _ros1_op(fields)
                (dlen,) = _U32.unpack(f.read(4))
                start = pos + 8 + hlen
                if start + dlen > self.size:
                    self.problem = (f"the {_ROS1_OPS.get(op, 'unknown')} record there is torn "
                                    f"(it has {self.size - start} of its {dlen} bytes)")
                    break
                if op == 6:  # a chunk info: the index of a closed bag begins
                    self.finished = True
                    break
                if op in (2, 3, 5, 7):
                    data = memoryview(f.read(dlen))
                    if op == 3:
                        index_pos = int(_U64.unpack(fields["index_pos"])[0])
                    else:
                        self._record(op, fields, data, start)
                elif op == 4:
                    f.seek(dlen, 1)
                else:
                    raise ValueError(f"unknown record op {op}")
            except (ValueError, KeyError, struct.error, UnicodeDecodeError, OSError) as e:
                name = _ROS1_OPS.get(op)
                self.problem = (f"the {name + ' ' if name else ''}record there is corrupt "
                                f"({_why(e)})")
                break
            pos = start + dlen
            self.kept = pos
        if index_pos and pos >= index_pos:
            self.finished = True
        self._done(list(self._conns.values()))

    def _record(self, op: int, fields: dict[str, bytes], data: memoryview,
                start: int) -> None:
        if op == 7:
            self._connection(fields, data)
        elif op == 2:
            cid, ns = _U32.unpack(fields["conn"])[0], _ros1_time(fields["time"])
            if cid in self._conns:
                self._loose.append((ns, cid, start, len(data)))
                self._saw(cid, ns)
        else:  # a chunk
            seen = []
            for inner, rec in _ros1_records(_ros1_chunk_data(fields, data)):
                iop = _ros1_op(inner)
                if iop == 7:
                    self._connection(inner, rec)
                elif iop == 2:
                    seen.append((_U32.unpack(inner["conn"])[0], _ros1_time(inner["time"])))
            self._chunks.append((start, len(data), fields,
                                 min((ns for _, ns in seen), default=0)))
            for cid, ns in seen:
                if cid in self._conns:
                    self._saw(cid, ns)

    def _connection(self, fields: dict[str, bytes], data: memoryview) -> None:
        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag1,
            MessageDefinition,
            MessageDefinitionFormat,
        )
        from rosbags.typesys.msg import normalize_msgtype

        cid = int(_U32.unpack(fields["conn"])[0])
        if cid in self._conns:
            return
        d = _ros1_fields(data)
        latching = d.get("latching", b"").decode()
        self._conns[cid] = Connection(
            cid, fields["topic"].decode(), normalize_msgtype(d["type"].decode()),
            MessageDefinition(MessageDefinitionFormat.MSG, d["message_definition"].decode()),
            d["md5sum"].decode(), 0,
            ConnectionExtRosbag1(d["callerid"].decode() if "callerid" in d else None,
                                 int(latching) if latching else None), self)

    def missing(self) -> str:
        if self.finished:
            return "its index is broken"
        return "the bag has no index"

    def _chunk_messages(self, chunk: tuple[int, int, dict[str, bytes], int]
                        ) -> list[tuple[int, int, bytes]]:
        offset, length, fields, _ = chunk
        self._f.seek(offset)
        return [(_ros1_time(h["time"]), _U32.unpack(h["conn"])[0], bytes(rec))
                for h, rec in _ros1_records(_ros1_chunk_data(fields, self._f.read(length)))
                if _ros1_op(h) == 2]


class _Sqlite3Scan(_Unfinished):
    """A ROS 2 sqlite3 bag without its metadata.yaml: what the recorder committed
    (sqlite's journal rolls an interrupted transaction back when the file is opened);
    see :class:`_Unfinished`."""

    storage = "sqlite3"
    unit = "commit"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._db: Any = None

    def open(self) -> None:
        import sqlite3

        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag2,
            MessageDefinition,
            MessageDefinitionFormat,
        )
        from rosbags.rosbag2.metadata import parse_qos

        formats = {"ros2msg": MessageDefinitionFormat.MSG, "ros2idl": MessageDefinitionFormat.IDL,
                   "idl": MessageDefinitionFormat.IDL}
        try:
            # read-write: a hot journal (a transaction the killed recorder left) is
            # rolled back, as sqlite does on any open
            db = self._db = sqlite3.connect(f"file:{self.path}?mode=rw", uri=True, timeout=5.0)
            topics = db.execute("SELECT id, name, type, serialization_format, "
                                "offered_qos_profiles FROM topics").fetchall()
            try:
                hashes = dict(db.execute("SELECT id, type_description_hash FROM topics"))
                defs = {t: (e, d) for t, e, d in db.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions")}
            except sqlite3.OperationalError:  # older bags: no definitions
                hashes, defs = {}, {}
            for cid, n, first, last in db.execute(
                    "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                    "GROUP BY topic_id"):
                self.counts[cid] = int(n)
                self.spans[cid] = [int(first), int(last)]
            self.finished = db.execute("SELECT COUNT(*) FROM metadata").fetchone()[0] > 0
        except sqlite3.Error as e:
            raise LogError(f"{self.path}: not a readable sqlite3 bag ({e})") from None
        conns = []
        for cid, name, msgtype, serialization, qos in topics:
            fmt, text = defs.get(msgtype, ("", ""))
            conns.append(Connection(
                cid, name, msgtype,
                MessageDefinition(formats.get(fmt, MessageDefinitionFormat.NONE), text),
                hashes.get(cid, ""), 0, ConnectionExtRosbag2(serialization, parse_qos(qos)),
                self))
        self.size = self.kept = self.path.stat().st_size
        self._done(conns)

    def missing(self) -> str:
        return "its bag folder has no metadata.yaml"

    def messages(self) -> Iterator[tuple[Any, int, bytes]]:
        conns = {c.id: c for c in self.connections}
        for cid, ns, raw in self._db.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"):
            conn = conns.get(cid)
            if conn is not None:
                yield conn, int(ns), bytes(raw)

    def close(self) -> None:
        db, self._db = self._db, None
        if db is not None:
            db.close()


_SCANS: dict[str, type[_Unfinished]] = {".mcap": _McapScan, ".db3": _Sqlite3Scan,
                                        ".bag": _Ros1Scan}


def _open_unfinished(path: Path) -> _Unfinished:
    """Scan a storage file with the reader of its kind (see :class:`_Unfinished`)."""
    reader = _SCANS[path.suffix](path)
    try:
        reader.open()
    except LogError:
        reader.close()
        raise
    except Exception as e:  # OSError, a type definition rosbags rejects, ...
        reader.close()
        raise LogError(f"{path}: not a readable bag ({_why(e)})") from None
    return reader


def _mcap_has_footer(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            if f.seek(0, 2) < 8 + 37:
                return False
            f.seek(-8, 2)
            return f.read(8) == _MCAP_MAGIC
    except OSError:
        return False


def _data_file(folder: Path) -> Path | None:
    """The storage file of a ROS 2 bag folder that has no metadata.yaml: the one
    named after the folder, else the only .mcap or .db3 in it."""
    for suffix in ROS2_SUFFIXES:
        named = folder / f"{folder.name}{suffix}"
        if named.is_file():
            return named
    found = sorted(p for p in folder.iterdir() if p.suffix in ROS2_SUFFIXES and p.is_file())
    if len(found) > 1:
        raise LogError(f"{folder}: a folder without metadata.yaml holding several bag files "
                       f"({', '.join(p.name for p in found)}); give the one to read")
    return found[0] if found else None


def _why(e: BaseException) -> str:
    text = re.sub(r"\('(.*?)',\)", r"\1", str(e).strip()) or type(e).__name__
    low = text.lower()
    if any(k in low for k in ("magic", "footer", "truncat", "index", "unexpected end",
                              "malformed", "eof", "not a database")):
        text += " - the file looks truncated or corrupt (did the recording finish?)"
    return text


def _listing(topics: dict[str, _Topic]) -> str:
    if not topics:
        return "the bag has no topics"
    return "topics: " + ", ".join(f"{t.name} ({t.msgtype}, {t.count})" for t in topics.values())


def _pick(topics: dict[str, _Topic], given: str | None, types: Sequence[str], what: str,
          preferred: str, option: str, path: Path, *, required: bool,
          exclude: Sequence[str] = ()) -> str | None:
    """The topic of ``what``: the one given (checked), else the only one of ``types``,
    else ``preferred`` among several; None or an error listing the topics otherwise."""
    if given is not None:
        t = topics.get(given)
        if t is None:
            raise LogError(f"{path}: no topic {given!r} for the {what}; {_listing(topics)}")
        if t.msgtype not in types:
            raise LogError(f"{path}: topic {given!r} is {t.msgtype}, but the {what} must be "
                           f"one of {', '.join(types)}")
        return given
    cands = [n for n, t in topics.items() if t.msgtype in types and t.count > 0
             and not any(x in n.lower() for x in exclude)]
    if len(cands) == 1:
        return cands[0]
    if len(cands) > 1:
        if preferred in cands:
            return preferred
        raise LogError(f"{path}: several topics could hold the {what} "
                       f"({', '.join(cands)}); choose one with {option}")
    if required:
        raise LogError(f"{path}: no {' or '.join(types)} topic for the {what}; "
                       f"{_listing(topics)}")
    return None


class _TfGraph:
    """The bag's transforms: each edge (parent, child) static or a time series."""

    def __init__(self) -> None:
        self.static: dict[tuple[str, str], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self.dynamic: dict[tuple[str, str], _Series] = {}
        self.counts: dict[tuple[str, str], int] = defaultdict(int)

    def add(self, msg: Any, static: bool) -> None:
        for tr in msg.transforms:
            parent = tr.header.frame_id.lstrip("/")
            child = tr.child_frame_id.lstrip("/")
            tt, q = tr.transform.translation, tr.transform.rotation
            key = (parent, child)
            self.counts[key] += 1
            if static:
                self.static[key] = (np.array([tt.x, tt.y, tt.z], dtype=float),
                                    np.array([q.x, q.y, q.z, q.w], dtype=float))
            else:
                s = self.dynamic.setdefault(key, _Series())
                s.t.append(_stamp(tr.header))
                s.xyyaw.append((float(tt.x), float(tt.y), float(_yaw(q.x, q.y, q.z, q.w))))

    def frames(self) -> set[str]:
        return {f for key in (*self.static, *self.dynamic) for f in key}

    def path(self, a: str, b: str) -> list[tuple[str, str, bool]] | None:
        """Edges from frame ``a`` to ``b``: ``(parent, child, forward)``; None if unlinked."""
        if a == b:
            return []
        nbrs: dict[str, list[tuple[str, tuple[str, str, bool]]]] = defaultdict(list)
        for p, c in {*self.static, *self.dynamic}:
            nbrs[p].append((c, (p, c, True)))
            nbrs[c].append((p, (p, c, False)))
        prev: dict[str, tuple[str, tuple[str, str, bool]] | None] = {a: None}
        todo = deque([a])
        while todo:
            f = todo.popleft()
            if f == b:
                break
            for g, edge in nbrs[f]:
                if g not in prev:
                    prev[g] = (f, edge)
                    todo.append(g)
        if b not in prev:
            return None
        out = []
        f = b
        while prev[f] is not None:
            g, edge = prev[f]
            out.append(edge)
            f = g
        return out[::-1]

    def static_rt(self, a: str, b: str) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The 3-D transform a_T_b (rotation matrix, translation) along static edges and
        the first sample of dynamic ones; None when the frames are not linked."""
        edges = self.path(a, b)
        if edges is None:
            return None
        rot, trans = np.eye(3), np.zeros(3)
        for p, c, forward in edges:
            if (p, c) in self.static:
                t_e, q_e = self.static[(p, c)]
                r_e = _quat_matrix(q_e)
            else:
                s = self.dynamic[(p, c)]
                x, y, th = s.xyyaw[0]
                t_e = np.array([x, y, 0.0])
                r_e = _quat_matrix(np.array([0.0, 0.0, math.sin(th / 2), math.cos(th / 2)]))
            if not forward:
                r_e, t_e = r_e.T, -(r_e.T @ t_e)
            trans = trans + rot @ t_e
            rot = rot @ r_e
        return rot, trans

    def chain_at(self, a: str, b: str, query: NDArray[np.float64], *, max_gap: float,
                 tolerance: float) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        """Planar a_T_b at each of ``query`` along the chain (each edge interpolated);
        None when the frames are not linked."""
        edges = self.path(a, b)
        if edges is None:
            return None
        out = np.zeros((len(query), 3))
        ok = np.ones(len(query), dtype=bool)
        for p, c, forward in edges:
            if (p, c) in self.dynamic:
                t, poses = self.dynamic[(p, c)].arrays()
                e, good = interpolate_poses(t, poses, query, max_gap=max_gap,
                                            tolerance=tolerance)
                ok &= good
            else:
                t_e, q_e = self.static[(p, c)]
                e = np.broadcast_to(np.array([t_e[0], t_e[1], float(_yaw(*q_e))]),
                                    (len(query), 3))
            out = compose_arrays(out, e if forward else inverse_arrays(e))
        return out, ok


def _quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {tuple(q)} has no direction")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _scan_from_msg(msg: Any, stamp: float) -> LaserScan:
    ranges = np.asarray(msg.ranges, dtype=float)
    n = len(ranges)
    inc = float(msg.angle_increment)
    if n > 1 and (not math.isfinite(inc) or inc == 0.0):
        raise ValueError(f"angle_increment is {inc} for {n} rays")
    angles = wrap_angle(float(msg.angle_min) + inc * np.arange(n))
    inten = np.asarray(msg.intensities, dtype=float)
    if len(inten) != n:
        inten = None  # ROS allows an empty intensities array
    return LaserScan(stamp=stamp, angles=np.atleast_1d(angles), ranges=ranges,
                     intensities=inten, frame_id=msg.header.frame_id.lstrip("/") or "laser",
                     range_min=float(msg.range_min), range_max=float(msg.range_max))


def _pose_of(msg: Any, msgtype: str) -> tuple[str, tuple[float, ...]]:
    """(frame, x y qx qy qz qw) of a pose-like message."""
    if msgtype == POSE_STAMPED:
        return msg.header.frame_id, _pose_msg_xyq(msg.pose)
    if msgtype in (POSE_COV_STAMPED, ODOMETRY):
        return msg.header.frame_id, _pose_msg_xyq(msg.pose.pose)
    tt, q = msg.transform.translation, msg.transform.rotation  # TransformStamped
    return msg.header.frame_id, (tt.x, tt.y, q.x, q.y, q.z, q.w)


def _to_series(rows: list[tuple[float, tuple[float, ...]]]) -> tuple[NDArray[np.float64],
                                                                      NDArray[np.float64]]:
    """``(t, x y qx qy qz qw)`` rows -> sorted unique times and (N, 3) planar poses."""
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    t = np.array([r[0] for r in rows], dtype=float)
    v = np.array([r[1] for r in rows], dtype=float)
    poses = np.column_stack([v[:, 0], v[:, 1], _yaw(v[:, 2], v[:, 3], v[:, 4], v[:, 5])])
    return _sorted_unique(t, poses)


def _pick_truth(topics: dict[str, _Topic], given: str | None, path: Path) -> str | None:
    """The true-pose topic: the one given ('' for none), else the one pose topic with
    "truth" in its name (``/truth`` among several)."""
    if given == "":
        return None
    if given is not None:
        return _pick(topics, given, POSE_TYPES, "true pose", TOPICS["truth"], "", path,
                     required=True)
    named = [n for n, t in topics.items() if t.msgtype in POSE_TYPES and "truth" in n.lower()]
    if len(named) == 1:
        return named[0]
    if len(named) > 1:
        if TOPICS["truth"] in named:
            return TOPICS["truth"]
        raise LogError(f"{path}: several topics could hold the true pose "
                       f"({', '.join(named)}); choose one with truth_topic (--truth-topic), "
                       f"or '' for none")
    return None


def read_bag(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    truth_topic: str | None = None,
    odom_frame: str = "odom",
    base_frame: str = "base_link",
    max_gap: float = 1.0,
    tolerance: float = 0.1,
) -> DriveLog:
    """A ROS 1 or ROS 2 bag as a :class:`~nav_stack.drivelog.DriveLog` (see the module
    docstring).

    ``odom_topic="tf"`` takes odometry from the tf chain ``odom_frame`` →
    ``base_frame`` even when the bag has an Odometry topic; ``truth_topic=""`` reads no
    true pose. ``max_gap`` (s) is the longest gap between two odometry (or truth)
    samples a scan may be interpolated across, ``tolerance`` (s) how far beyond the
    first or last sample a scan may be and take that sample. The extras hold
    ``cmd_vel`` ``(times, (N, 2) v w)``, ``qr`` ``[(stamp, text)]``, ``amcl_pose``
    ``(times, (N, 3))`` when the bag has them, ``topics`` (what was read from where)
    and ``warnings``.
    """
    path = Path(path)
    warnings: list[str] = []

    def warn(msg: str) -> None:
        warnings.append(msg)
        log.warning("%s: %s", path, msg)

    with _Bag(path) as bag:
        if bag.note is not None:
            warn(bag.note)
        topics = bag.topics()
        scan_t = _pick(topics, scan_topic, (LASER_SCAN,), "laser scans", TOPICS["scan"],
                       "scan_topic (--scan-topic)", path, required=True)
        truth_t = _pick_truth(topics, truth_topic, path)
        use_tf = odom_topic == "tf"
        odom_t: str | None = None
        if not use_tf:
            odom_t = _pick(topics, odom_topic, (ODOMETRY,), "odometry", TOPICS["odom"],
                           "odom_topic (--odom-topic, or 'tf')", path, required=False,
                           exclude=NOT_ODOMETRY)
            if odom_t is not None and odom_t == truth_t:
                odom_t = None
            use_tf = odom_t is None
        tf_topics = {n for n, t in topics.items() if t.msgtype in TF_TYPES}
        extra_types = {TWIST: "cmd_vel", TWIST_STAMPED: "cmd_vel", STRING: "qr",
                       POSE_COV_STAMPED: "amcl_pose"}
        extra_topics = {n: extra_types[t.msgtype] for n, t in topics.items()
                        if t.msgtype in extra_types and (
                            (extra_types[t.msgtype] == "cmd_vel" and "cmd_vel" in n)
                            or (extra_types[t.msgtype] == "qr" and n == TOPICS["qr"])
                            or (extra_types[t.msgtype] == "amcl_pose" and "amcl" in n))}
        wanted = {scan_t, *tf_topics, *extra_topics}
        wanted |= {x for x in (odom_t, truth_t) if x is not None}

        scans: list[LaserScan] = []
        odom_rows: list[tuple[float, tuple[float, ...]]] = []
        odom_child = ""
        truth_rows: list[tuple[float, tuple[float, ...]]] = []
        graph = _TfGraph()
        cmd: list[tuple[float, float, float]] = []
        qr: list[tuple[float, str]] = []
        amcl_rows: list[tuple[float, tuple[float, ...]]] = []
        for index, topic, msgtype, ns, msg in bag.messages(wanted):
            try:
                if topic == scan_t:
                    scans.append(_scan_from_msg(msg, _stamp(msg.header)))
                elif topic == odom_t:
                    odom_rows.append((_stamp(msg.header), _pose_of(msg, msgtype)[1]))
                    odom_child = odom_child or msg.child_frame_id.lstrip("/")
                elif topic == truth_t:
                    t = (_stamp(msg.header) if hasattr(msg, "header") else ns / NS)
                    truth_rows.append((t, _pose_of(msg, msgtype)[1]))
                elif topic in tf_topics:
                    graph.add(msg, static="static" in topic)
                elif extra_topics.get(topic) == "cmd_vel":
                    tw = msg.twist if msgtype == TWIST_STAMPED else msg
                    t = _stamp(msg.header) if msgtype == TWIST_STAMPED else ns / NS
                    cmd.append((t, float(tw.linear.x), float(tw.angular.z)))
                elif extra_topics.get(topic) == "qr":
                    qr.append((ns / NS, str(msg.data)))
                elif extra_topics.get(topic) == "amcl_pose":
                    amcl_rows.append((_stamp(msg.header), _pose_of(msg, msgtype)[1]))
            except (ValueError, AttributeError, TypeError) as e:
                raise LogError(f"{path}: message {index} ({topic}, {msgtype}, "
                               f"t {ns / NS:.3f} s) is unusable: {e}") from None
        info_topics = {"scan": scan_t, "odometry": odom_t or "tf", "truth": truth_t}

    if not scans:
        raise LogError(f"{path}: topic {scan_t} holds no scans")
    order = np.argsort([s.stamp for s in scans], kind="stable")
    scans = [scans[i] for i in order]
    stamps = np.array([s.stamp for s in scans])
    frames = {s.frame_id for s in scans}
    if len(frames) > 1:
        warn(f"scans come in several frames ({', '.join(sorted(frames))}); the mount of "
             f"{scans[0].frame_id} is used for all")
    base = base_frame.lstrip("/")
    odom_frame = odom_frame.lstrip("/")

    # Odometry at each scan stamp.
    if use_tf:
        got = graph.chain_at(odom_frame, base, stamps, max_gap=max_gap, tolerance=tolerance)
        if got is None:
            known = ", ".join(sorted(graph.frames())) or "none"
            raise LogError(f"{path}: no odometry: no nav_msgs/msg/Odometry topic, and tf "
                           f"does not link {odom_frame!r} to {base!r} (frames in tf: "
                           f"{known}); {_listing(topics)}")
        odom, ok = got
    else:
        t, poses = _to_series(odom_rows)
        if odom_child and odom_child != base:
            link = graph.static_rt(odom_child, base)
            if link is not None:
                rot, trans = link
                c_t_b = np.array([trans[0], trans[1], math.atan2(rot[1, 0], rot[0, 0])])
                poses = compose_arrays(poses, c_t_b)
            else:
                warn(f"odometry {odom_t} is of {odom_child!r}, not {base!r}, and tf does not "
                     f"link them: {odom_child!r} is taken as the robot's base")
                base = odom_child
        odom, ok = interpolate_poses(t, poses, stamps, max_gap=max_gap, tolerance=tolerance)
    dropped = int((~ok).sum())
    if dropped:
        warn(f"{dropped} of {len(scans)} scans have no odometry at their stamp (outside it "
             f"or across a gap over {max_gap:g} s) and are left out")
    if not ok.any():
        raise LogError(f"{path}: none of the {len(scans)} scans on {scan_t} falls within the "
                       f"odometry's time ({info_topics['odometry']})")
    truth = None
    if truth_t is not None:
        t, poses = _to_series(truth_rows)
        truth, tok = interpolate_poses(t, poses, stamps, max_gap=max_gap, tolerance=tolerance)
        if not tok[ok].any():
            warn(f"the true pose on {truth_t} covers none of the scans: no truth read")
            truth = None
        else:
            if (ok & ~tok).any():
                warn(f"{int((ok & ~tok).sum())} more scans outside the true pose's time on "
                     f"{truth_t} left out")
            ok &= tok
    keep = np.flatnonzero(ok)
    scans = [scans[i] for i in keep]

    mount, scans = _mount(graph, base, scans, warn)
    extras: dict[str, Any] = {"topics": info_topics, "warnings": warnings,
                              "base_frame": base, "odom_frame": odom_frame}
    if cmd:
        c = np.array(sorted(cmd), dtype=float)
        extras["cmd_vel"] = (c[:, 0], c[:, 1:3])
    if qr:
        extras["qr"] = sorted(qr)
    if amcl_rows:
        extras["amcl_pose"] = _to_series(amcl_rows)
    return DriveLog(scans, odom[keep], None if truth is None else truth[keep], mount,
                    str(path), extras)


def _mount(graph: _TfGraph, base: str, scans: list[LaserScan],
           warn: Any) -> tuple[Pose2D, list[LaserScan]]:
    """base_T_lidar from tf; an upside-down (z down) mount mirrors the scans so that
    the planar mount is exact."""
    frame = scans[0].frame_id
    if frame == base:
        return Pose2D(), scans
    link = graph.static_rt(base, frame)
    if link is None:
        warn(f"tf does not say where the scan frame {frame!r} sits on {base!r}: the lidar is "
             f"taken at the base (identity mount)")
        return Pose2D(), scans
    rot, trans = link
    if rot[2, 2] < 0.0:  # z axis down: R = Rz(yaw) Rx(pi); a ray at a lands at yaw - a
        flip = rot @ np.diag([1.0, -1.0, -1.0])
        yaw = math.atan2(flip[1, 0], flip[0, 0])
        warn(f"the lidar {frame!r} is mounted upside down (z down): its scans are mirrored "
             f"into a z-up frame")
        scans = [dataclasses.replace(s, angles=wrap_angle(-s.angles)) for s in scans]
    else:
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, abs(float(rot[2, 2]))))))
    if tilt > 1.0:
        warn(f"the lidar {frame!r} is tilted {tilt:.1f} deg; only its heading is used")
    return Pose2D(float(trans[0]), float(trans[1]), yaw), scans


def bag_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a bag holds: format, time span, topics (type, count, rate, frame) and the
    tf tree, plus which topics :func:`read_bag` would use (``use``); ``closed`` is
    False for a bag whose recorder did not close it (read as it is), and then
    ``warning`` says what is missing and how to repair it."""
    path = Path(path)
    with _Bag(path) as bag:
        topics = bag.topics()
        tf_topics = {n for n, t in topics.items() if t.msgtype in TF_TYPES}
        graph = _TfGraph()
        first_frame: dict[str, str] = {}
        # Only tf is decoded in full; of the other topics, the first message (its frame).
        for _, topic, _, _, msg in bag.messages(tf_topics, once=set(topics) - tf_topics):
            if topic in tf_topics:
                graph.add(msg, static="static" in topic)
            else:
                header = getattr(msg, "header", None)
                first_frame[topic] = header.frame_id if header is not None else ""
        start, end = bag.start, bag.end
        rows = []
        for name, t in topics.items():
            first, last = bag.spans.get(name, (0, 0))
            span = (last - first) / NS
            rows.append({
                "topic": name,
                "type": t.msgtype,
                "count": t.count,
                "rate_hz": round((t.count - 1) / span, 3) if span > 0 else None,
                "frame_id": first_frame.get(name) or None,
            })
        tf_rows = [{"parent": p, "child": c, "count": graph.counts[(p, c)],
                    "static": (p, c) in graph.static}
                   for p, c in sorted({*graph.static, *graph.dynamic})]
        frames = graph.frames() | {f for f in first_frame.values() if f}
        use: dict[str, Any] = {}
        for key, types, pref, excl in (("scan", (LASER_SCAN,), TOPICS["scan"], ()),
                                       ("odometry", (ODOMETRY,), TOPICS["odom"],
                                        NOT_ODOMETRY)):
            try:
                use[key] = _pick(topics, None, types, key, pref, "", path, required=False,
                                 exclude=excl)
            except LogError:
                use[key] = "ambiguous"
        if use["odometry"] is None and graph.path("odom", "base_link") is not None:
            use["odometry"] = "tf"
        try:
            use["truth"] = _pick_truth(topics, None, path)
        except LogError:
            use["truth"] = "ambiguous"
        return {
            "path": str(path),
            "format": "ROS 1" if bag.is_ros1 else "ROS 2",
            "storage": bag.storage,
            "start_s": start,
            "end_s": end,
            "duration_s": max(0.0, end - start),
            "messages": int(sum(t.count for t in topics.values())),
            "closed": bag.note is None,
            **({"warning": bag.note} if bag.note is not None else {}),
            "topics": rows,
            "tf": tf_rows,
            "frames": sorted(frames),
            "use": use,
        }


# =================================================================================
# repair
# =================================================================================


def _bag_layout(path: Path) -> tuple[Path, Path | None]:
    """``(storage file, bag folder)`` of a bag to repair; the folder is None for a
    ROS 1 bag and for an MCAP file on its own."""
    if not path.exists():
        raise LogError(f"{path}: no such file or folder")
    if path.is_dir():
        data = _data_file(path)
        if data is None:
            raise LogError(f"{path}: no .mcap or .db3 file in this folder: nothing to repair")
        return data, path
    if path.suffix == ".bag":
        return path, None
    if path.suffix == ".db3" or (path.suffix == ".mcap" and (
            (path.parent / "metadata.yaml").is_file() or path.stem == path.parent.name)):
        return path, path.parent
    if path.suffix == ".mcap":
        return path, None
    raise LogError(f"{path}: not a ROS bag (a ROS 1 bag is a .bag file, a ROS 2 bag a folder "
                   f"with an .mcap or .db3 file)")


def _lock_recording(path: Path) -> int | None:
    """Hold an advisory lock on a bag's storage file while it is recorded (a file
    descriptor to close at the end), so that ``log repair`` can tell a bag being
    written from one whose recorder died: the lock goes with the process, however it
    ends. None where there are no flock locks, or the file cannot be opened."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _is_recording(path: Path) -> bool:
    """Whether a live recorder holds the lock of :func:`_lock_recording` on ``path``."""
    try:
        import fcntl
    except ImportError:
        return False
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


def _free_name(path: Path) -> Path:
    out, k = path, 1
    while out.exists() or out.is_symlink():
        out, k = path.with_name(f"{path.name}{k}"), k + 1
    return out


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_salvaged(reader: _Unfinished, out: Path) -> Path:
    """Write what ``reader`` read as a complete bag at ``out`` (ROS 1: the file; ROS 2:
    a new folder); returns the new storage file."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    writer: Any
    if reader.is_ros1:
        writer = Writer1(out)
    else:
        plugin = StoragePlugin.MCAP if reader.storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(out, version=Writer2.VERSION_LATEST, storage_plugin=plugin)
    writer.open()
    try:
        new: dict[int, Any] = {}
        made: dict[tuple[str, str, str], Any] = {}
        for c in reader.connections:
            key = (c.topic, c.msgtype, repr(c.ext))
            if key not in made:
                if reader.is_ros1:
                    made[key] = writer.add_connection(
                        c.topic, c.msgtype, msgdef=c.msgdef.data or None,
                        md5sum=c.digest or None, typestore=reader.store,
                        callerid=c.ext.callerid, latching=c.ext.latching)
                else:
                    digest = c.digest
                    if c.msgdef.data and not digest:
                        digest = reader.store.hash_rihs01(c.msgtype)
                    made[key] = writer.add_connection(
                        c.topic, c.msgtype, msgdef=c.msgdef.data or None,
                        rihs01=digest or None, typestore=reader.store,
                        serialization_format=c.ext.serialization_format,
                        offered_qos_profiles=c.ext.offered_qos_profiles)
            new[c.id] = made[key]
        it = reader.messages()
        while True:
            try:
                conn, ns, raw = next(it)
            except StopIteration:
                break
            except Exception as e:  # changed under us, or sqlite: rosbags/sqlite errors
                raise LogError(f"{reader.path}: cannot read it again to repair it "
                               f"({_why(e)})") from None
            writer.write(new[conn.id], ns, raw)
    except BaseException:
        writer.abort()
        raise
    writer.close()
    if reader.is_ros1:
        return out
    return out / f"{out.name}{'.mcap' if reader.storage == 'mcap' else '.db3'}"


def repair_bag(path: str | os.PathLike[str], *, backup: bool = True) -> dict[str, Any]:
    """Make a complete bag of one that was not closed (its recorder killed) or was cut.

    The storage file is read record by record up to the first torn or corrupt one (a
    torn tail: the chunk being written when the recorder died; sqlite3: what was
    committed), and what it holds is written as a new bag of the same format and
    storage, with its index or summary and a metadata.yaml. The new bag is checked to
    read back, then renamed into the place of the old file (the old one kept beside it
    as ``<name>.orig`` unless ``backup`` is False). A bag that reads as complete is
    left alone. Returns what was done (``status`` "complete" or "repaired", the
    messages and scans kept, their time span, bytes dropped, the backups).
    """
    path = Path(path)
    data, folder = _bag_layout(path)
    if _is_recording(data):
        raise LogError(f"{path}: a recorder is still writing {data.name}; stop it first (a "
                       f"bag being recorded reads as it is: `navexec log info {path}`)")
    reader: _Unfinished | None = None
    bag = _Bag(path)
    try:
        bag.__enter__()
        if bag.note is None:
            return {"path": str(path), "status": "complete",
                    "format": "ROS 1" if bag.is_ros1 else "ROS 2",
                    "storage": bag.storage, "messages": bag.reader.message_count}
        if isinstance(bag.reader, _Unfinished) and bag.reader.path == data:
            reader, bag.reader = bag.reader, None  # read already: no second scan
    except LogError as e:
        log.info("%s: repairing a bag that does not read: %s", path, e)
    finally:
        bag.__exit__()
    if reader is None:
        reader = _open_unfinished(data)
    work = Path(tempfile.mkdtemp(prefix=f".{data.name}.repair-", dir=data.parent))
    try:
        if reader.message_count == 0:
            why = (f" (reading stopped at byte {reader.kept}: {reader.problem})"
                   if reader.problem else "")
            raise LogError(f"{path}: nothing to recover: no messages in a whole {reader.unit} "
                           f"in {data.name}{why}")
        try:
            new = _write_salvaged(reader, work / (data.name if reader.is_ros1 else data.stem))
        except LogError:
            raise
        except Exception as e:  # rosbags' writers, the disk
            raise LogError(f"{path}: cannot write the repaired bag next to it ({_why(e)}); "
                           f"the old one is left as it was") from None
        report = _salvage_report(path, reader)
        reader.close()
        with _Bag(new) as check:
            got = check.reader.message_count
        if check.note is not None or got != report["messages"]:
            raise LogError(f"{path}: the repaired bag does not read back as it should ({got} "
                           f"of {report['messages']} messages); the old one is left as it "
                           f"was")
        try:
            report["backup"] = _put_in_place(new, data, folder, backup)
        except OSError as e:
            raise LogError(f"{path}: cannot put the repaired bag in place of {data} ({e}); "
                           f"check what is in {data.parent}") from None
        return report
    finally:
        reader.close()
        shutil.rmtree(work, ignore_errors=True)


def _salvage_report(path: Path, reader: _Unfinished) -> dict[str, Any]:
    scans = [c.id for c in reader.connections if c.msgtype == LASER_SCAN]
    spans = [reader.spans[c] for c in scans if c in reader.spans]
    scan_span = (max(s[1] for s in spans) - min(s[0] for s in spans)) / NS if spans else 0.0
    start, end = reader.start_time / NS, (reader.end_time - 1) / NS
    return {
        "path": str(path), "status": "repaired",
        "format": "ROS 1" if reader.is_ros1 else "ROS 2", "storage": reader.storage,
        "messages": reader.message_count,
        "scans": int(sum(reader.counts.get(c, 0) for c in scans)),
        "start_s": start, "end_s": end, "duration_s": max(0.0, end - start),
        "scan_span_s": scan_span,
        "kept_bytes": reader.kept, "size_bytes": reader.size,
        "dropped_bytes": reader.size - reader.kept, "problem": reader.problem,
    }


def _put_in_place(new: Path, data: Path, folder: Path | None, backup: bool) -> list[str]:
    """Rename the repaired storage file (and metadata.yaml) over the old ones, each
    step atomic, so that the bag reads at every moment (an interrupted swap leaves a
    complete file without metadata.yaml, which reads and repairs again)."""
    kept: list[str] = []
    olds = [data]
    meta = folder / "metadata.yaml" if folder is not None else None
    if meta is not None and meta.is_file():
        olds.append(meta)
    for old in olds:
        if backup:
            b = _free_name(old.with_name(f"{old.name}.orig"))
            try:
                os.link(old, b)  # the same bytes under a second name: nothing copied
            except OSError:
                shutil.copy2(old, b)
            kept.append(str(b))
    for side in ("-journal", "-wal", "-shm"):  # sqlite's files of the old database
        j = data.with_name(data.name + side)
        if j.exists():
            if backup:
                os.replace(j, Path(kept[0] + side))
            else:
                j.unlink()
    if meta is not None and meta.is_file():
        meta.unlink()  # no metadata.yaml that describes the old file next to the new one
    _fsync(new)
    os.replace(new, data)
    if meta is not None:
        from navexec.nav_stack.outputs import write_atomic

        write_atomic(meta, (new.parent / "metadata.yaml").read_bytes())
    return kept
