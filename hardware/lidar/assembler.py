"""LD06 packets -> one :class:`~nav_stack.scan.LaserScan` per turn, and the body filters.

Frames. The LD06 counts its raw angle clockwise seen from its own top, and it is
mounted upside down with raw 0 degrees towards the back of the robot. The two flips
together are a half turn about z: ``base_link_T_lidar_frame`` = translation
(0.0958, 0) and yaw pi. Hence a point's angle in ``lidar_frame`` (REP-103,
counter-clockwise) is exactly ``radians(raw_deg)`` (wrapped to [-pi, pi)), and in
``base_link`` the same ray points at ``radians(raw_deg) + pi`` from the mount point:
a return 1 m away at raw 0 degrees is 1 m *behind* the lidar, at base_link
x = 0.0958 - 1.

Turns. :class:`ScanAssembler` collects points in arrival order and closes a turn
where the raw angle falls back by more than half a turn (it passed 360 -> 0). The
split is per point, so a packet that crosses 0 gives its points before the crossing
to the turn that ends and the rest (the point at exactly 0 included) to the next:
every point belongs to exactly one scan, each scan covering raw [0, 360). The turn
the stream started in is dropped unless its first point is within
:data:`~hardware.lidar.ld06.MAX_STEP_DEG` of 0 (it is usually partial).

Stamps. With ``stamp`` given to :meth:`ScanAssembler.add` (the reader passes the
:class:`~nav_stack.clock.Clock` time at which the bytes arrived), a scan is stamped
with the stamp of the call in which its turn completed. Without one, the scan is
stamped with the sensor's own clock: the packet timestamps (ms, wrapping at 30000)
are unwrapped into a continuous time, and the scan gets the time (s) of the packet
that holds its last point.

Filters (vectorised, pure functions): :func:`to_base_link`, :func:`self_filter`
(points on or near the robot's body), :func:`blind_sector_mask` (sectors the body
hides). :class:`Ld06Pipeline` ties parser -> assembler -> filters together.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.hardware.lidar.ld06 import (
    MAX_STEP_DEG,
    POINTS_PER_PACKET,
    TIMESTAMP_WRAP_MS,
    Ld06Parser,
    Packet,
    packet_angles_deg,
)
from navexec.nav_stack.geometry import Pose2D, quaternion_to_yaw, wrap_angle
from navexec.nav_stack.planner.search import jit
from navexec.nav_stack.scan import LIDAR_FRAME, LaserScan

TWO_PI = 2.0 * math.pi

#: base_link_T_lidar_frame of the reference robot (upside down, 0 deg to the back).
REFERENCE_MOUNT = Pose2D(0.0958, 0.0, math.pi)


# --------------------------------------------------------------------------- assembly


class ScanAssembler:
    """Packets in, one scan per turn out (see the module docstring for the rules).

    ``max_points`` bounds a turn: if that many points arrive without the angle ever
    wrapping (a stalled motor, a stream of nonsense), they are thrown away.
    """

    def __init__(
        self,
        frame_id: str = LIDAR_FRAME,
        range_min: float = 0.02,
        range_max: float = 12.0,
        timestamp_wrap_ms: int = TIMESTAMP_WRAP_MS,
        max_points: int = 4096,
        first_turn_tolerance_deg: float = MAX_STEP_DEG,
    ) -> None:
        if not 0.0 <= range_min < range_max:
            raise ValueError(f"need 0 <= range_min < range_max, got {range_min}, {range_max}")
        self.frame_id = frame_id
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.wrap_ms = int(timestamp_wrap_ms)
        self.max_points = int(max_points)
        self.first_turn_tolerance_deg = float(first_turn_tolerance_deg)
        self.scans = 0
        self.partial_dropped = 0
        self.overflows = 0
        self.reset()

    def reset(self) -> None:
        """Forget the turn in progress and the sensor-time unwrapping (stream restarted)."""
        self._angles: list[NDArray[np.float64]] = []
        self._dist: list[NDArray[Any]] = []
        self._inten: list[NDArray[Any]] = []
        self._count = 0
        self._first_turn = True
        self._last_angle: float | None = None
        self._last_raw_ts: int | None = None
        self._t_ms = 0.0  # unwrapped sensor time of the newest packet
        self._last_point_t_ms = 0.0

    def add(
        self, packets: Sequence[Packet], stamp: float | Sequence[float] | None = None
    ) -> list[LaserScan]:
        """Take packets in stream order; return the scans of every turn they complete.

        A turn's scan is stamped with ``stamp`` (the arrival time of the packets), or
        with the arrival of the packet that showed the turn had ended when ``stamp``
        gives one per packet, or (None) with the sensor's own time of its last point.
        """
        if not packets:
            return []
        start = np.fromiter((p.start_deg for p in packets), float, len(packets))
        end = np.fromiter((p.end_deg for p in packets), float, len(packets))
        raw_ts = np.fromiter((p.timestamp_ms for p in packets), np.int64, len(packets))
        dist = np.concatenate([p.distances_mm for p in packets])
        inten = np.concatenate([p.intensities for p in packets])
        return self._add(start, end, raw_ts, dist, inten, stamp)

    def add_records(
        self, records: NDArray[Any], stamp: float | Sequence[float] | None = None
    ) -> list[LaserScan]:
        """:meth:`add` for packets as :data:`~hardware.lidar.ld06.PACKET_DTYPE` records
        (:meth:`~hardware.lidar.ld06.Ld06Parser.feed_records`): the same scans."""
        if len(records) == 0:
            return []
        start = records["start"] / 100.0  # as Packet.start_deg
        end = records["end"] / 100.0
        raw_ts = records["timestamp"].astype(np.int64)
        points = records["points"]
        dist = points["distance"].reshape(-1)
        inten = points["intensity"].reshape(-1)
        return self._add(start, end, raw_ts, dist, inten, stamp)

    def _add(
        self, start: NDArray[np.float64], end: NDArray[np.float64], raw_ts: NDArray[np.int64],
        dist: NDArray[Any], inten: NDArray[Any], stamp: float | Sequence[float] | None,
    ) -> list[LaserScan]:
        """Packets as arrays (their start/end angles in degrees, raw stamps, and their
        points' distances and intensities in stream order) into the turns."""
        angles = packet_angles_deg(start, end).reshape(-1)
        t_pt = np.repeat(self._unwrap(raw_ts), POINTS_PER_PACKET)

        # Indices where a new turn starts: the angle drops by more than half a turn.
        prev = self._last_angle
        starts = np.flatnonzero(np.diff(angles) < -180.0) + 1
        if prev is not None and angles[0] < prev - 180.0:
            starts = np.concatenate([[0], starts])
        out: list[LaserScan] = []
        lo = 0
        for b in starts.tolist():
            self._append(angles[lo:b], dist[lo:b], inten[lo:b])
            if stamp is None:
                t_last = t_pt[b - 1] if b > 0 else self._last_point_t_ms
                at = t_last / 1000.0
            else:
                at = stamp if isinstance(stamp, float | int) else stamp[b // POINTS_PER_PACKET]
            scan = self._close_turn(float(at))
            if scan is not None:
                out.append(scan)
            lo = b
        self._append(angles[lo:], dist[lo:], inten[lo:])
        self._last_angle = float(angles[-1])
        self._last_point_t_ms = float(t_pt[-1])
        if self._count > self.max_points:
            self.overflows += 1
            self._clear_turn()
            self._first_turn = True
        return out

    def _unwrap(self, raw_ts: NDArray[np.int64]) -> NDArray[np.float64]:
        """Continuous sensor time (ms) of each packet from the wrapping counter."""
        prev = self._last_raw_ts if self._last_raw_ts is not None else int(raw_ts[0])
        steps = np.diff(np.concatenate([[prev], raw_ts])) % self.wrap_ms
        steps = np.where(steps > self.wrap_ms // 2, steps - self.wrap_ms, steps)
        t = self._t_ms + np.cumsum(steps, dtype=float)
        self._t_ms = float(t[-1])
        self._last_raw_ts = int(raw_ts[-1])
        return t

    def _append(self, a: NDArray[Any], d: NDArray[Any], i: NDArray[Any]) -> None:
        if len(a):
            self._angles.append(a)
            self._dist.append(d)
            self._inten.append(i)
            self._count += len(a)

    def _clear_turn(self) -> None:
        self._angles, self._dist, self._inten = [], [], []
        self._count = 0

    def _close_turn(self, stamp: float) -> LaserScan | None:
        if self._count == 0:
            return None
        raw = np.concatenate(self._angles)
        dist = np.concatenate(self._dist)
        inten = np.concatenate(self._inten)
        first = self._first_turn
        self._first_turn = False
        self._clear_turn()
        if first and raw[0] > self.first_turn_tolerance_deg:
            self.partial_dropped += 1
            return None
        self.scans += 1
        return self.make_scan(stamp, raw, dist, inten)

    def make_scan(
        self, stamp: float, raw_deg: ArrayLike, distances_mm: ArrayLike, intensities: ArrayLike
    ) -> LaserScan:
        """A scan in ``frame_id`` from raw LD06 angles (deg) and distances (mm).

        Ranges are ``mm / 1000``; 0 (no return) and anything outside
        ``[range_min, range_max]`` become NaN.
        """
        r = np.asarray(distances_mm, dtype=float) / 1000.0
        r[(r < self.range_min) | (r > self.range_max)] = np.nan  # 0 mm is below range_min
        return LaserScan(
            stamp=stamp,
            angles=wrap_angle(np.radians(np.asarray(raw_deg, dtype=float))),
            ranges=r,
            intensities=np.asarray(intensities, dtype=float),
            frame_id=self.frame_id,
            range_min=self.range_min,
            range_max=self.range_max,
        )


# --------------------------------------------------------------------------- filters


def mount_pose(lidar: Mapping[str, Any]) -> Pose2D:
    """``base_link_T_lidar_frame`` from a profile's ``lidar`` section (its ``mount``)."""
    mount = lidar["mount"]
    x, y = float(mount["translation"][0]), float(mount["translation"][1])
    return Pose2D(x, y, quaternion_to_yaw(mount["rotation_xyzw"]))


def to_base_link(scan: LaserScan, mount: Pose2D) -> NDArray[np.float64]:
    """(M, 2) valid returns of ``scan`` in base_link; ``mount`` = base_link_T_scan frame."""
    return scan.to_base_link(mount)


def ray_points(scan: LaserScan, pose: Pose2D | None = None) -> NDArray[np.float64]:
    """(N, 2) end point of *every* ray (NaN where there is no range), optionally moved
    by ``pose``: a per-ray view for masks that must line up with ``scan.ranges``."""
    a, r = scan.angles, scan.ranges
    pts = np.stack([scan.origin[0] + r * np.cos(a), scan.origin[1] + r * np.sin(a)], axis=-1)
    return pts if pose is None else pose.transform_points(pts)


def _polygon(footprint: ArrayLike) -> NDArray[np.float64]:
    poly = np.asarray(footprint, dtype=float)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise ValueError(f"a footprint is an (N >= 3, 2) polygon, got shape {poly.shape}")
    if not np.all(np.isfinite(poly)):
        raise ValueError("footprint vertices must be finite")
    return poly


def footprint_mask(
    points: ArrayLike, footprint: ArrayLike, margin: float = 0.0
) -> NDArray[np.bool_]:
    """(M,) True where a point is inside the polygon or closer than ``margin`` to it.

    Inside: the even-odd rule, a ray towards +x crosses the edges an odd number of
    times. Near: the distance to each edge segment ``a + t (b - a)``, ``t`` clipped to
    [0, 1], is below ``margin``. NaN points are never inside.
    """
    if margin < 0.0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    return _body(points, footprint, margin, 0.0)


def _body(points: ArrayLike, footprint: ArrayLike, margin: float, depth: float
          ) -> NDArray[np.bool_]:
    """:func:`footprint_mask`, and with ``depth`` > 0 only the points at least ``depth``
    from the outline (one compiled pass over the points and edges)."""
    v = _polygon(footprint)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    return _body_kernel(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                        np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]),
                        float(margin), float(depth))


@jit
def _body_kernel(px, py, vx, vy, margin, depth):
    """Per point: inside (even-odd, crossings at ``x1 + (py - y1) dx / dy``) or within
    ``margin`` of an edge; with ``depth`` > 0 also at least ``depth`` from every edge.
    The float operations and their order are those of the numpy expressions this
    replaced (``footprint.edge_distance``), so the masks are the same bit for bit."""
    n = px.shape[0]
    k_n = vx.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    need_d = margin > 0.0 or depth > 0.0
    for i in range(n):
        x = px[i]
        y = py[i]
        if math.isnan(x) or math.isnan(y):
            continue  # never inside, NaN distances compare False
        crossings = 0
        for k in range(k_n):
            x1 = vx[k]
            y1 = vy[k]
            dx = vx[(k + 1) % k_n] - x1
            dy = vy[(k + 1) % k_n] - y1
            if (y1 > y) != (y1 + dy > y):
                x_cross = x1 + (y - y1) * dx / (1.0 if dy == 0.0 else dy)
                if x < x_cross:
                    crossings += 1
        body = crossings % 2 == 1
        if need_d and (body or margin > 0.0):
            d2 = math.inf
            for k in range(k_n):
                ax = vx[k]
                ay = vy[k]
                dx = vx[(k + 1) % k_n] - ax
                dy = vy[(k + 1) % k_n] - ay
                len_sq = dx * dx + dy * dy
                t = 0.0
                if len_sq > 0.0:
                    t = ((x - ax) * dx + (y - ay) * dy) / len_sq
                    t = min(max(t, 0.0), 1.0)
                ex = x - ax - t * dx
                ey = y - ay - t * dy
                e2 = ex * ex + ey * ey
                if e2 < d2:
                    d2 = e2
            d = math.sqrt(d2)
            if margin > 0.0:
                body = body or d < margin
            if depth > 0.0:
                body = body and d >= depth
        out[i] = body
    return out


@jit
def _scan_body_kernel(r, ca, sa, ox, oy, mx, my, mc, ms, vx, vy, margin, depth):
    """The rays of a scan (ranges ``r``, direction cosines ``ca``, ``sa``, origin
    ``ox, oy``) whose end points, moved by the mount (``mx, my``, ``mc, ms`` its
    rotation), are on the body (:func:`_body_kernel`)."""
    n = r.shape[0]
    px = np.empty(n)
    py = np.empty(n)
    for i in range(n):
        x = ox + r[i] * ca[i]
        y = oy + r[i] * sa[i]
        px[i] = mx + mc * x - ms * y
        py[i] = my + ms * x + mc * y
    return _body_kernel(px, py, vx, vy, margin, depth)


def self_filter(
    points_base: ArrayLike, footprint: ArrayLike, margin: float = 0.0, depth: float = 0.0
) -> NDArray[np.bool_]:
    """(M,) True for the points to KEEP: outside the footprint and its ``margin``.

    ``points_base`` and ``footprint`` are both in base_link; returns from the robot's
    own body (inside the outline, or within ``margin`` of it) come out False, except,
    with ``depth`` > 0, those less than ``depth`` inside the outline: a lidar with a
    range error of a few centimetres sees an obstacle that touches the body partly
    inside it, and the collision monitor must still see it.
    """
    if margin < 0.0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    return ~_body(points_base, footprint, margin, max(0.0, float(depth)))


def _sectors(sectors: ArrayLike) -> NDArray[np.float64]:
    s = np.asarray(sectors, dtype=float)
    if s.size == 0:
        return np.zeros((0, 2))
    s = s.reshape(-1, 2) if s.ndim == 1 and s.size == 2 else s
    if s.ndim != 2 or s.shape[1] != 2 or not np.all(np.isfinite(s)):
        raise ValueError(f"blind sectors are [[start, end], ...] in radians, got {sectors!r}")
    return s


def blind_sector_mask(angles: ArrayLike, sectors: ArrayLike) -> NDArray[np.bool_]:
    """(N,) True where an angle lies in one of the blind ``sectors`` (the rays to DROP).

    A sector ``[start, end]`` (lidar_frame radians) runs counter-clockwise from start
    to end, both included; ``start > end`` (after wrapping to [-pi, pi)) is a sector
    across +-pi, e.g. ``[3.0, -3.0]`` is the 0.28 rad around lidar_frame's -x axis
    (the robot's front, as the sensor's 0 points backwards). A sector of a full turn
    or more (``end - start >= 2 pi``) hides everything.
    """
    a = np.asarray(angles, dtype=float).reshape(-1)
    s = _sectors(sectors)
    if len(s) == 0 or len(a) == 0:
        return np.zeros(len(a), dtype=bool)
    start = wrap_angle(s[:, 0])
    width = np.mod(wrap_angle(s[:, 1]) - start, TWO_PI)
    width = np.where(s[:, 1] - s[:, 0] >= TWO_PI, TWO_PI, width)
    offset = np.mod(wrap_angle(a)[:, None] - start[None, :], TWO_PI)
    eps = 1e-12  # a ray exactly on the sector's end stays inside despite rounding
    return np.any(offset <= width[None, :] + eps, axis=1)


# --------------------------------------------------------------------------- pipeline


@dataclass(frozen=True)
class PipelineStats:
    """Counters of the whole chain, for health reports."""

    packets: int
    bad_crc: int
    implausible: int
    bytes_skipped: int
    bytes_in: int
    scans: int
    partial_dropped: int
    self_filtered: int  # returns removed by the footprint filter (all scans)
    blind_filtered: int  # returns removed by the blind sectors (all scans)
    last_scan_stamp: float | None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class Ld06Pipeline:
    """Bytes -> filtered scans: :class:`Ld06Parser`, :class:`ScanAssembler`, then the
    blind-sector and self filters (rays they remove get NaN ranges; the scan stays in
    ``lidar_frame``, so consumers convert with :meth:`LaserScan.to_base_link`).

    ``footprint`` None turns the self filter off; ``mount`` is needed with it.
    """

    def __init__(
        self,
        frame_id: str = LIDAR_FRAME,
        range_min: float = 0.02,
        range_max: float = 12.0,
        mount: Pose2D = REFERENCE_MOUNT,
        footprint: ArrayLike | None = None,
        self_filter_margin: float = 0.0,
        blind_sectors: ArrayLike = (),
        self_filter_depth: float = 0.0,
    ) -> None:
        self.parser = Ld06Parser()
        self.assembler = ScanAssembler(frame_id, range_min, range_max)
        self.mount = mount
        self.footprint = None if footprint is None else _polygon(footprint)
        if self_filter_margin < 0.0:
            raise ValueError(f"self_filter_margin must be >= 0, got {self_filter_margin}")
        self.margin = float(self_filter_margin)
        if self_filter_depth < 0.0:
            raise ValueError(f"self_filter_depth must be >= 0, got {self_filter_depth}")
        self.depth = float(self_filter_depth)
        self.sectors = _sectors(blind_sectors)
        self._self_filtered = 0
        self._blind_filtered = 0
        self._last_stamp: float | None = None

    @classmethod
    def from_profile(cls, profile: Any, filters: bool = True) -> Ld06Pipeline:
        """From a :class:`~nav_stack.config.RobotProfile` (its ``lidar`` section and
        footprint); ``filters=False`` gives raw scans (range limits only)."""
        lidar = profile.lidar
        return cls(
            frame_id=lidar["frame"],
            range_min=lidar["range_min"],
            range_max=lidar["range_max"],
            mount=mount_pose(lidar),
            footprint=profile.footprint if filters else None,
            self_filter_margin=lidar["self_filter_margin"] if filters else 0.0,
            blind_sectors=lidar["blind_sectors"] if filters else (),
            self_filter_depth=lidar["self_filter_depth"] if filters else 0.0,
        )

    def feed(self, data: bytes, stamp: float | None = None) -> list[LaserScan]:
        """Bytes as they arrived (at clock time ``stamp``) -> completed, filtered scans."""
        return self._filtered(self.assembler.add_records(self.parser.feed_records(data), stamp))

    def feed_chunks(self, chunks: Sequence[tuple[bytes, float]]) -> list[LaserScan]:
        """Byte chunks as they arrived, each with its clock time: the scans that feeding
        them one by one would give (a scan stamped with the arrival of the chunk that
        completed it), parsed and assembled in one pass. The one difference: a turn
        that never ends (a stalled motor) is cut at ``max_points`` once per call."""
        ends: list[int] = []
        records = self.parser.feed_records(b"".join(c for c, _ in chunks), ends)
        if not len(records):
            return []
        bounds = np.cumsum([len(c) for c, _ in chunks])
        which = np.searchsorted(bounds, np.asarray(ends), side="left")
        arrivals = [float(t) for _, t in chunks]
        return self._filtered(self.assembler.add_records(
            records, [arrivals[k] for k in which.tolist()]))

    def add_packets(
        self, packets: Sequence[Packet], stamp: float | Sequence[float] | None = None
    ) -> list[LaserScan]:
        """Already parsed packets -> completed, filtered scans."""
        return self._filtered(self.assembler.add(packets, stamp))

    def _filtered(self, scans: list[LaserScan]) -> list[LaserScan]:
        scans = [self.filter(s) for s in scans]
        if scans:
            self._last_stamp = scans[-1].stamp
        return scans

    def filter(self, scan: LaserScan) -> LaserScan:
        """Blind sectors, then the footprint: NaN for every ray they remove."""
        valid = scan.valid
        keep = np.ones(len(scan), dtype=bool)
        if len(self.sectors):
            blind = blind_sector_mask(scan.angles, self.sectors)
            self._blind_filtered += int(np.count_nonzero(blind & valid))
            keep &= ~blind
        if self.footprint is not None:
            body = self._body(scan)
            self._self_filtered += int(np.count_nonzero(body & valid & keep))
            keep &= ~body
        return scan if keep.all() else scan.masked(keep)

    def _body(self, scan: LaserScan) -> NDArray[np.bool_]:
        """``~self_filter(ray_points(scan, mount), footprint, margin, depth)``: the rays
        that end on the robot's body, the points made in the kernel (the same float
        operations as ``ray_points`` and ``Pose2D.transform_points``)."""
        assert self.footprint is not None
        v = self.footprint
        m = self.mount
        a = scan.angles
        return _scan_body_kernel(
            np.ascontiguousarray(scan.ranges), np.cos(a), np.sin(a), float(scan.origin[0]),
            float(scan.origin[1]), float(m.x), float(m.y), math.cos(m.theta),
            math.sin(m.theta), np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]),
            self.margin, max(0.0, self.depth))

    def reset_stream(self) -> None:
        """The byte stream broke (reconnection): drop held bytes and the partial turn."""
        self.parser.reset()
        self.assembler.reset()

    @property
    def stats(self) -> PipelineStats:
        p = self.parser
        a = self.assembler
        return PipelineStats(
            packets=p.packets,
            bad_crc=p.bad_crc,
            implausible=p.implausible,
            bytes_skipped=p.bytes_skipped,
            bytes_in=p.bytes_in,
            scans=a.scans,
            partial_dropped=a.partial_dropped,
            self_filtered=self._self_filtered,
            blind_filtered=self._blind_filtered,
            last_scan_stamp=self._last_stamp,
        )
