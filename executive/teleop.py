"""Driving the robot from the keyboard, through the PLC link.

:class:`TeleopKeys` turns key presses into a velocity set-point within the
profile's limits (pure logic, tested on its own); :func:`run_teleop` runs the
terminal loop: it reads keys without blocking, sends the set-point through the
link at 20 Hz (so the command deadline is met while a key is held or not), and
shows odometry and link health on one live line.

:func:`drive_robot` is the same loop on a whole :class:`~hardware.robot.Robot`
(the simulator stepped in real time, or the real robot with its lidar), feeding a
:class:`~executive.bag_record.BagRecorder` each cycle: ``navexec teleop --record``
and ``navexec record``. :func:`run_teleop_robot` runs it on the terminal.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import termios
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from navexec.hardware.plc.link import PlcLink
from navexec.nav_stack.clock import SimClock

KEYS_HELP = "w/↑ faster  s/↓ slower  a/← left  d/→ right  space stop  q quit"

ARROWS = {"\x1b[A": "w", "\x1b[B": "s", "\x1b[C": "d", "\x1b[D": "a"}


@dataclass
class TeleopKeys:
    """Velocity set-point driven by keys; each press moves it one step."""

    v_max: float
    w_max: float
    v_step: float = 0.05
    w_step: float = 0.1
    v: float = 0.0
    w: float = 0.0

    def press(self, key: str) -> bool:
        """Apply one key; returns False when the key asks to quit."""
        key = ARROWS.get(key, key).lower() if len(key) > 1 else key.lower()
        if key == "q":
            self.v = self.w = 0.0
            return False
        if key == "w":
            self.v = min(self.v_max, self.v + self.v_step)
        elif key == "s":
            self.v = max(-self.v_max, self.v - self.v_step)
        elif key == "a":
            self.w = min(self.w_max, self.w + self.w_step)
        elif key == "d":
            self.w = max(-self.w_max, self.w - self.w_step)
        elif key == " ":
            self.v = self.w = 0.0
        self.v = round(self.v, 6)
        self.w = round(self.w, 6)
        return True


def split_keys(data: str) -> list[str]:
    """Split raw terminal input into keys, keeping arrow escape sequences whole."""
    keys, i = [], 0
    while i < len(data):
        seq = data[i : i + 3]
        if seq in ARROWS:
            keys.append(seq)
            i += 3
        else:
            keys.append(data[i])
            i += 1
    return keys


def status_line(keys: TeleopKeys, link: PlcLink) -> str:
    """One line: set-point, odometry, link health."""
    st = link.status
    odo = link.odometry
    pose = (
        f"x {odo.pose.x:+7.3f} y {odo.pose.y:+7.3f} th {odo.pose.theta:+6.3f}"
        if odo
        else "no odometry yet"
    )
    health = st.health.value + (f" ({st.last_error})" if st.last_error and not st.ready else "")
    return f"cmd v {keys.v:+.2f} m/s w {keys.w:+.2f} rad/s | odom {pose} | link {health}"


def run_teleop(link: PlcLink, keys: TeleopKeys, rate_hz: float = 20.0, out=None) -> int:
    """The interactive loop on the controlling terminal; returns the exit code."""
    out = out or sys.stdout
    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    out.write(f"navexec teleop — {KEYS_HELP}\r\n")
    link.start()
    try:
        tty.setcbreak(fd)
        running = True
        period = 1.0 / rate_hz
        while running:
            ready, _, _ = select.select([fd], [], [], period)
            if ready:
                data = os.read(fd, 64).decode(errors="ignore")
                if not data:  # terminal closed
                    break
                for k in split_keys(data):
                    running = keys.press(k) and running
            link.command(keys.v, keys.w)
            out.write("\r\x1b[K" + status_line(keys, link))
            out.flush()
    finally:
        with contextlib.suppress(Exception):
            link.halt()
        link.stop()
        termios.tcsetattr(fd, termios.TCSADRAIN, old)
        out.write("\r\nstopped: zero velocity sent, ros_start cleared\r\n")
        out.flush()
    return 0


#: ``read_keys(timeout)``: the keys typed within ``timeout`` seconds ("" none), or None
#: when the input has closed.
KeyReader = Callable[[float], "str | None"]


def drive_robot(
    robot: Any,
    keys: TeleopKeys,
    read_keys: KeyReader,
    *,
    recorder: Any = None,
    rate_hz: float = 20.0,
    duration: float | None = None,
    realtime: bool = True,
    detect: bool = False,
    show: Callable[[str], None] | None = None,
) -> float:
    """Drive ``robot`` from ``keys`` until a quit key, closed input or ``duration``
    seconds of robot time; returns the time driven.

    Each cycle (``1 / rate_hz``): read keys, command the set-point, let the period
    pass (a simulated robot is stepped, paced to the wall clock when ``realtime``;
    on the real robot the key wait is the period), then ``recorder.poll`` (with the
    camera's codes when ``detect``) and ``show`` the status line. Zero velocity is
    sent and the robot stopped at the end, whatever happened.
    """
    period = 1.0 / rate_hz
    sim = isinstance(robot.clock, SimClock)
    robot.start()
    t0 = robot.clock.now()
    wall_next = time.monotonic()
    try:
        running = True
        while running:
            if duration is not None and robot.clock.now() - t0 >= duration - 1e-9:
                break
            if sim:
                wall_next += period
                wait = max(0.0, wall_next - time.monotonic()) if realtime else 0.0
            else:
                wait = period
            data = read_keys(wait)
            if data is None:  # input closed
                break
            for k in split_keys(data):
                running = keys.press(k) and running
            robot.link.command(keys.v, keys.w)
            if sim:
                robot.advance(period)
            if recorder is not None:
                recorder.poll(robot, cmd=(keys.v, keys.w), detect=detect)
            if show is not None:
                show(status_line(keys, robot.link))
    finally:
        with contextlib.suppress(Exception):
            robot.link.halt()
        robot.stop()
    return robot.clock.now() - t0


@contextlib.contextmanager
def _cbreak(fd: int) -> Iterator[None]:
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def terminal_keys(fd: int) -> KeyReader:
    """A :data:`KeyReader` on a terminal file descriptor (in cbreak mode)."""

    def read(timeout: float) -> str | None:
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return ""
        data = os.read(fd, 64).decode(errors="ignore")
        return data or None

    return read


def run_teleop_robot(robot: Any, keys: TeleopKeys, recorder: Any = None,
                     rate_hz: float = 20.0, out: Any = None) -> int:
    """:func:`drive_robot` on the controlling terminal (teleop with a whole robot,
    e.g. recording); returns the exit code."""
    out = out or sys.stdout
    fd = sys.stdin.fileno()
    out.write(f"navexec teleop — {KEYS_HELP}\r\n")

    def show(line: str) -> None:
        out.write("\r\x1b[K" + line)
        out.flush()

    try:
        with _cbreak(fd):
            drive_robot(robot, keys, terminal_keys(fd), recorder=recorder, rate_hz=rate_hz,
                        show=show)
    finally:
        out.write("\r\nstopped: zero velocity sent, ros_start cleared\r\n")
        out.flush()
    return 0
