"""The PLC link against the twin: in lockstep, and over real ADS on loopback."""

from __future__ import annotations

import itertools
import math
import threading
import time

import pytest

from navexec.hardware.plc.ads_server import TwinAdsServer
from navexec.hardware.plc.link import LinkHealth, PlcLink
from navexec.hardware.plc.lockstep import LockstepPlc
from navexec.hardware.plc.transport import AdsTransport
from navexec.hardware.plc.twin import PlcTwin
from navexec.nav_stack.clock import WallClock

pytestmark = pytest.mark.xdist_group("ads")  # one ADS port: never two of these at once


class Probe:
    """Records what the PLC sees, once per PLC cycle."""

    def __init__(self, plc: LockstepPlc) -> None:
        self.plc = plc
        self.rows: list[tuple[float, bool, float, float, tuple[float, float]]] = []

    def __call__(self) -> None:
        t = self.plc.twin
        self.rows.append(
            (t.time, bool(t.read("GVL.ros_coms")), t.read("GVL.Vx"), t.read("GVL.Vth"),
             t.wheel_speeds)
        )

    def rising_edges(self) -> list[float]:
        return rising_edges(self.rows)


def rising_edges(rows) -> list[float]:
    """Times at which ``ros_coms`` (second column) went from false to true."""
    return [b[0] for a, b in itertools.pairwise(rows) if b[1] and not a[1]]


def drive(plc: LockstepPlc, seconds: float, v: float, w: float, hz: float, probe=None) -> None:
    """The executive commanding (v, w) at ``hz`` for ``seconds``."""
    period = 1.0 / hz
    next_cmd = plc.clock.now()
    for _ in range(round(seconds / 0.01)):
        if plc.clock.now() >= next_cmd - 1e-9:
            plc.link.command(v, w)
            next_cmd += period
        plc.tick()
        if probe:
            probe()


def test_handshake_zeroes_and_reports_ready():
    plc = LockstepPlc()
    assert plc.link.status.health is LinkHealth.CONNECTING
    assert plc.run_until_ready(1.0)
    st = plc.link.status
    assert st.healthy and st.connected and st.reconnects == 0
    assert plc.twin.read("GVL.ros_start") is True
    assert plc.link.odometry.epoch == 1


def test_handshake_timeout_is_reported_and_retried():
    plc = LockstepPlc(handshake_timeout=0.5)
    plc.twin.press_estop()  # the PLC can never become ready
    plc.advance(1.0)
    st = plc.link.status
    assert not st.ready and st.reconnects >= 1  # gave up on that attempt and retried
    assert "did not set ros_ready within 0.5 s" in st.last_error
    assert all(vx == 0.0 for vx in [plc.twin.read("GVL.Vx")])
    plc.twin.release_estop()
    assert plc.run_until_ready(3.0)


@pytest.mark.parametrize("hz", [5.0, 10.0, 20.0])
def test_heartbeat_edges_whatever_the_control_rate(hz):
    plc = LockstepPlc()
    plc.run_until_ready()
    probe = Probe(plc)
    drive(plc, 3.0, 0.2, 0.0, hz, probe)
    edges = probe.rising_edges()
    gaps = [b - a for a, b in itertools.pairwise(edges)]
    assert len(edges) > 60
    assert max(gaps) <= 0.1 + 1e-9
    assert plc.twin.watchdog_ok


def test_units_round_trip():
    plc = LockstepPlc()
    plc.run_until_ready()
    probe = Probe(plc)
    drive(plc, 2.0, 0.25, 0.1, 10.0, probe)
    _, _, vx_mm, vth, _ = probe.rows[-1]
    assert vx_mm == pytest.approx(250.0)  # m/s -> mm/s at the edge
    assert vth == pytest.approx(0.1)
    odo = plc.link.odometry
    tw = plc.twin.odometry
    assert (odo.pose.x, odo.pose.y) == pytest.approx((tw.x, tw.y), abs=0.01)  # one link period
    assert odo.pose.x > 0.3  # metres, not millimetres
    assert odo.speed == pytest.approx(0.25, abs=1e-6)
    assert odo.vth == pytest.approx(0.1, abs=1e-6)


def test_stale_command_sends_zero_within_the_deadline():
    plc = LockstepPlc()
    plc.run_until_ready()
    probe = Probe(plc)
    drive(plc, 2.0, 0.2, 0.0, 5.0, probe)
    last_cmd = plc.link._cmd[2]
    plc.advance(1.0, probe)
    zero_at = next(t for t, _, vx, _, _ in probe.rows if t > last_cmd and vx == 0.0)
    assert zero_at - last_cmd <= plc.link.command_deadline + 1e-9
    assert plc.link.status.command_stale
    kinds = [e.kind for e in plc.link.events()[0]]
    assert "stale_command" in kinds
    # The heartbeat goes on, so the robot is held, not dropped by the watchdog.
    assert plc.twin.watchdog_ok


