"""Watchdogs and the safe stop.

:class:`SafeStop` sits above the mission in a selector: every tick it checks the
guards — PLC link healthy and commands fresh, no emergency stop, lidar and
odometry fresh, the camera fresh while a code is needed, localisation confident —
and when any trips it commands zero and holds (RUNNING), so the mission below is
paused. When every guard has been healthy for ``resume_after`` seconds it returns
FAILURE and the selector resumes the mission where it was (the mission's state is
on the blackboard, not in the tree).

Localisation confidence only holds the robot while it is poor for longer than
``loc_grace`` seconds and only once localised. Held, the localiser keeps judging the
scans and relocalises nearby when it can (:mod:`nav_stack.localisation`); when it has
not recovered ``lost_timeout`` seconds later :class:`LostTimeout` ends the mission
with that reason, instead of the robot standing in its safe stop until the mission's
time limit.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.blackboard import SafetyState

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GuardLimits:
    """Freshness limits (s) of the watchdogs."""

    scan_max_age: float = 0.3
    odom_max_age: float = 0.3
    camera_max_age: float = 1.0
    loc_grace: float = 3.0
    resume_after: float = 0.5
    lost_timeout: float = 30.0


class UnsureTimer:
    """How long the localisation has been unsure (not confident, once localised)."""

    def __init__(self) -> None:
        self.since: float | None = None

    def update(self, now: float, localised: bool, quality) -> float:
        """Seconds unsure up to ``now`` (0 while confident or not yet localised)."""
        if localised and quality is not None and not quality.ok:
            self.since = self.since if self.since is not None else now
            return now - self.since
        self.since = None
        return 0.0


class LostTimeout(NavBehaviour):
    """FAILURE, ending the mission, once the localisation has been unsure for
    ``loc_grace + lost_timeout`` seconds (the safe stop held the robot after the first
    ``loc_grace``); SUCCESS otherwise.

    Blackboard Variables: reads ``now``, ``loc_quality``, ``localised``, ``mission``;
    writes ``mission`` (``reason``, ``events``).
    """

    READS = ("now", "loc_quality", "localised", "mission")
    WRITES = ("mission",)

    def __init__(self, limits: GuardLimits | None = None, name: str = "LostTimeout") -> None:
        super().__init__(name)
        self.limits = limits or GuardLimits()
        self._timer = UnsureTimer()

    def update(self) -> Status:
        now = self.get("now", 0.0)
        q = self.get("loc_quality")
        unsure = self._timer.update(now, self.get("localised", False), q)
        lim = self.limits
        if unsure <= lim.loc_grace + lim.lost_timeout:
            self.feedback_message = "localised" if not unsure else f"unsure for {unsure:.1f} s"
            return Status.SUCCESS
        m = self.get("mission")
        why = "; ".join(q.reasons) if q is not None else "no estimate"
        reason = (f"lost: the localisation was not confident for {unsure:.0f} s ({why}) "
                  "and no pose near the estimate fits the scans (a robot moved further "
                  "than the localiser's relocalise window needs an initial_pos code)")
        if m is not None and m.reason is None:
            m.reason = reason
            m.events.append((now, reason))
        log.error("%s", reason)
        self.feedback_message = reason
        return Status.FAILURE


class SafeStop(NavBehaviour):
    """RUNNING (holding at zero) while any guard trips; FAILURE when all are well.

    An emergency stop holds the robot until the operator resets it (the PLC link waits
    for the reset); that time does not count against a step's timeout
    (``MissionState.held_s``). So does an operator's pause: ``hold`` (a callable, e.g.
    the web console's) returns why the operator holds the robot, or None.

    Blackboard Variables: reads ``now``, ``health``, ``odometry``, ``scan``,
    ``loc_quality``, ``localised``, ``mission``; writes ``cmd_vel``, ``safety``,
    ``mission`` (``held_s``).
    """

    READS = ("now", "health", "odometry", "scan", "loc_quality", "localised", "mission")
    WRITES = ("cmd_vel", "safety", "mission")

    def __init__(self, limits: GuardLimits | None = None, camera_needed=None,
                 name: str = "SafeStop", hold=None) -> None:
        super().__init__(name)
        self.limits = limits or GuardLimits()
        self.camera_needed = camera_needed or (lambda: False)
        self.hold = hold or (lambda: None)
        self._state = SafetyState()
        self._healthy_since: float | None = 0.0
        self._unsure = UnsureTimer()
        self._last_now: float | None = None

    def guards(self, now: float) -> list[str]:
        """The reasons to stop now (empty: all well)."""
        lim = self.limits
        out = []
        held = self.hold()
        if held:
            out.append(held)
        health = self.get("health") or {}
        plc = health.get("plc")
        if plc is None or not plc.ok:
            state = plc.state if plc else "unknown"
            if state == "estop":  # held until a deliberate reset (hardware.plc.link)
                out.append("emergency stop" + (f": {plc.message}" if plc.message
                                               else " pressed"))
            else:
                msg = f" ({plc.message})" if plc is not None and plc.message else ""
                out.append(f"PLC link not healthy: {state}{msg}")
        odo = self.get("odometry")
        if odo is None or now - odo.stamp > lim.odom_max_age:
            out.append("odometry stale")
        scan = self.get("scan")
        if scan is None or now - scan.stamp > lim.scan_max_age:
            age = "none" if scan is None else f"{now - scan.stamp:.2f} s old"
            out.append(f"lidar silent (last scan {age})")
        if self.camera_needed():
            cam = health.get("camera")
            if cam is None or not cam.ok or cam.last_data is None or (
                now - cam.last_data > lim.camera_max_age
            ):
                out.append(f"camera not delivering frames ({cam.state if cam else 'absent'})")
        q = self.get("loc_quality")
        if self._unsure.update(now, self.get("localised", False), q) > lim.loc_grace:
            out.append("localisation not confident: " + "; ".join(q.reasons))
        return out

    def update(self) -> Status:
        now = self.get("now", 0.0)
        reasons = self.guards(now)
        st = self._state
        m = self.get("mission")
        plc = (self.get("health") or {}).get("plc")
        # the operator holds it: the emergency stop, or a pause
        held = (plc is not None and plc.state == "estop") or bool(self.hold())
        if held and m is not None and self._last_now is not None:
            m.held_s += max(0.0, now - self._last_now)  # the operator holds the robot
        self._last_now = now
        if reasons:
            if not st.stopped or set(reasons) != set(st.reasons):
                msg = "safe stop: " + "; ".join(reasons)
                st.events.append((now, msg))
                log.warning("%s", msg)
            if not st.stopped:
                st.since = now
            st.stopped, st.reasons = True, reasons
            self._healthy_since = None
            self.set("cmd_vel", (0.0, 0.0))
            self.set("safety", st)
            self.feedback_message = "; ".join(reasons)
            return Status.RUNNING
        if st.stopped:
            if self._healthy_since is None:
                self._healthy_since = now
            if now - self._healthy_since < self.limits.resume_after:
                self.set("cmd_vel", (0.0, 0.0))
                self.set("safety", st)
                return Status.RUNNING
            st.events.append((now, f"resumed after {now - (st.since or now):.1f} s"))
            log.warning("safe stop over: every guard healthy, resuming the mission")
            st.stopped, st.reasons, st.since = False, [], None
        self.set("safety", st)
        self.feedback_message = "all guards healthy"
        return Status.FAILURE
