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
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import re
import shutil
from collections import defaultdict, deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.logs.errors import LogError
from nav_stack.drivelog import DriveLog
from nav_stack.geometry import Pose2D, compose_arrays, inverse_arrays, wrap_angle
from nav_stack.scan import LaserScan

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
        return self

    def close(self) -> None:
        """Finish the bag (index, metadata); idempotent."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()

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
                if path.suffix == ".mcap":  # an MCAP file on its own (copied out, Foxglove)
                    self.reader = _open_lone(path, _LoneMcap)
                    self.storage = "mcap"
                    return self
                raise LogError(f"{path}: a ROS 2 sqlite3 bag file needs the metadata.yaml of "
                               f"its bag folder next to it (give the folder that holds both)")
            target = path.parent
        elif path.is_file() and path.suffix != ".bag":
            raise LogError(f"{path}: not a ROS bag (a ROS 1 bag is a .bag file, a ROS 2 bag a "
                           f"folder with metadata.yaml)")
        elif path.is_dir() and not (path / "metadata.yaml").is_file():
            raise LogError(f"{path}: a folder without metadata.yaml is not a ROS 2 bag")
        self.is_ros1 = target.suffix == ".bag" and target.is_file()
        try:
            reader = AnyReader([target], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except Exception as e:  # rosbags raises many types; all mean "not readable"
            raise LogError(f"{path}: not a readable ROS bag ({_why(e)})") from None
        self.reader = reader
        if self.is_ros1:
            self.storage = "bag"
        else:
            suffixes = {f.suffix for f in target.iterdir()}
            self.storage = ("mcap" if ".mcap" in suffixes
                            else "sqlite3" if ".db3" in suffixes else "other")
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
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

        self.storage.open()
        types: dict[str, Any] = {}
        fallback = False
        for c in self.storage.connections:
            fmt, data = c.msgdef.format, c.msgdef.data
            if fmt == MessageDefinitionFormat.MSG:
                types.update(get_types_from_msg(data, c.msgtype))
            elif fmt == MessageDefinitionFormat.IDL:
                sep = "=" * 80 + "\n"
                parts = data.split(sep)[1:] if data.startswith(f"{sep}IDL: ") else [data]
                for part in parts:
                    types.update(get_types_from_idl(part.split("\n", 1)[1]
                                                    if part.startswith("IDL: ") else part))
            else:
                fallback = True
        store = get_typestore(Stores.ROS2_HUMBLE if fallback else Stores.EMPTY)
        store.register(types)
        self.store = store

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
    tf tree, plus which topics :func:`read_bag` would use (``use``)."""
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
            "topics": rows,
            "tf": tf_rows,
            "frames": sorted(frames),
            "use": use,
        }