def test_link_cut_twin_watchdog_stops_wheels():
    plc = LockstepPlc()
    plc.run_until_ready()
    probe = Probe(plc)
    drive(plc, 2.0, 0.3, 0.0, 10.0, probe)
    plc.transport.online = False
    cut = plc.clock.now()
    for _ in range(50):
        plc.link.command(0.3, 0.0)  # the executive keeps asking; nothing gets through
        plc.tick()
        probe()
    # The probe sees a write right after it is made; the PLC acts on it next cycle.
    last_edge = max(t for t in probe.rising_edges() if t <= cut) + plc.twin.cycle_time
    forced = next(t for t, _, vx, _, _ in probe.rows if t > cut and vx == 0.0)
    assert forced - last_edge <= 0.15 + plc.twin.cycle_time + 1e-9
    assert plc.link.status.health is LinkHealth.LOST
    plc.transport.online = True
    plc.advance(1.5)
    assert plc.link.status.ready and plc.link.status.reconnects >= 1


def test_estop_holds_after_release_until_a_deliberate_reset():
    plc = LockstepPlc()
    plc.run_until_ready()
    drive(plc, 2.0, 0.2, 0.0, 10.0)
    assert plc.link.odometry.pose.x > 0.2
    plc.twin.press_estop()
    drive(plc, 0.1, 0.2, 0.0, 10.0)
    st = plc.link.status
    assert st.health is LinkHealth.ESTOP
    assert "emergency stop" in plc.link.events()[0][-1].message
    assert plc.link.odometry.pose.x == 0.0  # the PLC reset its odometry
    assert plc.link.odometry.epoch == 2  # ... and the reset is announced at once
    pose0 = plc.twin.true_pose
    probe = Probe(plc)
    drive(plc, 2.0, 0.2, 0.0, 10.0, probe)
    assert plc.twin.true_pose == pose0
    assert all(vx == 0.0 for _, _, vx, _, _ in probe.rows)
    plc.link.request_reset()  # while the button is still down: does nothing
    drive(plc, 6.0, 0.2, 0.0, 10.0)
    assert any(e.kind == "reset_failed" for e in plc.link.events()[0])
    plc.twin.release_estop()
    drive(plc, 10.0, 0.2, 0.0, 10.0)  # released: still no restart by itself
    assert plc.link.awaiting_reset and not plc.link.status.ready
    assert plc.twin.true_pose == pose0
    plc.link.request_reset()
    drive(plc, 1.0, 0.2, 0.0, 10.0)
    assert plc.link.status.ready and plc.link.resets == 1
    assert plc.link.odometry.epoch == 2  # localisation must re-anchor map -> odom
    drive(plc, 1.0, 0.2, 0.0, 10.0)
    assert plc.twin.true_pose.x > pose0.x + 0.05


def test_estop_auto_reset_rearms_by_itself():
    plc = LockstepPlc(auto_reset=True)
    plc.run_until_ready()
    plc.twin.press_estop()
    drive(plc, 0.5, 0.2, 0.0, 10.0)
    plc.twin.release_estop()
    drive(plc, 1.5, 0.2, 0.0, 10.0)
    assert plc.link.status.ready


def test_old_command_does_not_move_after_ready():
    plc = LockstepPlc(command_deadline=10.0)
    plc.link.command(0.2, 0.0)  # given before the PLC was ready
    plc.run_until_ready()
    plc.advance(1.0)
    assert plc.twin.true_pose.x == 0.0


def test_non_finite_command_is_zero_and_reported():
    plc = LockstepPlc()
    plc.run_until_ready()
    drive(plc, 0.5, math.nan, 0.0, 10.0)
    assert plc.twin.true_pose.x == 0.0
    assert any(e.kind == "bad_command" for e in plc.link.events()[0])


def test_stop_sends_zero_then_clears_ros_start():
    plc = LockstepPlc()
    plc.run_until_ready()
    drive(plc, 1.0, 0.2, 0.0, 10.0)
    writes = []
    real_write = plc.transport.write
    plc.transport.write = lambda values: (writes.append(dict(values)), real_write(values))[1]
    plc.link.stop()
    assert writes[0]["GVL.Vx"] == 0.0 and writes[0]["GVL.Vth"] == 0.0
    assert writes[1] == {"GVL.ros_start": False}
    assert plc.link.status.health is LinkHealth.OFFLINE


def test_same_seed_same_run():
    def run() -> tuple[float, float, float]:
        from navexec.hardware.plc.twin import WheelErrors

        plc = LockstepPlc(PlcTwin(errors=WheelErrors(slip_std=0.01), seed=3))
        plc.run_until_ready()
        drive(plc, 3.0, 0.2, 0.3, 5.0)
        return tuple(plc.twin.true_pose)

    assert run() == run()


