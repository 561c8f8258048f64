"""The floor camera: frames from ``cv2.VideoCapture``, with reconnection and health.

:class:`CameraDriver` owns one capture device. Each :meth:`~CameraDriver.step` does
one thing: open the device when a (re)connection attempt is due, or read one
frame. A failed open or read closes the device and schedules the next attempt with
exponential back-off (``backoff_min`` doubling up to ``backoff_max``), so a missing
camera costs one cheap attempt every few seconds, never a busy loop. The loop runs
in its own thread (:meth:`~CameraDriver.start`) or in the caller's
(:meth:`~CameraDriver.run`); all waiting goes through the :class:`Clock`.

Health (:class:`CameraHealth`): ``OFFLINE`` before :meth:`begin` / after
:meth:`stop`; ``OK`` while frames arrive; ``ABSENT`` when the device could not be
opened (or gave no frame) since the driver started; ``DISCONNECTED`` when it
delivered frames and then stopped. ``status.last_error`` names the device and why.

:class:`FrameSource` is what the executive sees: ``latest()`` and ``health``. The
driver and the camera twin (:mod:`hardware.sim.camera_twin`) both implement it.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from navexec.nav_stack.clock import Clock

log = logging.getLogger(__name__)


class CameraHealth(enum.Enum):
    """Whether frames are coming."""

    OFFLINE = "offline"  # not started, or stopped
    OK = "ok"  # frames arriving
    ABSENT = "absent"  # the device cannot be opened / never gave a frame; retrying
    DISCONNECTED = "disconnected"  # it gave frames, then stopped; reconnecting


@dataclass(frozen=True, eq=False)
class Frame:
    """One image, stamped with the clock's time when it was read."""

    stamp: float
    image: np.ndarray  # (H, W) grey or (H, W, 3) BGR, uint8
    seq: int  # 1, 2, ... per source
    source: str = ""


@runtime_checkable
class FrameSource(Protocol):
    """A camera as the executive sees it (real driver or twin)."""

    def latest(self) -> Frame | None:
        """The newest frame, or None before the first one."""
        ...

    @property
    def health(self) -> CameraHealth:
        """Whether frames are coming."""
        ...


class Capture(Protocol):
    """The part of ``cv2.VideoCapture`` the driver uses (tests pass fakes)."""

    def isOpened(self) -> bool: ...  # noqa: N802 - cv2's name

    def read(self) -> tuple[bool, Any]: ...

    def release(self) -> None: ...

    def set(self, prop: int, value: float) -> bool: ...


def describe_device(device: int | str) -> str:
    """``camera index 0`` or ``camera '/dev/video0'``, for messages."""
    return f"camera index {device}" if isinstance(device, int) else f"camera {device!r}"


def _open_cv2(device: int | str) -> Capture:
    import cv2

    return cv2.VideoCapture(device)


@dataclass(frozen=True)
class CameraStatus:
    """A snapshot of the driver's state."""

    health: CameraHealth
    device: int | str
    last_error: str | None
    frames: int
    open_attempts: int
    reconnects: int
    last_frame_stamp: float | None
    next_attempt: float | None  # clock time of the next (re)connection attempt


