"""The camera: driver health and reconnection, the guarded QR detector, and the camera
twin (frames, occlusion, motion blur, several codes, FrameSource)."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from navexec.hardware.camera.detector import QrDetector, detect_codes, quiet_zone_visible
from navexec.hardware.camera.driver import CameraDriver, CameraHealth, FrameSource
from navexec.hardware.sim.camera_twin import REFERENCE_FREE_WINDOW, CameraTwin
from navexec.hardware.sim.world import FloorCode
from navexec.missions import path as mission_path
from navexec.nav_stack.clock import SimClock, WallClock
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.qr import CameraModel, code_pose_in_base_link

CAM = CameraModel()
S = CAM.meters_per_pixel
DATA = Path(__file__).parent / "data" / "qr"
FRAME = np.zeros((480, 640, 3), np.uint8)

# --------------------------------------------------------------------------- fakes


class FakeCapture:
    """A capture that gives ``frames`` frames (of ``shape``), then fails."""

    def __init__(self, frames: int = 10**9, opened: bool = True, shape=(480, 640, 3)):
        self.left = frames
        self.opened = opened
        self.shape = shape
        self.released = False
        self.reads = 0

    def isOpened(self) -> bool:
        return self.opened

    def read(self):
        self.reads += 1
        if self.left <= 0:
            return False, None
        self.left -= 1
        return True, np.full(self.shape, self.reads % 256, np.uint8)

    def release(self) -> None:
        self.released = True

    def set(self, prop: int, value: float) -> bool:
        return True


class Factory:
    """Hands out the captures in ``plan`` in turn (then unopened ones); counts calls."""

    def __init__(self, *plan: FakeCapture | Exception):
        self.plan = list(plan)
        self.calls = 0

    def __call__(self, device):
        self.calls += 1
        item = self.plan.pop(0) if self.plan else FakeCapture(opened=False)
        if isinstance(item, Exception):
            raise item
        return item


class SteppingClock:
    """A clock whose sleep moves time on at once; records every sleep."""

    def __init__(self) -> None:
        self.t = 0.0
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.t += seconds


# --------------------------------------------------------------------------- driver


def test_missing_device_is_absent_with_a_message_naming_it() -> None:
    driver = CameraDriver("/dev/video99", SimClock())
    assert driver.health is CameraHealth.OFFLINE
    driver.begin()
    assert driver.step() is None
    status = driver.status
    assert status.health is CameraHealth.ABSENT
    assert "/dev/video99" in status.last_error and "retrying in" in status.last_error
    assert driver.latest() is None
    driver.stop()
    assert driver.health is CameraHealth.OFFLINE


def test_failed_opens_back_off_exponentially() -> None:
    clock = SimClock()
    factory = Factory()
    driver = CameraDriver(0, clock, backoff_min=0.5, backoff_max=4.0, capture_factory=factory)
    driver.begin()
    attempts_at = []
    for _ in range(400):  # 20 s in 50 ms steps, stepping far more often than needed
        before = factory.calls
        driver.step()
        if factory.calls > before:
            attempts_at.append(clock.now())
        clock.advance(0.05)
    gaps = np.diff(attempts_at)
    np.testing.assert_allclose(gaps[:4], [0.5, 1.0, 2.0, 4.0], atol=0.051)
    assert np.all(gaps[3:] <= 4.051) and np.all(gaps[3:] >= 3.999)
    assert driver.health is CameraHealth.ABSENT
    assert "camera index 0 not available" in driver.status.last_error


def test_run_loop_sleeps_between_attempts() -> None:
    clock = SteppingClock()
    factory = Factory()
    driver = CameraDriver(0, clock, backoff_min=0.5, backoff_max=5.0, capture_factory=factory)
    driver.run(until=lambda: clock.now() >= 30.0)
    # attempts at 0, 0.5, 1.5, 3.5, 7.5, 12.5, 17.5, 22.5, 27.5
    assert factory.calls == 9
    assert all(s > 0 for s in clock.sleeps)
    assert max(clock.sleeps) <= 0.1 + 1e-12  # short slices: stop() is seen soon
    assert sum(clock.sleeps) == pytest.approx(30.0, abs=0.11)


def test_disconnect_keeps_the_last_frame_and_reconnects() -> None:
    clock = SimClock()
    first, second = FakeCapture(frames=3), FakeCapture()
    driver = CameraDriver("/dev/video0", clock, capture_factory=Factory(first, second))
    driver.begin()
    driver.step()  # opens
    frames = []
    for _ in range(3):
        clock.advance(1 / 30)
        frames.append(driver.step())
    assert driver.health is CameraHealth.OK and [f.seq for f in frames] == [1, 2, 3]
    clock.advance(1 / 30)
    assert driver.step() is None  # unplugged
    status = driver.status
    assert status.health is CameraHealth.DISCONNECTED and first.released
    assert "'/dev/video0' lost" in status.last_error
    assert driver.latest() is frames[-1]  # kept, with its old stamp
    clock.advance(status.next_attempt - clock.now())
    driver.step()  # reopens
    clock.advance(1 / 30)
    frame = driver.step()
    assert frame is not None and frame.seq == 4
    assert driver.status.health is CameraHealth.OK and driver.status.reconnects == 1
    assert driver.status.last_error is None


def test_wrong_frame_size_is_a_failure_with_the_sizes() -> None:
    driver = CameraDriver(0, SimClock(), capture_factory=Factory(FakeCapture(shape=(240, 320))))
    driver.begin()
    driver.step()
    driver.step()
    assert driver.health is CameraHealth.ABSENT and driver.latest() is None
    assert "320x240 px, expected 640x480" in driver.status.last_error


def test_capture_exceptions_do_not_escape() -> None:
    class Exploding(FakeCapture):
        def read(self):
            raise RuntimeError("USB gone")

    clock = SimClock()
    factory = Factory(OSError("permission denied"), Exploding())
    driver = CameraDriver(0, clock, capture_factory=factory)
    driver.begin()
    driver.step()
    assert "permission denied" in driver.status.last_error
    clock.advance(10.0)
    driver.step()  # opens the exploding one
    driver.step()  # its read raises
    assert "USB gone" in driver.status.last_error
    assert driver.health is CameraHealth.ABSENT


def test_driver_thread_delivers_frames_and_stops() -> None:
    driver = CameraDriver(0, WallClock(), fps=200.0, capture_factory=Factory(FakeCapture()))
    driver.start()
    try:
        deadline = time.monotonic() + 5.0
        while driver.status.frames < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert driver.status.frames >= 3 and driver.health is CameraHealth.OK
    finally:
        driver.stop()
    assert driver.health is CameraHealth.OFFLINE
    assert not any(t.name == "camera-0" for t in threading.enumerate())


def test_driver_from_profile_and_frame_source_protocol() -> None:
    profile = load_profile(mission_path("robots", "reference.yaml"))
    driver = CameraDriver.from_profile(profile, SimClock())
    assert (driver.device, driver.width, driver.height) == (0, 640, 480)
    assert isinstance(driver, FrameSource)
    assert isinstance(CameraTwin([], CAM), FrameSource)


# --------------------------------------------------------------------------- detector


@pytest.mark.parametrize("name", ["err_1106.png", "err_402.png"])
def test_fixture_frames_do_not_raise(name: str) -> None:
    """These frames make cv2.QRCodeDetector.detectAndDecode raise cv2.error."""
    frame = cv2.imread(str(DATA / name))
    assert frame is not None and frame.shape == (480, 640, 3)
    detector = QrDetector()
    assert detector.detect(frame) == []
    assert detector.detect(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)) == []
    assert detector.stats["frames"] == 2


def test_opencv_errors_are_counted_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    detector = QrDetector()

    class Broken:
        def detectAndDecodeMulti(self, img):
            raise cv2.error("synthetic failure")

    monkeypatch.setattr(detector, "_det", Broken())
    assert detector.detect(FRAME) == []
    assert detector.stats["cv2_errors"] == 1 and "synthetic failure" in detector.last_error

    class Weird:
        def detectAndDecodeMulti(self, img):
            return True, ("x",), np.zeros((1, 3, 2)), ()  # not 4 corners

    monkeypatch.setattr(detector, "_det", Weird())
    assert detector.detect(FRAME) == []
    assert detector.stats["other_errors"] == 1


@pytest.mark.parametrize(
    "frame",
    [
        None,
        [[0, 1], [2, 3]],
        np.zeros((480, 640), np.float32),
        np.zeros((480, 640, 2), np.uint8),
        np.zeros((10, 10), np.uint8),
        np.zeros((0, 0, 3), np.uint8),
    ],
)
def test_bad_frames_give_nothing(frame: object) -> None:
    detector = QrDetector()
    assert detector.detect(frame) == []
    assert detector.stats["bad_frames"] == 1 and detector.last_error.startswith("bad frame")


def render(codes: list[FloorCode], robot: Pose2D | None = None, **kwargs) -> np.ndarray:
    twin = CameraTwin(codes, CAM, seed=kwargs.pop("seed", 5), **kwargs)
    return twin.render(robot or Pose2D())


def test_grey_bgr_and_bgra_frames_give_the_same_code() -> None:
    code = FloorCode("goal 1 0 0 base_link", Pose2D(0.02, -0.03, 0.4), 0.06)
    grey = render([code])
    bgr = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    bgra = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGRA)
    results = [detect_codes(f) for f in (grey, bgr, bgra, grey.astype(np.uint16) * 257)]
    assert all([d.text for d in r] == ["goal 1 0 0 base_link"] for r in results)
    np.testing.assert_allclose(results[0][0].corners, results[1][0].corners)


def test_several_codes_in_one_frame_are_all_reported() -> None:
    codes = [
        FloorCode("initial_pos 1 2 0.5", Pose2D(0.06, 0.10, 0.3), 0.05),
        FloorCode("goal 1 0 0 base_link", Pose2D(0.05, -0.09, -2.0), 0.05),
        FloorCode("goal -3 2.5 1.57 map", Pose2D(-0.05, 0.0, 1.2), 0.05),
    ]
    found = {d.text: d for d in QrDetector().detect(render(codes))}
    assert set(found) == {c.text for c in codes}
    for c in codes:
        pose = found[c.text].read(CAM).code_in_base
        assert math.hypot(pose.x - c.pose.x, pose.y - c.pose.y) < 0.002
        assert abs(angle_diff(pose.theta, c.pose.theta)) < math.radians(1.5)


def test_detected_corners_match_the_twins_true_corners() -> None:
    code = FloorCode("initial_pos 0 0 0", Pose2D(1.0, 2.0, 0.7), 0.06)
    robot = code.pose.compose(Pose2D(0.01, 0.04, -2.2).inverse())
    twin = CameraTwin([code], CAM, seed=2)
    (d,) = QrDetector().detect(twin.render(robot))
    truth = twin.code_corners(code, robot)
    assert d.refined and d.mirrored is False and d.visible == 1.0
    assert np.max(np.hypot(*(d.corners - truth).T)) < 0.6
    pose = code_pose_in_base_link(truth, CAM)
    assert pose.as_array() == pytest.approx([0.01, 0.04, -2.2])


def test_mirrored_frame_is_flagged() -> None:
    code = FloorCode("initial_pos 1 0 0", Pose2D(0.02, 0.01, 0.9), 0.06)
    frame = np.ascontiguousarray(render([code])[:, ::-1])
    (d,) = QrDetector().detect(frame)
    assert d.mirrored is True
    reading = d.read(CAM)
    assert not reading.ok and "mirrored" in reading.flags and reading.robot_in_map is None


def test_partly_hidden_code_never_gives_a_wrong_pose() -> None:
    """Slide a code from the free window under the right wheel: each frame either has
    no code, or a flagged one without a robot pose, or an accurate pose."""
    code = FloorCode("initial_pos 0 0 0", Pose2D(), 0.06)
    detector = QrDetector()
    outcomes = []
    for u in range(380, 560, 6):
        code_in_base = Pose2D(0.0, (320 - u) * S, 0.2)
        robot = code.pose.compose(code_in_base.inverse())
        found = detector.detect(render([code], robot, seed=u))
        if not found:
            outcomes.append("none")
            continue
        reading = found[0].read(CAM)
        if reading.ok:
            est = reading.robot_in_map
            assert math.hypot(est.x - robot.x, est.y - robot.y) < 0.005, f"u={u}"
            assert abs(angle_diff(est.theta, robot.theta)) < math.radians(1.5), f"u={u}"
            outcomes.append("ok")
        else:
            assert "partly_hidden" in reading.flags, reading.error
            outcomes.append("hidden")
    assert outcomes[0] == "ok" and outcomes[-1] == "none"
    assert "hidden" in outcomes


def test_quiet_zone_visibility_drops_at_the_image_edge() -> None:
    code = FloorCode("goal 1 0 0 map", Pose2D(), 0.06)
    twin = CameraTwin([code], CAM, occluders=None, seed=1)
    # the symbol's left edge 1.5 px inside the image, its quiet zone cut by the edge
    robot = Pose2D(0.0, -(320 - 38.5) * S, 0.0)
    img = twin.render(robot)
    corners = twin.code_corners(code, robot)
    assert corners[:, 0].min() == pytest.approx(1.5, abs=0.2)
    assert quiet_zone_visible(img, corners, 25) < 0.95
    centred = twin.render(Pose2D())
    assert quiet_zone_visible(centred, twin.code_corners(code, Pose2D()), 25) == 1.0


def test_strong_motion_blur_fails_gracefully_and_slow_motion_still_reads() -> None:
    code = FloorCode("initial_pos 0 0 0", Pose2D(), 0.06)
    robot = Pose2D(-0.01, 0.02, 0.4)
    twin = CameraTwin([code], CAM, seed=9)
    sharp = twin.render(robot)
    blurred = twin.render(robot, velocity=(0.3, 0.5), exposure=1 / 10)
    # blur spreads the black modules: far fewer pixels in the window stay near the ink
    window = (slice(110, 400), slice(150, 490))
    assert (blurred[window] < 60).sum() < 0.2 * (sharp[window] < 60).sum()
    detector = QrDetector()
    assert detector.detect(blurred) == []
    (slow,) = detector.detect(twin.render(robot, velocity=(0.02, 0.0), exposure=1 / 60))
    est = slow.read(CAM).robot_in_map
    assert math.hypot(est.x - robot.x, est.y - robot.y) < 0.005


def test_motion_blur_smears_along_the_image_direction_of_motion() -> None:
    code = FloorCode("goal 1 0 0 map", Pose2D(), 0.06)
    twin = CameraTwin([code], CAM, seed=1, noise_std=0.0, optics_sigma=0.0, occluders=None)
    sharp = twin.render(Pose2D())
    forward = twin.render(Pose2D(), velocity=(0.2, 0.0), exposure=0.05)  # 12 px smear

    def profile_spread(img: np.ndarray, axis: int) -> float:
        """Mean absolute change between neighbours along ``axis`` inside the code."""
        roi = img[215:300, 280:360].astype(float)
        return float(np.abs(np.diff(roi, axis=axis)).mean())

    # Driving forward moves the floor down the image (v grows): rows get smeared,
    # columns keep most of their detail.
    assert profile_spread(forward, 0) < 0.5 * profile_spread(sharp, 0)
    assert profile_spread(forward, 1) > 0.6 * profile_spread(sharp, 1)


# --------------------------------------------------------------------------- twin


def test_bare_floor_frames_are_those_of_blurring_every_time() -> None:
    """The twin keeps the blurred floor for frames with no code in view; frames with
    and without the kept floor are the same pixels, before and after a code."""
    code = FloorCode("goal 1 0 0 map", Pose2D(0.01, 0.0, 0.3), 0.06)
    poses = [Pose2D(2.0, 0.0, 0.0), Pose2D(3.0, 1.0, 0.2), Pose2D(), Pose2D(2.5, 0.0, 1.0)]
    kept, fresh = CameraTwin([code], CAM, seed=4), CameraTwin([code], CAM, seed=4)
    for pose in poses:
        fresh._bare = None
        assert np.array_equal(kept.render(pose), fresh.render(pose))
    assert kept._bare is not None


def test_twin_is_seeded() -> None:
    code = FloorCode("goal 1 0 0 map", Pose2D(0.01, 0.0, 0.3), 0.06)
    a = CameraTwin([code], CAM, seed=4)
    b = CameraTwin([code], CAM, seed=4)
    c = CameraTwin([code], CAM, seed=5)
    ra, rb, rc = (t.render(Pose2D()) for t in (a, b, c))
    assert np.array_equal(ra, rb) and not np.array_equal(ra, rc)
    assert ra.shape == (480, 640) and ra.dtype == np.uint8
    assert CameraTwin([code], CAM, color=True).render(Pose2D()).shape == (480, 640, 3)


def test_reference_occluders_leave_the_free_window() -> None:
    img = CameraTwin([], CAM, seed=0, noise_std=0.0).render(Pose2D())
    u0, v0, u1, v1 = REFERENCE_FREE_WINDOW
    window = img[v0 + 3 : v1 - 3, u0 + 3 : u1 - 3]
    outside = np.concatenate([img[: v0 - 3].ravel(), img[v1 + 3 :].ravel(),
                              img[:, : u0 - 3].ravel(), img[:, u1 + 3 :].ravel()])  # fmt: skip
    assert window.min() > 70 and np.percentile(outside, 95) < 100


def test_code_outside_the_view_is_not_drawn() -> None:
    code = FloorCode("goal 1 0 0 map", Pose2D(5.0, 5.0, 0.0), 0.06)
    twin = CameraTwin([code], CAM, seed=1)
    assert twin.codes_in_view(Pose2D()) == []
    assert np.array_equal(twin.render(Pose2D()), CameraTwin([], CAM, seed=1).render(Pose2D()))


def test_twin_as_frame_source() -> None:
    clock = SimClock()
    pose = {"robot": Pose2D()}
    code = FloorCode("initial_pos 0 0 0", Pose2D(0.01, 0.0, 0.0), 0.06)
    twin = CameraTwin([code], CAM, seed=1, pose_source=lambda: pose["robot"], clock=clock)
    assert twin.health is CameraHealth.OK
    first = twin.latest()
    assert first is not None and first.seq == 1 and first.stamp == 0.0
    clock.advance(0.01)
    assert twin.latest() is first  # same camera period
    clock.advance(1 / 30)
    second = twin.latest()
    assert second.seq == 2 and second.stamp == pytest.approx(1 / 30)
    twin.fail("cable pulled")
    clock.advance(1.0)
    assert twin.health is CameraHealth.DISCONNECTED and twin.latest() is second
    twin.restore()
    assert twin.latest().seq == 3
    assert CameraTwin([code], CAM).health is CameraHealth.OFFLINE


def test_a_twin_frame_is_painted_when_read_and_reading_order_changes_no_frame() -> None:
    """Frames are fixed when taken: painting them later, out of order, on another
    thread or never changes none of the others' pixels."""
    code = FloorCode("initial_pos 0 0 0", Pose2D(0.02, 0.01, 0.3), 0.06)

    def frames(read_now: bool):
        clock, pose = SimClock(), {"robot": Pose2D()}
        twin = CameraTwin([code], CAM, seed=4, pose_source=lambda: pose["robot"],
                          clock=clock, velocity_source=lambda: (0.2, 0.1))
        out = []
        for k in range(6):
            pose["robot"] = Pose2D(0.01 * k, 0.0, 0.02 * k)
            frame = twin.latest()
            if read_now:
                frame.image  # noqa: B018 - painted at once, on this thread
            out.append(frame)
            clock.advance(1 / twin.fps)
        return out

    eager, lazy = frames(True), frames(False)
    assert all(f._image is None for f in lazy)  # nothing painted before it is read
    painted = {}
    worker = threading.Thread(target=lambda: painted.update({4: lazy[4].image}))
    worker.start()
    worker.join()
    for k in (5, 1, 3):  # out of order; 0 and 2 are never painted
        painted[k] = lazy[k].image
    assert lazy[0]._image is None and lazy[2]._image is None
    for k, image in painted.items():
        assert np.array_equal(image, eager[k].image), k
    assert lazy[1].image is painted[1]  # painted once
