"""The blackboard schema: every key the tree shares, its type, writer and readers.

One table, so that a behaviour's declared keys, the Rerun snapshot and the docs
cannot disagree. Keys live in the blackboard's root namespace. The data-gathering
behaviours at the top of each tick (:mod:`behaviours.gather`) are the only ones
that read hardware; everything else reads these keys.

See :data:`KEYS` (and :func:`schema_table` for the table as text).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navexec.hardware.robot import DeviceHealth  # noqa: F401 - part of the schema
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.qr import QrReading

#: key -> (type, writers, readers, meaning). Writers and readers are the modules of
#: :mod:`behaviours` whose behaviours declare the key (``tests/test_blackboard_schema.py``
#: checks them against every behaviour's READS and WRITES), and the executive's
#: readers outside the tree: ``rerun`` (the Rerun log) and ``summary`` (the run's).
KEYS: dict[str, tuple[str, str, str, str]] = {
    "now": ("float", "gather", "command, compute_path, costmaps, follow_path, goals, "
            "localise, recovery, recovery_round_robin, recovery_settle, watch, "
            "rerun",
            "executive clock time of this tick (s)"),
    "odometry": ("OdometrySample | None", "gather", "compute_path, costmaps, follow_path, "
                 "gather, goals, localise, recovery, watch", "newest PLC odometry (odom frame)"),
    "scan": ("LaserScan | None", "gather", "costmaps, localise, watch, rerun",
             "newest complete lidar scan (lidar_frame)"),
    "scan_base": ("(M, 2) array", "gather", "command, compute_path, follow_path",
                  "valid scan points in base_link after self/blind filters and a "
                  "5-ray range median on each ray's own surface, moved by the "
                  "odometry since the scan"),
    "detections": ("list[Sighting]", "gather", "goals, localise, rerun",
                   "QR codes read by the camera this tick"),
    "health": ("dict[str, DeviceHealth]", "gather", "watch, rerun",
               "health of every device and of the PLC link"),
    "link_events": ("list[LinkEvent]", "gather", "", "PLC link events since the last tick"),
    "pose": ("PoseEstimate | None", "localise", "command, compute_path, costmaps, "
             "follow_path, goals, recovery, recovery_settle, rerun",
             "pose estimate in map with covariance"),
    "localised": ("bool", "localise", "costmaps, localise, watch",
                  "whether the robot has localised from a code"),
    "map_to_odom": ("Pose2D | None", "localise", "compute_path, follow_path",
                    "the localiser's map -> odom transform (REP-105), None until localised"),
    "loc_quality": ("LocalisationQuality | None", "localise", "localise, watch, rerun",
                    "localisation quality signal"),
    "local_costmap": ("Costmap2D", "costmaps", "follow_path, recovery, rerun",
                      "rolling local costmap (odom)"),
    "global_costmap": ("Costmap2D", "costmaps", "compute_path, follow_path, recovery, rerun",
                       "global costmap (map), as last handed over by its server"),
    "current_goal": ("Goal | None", "goals", "compute_path, follow_path, recovery, "
                     "recovery_round_robin, rerun", "the goal being driven to (map)"),
    "global_plan": ("PlanRecord | None", "compute_path", "follow_path",
                    "the plan being followed: path (map), goal, when it was asked for"),
    "replan_requested": ("str | None", "compute_path, follow_path", "compute_path",
                         "why the controller asks for a fresh plan now (\"drive ended\", "
                         "\"no valid command\"); None once asked"),
    "path": ("(N, 3) array | None", "follow_path, recovery", "rerun",
             "path followed (map): the plan, or the plan to an approach pose; a "
             "recovery's manoeuvre while it drives one"),
    "dwa": ("DWAResult | None", "follow_path, recovery", "rerun",
            "the last DWA result (for display)"),
    "cmd_vel": ("(v, w)", "follow_path, goals, localise, recovery, recovery_round_robin, "
                "recovery_settle, watch", "command, rerun", "velocity the mission wants"),
    "cmd_out": ("(v, w)", "command", "command, rerun, summary",
                "velocity sent after the collision monitor"),
    "safety": ("SafetyState", "watch", "command, rerun, summary", "guards and safe-stop state"),
    "mission": ("MissionState", "command, compute_path, follow_path, goals, localise, "
                "recovery, recovery_round_robin, watch", "watch, rerun, summary",
                "mission progress"),
}


def schema_table() -> str:
    """The schema as an aligned text table (for docs and ``navexec tree --keys``)."""
    rows = [("key", "type", "writer", "readers", "meaning")]
    rows += [(k, *v) for k, v in KEYS.items()]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in rows)


@dataclass(frozen=True)
class PoseEstimate:
    """The robot's pose in ``map`` with its 3x3 covariance and time."""

    pose: Pose2D
    cov: np.ndarray
    stamp: float
    settled: bool = False  # refined against the map since the robot last moved


