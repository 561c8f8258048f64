"""The fixed-rate control loop: deadlines on a grid, on a simulated and the wall clock."""

from __future__ import annotations

import time

import pytest

from navexec.hardware.plc.link import PlcLink
from navexec.hardware.plc.transport import TwinTransport
from navexec.hardware.plc.twin import PlcTwin
from navexec.nav_stack.clock import SimClock, WallClock
from navexec.nav_stack.rate import RateLoop


class CostlyClock(SimClock):
    """A simulated clock on which the loop's waits are sleeps (like the wall clock)."""

    def sleep(self, seconds: float, timeout: float | None = None) -> None:
        self.advance(max(0.0, seconds))


def run(loop: RateLoop, clock: CostlyClock, costs: list[float]) -> list[float]:
    """Tick once per cost (each tick takes that long on the clock); tick start times."""
    starts = []
    for cost in costs:
        loop.wait()
        starts.append(clock.now())
        clock.advance(cost)
        loop.ticked()
    return starts


def test_ticks_start_on_the_grid_whatever_the_ticks_cost():
    clock = CostlyClock(10.0)
    loop = RateLoop(clock, 0.2)
    starts = run(loop, clock, [0.04, 0.15, 0.01, 0.19, 0.0])
    assert starts == pytest.approx([10.2, 10.4, 10.6, 10.8, 11.0])
    assert loop.stats.overruns == 0 and loop.stats.missed == 0


def test_a_long_tick_is_an_overrun_and_the_loop_skips_instead_of_bursting():
    clock = CostlyClock()
    loop = RateLoop(clock, 0.2)
    starts = run(loop, clock, [0.05, 0.65, 0.05, 0.05])
    # tick 2 ran 0.4..1.05: deadlines 0.6 and 0.8 are skipped, the one due at 1.0
    # runs at once, and the next one is back on the grid
    assert starts == pytest.approx([0.2, 0.4, 1.05, 1.2])
    assert loop.stats.overruns == 1 and loop.stats.missed == 2


def test_a_tick_just_over_its_period_only_delays_the_next_one():
    clock = CostlyClock()
    loop = RateLoop(clock, 0.2)
    starts = run(loop, clock, [0.25, 0.05, 0.05])
    assert starts == pytest.approx([0.2, 0.45, 0.6])
    assert loop.stats.overruns == 1 and loop.stats.missed == 0


def test_in_lockstep_the_simulator_steps_one_period_per_tick():
    clock = SimClock()
    steps = []

    def advance(dt: float) -> None:
        steps.append(dt)
        clock.advance(dt)

    loop = RateLoop(clock, 0.2, advance)
    for _ in range(4):
        loop.wait()
        time.sleep(0.001)  # wall time spent in a tick does not move simulated time
        loop.ticked()
    assert steps == pytest.approx([0.2] * 4)
    assert len(loop.stats.tick_ms) == 4 and min(loop.stats.tick_ms) >= 1.0


@pytest.mark.parametrize("period", [0.0, -1.0, float("nan"), float("inf")])
def test_a_period_must_be_a_positive_number(period):
    with pytest.raises(ValueError, match="period"):
        RateLoop(SimClock(), period)


class LinkOnTwin:
    """The real PLC link's 50 Hz thread on the wall clock against an in-process twin."""

    def __enter__(self) -> PlcLink:
        import threading

        twin = PlcTwin()
        transport = TwinTransport(twin)
        self._stop = threading.Event()

        def plc() -> None:
            while not self._stop.is_set():
                with transport.lock:
                    twin.cycle()
                time.sleep(twin.cycle_time)

        self._thread = threading.Thread(target=plc, daemon=True)
        self._thread.start()
        self.link = PlcLink(lambda: transport, WallClock(), command_deadline=0.25)
        self.link.start()
        assert self.link.wait_ready(5.0)
        return self.link

    def __exit__(self, *exc: object) -> None:
        self.link.stop()
        self._stop.set()
        self._thread.join(1.0)


def ticks(link: PlcLink, durations: list[float], refresh: bool) -> int:
    """A 5 Hz loop whose ticks take ``durations``, commanding at the end of each (and,
    with ``refresh``, resending the last command at its start, as the tree's Refresh
    does); the stale commands the link counted."""
    loop = RateLoop(WallClock(), 0.2)
    for d in durations:
        loop.wait()
        if refresh:
            link.command(0.1, 0.0)
        time.sleep(d)  # the tick's work
        link.command(0.1, 0.0)
        loop.ticked()
    return link.status.stale_commands


def test_40_ms_ticks_keep_every_command_within_the_links_deadline_on_the_wall_clock():
    """Commands from a 5 Hz loop whose ticks take 40 ms: a loop that slept a whole
    period before each tick sent them 240 ms apart, and with the link's 20 ms cycle
    every one outlived the 250 ms deadline (11 of 12 measured)."""
    with LinkOnTwin() as link:
        assert ticks(link, [0.04] * 12, refresh=False) == 0


def test_resending_the_last_command_at_each_deadline_absorbs_uneven_ticks():
    """Ticks alternating 10 and 120 ms leave 310 ms between the commands sent at their
    ends; the command resent at the start of each tick keeps the gap at the period."""
    uneven = [0.01, 0.12] * 5
    with LinkOnTwin() as link:
        assert ticks(link, uneven, refresh=False) >= 3
    with LinkOnTwin() as link:
        assert ticks(link, uneven, refresh=True) == 0
