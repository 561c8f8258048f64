"""The simulated world: a map, extra obstacles, QR codes on the floor and people walking.

A world file is YAML; paths in it are relative to its folder::

    name: lab
    seed: 7                        # every random thing in the simulation starts here
    map: lab_map.yaml              # a map_server map (the walls the robot's map knows)
    robot_start: [1.53, 1.47, 0.05]  # true pose of base_link in map [x, y, theta]
    obstacles:                     # extra polygons, not in the map
      - name: box
        polygon: [[3.0, 4.0], [3.4, 4.0], [3.4, 4.4]]
      - name: cart
        rect: [6.0, 2.0, 7.5, 3.0]  # [x_min, y_min, x_max, y_max]
        active: [10.0, 30.0]        # only there for 10 s <= t < 30 s (null end: for ever)
    codes:                         # QR codes lying on the floor
      - text: "initial_pos 1.5 1.5 0"
        pose: [1.5, 1.5, 0.0]      # centre of the code; theta = the code's "up" (+x)
        size: 0.06                 # side of the symbol (m), quiet zone excluded
    shown_codes: ["goal 4.6 2.55 0 map"]  # codes a person shows the camera
    people:
      - name: alice
        radius: 0.25
        speed: 0.7                 # m/s along the path
        mode: pingpong             # or loop (back to the first point, round again), once
                                   # (stays at the end), or leave (then leaves the map)
        start_delay: 2.0           # stands at the first point until then (s)
        path: [[4.0, 7.6], [4.0, 5.2]]
    points: {"1": [1.5, 1.5, 0.0]}  # named poses, for missions and tests

Only ``map`` is required. A code's text is checked to be a non-empty string and
nothing more: a malformed text on the floor is a legitimate scenario.

The occupancy model shared by collision checks and ray casting: a cell blocks when
its value is at least :data:`BLOCKING_VALUE` or negative (unknown cells count as
walls: a simulated map holds known cells wherever the robot can go, and anything off
the map is a wall too); an obstacle polygon blocks the cells whose centres lie
inside it (even-odd rule), the same rule :func:`rasterise_polygons` uses to draw the
shipped maps. Cells are squares of side ``resolution``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.hardware.sim.clearance import (
    disc_clearance,
    map_square_clearance,
    point_in_outline,
    square_clearance,
)
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.bounds import DURATION_LIMIT, on_map
from navexec.nav_stack.config.yamlio import read_yaml
from navexec.nav_stack.errors import ConfigError, MapError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid, load_map
from navexec.nav_stack.planner.search import jit

#: Cells with this value or more (or negative: unknown) block the robot and the rays.
BLOCKING_VALUE = 50

#: Side of the reference QR codes (m): about 74 px at 0.0008125 m/px.
DEFAULT_CODE_SIZE = 0.06
DEFAULT_PERSON_RADIUS = 0.25
PERSON_MODES = ("loop", "pingpong", "once", "leave")
#: Where a person who has left (mode "leave") is: far off any map, seen by nothing.
GONE = (1.0e6, 1.0e6)

# --------------------------------------------------------------------------- polygons


def _as_polygon(points: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError(f"a polygon needs (K >= 3, 2) points, got shape {p.shape}")
    return p


def polygon_area(polygon: ArrayLike) -> float:
    """Signed area (shoelace formula): positive when the vertices run counter-clockwise."""
    p = _as_polygon(polygon)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def points_in_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """(M,) True for the points inside ``polygon`` (even-odd rule, vectorised).

    A horizontal ray from each point to +x crosses the edges whose end points lie on
    both sides of the point's y; the point is inside when the count is odd. An edge
    from ``a`` to ``b`` is crossed when it straddles and
    ``x < a_x + (y - a_y)·(b_x - a_x) / (b_y - a_y)``, computed in that order (a
    compiled loop: the people check it every PLC cycle near the robot).
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    poly = _as_polygon(polygon)
    inside = np.zeros(len(pts), dtype=bool)
    if len(pts):
        _even_odd_kernel(np.ascontiguousarray(poly[:, 0]), np.ascontiguousarray(poly[:, 1]),
                         pts, inside)
    return inside


@jit
def _even_odd_kernel(lx, ly, pts, inside):
    for m in range(pts.shape[0]):
        inside[m] = point_in_outline(lx, ly, pts[m, 0], pts[m, 1])


