"""LaserScan, the scan assembler, the body filters, the pipeline, the serial reader over
a pseudo-terminal, and ``navexec lidar scan``."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import threading
import tty
from pathlib import Path

import cv2
import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

import navexec.executive.cli as cli
from navexec import missions
from navexec.hardware.lidar import serial_reader
from navexec.hardware.lidar.assembler import (
    REFERENCE_MOUNT,
    Ld06Pipeline,
    ScanAssembler,
    blind_sector_mask,
    footprint_mask,
    mount_pose,
    self_filter,
    to_base_link,
)
from navexec.hardware.lidar.ld06 import Ld06Parser, encode_packet, encode_revolution
from navexec.hardware.lidar.serial_reader import LidarHealth, SerialLidarReader
from navexec.nav_stack.clock import SimClock, WallClock
from navexec.nav_stack.config import load_profile, parse_profile
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.scan import LaserScan

PROFILE = load_profile(missions.path("robots", "reference.yaml"))
FOOTPRINT = PROFILE.footprint
N = 456  # points per turn at 10 Hz and 4500 samples/s
WAIT = 10.0  # generous wall-time bound for thread hand-offs (never asserted on)


@pytest.fixture(autouse=True)
def only_lidar_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.lidar_cmd",))


def parse(data: bytes) -> list:
    return Ld06Parser().feed(data)


def raw_angles(n: int, start_deg: float = 0.0) -> np.ndarray:
    return np.mod(start_deg + 360.0 * np.arange(n) / n, 360.0)


# --------------------------------------------------------------------------- LaserScan


def test_scan_sorts_rays_together_and_copies() -> None:
    angles = np.array([0.5, -1.0, 2.0])
    ranges = np.array([1.0, 2.0, 3.0])
    scan = LaserScan(1.0, angles, ranges, np.array([10.0, 20.0, 30.0]))
    assert scan.angles.tolist() == [-1.0, 0.5, 2.0]
    assert scan.ranges.tolist() == [2.0, 1.0, 3.0]
    assert scan.intensities.tolist() == [20.0, 10.0, 30.0]
    ranges[0] = 99.0  # the caller's array is not the scan's
    assert 99.0 not in scan.ranges
    with pytest.raises(ValueError):
        scan.ranges[0] = 5.0  # read-only


def test_scan_rejects_inconsistent_arrays() -> None:
    with pytest.raises(ValueError, match="length"):
        LaserScan(0.0, [0.0, 1.0], [1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        LaserScan(0.0, [0.0, float("nan")], [1.0, 1.0], None)
    with pytest.raises(ValueError, match="range_min"):
        LaserScan(0.0, [0.0], [1.0], None, range_min=5.0, range_max=1.0)


def test_scan_valid_and_points() -> None:
    scan = LaserScan(0.0, [-math.pi / 2, 0.0, 1.0, 2.0, 3.0], [2.0, np.nan, 0.01, 13.0, 1.0], None)
    assert scan.valid.tolist() == [True, False, False, False, True]
    assert scan.n_valid == 2
    pts = scan.points()
    assert pts == pytest.approx(np.array([[0.0, -2.0], [math.cos(3.0), math.sin(3.0)]]))
    s = scan.summary()
    assert (s["points"], s["valid"], s["min_range"], s["max_range"]) == (5, 2, 1.0, 2.0)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.floats(-10, 10),
    st.lists(st.floats(-math.pi, 3.14159), min_size=1, max_size=30),
)
def test_transformed_scan_is_the_same_point_cloud(x, y, th, angles) -> None:
    rng = np.random.default_rng(len(angles))
    ranges = rng.uniform(0.0, 13.0, len(angles))
    scan = LaserScan(0.0, angles, ranges, None)
    pose = Pose2D(x, y, th)
    moved = scan.transformed(pose, "odom")
    assert moved.frame_id == "odom" and len(moved) == len(scan)
    assert np.all((moved.angles >= -math.pi) & (moved.angles < math.pi))
    assert np.all(np.diff(moved.angles) >= 0)
    a, b = moved.points(), scan.points_in(pose)
    # the same set of points (the order may change with the re-sorted angles)
    assert a.shape == b.shape
    gap = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    assert gap.min(axis=1).max(initial=0.0) < 1e-9 and gap.min(axis=0).max(initial=0.0) < 1e-9


def test_masked_sets_nan_where_not_kept() -> None:
    scan = LaserScan(0.0, [0.0, 1.0, 2.0], [1.0, 2.0, 3.0], None)
    m = scan.masked([True, False, True])
    assert np.isnan(m.ranges[1]) and m.ranges[[0, 2]].tolist() == [1.0, 3.0]
    with pytest.raises(ValueError):
        scan.masked([True])


# --------------------------------------------------------------------------- frames


def test_mount_from_profile_is_a_half_turn() -> None:
    mount = mount_pose(PROFILE.lidar)
    assert (mount.x, mount.y) == pytest.approx((0.0958, 0.0))
    assert abs(wrap_angle(mount.theta - math.pi)) < 1e-12


def test_raw_zero_is_behind_and_raw_90_is_to_the_right() -> None:
    """A return 1 m away at raw 0 deg is 1 m behind the lidar; at raw 90 deg (clockwise
    on the upside-down sensor = counter-clockwise from above, starting at the back) it
    is on the robot's right."""
    d = np.zeros(N)
    d[0] = 1000.0  # raw 0
    d[N // 4] = 1000.0  # raw 90
    pipe = Ld06Pipeline()
    scans = pipe.feed(encode_revolution(d) + encode_revolution(d, timestamp_ms=100))
    assert len(scans) == 1
    pts = to_base_link(scans[0], mount_pose(PROFILE.lidar))
    assert len(pts) == 2
    order = np.argsort(pts[:, 0])
    assert pts[order] == pytest.approx(np.array([[0.0958 - 1.0, 0.0], [0.0958, -1.0]]), abs=1e-6)
    # in lidar_frame the angle is radians(raw)
    lidar_pts = scans[0].points()
    assert sorted(np.arctan2(lidar_pts[:, 1], lidar_pts[:, 0]).round(6)) == [0.0, 1.570796]


# --------------------------------------------------------------------------- assembler


def synthetic_distances(seed: int, n: int = N) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.integers(20, 12001, n).astype(float)
    d[rng.random(n) < 0.1] = 0.0  # no return
    d[rng.random(n) < 0.03] = 15000.0  # beyond range_max
    d[rng.random(n) < 0.03] = 5.0  # below range_min
    return d


def expected_ranges(d: np.ndarray) -> np.ndarray:
    r = d / 1000.0
    r[(d == 0) | (r < 0.02) | (r > 12.0)] = np.nan
    return r


def test_synthetic_revolution_gives_the_right_scan() -> None:
    d = synthetic_distances(1)
    inten = np.arange(N) % 256
    stream = b"".join(encode_revolution(d, inten, 3600, timestamp_ms=100 * k) for k in range(3))
    asm = ScanAssembler()
    scans = asm.add(parse(stream))
    assert len(scans) == 2  # the third turn is still open
    want_angles = wrap_angle(np.radians(raw_angles(N)))
    order = np.argsort(want_angles)
    for scan in scans:
        assert scan.frame_id == "lidar_frame" and len(scan) == N
        assert scan.angles == pytest.approx(want_angles[order], abs=1e-4)  # 0.01 deg steps
        np.testing.assert_array_equal(scan.ranges, expected_ranges(d)[order])
        np.testing.assert_array_equal(scan.intensities, inten[order])
        assert np.all((scan.angles >= -math.pi) & (scan.angles < math.pi))


def test_packet_crossing_zero_is_split_per_point() -> None:
    n = 480  # 0.75 deg steps: a turn started at 357 deg has a point at exactly 0
    d = np.arange(n) + 100.0
    stream = b"".join(
        encode_revolution(d, None, 3600, timestamp_ms=100 * k, start_deg=357.0) for k in range(4)
    )
    asm = ScanAssembler()
    scans = asm.add(parse(stream))
    assert asm.partial_dropped == 1  # the 357..359.25 deg start of the stream
    assert len(scans) == 3
    for scan in scans:
        assert len(scan) == n
        assert len(np.unique(scan.angles)) == n
        assert np.count_nonzero(scan.angles == 0.0) == 1  # the point at raw 0 ...
        # ... opens the turn: it carries point j = 4 of the generated sequence
        assert scan.ranges[scan.angles == 0.0] == pytest.approx([(100 + 4) / 1000.0])
        assert scan.ranges[np.argmin(np.abs(scan.angles - np.radians(-3.0)))] == 0.1


def test_first_turn_is_kept_only_if_it_starts_near_zero() -> None:
    d = np.full(N, 2000.0)
    near = ScanAssembler()
    assert len(near.add(parse(encode_revolution(d, start_deg=0.5) * 2))) == 1
    assert near.partial_dropped == 0
    far = ScanAssembler()
    assert far.add(parse(encode_revolution(d, start_deg=90.0) * 2)) != []
    assert far.partial_dropped == 1
    assert len(far.add(parse(encode_revolution(d, start_deg=90.0)))) == 1


def test_sensor_timestamps_unwrap_across_30000_ms() -> None:
    d = np.full(N, 3000.0)
    asm = ScanAssembler()
    stamps = []
    for k in range(8):  # 10 Hz, starting 0.35 s before the counter wraps
        stamps += [
            s.stamp for s in asm.add(parse(encode_revolution(d, None, 3600, 29650 + 100 * k)))
        ]
    assert len(stamps) == 7
    assert np.diff(stamps) == pytest.approx(0.1, abs=0.002)


def test_given_stamp_is_the_time_the_turn_completed() -> None:
    d = np.full(N, 3000.0)
    asm = ScanAssembler()
    out = {}
    for k in range(4):
        for s in asm.add(parse(encode_revolution(d, timestamp_ms=100 * k)), stamp=50.0 + k):
            out[k] = s.stamp
    assert out == {1: 51.0, 2: 52.0, 3: 53.0}  # turn k closes with turn k+1's first packet


def test_a_stream_that_never_wraps_is_bounded() -> None:
    stuck = encode_packet(3600, 10.0, 10.0, [500] * 12, [1] * 12, 0)  # the motor stopped
    asm = ScanAssembler(max_points=1000)
    for _ in range(20):
        assert asm.add(parse(stuck * 10)) == []
    assert asm.overflows >= 1 and asm._count <= 1000 + 120


# --------------------------------------------------------------------------- filters


def cv2_signed_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    contour = poly.astype(np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(contour, (float(x), float(y)), True) for x, y in points])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.02, 0.1]))
def test_footprint_mask_agrees_with_opencv(seed: int, margin: float) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform([-1.0, -0.6], [0.4, 0.6], (300, 2))
    dist = cv2_signed_distance(pts, FOOTPRINT)  # > 0 inside, < 0 outside
    clear = np.abs(dist + margin) > 1e-4  # leave out points on the decision boundary
    expected = dist > -margin
    got = footprint_mask(pts, FOOTPRINT, margin)
    np.testing.assert_array_equal(got[clear], expected[clear])
    np.testing.assert_array_equal(self_filter(pts, FOOTPRINT, margin), ~got)


