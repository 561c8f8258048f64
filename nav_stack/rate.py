"""The fixed-rate control loop: tick at start + k·period, on any clock.

A loop that sleeps a whole period before each tick runs at period + tick time, and on
a robot whose PLC drops a command older than its deadline (250 ms) a slow tick then
starves the wheels. :class:`RateLoop` keeps deadlines instead: tick k is due at
``start + k·period``; after a tick it waits only for what is left of the period, so a
long tick shortens the next wait rather than adding to it (ROS's ``Rate.sleep``).

A tick that ends past the next deadline is an **overrun**. When the loop falls more
than a whole period behind it does not burst through the missed ticks to catch up:
it skips them (counted in :attr:`LoopStats.missed`) and keeps the grid of deadlines.

The loop waits through a callable, ``advance(dt)``, so the same object runs a
lockstep simulation (the simulator steps the world ``dt`` on its simulated clock,
and since a tick takes no simulated time the wait is always one period) and a real
robot (a sleep on the wall clock). Tick durations are measured on the wall clock in
both, so a simulation reports what the ticks would cost on this machine.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from navexec.nav_stack.clock import Clock


@dataclass
class LoopStats:
    """What the loop measured: tick durations (wall ms), overruns and skipped ticks."""

    ticks: int = 0
    overruns: int = 0  # ticks that ended past the next deadline
    missed: int = 0  # deadlines skipped because the loop was a whole period behind
    tick_ms: list[float] = field(default_factory=list)


class RateLoop:
    """Deadlines at ``start + k·period`` on ``clock``; waits through ``advance``.

    Call :meth:`wait` before each tick and :meth:`ticked` after it.
    ``advance(dt)`` must let ``dt`` seconds of ``clock`` pass (``clock.sleep`` on
    the wall clock; the simulator's step in lockstep).
    """

    def __init__(self, clock: Clock, period: float,
                 advance: Callable[[float], None] | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"RateLoop: period must be a positive number of seconds, "
                             f"got {period}")
        self.clock = clock
        self.period = float(period)
        self._advance = advance or clock.sleep
        self.stats = LoopStats()
        self._start: float | None = None
        self._k = 0  # index of the next deadline
        self._t0 = 0.0  # wall time the current tick started

    @property
    def next_deadline(self) -> float:
        """Clock time the next tick is due."""
        if self._start is None:
            return self.clock.now()
        return self._start + self._k * self.period

    def wait(self) -> None:
        """Wait for the next deadline (the first one is one period after the first call)."""
        now = self.clock.now()
        if self._start is None:
            self._start = now
            self._k = 1
        due = self._start + self._k * self.period
        if now > due + self.period:  # a whole period behind: skip, don't burst
            behind = math.floor((now - due) / self.period)
            self.stats.missed += behind
            self._k += behind
            due = self._start + self._k * self.period
        dt = due - now
        # lockstep: the simulator must step even a zero wait to stay on the grid
        self._advance(max(dt, 0.0))
        self._k += 1
        self._t0 = time.perf_counter()

    def ticked(self) -> float:
        """Record the tick that just ran; returns its wall duration in seconds."""
        dt = time.perf_counter() - self._t0
        self.stats.ticks += 1
        self.stats.tick_ms.append(dt * 1e3)
        if self._start is not None and self.clock.now() > self.next_deadline:
            self.stats.overruns += 1
        return dt
