"""The collision monitor's rules: the last check of a command against the raw scan.

As Nav2's collision monitor: on the scan points in ``base_link``, stop when a point
is inside the stop polygon (the footprint grown by ``stop_margin``), slow to
``slow_ratio`` when one is inside the slow-down polygon (grown by ``slow_margin``),
and scale the command by the predicted time to collision when the footprint, driven
at the command for ``time_horizon`` seconds, would touch a point. A rule acts only
when at least ``min_points`` points are inside (one noisy return does not stop the
robot in a tight passage). Unlike Nav2's, a stop lets through (slowed) a command
that takes the body away from the points, so a person or a wall that came close
cannot pin the robot, and one that keeps its distance: along the arc for
``time_horizon`` no point comes nearer the body than the nearest is now (driving on
beside a wall, never closing on it or on anything ahead). It only ever lowers a
command.

Only points within reach are carried along the arc: in ``time_horizon`` base_link
moves at most ``|v|·time_horizon`` (an arc is never shorter than its chord) and the
stop polygon reaches its farthest vertex from it, so a point farther than the two
together can never be inside it, whatever the turn.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from nav_stack.footprint import pad, polygon_contains, signed_distance, warm_up
from nav_stack.geometry import inverse_arrays, transform_points_arrays
from nav_stack.kinematics import arc_pose


class CollisionRules:
    """The stop, slow-down and approach rules for a footprint (see the module docstring)."""

    #: How much nearer (m) a point may come along the arc and the move still "keeps
    #: its distance": float rounding only, so a converging wall stops the robot.
    KEEP_TOL = 0.001

    def __init__(self, footprint: ArrayLike, stop_margin: float = 0.03,
                 slow_margin: float = 0.05, slow_ratio: float = 0.5,
                 time_horizon: float = 1.0, steps: int = 10, min_points: int = 2) -> None:
        self.min_points = min_points
        fp = np.asarray(footprint, float)
        self.footprint = fp
        self.stop_poly = pad(fp, stop_margin)
        self.slow_poly = pad(fp, slow_margin)
        self.slow_ratio = slow_ratio
        self.times = np.linspace(time_horizon / steps, time_horizon, steps)
        self.time_horizon = time_horizon
        self._stop_reach = float(np.max(np.hypot(*self.stop_poly.T)))
        warm_up()  # the point-in-polygon kernel, before the first tick

    def clamp(self, cmd: tuple[float, float], pts: ArrayLike | None
              ) -> tuple[tuple[float, float], str]:
        """The command allowed by the points ``(M, 2)`` in base_link, and which rule
        acted (``none``, ``stop``, ``escape``, ``along``, ``approach``, ``slow``)."""
        v, w = cmd
        if pts is None or len(pts) == 0 or (v == 0.0 and w == 0.0):
            return (v, w), "none"
        pts = np.asarray(pts, float)
        k = self.min_points
        inside = polygon_contains(self.stop_poly, pts)
        # The footprint along the commanded arc, the points within reach in its frame.
        reach = self._stop_reach + abs(v) * self.times[-1] + 1e-6
        near = np.flatnonzero(np.einsum("ij,ij->i", pts, pts) <= reach * reach)
        poses = arc_pose(v, w, self.times)
        local = transform_points_arrays(inverse_arrays(poses), pts[near])  # (T, m, 2)
        hit = np.zeros((len(self.times), len(pts)), bool)
        hit[:, near] = polygon_contains(self.stop_poly, local.reshape(-1, 2)).reshape(
            local.shape[:2])
        if np.count_nonzero(inside) >= k:
            # Stop, unless the command leaves (over the first step no point comes
            # inside and some go out) or keeps its distance; either then slowly, so
            # the robot is never pinned.
            leaving = not np.any(hit[0] & ~inside) and hit[0].sum() < inside.sum()
            if leaving:
                return (v * self.slow_ratio, w * self.slow_ratio), "escape"
            if self._keeps_distance(pts, poses):
                return (v * self.slow_ratio, w * self.slow_ratio), "along"
            return (0.0, 0.0), "stop"
        scale = 1.0
        action = "none"
        # Approach: when the arc brings the footprint onto points, slow in proportion.
        hit_t = np.flatnonzero(hit.sum(axis=1) >= k)
        if hit_t.size:
            t_c = self.times[hit_t[0]]
            scale = min(scale, max(0.0, (t_c - self.times[0]) / self.time_horizon))
            action = "approach"
        slow = np.count_nonzero(polygon_contains(self.slow_poly, pts)) >= k
        if slow and scale > self.slow_ratio:
            scale, action = self.slow_ratio, "slow"
        return (v * scale, w * scale), action

    def _keeps_distance(self, pts: np.ndarray, poses: np.ndarray) -> bool:
        """True when, along the whole arc, no point comes nearer the body than the
        nearest one is now."""
        local = transform_points_arrays(inverse_arrays(poses), pts)
        now = signed_distance(self.footprint, pts).min()
        ahead = signed_distance(self.footprint, local.reshape(-1, 2)).min()
        return bool(ahead >= now - self.KEEP_TOL)