def test_self_filter_on_the_reference_footprint() -> None:
    pts = np.array(
        [
            [-0.3, 0.0],  # middle of the body
            [0.1835 + 0.03, 0.0],  # 3 cm in front of the bumper
            [0.1835 + 0.01, 0.0],  # 1 cm in front: within the margin
            [0.16, 0.25],  # in the notch beside the bumper, 3.7 cm from the body
            [0.13, 0.25],  # in the notch, 7 mm from the body
            [-0.70, 0.30],  # in the rear notch of the concave outline
            [np.nan, np.nan],  # no return
        ]
    )
    keep_with_margin = [False, True, False, True, False, True, True]
    keep_without = [False, True, True, True, True, True, True]
    assert self_filter(pts, FOOTPRINT, 0.02).tolist() == keep_with_margin
    assert self_filter(pts, FOOTPRINT, 0.0).tolist() == keep_without
    with pytest.raises(ValueError):
        self_filter(pts, FOOTPRINT, -0.1)
    with pytest.raises(ValueError):
        self_filter(pts, FOOTPRINT[:2], 0.0)
    # depth: a return just inside the bumper (an obstacle touching it, read 3 cm short)
    # is kept; the middle of the body and a return 8 cm inside are not
    inner = np.array([[0.1835 - 0.03, 0.0], [0.1835 - 0.08, 0.0], [-0.3, 0.0], [0.25, 0.0]])
    assert self_filter(inner, FOOTPRINT, 0.0, depth=0.06).tolist() == [True, False, False, True]
    assert self_filter(inner, FOOTPRINT, 0.0).tolist() == [False, False, False, True]