def distance_to_polygon_edges(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.float64]:
    """(M,) distance from each point to the nearest edge of ``polygon`` (unsigned)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return fpt.edge_distance(_as_polygon(polygon), pts)


def signed_distance_to_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.float64]:
    """(M,) distance to the polygon's boundary, negative for points inside it."""
    d = distance_to_polygon_edges(points, polygon)
    return np.where(points_in_polygon(points, polygon), -d, d)


def _segments_cross(p1, p2, q1, q2) -> NDArray[np.bool_]:
    """Proper crossings of segment arrays p1p2 and q1q2 (broadcast; touching excluded)."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            c[..., 0] - a[..., 0]
        )

    d1 = orient(q1, q2, p1)
    d2 = orient(q1, q2, p2)
    d3 = orient(p1, p2, q1)
    d4 = orient(p1, p2, q2)
    return (d1 * d2 < 0.0) & (d3 * d4 < 0.0)


def polygon_self_intersects(polygon: ArrayLike) -> bool:
    """True when two non-adjacent edges of ``polygon`` cross."""
    p = _as_polygon(polygon)
    k = len(p)
    a, b = p, np.roll(p, -1, axis=0)
    cross = _segments_cross(a[:, None], b[:, None], a[None, :], b[None, :])
    i, j = np.triu_indices(k, 2)
    adjacent = (j - i) % k == k - 1  # the first and last edges share a vertex
    return bool(np.any(cross[i[~adjacent], j[~adjacent]]))


def _local_xy(grid: OccupancyGrid, xy: ArrayLike) -> NDArray[np.float64]:
    """Map-frame points in the grid's own axes (origin at the corner of cell (0, 0))."""
    p = np.asarray(xy, dtype=float)
    dx = p[..., 0] - grid.origin[0]
    dy = p[..., 1] - grid.origin[1]
    c, s = math.cos(grid.origin[2]), math.sin(grid.origin[2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def rasterise_polygons(grid: OccupancyGrid, polygons: Iterable[ArrayLike]) -> NDArray[np.bool_]:
    """(H, W) True for the cells of ``grid`` whose centres lie inside any polygon.

    Vectorised per polygon over the cells of its bounding box.
    """
    mask = np.zeros((grid.height, grid.width), dtype=bool)
    res = grid.resolution
    for poly in polygons:
        local = _local_xy(grid, _as_polygon(poly))
        lo = np.floor(local.min(axis=0) / res - 0.5).astype(int)
        hi = np.ceil(local.max(axis=0) / res - 0.5).astype(int)
        c0, r0 = max(lo[0], 0), max(lo[1], 0)
        c1, r1 = min(hi[0], grid.width - 1), min(hi[1], grid.height - 1)
        if c0 > c1 or r0 > r1:
            continue
        cols, rows = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
        centres = np.stack([(cols + 0.5) * res, (rows + 0.5) * res], axis=-1).reshape(-1, 2)
        inside = points_in_polygon(centres, local).reshape(cols.shape)
        mask[r0 : r1 + 1, c0 : c1 + 1] |= inside
    return mask


def blocked_cells(grid: OccupancyGrid) -> NDArray[np.bool_]:
    """(H, W) True for the cells that block (value >= BLOCKING_VALUE, or unknown)."""
    d = grid.data
    return (d >= BLOCKING_VALUE) | (d < 0)


# --------------------------------------------------------------------------- things


@dataclass(frozen=True)
class FloorCode:
    """A QR code lying on the floor.

    ``pose`` is in ``map``: the centre of the code and its heading, the code's own
    "up" (its +x, from the centre to the midpoint of its top edge). ``size`` is the
    side of the printed symbol in metres, quiet zone excluded.
    """

    text: str
    pose: Pose2D
    size: float = DEFAULT_CODE_SIZE

    def corners(self) -> NDArray[np.float64]:
        """(4, 2) map corners of the symbol: its top-left first, then clockwise seen
        from above (the order the detector reports them on screen)."""
        h = 0.5 * self.size
        local = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])
        return self.pose.transform_points(local)


