"""The link to the motion PLC: hand-shake, heartbeat, commands and odometry.

One I/O cycle (:meth:`PlcLink.step`, 50 Hz by default) does exactly one sum write
(``Vx`` in mm/s, ``Vth``, ``ros_coms``) and one sum read (odometry, velocities,
``ros_ready``). The cycle runs in its own thread (:meth:`PlcLink.start`) against a
real PLC, or is stepped by the simulator in lockstep with a simulated clock; the
state machine is the same.

Safety rules, all enforced here at the hardware edge:

* ``ros_coms`` toggles every cycle, so the PLC sees a rising edge every two
  cycles (40 ms at 50 Hz) — well inside its 150 ms watchdog.
* The heartbeat only proves the I/O thread is alive; a velocity command also has
  a deadline (250 ms). Past it the link sends zero and reports the stale command.
* A command is only passed on while the PLC is ready, and only if it was given
  after the PLC last became ready, so nothing queued before an emergency stop or
  a reconnection moves the robot afterwards.
* Any transport error marks the link ``LOST``; it reconnects with a fresh
  connection and exponential back-off, and hand-shakes again.
* ``ros_ready`` falling while running is an emergency stop: zero is sent, and the
  link does not power the axes again by itself (IEC 60204-1, ISO 3691-4: resetting an
  emergency stop must not restart the machine). It waits for a deliberate reset, by
  the operator (:meth:`PlcLink.request_reset`) or a rising edge of the PLC's reset
  button variable (``reset_symbol``, optional), and only then sets ``ros_start``,
  once. A reset while the button is still pressed does nothing, as on any machine:
  the PLC drops the start while its button is down, and if it is not ready within
  ``handshake_timeout`` the link withdraws the start and waits for another reset.
  ``auto_reset`` re-asserts ``ros_start`` every 0.5 s by itself, for bench tests only.
  Each time the PLC becomes ready it has zeroed its odometry, and the emergency button
  zeroes it at once;
  :attr:`OdometrySample.epoch` counts those restarts so localisation can re-anchor
  ``map`` → ``odom``.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from navexec.hardware.plc.symbols import READ_SYMBOLS
from navexec.hardware.plc.transport import LinkError, Transport
from navexec.nav_stack.clock import Clock
from navexec.nav_stack.geometry import Pose2D

log = logging.getLogger(__name__)

MM = 1000.0  # millimetres per metre, the PLC's length unit


class LinkHealth(enum.Enum):
    """Where the link is in its life."""

    OFFLINE = "offline"  # not started, or stopped
    CONNECTING = "connecting"  # waiting to (re)connect
    HANDSHAKE = "handshake"  # ros_start sent, waiting for ros_ready
    READY = "ready"  # PLC accepting commands
    ESTOP = "estop"  # ros_ready fell while running; waiting for a reset
    LOST = "lost"  # the last request failed; reconnecting with back-off


@dataclass(frozen=True)
class LinkEvent:
    """Something the executive should know about (and log)."""

    stamp: float
    kind: str  # "connected", "ready", "lost", "estop", "stale_command", "handshake_timeout", ...
    message: str


@dataclass(frozen=True)
class OdometrySample:
    """The PLC's odometry in ``odom`` (metres, radians) and measured velocities."""

    stamp: float
    pose: Pose2D
    vx: float  # m/s in odom
    vy: float
    vth: float  # rad/s
    epoch: int  # how many times the PLC has (re)started its odometry at zero

    @property
    def speed(self) -> float:
        """Forward speed magnitude (m/s)."""
        return math.hypot(self.vx, self.vy)


@dataclass(frozen=True)
class LinkStatus:
    """A snapshot of the link's health for the watchdogs."""

    health: LinkHealth
    connected: bool
    ready: bool
    command_stale: bool
    last_error: str | None
    reconnects: int
    cycles: int
    last_cycle: float | None  # clock time of the last successful I/O cycle
    heartbeat_edges: int
    stale_commands: int = 0  # times a command outlived its deadline and zero was sent

    @property
    def healthy(self) -> bool:
        """Ready and talking: commands will reach the wheels."""
        return self.health is LinkHealth.READY


