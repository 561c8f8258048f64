"""The PLC's watchdog line: zero at the drives no later than 150 ms after the last
rising edge of ``GVL.ros_coms`` was written, whatever the edge's phase in the PLC cycle.

The navigation computer writes on its own clock; the PLC samples its inputs at the
start of each 10 ms cycle, so an edge is seen up to one cycle after it was written.
These tests put the writes on a continuous time line (integer microseconds, so no
float rounding decides which cycle sees a write), in the twin directly and through
the real ADS server, and measure from the write to the start of the first cycle that
commands zero (the twin's drives ramp toward a cycle's targets from its start).
"""

from __future__ import annotations

import time

import pytest

from navexec.hardware.plc.ads_server import TwinAdsServer
from navexec.hardware.plc.transport import AdsTransport
from navexec.hardware.plc.twin import PlcTwin
from navexec.nav_stack.errors import InputError

US = 1_000_000  # microseconds per second
LINE_US = 150_000  # the spec: zero within 150 ms of the last heartbeat edge
DT_US = 10_000  # the PLC's cycle
CRUISE_MM_S = 300.0
PHASES_US = [250 + 500 * i for i in range(20)]  # 20 phases across one 10 ms cycle


def ready(twin: PlcTwin) -> None:
    """Hand-shake: ros_start until the PLC reports ros_ready."""
    twin.write("GVL.ros_start", True)
    for _ in range(100):
        twin.cycle()
        if twin.read("GVL.ros_ready"):
            return
    raise AssertionError("ros_ready never came")


def link_loss(
    phase_us: int,
    *,
    cycle_us: int = DT_US,
    watchdog_us: int = LINE_US,
    write_period_us: int = 20_000,
    writes: int = 30,
) -> tuple[int, int, PlcTwin]:
    """Heartbeat writes at ``phase_us`` after a cycle start, every ``write_period_us``
    (toggling ros_coms, Vx at cruise), then the link dies.

    Returns the time [µs] from the last rising-edge write to the start of the first
    cycle that forced zero, how many cycles let the command through while the
    heartbeat ran and how many forced zero then, and the twin.
    """
    twin = PlcTwin(cycle_time=cycle_us / US, watchdog_time=watchdog_us / US)
    ready(twin)
    t_start = twin.cycles * cycle_us
    pending = [t_start + phase_us + n * write_period_us for n in range(writes)]
    coms, last_edge_us, driving, tripped = False, None, 0, 0
    for _ in range(10_000):
        cycle_start = twin.cycles * cycle_us  # the moment this cycle samples its inputs
        while pending and pending[0] < cycle_start:
            t_w = pending.pop(0)
            assert t_w % cycle_us, "a write on a cycle start: the phase is ambiguous"
            coms = not coms
            twin.write_many({"GVL.Vx": CRUISE_MM_S, "GVL.Vth": 0.0, "GVL.ros_coms": coms})
            if coms:
                last_edge_us = t_w
        twin.cycle()
        if last_edge_us is None:
            continue
        forced = twin.read("GVL.Vx") == 0.0
        if pending:
            driving += not forced
            tripped += forced
        elif forced:
            return cycle_start - last_edge_us, driving, tripped, twin
    raise AssertionError("the watchdog never forced zero")


def test_link_loss_zero_within_150_ms_of_the_last_edge_at_20_phases():
    """The acceptance of the safety issue: the link dies after a heartbeat written at
    20 phases of the PLC cycle; zero within 150 ms of the last edge every time."""
    rows = []
    for phase in PHASES_US:
        latency, driving, tripped, twin = link_loss(phase)
        assert driving > 50 and tripped == 0  # the heartbeat kept it driving till the end
        # the zero was commanded in that cycle: the wheels already slow down in it
        assert twin.wheel_speeds[0] < CRUISE_MM_S / 1000.0
        rows.append((phase, latency))
    late = [(p / 1000, lat / 1000) for p, lat in rows if lat > LINE_US]
    assert not late, f"(phase ms, zero after ms) past the 150 ms line: {late}"
    # ... and not needlessly early: within one cycle of the line
    early = [(p / 1000, lat / 1000) for p, lat in rows if lat <= LINE_US - DT_US]
    assert not early, f"(phase ms, zero after ms) a cycle or more before the line: {early}"