@dataclass(frozen=True)
class Sighting:
    """A code the camera read: the reading (text, parsed value, poses, errors), when,
    and the robot's odometry then (to place a ``base_link`` goal where it was read)."""

    reading: QrReading
    stamp: float
    odom_at_read: Pose2D | None = None


@dataclass(frozen=True)
class Goal:
    """A navigation goal in ``map``, with where it came from."""

    pose: Pose2D
    source: str  # "floor", "shown", "mission", "waypoint"
    text: str = ""
    stamp: float = 0.0
    leg: int = 0


@dataclass(frozen=True)
class PlanRecord:
    """A global plan handed to the controller: ``path`` ``(N, 3)`` in ``map`` to
    ``goal``, planned from the estimate of ``stamp`` (when it was asked for), ``length``
    in metres."""

    path: np.ndarray
    goal: Pose2D
    stamp: float
    length: float


@dataclass
class SafetyState:
    """What the guards found this tick, and the safe stop's state."""

    stopped: bool = False
    reasons: list[str] = field(default_factory=list)
    since: float | None = None
    events: list[tuple[float, str]] = field(default_factory=list)


@dataclass
class LegRecord:
    """One leg of the mission, for the summary."""

    index: int
    goal: Pose2D
    source: str
    start_time: float
    end_time: float | None = None
    distance: float = 0.0
    reached: bool = False
    error_xy: float | None = None
    error_yaw: float | None = None
    recoveries: list[str] = field(default_factory=list)
    reason: str | None = None
    clock_start: float = 0.0  # the mission clock (MissionState.clock) when it began
    timeout: float | None = None  # s of mission clock it may take (set when driven)
    timed_out: bool = False  # its timeout ran out: no recovery, no retry
    infeasible: bool = False  # its goal cannot be taken: no recovery, no retry

    def overdue(self, clock: float) -> bool:
        """Whether the leg has run past its timeout at mission clock ``clock``."""
        return self.timeout is not None and clock - self.clock_start > self.timeout


@dataclass
class MissionState:
    """Mission progress: phase, legs, recoveries and the final outcome."""

    phase: str = "starting"
    legs: list[LegRecord] = field(default_factory=list)
    recoveries: list[tuple[float, str]] = field(default_factory=list)
    done: bool = False
    success: bool = False
    reason: str | None = None
    start_pose: Pose2D | None = None
    warnings: list[str] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)
    last_goal_text: str | None = None  # the goal code acted on last (the first robot
    # re-read the same code over and over; only a new text is a new goal)
    tour_done: bool = False
    held_s: float = 0.0  # time the operator held the robot (e-stop until reset), s

    def clock(self, now: float) -> float:
        """The mission clock: executive time less the operator's holds. Step and leg
        timeouts run on it, so a safe stop or a recovery neither restarts nor pauses
        them, but an e-stop the operator holds does not use up a step's time."""
        return now - self.held_s