@dataclass(frozen=True, eq=False)
class Person:
    """A person walking at constant ``speed`` along a polyline ``path`` (K >= 2, map).

    ``mode`` "loop" walks back from the last point to the first and round again
    (``direction`` -1: the other way round); "pingpong" turns round at each end;
    "once" walks the path once and stays at its end; "leave" walks it once and then
    has left the building (into a room or a lift off the map: at :data:`GONE`).
    Before ``start_delay`` seconds the person stands at the first point. A disc of
    ``radius`` for the lidar and for collisions.
    """

    name: str
    radius: float
    speed: float
    path: NDArray[np.float64]
    mode: str = "pingpong"
    start_delay: float = 0.0
    direction: int = 1  # loop: +1 along the path, -1 against it

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError(f"Person {self.name!r}: direction must be 1 or -1")
        path = np.array(self.path, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
            raise ValueError(f"Person {self.name!r}: path must be (K >= 2, 2), got {path.shape}")
        if not np.all(np.isfinite(path)):
            raise ValueError(f"Person {self.name!r}: path must be finite")
        if not (self.radius > 0.0 and math.isfinite(self.radius)):
            raise ValueError(f"Person {self.name!r}: radius must be > 0, got {self.radius}")
        if not (self.speed >= 0.0 and math.isfinite(self.speed)):
            raise ValueError(f"Person {self.name!r}: speed must be >= 0, got {self.speed}")
        if self.mode not in PERSON_MODES:
            raise ValueError(f"Person {self.name!r}: mode must be one of {PERSON_MODES}")
        if not (self.start_delay >= 0.0 and math.isfinite(self.start_delay)):
            raise ValueError(f"Person {self.name!r}: start_delay must be >= 0")
        path.flags.writeable = False
        walk = path
        if self.mode == "loop" and not np.array_equal(path[0], path[-1]):
            walk = np.vstack([path, path[:1]])
        seg = np.hypot(*np.diff(walk, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "_walk", walk)
        object.__setattr__(self, "_cum", cum)
        # the walk's columns, contiguous (np.interp would copy a column view each call)
        object.__setattr__(self, "_wx", np.ascontiguousarray(walk[:, 0]))
        object.__setattr__(self, "_wy", np.ascontiguousarray(walk[:, 1]))

    @property
    def length(self) -> float:
        """Length of one lap (loop: closed polyline) or of the path one way (pingpong)."""
        return float(self._cum[-1])

    def distance_walked(self, t: ArrayLike) -> NDArray[np.float64]:
        """Arc length walked by time ``t`` (0 before ``start_delay``)."""
        return self.speed * np.maximum(np.asarray(t, dtype=float) - self.start_delay, 0.0)

    def positions_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(..., 2) positions at times ``t`` (any shape), vectorised."""
        s = self.distance_walked(t)
        total = self._cum[-1]
        gone = s > total if self.mode == "leave" else None
        if total <= 0.0:
            s = np.zeros_like(s)
        elif self.mode == "loop":
            s = np.mod(s * self.direction, total)
        elif self.mode in ("once", "leave"):
            s = np.minimum(s, total)
        else:
            u = np.mod(s, 2.0 * total)
            s = np.where(u <= total, u, 2.0 * total - u)
        x = np.interp(s, self._cum, self._wx)
        y = np.interp(s, self._cum, self._wy)
        if gone is not None:
            x, y = np.where(gone, GONE[0], x), np.where(gone, GONE[1], y)
        return np.stack([x, y], axis=-1)

    def _xy(self, t: float) -> tuple[float, float]:
        """:meth:`positions_at` for one time, in Python floats (the simulator asks for
        every person several times a PLC cycle): the same operations on scalars."""
        s = self.speed * max(t - self.start_delay, 0.0)
        total = self._cum[-1]
        if self.mode == "leave" and s > total:
            return GONE
        if total <= 0.0:
            s = 0.0
        elif self.mode == "loop":
            s = (s * self.direction) % total
        elif self.mode in ("once", "leave"):
            s = min(s, total)
        else:
            u = s % (2.0 * total)
            s = u if u <= total else 2.0 * total - u
        return float(np.interp(s, self._cum, self._wx)), float(np.interp(s, self._cum, self._wy))

    def turned_back(self, t: float) -> Person | None:
        """The same person walking the other way from where they are at ``t`` (None
        when that cannot be expressed: before they started, or too early in the run)."""
        walked = float(self.distance_walked(t))
        total = self.length
        if walked <= 0.0 or total <= 0.0 or self.speed <= 0.0:
            return None
        if self.mode in ("once", "leave"):  # back the way they came, from where they are
            if walked >= total:
                return None
            x, y = self.position_at(t)
            done = self._cum <= walked
            back = np.vstack([[x, y], self._walk[done][::-1]])
            if len(back) < 2 or np.allclose(back[0], back[-1]):
                return None
            return replace(self, path=back, start_delay=t)
        if self.mode == "pingpong":
            u = walked % (2.0 * total)
            delay, direction = t - (2.0 * total - u) / self.speed, self.direction
        else:
            s0 = (walked * self.direction) % total
            direction = -self.direction
            delay = t - ((total - s0) if direction < 0 else s0) / self.speed
        if delay < 0.0:
            return None
        return replace(self, start_delay=delay, direction=direction)

    def position_at(self, t: float) -> tuple[float, float]:
        """Position ``(x, y)`` in map at time ``t``."""
        x, y = self._xy(float(t))
        return float(x), float(y)


@dataclass(frozen=True, eq=False)
class TimedObstacle:
    """An obstacle polygon (map frame) present only while ``active[0] <= t < active[1]``."""

    polygon: NDArray[np.float64]
    active: tuple[float, float] = (-math.inf, math.inf)
    name: str = ""

    def __post_init__(self) -> None:
        poly = np.array(_as_polygon(self.polygon), dtype=float)
        poly.flags.writeable = False
        object.__setattr__(self, "polygon", poly)
        t0, t1 = (float(v) for v in self.active)
        if not t0 < t1:
            raise ValueError(f"TimedObstacle {self.name!r}: active needs start < end")
        object.__setattr__(self, "active", (t0, t1))

    def is_active(self, t: ArrayLike) -> NDArray[np.bool_]:
        """True where the obstacle is present at ``t``."""
        t = np.asarray(t, dtype=float)
        return (t >= self.active[0]) & (t < self.active[1])


# --------------------------------------------------------------------------- world


@dataclass(eq=False)
class World:
    """Everything the simulated robot can bump into, see or read.

    ``grid`` is the map as loaded; ``obstacles`` extra static polygons (map frame)
    that are not in the map; ``timed_obstacles`` polygons present only for a time
    window; ``codes`` the QR codes on the floor; ``shown_codes`` the texts a person
    shows the camera; ``people`` the people walking; ``robot_start`` the robot's
    true starting pose; ``points`` named poses. Derived grids are cached: change a
    world with :meth:`with_changes` (or :meth:`with_obstacle`), never in place.
    """

    grid: OccupancyGrid
    obstacles: list[NDArray[np.float64]] = field(default_factory=list)
    codes: list[FloorCode] = field(default_factory=list)
    people: list[Person] = field(default_factory=list)
    robot_start: Pose2D = field(default_factory=Pose2D)
    seed: int = 0
    name: str = "world"
    source: Path | None = None
    timed_obstacles: list[TimedObstacle] = field(default_factory=list)
    shown_codes: list[str] = field(default_factory=list)
    points: dict[str, Pose2D] = field(default_factory=dict)
    _cache: dict[Any, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.obstacles = [np.array(_as_polygon(p), dtype=float) for p in self.obstacles]

    # -- changes ----------------------------------------------------------------------
    def with_changes(self, **changes: Any) -> World:
        """A copy with some fields replaced (``dataclasses.replace``; caches start empty)."""
        return dataclasses.replace(self, **changes)

    def with_obstacle(
        self,
        polygon: ArrayLike,
        active: tuple[float, float] | None = None,
        name: str = "",
    ) -> World:
        """A copy with one more obstacle: static, or present only during ``active``.

        E.g. ``world.with_obstacle(rect_polygon(x0, y0, x1, y1), active=(0.0, 20.0))``
        blocks a corridor for the first 20 s.
        """
        if active is None:
            return self.with_changes(obstacles=[*self.obstacles, _as_polygon(polygon)])
        timed = TimedObstacle(np.asarray(polygon, dtype=float), tuple(active), name)
        return self.with_changes(timed_obstacles=[*self.timed_obstacles, timed])

    # -- occupancy --------------------------------------------------------------------
    @property
    def resolution(self) -> float:
        """Side of a cell (m)."""
        return self.grid.resolution

    def static_grid(self) -> OccupancyGrid:
        """The map with the static obstacles drawn in as occupied cells (cached)."""
        if "static_grid" not in self._cache:
            data = self.grid.data.copy()
            if self.obstacles:
                data[rasterise_polygons(self.grid, self.obstacles)] = OCCUPIED
            self._cache["static_grid"] = dataclasses.replace(self.grid, data=data)
        return self._cache["static_grid"]

    def active_key(self, t: ArrayLike) -> NDArray[np.int64]:
        """Which timed obstacles are present at each ``t``, as a bit mask per time."""
        t = np.asarray(t, dtype=float)
        key = np.zeros(t.shape, dtype=np.int64)
        for i, ob in enumerate(self.timed_obstacles):
            key |= ob.is_active(t).astype(np.int64) << i
        return key

    def blocked_for_key(self, key: int) -> NDArray[np.bool_]:
        """(H, W) blocked cells with the timed obstacles of bit mask ``key`` (cached)."""
        ck = ("blocked", int(key))
        if ck not in self._cache:
            mask = blocked_cells(self.static_grid())
            polys = [ob.polygon for i, ob in enumerate(self.timed_obstacles) if key >> i & 1]
            if polys:
                mask = mask | rasterise_polygons(self.grid, polys)
            mask.flags.writeable = False
            self._cache[ck] = mask
        return self._cache[ck]

    def blocked(self, t: float = 0.0) -> NDArray[np.bool_]:
        """(H, W) cells that block the robot and the rays at time ``t`` (read-only)."""
        return self.blocked_for_key(int(self.active_key(t)))

    def room_for_key(self, key: int) -> NDArray[np.float64]:
        """(H, W) distance from each cell's centre to the nearest edge of a cell
        blocked with the timed obstacles of ``key``, metres (cached; read-only)."""
        from scipy.ndimage import distance_transform_edt

        ck = ("room", int(key))
        if ck not in self._cache:
            res = self.resolution
            room = distance_transform_edt(~self.blocked_for_key(key)) * res - 0.5 * res
            room.flags.writeable = False
            self._cache[ck] = room
        return self._cache[ck]

    def room(self, t: float = 0.0) -> NDArray[np.float64]:
        """:meth:`room_for_key` at time ``t``."""
        return self.room_for_key(int(self.active_key(t)))

    def obstacles_at(self, t: float) -> list[NDArray[np.float64]]:
        """The obstacle polygons present at ``t`` (static ones and active timed ones)."""
        return [*self.obstacles, *(o.polygon for o in self.timed_obstacles if o.is_active(t))]

    def people_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(P, 3) ``[x, y, radius]`` of every person at ``t``; (..., P, 3) for array ``t``."""
        if isinstance(t, float | int):
            out = np.empty((len(self.people), 3))
            for i, person in enumerate(self.people):
                out[i, 0], out[i, 1] = person._xy(float(t))
                out[i, 2] = person.radius
            return out
        t = np.asarray(t, dtype=float)
        out = np.empty((*t.shape, len(self.people), 3))
        for i, person in enumerate(self.people):
            out[..., i, :2] = person.positions_at(t)
            out[..., i, 2] = person.radius
        return out

    # -- collisions -------------------------------------------------------------------
    def polygon_clearance(
        self, polygon: ArrayLike, t: float = 0.0, max_distance: float = 1.0
    ) -> float:
        """Smallest distance from ``polygon`` (map frame) to anything solid at ``t``.

        Solid: the blocked cells (squares, see the module docstring; off the map
        counts as blocked) and the people's discs. 0 when the polygon touches or
        overlaps a blocked cell, negative (the depth) when it overlaps a person;
        capped at ``max_distance``. Exact in this model (compiled kernels over the
        cells of the polygon's neighbourhood and the people, :mod:`hardware.sim.clearance`:
        well under a millisecond; a smaller cap is cheaper).
        """
        poly = _as_polygon(polygon)
        best = min(float(max_distance), self._static_clearance(poly, t, float(max_distance)))
        if self.people:
            best = min(best, disc_clearance(poly, self.people_at(t)))
        return best

    def clearance(
        self, footprint: ArrayLike, pose: Pose2D, t: float = 0.0, max_distance: float = 1.0
    ) -> float:
        """:meth:`polygon_clearance` of the robot's ``footprint`` (N, 2, base_link) at
        ``pose`` (map_T_base_link)."""
        return self.polygon_clearance(pose.transform_points(footprint), t, max_distance)

    def collides(
        self, footprint: ArrayLike, pose: Pose2D, t: float = 0.0, margin: float = 0.0
    ) -> bool:
        """True when the footprint at ``pose`` comes within ``margin`` of anything solid
        (touching counts as a collision)."""
        res = self.resolution
        return self.clearance(footprint, pose, t, max_distance=margin + res) <= margin

    def is_free(self, polygon: ArrayLike, t: float = 0.0) -> bool:
        """True when ``polygon`` (map frame) touches nothing solid at ``t``."""
        return self.polygon_clearance(polygon, t, max_distance=self.resolution) > 0.0

    def _static_clearance(self, poly: NDArray[np.float64], t: float, max_d: float) -> float:
        grid = self.grid
        res = grid.resolution
        if math.isfinite(max_d):  # the same steps as below, in one compiled call
            return map_square_clearance(poly, self.blocked(t), res, grid.origin, max_d)
        local = _local_xy(grid, poly)
        lo = np.floor((local.min(axis=0) - max_d) / res).astype(int) - 1
        hi = np.floor((local.max(axis=0) + max_d) / res).astype(int) + 1
        window = (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
        return square_clearance(local, self.blocked(t), res, window, max_d)


def rect_polygon(x_min: float, y_min: float, x_max: float, y_max: float) -> NDArray[np.float64]:
    """(4, 2) counter-clockwise corners of an axis-aligned rectangle."""
    return np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]], float)


