"""Ray casting, the LD06 twin (packets, noise, timing, frames), the twin through a
pseudo-terminal into the real serial driver, ``navexec sim lidar`` and the bench."""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import navexec.executive.cli as cli
from navexec import missions
from navexec.hardware.lidar.assembler import Ld06Pipeline, to_base_link
from navexec.hardware.lidar.ld06 import PACKET_SIZE, TIMESTAMP_WRAP_MS, Ld06Parser
from navexec.hardware.sim import raycast as raycast_module
from navexec.hardware.sim.lidar_twin import LidarTwin, PtyLidar
from navexec.hardware.sim.raycast import RayCaster, ray_disc_ranges, raycast
from navexec.hardware.sim.world import Person, World, blocked_cells, load_world, rect_polygon
from navexec.nav_stack.clock import SimClock, WallClock
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid

LAB = missions.path("worlds", "lab", "lab.yaml")
PROFILE = load_profile(missions.path("robots", "reference.yaml"))
MOUNT = Pose2D(0.0958, 0.0, math.pi)
MM = 0.0005 + 1e-9  # half a millimetre: the packet's quantisation


@pytest.fixture(scope="module")
def lab() -> World:
    return load_world(LAB)


@pytest.fixture(scope="module")
def still_lab(lab: World) -> World:
    return lab.with_changes(people=[])


def room(size: float = 10.0, res: float = 0.05, **kw) -> World:
    """A square room with one-cell walls; the inside runs from res to size - res."""
    n = round(size / res)
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    return World(grid=OccupancyGrid(data, res), **kw)


def brute_force(grid: OccupancyGrid, origin, angle: float, max_range: float) -> float:
    """The first blocked cell along a ray, found by stepping 0.1 mm at a time."""
    blocked = blocked_cells(grid)
    s = np.arange(0.0, max_range, 1e-4)
    p = np.asarray(origin)[None, :] + s[:, None] * [math.cos(angle), math.sin(angle)]
    cells = grid.world_to_cell(p)
    inside = grid.in_bounds(cells)
    hit = np.ones(len(s), dtype=bool)
    hit[inside] = blocked[cells[inside, 1], cells[inside, 0]]
    k = int(np.argmax(hit))
    return float(s[k]) if hit[k] else math.inf


# --------------------------------------------------------------------------- raycast


def test_a_wall_at_a_known_distance() -> None:
    blocked = np.zeros((100, 100), dtype=bool)
    blocked[:, 60] = True  # a wall whose near face is at x = 60 * 0.05 = 3.0
    caster = RayCaster(blocked, 0.05)
    origin = (1.01, 2.53)
    angles = np.radians([0.0, 10.0, -25.0, 45.0, -50.0])
    ranges = caster.cast(origin, angles, 12.0)
    np.testing.assert_allclose(ranges, (3.0 - 1.01) / np.cos(angles), atol=1e-9)
    # Away from the wall the rays end at the map's border (off the map is a wall).
    back = caster.cast(origin, [math.pi, -math.pi / 2], 12.0)
    np.testing.assert_allclose(back, [1.01, 2.53], atol=1e-9)
    # Beyond max_range: nothing.
    assert caster.cast(origin, [0.0], 1.5)[0] == math.inf


def test_a_polygon_wall_is_hit_within_half_a_cell() -> None:
    world = room(obstacles=[rect_polygon(5.013, 1.0, 6.0, 9.0)])  # not on the grid
    ranges = raycast(world, (2.0, 5.0), [0.0], 12.0)
    assert abs(ranges[0] - 3.013) <= 0.025 + 1e-9


def test_axis_parallel_rays_along_cell_sides() -> None:
    blocked = np.zeros((20, 20), dtype=bool)
    blocked[10, 15] = True
    caster = RayCaster(blocked, 1.0)
    # Rays that run exactly along grid lines still stop at the wall or the border.
    r = caster.cast((2.0, 10.0), [0.0, math.pi / 2, math.pi, -math.pi / 2], 100.0)
    np.testing.assert_allclose(r, [13.0, 10.0, 2.0, 10.0])


