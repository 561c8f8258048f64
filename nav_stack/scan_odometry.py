"""Wheel odometry checked against the scans: where they disagree, the scans' motion.

Wheel odometry fails in ways a motion model cannot spread enough particles for: wheels
slip, a wheel lifts, an encoder counts forward while the robot reverses. The Freiburg
079 raw log does the last for seconds at a time (scans 850-863: the benchmark's
relations say −0.34 m where the odometry says +0.4 m), and AMCL fed that odometry gets
lost whatever its noise parameters.

Two consecutive scans measure the motion between them too. For every scan,
:class:`ScanOdometry` matches its points (in ``base_link``, out to ``max_range``,
thinned to one per ``voxel``) against the previous scan's with the correlative matcher
of :mod:`nav_stack.slam.matcher` (window ``window_xy`` / ``window_theta`` round the
wheels' motion, likelihood σ ``sigma`` on cells of ``resolution``). The scans' motion
replaces the wheels' when all of these hold, and the wheels' is kept otherwise:

* the wheels moved at most ``max_step_xy`` and turned at most ``max_step_theta``
  between the two scans: further apart, two scans share too little, and along a
  corridor one match is as good as another over a metre (the keyframes of the Radish
  logs are 0.5-1.5 m apart: on aces a match there took 0.69 m for a 0.90 m step);
* the match is good: at least ``min_hits`` of the points within 2 σ of the previous
  scan's, and ``min_gain`` more of them than at the wheels' motion (a corridor fits the
  wheels' motion as well as any other along it: no gain, no change);
* they disagree by more than ``max_disagreement_xy`` or ``max_disagreement_theta``,
  about the matcher's own precision between two scans (a SICK's match to about a
  centimetre): less is noise of either.

The corrected odometry is the chain of the chosen motions from the first wheel pose.
Measured with ``navexec localise`` (reference AMCL settings): on the freiburg-079 raw
log on navexec's SLAM map, against the SLAM trajectory, never lost and RMS 0.071 m
(lost in 5 spells without the check; taking every step from the scans, 0 cm, it was
lost for 28 scans, 5 cm for 179), and with the odometry made worse (seed 1) never lost,
RMS 0.093 m. On the corrected intel, aces and fhw logs (keyframes, maps of their
corrected poses) the step limit leaves 2-11 steps to the check and the results as
without it (never more than 0.49 m off while tracking); without the step limit aces
was called tracking 0.83 m off. It costs about 2.5 ms of CPU a scan (360 beams).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.scan import LaserScan


@dataclass(frozen=True)
class ScanOdometryParams:
    """The check (module docstring). Metres, radians; ``min_hits`` a share (0..1)."""

    window_xy: float = 0.4
    window_theta: float = 0.26
    max_range: float = 15.0
    voxel: float = 0.05
    resolution: float = 0.05
    sigma: float = 0.05
    min_hits: float = 0.6
    min_gain: float = 0.1
    max_step_xy: float = 0.3
    max_step_theta: float = 0.35
    max_disagreement_xy: float = 0.02
    max_disagreement_theta: float = 0.017

    def __post_init__(self) -> None:
        for name in ("window_xy", "window_theta", "max_range", "voxel", "resolution",
                     "sigma", "max_disagreement_xy", "max_disagreement_theta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ScanOdometryParams.{name} must be > 0, got {v}")
        if not 0.0 <= self.min_hits <= 1.0:
            raise ValueError(f"ScanOdometryParams.min_hits must be in [0, 1], got "
                             f"{self.min_hits}")


class ScanOdometry:
    """Feed scans with the wheel odometry at each (:meth:`step`); get the checked
    odometry. ``mount`` is ``base_link_T_lidar``. ``steps`` and ``replaced`` count the
    scan steps seen and those whose motion the scans gave."""

    def __init__(self, mount: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
                 params: ScanOdometryParams | None = None) -> None:
        self.mount = mount
        self.params = params if params is not None else ScanOdometryParams()
        self.steps = 0
        self.replaced = 0
        self._prev_points: NDArray[np.float64] | None = None
        self._prev_wheel: Pose2D | None = None
        self._pose: Pose2D | None = None

    def _points(self, scan: LaserScan) -> NDArray[np.float64]:
        from navexec.nav_stack.slam.matcher import voxel_filter

        pts = self.mount.transform_points(scan.points())
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < self.params.max_range]
        return voxel_filter(pts, self.params.voxel) if len(pts) else pts

    def _scan_motion(self, pts: NDArray[np.float64], wheels: Pose2D) -> Pose2D | None:
        """The motion from the previous scan to this one as the scans see it, or None
        when they do not match well."""
        from navexec.nav_stack.slam.field import build_match_grid
        from navexec.nav_stack.slam.matcher import MatchParams, match_scan

        p = self.params
        prev = self._prev_points
        if prev is None or len(prev) < 20 or len(pts) < 20:
            return None
        if (math.hypot(wheels.x, wheels.y) > p.max_step_xy
                or abs(wheels.theta) > p.max_step_theta):
            return None  # too far apart to trust one match over the wheels
        grid = build_match_grid(prev, p.resolution, p.sigma, p.window_xy + p.resolution,
                                levels=3)
        from navexec.nav_stack.slam.matcher import score_at

        found = match_scan(grid, pts, wheels, MatchParams(
            window_xy=p.window_xy, window_theta=p.window_theta, levels=3))
        if found.hit_fraction < p.min_hits:
            return None
        _, hits_wheels = score_at(grid, pts, wheels)
        if found.hit_fraction - hits_wheels < p.min_gain:
            return None
        return found.pose

    def step(self, scan: LaserScan, wheel_pose: Pose2D) -> Pose2D:
        """The checked odometry pose at ``scan``, whose wheel odometry is ``wheel_pose``."""
        pts = self._points(scan)
        if self._pose is None or self._prev_wheel is None:
            self._pose = wheel_pose
        else:
            wheels = self._prev_wheel.between(wheel_pose)
            motion = wheels
            seen = self._scan_motion(pts, wheels)
            self.steps += 1
            if seen is not None:
                p = self.params
                off = math.hypot(seen.x - wheels.x, seen.y - wheels.y)
                turn = abs(float(angle_diff(seen.theta, wheels.theta)))
                if off > p.max_disagreement_xy or turn > p.max_disagreement_theta:
                    motion = seen
                    self.replaced += 1
            self._pose = self._pose.compose(motion).normalized()
        self._prev_points = pts
        self._prev_wheel = wheel_pose
        return self._pose


def checked_odometry(scans: list[LaserScan], odom: NDArray[np.float64], mount: Pose2D,
                     params: ScanOdometryParams | None = None
                     ) -> tuple[NDArray[np.float64], ScanOdometry]:
    """``(N, 3)`` checked odometry of a recording's scans and wheel odometry, and the
    :class:`ScanOdometry` that made it (its counts)."""
    so = ScanOdometry(mount, params)
    out = np.array([so.step(s, Pose2D(*o)).as_array() for s, o in zip(scans, odom,
                                                                       strict=True)])
    return out.reshape(-1, 3), so
