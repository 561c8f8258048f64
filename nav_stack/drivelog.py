"""A recorded drive: scans with the robot's odometry (and true pose) at each scan.

This is the one in-memory form every log reader produces (ROS 1/2 bags, CARMEN
logs, the simulator's recordings) and every log consumer takes (map building,
localisation replay, trajectory evaluation). It is per scan because all of those
work scan by scan: ``odom[k]`` is ``odom_T_base_link`` and ``truth[k]`` is
``map_T_base_link`` at ``stamps[k]``, the stamp of ``scans[k]``; the scans are in the
lidar's own frame, which sits at ``mount`` (``base_link_T_lidar``) on the robot.

The scans' stamps always increase (a reader numbers them when the log's do not);
``log_stamps`` are the stamps as the log wrote them, the ones files of poses are
written with so that other tools (a benchmark's relations) can name the scans, and
they may go backwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan import LaserScan


def _poses(values: Any, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=float).reshape(-1, 3) if len(values) else np.zeros((0, 3))
    if arr.shape != (n, 3):
        raise ValueError(f"DriveLog.{name} must have shape ({n}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"DriveLog.{name} must be finite")
    return arr


@dataclass
class DriveLog:
    """Scans and the poses at their stamps, plus whatever else the log held.

    ``truth`` is None when the log has no true or corrected pose. ``extras`` keeps
    other streams by name (for example ``"cmd_vel"``: ``(times, (v, w))``,
    ``"qr"``: a list of ``(stamp, text)``) for tools that list or replay them; the
    keys in :attr:`PER_SCAN` hold one value per scan and are cut by :meth:`subset`.
    ``log_stamps`` (module docstring) default to the scans' stamps.
    """

    PER_SCAN = ("lines", "logger_stamps")

    scans: list[LaserScan]
    odom: NDArray[np.float64]
    truth: NDArray[np.float64] | None = None
    mount: Pose2D = field(default_factory=Pose2D)
    source: str = "<memory>"
    extras: dict[str, Any] = field(default_factory=dict)
    log_stamps: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = len(self.scans)
        if self.log_stamps is None:
            self.log_stamps = self.stamps
        self.log_stamps = np.asarray(self.log_stamps, dtype=float).reshape(-1)
        if len(self.log_stamps) != n or not np.all(np.isfinite(self.log_stamps)):
            raise ValueError(f"DriveLog.log_stamps must be {n} finite stamps")
        self.odom = _poses(self.odom, n, "odom")
        if self.truth is not None:
            self.truth = _poses(self.truth, n, "truth")
        stamps = self.stamps
        if n > 1 and np.any(np.diff(stamps) < 0):
            raise ValueError(f"DriveLog from {self.source}: scan stamps go backwards")

    def __len__(self) -> int:
        return len(self.scans)

    @property
    def stamps(self) -> NDArray[np.float64]:
        """(N,) scan stamps in seconds."""
        return np.array([s.stamp for s in self.scans], dtype=float)

    def subset(self, index: Any) -> DriveLog:
        """The log restricted to the scans ``index`` picks (a slice or an index array)."""
        idx = np.arange(len(self))[index]
        extras = dict(self.extras)
        for key in self.PER_SCAN:
            if key in extras:
                extras[key] = np.asarray(extras[key])[idx]
        return DriveLog(
            [self.scans[i] for i in idx],
            self.odom[idx],
            None if self.truth is None else self.truth[idx],
            self.mount,
            self.source,
            extras,
            self.log_stamps[idx],
        )

    def with_odometry(self, odom: Any) -> DriveLog:
        """The same log with other odometry (for example made noisy on purpose)."""
        return DriveLog(list(self.scans), odom, self.truth, self.mount, self.source,
                        dict(self.extras), self.log_stamps)