def test_a_rotated_grid_and_a_rotated_ray_set() -> None:
    blocked = np.zeros((80, 80), dtype=bool)
    blocked[:, 50] = True
    yaw = 0.7
    ox, oy = 1.0, -2.0
    caster = RayCaster(blocked, 0.05, (ox, oy, yaw))
    # A point 1 m in front of the wall along the grid's x axis, in map coordinates.
    local = np.array([1.5, 2.0])
    origin = np.array([ox, oy]) + Pose2D(0.0, 0.0, yaw).transform_points(local)
    rel = np.radians([-30.0, 0.0, 20.0])
    r = caster.cast(origin, yaw + rel, 12.0)
    np.testing.assert_allclose(r, 1.0 / np.cos(rel), atol=1e-9)


def test_rays_match_a_brute_force_walk_on_the_lab(still_lab: World) -> None:
    grid = still_lab.static_grid()
    caster = RayCaster.from_grid(grid)
    rng = np.random.default_rng(3)
    free = np.argwhere(grid.data == 0)
    for _ in range(6):
        r, c = free[rng.integers(len(free))]
        origin = grid.cell_to_world([c, r]) + rng.uniform(-0.02, 0.02, 2)
        angles = rng.uniform(-math.pi, math.pi, 12)
        ranges = caster.cast(origin, angles, 12.0)
        expect = [brute_force(grid, origin, a, 12.0) for a in angles]
        np.testing.assert_allclose(ranges, expect, atol=1.5e-4)  # the walk's 0.1 mm step


def test_a_person_is_a_disc() -> None:
    discs = np.array([[3.0, 0.0, 0.25], [10.0, 0.0, 0.25]])
    r = ray_disc_ranges((0.0, 0.0), [0.0, math.atan2(0.2, 3.0), math.pi, 0.5], discs)
    assert r[0] == pytest.approx(2.75)
    expect = 3.0 * math.cos(math.atan2(0.2, 3.0)) - math.sqrt(
        0.25**2 - (3.0 * math.sin(math.atan2(0.2, 3.0))) ** 2
    )
    assert r[1] == pytest.approx(expect)
    assert r[2] == math.inf and r[3] == math.inf
    assert ray_disc_ranges((3.1, 0.0), [1.0], discs)[0] == 0.0  # inside one
    # With the map: the nearer of the wall and the person.
    world = room(people=[Person("p", 0.25, 0.0, np.array([[5.0, 5.0], [5.0, 6.0]]))])
    r = raycast(world, (2.0, 5.0), [0.0, math.pi], 12.0)
    np.testing.assert_allclose(r, [2.75, 2.0 - 0.05])
    assert raycast(world, (2.0, 5.0), [0.0], 12.0, people=np.zeros((0, 3)))[0] == (
        pytest.approx(10.0 - 0.05 - 2.0)
    )


def test_an_origin_inside_a_wall_or_off_the_map_gives_zero() -> None:
    world = room()
    assert raycast(world, (0.02, 5.0), [0.0], 12.0)[0] == 0.0
    assert raycast(world, (-3.0, 5.0), [0.0], 12.0)[0] == 0.0


def test_rays_at_different_times_see_people_where_they_are() -> None:
    walker = Person("p", 0.25, 1.0, np.array([[5.0, 2.0], [5.0, 8.0]]), "pingpong")
    world = room(people=[walker])
    t = np.array([0.0, 3.0, 3.0])
    angles = np.array([0.0, 0.0, math.atan2(3.0, 3.0)])
    r = raycast(world, (2.0, 5.0), angles, 12.0, t=t)
    assert r[0] == pytest.approx(10.0 - 0.05 - 2.0)  # at t = 0 she is at y = 2
    assert r[1] == pytest.approx(2.75)  # at t = 3 she is in front, at y = 5
    assert r[2] > 3.0  # and no longer at (5, 8)


def _traced_lines(fn) -> int:
    count = 0
    target = raycast_module.__file__

    def tracer(frame, event, arg):
        nonlocal count
        if frame.f_code.co_filename == target:
            if event == "line":
                count += 1
            return tracer
        return None

    sys.settrace(tracer)
    try:
        fn()
    finally:
        sys.settrace(None)
    return count


def test_the_cast_has_no_python_loop_over_rays(still_lab: World) -> None:
    """The same geometry with 10 or 1000 rays runs exactly the same Python lines."""
    caster = RayCaster.from_grid(still_lab.static_grid())
    few = _traced_lines(lambda: caster.cast((2.0, 5.0), np.full(10, 0.3), 12.0))
    many = _traced_lines(lambda: caster.cast((2.0, 5.0), np.full(1000, 0.3), 12.0))
    assert few == many > 0