def test_blind_sectors_including_across_pi() -> None:
    a = np.array([-0.6, -0.5, 0.0, 0.5, 0.6, 2.9, 3.1, -3.1, -math.pi, -2.9])
    front = [False, True, True, True, False, False, False, False, False, False]
    behind = [False, False, False, False, False, False, True, True, True, False]
    assert blind_sector_mask(a, [[-0.5, 0.5]]).tolist() == front
    assert blind_sector_mask(a, [[3.0, -3.0]]).tolist() == behind
    both = blind_sector_mask(a, [[-0.5, 0.5], [3.0, -3.0]])
    assert np.count_nonzero(both) == 6
    assert blind_sector_mask(a, [[-4.0, 4.0]]).all()  # more than a turn hides everything
    assert not blind_sector_mask(a, []).any()
    # a sector given past +pi is the same sector
    assert blind_sector_mask(a, [[3.0, 3.0 + 2 * math.pi - 6.0]]).tolist() == (
        blind_sector_mask(a, [[3.0, -3.0]]).tolist()
    )
    with pytest.raises(ValueError):
        blind_sector_mask(a, [[0.0, 1.0, 2.0]])


def test_pipeline_from_profile_filters_body_and_blind_sectors() -> None:
    profile = parse_profile({"lidar": {"blind_sectors": [[1.4, 1.7]]}})
    d = np.full(N, 500.0)  # everything 0.5 m from the lidar
    stream = encode_revolution(d) + encode_revolution(d, timestamp_ms=100)
    filtered = Ld06Pipeline.from_profile(profile).feed(stream)[0]
    raw_pipe = Ld06Pipeline.from_profile(profile, filters=False)
    raw = raw_pipe.feed(stream)[0]
    assert raw.n_valid == N

    blind = blind_sector_mask(raw.angles, [[1.4, 1.7]])
    pts = REFERENCE_MOUNT.transform_points(
        np.stack([0.5 * np.cos(raw.angles), 0.5 * np.sin(raw.angles)], axis=1)
    )
    # the profile's filter: inside the outline, but not the band 6 cm inside its edge
    body = ~self_filter(pts, FOOTPRINT, 0.0, depth=0.06)
    assert body.sum() < footprint_mask(pts, FOOTPRINT, 0.0).sum()  # the band is kept
    np.testing.assert_array_equal(filtered.valid, ~blind & ~body)
    assert blind.any() and body.any() and (~blind & ~body).any()
    # raw 0 (0.5 m behind the lidar, inside the body) is gone; raw 180 (in front) stays
    assert np.isnan(filtered.ranges[filtered.angles == 0.0]).all()
    assert filtered.ranges[np.argmin(np.abs(filtered.angles + math.pi))] == 0.5