# --------------------------------------------------------------------------- loading


class WorldError(ConfigError):
    """A world file is missing, malformed or inconsistent; lists every problem."""


_TOP_KEYS = (
    "name",
    "seed",
    "map",
    "robot_start",
    "obstacles",
    "codes",
    "shown_codes",
    "people",
    "points",
    "description",
)
_OBSTACLE_KEYS = ("name", "polygon", "rect", "active")
#: Physical ranges of a world's things (a world is a file a user writes): a floor code
#: printed on up to 1 m of paper, a person up to 1 m across who walks up to 3 m/s
#: (a brisk walk is 1.5 m/s; a robot among runners is not what these worlds model).
MAX_CODE_SIZE = 1.0  # m
MAX_PERSON_RADIUS = 1.0  # m
MAX_PERSON_SPEED = 3.0  # m/s

_CODE_KEYS = ("text", "pose", "size", "note")
_PERSON_KEYS = ("name", "radius", "speed", "path", "mode", "start_delay")


class _Checker:
    """Collects problems as ``key.path (line N): message``."""

    def __init__(self, lines: dict[tuple[Any, ...], int]) -> None:
        self.lines = lines
        self.problems: list[str] = []

    @staticmethod
    def name(path: Sequence[Any]) -> str:
        out = ""
        for k in path:
            out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
        return out

    def bad(self, path: Sequence[Any], msg: str) -> None:
        line = self.lines.get(tuple(path))
        where = f" (line {line})" if line else ""
        self.problems.append(f"{self.name(path)}{where}: {msg}")

    def number(
        self, value: Any, path: Sequence[Any], *, ge: float | None = None,
        gt: float | None = None, le: float | None = None,
    ) -> float | None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.bad(path, f"must be a number, got {value!r}")
            return None
        v = float(value)
        if not math.isfinite(v):
            self.bad(path, f"must be finite, got {value!r}")
            return None
        if ge is not None and v < ge:
            self.bad(path, f"must be >= {ge:g}, got {v:g}")
            return None
        if gt is not None and v <= gt:
            self.bad(path, f"must be > {gt:g}, got {v:g}")
            return None
        if le is not None and v > le:
            self.bad(path, f"must be <= {le:g}, got {v:g}")
            return None
        return v

    def numbers(self, value: Any, n: int, path: Sequence[Any], what: str) -> list[float] | None:
        if not isinstance(value, list) or len(value) != n:
            self.bad(path, f"must be {what}, got {value!r}")
            return None
        vals = [self.number(v, (*path, i)) for i, v in enumerate(value)]
        return None if any(v is None for v in vals) else [float(v) for v in vals]

    def pose(self, value: Any, path: Sequence[Any]) -> Pose2D | None:
        v = self.numbers(value, 3, path, "a list [x, y, theta]")
        return None if v is None else Pose2D(*v)

    def points(self, value: Any, path: Sequence[Any], minimum: int) -> NDArray | None:
        if not isinstance(value, list) or len(value) < minimum:
            n = len(value) if isinstance(value, list) else None
            got = f"{n} points" if n is not None else repr(value)
            self.bad(path, f"needs at least {minimum} points [[x, y], ...], got {got}")
            return None
        pts = [self.numbers(p, 2, (*path, i), "a point [x, y]") for i, p in enumerate(value)]
        if any(p is None for p in pts):
            return None
        return np.array(pts, dtype=float)

    def mapping(self, value: Any, path: Sequence[Any], allowed: Sequence[str]) -> dict | None:
        if not isinstance(value, dict):
            self.bad(path, f"must be a mapping, got {type(value).__name__}")
            return None
        for key in value:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), allowed, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.bad((*path, key), f"unknown key{hint}; known: {', '.join(allowed)}")
        return value

    def string(self, value: Any, path: Sequence[Any]) -> str | None:
        if not isinstance(value, str) or not value.strip():
            self.bad(path, f"must be a non-empty string, got {value!r}")
            return None
        return value

    def sequence(self, doc: dict, key: str) -> list:
        value = doc.get(key, [])
        if value is None:
            return []
        if not isinstance(value, list):
            self.bad((key,), f"must be a list, got {type(value).__name__}")
            return []
        return value


