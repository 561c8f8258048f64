"""Recovery round robin: which recovery to try now, within the mission's budget.

Each time navigation fails the composite runs the next recovery of the mission's
policy, once, in the policy's order and round again (the index is the number of
recoveries already used on this leg, kept in the leg's record); it returns SUCCESS
when that one has run (or was skipped), so navigation is tried again, and FAILURE
when the budget for this goal is spent: then the mission fails with the reason.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import py_trees
from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour, mission_state
from navexec.behaviours.blackboard import MissionState
from navexec.behaviours.recovery import RecoveryNode, recovery_node
from navexec.nav_stack.recovery import STOP

log = logging.getLogger(__name__)

#: Recoveries a policy may name that are not tree recoveries (the goal fetch's search).
NOT_IN_TREE = ("code_search",)


class RecoveryRoundRobin(NavBehaviour, py_trees.composites.Composite):
    """On each entry, run the next child (one per recovery in ``policy.behaviours``,
    built by :func:`behaviours.recovery.recovery_node`) until it ends.

    Blackboard Variables: reads ``now``, ``current_goal``; writes ``mission`` (the
    recovery in the leg's record, ``recoveries``, ``events``, ``phase``; the reason
    when it gives up), ``cmd_vel`` (zero when it gives up).
    """

    READS = ("now", "current_goal")
    WRITES = ("cmd_vel", "mission")

    def __init__(self, policy: Any, local: Any = None, global_: Any = None, planner: Any = None,
                 checker: Any = None, dwa: Any = None, name: str | None = None,
                 params: Any = None) -> None:
        super().__init__(name or f"RecoveryRoundRobin(budget {policy.budget})")
        self.budget = int(policy.budget)
        self.add_children([recovery_node(k, policy, local, global_, planner, checker, dwa,
                                         name=n, options=o, params=params)
                           for k, n, o in policy.entries() if k not in NOT_IN_TREE])

    @property
    def moved(self) -> bool:
        """Whether the recovery that has just succeeded moved the robot."""
        child = self.current_child
        return (self.status == Status.SUCCESS and isinstance(child, RecoveryNode)
                and child.moved)

    def _used(self, m: MissionState, goal: Any) -> list[str]:
        """The recoveries used on this leg (a list to append to)."""
        if not m.legs:
            return []
        leg = m.legs[-1]
        return leg.recoveries if goal is not None and leg.goal == goal.pose else []

    def _next(self) -> RecoveryNode | None:
        """The child to run now, recorded as used; None when the budget is spent
        (the reason recorded)."""
        m = mission_state(self)
        now = self.get("now", 0.0)
        used = self._used(m, self.get("current_goal"))
        if m.legs and (m.legs[-1].timed_out or m.legs[-1].infeasible):
            self.set("cmd_vel", STOP)
            self.feedback_message = m.legs[-1].reason or "leg timed out"
            return None
        if len(used) >= self.budget or not self.children:
            reason = (f"gave up after {len(used)} recoveries "
                      f"({', '.join(used) or 'none allowed'})")
            prev = m.reason or (m.legs[-1].reason if m.legs else None)
            m.reason = f"{prev}; {reason}" if prev else reason
            self.set("cmd_vel", STOP)
            self.feedback_message = m.reason
            return None
        child = self.children[len(used) % len(self.children)]
        used.append(child.kind)
        m.recoveries.append((now, child.kind))
        label = child.kind if child.name == child.kind else f"{child.name} ({child.kind})"
        m.events.append((now, f"recovery {len(used)}/{self.budget}: {label}"))
        log.warning("navigation failed (%s): recovery %s", m.reason, label)
        m.phase = f"recovering: {label}"
        return child

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
            self.current_child = self._next()
            if self.current_child is None:
                self.stop(Status.FAILURE)
                yield self
                return
        child = self.current_child
        m = mission_state(self)
        leg = m.legs[-1] if m.legs else None
        if leg is not None and not leg.reached and leg.overdue(m.clock(self.get("now", 0.0))):
            # the leg's time ran out during the recovery: it ends the leg
            leg.timed_out = True
            leg.reason = m.reason = f"leg timed out after {leg.timeout:.0f} s (recovering)"
            self.set("cmd_vel", STOP)
            self.feedback_message = m.reason
            child.stop(Status.INVALID)
            self.stop(Status.FAILURE)
            yield self
            return
        yield from child.tick()
        if child.status == Status.RUNNING:
            self.status = Status.RUNNING
        else:
            self.stop(child.status)
        yield self
