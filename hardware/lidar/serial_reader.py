"""The LD06 on a serial port: a reader thread that survives an unplugged cable.

:class:`SerialLidarReader` opens the port with pyserial (230400 baud, 8N1; the
sensor streams by itself, nothing is written to it) and feeds every chunk it reads
to an :class:`~hardware.lidar.assembler.Ld06Pipeline`, stamped with the
:class:`~nav_stack.clock.Clock` time at which the chunk arrived. Reads block with a
timeout (pyserial's ``timeout``), so the thread sleeps in the kernel while the line
is quiet: never a busy loop.

When the port cannot be opened or a read fails (``SerialException`` / ``OSError``:
cable out, USB adapter gone, the pty's other end closed) the reader reports
``DISCONNECTED`` with the error text, closes the port, and tries again after a
back-off that doubles from ``retry_min`` to ``retry_max`` seconds (wall time: it
paces a real device; :meth:`stop` interrupts it). A port that opens but sends no
valid packet for ``stale_after`` seconds of clock time is ``STALE``. Each recovery
is counted and logged; the turn in progress when the line broke is discarded.

Any path pyserial can open works, including a pseudo-terminal slave
(``os.ttyname`` of ``os.openpty()``) or a symlink to one, which is how the lidar
twin and the tests drive the real reader. A writer should put the pty in raw mode
(``tty.setraw(slave_fd)``) before writing, so nothing is echoed or translated
before the reader's own raw settings apply.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import serial

from navexec.hardware.lidar.assembler import Ld06Pipeline
from navexec.nav_stack.clock import Clock
from navexec.nav_stack.scan import LaserScan

log = logging.getLogger(__name__)

BAUDRATE = 230400
_READ_CHUNK = 4 * 47  # wake up about every 8 ms of data at 230400 baud


class LidarHealth(enum.Enum):
    """Where the reader is."""

    STOPPED = "stopped"  # not started, or stopped
    CONNECTING = "connecting"  # opening the port for the first time
    WAITING = "waiting"  # port open, no complete scan yet
    STREAMING = "streaming"  # scans arriving
    STALE = "stale"  # port open, but no valid packet for stale_after seconds
    DISCONNECTED = "disconnected"  # open or read failed; retrying with back-off


@dataclass(frozen=True)
class LidarStatus:
    """A snapshot for the executive's watchdogs."""

    health: LidarHealth
    port: str
    connected: bool
    last_error: str | None
    last_scan_stamp: float | None
    last_packet_stamp: float | None
    scans: int
    packets: int
    bad_crc: int
    bytes_skipped: int
    reconnects: int  # successful re-openings after a failure

    @property
    def healthy(self) -> bool:
        return self.health is LidarHealth.STREAMING

    def as_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["health"] = self.health.value
        return d


@dataclass(frozen=True)
class LidarEvent:
    """Something worth a log line: "connected", "disconnected", "recovered", "stale"."""

    stamp: float
    kind: str
    message: str


class SerialPort(Protocol):
    """What the reader needs of ``serial.Serial``."""

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...

    def close(self) -> None: ...


def open_serial(port: str, baudrate: int = BAUDRATE, timeout: float = 0.1) -> SerialPort:
    """``serial.Serial`` at ``baudrate`` 8N1 with a blocking read ``timeout`` (s)."""
    return serial.Serial(
        port=port,
        baudrate=baudrate,
        bytesize=serial.EIGHTBITS,
        parity=serial.PARITY_NONE,
        stopbits=serial.STOPBITS_ONE,
        timeout=timeout,
    )


