"""The clock interface: wall and simulated time."""

from __future__ import annotations

import threading

import pytest

from navexec.nav_stack.clock import Clock, SimClock, WallClock


def test_sim_clock_moves_only_when_told():
    c = SimClock(5.0)
    assert isinstance(c, Clock)
    assert c.now() == 5.0
    assert c.now() == 5.0
    assert c.advance(0.25) == 5.25
    c.set(6.0)
    assert c.now() == 6.0
    with pytest.raises(ValueError, match="cannot go back"):
        c.set(1.0)
    with pytest.raises(ValueError, match="dt must be >= 0"):
        c.advance(-1.0)


def test_sim_clock_sleep_wakes_when_advanced():
    c = SimClock()
    woke = []
    t = threading.Thread(target=lambda: (c.sleep(1.0, timeout=10.0), woke.append(c.now())))
    t.start()
    for _ in range(20):
        c.advance(0.1)
    t.join(timeout=10.0)
    assert woke and woke[0] >= 1.0 - 1e-9


def test_sim_clock_sleep_times_out_when_nobody_advances():
    with pytest.raises(TimeoutError, match="did not reach"):
        SimClock().sleep(1.0, timeout=0.05)


def test_wall_clock_is_monotonic():
    c = WallClock()
    a = c.now()
    c.sleep(0.001)
    assert c.now() > a