# --------------------------------------------------------------------------- the twin


def parse(data: bytes):
    parser = Ld06Parser()
    packets = parser.feed(data)
    stats = parser.stats
    assert stats.bad_crc == 0 and stats.bytes_skipped == 0 and stats.implausible == 0
    return packets


def test_packets_are_real_ld06_packets(still_lab: World) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    data = twin.packets_between(0.0, 1.0, still_lab.robot_start)
    packets = parse(data)
    assert len(data) == PACKET_SIZE * len(packets)
    assert len(packets) == 375  # 4500 points a second, 12 a packet
    assert {p.speed_dps for p in packets} == {3600}  # 10 Hz
    spans = [p.span_deg for p in packets]
    np.testing.assert_allclose(spans, 11 * 0.8)  # 0.8 degree a point
    starts = np.array([p.start_deg for p in packets])
    np.testing.assert_allclose(np.diff(starts) % 360.0, 9.6, atol=1e-9)
    # Stamped with the sensor's ms clock at the first point of each packet.
    stamps = np.array([p.timestamp_ms for p in packets])
    np.testing.assert_array_equal(stamps, np.floor(np.arange(375) * 12 / 4.5 + 1e-9))


def test_pipeline_scans_equal_the_ray_cast_within_a_millimetre(still_lab: World) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    pose = still_lab.robot_start
    scans = Ld06Pipeline().feed(twin.packets_between(0.0, 0.35, pose))
    assert len(scans) >= 2
    lidar = pose.compose(MOUNT)
    for scan in scans:
        assert len(scan) == 450
        expect = raycast(still_lab, (lidar.x, lidar.y), lidar.theta + scan.angles, 12.0)
        hit = np.isfinite(expect)
        assert hit.all()  # a closed room: every ray hits something within 12 m
        np.testing.assert_array_less(np.abs(scan.ranges - expect), MM)


def test_each_point_is_cast_at_its_own_time_and_pose(still_lab: World) -> None:
    """The robot drives at 0.3 m/s and turns while the sensor spins."""

    def pose_at(t: float) -> Pose2D:
        return Pose2D(2.0 + 0.3 * t, 1.5 + 0.05 * t, 0.2 * t)

    twin = LidarTwin(still_lab, noise_std=0.0)
    batch = twin.batch_between(0.0, 0.5, pose_at)
    times = batch.times.reshape(-1)
    poses = np.array([tuple(pose_at(t).compose(MOUNT)) for t in times])
    expect = raycast(still_lab, poses[:, :2], poses[:, 2] + batch.angles_rad.reshape(-1), 12.0)
    got = batch.distances_mm.reshape(-1) / 1000.0
    np.testing.assert_array_less(np.abs(got - expect), MM)
    # A fixed pose would be wrong by far more than the quantisation.
    fixed = raycast(still_lab, poses[0, :2], poses[0, 2] + batch.angles_rad.reshape(-1), 12.0)
    assert np.max(np.abs(got - fixed)) > 0.05


def test_frames_raw_zero_looks_behind_the_robot() -> None:
    # Robot at (5, 5) facing +x; walls: x = 0.05 .. 9.95 and y the same.
    world = room()
    twin = LidarTwin(world, noise_std=0.0)
    scan = twin.scan_at(0.2, Pose2D(5.0, 5.0, 0.0))
    lidar_x = 5.0 + 0.0958

    def at(angle: float) -> float:
        return float(scan.ranges[np.argmin(np.abs(scan.angles - angle))])

    # lidar_frame +x (raw 0 deg) is base_link -x: the west wall.
    assert at(0.0) == pytest.approx(lidar_x - 0.05, abs=MM)
    # lidar_frame +y (raw 90 deg, anticlockwise in lidar_frame) is base_link -y: south.
    assert at(math.pi / 2) == pytest.approx(5.0 - 0.05, abs=MM)
    # The driver's conversion puts the west wall 4.95 m behind base_link.
    pts = to_base_link(scan, MOUNT)
    west = pts[np.argmin(np.abs(scan.angles[scan.valid]))]
    assert west == pytest.approx([0.0958 - (lidar_x - 0.05), 0.0], abs=1e-3)


