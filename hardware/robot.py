"""One interface to the whole robot, real or simulated.

The executive talks to a :class:`Robot`: the PLC link (commands, odometry), the
newest lidar scan, the newest camera frame, a QR detector, the health of every
device, and :meth:`Robot.advance` to let time pass. :class:`HardwareRobot` is the
real machine from a robot profile (PLC over ADS, LD06 over UART, webcam);
:class:`hardware.sim.sim_robot.SimRobot` is the simulator, in lockstep with a
simulated clock. The executive cannot tell them apart.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from navexec.hardware.camera.detector import Detection, QrDetector
from navexec.hardware.camera.driver import Frame, describe_device
from navexec.hardware.plc.link import PlcLink
from navexec.nav_stack.clock import Clock
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.qr import CameraModel
from navexec.nav_stack.scan import LaserScan


@dataclass(frozen=True)
class DeviceHealth:
    """One device's health as the watchdogs see it."""

    ok: bool
    state: str
    message: str = ""
    last_data: float | None = None  # clock time of the newest data


class Robot(Protocol):
    """What the executive needs from a robot."""

    clock: Clock
    link: PlcLink
    lidar_mount: Pose2D  # base_link -> lidar_frame
    camera_model: CameraModel

    def start(self) -> None:
        """Start the devices (connect, hand-shake, open ports)."""
        ...

    def stop(self) -> None:
        """Zero velocity, release the PLC, close every device."""
        ...

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass: the simulator steps the world; the real robot
        waits on the wall clock."""
        ...

    def latest_scan(self) -> LaserScan | None:
        """The newest complete scan, in ``lidar_frame``."""
        ...

    def latest_frame(self) -> Frame | None:
        """The newest camera frame."""
        ...

    def detect_codes(self, frame: Frame) -> list[Detection]:
        """QR codes in a frame (never raises)."""
        ...

    def health(self) -> dict[str, DeviceHealth]:
        """Health of ``plc``, ``lidar`` and ``camera``."""
        ...


#: The scheduling priority (nice value) ``run --hardware`` asks for: the executive's
#: ticks and the PLC link's heartbeat must not wait behind other work on the board
#: (a log upload, a compile, a browser): at nice -10 the kernel gives the executive
#: about nine times the share of a nice-0 process on the same core.
HARDWARE_NICE = -10


def raise_priority(nice: int = HARDWARE_NICE) -> str | None:
    """Lower this process's nice value to ``nice`` (root or CAP_SYS_NICE); returns a
    warning when that is not permitted (the run goes on at the priority it has).

    Where the kernel groups processes by session (``sched_autogroup``, on by default
    in desktop and Debian kernels) a nice value only orders the threads of one
    session, and CPU time is shared between sessions as equals: a process started
    from another terminal takes half the computer whatever its nice value. So the
    session's group is given the same nice value (``/proc/self/autogroup``).
    """
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
        if current > nice:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:  # PermissionError without CAP_SYS_NICE
        return (f"could not raise the scheduling priority to nice {nice} ({exc.strerror or exc}):"
                " other work on this computer may delay commands; run as root or grant "
                "CAP_SYS_NICE")
    autogroup = Path("/proc/self/autogroup")
    try:
        if autogroup.exists():
            autogroup.write_text(f"{nice}\n")
    except OSError as exc:
        return (f"could not give this session's scheduling group nice {nice} "
                f"({exc.strerror or exc}): processes of other sessions may delay commands")
    return None


class DeviceError(ConnectionError):
    """A device did not answer when the robot started; the message names each one."""


class HardwareRobot:
    """The real robot from a profile: PLC link thread, serial lidar, camera thread.

    :meth:`start` waits up to ``start_timeout`` seconds (default: the PLC's
    ``handshake_timeout`` + 1 s) for every device to answer
    (the PLC ready after its hand-shake, a first lidar scan, a first camera frame) and
    otherwise stops them all and raises :class:`DeviceError` naming each device that
    did not answer, its address and the last error, rather than running a mission
    against nothing.
    """

    def __init__(self, profile, clock: Clock, start_timeout: float | None = None) -> None:
        from navexec.hardware.camera.driver import CameraDriver
        from navexec.hardware.lidar.assembler import mount_pose
        from navexec.hardware.lidar.serial_reader import SerialLidarReader
        from navexec.hardware.plc.factory import link_from_profile

        self.profile = profile
        self.clock = clock
        self.link = link_from_profile(profile, clock)
        self.lidar = SerialLidarReader.from_profile(profile, clock)
        self._scan_listeners: list[Callable[[LaserScan], None]] = []
        self.lidar.on_scan = self._on_scan
        self.camera = CameraDriver.from_profile(profile, clock)
        self.lidar_mount = mount_pose(profile.lidar)
        self.camera_model = CameraModel.from_profile(profile)
        self._detector = QrDetector()
        self.priority_warning: str | None = None  # set by the runner (raise_priority)
        self.start_timeout = float(profile.plc.handshake_timeout + 1.0 if start_timeout is None
                                   else start_timeout)

    def start(self) -> None:
        self.link.start()
        self.lidar.start()
        self.camera.start()
        end = self.clock.now() + self.start_timeout
        while self.clock.now() < end and self._silent():
            self.clock.sleep(0.05)
        silent = self._silent()
        if silent:
            self.stop()
            raise DeviceError("the robot's devices did not answer within "
                              f"{self.start_timeout:g} s:\n  " + "\n  ".join(silent))

    def _silent(self) -> list[str]:
        """One line for each device that has not answered yet."""
        out = []
        plc = self.profile.plc
        st = self.link.status
        if not st.ready:
            out.append(f"PLC at {plc.ip} (AMS Net ID {plc.ams_net_id}, ADS port {plc.port}): "
                       f"{st.health.value}" + (f", {st.last_error}" if st.last_error else ""))
        ls = self.lidar.status
        if ls.last_scan_stamp is None:
            out.append(f"lidar on {ls.port}: {ls.health.value}"
                       + (f", {ls.last_error}" if ls.last_error else ", no scan yet"))
        if self.camera.latest() is None:
            cs = self.camera.status
            out.append(f"{describe_device(cs.device)}: {cs.health.value}"
                       + (f", {cs.last_error}" if cs.last_error else ", no frame yet"))
        return out

    def stop(self) -> None:
        self.link.stop()
        self.lidar.stop()
        self.camera.stop()

    def advance(self, dt: float) -> None:
        self.clock.sleep(dt)

    def latest_scan(self) -> LaserScan | None:
        return self.lidar.latest_scan()

    def add_scan_listener(self, listener: Callable[[LaserScan], None]) -> None:
        """Call ``listener`` with every complete scan, from the lidar reader's thread
        (keep it short and thread-safe, e.g. ``deque.append``)."""
        self._scan_listeners.append(listener)

    def _on_scan(self, scan: LaserScan) -> None:
        for listener in self._scan_listeners:
            listener(scan)

    def latest_frame(self) -> Frame | None:
        return self.camera.latest()

    def detect_codes(self, frame: Frame) -> list[Detection]:
        return self._detector.detect(frame.image)

    def health(self) -> dict[str, DeviceHealth]:
        return device_health(self.link, self.lidar.status, self.camera)


def device_health(link: PlcLink, lidar_status, camera) -> dict[str, DeviceHealth]:
    """The three devices' health in one shape, for the watchdogs."""
    st = link.status
    odo = link.odometry
    message = st.last_error or ""
    if getattr(link, "awaiting_reset", False):
        message = ("waiting for a deliberate reset (release the button, then reset: the "
                   "reset button or navexec reset)")
    out = {
        "plc": DeviceHealth(
            ok=st.healthy and not st.command_stale,
            state=st.health.value,
            message=message,
            last_data=odo.stamp if odo else None,
        )
    }
    if lidar_status is not None:
        out["lidar"] = DeviceHealth(
            ok=lidar_status.healthy,
            state=lidar_status.health.value,
            message=lidar_status.last_error or "",
            last_data=lidar_status.last_scan_stamp,
        )
    if camera is not None:
        frame = camera.latest()
        health = camera.health
        status = getattr(camera, "status", None)  # the real driver says why it is down
        out["camera"] = DeviceHealth(
            ok=health.value == "ok",
            state=health.value,
            message=(status.last_error if status is not None else None) or "",
            last_data=frame.stamp if frame else None,
        )
    return out
