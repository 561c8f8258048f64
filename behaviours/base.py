"""The common base of navexec's behaviours: declared blackboard keys.

A behaviour lists the keys it reads and writes in ``READS`` and ``WRITES``; the
base registers them with a py_trees blackboard client, so an undeclared access
fails loudly and the tree's data flow can be read off the classes (and checked
against :data:`behaviours.blackboard.KEYS` by a test).
"""

from __future__ import annotations

import logging
from typing import Any, ClassVar

import py_trees
from py_trees.blackboard import Blackboard
from py_trees.common import Access

from navexec.behaviours.blackboard import KEYS, MissionState


class NavBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour with declared blackboard keys (see the module docstring)."""

    READS: ClassVar[tuple[str, ...]] = ()
    WRITES: ClassVar[tuple[str, ...]] = ()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.READS:
            if key not in KEYS:
                raise KeyError(f"{type(self).__name__} reads undeclared key {key!r}")
            self.bb.register_key(key, access=Access.READ)
        for key in self.WRITES:
            if key not in KEYS:
                raise KeyError(f"{type(self).__name__} writes undeclared key {key!r}")
            self.bb.register_key(key, access=Access.WRITE)

        # Where each declared key is stored, for the fast path of get/set below: the
        # client's own checks cost about 4 us a call, 0.25 ms of a tick's 70 calls.
        absolute = {key: Blackboard.absolute_name(self.bb.namespace, key)
                    for key in (*self.READS, *self.WRITES)}
        remap = self.bb.remappings
        self._stored = {key: remap[name] for key, name in absolute.items()}
        self._writable = {key: self._stored[key] for key in self.WRITES}

    def get(self, key: str, default: Any = None) -> Any:
        """A blackboard value, or ``default`` when it has not been written yet.

        A declared key is read straight from the storage (what the client would
        return); anything else, or with py_trees' activity stream on, goes through
        the client, which records the access or refuses an undeclared key."""
        stored = self._stored.get(key)
        if stored is not None and Blackboard.activity_stream is None:
            return Blackboard.storage.get(stored, default)
        try:
            return self.bb.get(key)
        except KeyError:
            return default

    def set(self, key: str, value: Any) -> None:
        """Write a declared key (straight to the storage, as :meth:`get` reads)."""
        stored = self._writable.get(key)
        if stored is not None and Blackboard.activity_stream is None:
            Blackboard.storage[stored] = value
            return
        self.bb.set(key, value, overwrite=True)


def mission_state(b: NavBehaviour) -> MissionState:
    """The mission state on the blackboard (created on first use); ``b`` must declare
    ``mission`` in its WRITES."""
    m = b.get("mission")
    if m is None:
        m = MissionState()
        b.set("mission", m)
    return m


class StepTimer:
    """Mission-clock seconds since a step began (:meth:`MissionState.clock`).

    A safe stop or a recovery interrupts the tree (py_trees stops the nodes with
    INVALID and re-initialises them later), not the step: the timer starts at the
    step's first tick and only :meth:`finish` (the step's SUCCESS or FAILURE) ends it.
    """

    def __init__(self) -> None:
        self._t0: float | None = None

    def elapsed(self, m: MissionState, now: float) -> float:
        """Seconds since the step began (0 at its first tick)."""
        t = m.clock(now)
        if self._t0 is None:
            self._t0 = t
        return t - self._t0

    def finish(self) -> None:
        """The step ended: the next tick begins a new one."""
        self._t0 = None


def report_once(seen: set[str], m: MissionState, now: float, key: str, msg: str) -> None:
    """Put ``msg`` into the mission's warnings and events (and the log) the first time
    ``key`` is seen: a rejected code stays in view for many ticks."""
    if key in seen:
        return
    seen.add(key)
    m.warnings.append(msg)
    m.events.append((now, msg))
    logging.getLogger(__name__).warning("%s", msg)