def _load_obstacle(ck: _Checker, item: Any, path: tuple[Any, ...]):
    if isinstance(item, list):
        item = {"polygon": item}
    m = ck.mapping(item, path, _OBSTACLE_KEYS)
    if m is None:
        return None
    name = ""
    if "name" in m:
        name = ck.string(m["name"], (*path, "name")) or ""
    if ("polygon" in m) == ("rect" in m):
        ck.bad(
            path,
            "needs exactly one of 'polygon' ([[x, y], ...]) or 'rect' "
            "([x_min, y_min, x_max, y_max])",
        )
        return None
    poly: NDArray | None
    if "rect" in m:
        r = ck.numbers(m["rect"], 4, (*path, "rect"), "a list [x_min, y_min, x_max, y_max]")
        if r is None:
            return None
        if not (r[0] < r[2] and r[1] < r[3]):
            ck.bad((*path, "rect"), f"needs x_min < x_max and y_min < y_max, got {r}")
            return None
        poly = rect_polygon(*r)
    else:
        poly = ck.points(m["polygon"], (*path, "polygon"), 3)
        if poly is None:
            return None
        if polygon_self_intersects(poly):
            ck.bad((*path, "polygon"), "crosses itself (edges intersect)")
            return None
        if abs(polygon_area(poly)) < 1e-9:
            ck.bad((*path, "polygon"), "has no area (its points are on one line)")
            return None
    if "active" not in m or m["active"] is None:
        return poly
    act = m["active"]
    if not isinstance(act, list) or len(act) != 2:
        ck.bad((*path, "active"), f"must be [t_start, t_end] (s), got {act!r}")
        return None
    t0 = ck.number(act[0], (*path, "active", 0))
    t1 = math.inf if act[1] is None else ck.number(act[1], (*path, "active", 1))
    if t0 is None or t1 is None:
        return None
    if not t0 < t1:
        ck.bad((*path, "active"), f"needs t_start < t_end, got [{t0:g}, {t1:g}]")
        return None
    return TimedObstacle(poly, (t0, t1), name)


