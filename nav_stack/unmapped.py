"""What the map does not have, near the body: who stands in the robot's way.

A scan point on the map's free space, farther than ``map_tolerance`` from every
cell the map calls occupied or unknown, is not the building's: a person, a trolley,
a box. When at least ``min_points`` such points lie within ``near`` of the body, the
robot's way may clear by itself, and a robot among people waits for it before it
calls its controller failed (:class:`behaviours.follow_path.FollowPath`,
``navexec.people.wait``). The map's own walls never count, so a robot wedged in a
corner of the building recovers at once instead of waiting for the wall to leave.

``map_tolerance`` covers the localisation's error and the lidar's noise: a wall
point seen a little off the map's wall is still the wall's.

A robot whose plan goes round what is in the way (:func:`plan_goes_round`: the plan
near the body keeps its half width and ``pass_gap`` from every point of it) has room
to pass and does not wait: a person it can pass is no reason to stand behind them.
Plans are made to leave it that room (:func:`keep_out`): global_planner's traversal
cost is capped just below lethal (``lethal_cost − 1``), so within the inflation's
steep part every cell costs the same and a plan passes a person at the inscribed
radius, a centimetre off them, where a person walking their line cannot get by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import distance_transform_edt

from navexec.nav_stack.costmap.grid import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    Costmap2D,
)
from navexec.nav_stack.footprint import as_polygon, signed_distance
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.planner.search import jit, once


@jit
def _lookup_cells(points: NDArray[np.float64], ox: float, oy: float, res: float,
                  clear: NDArray[np.bool_], out: NDArray[np.bool_]) -> None:
    """``out[i]``: ``clear`` at the cell holding ``points[i]`` (floor of the offset from
    the origin in cells, as :meth:`Costmap2D.world_to_cell`), False off the grid."""
    h, w = clear.shape
    for i in range(points.shape[0]):
        fx = math.floor((points[i, 0] - ox) / res)
        fy = math.floor((points[i, 1] - oy) / res)
        if fx >= 0.0 and fx < w and fy >= 0.0 and fy < h:
            out[i] = clear[int(fy), int(fx)]
        else:
            out[i] = False


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) the cell lookup ahead of use."""
    _lookup_cells(np.zeros((1, 2)), 0.0, 0.0, 1.0, np.ones((1, 1), np.bool_),
                  np.empty(1, np.bool_))


@dataclass(frozen=True)
class WaitParams:
    """How the robot waits for its way to clear (``navexec.people``; metres, seconds)."""

    wait: float = 45.0
    near: float = 0.5
    map_tolerance: float = 0.15
    min_points: int = 2
    pass_gap: float = 0.1
    aside_after: float = 5.0
    aside_reach: float = 1.0
    aside_room: float = 0.5
    aside_tries: int = 3
    aside_blocked: float = 1.0
    predict: float = 0.0
    head_on: float = 0.7854

    @classmethod
    def from_section(cls, section: Any) -> WaitParams:
        """From the profile's ``navexec.people`` section (a mapping)."""
        return cls(**{k: section[k] for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class InTheWay:
    """The unmapped points near the body: how many, the nearest's distance (m; inf
    when none), and where they are (``where``: (points, 2), map)."""

    points: int
    nearest: float
    where: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 2)))

    def __bool__(self) -> bool:
        return self.points > 0


class UnmappedWatch:
    """Finds scan points the static map does not explain within ``near`` (m) of the
    body (``footprint``, base_link), ``min_points`` or more (fewer are noise)."""

    def __init__(self, static_map: Costmap2D, footprint: ArrayLike, *, near: float,
                 map_tolerance: float, min_points: int = 2) -> None:
        if not near >= 0.0 or not map_tolerance >= 0.0 or min_points < 1:
            raise ValueError("near and map_tolerance must be >= 0 and min_points >= 1, got "
                             f"{near}, {map_tolerance}, {min_points}")
        self.map = static_map
        self.footprint = as_polygon(footprint)
        self.near = float(near)
        self.map_tolerance = float(map_tolerance)
        self.min_points = int(min_points)
        free = static_map.data == FREE_SPACE
        # distance from each free cell's centre to the nearest cell that is not free
        self._room = distance_transform_edt(free).astype(np.float32) * static_map.resolution
        reach = np.hypot(*self.footprint.T).max()
        self._reach = float(reach + self.near)
        self._clear_for: float | None = None
        self._clear_grid = np.zeros((0, 0), dtype=np.bool_)
        self._clear()
        warm_up()

    @property
    def reach(self) -> float:
        """How far from base_link a point in the way can be (m): the body's reach plus
        ``near``."""
        return self._reach

    def unmapped(self, points_map: ArrayLike) -> NDArray[np.bool_]:
        """Which points (..., 2), in map, lie on free space farther than
        ``map_tolerance`` from anything the map has (off the map: False)."""
        p = np.asarray(points_map, dtype=float)
        flat = np.ascontiguousarray(p.reshape(-1, 2))
        out = np.empty(len(flat), dtype=np.bool_)
        ox, oy = self.map.origin
        _lookup_cells(flat, float(ox), float(oy), float(self.map.resolution), self._clear(),
                      out)
        return out.reshape(p.shape[:-1])

    def _clear(self) -> NDArray[np.bool_]:
        """Per map cell, whether a point in it is unmapped: its room less half a cell
        (a cell's room is measured from its centre: a point may be half a cell nearer)
        beyond ``map_tolerance``. Made once per tolerance, so a lookup is one read."""
        tol = self.map_tolerance
        if self._clear_for != tol:
            self._clear_grid = np.ascontiguousarray(
                self._room - 0.5 * self.map.resolution > tol
            )
            self._clear_for = tol
        return self._clear_grid

    def check(self, points_base: ArrayLike, pose: Pose2D) -> InTheWay:
        """The unmapped points of a scan (``points_base``: (M, 2) in base_link) within
        ``near`` of the body at ``pose`` (map)."""
        p = np.asarray(points_base, dtype=float).reshape(-1, 2)
        p = p[np.hypot(p[:, 0], p[:, 1]) <= self._reach]
        if len(p) < self.min_points:
            return InTheWay(0, float("inf"))
        d = signed_distance(self.footprint, p)
        p, d = p[d <= self.near], d[d <= self.near]
        if len(p) < self.min_points:
            return InTheWay(0, float("inf"))
        xy = pose.transform_points(p)
        keep = self.unmapped(xy)
        if int(keep.sum()) < self.min_points:
            return InTheWay(0, float("inf"))
        return InTheWay(int(keep.sum()), float(d[keep].min()), xy[keep])