def test_same_seed_same_bytes_however_the_time_is_cut(lab: World) -> None:
    twin = LidarTwin(lab, seed=5, dropout_prob=0.1)
    pose = lab.robot_start
    whole = twin.packets_between(0.0, 1.0, pose)
    cuts = [0.0, 0.013, 0.3, 0.301, 0.77, 1.0]
    pieces = b"".join(
        LidarTwin(lab, seed=5, dropout_prob=0.1).packets_between(a, b, pose)
        for a, b in itertools.pairwise(cuts)
    )
    assert pieces == whole
    assert LidarTwin(lab, seed=5, dropout_prob=0.1).packets_between(0.0, 1.0, pose) == whole
    assert LidarTwin(lab, seed=6, dropout_prob=0.1).packets_between(0.0, 1.0, pose) != whole


@settings(max_examples=25, deadline=None)
@given(t0=st.floats(0.0, 100.0), dt=st.floats(0.0, 0.3))
def test_windows_hold_the_packets_sent_in_them(still_lab: World, t0: float, dt: float) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    batch = twin.batch_between(t0, t0 + dt, Pose2D(2.0, 2.0, 0.0))
    sent = twin.packet_time(np.arange(batch.first, batch.first + len(batch)))
    assert np.all(sent >= t0 - 1e-9) and np.all(sent < t0 + dt + 1e-9)
    assert twin.packet_time(batch.first - 1) < t0 + 1e-9 if batch.first > 0 else True
    assert twin.packet_time(batch.first + len(batch)) >= t0 + dt - 1e-9


def test_noise_has_the_sensor_spread(still_lab: World) -> None:
    twin = LidarTwin(still_lab, seed=1, noise_std=0.045)
    batch = twin.batch_between(0.0, 4.0, Pose2D(3.0, 2.0, 0.3))
    d = batch.distances_mm.reshape(-1)
    true = batch.true_ranges.reshape(-1)
    ok = d > 0
    err = d[ok] / 1000.0 - true[ok]
    assert ok.mean() > 0.99
    assert abs(err.mean()) < 0.003
    assert err.std() == pytest.approx(0.045, rel=0.05)


def test_dropouts_and_no_return(still_lab: World) -> None:
    twin = LidarTwin(still_lab, seed=2, noise_std=0.0, dropout_prob=0.25)
    batch = twin.batch_between(0.0, 2.0, Pose2D(3.0, 2.0, 0.0))
    zero = batch.distances_mm == 0
    assert zero.mean() == pytest.approx(0.25, abs=0.03)
    assert np.all(batch.intensities[zero] == 0) and np.all(batch.intensities[~zero] > 0)
    # Nothing within range_max: 0 (the LD06's no return).
    short = LidarTwin(still_lab, noise_std=0.0, range_max=0.5)
    assert np.all(short.batch_between(0.0, 0.2, Pose2D(3.0, 2.0, 0.0)).distances_mm == 0)


def test_blind_sectors_give_no_returns(still_lab: World) -> None:
    sectors = [[-0.4, 0.4], [3.0, -3.0]]  # one across +-pi
    twin = LidarTwin(still_lab, noise_std=0.0, blind_sectors=sectors)
    scan = twin.scan_at(0.5, Pose2D(3.0, 2.0, 0.0))
    a = scan.angles
    hidden = (np.abs(a) <= 0.4) | (np.abs(a) >= 3.0)
    assert hidden.sum() > 20
    assert np.all(np.isnan(scan.ranges[hidden]))
    assert np.all(np.isfinite(scan.ranges[~hidden]))  # a closed room


def test_timestamps_wrap_like_the_sensor(still_lab: World) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    packets = parse(twin.packets_between(29.9, 30.1, Pose2D(3.0, 2.0, 0.0)))
    stamps = np.array([p.timestamp_ms for p in packets])
    assert stamps.max() < TIMESTAMP_WRAP_MS
    wrap = np.flatnonzero(np.diff(stamps) < 0)
    assert len(wrap) == 1
    assert stamps[wrap[0]] > 29_990 and stamps[wrap[0] + 1] < 10


