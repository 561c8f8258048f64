"""Localisation: keep AMCL fed every tick, localise from an ``initial_pos`` code, and
re-anchor an unsure localisation on a code in view.

The work is done by :class:`nav_stack.localisation.Localiser`; these behaviours only
move data between it and the blackboard.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from navexec.behaviours.base import NavBehaviour, StepTimer, mission_state, report_once
from navexec.behaviours.blackboard import PoseEstimate
from navexec.nav_stack.bounds import outside_map


class UpdateLocalisation(NavBehaviour):
    """Feed odometry and new scans to the localiser; publish the estimate; report the
    localiser's nearby relocalisations as mission events.

    Blackboard Variables: reads ``now``, ``odometry``, ``scan``; writes ``pose``,
    ``map_to_odom``, ``loc_quality``, ``mission`` (``events``).
    """

    READS = ("now", "odometry", "scan")
    WRITES = ("pose", "map_to_odom", "loc_quality", "mission")

    def __init__(self, localiser, name: str = "UpdateLocalisation") -> None:
        super().__init__(name)
        self.localiser = localiser
        self._last_scan = None
        self._last_odom_stamp = None
        self._reported = 0

    def update(self) -> Status:
        odo = self.get("odometry")
        if odo is not None and odo.stamp != self._last_odom_stamp:
            self.localiser.on_odometry(odo.pose, odo.epoch, odo.stamp)
            self._last_odom_stamp = odo.stamp
        scan = self.get("scan")
        if scan is not None and scan is not self._last_scan:
            self.localiser.on_scan(scan)
            self._last_scan = scan
            self._report_relocalisations()
        if self.localiser.filter.initialised:
            est = self.localiser.estimate()
            self.set("pose", PoseEstimate(est.pose, est.cov, self.get("now", 0.0),
                                          bool(getattr(self.localiser, "settled", False))))
            self.set("map_to_odom", self.localiser.map_to_odom())
            self.set("loc_quality", self.localiser.quality())
        else:
            self.set("pose", None)
            self.set("map_to_odom", None)
            self.set("loc_quality", None)
        return Status.SUCCESS

    def _report_relocalisations(self) -> None:
        jumps = getattr(self.localiser, "relocalisations", [])
        if len(jumps) == self._reported:
            return
        m = mission_state(self)
        for jump in jumps[self._reported:]:
            m.events.append((self.get("now", 0.0), f"relocalised nearby: pose jump "
                             f"{jump.distance:.3f} m, {math.degrees(jump.rotation):.1f} deg"))
        self._reported = len(jumps)


def whole_codes(b: NavBehaviour, m, now: float, warned: set[str] | None) -> list:
    """The detections on the blackboard that are whole ``initial_pos`` codes putting the
    robot on the map; the others are ignored, and reported once (per text) unless
    ``warned`` is None (the mission's own localise step reports them)."""
    seen = b.get("detections", []) or []
    for s in seen:
        if s.reading.value is None and warned is not None:
            report_once(warned, m, now, s.reading.text,
                        f"ignored QR text {s.reading.text!r}: {s.reading.error}")
    grid = getattr(getattr(b, "localiser", None), "grid", None)
    out = []
    for s in seen:
        r = s.reading
        if r.kind != "initial_pos" or not r.ok or r.robot_in_map is None:
            continue
        off = None if grid is None else outside_map(
            r.robot_in_map.x, r.robot_in_map.y, grid, "the robot's pose")
        if off is not None:
            if warned is not None:
                report_once(warned, m, now, r.text,
                            f"ignored initial_pos code {r.text!r}: {off}")
            continue
        out.append(s)
    return out


def standing_still(odo) -> bool:
    """Odometry says the robot is not moving (a code is read with the robot still)."""
    return odo is not None and odo.speed < 1e-3 and abs(odo.vth) < 1e-3


class RelocaliseFromCode(NavBehaviour):
    """While the localisation is unsure (once localised), re-anchor it on a whole
    ``initial_pos`` code in view, read with the robot still (the safe stop holds it
    after ``guards.loc_grace``). Always SUCCESS: it never holds the tree up.

    Blackboard Variables: reads ``now``, ``detections``, ``odometry``, ``loc_quality``,
    ``localised``; writes ``map_to_odom``, ``mission`` (``events``).
    """

    READS = ("now", "detections", "odometry", "loc_quality", "localised")
    WRITES = ("map_to_odom", "mission")

    def __init__(self, localiser, name: str = "RelocaliseFromCode") -> None:
        super().__init__(name)
        self.localiser = localiser
        self._used: set[float] = set()  # sighting stamps already localised from

    def update(self) -> Status:
        q = self.get("loc_quality")
        if not self.get("localised", False) or q is None or q.ok:
            self.feedback_message = "localisation confident"
            return Status.SUCCESS
        now = self.get("now", 0.0)
        m = mission_state(self)
        codes = [c for c in whole_codes(self, m, now, None) if c.stamp not in self._used]
        if not codes or not standing_still(self.get("odometry")):
            self.feedback_message = "unsure; no initial_pos code in view with the robot still"
            return Status.SUCCESS
        s = codes[0]
        self._used.add(s.stamp)
        jump = self.localiser.on_initial_pos(s.reading.robot_in_map,
                                             s.reading.robot_in_map_cov, s.stamp)
        self.set("map_to_odom", self.localiser.map_to_odom())
        msg = (f"relocalised from '{s.reading.text}': pose jump {jump.distance:.3f} m, "
               f"{math.degrees(jump.rotation):.1f} deg")
        m.events.append((now, msg))
        self.feedback_message = msg
        return Status.SUCCESS


class LocaliseFromQR(NavBehaviour):
    """Wait for a whole ``initial_pos`` code, then localise from it.

    While only part of a code (or none) is in view, search: turn slowly (or creep
    forwards and back), reversing every ``sweep`` seconds. Once a code reads whole,
    stop, and localise from a reading taken with the robot still. FAILURE after
    ``timeout`` seconds.

    Blackboard Variables: reads ``now``, ``detections``, ``odometry``; writes
    ``localised``, ``map_to_odom`` (the new transform, at once), ``cmd_vel``,
    ``mission``.
    """

    READS = ("now", "detections", "odometry")
    WRITES = ("localised", "map_to_odom", "cmd_vel", "mission")

    def __init__(self, localiser, timeout: float = 60.0, search: str = "turn",
                 name: str = "LocaliseFromQR", turn_speed: float = 0.15,
                 creep_speed: float = 0.03, sweep: float = 4.0) -> None:
        super().__init__(name)
        self.localiser = localiser
        self.timeout = timeout
        self.search = search
        self.turn_speed = turn_speed
        self.creep_speed = creep_speed
        self.sweep = sweep
        self._timer = StepTimer()  # a safe stop does not restart the step's timeout
        self._warned: set[str] = set()

    def terminate(self, new_status: Status) -> None:
        if new_status in (Status.SUCCESS, Status.FAILURE):
            self._timer.finish()

    def update(self) -> Status:
        if self.get("localised", False):
            return Status.SUCCESS
        now = self.get("now", 0.0)
        m = mission_state(self)
        elapsed = self._timer.elapsed(m, now)
        m.phase = "localising"
        whole = whole_codes(self, m, now, self._warned)
        still = standing_still(self.get("odometry"))
        if whole and still:
            s = whole[0]
            jump = self.localiser.on_initial_pos(
                s.reading.robot_in_map, s.reading.robot_in_map_cov, s.stamp
            )
            self.set("localised", True)
            self.set("map_to_odom", self.localiser.map_to_odom())
            self.set("cmd_vel", (0.0, 0.0))
            m.start_pose = s.reading.robot_in_map
            m.events.append((now, f"localised from '{s.reading.text}': pose jump "
                                  f"{jump.distance:.3f} m, {math.degrees(jump.rotation):.1f} deg"))
            self.feedback_message = "localised"
            return Status.SUCCESS
        if whole:  # a whole code: stop and read it again with the robot still
            self.set("cmd_vel", (0.0, 0.0))
            self.feedback_message = "code in view: stopping to read it"
            return Status.RUNNING
        if elapsed > self.timeout:
            self.set("cmd_vel", (0.0, 0.0))
            m.reason = f"no whole initial_pos code seen within {self.timeout:.0f} s"
            self.feedback_message = m.reason
            return Status.FAILURE
        self.set("cmd_vel", self._search_command(elapsed))
        self.feedback_message = "searching for an initial_pos code"
        return Status.RUNNING

    def _search_command(self, t: float) -> tuple[float, float]:
        if self.search == "none" or t < 1.0:
            return (0.0, 0.0)
        sign = 1.0 if int((t - 1.0) // self.sweep) % 2 == 0 else -1.0
        if self.search == "creep":
            return (sign * self.creep_speed, 0.0)
        return (0.0, sign * self.turn_speed)


def pose_error(a, b) -> tuple[float, float]:
    """Distance and absolute heading difference between two poses."""
    d = math.hypot(a.x - b.x, a.y - b.y)
    th = abs(math.atan2(math.sin(a.theta - b.theta), math.cos(a.theta - b.theta)))
    return d, th