def unmapped_in_scan(watch: UnmappedWatch, points_base: ArrayLike,
                     pose: Pose2D) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every point of a scan (``points_base``, (M, 2)) the map does not have, in map,
    with its distance from the body (m)."""
    p = np.asarray(points_base, dtype=float).reshape(-1, 2)
    xy = pose.transform_points(p)
    keep = watch.unmapped(xy)
    return xy[keep], signed_distance(watch.footprint, p[keep])


def plan_goes_round(path: ArrayLike, pose: Pose2D, way: InTheWay, window: float,
                    half_width: float, gap: float) -> bool:
    """Whether the plan (``path``: (N, 2+) map poses) passes what is in the way with
    room: its stretch from the point nearest the robot onward, while within ``window``
    (m) of base_link, reaches past the farthest point in the way and keeps
    ``half_width`` + ``gap`` (m) from every one of them."""
    pts = np.atleast_2d(np.asarray(path, dtype=float))
    if len(pts) < 2 or not way:
        return False
    here = np.array([pose.x, pose.y])
    d = np.hypot(*(pts[:, :2] - here).T)
    i0 = int(np.argmin(d))
    ahead = d[i0:] <= window
    n = len(ahead) if ahead.all() else int(np.argmin(ahead))
    stretch = pts[i0:i0 + n, :2]
    if len(stretch) < 2 or d[i0:i0 + n].max() < np.hypot(*(way.where - here).T).max():
        return False
    off = np.hypot(stretch[:, None, 0] - way.where[None, :, 0],
                   stretch[:, None, 1] - way.where[None, :, 1])
    return bool(off.min() >= half_width + gap)


def keep_out(costmap: Costmap2D, points: ArrayLike, inscribed: float, gap: float,
             body_gap: ArrayLike | None = None) -> Costmap2D:
    """A copy of ``costmap`` for planning round ``points`` (map, (K, 2): what the map
    does not have) with ``gap`` (m) to spare: cells within ``gap`` of a point are
    LETHAL (the body keeps it, for a planner that checks the footprint), within
    ``inscribed + gap`` at least INSCRIBED (base_link keeps it, for one that checks
    the inscribed circle). ``body_gap`` (K,): each point's distance from the body now;
    points nearer than ``gap`` are left as they are (the start must stay free)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if body_gap is not None:
        pts = pts[np.asarray(body_gap, dtype=float).reshape(-1) >= gap]
    out = costmap.copy()
    if len(pts) == 0 or gap <= 0.0:
        return out
    res = costmap.resolution
    r = int(np.ceil((inscribed + gap) / res))
    dc, dr = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    cells = costmap.world_to_cell(pts)
    centre = costmap.cell_to_world(cells)
    # each point's distance to the cells round its own: offsets plus the point's place
    # in its cell
    off = (np.stack([dc, dr], -1)[None] * res
           + (centre - pts)[:, None, None, :])
    d = np.hypot(off[..., 0], off[..., 1])
    col = cells[:, None, None, 0] + dc[None]
    row = cells[:, None, None, 1] + dr[None]
    ok = costmap.in_bounds(np.stack([col, row], -1)) & (d <= inscribed + gap)
    data = out.data
    flat = data.reshape(-1)
    idx = row[ok] * costmap.width + col[ok]
    lethal = d[ok] <= gap
    np.maximum.at(flat, idx[~lethal], np.uint8(INSCRIBED_INFLATED_OBSTACLE))
    flat[idx[lethal]] = LETHAL_OBSTACLE
    return out