def test_scan_at_is_one_turn_of_the_same_samples(still_lab: World) -> None:
    twin = LidarTwin(still_lab, seed=3, noise_std=0.045)
    pose = Pose2D(3.0, 2.0, 0.4)
    scan = twin.scan_at(1.0, pose)
    assert len(scan) == 450 and scan.stamp == 1.0 and scan.frame_id == "lidar_frame"
    assert np.all(np.diff(scan.angles) > 0)
    batch = twin.batch_between(0.0, 1.01, pose)
    last = batch.times.reshape(-1) <= 1.0 + 1e-12
    d = batch.distances_mm.reshape(-1)[last][-450:]
    a = np.sort(np.mod(batch.angles_rad.reshape(-1)[last][-450:] + math.pi, 2 * math.pi) - math.pi)
    np.testing.assert_allclose(scan.angles, a)
    np.testing.assert_allclose(np.sort(scan.ranges), np.sort(d / 1000.0))


def test_twin_from_the_profile() -> None:
    profile = load_profile(missions.path("robots", "reference.yaml"))
    world = room()
    twin = LidarTwin.from_profile(world, profile, noise_std=0.0)
    assert twin.mount.x == pytest.approx(0.0958) and twin.mount.theta == pytest.approx(math.pi)
    assert (twin.scan_hz, twin.samples_per_s, twin.range_max) == (10.0, 4500.0, 12.0)
    assert LidarTwin.from_profile(world, profile).noise_std == 0.045


def test_impossible_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="2 deg"):
        LidarTwin(room(), scan_hz=13.0, samples_per_s=1000.0)
    with pytest.raises(ValueError, match="dropout"):
        LidarTwin(room(), dropout_prob=1.5)


# --------------------------------------------------------------------------- the pty


def test_pty_lidar_into_the_real_serial_reader(still_lab: World) -> None:
    serial_reader = pytest.importorskip(
        "navexec.hardware.lidar.serial_reader", reason="the LD06 serial reader is not written yet"
    )
    twin = LidarTwin(still_lab, noise_std=0.0)
    pose = still_lab.robot_start
    clock = WallClock()
    with PtyLidar(twin, clock, pose) as pty:
        assert pty.port.startswith("/dev/")
        reader = serial_reader.SerialLidarReader(pty.port, clock).start()
        try:
            scan = reader.wait_scan(after=1, timeout=10.0)
        finally:
            reader.stop()
        assert scan is not None, reader.status
        stats = pty.stats
    assert stats.packets > 0 and stats.last_error is None
    lidar = pose.compose(MOUNT)
    expect = raycast(still_lab, (lidar.x, lidar.y), lidar.theta + scan.angles, 12.0)
    assert len(scan) == 450
    np.testing.assert_array_less(np.abs(scan.ranges - expect), MM)