class SerialLidarReader:
    """Reads an LD06 on ``port`` in a thread; :meth:`latest_scan` gives the newest scan.

    ``pipeline`` (default: raw scans in ``lidar_frame``, no body filters) turns bytes
    into scans; build it with :meth:`Ld06Pipeline.from_profile` for the robot's
    filters. ``on_scan`` is called from the reader thread for every scan.
    ``serial_factory(port)`` opens the port (tests can inject a fake).
    """

    def __init__(
        self,
        port: str,
        clock: Clock,
        pipeline: Ld06Pipeline | None = None,
        baudrate: int = BAUDRATE,
        read_timeout: float = 0.1,
        retry_min: float = 0.25,
        retry_max: float = 1.0,
        stale_after: float = 1.0,
        on_scan: Callable[[LaserScan], None] | None = None,
        serial_factory: Callable[[str], SerialPort] | None = None,
    ) -> None:
        if read_timeout <= 0.0:
            raise ValueError(f"read_timeout must be > 0 (a blocking read), got {read_timeout}")
        if not 0.0 < retry_min <= retry_max:
            raise ValueError(f"need 0 < retry_min <= retry_max, got {retry_min}, {retry_max}")
        self.port = str(port)
        self.clock = clock
        self.pipeline = pipeline or Ld06Pipeline()
        self.baudrate = baudrate
        self.read_timeout = read_timeout
        self.retry_min = retry_min
        self.retry_max = retry_max
        self.stale_after = stale_after
        self.on_scan = on_scan
        self._factory = serial_factory or (
            lambda p: open_serial(p, self.baudrate, self.read_timeout)
        )
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ser: SerialPort | None = None
        self._health = LidarHealth.STOPPED
        self._last_error: str | None = None
        self._latest: LaserScan | None = None
        self._scans = 0
        self._reconnects = 0
        self._failed = False
        self._last_packet: float | None = None
        self._opened_at = 0.0
        self._events: deque[LidarEvent] = deque(maxlen=256)

    @classmethod
    def from_profile(
        cls,
        profile: Any,
        clock: Clock,
        filters: bool = True,
        port: str | None = None,
        **kwargs: Any,
    ) -> SerialLidarReader:
        """The reader of a :class:`~nav_stack.config.RobotProfile`: its ``lidar.port``
        (unless ``port`` is given) and ``baudrate``, and a pipeline with its range limits
        and, with ``filters``, its self filter and blind sectors."""
        kwargs.setdefault("baudrate", profile.lidar["baudrate"])
        pipeline = Ld06Pipeline.from_profile(profile, filters=filters)
        return cls(port or profile.lidar["port"], clock, pipeline, **kwargs)

    # -- the executive's side -----------------------------------------------------
    def start(self) -> SerialLidarReader:
        """Start the reader thread (idempotent); returns self."""
        with self._cond:
            if self._thread is not None and self._thread.is_alive():
                return self
            self._stop.clear()
            self._set_health(LidarHealth.CONNECTING)
            self._thread = threading.Thread(target=self._run, name="ld06-reader", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and close the port."""
        self._stop.set()
        ser = self._ser
        cancel = getattr(ser, "cancel_read", None)
        if cancel is not None:
            with contextlib.suppress(OSError, serial.SerialException):
                cancel()  # wake a blocking read at once
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._close()
        with self._cond:
            self._set_health(LidarHealth.STOPPED)

    def __enter__(self) -> SerialLidarReader:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def latest_scan(self) -> LaserScan | None:
        """The newest complete scan, or None before the first."""
        with self._cond:
            return self._latest

    def wait_scan(self, after: int = 0, timeout: float | None = None) -> LaserScan | None:
        """Block until more than ``after`` scans have arrived (at most ``timeout`` s of
        wall time); the newest scan, or None on timeout. ``after`` is a count as in
        :attr:`LidarStatus.scans`."""
        with self._cond:
            self._cond.wait_for(lambda: self._scans > after, timeout)
            return self._latest if self._scans > after else None

    def wait_status(
        self, predicate: Callable[[LidarStatus], bool], timeout: float | None = None
    ) -> LidarStatus | None:
        """Block until ``predicate(status)`` holds (wall-time ``timeout``); None if not."""
        with self._cond:
            ok = self._cond.wait_for(lambda: predicate(self._status()), timeout)
            return self._status() if ok else None

    @property
    def status(self) -> LidarStatus:
        with self._cond:
            return self._status()

    def events(self) -> list[LidarEvent]:
        """Recent events, oldest first."""
        with self._cond:
            return list(self._events)

    # -- the thread ---------------------------------------------------------------
    def _run(self) -> None:
        backoff = self.retry_min
        while not self._stop.is_set():
            if self._ser is None:
                if self._open():
                    backoff = self.retry_min
                else:
                    self._stop.wait(backoff)
                    backoff = min(2.0 * backoff, self.retry_max)
                    continue
            ser = self._ser
            assert ser is not None
            try:
                data = ser.read(max(_READ_CHUNK, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial after a concurrent close in stop().
                if self._stop.is_set():
                    break
                self._lost(exc)
                continue
            try:
                self._handle(data)
            except Exception as exc:  # a bug must not kill the thread silently
                log.exception("lidar %s: error while handling data", self.port)
                self._lost(exc)
                continue
            if not data:
                # A quiet line: the read already waited read_timeout. A port that returns
                # nothing at once (not pyserial's behaviour) must not make this a spin.
                self._stop.wait(self.read_timeout / 10.0)

    def _open(self) -> bool:
        try:
            ser = self._factory(self.port)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._fail(exc, opening=True)
            return False
        now = self.clock.now()
        with self._cond:
            self._ser = ser
            self._opened_at = now
            recovered = self._failed
            if recovered:
                self._reconnects += 1
            self._failed = False
            self._set_health(LidarHealth.WAITING)
            kind = "recovered" if recovered else "connected"
            self._event(now, kind, f"{self.port} open")
        (log.warning if recovered else log.info)("lidar %s: %s", kind, self.port)
        return True

    def _handle(self, data: bytes) -> None:
        now = self.clock.now()
        before = self.pipeline.parser.packets
        scans = self.pipeline.feed(data, now) if data else []
        got_packets = self.pipeline.parser.packets > before
        with self._cond:
            if got_packets:
                self._last_packet = now
                if self._health is LidarHealth.STALE:
                    self._set_health(LidarHealth.WAITING)
            if scans:
                self._latest = scans[-1]
                self._scans += len(scans)
                self._set_health(LidarHealth.STREAMING)
            elif self._health is not LidarHealth.DISCONNECTED:
                since = self._last_packet if self._last_packet is not None else self._opened_at
                since = max(since, self._opened_at)
                if now - since > self.stale_after and self._health is not LidarHealth.STALE:
                    self._set_health(LidarHealth.STALE)
                    self._last_error = f"no valid LD06 packet for {now - since:.1f} s"
                    self._event(now, "stale", self._last_error)
                    log.warning("lidar %s: %s", self.port, self._last_error)
            self._cond.notify_all()
        if self.on_scan is not None:
            for s in scans:
                self.on_scan(s)

    def _lost(self, exc: BaseException) -> None:
        self._close()
        self.pipeline.reset_stream()
        self._fail(exc, opening=False)

    def _fail(self, exc: BaseException, opening: bool) -> None:
        what = "cannot open" if opening else "read failed on"
        message = f"{what} {self.port}: {exc}"
        now = self.clock.now()
        with self._cond:
            first = not self._failed or self._last_error != message
            self._failed = True
            self._last_error = message
            self._set_health(LidarHealth.DISCONNECTED)
            if first:
                self._event(now, "disconnected", message)
        if first:
            log.warning("lidar: %s (retrying)", message)

    def _close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                ser.close()

    # -- helpers (hold self._cond) ---------------------------------------------------
    def _set_health(self, health: LidarHealth) -> None:
        if health is not self._health:
            self._health = health
            self._cond.notify_all()

    def _event(self, stamp: float, kind: str, message: str) -> None:
        self._events.append(LidarEvent(stamp, kind, message))

    def _status(self) -> LidarStatus:
        st = self.pipeline.stats
        return LidarStatus(
            health=self._health,
            port=self.port,
            connected=self._ser is not None,
            last_error=self._last_error,
            last_scan_stamp=self._latest.stamp if self._latest is not None else None,
            last_packet_stamp=self._last_packet,
            scans=self._scans,
            packets=st.packets,
            bad_crc=st.bad_crc,
            bytes_skipped=st.bytes_skipped,
            reconnects=self._reconnects,
        )