class CameraDriver:
    """Frames from one capture device, reconnecting with back-off when it goes.

    ``capture_factory(device)`` makes a capture (default ``cv2.VideoCapture``);
    frames whose size is not ``width`` x ``height`` count as a failure, because the
    floor geometry is only valid for the calibrated image size.
    """

    def __init__(
        self,
        device: int | str,
        clock: Clock,
        width: int = 640,
        height: int = 480,
        fps: float = 30.0,
        backoff_min: float = 0.5,
        backoff_max: float = 5.0,
        capture_factory: Callable[[int | str], Capture] | None = None,
    ) -> None:
        if isinstance(device, bool) or not isinstance(device, int | str):
            raise ValueError(f"camera device must be an index or a path, got {device!r}")
        if not (fps > 0 and backoff_min > 0 and backoff_max >= backoff_min):
            raise ValueError(
                f"need fps > 0 and 0 < backoff_min <= backoff_max, got fps={fps}, "
                f"backoff_min={backoff_min}, backoff_max={backoff_max}"
            )
        self.device = device
        self.clock = clock
        self.width = int(width)
        self.height = int(height)
        self.period = 1.0 / fps
        self.backoff_min = backoff_min
        self.backoff_max = backoff_max
        self._factory = capture_factory or _open_cv2
        self._name = describe_device(device)

        self._lock = threading.Lock()
        self._cap: Capture | None = None
        self._health = CameraHealth.OFFLINE
        self._had_frames = False
        self._last_error: str | None = None
        self._frame: Frame | None = None
        self._frames = 0
        self._attempts = 0
        self._connections = 0
        self._backoff = backoff_min
        self._next_attempt: float | None = None
        self._last_read: float = -math.inf
        self._thread: threading.Thread | None = None
        self._running = threading.Event()

    @classmethod
    def from_profile(cls, profile: Any, clock: Clock, **kwargs: Any) -> CameraDriver:
        """A driver for ``profile.camera`` (device, width, height, fps)."""
        cam = profile.camera
        return cls(
            cam["device"], clock, int(cam["width"]), int(cam["height"]), float(cam["fps"]),
            **kwargs,
        )  # fmt: skip

    # -- FrameSource -----------------------------------------------------------------
    def latest(self) -> Frame | None:
        """The newest frame (kept while disconnected; check its stamp)."""
        with self._lock:
            return self._frame

    @property
    def health(self) -> CameraHealth:
        with self._lock:
            return self._health

    @property
    def status(self) -> CameraStatus:
        with self._lock:
            return CameraStatus(
                health=self._health,
                device=self.device,
                last_error=self._last_error,
                frames=self._frames,
                open_attempts=self._attempts,
                reconnects=max(0, self._connections - 1),
                last_frame_stamp=None if self._frame is None else self._frame.stamp,
                next_attempt=self._next_attempt if self._cap is None else None,
            )

    # -- the loop ----------------------------------------------------------------------
    def begin(self) -> None:
        """Arm the driver: the next :meth:`step` tries to open the device."""
        with self._lock:
            if self._health is CameraHealth.OFFLINE:
                self._health = CameraHealth.ABSENT
                self._had_frames = False
                self._next_attempt = self.clock.now()

    def step(self) -> Frame | None:
        """Open the device if an attempt is due, else read one frame. Never raises."""
        now = self.clock.now()
        with self._lock:
            if self._health is CameraHealth.OFFLINE:
                return None
            cap = self._cap
            if cap is None:
                if self._next_attempt is not None and now < self._next_attempt:
                    return None
                self._open(now)
                return None
        # Read outside the lock: a real camera blocks here until its next frame.
        try:
            ok, image = cap.read()
        except Exception as exc:  # a driver must survive any backend error
            ok, image, why = False, None, f"read raised {type(exc).__name__}: {exc}"
        else:
            why = "read gave no frame (unplugged, or the stream ended)"
        now = self.clock.now()
        with self._lock:
            if self._cap is not cap:  # stopped meanwhile
                return None
            self._last_read = now
            if ok and isinstance(image, np.ndarray) and image.size:
                if image.shape[:2] == (self.height, self.width):
                    return self._got(now, image)
                why = (
                    f"frames are {image.shape[1]}x{image.shape[0]} px, expected "
                    f"{self.width}x{self.height} (the floor calibration is for that size)"
                )
            self._fail(now, why)
            return None

    def _open(self, now: float) -> None:
        self._attempts += 1
        cap: Capture | None = None
        try:
            cap = self._factory(self.device)
            opened = bool(cap.isOpened())
        except Exception as exc:
            opened, why = False, f"opening raised {type(exc).__name__}: {exc}"
        else:
            why = "cv2.VideoCapture could not open it (not connected, or busy)"
        if not opened:
            if cap is not None:
                self._release(cap)
            self._fail(now, why)
            return
        assert cap is not None
        try:
            import cv2

            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
            cap.set(cv2.CAP_PROP_FPS, 1.0 / self.period)
        except Exception as exc:  # a capture that ignores settings is fine
            log.debug("%s: could not set the frame size: %s", self._name, exc)
        self._cap = cap
        self._connections += 1
        self._next_attempt = None
        log.info("%s opened", self._name)

    def _got(self, now: float, image: np.ndarray) -> Frame:
        self._frames += 1
        frame = Frame(now, image, self._frames, self._name)
        self._frame = frame
        if self._health is not CameraHealth.OK:
            log.info("%s: frames arriving", self._name)
        self._health = CameraHealth.OK
        self._had_frames = True
        self._last_error = None
        self._backoff = self.backoff_min
        return frame

    def _fail(self, now: float, why: str) -> None:
        if self._cap is not None:
            self._release(self._cap)
            self._cap = None
        self._health = CameraHealth.DISCONNECTED if self._had_frames else CameraHealth.ABSENT
        wait = self._backoff
        self._next_attempt = now + wait
        self._backoff = min(self.backoff_max, self._backoff * 2.0)
        state = "lost" if self._had_frames else "not available"
        message = f"{self._name} {state}: {why}; retrying in {wait:.1f} s"
        if message != self._last_error:
            log.warning("%s", message)
        self._last_error = message

    @staticmethod
    def _release(cap: Capture) -> None:
        try:
            cap.release()
        except Exception as exc:
            log.debug("release failed: %s", exc)

    def idle_time(self) -> float:
        """How long the loop may sleep before the next :meth:`step` is useful."""
        now = self.clock.now()
        with self._lock:
            if self._health is CameraHealth.OFFLINE:
                return self.backoff_min
            if self._cap is None:
                nxt = self._next_attempt if self._next_attempt is not None else now
                return max(0.0, nxt - now)
            # Pace sources that return at once (files, fakes) at the frame rate; a
            # real camera blocks in read() and this is ~0.
            return max(0.0, self._last_read + self.period - now)

    def run(self, until: Callable[[], bool], max_sleep: float = 0.1) -> None:
        """Run the loop in this thread until ``until()`` is true.

        Sleeps (on the clock) between steps, in slices of at most ``max_sleep`` so a
        stop request is seen soon.
        """
        self.begin()
        while not until():
            self.step()
            wait = self.idle_time()
            if wait > 0.0:
                self.clock.sleep(min(wait, max_sleep))

    def start(self) -> CameraDriver:
        """Run the loop in a daemon thread; :meth:`stop` ends it."""
        if self._thread is not None:
            return self
        self._running.set()
        self._thread = threading.Thread(
            target=self.run,
            args=(lambda: not self._running.is_set(),),
            name=f"camera-{self.device}",
            daemon=True,
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop, release the device and go ``OFFLINE``."""
        self._running.clear()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5.0)
        with self._lock:
            if self._cap is not None:
                self._release(self._cap)
                self._cap = None
            self._health = CameraHealth.OFFLINE
            self._next_attempt = None
