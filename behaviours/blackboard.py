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

from hardware.robot import DeviceHealth  # noqa: F401 - part of the schema
from nav_stack.geometry import Pose2D
from nav_stack.qr import QrReading

#: key -> (type, writer, readers, meaning)
KEYS: dict[str, tuple[str, str, str, str]] = {
    "now": ("float", "gather", "all", "executive clock time of this tick (s)"),
    "odometry": ("OdometrySample | None", "gather", "localise, navigate, watch, recovery leaves",
                 "newest PLC odometry (odom frame)"),
    "scan": ("LaserScan | None", "gather", "localise, costmaps, watch",
             "newest complete lidar scan (lidar_frame)"),
    "scan_base": ("(M, 2) array", "gather", "collision monitor",
                  "valid scan points in base_link after self/blind filters and a "
                  "5-ray range median, moved by the odometry since the scan"),
    "detections": ("list[Sighting]", "gather", "localise_qr, fetch_goal",
                   "QR codes read by the camera this tick"),
    "health": ("dict[str, DeviceHealth]", "gather", "watch, safe stop",
               "health of every device and of the PLC link"),
    "link_events": ("list[LinkEvent]", "gather", "watch", "PLC link events since the last tick"),
    "pose": ("PoseEstimate | None", "localise",
             "navigate, fetch_goal, watch, recovery leaves, settle_after_move",
             "pose estimate in map with covariance"),
    "localised": ("bool", "localise_qr", "mission, watch",
                  "whether the robot has localised from a code"),
    "loc_quality": ("LocalisationQuality | None", "localise", "watch",
                    "localisation quality signal"),
    "local_costmap": ("Costmap2D", "costmaps", "navigate, recovery leaves",
                      "rolling local costmap (odom)"),
    "global_costmap": ("Costmap2D", "costmaps", "navigate, manoeuvre, closest_reachable",
                       "global costmap (map)"),
    "goal_queue": ("list[Goal]", "fetch_goal", "navigate", "goals waiting"),
    "current_goal": ("Goal | None", "fetch_goal, mission",
                     "navigate, recovery_round_robin, manoeuvre, closest_reachable",
                     "the goal being driven to (map)"),
    "path": ("(N, 3) array | None", "navigate, manoeuvre", "rerun",
             "global path (map); a recovery's manoeuvre while it drives one"),
    "dwa": ("DWAResult | None", "navigate, closest_reachable", "rerun",
            "the last DWA result (for display)"),
    "cmd_vel": ("(v, w)", "navigate, recovery nodes, settle_after_move", "collision monitor",
                 "velocity the mission wants"),
    "cmd_out": ("(v, w)", "collision monitor", "rerun, summary",
                "velocity sent after the collision monitor"),
    "safety": ("SafetyState", "watch", "safe stop, summary", "guards and safe-stop state"),
    "mission": ("MissionState", "mission behaviours", "summary, rerun", "mission progress"),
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