def test_pipeline_counts() -> None:
    profile = parse_profile({"lidar": {"blind_sectors": [[1.4, 1.7]]}})
    pipe = Ld06Pipeline.from_profile(profile)
    d = np.full(N, 500.0)
    pipe.feed(b"junk" + encode_revolution(d) + encode_revolution(d, timestamp_ms=100), 7.0)
    s = pipe.stats
    assert (s.packets, s.scans, s.bytes_skipped, s.last_scan_stamp) == (2 * N // 12, 1, 4, 7.0)
    assert s.blind_filtered > 0 and s.self_filtered > 0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_chunks_fed_at_once_give_what_feeding_them_in_turn_gives(seed: int) -> None:
    """feed_chunks (the simulator's one pass per control period) gives the scans, the
    stamps and the counters that feeding the same arrivals one by one gives, with
    packets split across arrivals, junk and corrupt bytes between them."""
    rng = np.random.default_rng(seed)
    data = bytearray()
    for k in range(5):
        data += encode_revolution(rng.uniform(100.0, 8000.0, N), None, 3600, 100 * k)
        if rng.random() < 0.5:
            data += bytes(rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8))
    for _ in range(3):  # corrupt a few bytes
        data[int(rng.integers(len(data)))] ^= 0xFF
    cuts = np.sort(rng.choice(np.arange(1, len(data)), size=40, replace=False))
    pieces = np.split(np.frombuffer(bytes(data), np.uint8), cuts)
    chunks = [(p.tobytes(), 10.0 + 0.01 * i) for i, p in enumerate(pieces)]
    one, batch = Ld06Pipeline(), Ld06Pipeline()
    expected = [s for c, t in chunks for s in one.feed(c, t)]
    got = batch.feed_chunks(chunks[:17]) + batch.feed_chunks(chunks[17:])
    assert len(got) == len(expected) >= 2
    for a, b in zip(got, expected, strict=True):
        assert a.stamp == b.stamp
        np.testing.assert_array_equal(a.ranges, b.ranges)
        np.testing.assert_array_equal(a.angles, b.angles)
    assert batch.stats == one.stats