def test_pty_lidar_follows_a_sim_clock_and_closes_its_ends(still_lab: World) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    clock = SimClock()
    pty = PtyLidar(twin, clock, Pose2D(3.0, 2.0, 0.0), period=0.05).start()
    fd = os.open(pty.port, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    try:
        clock.advance(0.5)
        expected = twin.first_packet_at(0.5)  # packets sent in [0, 0.5)
        data = b""
        deadline = time.monotonic() + 10.0
        while len(data) < expected * PACKET_SIZE and time.monotonic() < deadline:
            with contextlib.suppress(BlockingIOError):
                data += os.read(fd, 65536)
            time.sleep(0.01)
        assert len(parse(data)) == expected
    finally:
        os.close(fd)
        pty.stop()
    master, slave = pty._master, pty._slave
    assert master is None and slave is None


def test_pty_lidar_drops_bytes_nobody_reads(still_lab: World) -> None:
    twin = LidarTwin(still_lab, noise_std=0.0)
    clock = SimClock()
    with PtyLidar(twin, clock, Pose2D(3.0, 2.0, 0.0), period=0.05) as pty:
        for _ in range(4):  # 40 s of data, far more than a pty holds
            clock.advance(10.0)
            deadline = time.monotonic() + 10.0
            before = pty.stats
            while pty.stats == before and time.monotonic() < deadline:
                time.sleep(0.01)
        stats = pty.stats
    assert stats.bytes_dropped > 0 and stats.last_error is None  # no hang, no crash


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def sim_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.sim_cmd",))


@pytest.mark.slow
def test_navexec_sim_lidar_serves_the_driver(sim_only, tmp_path: Path, capsys) -> None:
    """navexec sim lidar -> pty -> the real serial reader -> ray-cast ranges."""
    serial_reader = pytest.importorskip(
        "navexec.hardware.lidar.serial_reader", reason="the LD06 serial reader is not written yet"
    )
    link = tmp_path / "ld06"
    argv = ["sim", "lidar", "--world", str(LAB), "--noise", "0", "--duration", "2.5"]
    argv += ["--link", str(link), "--pose", "3.0", "2.0", "0.5"]
    result: dict[str, int] = {}
    server = threading.Thread(target=lambda: result.setdefault("rc", cli.main(argv)))
    server.start()
    try:
        deadline = time.monotonic() + 5.0
        while not link.is_symlink() and time.monotonic() < deadline:
            time.sleep(0.01)
        reader = serial_reader.SerialLidarReader(str(link), WallClock()).start()
        try:
            scan = reader.wait_scan(after=0, timeout=5.0)
        finally:
            reader.stop()
    finally:
        server.join(10.0)
    out = capsys.readouterr().out
    assert result["rc"] == 0
    assert "lidar twin on /dev/" in out and "sent " in out
    assert not link.exists()  # removed on the way out
    assert scan is not None
    lab = load_world(LAB)
    lidar = Pose2D(3.0, 2.0, 0.5).compose(MOUNT)
    expect = raycast(lab, (lidar.x, lidar.y), lidar.theta + scan.angles, 12.0, t=1.0)
    near = np.abs(scan.ranges - expect) < MM
    assert near.mean() > 0.95  # all but where a person walked through


def test_navexec_sim_lidar_bad_input_exits_2(sim_only, tmp_path: Path, capsys) -> None:
    assert cli.main(["sim", "lidar", "--world", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: nowhere.yaml\n")
    assert cli.main(["sim", "lidar", "--world", str(bad), "--duration", "0.1"]) == 2
    assert "map file not found" in capsys.readouterr().err
    argv = ["sim", "lidar", "--world", str(LAB), "--duration", "0.1", "--dropout", "2"]
    assert cli.main(argv) == 2
    assert "--dropout: must be in [0, 1]" in capsys.readouterr().err
    assert cli.main(["sim", "lidar", "--world", str(LAB), "--duration", "0"]) == 2
    assert "--duration: must be in (0, 86400]" in capsys.readouterr().err


def test_sim_subcommands_are_extensible(monkeypatch, sim_only, capsys) -> None:
    from navexec.executive.commands import sim_cmd

    def add_echo(sub) -> None:
        p = sub.add_parser("echo")
        p.set_defaults(func=lambda args: print("echo ran") or 0)

    monkeypatch.setattr(sim_cmd, "SIM_SUBCOMMANDS", [*sim_cmd.SIM_SUBCOMMANDS, add_echo])
    assert cli.main(["sim", "echo"]) == 0
    assert "echo ran" in capsys.readouterr().out


# --------------------------------------------------------------------------- bench


def test_bench_entries_run(monkeypatch) -> None:
    from navexec.executive import bench

    monkeypatch.setattr(bench, "ENTRY_MODULES", ("navexec.executive.bench_sim",))
    reg = bench.registry()
    assert {"sim.raycast", "sim.lidar_turn", "sim.clearance"} <= set(reg)
    for name in ("sim.raycast", "sim.lidar_turn", "sim.clearance"):
        made = reg[name].setup()
        fn = made[0] if isinstance(made, tuple) else made
        fn()


def test_prepared_casters_from_a_grid_with_obstacles_or_from_a_world() -> None:
    world = room(obstacles=[rect_polygon(6.0, 0.0, 7.0, 10.0)])
    from_grid = RayCaster.from_grid(world.grid, obstacles=world.obstacles)
    from_world = RayCaster.from_world(world)
    for caster in (from_grid, from_world):
        assert caster.cast((2.0, 5.0), [0.0], 12.0)[0] == pytest.approx(4.0)
    assert RayCaster.from_world(world) is from_world  # kept with the world
    timed = world.with_obstacle(rect_polygon(3.0, 0.0, 3.5, 10.0), active=(5.0, 10.0))
    assert RayCaster.from_world(timed, t=6.0).cast((2.0, 5.0), [0.0], 12.0)[0] == (
        pytest.approx(1.0)
    )
    assert raycast(timed, (2.0, 5.0), [0.0], 12.0, t=11.0)[0] == pytest.approx(4.0)
