"""The planner server: global plans made off the control thread, as move_base does.

move_base plans on a thread of its own while the controller keeps following the
newest plan; :class:`PlannerServer` does the same over a
:class:`~nav_stack.planner.global_planner.GlobalPlanner`.
:meth:`~PlannerServer.request` takes a copy
of the costmap and starts a plan on a :class:`~nav_stack.worker.Worker`;
:meth:`~PlannerServer.result` hands the plan back at a later control tick (when it is
done in real time, or after the modelled ``latency`` in a lockstep simulation).

The server also answers synchronous :meth:`~PlannerServer.make_plan` calls (a
recovery's "is there a way from here?"); a lock keeps them and the thread from using
the planner's caches at once. :class:`SyncPlanner` gives any object with
``make_plan`` the same interface, planning at the request (tests, tools).
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

from navexec.nav_stack.costmap.grid import Costmap2D
from navexec.nav_stack.worker import Done, Worker

#: Seconds of simulated time from a plan request to its result in lockstep simulation:
#: one control period at the reference robot's 5 Hz. A plan on the lab map takes a few
#: milliseconds (``plan.warehouse_short``, 5 m: 6-10 ms on a 2 GHz EPYC core) and a
#: 60 m one on the warehouse map 110-140 ms; the robot must live with a plan that
#: arrives a tick late, and the simulation shows it.
SIM_PLAN_LATENCY = 0.2


def snapshot(costmap: Costmap2D | None) -> Costmap2D | None:
    """A copy of ``costmap`` that the control thread's updates do not change."""
    return None if costmap is None else dataclasses.replace(costmap, data=costmap.data.copy())


class PlannerServer:
    """Plans on a thread of its own (see the module docstring)."""

    def __init__(self, planner: Any, latency: float | None = None) -> None:
        self.planner = planner
        self.footprint = getattr(planner, "footprint", None)
        self.latency = latency
        self._worker = Worker("planner", latency)
        self._lock = threading.Lock()

    def make_plan(self, costmap: Costmap2D, start: Any, goal: Any, *args: Any) -> Any:
        """A plan now, on the caller's thread (waits while the server's thread plans);
        also what the server's thread runs."""
        with self._lock:
            return self.planner.make_plan(costmap, start, goal, *args)

    @property
    def busy(self) -> bool:
        """A plan is under way (requested, not yet handed back)."""
        return self._worker.busy

    def request(self, now: float, costmap: Costmap2D, start: Any, goal: Any,
                tag: Any = None) -> bool:
        """Start a plan from ``start`` to ``goal`` on a copy of ``costmap`` at clock time
        ``now``; False when one is already under way."""
        if self._worker.busy:
            return False
        return self._worker.submit(now, self.make_plan, snapshot(costmap), start, goal, tag=tag)

    def result(self, now: float) -> Done | None:
        """The plan to hand over at ``now`` (``Done.value`` a PlanResult), or None."""
        return self._worker.poll(now)

    def cancel(self) -> None:
        """Drop the plan under way (a new goal, a leg that ended)."""
        self._worker.cancel()

    @property
    def max_compute_s(self) -> float:
        """The longest a plan took on the server's thread (wall seconds)."""
        return self._worker.max_compute_s

    def close(self) -> None:
        self._worker.close()


class SyncPlanner:
    """The :class:`PlannerServer` interface over any ``make_plan``: plans at the request."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.footprint = getattr(planner, "footprint", None)
        self._done: Done | None = None

    def make_plan(self, costmap: Any, start: Any, goal: Any, *args: Any) -> Any:
        return self.planner.make_plan(costmap, start, goal, *args)

    @property
    def busy(self) -> bool:
        return self._done is not None

    def request(self, now: float, costmap: Any, start: Any, goal: Any, tag: Any = None) -> bool:
        if self._done is not None:
            return False
        try:
            value, error = self.planner.make_plan(costmap, start, goal), None
        except Exception as exc:
            value, error = None, exc
        self._done = Done(value, error, now, now, 0.0, tag)
        return True

    def result(self, now: float) -> Done | None:
        done, self._done = self._done, None
        return done

    def cancel(self) -> None:
        self._done = None

    def close(self) -> None:
        pass


def as_server(planner: Any) -> Any:
    """``planner`` itself if it is a server, else a :class:`SyncPlanner` over it."""
    return planner if hasattr(planner, "request") else SyncPlanner(planner)
