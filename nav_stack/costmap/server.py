"""The global costmap, updated on its own thread at ``update_frequency``, as costmap_2d.

costmap_2d updates its master grid in a thread of its own at ``update_frequency``
(Hz), from the newest observations (``observation_persistence`` 0: the latest scan
only), and the planner reads the grid it last published. :class:`CostmapServer`
does the same for a :class:`~nav_stack.costmap.layered.LayeredCostmap`: the control
tick offers every scan, and when an update is due and none is under way the latest
one goes to a :class:`~nav_stack.worker.Worker`; when it is handed back, a copy of
the grid becomes :attr:`CostmapServer.costmap`, which the control thread reads while
the next update runs. Scans offered between updates are dropped, as costmap_2d's
buffer drops them. ``update_frequency`` 0 updates with every scan offered.

In lockstep simulation the hand-over waits a modelled latency of the simulated clock
(:class:`~nav_stack.worker.Worker`), so a run is the same for a seed on any machine.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from navexec.nav_stack.costmap.grid import Costmap2D
from navexec.nav_stack.worker import Worker

#: Seconds of simulated time from an update's start to its grid's hand-over in
#: lockstep simulation: under one control period, so the grid of a scan is what the
#: next tick plans on (a global update of the lab costmap takes a few milliseconds;
#: ``costmap.global_scan_update`` on the warehouse map about 17 ms here).
SIM_COSTMAP_LATENCY = 0.05


class CostmapServer:
    """A layered costmap updated on its own thread (see the module docstring).

    ``costmap``: the :class:`~nav_stack.costmap.layered.LayeredCostmap` it owns from
    now on (only this server may change it); ``update_frequency`` (Hz); ``latency``:
    None on hardware (handed over when done), seconds in lockstep simulation.
    """

    def __init__(self, costmap: Any, update_frequency: float = 0.0,
                 latency: float | None = None) -> None:
        if not (math.isfinite(update_frequency) and update_frequency >= 0.0):
            raise ValueError(f"update_frequency must be >= 0 Hz, got {update_frequency}")
        self.layered = costmap
        self.period = 1.0 / update_frequency if update_frequency > 0 else 0.0
        self._worker = Worker("costmap", latency)
        self._latest: tuple[Any, Any, Any, float] | None = None
        self._started = -math.inf
        self.updates = 0
        self.error: str | None = None  # the last update's failure, if one failed
        self._published = self._copy()
        self._cleared = False  # cleared since the update under way made its copy

    @property
    def costmap(self) -> Costmap2D:
        """The grid last handed over (a copy: the next update does not change it)."""
        return self._published

    @property
    def resolution(self) -> float:
        return self.layered.resolution

    def _copy(self) -> Costmap2D:
        grid = self.layered.costmap
        return dataclasses.replace(grid, data=grid.data.copy())

    def offer(self, now: float, scan: Any, sensor_pose: Any, robot_pose: Any) -> None:
        """A new scan at clock time ``now`` (poses in the costmap's frame): kept as the
        latest, and an update started with it when one is due and none under way."""
        self._latest = (scan, sensor_pose, robot_pose, now)
        self._start(now)

    def poll(self, now: float) -> bool:
        """Hand over a finished update at ``now`` (True when the grid changed); then
        start the next one if a scan waits and it is due."""
        done = self._worker.poll(now)
        if done is not None and done.error is not None:
            # the grid before it stays handed over; the caller reports the error
            self.error = f"the costmap update failed: {type(done.error).__name__}: {done.error}"
            done = None
        if done is not None:
            # the update's own copy, made on its thread; a fresh one if cleared since
            self._published = self._copy() if self._cleared else done.value
            self._cleared = False
            self.updates += 1
        self._start(now)
        return done is not None

    def _start(self, now: float) -> None:
        if self._latest is None or self._worker.busy or now - self._started < self.period - 1e-9:
            return
        scan, sensor, robot, stamp = self._latest
        self._latest = None
        self._started = now
        self._worker.submit(now, self._update, scan, sensor, robot, stamp)

    def _update(self, scan: Any, sensor: Any, robot: Any, stamp: float) -> Costmap2D:
        """The worker's job: the update, then the copy to hand over (off the control
        thread: a whole-map copy is milliseconds on a large map)."""
        self.layered.update(scan, sensor, robot, stamp)
        return self._copy()

    def clear_outside(self, reset_distance: float, robot_xy: Any) -> None:
        """move_base's clear_costmap_recovery on the owned costmap, after the update
        under way (whose grid is still handed over at its time); the cleared grid is
        handed over at once."""
        self._worker.wait()
        self.layered.clear_outside(reset_distance, robot_xy)
        self._published = self._copy()
        self._cleared = self._worker.busy  # that update's copy predates the clearing

    def close(self) -> None:
        self._worker.close()