# -- over real ADS on loopback -----------------------------------------------------

@pytest.fixture
def ads_server():
    """A PLC twin served at a loopback address of its own."""
    server = TwinAdsServer(ip="127.0.0.5").start()
    yield server
    server.stop()


def ads_link(**kw) -> PlcLink:
    return PlcLink(lambda: AdsTransport("127.0.0.5.1.1", "127.0.0.5"), WallClock(), **kw)


def test_ads_two_requests_per_cycle(ads_server):
    link = ads_link()
    link.begin()
    for _ in range(200):
        link.step()
        if link.status.ready:
            break
        time.sleep(0.01)
    assert link.status.ready, link.status.last_error
    link.step()  # symbol information is cached after the first cycles
    before = ads_server.request_count
    for _ in range(25):
        link.command(0.1, 0.0)
        link.step()
    assert ads_server.request_count - before == 50
    time.sleep(0.05)  # the PLC takes the written values in at its next cycle
    with ads_server.lock:
        assert ads_server.twin.read("GVL.Vx") == pytest.approx(100.0)  # 0.1 m/s -> mm/s
        x_mm = ads_server.twin.read("GVL.x")
    link.step()
    assert link.odometry.pose.x == pytest.approx(x_mm / 1000.0, abs=0.005)  # mm -> m
    link.stop()


@pytest.mark.parametrize("hz", [5.0, 10.0, 20.0])
def test_ads_heartbeat_whatever_the_control_rate(ads_server, hz):
    rows: list[tuple[float, bool]] = []
    real_cycle = ads_server.twin.cycle

    def logged_cycle() -> None:
        real_cycle()
        rows.append((ads_server.twin.time, bool(ads_server.twin.read("GVL.ros_coms"))))

    ads_server.twin.cycle = logged_cycle
    link = ads_link()
    link.start()
    try:
        assert link.wait_ready(5.0), link.status.last_error
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            link.command(0.1, 0.0)
            time.sleep(1.0 / hz)
        with ads_server.lock:
            edges = rising_edges(rows)
        gaps = [b - a for a, b in itertools.pairwise(edges)]
        assert len(edges) > 10 and max(gaps) <= 0.1 + 1e-9
        assert ads_server.twin.watchdog_ok
    finally:
        link.stop()


def test_ads_heartbeat_drop_and_reconnect(ads_server):
    """Heartbeat at the PLC over real ADS; cut the server, then bring it back."""
    rows: list[tuple[float, bool, float]] = []
    real_cycle = ads_server.twin.cycle

    def logged_cycle() -> None:
        real_cycle()
        t = ads_server.twin
        rows.append((t.time, bool(t.read("GVL.ros_coms")), t.read("GVL.Vx")))

    ads_server.twin.cycle = logged_cycle
    link = ads_link()
    link.start()
    try:
        assert link.wait_ready(5.0), link.status.last_error
        stop = threading.Event()

        def executive() -> None:  # commands at 5 Hz, the reference controller rate
            while not stop.is_set():
                link.command(0.2, 0.0)
                time.sleep(0.2)

        ex = threading.Thread(target=executive, daemon=True)
        ex.start()
        time.sleep(1.5)
        with ads_server.lock:
            edges = rising_edges(rows)
        gaps = [b - a for a, b in itertools.pairwise(edges)]
        assert len(edges) > 10 and max(gaps) <= 0.1 + 1e-9
        assert ads_server.twin.wheel_speeds[0] > 0.1

        ads_server.unserve()  # kill the link
        cut_index = len(rows)
        time.sleep(0.6)
        with ads_server.lock:
            after = rows[cut_index - 1 :]
        last_edge = max(t for t, c, _ in rows[:cut_index] if c)
        forced = next(t for t, _, vx in after if vx == 0.0 and t > last_edge)
        assert forced - last_edge <= 0.15 + ads_server.twin.cycle_time + 1e-9
        assert ads_server.twin.wheel_speeds == (0.0, 0.0)
        assert link.status.health is LinkHealth.LOST

        ads_server.serve()
        t0 = time.monotonic()
        while not link.status.ready and time.monotonic() - t0 < 5.0:
            time.sleep(0.01)
        assert link.status.ready and link.status.reconnects == 1
        assert time.monotonic() - t0 <= 2.0
        time.sleep(0.8)  # the 5 Hz executive's commands get through again
        assert ads_server.twin.wheel_speeds[0] > 0.1
        stop.set()
        ex.join()
    finally:
        link.stop()
    time.sleep(0.05)  # the PLC takes the written values in at its next cycle
    with ads_server.lock:
        assert ads_server.twin.read("GVL.Vx") == 0.0
        assert ads_server.twin.read("GVL.ros_start") is False
