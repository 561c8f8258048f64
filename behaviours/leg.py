"""A navigation leg's bookkeeping, shared by the nodes that plan and follow it.

Each leg of a mission has a :class:`~behaviours.blackboard.LegRecord` in the mission
state. The nodes that navigate it keep their state (the plan, the route wait, a
passage drive, their timers) across a safe stop: a safe stop interrupts the tree
(py_trees stops and later re-initialises the nodes), but the leg goes on where it
was, its timers moved on by the time it was stopped. A new leg, or a retry after a
recovery, starts them afresh. :class:`LegResume` tells which of the two an
``initialise()`` is.
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from navexec.behaviours.base import mission_state
from navexec.behaviours.blackboard import LegRecord


def leg_of(m: Any, goal: Any, now: float) -> LegRecord:
    """The leg record for ``goal``: the last one, or a new one when that was reached
    or was for another goal."""
    if not m.legs or m.legs[-1].reached or m.legs[-1].goal != goal.pose:
        m.legs.append(LegRecord(len(m.legs), goal.pose, goal.source, now,
                                clock_start=m.clock(now)))
    return m.legs[-1]


class LegResume:
    """Whether a node re-entered on its leg resumes (after a safe stop) or restarts.

    ``entered(m, goal, now)`` at ``initialise()`` returns None to start afresh (a
    new leg, a retry after a recovery, the first entry), or the seconds since the
    node last ran, by which a resuming node moves its timers on; ``ran(now)`` at each
    tick records when it last ran.
    """

    def __init__(self) -> None:
        self._key: tuple[int, int] | None = None
        self._last: float | None = None

    def entered(self, m: Any, goal: Any, now: float) -> float | None:
        """None: start afresh; else the pause (s) to move the timers on by."""
        if goal is None or m is None or not m.legs:
            self._key = None
            return None
        leg = m.legs[-1]
        key = (leg.index, len(leg.recoveries))
        same = (self._key == key and not leg.reached and leg.goal == goal.pose
                and self._last is not None)
        self._key = key
        return max(0.0, now - self._last) if same else None

    def ran(self, m: Any, now: float) -> None:
        """This tick ran on the newest leg."""
        self._last = now
        if m is not None and m.legs:
            leg = m.legs[-1]
            self._key = (leg.index, len(leg.recoveries))


def fail_leg(b: Any, leg: LegRecord, reason: str) -> None:
    """Record why ``leg`` failed on the leg, the mission and the node ``b``."""
    leg.reason = reason
    mission_state(b).reason = reason
    b.feedback_message = reason


def leg_tick(b: Any, resume: LegResume) -> tuple[Any, float, Any, LegRecord] | None:
    """A navigating node's tick on the leg: the goal, the clock time, the mission
    state and the leg's record (created for a new goal), the tick noted in
    ``resume``; None when there is no goal."""
    goal = b.get("current_goal")
    if goal is None:
        return None
    now = b.get("now", 0.0)
    m = mission_state(b)
    leg = leg_of(m, goal, now)
    resume.ran(m, now)
    return goal, now, m, leg


class RetryLeg(py_trees.decorators.Retry):
    """py_trees' Retry over a leg's navigate-or-recover, which also gives up when the
    leg has timed out: a timeout ends the leg, it is no reason to recover."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_failures: int) -> None:
        super().__init__(name, child, num_failures)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key("mission", access=py_trees.common.Access.READ)

    def update(self) -> Status:
        status = super().update()
        if status == Status.RUNNING and self.decorated.status == Status.FAILURE:
            m = self.bb.get("mission") if self.bb.exists("mission") else None
            if m is not None and m.legs and (m.legs[-1].timed_out or m.legs[-1].infeasible):
                self.feedback_message = m.legs[-1].reason or "leg timed out"
                return Status.FAILURE
        return status