def _load_code(ck: _Checker, item: Any, path: tuple[Any, ...]) -> FloorCode | None:
    m = ck.mapping(item, path, _CODE_KEYS)
    if m is None:
        return None
    for key in ("text", "pose"):
        if key not in m:
            ck.bad(path, f"missing required key '{key}'")
    text = ck.string(m["text"], (*path, "text")) if "text" in m else None
    pose = ck.pose(m["pose"], (*path, "pose")) if "pose" in m else None
    size = DEFAULT_CODE_SIZE
    if "size" in m:
        size = ck.number(m["size"], (*path, "size"), gt=0.0, le=MAX_CODE_SIZE)
    if text is None or pose is None or size is None:
        return None
    return FloorCode(text, pose, size)


def _load_person(ck: _Checker, item: Any, path: tuple[Any, ...], index: int) -> Person | None:
    m = ck.mapping(item, path, _PERSON_KEYS)
    if m is None:
        return None
    for key in ("speed", "path"):
        if key not in m:
            ck.bad(path, f"missing required key '{key}'")
    name = ck.string(m["name"], (*path, "name")) if "name" in m else f"person{index}"
    radius = DEFAULT_PERSON_RADIUS
    if "radius" in m:
        radius = ck.number(m["radius"], (*path, "radius"), gt=0.0, le=MAX_PERSON_RADIUS)
    speed = (ck.number(m["speed"], (*path, "speed"), ge=0.0, le=MAX_PERSON_SPEED)
             if "speed" in m else None)
    pts = ck.points(m["path"], (*path, "path"), 2) if "path" in m else None
    mode = m.get("mode", "pingpong")
    if mode not in PERSON_MODES:
        ck.bad((*path, "mode"), f"must be one of {', '.join(PERSON_MODES)}, got {mode!r}")
        mode = None
    delay = 0.0
    if "start_delay" in m:
        delay = ck.number(m["start_delay"], (*path, "start_delay"), ge=0.0,
                          le=DURATION_LIMIT)
    if any(v is None for v in (name, radius, speed, pts, mode, delay)):
        return None
    return Person(name, radius, speed, pts, mode, delay)


