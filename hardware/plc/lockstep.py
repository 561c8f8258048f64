"""The PLC twin and the link stepped together on a simulated clock.

For simulations and scenario tests: no sockets and no threads, time moves only
when :meth:`LockstepPlc.advance` is called, and the same seed gives the same run.
The twin cycles every 10 ms; the link's I/O cycle runs at its own rate (50 Hz),
exactly as the real link thread would against a real PLC.
"""

from __future__ import annotations

from collections.abc import Callable

from navexec.hardware.plc.link import PlcLink
from navexec.hardware.plc.transport import TwinTransport
from navexec.hardware.plc.twin import PlcTwin
from navexec.nav_stack.clock import SimClock


class LockstepPlc:
    """A :class:`PlcTwin` behind a :class:`TwinTransport`, and a :class:`PlcLink` to it."""

    def __init__(
        self, twin: PlcTwin | None = None, clock: SimClock | None = None, **link_kwargs
    ) -> None:
        self.clock = clock or SimClock()
        self.twin = twin or PlcTwin()
        self.transport = TwinTransport(self.twin)
        self.link = PlcLink(lambda: self.transport, self.clock, **link_kwargs)
        self._plc_dt = self.twin.cycle_time
        self._link_every = max(1, round(self.link.period / self._plc_dt))
        self._k = 0
        self.link.begin()

    def tick(self) -> None:
        """One PLC cycle (10 ms); the link steps on its own period."""
        self.clock.advance(self._plc_dt)
        with self.transport.lock:
            self.twin.cycle()
        if self._k % self._link_every == 0:
            self.link.step()
        self._k += 1

    def advance(self, seconds: float, each_cycle: Callable[[], None] | None = None) -> None:
        """Run for ``seconds`` of simulated time, calling ``each_cycle`` after every
        PLC cycle (a test's probe, or the simulator's other devices)."""
        for _ in range(max(0, round(seconds / self._plc_dt))):
            self.tick()
            if each_cycle is not None:
                each_cycle()

    def run_until_ready(self, timeout: float = 5.0) -> bool:
        """Advance until the link reports ready (or ``timeout`` simulated seconds)."""
        steps = round(timeout / self._plc_dt)
        for _ in range(steps):
            if self.link.status.ready:
                return True
            self.tick()
        return self.link.status.ready
