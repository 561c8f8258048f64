"""Slow work off the control thread, handed back at a time the caller's clock names.

The control tick must not wait for a global plan (hundreds of milliseconds on a large
map) or a QR decode. A :class:`Worker` runs one job at a time on its own thread and
hands the result back through :meth:`Worker.poll`, called from the control tick with
the tick's clock time:

* **real time** (``latency`` None): the result is handed back at the first poll after
  the job has finished, whatever that took: the lag the robot really has.
* **modelled latency** (``latency`` seconds, for lockstep simulation): the result is
  handed back at the first poll at or after ``submitted + latency`` of the caller's
  clock, and that poll waits for the thread if it has not finished yet. The job runs
  on its thread meanwhile, so the control thread still does not pay for it, yet the
  run is deterministic for a seed: the hand-over time depends on the clock only, never
  on how fast this machine happens to be. The lockstep simulator calls
  :func:`settle_due` as it steps the clock, so that wait is the simulator's (as the
  modelled latency says the job is done by then) and not inside the control tick.

A job must work on its own inputs (copies of anything the control thread goes on
changing) and not touch state the control thread uses. The worker's thread runs
``background_nice`` (10) nice levels below the process, so on a busy computer the
control thread is scheduled ahead of it (Linux sets a thread's nice value on its own).
"""

from __future__ import annotations

import math
import os
import time
import weakref
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Done:
    """A finished job: its value (or the exception it raised) and its times."""

    value: Any
    error: BaseException | None
    submitted: float  # caller's clock time of submit()
    delivered: float  # caller's clock time of the poll that handed it over
    compute_s: float  # wall seconds the job ran
    tag: Any = None


def _lower_priority(levels: int) -> None:
    """Run the calling thread ``levels`` nice levels below where it is (never fails)."""
    if levels <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        now = os.getpriority(os.PRIO_PROCESS, 0)
        os.setpriority(os.PRIO_PROCESS, 0, min(19, now + levels))
    except OSError:
        pass


#: Every live worker with a modelled latency (what :func:`settle_due` waits for).
_MODELLED: weakref.WeakSet[Worker] = weakref.WeakSet()

#: Whether modelled-latency jobs run at once on the caller's thread (:func:`run_inline`).
_INLINE = [False]


def run_inline(flag: bool = True) -> None:
    """Run every modelled-latency job (lockstep simulation) at once, on the thread that
    submits it, instead of on the worker's thread. The hand-over is unchanged (at
    ``submitted + latency`` of the caller's clock), and a job works on its own inputs,
    so a run is the same to the last bit; it just uses one core. A suite running one
    simulation per core (``navexec scenarios``) sets it: the servers' threads would
    only compete with the other runs for the cores."""
    _INLINE[0] = bool(flag)


def settle_due(now: float) -> int:
    """Wait for every modelled-latency job whose hand-over is due at clock time ``now``
    to finish (its result stays for :meth:`Worker.poll`); returns how many were waited
    for. The lockstep simulator calls it after each step, so a tick's polls never block.
    A no-op on the robot, whose workers run in real time."""
    waited = 0
    for w in list(_MODELLED):
        if w.due(now) and w.wait():
            waited += 1
    return waited


class Worker:
    """One job at a time on a thread of its own (see the module docstring)."""

    def __init__(self, name: str, latency: float | None = None,
                 background_nice: int = 10) -> None:
        if latency is not None and not (math.isfinite(latency) and latency >= 0.0):
            raise ValueError(f"Worker {name}: latency must be None or >= 0 s, got {latency}")
        self.name = name
        self.latency = latency
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name,
                                        initializer=_lower_priority,
                                        initargs=(int(background_nice),))
        self._future: Future | None = None
        self._submitted = 0.0
        self._tag: Any = None
        self.jobs = 0
        self.max_compute_s = 0.0
        if latency is not None:
            _MODELLED.add(self)

    @property
    def busy(self) -> bool:
        """A job was submitted and its result not yet handed over (or cancelled)."""
        return self._future is not None

    def submit(self, now: float, fn: Callable[..., Any], *args: Any, tag: Any = None) -> bool:
        """Start ``fn(*args)`` at clock time ``now``; False (nothing started) when busy."""
        if self._future is not None:
            return False

        def timed() -> tuple[Any, float]:
            t0 = time.perf_counter()
            value = fn(*args)
            return value, time.perf_counter() - t0

        if _INLINE[0] and self.latency is not None:
            done: Future = Future()  # lockstep, one core: the job now, on this thread
            try:
                done.set_result(timed())
            except Exception as exc:  # a job's failure is poll's to report, as on a thread
                done.set_exception(exc)
            self._future = done
        else:
            self._future = self._pool.submit(timed)
        self._submitted, self._tag = now, tag
        self.jobs += 1
        return True

    def poll(self, now: float) -> Done | None:
        """The finished job's result, if it is to be handed over at ``now``."""
        fut = self._future
        if fut is None:
            return None
        if self.latency is None:
            if not fut.done():
                return None
        elif now + 1e-9 < self._submitted + self.latency:
            return None
        self._future = None
        try:
            value, compute = fut.result()  # with a modelled latency: waits if need be
            error = None
        except Exception as exc:  # a job's failure is the caller's to report
            value, compute, error = None, 0.0, exc
        self.max_compute_s = max(self.max_compute_s, compute)
        return Done(value, error, self._submitted, now, compute, self._tag)

    def due(self, now: float) -> bool:
        """A modelled-latency job is in flight whose hand-over time has come at ``now``."""
        return (self._future is not None and self.latency is not None
                and now + 1e-9 >= self._submitted + self.latency)

    def wait(self) -> bool:
        """Block until the job in flight (if any) has finished; its result stays to be
        handed over by :meth:`poll`. True when there was a job still running."""
        fut = self._future
        if fut is None or fut.done():
            return False
        fut.exception()  # waits; the job's own error is poll's to report
        return True

    def cancel(self) -> None:
        """Forget the job in flight: its result will not be handed over. The thread
        finishes it in the background (a running plan cannot be interrupted)."""
        self._future = None

    def close(self) -> None:
        """Stop the thread (after the job in flight)."""
        self._future = None
        self._pool.shutdown(wait=False, cancel_futures=True)