@pytest.mark.parametrize(
    ("cycle_us", "watchdog_us", "write_period_us"),
    [
        (10_000, 145_000, 20_000),  # PT between two cycle starts
        (4_000, 150_000, 12_000),  # a faster task
        (20_000, 100_000, 20_000),  # a slower one, edges every second cycle
        (1_000, 20_000, 3_000),
    ],
)
def test_the_line_holds_for_other_cycle_and_watchdog_times(cycle_us, watchdog_us, write_period_us):
    phases = [cycle_us * (2 * i + 1) // 40 for i in range(20)]
    for phase in phases:
        latency, driving, tripped, _ = link_loss(
            phase, cycle_us=cycle_us, watchdog_us=watchdog_us,
            write_period_us=write_period_us, writes=60,
        )
        assert driving > 0 and tripped == 0
        assert latency <= watchdog_us, (phase, latency)
        assert latency > watchdog_us - 2 * cycle_us, (phase, latency)


@pytest.mark.parametrize(("gap", "trips"), [(13, False), (14, False), (15, True), (20, True)])
def test_edges_seen_every_gap_cycles(gap, trips):
    """ET counts from the cycle before the edge: with PT = 15 cycles an edge seen every
    14 cycles keeps the command, one every 15 cycles lets the timer run out."""
    twin = PlcTwin()
    ready(twin)
    forced = []
    for k in range(10 * gap):
        if k % gap == 0:
            twin.write("GVL.ros_coms", True)
        elif k % gap == 1:
            twin.write("GVL.ros_coms", False)
        twin.write("GVL.Vx", CRUISE_MM_S)
        twin.cycle()
        forced.append(not twin.watchdog_ok)
    assert any(forced[gap:]) is trips


def test_before_any_edge_the_watchdog_has_run_out():
    twin = PlcTwin()
    ready(twin)
    twin.write("GVL.Vx", CRUISE_MM_S)
    twin.run(0.5)
    assert not twin.watchdog_ok and twin.read("GVL.Vx") == 0.0
    assert twin.wheel_speeds == (0.0, 0.0)


@pytest.mark.parametrize(("cycle_time", "watchdog_time"), [(0.01, 0.029), (0.05, 0.1)])
def test_a_watchdog_shorter_than_three_cycles_is_refused(cycle_time, watchdog_time):
    with pytest.raises(InputError, match=r"watchdog_time .* shorter than 3 cycles"):
        PlcTwin(cycle_time=cycle_time, watchdog_time=watchdog_time)


# -- through the real ADS server --------------------------------------------------------

ADS_IP = "127.0.0.61"
# 20 phases over the first 9 ms of the cycle: the write must begin before the next
# cycle is due, and this thread needs a moment to issue it.
ADS_PHASES_US = [250 + 450 * i for i in range(20)]


@pytest.mark.xdist_group("ads")
def test_link_loss_line_through_ads_at_20_phases():
    """The heartbeat written by a real pyads client into the twin's ADS server, 20 times
    at different phases of the PLC cycle; the cycles run here on a wall-clock schedule
    (the PLC's task clock), so the phase of each write is a real one.

    Latency is measured from the moment the client began the last rising-edge write to
    the scheduled start of the first cycle that forced zero (a PLC runs its cycles on
    time; this thread may run one late, and that must not count against the PLC).
    """
    twin = PlcTwin()
    server = TwinAdsServer(twin, ip=ADS_IP)
    server.serve()  # ADS only: this test runs the cycles
    client = AdsTransport(f"{ADS_IP}.1.1", ADS_IP, timeout=1.0)
    dt = twin.cycle_time
    try:
        client.open()
        client.write({"GVL.Vx": 0.0, "GVL.Vth": 0.0, "GVL.ros_start": True})
        for _ in range(100):
            server.cycle()
            if client.read(["GVL.ros_ready"])["GVL.ros_ready"]:
                break
        assert client.read(["GVL.ros_ready"])["GVL.ros_ready"]
        results: list[tuple[float, float]] = []
        for phase in (p / US for p in ADS_PHASES_US):
            for _attempt in range(5):  # a trial whose schedule slipped is run again
                trial = _ads_trial(server, client, phase, dt)
                if trial is not None:
                    results.append((phase, trial))
                    break
            else:
                pytest.skip("the machine is too busy to keep a 10 ms schedule")
        late = [(round(p * 1e3, 2), round(lat * 1e3, 2)) for p, lat in results if lat > 0.150]
        assert not late, f"(phase ms, zero after ms) past the 150 ms line: {late}"
        assert len(results) == len(ADS_PHASES_US)
    finally:
        client.close()
        server.unserve()


def _ads_trial(server: TwinAdsServer, client: AdsTransport, phase: float, dt: float):
    """One heartbeat then link loss; the latency [s], or None if the schedule slipped."""
    def sleep_until(t: float) -> None:
        if (d := t - time.monotonic() - 0.001) > 0:
            time.sleep(d)
        while time.monotonic() < t:  # the last millisecond spun: sleep() overshoots
            pass

    t0 = time.monotonic() + 0.005
    coms = bool(client.read(["GVL.ros_coms"])["GVL.ros_coms"])
    last_edge = None
    for j in range(40):
        s_j = t0 + j * dt
        sleep_until(s_j)
        if time.monotonic() > s_j + dt:
            return None  # this cycle is a whole cycle late: the schedule slipped
        server.cycle()
        with server.lock:
            forced = server.twin.read("GVL.Vx") == 0.0
        if last_edge is not None and j > 12:
            if forced:
                t_w, j_w = last_edge
                if t_w >= t0 + (j_w + 1) * dt:
                    return None  # the write began after the next cycle was due
                assert client.read(["GVL.Vx"])["GVL.Vx"] == 0.0  # the client sees it too
                return s_j - t_w
        elif j <= 12 and j % 2 == 0:  # the heartbeat: a write two cycles apart
            sleep_until(s_j + phase)
            coms = not coms
            t_w = time.monotonic()
            client.write({"GVL.Vx": CRUISE_MM_S, "GVL.Vth": 0.0, "GVL.ros_coms": coms})
            if coms:
                last_edge = (t_w, j)
        if 4 <= j <= 12 and last_edge is not None:
            assert not forced, "the watchdog tripped while the heartbeat ran"
    raise AssertionError("the watchdog never forced zero")
