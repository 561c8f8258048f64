"""How well a scan fits the map seen from the estimate, and when a localiser is lost.

A particle filter's spread says how sure it is, not whether it is right: a filter
that followed wrong odometry can be tight and metres off. What says it is wrong is the
scan: seen from the right pose most beams end on a wall of the map. :func:`scan_fit`
is that share, the *explained* fraction: of up to ``beams`` beams of the scan (evenly
spread, returns shorter than ``max_range``), those ending within ``tolerance_sigmas``
× ``laser_sigma_hit`` of an occupied cell (the filter's own likelihood field).

:class:`FitJudge` turns the per-scan fractions into a state with hysteresis.
Things the map does not have (people, boxes, a door open that was shut when the map
was made) lower the fraction from the right pose as much as a wrong pose does, so a low
fraction alone is not evidence: a scan counts against the estimate only when a pose
near it (within ``window_xy`` and ``window_theta``, found by the correlative matcher of
:mod:`nav_stack.slam.matcher` over the map) explains at least ``margin`` more of its
beams and lies at least ``min_jump_xy`` or ``min_jump_theta`` away (closer, it is a
correction of a filter a little off, which the sparse keyframes of the Radish logs
need often: on intel and aces the better poses were a median 0.17 and 0.10 m away).
``lost`` once ``lost_scans`` of the last ``lost_window`` scans were such scans
(not necessarily in a row: a localiser that keeps needing to be moved to a better pose
is not tracking either), ``tracking`` again after ``found_scans`` scans in a row
explaining at least ``found_above``. The better pose is
kept (:attr:`FitJudge.better`): a localiser may re-initialise there.

Measured on the Freiburg 079 raw log replayed on navexec's own SLAM map (4934 scans,
SICK 180°, reference AMCL settings, errors against the SLAM trajectory): with 120 beams
up to 20 m and 3 σ = 0.135 m, scans within 0.2 m of the truth explain 0.67 (5th
percentile) to 0.97 (median) of their beams, scans more than 0.5 m off 0.23 (median)
and at most 0.51 (95th percentile). But on the map of an earlier SLAM run, seen from
that run's own trajectory, the scans of one stretch (scans 1375-1450) explained only
0.31-0.39, and 7-20 % of their beams passed through the map's walls: the fraction
alone called a filter 5 cm off that trajectory lost there for 77 scans (a pose 0.4 m
away fitted 0.85: the trajectory was off there). The comparison with the poses nearby
is what tells the two apart. Replayed with these defaults (reference AMCL settings,
with and without the odometry made worse by ``nav_stack.slam.noise`` seed 1), no scan
called tracking was more than 0.42 m off on
freiburg-079 (raw log, on navexec's SLAM map), intel, aces and fhw (corrected logs, on
maps of their corrected poses); a found threshold of 0.65 instead of 0.8 let a
filter 4 m off on freiburg-079 be called tracking.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from navexec.nav_stack.amcl.sensor import LikelihoodField, select_beams
from navexec.nav_stack.errors import ConfigError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid
from navexec.nav_stack.scan import LaserScan


@dataclass(frozen=True)
class FitParams:
    """The fit judgement (module docstring). ``beams`` count; ``max_range`` m (≤ 0: the
    scan's own limit); ``tolerance_sigmas`` multiples of ``laser_sigma_hit``;
    ``lost_below`` / ``found_above`` / ``margin`` shares of beams (0..1);
    ``min_jump_xy`` (m) / ``min_jump_theta`` (rad): a better pose nearer than both is
    a correction (kept as :attr:`FitJudge.better`), not evidence of being lost;
    ``window_xy`` (m) and ``window_theta`` (rad) the search round the estimate;
    ``lost_scans`` of the last ``lost_window`` scans; ``found_scans`` in a row."""

    beams: int = 120
    max_range: float = 20.0
    tolerance_sigmas: float = 3.0
    lost_below: float = 0.5
    found_above: float = 0.8
    margin: float = 0.2
    min_jump_xy: float = 0.25
    min_jump_theta: float = 0.17
    window_xy: float = 0.5
    window_theta: float = 0.26
    lost_scans: int = 3
    lost_window: int = 20
    found_scans: int = 10

    def __post_init__(self) -> None:
        problems = []
        if self.beams < 3:
            problems.append(f"beams must be at least 3, got {self.beams}")
        if not self.tolerance_sigmas > 0:
            problems.append(f"tolerance_sigmas must be > 0, got {self.tolerance_sigmas}")
        if not 0.0 <= self.lost_below <= self.found_above <= 1.0:
            problems.append(f"need 0 <= lost_below ({self.lost_below}) <= found_above "
                            f"({self.found_above}) <= 1")
        if not (self.window_xy > 0 and self.window_theta > 0 and 0 < self.margin <= 1):
            problems.append(f"window_xy, window_theta must be > 0 and margin in (0, 1], got "
                            f"{self.window_xy}, {self.window_theta}, {self.margin}")
        if not 1 <= self.lost_scans <= self.lost_window or self.found_scans < 1:
            problems.append(f"need 1 <= lost_scans <= lost_window and found_scans >= 1, got "
                            f"{self.lost_scans}, {self.lost_window}, {self.found_scans}")
        if problems:
            raise ConfigError([f"fit: {m}" for m in problems])

    @classmethod
    def from_section(cls, section: dict[str, Any] | None) -> FitParams:
        """From a mapping of the fields above (unknown keys are a ConfigError)."""
        section = dict(section or {})
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(section) - names)
        if unknown:
            raise ConfigError([f"fit: unknown keys {unknown}; known: {sorted(names)}"])
        return cls(**section)


def scan_fit(field: LikelihoodField, sigma_hit: float, scan: LaserScan, mount: Pose2D,
             pose: Pose2D, params: FitParams) -> float | None:
    """The explained fraction of ``scan`` seen from ``pose`` (module docstring); None when
    the scan has no usable beam."""
    beams = select_beams(scan, params.beams, mount, -1.0, params.max_range)
    if len(beams) == 0:
        return None
    return _explained(field, sigma_hit, beams.points, pose, params)


def _explained(field: LikelihoodField, sigma_hit: float, points: np.ndarray, pose: Pose2D,
               params: FitParams) -> float:
    ends = pose.transform_points(points)
    return float(np.mean(field.distance_at(ends) < params.tolerance_sigmas * sigma_hit))


class FitJudge:
    """``tracking`` / ``lost`` of a localiser from its scans and estimates (module
    docstring); starts tracking. ``lost_count`` counts the times it got lost,
    ``bad_run`` how many scans back the first of the last ``lost_scans`` bad ones was
    (when it just got lost: the scans since the estimate went wrong);
    ``explained`` and ``better`` (a pose explaining ``better_explained``, or None) are
    those of the last scan judged."""

    def __init__(self, grid: OccupancyGrid, field: LikelihoodField, sigma_hit: float,
                 mount: Pose2D, params: FitParams | None = None) -> None:
        self.params = params if params is not None else FitParams()
        self.grid = grid
        self.field = field
        self.sigma_hit = sigma_hit
        self.mount = mount
        self.state = "tracking"
        self.lost_count = 0
        self.bad_run = 0
        self.searches = 0
        self.explained: float | None = None
        self.better: Pose2D | None = None
        self.better_explained: float | None = None
        self._bad = 0
        self._good = 0
        self._recent: deque[bool] = deque()
        self._match_grid: Any = None

    @property
    def recovery(self) -> Pose2D | None:
        """The better pose of the last scan when it explains at least ``found_above``
        of it, the one a localiser may re-draw its particles round; else None."""
        if self.better is None or (self.better_explained or 0.0) < self.params.found_above:
            return None
        return self.better

    def _nearby_best(self, points: np.ndarray, pose: Pose2D) -> Pose2D:
        """The pose near ``pose`` whose view of ``points`` best fits the map."""
        from navexec.nav_stack.slam.field import build_match_grid
        from navexec.nav_stack.slam.matcher import MatchParams, match_scan, voxel_filter

        p = self.params
        if self._match_grid is None:
            occ = np.argwhere(self.grid.data == OCCUPIED)[:, ::-1].astype(float)
            self._match_grid = build_match_grid(
                self.grid.cell_to_world(occ), self.grid.resolution,
                max(self.sigma_hit, self.grid.resolution), p.window_xy + 1.0, levels=4)
        pts = voxel_filter(points, self.grid.resolution)
        self.searches += 1
        found = match_scan(self._match_grid, pts, pose, MatchParams(
            window_xy=p.window_xy, window_theta=p.window_theta, levels=4))
        return found.pose

    def judge(self, scan: LaserScan, pose: Pose2D) -> str:
        """Judge one scan seen from ``pose``; the state after it."""
        p = self.params
        beams = select_beams(scan, p.beams, self.mount, -1.0, p.max_range)
        self.better = self.better_explained = None
        if len(beams) < 3:
            self.explained = None
            return self.state
        e = _explained(self.field, self.sigma_hit, beams.points, pose, p)
        self.explained = e
        bad = False
        if e < p.lost_below and self.state == "tracking":
            best = self._nearby_best(beams.points, pose)
            e_best = _explained(self.field, self.sigma_hit, beams.points, best, p)
            if e_best - e >= p.margin:
                self.better, self.better_explained = best, e_best
                d = pose.between(best)
                bad = (math.hypot(d.x, d.y) >= p.min_jump_xy
                       or abs(d.theta) >= p.min_jump_theta)
        self._recent.append(bad)
        if len(self._recent) > p.lost_window:
            self._recent.popleft()
        flags = list(self._recent)
        bad_at = [i for i, b in enumerate(flags) if b]
        self._bad = len(bad_at)
        self.bad_run = (len(flags) - bad_at[-p.lost_scans]) if self._bad >= p.lost_scans else 0
        self._good = self._good + 1 if e >= p.found_above and not bad else 0
        if self.state == "tracking" and self._bad >= p.lost_scans:
            self.state = "lost"
            self.lost_count += 1
        elif self.state == "lost" and self._good >= p.found_scans:
            self.state = "tracking"
            self._recent.clear()
        return self.state