class PlcLink:
    """The navigation computer's side of the PLC's ADS interface.

    ``transport_factory`` makes a fresh :class:`Transport` for every connection.
    Velocities are metres and radians per second here; they become mm/s at the
    write. ``max_linear``/``max_angular`` clamp commands (None: no clamp).
    """

    def __init__(
        self,
        transport_factory: Callable[[], Transport],
        clock: Clock,
        cycle_hz: float = 50.0,
        command_deadline: float = 0.25,
        handshake_timeout: float = 5.0,
        backoff_min: float = 0.1,
        backoff_max: float = 1.0,
        rearm_period: float = 0.5,
        max_linear: float | None = None,
        max_angular: float | None = None,
        auto_reset: bool = False,
        reset_symbol: str | None = None,
    ) -> None:
        if cycle_hz <= 0:
            raise ValueError(f"cycle_hz must be > 0, got {cycle_hz}")
        if 2.0 / cycle_hz > 0.1:
            raise ValueError(
                f"cycle_hz {cycle_hz} is too slow: the heartbeat needs a rising edge at least "
                "every 100 ms, i.e. at least 20 Hz"
            )
        self._factory = transport_factory
        self.clock = clock
        self.period = 1.0 / cycle_hz
        self.command_deadline = command_deadline
        self.handshake_timeout = handshake_timeout
        self.backoff_min = backoff_min
        self.backoff_max = backoff_max
        self.rearm_period = rearm_period
        self.max_linear = max_linear
        self.max_angular = max_angular
        self.auto_reset = bool(auto_reset)
        self.reset_symbol = reset_symbol or None
        self._read_symbols = (*READ_SYMBOLS, *((self.reset_symbol,) if self.reset_symbol else ()))
        self._reset_asked = False  # a reset came and is not acted on yet
        self._resetting = False  # ros_start re-asserted after a reset, PLC not ready yet
        self._reset_at = -math.inf  # when it was
        self._button = False  # the reset button's last value
        self._resets = 0

        self._lock = threading.RLock()
        self._transport: Transport | None = None
        self._health = LinkHealth.OFFLINE
        self._heartbeat = False
        self._cmd = (0.0, 0.0, -math.inf)  # v, w, stamp
        self._stale = False
        self._stale_count = 0
        self._ready_since = math.inf
        self._handshake_start = 0.0
        self._saw_not_ready = True
        self._next_attempt = 0.0
        self._backoff = backoff_min
        self._next_rearm = 0.0
        self._last_error: str | None = None
        self._reconnects = 0
        self._connections = 0
        self._cycles = 0
        self._edges = 0
        self._last_cycle: float | None = None
        self._odom: OdometrySample | None = None
        self._epoch = 0
        self._events: deque[LinkEvent] = deque(maxlen=256)
        self._event_count = 0
        self._last_sent = (0.0, 0.0)
        self._thread: threading.Thread | None = None
        self._run = threading.Event()

    # -- the executive's side -----------------------------------------------------
    def command(self, v: float, w: float) -> None:
        """Ask for body velocities (m/s, rad/s); valid until the deadline passes."""
        if not (math.isfinite(v) and math.isfinite(w)):
            self._event("bad_command", f"ignored non-finite command ({v}, {w}); sending zero")
            v, w = 0.0, 0.0
        if self.max_linear is not None:
            v = max(-self.max_linear, min(self.max_linear, v))
        if self.max_angular is not None:
            w = max(-self.max_angular, min(self.max_angular, w))
        with self._lock:
            self._cmd = (float(v), float(w), self.clock.now())

    def request_reset(self, source: str = "operator") -> None:
        """Reset after an emergency stop (the operator's deliberate act; thread-safe).
        Outside an emergency stop it does nothing."""
        with self._lock:
            if self._health is LinkHealth.ESTOP and not self._resetting:
                self._reset_asked = True
                self._event("reset", f"emergency stop reset by the {source}: re-arming the axes")

    @property
    def awaiting_reset(self) -> bool:
        """True while an emergency stop holds the robot until a reset comes."""
        with self._lock:
            return self._health is LinkHealth.ESTOP and not (
                self.auto_reset or self._reset_asked or self._resetting)

    @property
    def resets(self) -> int:
        """How many resets have brought the PLC back after an emergency stop."""
        with self._lock:
            return self._resets

    def halt(self) -> None:
        """Command zero now (still a fresh command, so the heartbeat is honoured)."""
        self.command(0.0, 0.0)

    @property
    def status(self) -> LinkStatus:
        with self._lock:
            return LinkStatus(
                health=self._health,
                connected=self._transport is not None,
                ready=self._health is LinkHealth.READY,
                command_stale=self._stale,
                last_error=self._last_error,
                reconnects=self._reconnects,
                cycles=self._cycles,
                last_cycle=self._last_cycle,
                heartbeat_edges=self._edges,
                stale_commands=self._stale_count,
            )

    @property
    def odometry(self) -> OdometrySample | None:
        """The newest odometry read from the PLC (None before the first read)."""
        with self._lock:
            return self._odom

    @property
    def last_sent(self) -> tuple[float, float]:
        """The velocities (m/s, rad/s) written in the last cycle."""
        with self._lock:
            return self._last_sent

    def events(self, since: int = 0) -> tuple[list[LinkEvent], int]:
        """Events numbered ``since`` and later, and the number to ask from next time."""
        with self._lock:
            first = self._event_count - len(self._events)
            start = max(since, first)
            return list(self._events)[start - first :], self._event_count

    # -- the I/O cycle ------------------------------------------------------------
    def begin(self) -> None:
        """Arm the link: the next :meth:`step` connects and hand-shakes."""
        with self._lock:
            if self._health is LinkHealth.OFFLINE:
                self._health = LinkHealth.CONNECTING
                self._next_attempt = self.clock.now()

    def step(self) -> None:
        """One I/O cycle at the clock's current time. Never raises on link errors."""
        now = self.clock.now()
        with self._lock:
            health = self._health
            if health is LinkHealth.OFFLINE:
                return
            if self._transport is None:
                if now < self._next_attempt:
                    return
                self._connect(now)
                if self._transport is None:
                    return
            try:
                self._cycle(now)
            except LinkError as exc:
                self._fail(now, "lost", f"PLC link lost: {exc}")

    def _connect(self, now: float) -> None:
        transport = self._factory()
        try:
            transport.open()
            # Zero first: a stale Vx left in the GVL would move the robot the moment
            # ros_ready rises.
            transport.write({"GVL.Vx": 0.0, "GVL.Vth": 0.0, "GVL.ros_start": True})
        except LinkError as exc:
            transport.close()
            self._fail(now, "connect_failed", f"cannot connect to the PLC: {exc}")
            return
        self._transport = transport
        if self._connections:
            self._reconnects += 1
        self._connections += 1
        self._health = LinkHealth.HANDSHAKE
        self._handshake_start = now
        self._saw_not_ready = False
        self._event("connected", "connected to the PLC; ros_start set, waiting for ros_ready")

    def _outgoing(self, now: float) -> tuple[float, float]:
        v, w, stamp = self._cmd
        if self._health is not LinkHealth.READY or stamp < self._ready_since:
            return 0.0, 0.0
        # Stale if the deadline passes before the next cycle could send zero: the PLC
        # then gets zero no later than ``command_deadline`` after the last command.
        stale = now + self.period - stamp > self.command_deadline + 1e-9
        if stale and not self._stale:
            self._stale_count += 1
            self._event(
                "stale_command",
                f"no velocity command for {now - stamp:.3f} s (deadline "
                f"{self.command_deadline:.3f} s): sending zero",
            )
        elif not stale and self._stale:
            self._event("command_fresh", "velocity commands resumed")
        self._stale = stale
        return (0.0, 0.0) if stale else (v, w)

    def _cycle(self, now: float) -> None:
        assert self._transport is not None
        v, w = self._outgoing(now)
        self._heartbeat = not self._heartbeat
        self._transport.write(
            {"GVL.Vx": v * MM, "GVL.Vth": w, "GVL.ros_coms": self._heartbeat}
        )
        self._last_sent = (v, w)
        if self._heartbeat:
            self._edges += 1
        values = self._transport.read(self._read_symbols)
        if self.reset_symbol is not None:
            button = bool(values[self.reset_symbol])
            if button and not self._button:
                self.request_reset("reset button")
            self._button = button
        self._cycles += 1
        self._last_cycle = now
        self._backoff = self.backoff_min
        ready = bool(values["GVL.ros_ready"])
        self._update_state(now, ready)
        self._odom = OdometrySample(
            stamp=now,
            pose=Pose2D(values["GVL.x"] / MM, values["GVL.y"] / MM, values["GVL.th"]),
            vx=values["GVL.Vxx"] / MM,
            vy=values["GVL.Vyy"] / MM,
            vth=values["GVL.Vthth"],
            epoch=self._epoch,
        )

    def _update_state(self, now: float, ready: bool) -> None:
        health = self._health
        if not ready:
            self._saw_not_ready = True
        if health is LinkHealth.HANDSHAKE:
            if ready:
                self._become_ready(now)
            elif now - self._handshake_start > self.handshake_timeout:
                raise LinkError(
                    f"the PLC did not set ros_ready within {self.handshake_timeout:.1f} s of "
                    "ros_start (is the PLC in RUN, the emergency button released, the axes "
                    "enabled?)"
                )
        elif health is LinkHealth.READY and not ready:
            # The button zeroes the odometry at once: a new epoch from here on.
            self._epoch += 1
            self._health = LinkHealth.ESTOP
            self._ready_since = math.inf
            self._next_rearm = now + self.rearm_period
            self._reset_asked = self._resetting = False
            self._event(
                "estop",
                "ros_ready fell while running: emergency stop; sending zero until the button "
                "is released and the stop reset" + (" (auto_reset: re-arming by itself)"
                                                    if self.auto_reset else ""),
            )
        elif health is LinkHealth.ESTOP:
            if ready:  # the PLC came back (a reset of its own, or ours)
                if self._resetting or self._reset_asked:
                    self._resets += 1
                self._reset_asked = self._resetting = False
                self._become_ready(now)
            elif self._reset_asked:  # one start request, at once: the operator waits
                assert self._transport is not None
                self._transport.write({"GVL.ros_start": True})
                self._reset_asked, self._resetting, self._reset_at = False, True, now
            elif self._resetting and now - self._reset_at > self.handshake_timeout:
                # the PLC dropped the start (the button still pressed): withdraw it, so
                # releasing the button later does not start the axes without a reset
                assert self._transport is not None
                self._transport.write({"GVL.ros_start": False})
                self._resetting = False
                self._event("reset_failed", "the PLC did not become ready within "
                            f"{self.handshake_timeout:.1f} s of the reset: is the emergency "
                            "button still pressed? Release it and reset again")
            elif self.auto_reset and now >= self._next_rearm:  # bench tests only
                assert self._transport is not None
                self._transport.write({"GVL.ros_start": True})
                self._next_rearm = now + self.rearm_period

    def _become_ready(self, now: float) -> None:
        if self._odom is None or (self._saw_not_ready and self._health is not LinkHealth.ESTOP):
            # The PLC zeroes its odometry whenever it (re)starts the axes (after an
            # emergency stop the epoch already moved on when the button was pressed).
            self._epoch += 1
        self._health = LinkHealth.READY
        self._ready_since = now
        self._stale = False
        self._saw_not_ready = False
        self._last_error = None
        self._event("ready", f"PLC ready (odometry epoch {self._epoch})")

    def _fail(self, now: float, kind: str, message: str) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        first = self._health is not LinkHealth.LOST or self._last_error != message
        self._health = LinkHealth.LOST
        self._ready_since = math.inf
        self._last_error = message
        self._next_attempt = now + self._backoff
        self._backoff = min(self.backoff_max, self._backoff * 2.0)
        if first:
            self._event(kind, message)

    def _event(self, kind: str, message: str) -> None:
        stamp = self.clock.now()
        self._events.append(LinkEvent(stamp, kind, message))
        self._event_count += 1
        quiet = ("connected", "ready", "command_fresh", "stopped")
        level = logging.INFO if kind in quiet else logging.WARNING
        log.log(level, "%s", message)

    # -- shutting down ------------------------------------------------------------
    def stop(self) -> None:
        """Send zero velocity, then clear ``ros_start``, and disconnect.

        With a running I/O thread the thread does it (its connection is its own).
        """
        if self._thread is not None:
            self._run.clear()
            self._thread.join(timeout=5.0)
            self._thread = None
            return
        self._shutdown()

    def _shutdown(self) -> None:
        with self._lock:
            transport = self._transport
            if transport is not None:
                try:
                    transport.write({"GVL.Vx": 0.0, "GVL.Vth": 0.0, "GVL.ros_coms": False})
                    transport.write({"GVL.ros_start": False})
                except LinkError as exc:
                    log.warning("PLC link: could not send the stop sequence: %s", exc)
                transport.close()
            self._transport = None
            self._last_sent = (0.0, 0.0)
            if self._health is not LinkHealth.OFFLINE:
                self._event("stopped", "link stopped: zero velocity sent, ros_start cleared")
            self._health = LinkHealth.OFFLINE
            self._ready_since = math.inf

    # -- real time ----------------------------------------------------------------
    def start(self) -> None:
        """Run the I/O cycle in its own thread at ``cycle_hz`` until :meth:`stop`."""
        if self._thread is not None:
            return
        self.begin()
        self._run.set()
        self._thread = threading.Thread(target=self._loop, name="plc-link", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        next_t = self.clock.now()
        while self._run.is_set():
            self.step()
            next_t += self.period
            delay = next_t - self.clock.now()
            if delay < -self.period:  # fell behind (stall): don't burst to catch up
                next_t = self.clock.now()
                delay = 0.0
            self.clock.sleep(delay)
        self._shutdown()

    def wait_ready(self, timeout: float) -> bool:
        """Block (real time) until the link is ready or ``timeout`` clock seconds pass."""
        end = self.clock.now() + timeout
        while self.clock.now() < end:
            if self.status.ready:
                return True
            self.clock.sleep(self.period)
        return self.status.ready