def load_world(path: str | Path) -> World:
    """Read and check a world file; every problem is reported in one :class:`WorldError`.

    Each problem names the key path and its line, e.g.
    ``people[1].speed (line 40): must be >= 0, got -1``; a broken map names the map.
    """
    path = Path(path)
    source = str(path)
    try:
        doc, lines, dups = read_yaml(path)
    except ConfigError as exc:
        raise WorldError(exc.problems, source) from None
    ck = _Checker(lines)
    ck.problems.extend(dups)
    if doc is None:
        raise WorldError(["empty file: a world needs at least a 'map'"], source)
    if not isinstance(doc, dict):
        raise WorldError([f"top level must be a mapping, got {type(doc).__name__}"], source)
    ck.mapping(doc, (), _TOP_KEYS)

    grid: OccupancyGrid | None = None
    if "map" not in doc:
        ck.problems.append("missing required key 'map' (a map_server YAML file)")
    elif ck.string(doc["map"], ("map",)) is not None:
        map_path = Path(doc["map"])
        if not map_path.is_absolute():
            map_path = path.parent / map_path
        try:
            grid = load_map(map_path)
        except MapError as exc:
            ck.bad(("map",), str(exc))

    name = path.stem
    if "name" in doc:
        name = ck.string(doc["name"], ("name",)) or name
    if "description" in doc and not isinstance(doc["description"], str):
        ck.bad(("description",), f"must be a string, got {doc['description']!r}")
    seed = 0
    if "seed" in doc:
        raw = doc["seed"]
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
            ck.bad(("seed",), f"must be an integer >= 0, got {raw!r}")
        else:
            seed = raw

    start = Pose2D()
    if "robot_start" in doc:
        start = ck.pose(doc["robot_start"], ("robot_start",)) or start

    static: list[NDArray] = []
    timed: list[TimedObstacle] = []
    for i, item in enumerate(ck.sequence(doc, "obstacles")):
        ob = _load_obstacle(ck, item, ("obstacles", i))
        if isinstance(ob, TimedObstacle):
            timed.append(ob)
        elif ob is not None:
            static.append(ob)

    codes = []
    for i, item in enumerate(ck.sequence(doc, "codes")):
        code = _load_code(ck, item, ("codes", i))
        if code is not None:
            if grid is not None and not on_map(code.pose.x, code.pose.y, grid):
                ck.bad(("codes", i, "pose"), f"({code.pose.x:g}, {code.pose.y:g}) is off the map")
            codes.append(code)

    shown = []
    for i, item in enumerate(ck.sequence(doc, "shown_codes")):
        text = item.get("text") if isinstance(item, dict) else item
        text = ck.string(text, ("shown_codes", i))
        if text is not None:
            shown.append(text)

    people = []
    for i, item in enumerate(ck.sequence(doc, "people")):
        person = _load_person(ck, item, ("people", i), i)
        if person is not None:
            if grid is not None:
                for k, p in enumerate(person.path):
                    if not on_map(*p, grid):
                        ck.bad(("people", i, "path", k), f"({p[0]:g}, {p[1]:g}) is off the map")
            people.append(person)

    points: dict[str, Pose2D] = {}
    raw_points = doc.get("points", {}) or {}
    if not isinstance(raw_points, dict):
        ck.bad(("points",), f"must be a mapping name: [x, y, theta], got {raw_points!r}")
    else:
        for key, value in raw_points.items():
            pose = ck.pose(value, ("points", key))
            if pose is not None:
                points[str(key)] = pose

    world = None
    if grid is not None:
        world = World(
            grid=grid,
            obstacles=static,
            codes=codes,
            people=people,
            robot_start=start,
            seed=seed,
            name=name,
            source=path,
            timed_obstacles=timed,
            shown_codes=shown,
            points=points,
        )
        if "robot_start" in doc and not ck.problems:
            cell = grid.world_to_cell(np.array([start.x, start.y]))
            if not grid.in_bounds(cell):
                ck.bad(("robot_start",), f"({start.x:g}, {start.y:g}) is off the map")
            elif world.blocked(0.0)[cell[1], cell[0]]:
                ck.bad(
                    ("robot_start",),
                    f"({start.x:g}, {start.y:g}) is in a blocked cell (wall, obstacle or unknown)",
                )
    if ck.problems:
        raise WorldError(ck.problems, source)
    assert world is not None
    return world