# --------------------------------------------------------------------------- serial reader


class Pty:
    """A pseudo-terminal whose master end plays the sensor."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        os.set_blocking(self.master, False)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.distances = synthetic_distances(3)

    def stream(self) -> Pty:
        """Write 10 Hz turns in a thread until :meth:`close`."""

        def run() -> None:
            k = 0
            while not self._stop.is_set():
                data = encode_revolution(self.distances, None, 3600, timestamp_ms=100 * k)
                k += 1
                view = memoryview(data)
                while view and not self._stop.is_set():
                    try:
                        view = view[os.write(self.master, view) :]
                    except BlockingIOError:
                        self._stop.wait(0.005)  # the reader is behind; let it drain
                    except OSError:
                        return
                self._stop.wait(0.02)

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(WAIT)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def ptys():
    made: list[Pty] = []

    def make() -> Pty:
        p = Pty()
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()


def reader_for(port: str, **kw) -> SerialLidarReader:
    kw.setdefault("retry_min", 0.02)
    kw.setdefault("retry_max", 0.1)
    kw.setdefault("read_timeout", 0.05)
    return SerialLidarReader(port, WallClock(), **kw)


def test_open_serial_is_230400_8n1_with_a_blocking_timeout(monkeypatch) -> None:
    seen = {}
    monkeypatch.setattr(serial_reader.serial, "Serial", lambda **kw: seen.update(kw) or object())
    serial_reader.open_serial("/dev/ttyAMA0", timeout=0.1)
    assert seen["port"] == "/dev/ttyAMA0" and seen["baudrate"] == 230400
    assert (seen["bytesize"], seen["parity"], seen["stopbits"]) == (8, "N", 1)
    assert seen["timeout"] == 0.1  # reads block (no busy loop) but never forever


def test_reader_gets_scans_from_a_pty(ptys) -> None:
    pty = ptys().stream()
    reader = reader_for(pty.path).start()
    try:
        scan = reader.wait_scan(0, timeout=WAIT)
        assert scan is not None
        assert len(scan) == N
        order = np.argsort(wrap_angle(np.radians(raw_angles(N))))
        np.testing.assert_array_equal(scan.ranges, expected_ranges(pty.distances)[order])
        st_ = reader.status
        assert st_.health is LidarHealth.STREAMING and st_.healthy
        assert st_.connected and st_.bad_crc == 0 and st_.packets >= N // 12
        assert reader.latest_scan() is scan or reader.latest_scan().stamp >= scan.stamp
    finally:
        reader.stop()
    assert reader.status.health is LidarHealth.STOPPED and not reader.status.connected


def test_reader_from_profile_uses_its_port_and_filters(ptys) -> None:
    pty = ptys().stream()
    profile = parse_profile({"lidar": {"port": pty.path, "blind_sectors": [[-0.5, 0.5]]}})
    reader = SerialLidarReader.from_profile(profile, WallClock(), read_timeout=0.05)
    assert reader.port == pty.path and reader.baudrate == 230400
    with reader:
        scan = reader.wait_scan(0, timeout=WAIT)
    assert scan is not None
    hidden = np.abs(scan.angles) <= 0.5
    assert hidden.any() and not scan.valid[hidden].any()
    assert scan.valid[~hidden].any()
    assert reader.status.health is LidarHealth.STOPPED


def test_reader_survives_unplug_and_recovers_through_a_symlink(ptys, tmp_path: Path) -> None:
    link = tmp_path / "ttyLD06"
    reader = reader_for(str(link)).start()
    try:
        st_ = reader.wait_status(lambda s: s.health is LidarHealth.DISCONNECTED, WAIT)
        assert st_ is not None and "No such file" in st_.last_error
        assert str(link) in st_.last_error

        first = ptys().stream()
        os.symlink(first.path, link)  # the cable is plugged in
        assert reader.wait_scan(0, WAIT) is not None
        assert reader.status.health is LidarHealth.STREAMING
        assert reader.status.reconnects == 1

        first.close()  # unplugged
        st_ = reader.wait_status(lambda s: s.health is LidarHealth.DISCONNECTED, WAIT)
        assert st_ is not None and st_.last_error
        assert reader._thread is not None and reader._thread.is_alive()  # no exception

        second = ptys().stream()
        os.unlink(link)
        os.symlink(second.path, link)  # plugged in again (a new device node)
        seen = reader.status.scans
        assert reader.wait_scan(seen, WAIT) is not None
        st_ = reader.status
        assert st_.health is LidarHealth.STREAMING and st_.reconnects == 2
        kinds = [e.kind for e in reader.events()]
        assert "disconnected" in kinds and kinds.count("recovered") == 2
    finally:
        reader.stop()


def test_reader_reports_a_silent_port_as_stale(ptys) -> None:
    pty = ptys()  # open but nothing written
    reader = reader_for(pty.path, stale_after=0.2).start()
    try:
        st_ = reader.wait_status(lambda s: s.health is LidarHealth.STALE, WAIT)
        assert st_ is not None and "no valid LD06 packet" in st_.last_error
        assert st_.connected and st_.scans == 0
        pty.stream()  # the sensor starts
        assert reader.wait_scan(0, WAIT) is not None
        assert reader.status.health is LidarHealth.STREAMING
    finally:
        reader.stop()


def test_reader_stamps_scans_with_its_clock(ptys) -> None:
    pty = ptys().stream()
    clock = SimClock(123.0)  # time stands still: every chunk arrives at 123 s
    got: list[LaserScan] = []
    reader = SerialLidarReader(pty.path, clock, read_timeout=0.05, on_scan=got.append).start()
    try:
        assert reader.wait_scan(0, WAIT) is not None
    finally:
        reader.stop()
    assert got and all(s.stamp == 123.0 for s in got)


def test_reader_with_a_failing_port_object_recovers() -> None:
    """A port whose read raises mid-stream (USB adapter pulled) is closed and reopened."""
    opened: list[FakePort] = []
    data = encode_revolution(np.full(N, 900.0)) * 3

    class FakePort:
        def __init__(self, fail: bool) -> None:
            self.fail, self.sent, self.closed = fail, False, False

        @property
        def in_waiting(self) -> int:
            return 0

        def read(self, size: int = 1) -> bytes:
            if self.sent:
                if self.fail:
                    raise serial.SerialException("device disconnected")
                threading.Event().wait(0.01)  # a quiet line: the read times out
                return b""
            self.sent = True
            return data

        def close(self) -> None:
            self.closed = True

    def factory(port: str) -> FakePort:
        opened.append(FakePort(fail=len(opened) == 0))
        return opened[-1]

    reader = SerialLidarReader("fake", WallClock(), serial_factory=factory, retry_min=0.01)
    reader.start()
    try:
        st_ = reader.wait_status(lambda s: s.reconnects >= 1 and s.scans >= 4, WAIT)
        assert st_ is not None, reader.status
        assert opened[0].closed and "device disconnected" in st_.last_error
    finally:
        reader.stop()


# --------------------------------------------------------------------------- CLI scan


def test_cli_scan_over_a_pty(ptys, capsys) -> None:
    pty = ptys().stream()
    rc = cli.main(["lidar", "scan", "--port", pty.path, "--count", "3", "--json", "--raw"])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0 and len(lines) == 3
    objs = [json.loads(line) for line in lines]
    valid = int(np.count_nonzero(np.isfinite(expected_ranges(pty.distances))))
    for i, obj in enumerate(objs, start=1):
        assert obj["scan"] == i and obj["points"] == N and obj["valid"] == valid
        assert 0.02 <= obj["min_range"] <= obj["max_range"] <= 12.0
    assert objs[0]["rate_hz"] is None and objs[2]["rate_hz"] > 0


def test_cli_scan_text_lines_and_filters(ptys, capsys) -> None:
    pty = ptys().stream()
    assert cli.main(["lidar", "scan", "--port", pty.path, "--count", "1"]) == 0
    line = capsys.readouterr().out.strip()
    m = re.fullmatch(
        r"scan +1  t +[\d.]+ s  points +(\d+)  valid +(\d+)  min +([\d.]+) m  "
        r"max +([\d.]+) m  rate +- +Hz",
        line,
    )
    assert m, line
    # the profile's self filter applies: returns on the body are not counted as valid
    r = expected_ranges(pty.distances)
    a = wrap_angle(np.radians(raw_angles(N)))
    pts = REFERENCE_MOUNT.transform_points(np.stack([r * np.cos(a), r * np.sin(a)], axis=1))
    body = ~self_filter(pts, FOOTPRINT, PROFILE.lidar["self_filter_margin"],
                        PROFILE.lidar["self_filter_depth"])
    valid = int(np.count_nonzero(np.isfinite(r) & ~body))
    assert int(m[1]) == N and int(m[2]) == valid


def test_cli_scan_gives_up_on_a_missing_port(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "ttyNONE"
    rc = cli.main(["lidar", "scan", "--port", str(missing), "--timeout", "0.3"])
    err = capsys.readouterr().err
    assert rc == 1 and "no scan" in err and "disconnected" in err and str(missing) in err
    assert cli.main(["lidar", "scan", "--port", str(missing), "--count", "-1"]) == 2


def test_cli_scan_takes_the_profile_as_robot_and_still_as_profile(tmp_path: Path, capsys) -> None:
    """``--robot PROFILE`` as every other command; the old ``--profile`` still works,
    with a warning. The profile's lidar.port is the one read."""
    missing = tmp_path / "ttyPROFILE"
    text = (Path(missions.path("robots", "reference.yaml"))).read_text()
    assert "port: /dev/ttyAMA0" in text
    robot = tmp_path / "robot.yaml"
    robot.write_text(text.replace("port: /dev/ttyAMA0", f"port: {missing}"))
    for flag in ("--robot", "--profile"):
        rc = cli.main(["lidar", "scan", flag, str(robot), "--timeout", "0.3"])
        err = capsys.readouterr().err
        assert rc == 1 and f"no scan from {missing}" in err
        assert ("--profile is deprecated; use --robot" in err) == (flag == "--profile")
