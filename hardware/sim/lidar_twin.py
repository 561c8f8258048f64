"""An LD06 twin: ray-casts the simulated world and emits the sensor's real packets.

Timing. The twin's sensor spins at ``scan_hz`` and measures ``samples_per_s`` points a
second. Sample ``k`` is taken at ``t_k = k / samples_per_s`` (seconds of simulation
time) at raw angle ``start_angle_deg + k * 360 scan_hz / samples_per_s`` (degrees,
growing clockwise seen from the sensor's top, as the LD06 counts). Packet ``p``
carries samples ``12 p .. 12 p + 11`` and is sent when its last sample is taken;
:meth:`LidarTwin.packets_between` returns the packets sent in ``[t0, t1)``, so
consecutive windows give every packet exactly once, however the time is cut.

Geometry. Each sample is cast at its own time from where the sensor is then
(``robot_pose_at(t_k)`` composed with the mount), into the world as it is then
(people walking, timed obstacles). The packet carries its start and end angle in
0.01 degree; the twin casts at the angles the driver will decode from them
(:func:`hardware.lidar.ld06.packet_angles_deg`), so with the noise off the driver's
ranges equal the ray-cast ranges to the millimetre of the packet. A raw angle is the
angle in ``lidar_frame`` (the upside-down mount turns clockwise into REP-103's
counter-clockwise; see :mod:`hardware.lidar.assembler`), so the ray leaves at
``theta_lidar + radians(raw)`` in map.

The sensor's imperfections, each from the seed: range noise (Gaussian,
``noise_std``), dropouts (a point lost with probability ``dropout_prob``), blind
sectors (``lidar_frame`` radians, hidden by the robot's body: no return). A
distance of 0 is the LD06's "no return": nothing within ``range_max``, a measured
range below ``range_min``, a dropout or a blind sector. Intensities fall with range
(about 200 near, 130 at 12 m, jittered). Noise is drawn per block of packets from
``default_rng([seed, block])``, so the same seed gives the same bytes for the same
time whatever windows the time is cut into.

Three ways to use it: :meth:`LidarTwin.packets_between` (bytes, for any reader);
:meth:`LidarTwin.scan_at` (a :class:`~nav_stack.scan.LaserScan` in process, in
lockstep with a simulation, no bytes); :class:`PtyLidar` (the bytes written in real
time into a pseudo-terminal, which the real serial driver opens like the robot's
``/dev/ttyAMA0``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import struct
import termios
import threading
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.hardware.lidar.assembler import REFERENCE_MOUNT, blind_sector_mask, mount_pose
from navexec.hardware.lidar.ld06 import (
    PACKET_SIZE,
    POINTS_PER_PACKET,
    TIMESTAMP_WRAP_MS,
    encode_packets,
    packet_angles_deg,
)
from navexec.hardware.sim.raycast import WorldCaster
from navexec.hardware.sim.world import World
from navexec.nav_stack.clock import Clock, SimClock, WallClock
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.planner.search import jit, once
from navexec.nav_stack.scan import LIDAR_FRAME, LaserScan

PosePath = Callable[[float], Pose2D]

_BLOCK = 64  # packets per noise block
_BLOCKS_KEPT = 4  # noise blocks kept made
_N = POINTS_PER_PACKET


def _measure(
    true: NDArray[np.float64], gauss: NDArray[np.float64], uniform: NDArray[np.float64],
    jitter: NDArray[np.float64], blind: NDArray[np.bool_], noise_std: float,
    range_min: float, range_max: float, dropout: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """What the sensor reports of the cast ranges ``true``: distances (mm, 0 = no
    return) and intensities (see the module docstring), one compiled pass."""
    _warm_up()
    n = len(true)
    dist = np.empty(n, dtype=np.int64)
    inten = np.empty(n, dtype=np.int64)
    _measure_kernel(true, gauss, uniform, jitter, blind, float(noise_std), float(range_min),
                    float(range_max), float(dropout), dist, inten)
    return dist, inten


@jit
def _measure_kernel(true, gauss, uniform, jitter, blind, noise_std, range_min, range_max,
                    dropout, dist, inten):
    """Per sample, the float operations of the numpy expressions this replaced:
    ``m = true + noise_std * gauss`` is a return when ``true`` is finite, ``m`` within
    the range limits, ``uniform >= dropout`` (with dropouts) and the ray not blind;
    then ``rint(m * 1000)`` mm and ``clip(rint(200 - 6 true + 6 jitter), 1, 255)``."""
    for i in range(true.shape[0]):
        t = true[i]
        m = t + noise_std * gauss[i]
        ok = math.isfinite(t) and m >= range_min and m <= range_max
        if dropout > 0.0:
            ok = ok and uniform[i] >= dropout
        ok = ok and not blind[i]
        if ok:
            dist[i] = np.int64(np.rint(m * 1000.0))
            v = np.rint(200.0 - 6.0 * t + 6.0 * jitter[i])
            inten[i] = np.int64(min(max(v, 1.0), 255.0))
        else:
            dist[i] = 0
            inten[i] = 0


@once
def _warm_up() -> None:
    """Compile :func:`_measure_kernel` (or load it from numba's cache) once."""
    one = np.ones(1)
    out = np.zeros(1, dtype=np.int64)
    _measure_kernel(one, one, one, one, np.zeros(1, dtype=bool), 0.0, 0.0, 2.0, 0.0, out,
                    out.copy())


@dataclass(frozen=True)
class PacketBatch:
    """Packets ``first .. first + P - 1`` as arrays (the sensor's units)."""

    first: int
    speed_dps: int
    start_cdeg: NDArray[np.int64]  # (P,) 0.01 degree
    end_cdeg: NDArray[np.int64]  # (P,)
    timestamp_ms: NDArray[np.int64]  # (P,) sensor clock of the first sample, wrapped
    distances_mm: NDArray[np.int64]  # (P, 12), 0 = no return
    intensities: NDArray[np.int64]  # (P, 12)
    angles_rad: NDArray[np.float64]  # (P, 12) lidar_frame angle of each point
    times: NDArray[np.float64]  # (P, 12) simulation time of each sample
    true_ranges: NDArray[np.float64]  # (P, 12) the ray cast before noise (inf: nothing)

    def __len__(self) -> int:
        return len(self.start_cdeg)

    def packets(self, a: int, b: int) -> PacketBatch:
        """Packets ``first + a .. first + b - 1`` of this batch."""
        return PacketBatch(
            self.first + a, self.speed_dps, self.start_cdeg[a:b], self.end_cdeg[a:b],
            self.timestamp_ms[a:b], self.distances_mm[a:b], self.intensities[a:b],
            self.angles_rad[a:b], self.times[a:b], self.true_ranges[a:b],
        )

    def to_bytes(self) -> bytes:
        """The packets as the sensor sends them (47 bytes each)."""
        return encode_packets(
            self.speed_dps, self.start_cdeg, self.end_cdeg, self.distances_mm,
            self.intensities, self.timestamp_ms,
        )


class LidarTwin:
    """A simulated LD06 in ``world`` (see the module docstring).

    ``mount`` is ``base_link_T_lidar_frame`` (the reference robot: (0.0958, 0) turned
    by pi). ``seed`` defaults to the world's seed.
    """

    def __init__(
        self,
        world: World,
        mount: Pose2D = REFERENCE_MOUNT,
        seed: int | None = None,
        scan_hz: float = 10.0,
        samples_per_s: float = 4500.0,
        noise_std: float = 0.045,
        dropout_prob: float = 0.0,
        blind_sectors: Sequence[Sequence[float]] = (),
        range_min: float = 0.02,
        range_max: float = 12.0,
        start_angle_deg: float = 0.0,
    ) -> None:
        if not (math.isfinite(scan_hz) and scan_hz > 0.0):
            raise ValueError(f"scan_hz must be > 0, got {scan_hz}")
        if not (math.isfinite(samples_per_s) and samples_per_s > 0.0):
            raise ValueError(f"samples_per_s must be > 0, got {samples_per_s}")
        step = 360.0 * scan_hz / samples_per_s
        if step > 2.0:
            raise ValueError(
                f"{samples_per_s:g} samples/s at {scan_hz:g} Hz is {step:.2f} deg a point; "
                "the LD06 driver drops packets above 2 deg a point"
            )
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        if not 0.0 <= dropout_prob <= 1.0:
            raise ValueError(f"dropout_prob must be in [0, 1], got {dropout_prob}")
        if not 0.0 <= range_min < range_max:
            raise ValueError(f"need 0 <= range_min < range_max, got {range_min}, {range_max}")
        self.world = world
        self.mount = mount
        self.seed = int(world.seed if seed is None else seed)
        self.scan_hz = float(scan_hz)
        self.samples_per_s = float(samples_per_s)
        self.step_deg = step
        self.noise_std = float(noise_std)
        self.dropout_prob = float(dropout_prob)
        self.blind_sectors = np.asarray(blind_sectors, dtype=float).reshape(-1, 2)
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.start_angle_deg = float(start_angle_deg)
        self.speed_dps = round(360.0 * self.scan_hz)
        self._caster = WorldCaster.of(world)
        self._block_cache: dict[int, tuple[NDArray, NDArray, NDArray]] = {}

    @classmethod
    def from_profile(cls, world: World, profile: Any, **overrides: Any) -> LidarTwin:
        """A twin of the profile's lidar (mount, rate, noise, blind sectors, limits)."""
        lidar = profile.lidar
        kw: dict[str, Any] = {
            "mount": mount_pose(lidar),
            "scan_hz": lidar["scan_hz"],
            "samples_per_s": lidar["samples_per_s"],
            "noise_std": lidar["range_noise"],
            "blind_sectors": [list(s) for s in lidar["blind_sectors"]],
            "range_min": lidar["range_min"],
            "range_max": lidar["range_max"],
        }
        kw.update(overrides)
        return cls(world, **kw)

    # -- timing -------------------------------------------------------------------------
    @property
    def samples_per_turn(self) -> int:
        """Points in one turn (450 at 10 Hz and 4500 samples/s)."""
        return max(1, math.floor(self.samples_per_s / self.scan_hz + 1e-9))

    def packet_time(self, p: ArrayLike) -> NDArray[np.float64]:
        """Time at which packet ``p`` is sent (its last sample)."""
        return (np.asarray(p, dtype=float) * _N + (_N - 1)) / self.samples_per_s

    def first_packet_at(self, t: float) -> int:
        """Index of the first packet sent at or after time ``t`` (never negative)."""
        return max(0, math.ceil((t * self.samples_per_s - (_N - 1)) / _N))

    # -- simulation -----------------------------------------------------------------
    def cast(
        self, robot_pose: Pose2D, angles: ArrayLike, t: ArrayLike = 0.0
    ) -> NDArray[np.float64]:
        """Noise-free ranges from the sensor of a robot at ``robot_pose`` (map) along
        ``lidar_frame`` ``angles``, in the world at time ``t``; ``inf`` past range_max."""
        lidar = robot_pose.compose(self.mount)
        a = np.asarray(angles, dtype=float)
        return self._caster.cast((lidar.x, lidar.y), lidar.theta + a, self.range_max, t)

    def _noise_block(self, block: int) -> tuple[NDArray, NDArray, NDArray]:
        """The noise of one block of packets (the last few blocks are kept: a period's
        packets span two or three, and the next period starts in the last one)."""
        cache = self._block_cache
        arrays = cache.get(block)
        if arrays is not None:
            return arrays
        rng = np.random.default_rng([self.seed, block])
        n = _BLOCK * _N
        arrays = (rng.standard_normal(n), rng.random(n), rng.standard_normal(n))
        cache[block] = arrays
        while len(cache) > _BLOCKS_KEPT:
            del cache[next(iter(cache))]  # the oldest made
        return arrays

    def _noise(self, p0: int, p1: int) -> tuple[NDArray, NDArray, NDArray]:
        parts: list[tuple[NDArray, NDArray, NDArray]] = []
        for block in range(p0 // _BLOCK, (p1 - 1) // _BLOCK + 1):
            lo = max(p0, block * _BLOCK) - block * _BLOCK
            hi = min(p1, (block + 1) * _BLOCK) - block * _BLOCK
            arrays = self._noise_block(block)
            parts.append(tuple(a[lo * _N : hi * _N] for a in arrays))
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))

    def simulate(
        self, p0: int, p1: int, robot_pose_at: PosePath | Pose2D | NDArray[np.float64]
    ) -> PacketBatch:
        """Packets ``p0 .. p1 - 1``: every sample cast at its own time and pose.

        ``robot_pose_at``: a fixed pose, a function of time, or ``(p1 - p0, 3)`` poses,
        one per packet (the simulator's pose at the PLC cycle that sent it).
        """
        p0, p1 = int(p0), int(p1)
        if p0 < 0 or p1 < p0:
            raise ValueError(f"need 0 <= p0 <= p1, got {p0}, {p1}")
        count = p1 - p0
        k = (np.arange(p0, p1)[:, None] * _N + np.arange(_N)[None, :]).astype(float)
        times = k / self.samples_per_s
        raw = np.mod(self.start_angle_deg + k * self.step_deg, 360.0)
        start_cdeg = np.rint(raw[:, 0] * 100.0).astype(np.int64) % 36000
        end_cdeg = np.rint(raw[:, -1] * 100.0).astype(np.int64) % 36000
        angles_deg = packet_angles_deg(start_cdeg / 100.0, end_cdeg / 100.0).reshape(count, _N)
        alpha = np.radians(angles_deg)

        flat_t = times.reshape(-1)
        per_packet = None
        if isinstance(robot_pose_at, Pose2D):
            poses = np.broadcast_to(robot_pose_at.as_array(), (len(flat_t), 3))
        elif isinstance(robot_pose_at, np.ndarray):
            per_packet = np.asarray(robot_pose_at, dtype=float)
            if per_packet.shape != (count, 3):
                raise ValueError(f"need one pose per packet, ({count}, 3), got {per_packet.shape}")
            poses = per_packet  # the sensor's pose per packet, then per sample (below)
        else:
            poses = np.array([tuple(robot_pose_at(float(t))) for t in flat_t]).reshape(-1, 3)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        ox = poses[:, 0] + c * self.mount.x - s * self.mount.y
        oy = poses[:, 1] + s * self.mount.x + c * self.mount.y
        heading = poses[:, 2] + self.mount.theta
        origins = np.stack([ox, oy], axis=-1)
        if per_packet is not None:  # the same values, worked out once a packet
            origins = np.repeat(origins, _N, axis=0)
            heading = np.repeat(heading, _N)
        true = self._caster.cast(origins, heading + alpha.reshape(-1), self.range_max, flat_t)

        if count:
            gauss, uniform, jitter = self._noise(p0, p1)
        else:
            gauss = uniform = jitter = np.zeros(0)
        blind = (blind_sector_mask(alpha.reshape(-1), self.blind_sectors)
                 if len(self.blind_sectors) else np.zeros(len(true), dtype=bool))
        dist, inten = _measure(true, gauss, uniform, jitter, blind, self.noise_std,
                               self.range_min, self.range_max, self.dropout_prob)
        # wrap_timestamp_ms of each packet's first sample, for all at once
        stamps = np.floor(1000.0 * times[:, 0]).astype(np.int64) % TIMESTAMP_WRAP_MS
        return PacketBatch(
            first=p0,
            speed_dps=self.speed_dps,
            start_cdeg=start_cdeg,
            end_cdeg=end_cdeg,
            timestamp_ms=stamps,
            distances_mm=dist.reshape(count, _N),
            intensities=inten.reshape(count, _N),
            angles_rad=alpha,
            times=times,
            true_ranges=true.reshape(count, _N),
        )

    def packet_range(self, t0: float, t1: float) -> tuple[int, int]:
        """Indices ``(p0, p1)`` of the packets sent in ``[t0, t1)`` (``p1 - p0`` of them)."""
        p0 = self.first_packet_at(t0)
        return p0, max(p0, self.first_packet_at(t1))

    def batch_between(self, t0: float, t1: float, robot_pose_at: PosePath | Pose2D) -> PacketBatch:
        """The packets sent in ``[t0, t1)`` as arrays (see :meth:`packets_between`)."""
        p0, p1 = self.packet_range(t0, t1)
        return self.simulate(p0, p1, robot_pose_at)

    def packets_between(self, t0: float, t1: float, robot_pose_at: PosePath | Pose2D) -> bytes:
        """The LD06 bytes sent in ``[t0, t1)`` (47 per packet).

        ``robot_pose_at(t)`` gives the robot's true ``map_T_base_link`` at time ``t``
        (a fixed :class:`Pose2D` also works).
        """
        return self.batch_between(t0, t1, robot_pose_at).to_bytes()

    def scan_at(self, t: float, pose: PosePath | Pose2D) -> LaserScan:
        """The turn that ends with the last sample taken at or before ``t``, as a scan.

        The same samples (and noise) as the packets; ranges in metres quantised to the
        millimetre, NaN for no return; angles in ``lidar_frame``; stamped ``t``.
        ``pose`` is the robot's true pose, fixed or a function of time.
        """
        k_end = math.floor(t * self.samples_per_s + 1e-9)
        if k_end < 0:
            return LaserScan(t, [], [], [], LIDAR_FRAME, self.range_min, self.range_max)
        k0 = max(0, k_end - self.samples_per_turn + 1)
        batch = self.simulate(k0 // _N, k_end // _N + 1, pose)
        lo = k0 - (k0 // _N) * _N
        sl = slice(lo, lo + (k_end - k0 + 1))
        dist = batch.distances_mm.reshape(-1)[sl]
        ranges = np.where(dist > 0, dist / 1000.0, np.nan)
        return LaserScan(
            stamp=t,
            angles=wrap_angle(batch.angles_rad.reshape(-1)[sl]),
            ranges=ranges,
            intensities=batch.intensities.reshape(-1)[sl].astype(float),
            frame_id=LIDAR_FRAME,
            range_min=self.range_min,
            range_max=self.range_max,
        )


@dataclass(frozen=True)
class PtyStats:
    """What a :class:`PtyLidar` has written."""

    packets: int
    bytes_written: int
    bytes_dropped: int  # nobody read them fast enough (the pty buffer was full)
    last_error: str | None


class PtyLidar:
    """Serves a :class:`LidarTwin` on a pseudo-terminal in real time.

    :meth:`start` opens ``os.openpty()`` in raw mode; :attr:`port` is the slave's path,
    which the real serial driver opens as it would ``/dev/ttyAMA0``. A thread writes
    the packets sent since its last write every ``period`` seconds of ``clock`` time
    (a smooth stream of a few packets at a time, as the UART delivers them). The
    simulation time given to the twin and to ``robot_pose_at`` is
    ``clock.now() - epoch`` (``epoch`` None: the clock time at :meth:`start`). Writes
    never block: when the pty's buffer (about 14 kB, under a second of data) is full
    because nobody reads, the unread bytes are thrown away and counted, so a driver
    that opens the port later starts on recent data, as with a real UART.
    :meth:`stop` joins the thread and closes both ends. With a
    :class:`~nav_stack.clock.SimClock` the thread follows simulated time.
    """

    def __init__(
        self,
        twin: LidarTwin,
        clock: Clock,
        robot_pose_at: PosePath | Pose2D,
        period: float = 0.02,
        epoch: float | None = None,
    ) -> None:
        if not period > 0.0:
            raise ValueError(f"period must be > 0, got {period}")
        self.twin = twin
        self.clock = clock
        self.robot_pose_at = robot_pose_at
        self.period = float(period)
        self.epoch = epoch
        self._master: int | None = None
        self._slave: int | None = None
        self._port: str | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._packets = 0
        self._written = 0
        self._dropped = 0
        self._error: str | None = None

    @property
    def port(self) -> str:
        """Path of the pty's slave end (e.g. ``/dev/pts/3``); :meth:`start` first."""
        if self._port is None:
            raise RuntimeError("PtyLidar: not started")
        return self._port

    @property
    def stats(self) -> PtyStats:
        with self._lock:
            return PtyStats(self._packets, self._written, self._dropped, self._error)

    def start(self) -> PtyLidar:
        """Open the pty and start writing; returns self."""
        if self._thread is not None:
            return self
        master, slave = os.openpty()
        tty.setraw(slave)
        flags = fcntl.fcntl(master, fcntl.F_GETFL)
        fcntl.fcntl(master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        self._master, self._slave = master, slave
        self._port = os.ttyname(slave)
        if self.epoch is None:
            self.epoch = self.clock.now()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="lidar-twin-pty", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the writer thread and close both ends of the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def __enter__(self) -> PtyLidar:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _sim_time(self) -> float:
        return self.clock.now() - float(self.epoch or 0.0)

    def _wait(self) -> None:
        clock = self.clock
        if isinstance(clock, SimClock):
            with contextlib.suppress(TimeoutError):
                clock.sleep(self.period, timeout=0.2)  # lets stop() in when time halts
        elif isinstance(clock, WallClock):
            self._stop.wait(self.period)
        else:
            clock.sleep(self.period)

    def _run(self) -> None:
        t_last = self._sim_time()
        pose = self.robot_pose_at
        while not self._stop.is_set():
            self._wait()
            if self._stop.is_set():
                break
            t_now = self._sim_time()
            if t_now <= t_last:
                continue
            try:
                data = self.twin.packets_between(t_last, t_now, pose)
            except Exception as exc:  # a bad pose function must not kill the stream
                with self._lock:
                    self._error = f"twin failed: {type(exc).__name__}: {exc}"
                t_last = t_now
                continue
            t_last = t_now
            self._write(data)

    def _flush_stale(self) -> int:
        """Throw away what nobody has read (the buffer is full); returns the byte count."""
        slave = self._slave
        if slave is None:
            return 0
        try:
            queued = struct.unpack("i", fcntl.ioctl(slave, termios.FIONREAD, b"\0\0\0\0"))[0]
            termios.tcflush(slave, termios.TCIFLUSH)
        except OSError:
            return 0
        return int(queued)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        sent = 0
        flushed = 0
        error = None
        while sent < len(view) and self._master is not None:
            try:
                sent += os.write(self._master, view[sent:])
            except BlockingIOError:
                if flushed:
                    break
                flushed = self._flush_stale() or -1
                continue
            except OSError as exc:
                if exc.errno == errno.EINTR:
                    continue
                error = f"write to the pty failed: {exc.strerror or exc}"
                break
        with self._lock:
            self._packets += sent // PACKET_SIZE
            self._written += sent
            self._dropped += len(view) - sent + max(flushed, 0)
            if error:
                self._error = error
