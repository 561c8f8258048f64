"""costmap_2d's layers: static, obstacle and inflation, on a master uint8 grid.

Each layer follows its costmap_2d plugin (ros-planning/navigation, noetic):

* :class:`StaticLayer` (``static_layer.cpp``): a map_server grid read through
  ``interpretValue``: the map's unknown value -> NO_INFORMATION (255) when
  ``track_unknown_space`` else FREE (0); a value >= ``lethal_cost_threshold`` ->
  LETHAL (254); otherwise FREE in a trinary costmap, or ``trunc(value / lethal · 254)``
  when ``trinary_costmap`` is false. Values are compared as bytes, as the C++ does
  (-1 is 255). It overwrites the master grid (``use_maximum``: maximum instead).
  A non-rolling costmap takes the map's size, resolution and origin; a rolling one
  samples the map at each window cell's centre.
* :class:`ObstacleLayer` (``obstacle_layer.cpp``): its own grid, NO_INFORMATION at
  the start with ``track_unknown_space`` else FREE. Per observation: first clear, then
  mark. Clearing traces costmap_2d's Bresenham line from the sensor's cell to each
  return (end points off the grid are first moved onto its edge along the ray),
  at most ``ceil(raytrace_range / resolution)`` cells, setting FREE, the end cell
  too. Marking sets LETHAL at returns with distance < ``obstacle_range`` from the
  sensor. Then ``footprint_clearing_enabled`` frees the cells under the (padded)
  footprint. The layer goes into the master grid by maximum (``combination_method``
  1; its NO_INFORMATION cells are skipped and anything beats a NO_INFORMATION master
  cell) or by overwrite (0; NO_INFORMATION skipped).
* :class:`InflationLayer` (``inflation_layer.cpp``): for every cell within
  ``R = ceil(inflation_radius / resolution)`` cells of a LETHAL master cell, with
  ``d`` the Euclidean distance in cells to the nearest one: ``d = 0`` -> 254;
  ``d·res <= inscribed_radius`` -> 253; else ``trunc(252 · exp(-cost_scaling_factor
  · (d·res - inscribed_radius)))``. The cell takes the maximum of old and new, except
  that a NO_INFORMATION cell is only overwritten by a cost >= 253 (or by any cost > 0
  with ``inflate_unknown``). Note the cut is at ``R`` whole cells, so cells slightly
  beyond ``inflation_radius`` (but within ``R``) still get the exponential cost, as in
  ROS; and R = 0 disables the layer.

Where navexec differs, on purpose:

* Inflation uses an exact Euclidean distance transform (OpenCV's Felzenszwalb
  transform, or SciPy's), which gives each cell its truly nearest LETHAL cell.
  costmap_2d's wavefront inherits the obstacle from the neighbour it was reached
  from, which can now and then settle on a slightly farther one; the exact distance
  is what its cost function means.
* A ray without a return clears a free ray up to the scan's ``range_max`` (less
  0.1 mm) when the source has ``inf_is_valid``. ROS does this for +inf ranges; here
  NaN counts too, since :class:`~nav_stack.scan.LaserScan` writes "no return" as NaN
  (the LD06 sends 0). ROS also *marks* that invented end point when ``obstacle_range``
  exceeds ``range_max`` (its own comment calls that a misconfiguration); here it is
  never marked.
* Heights are not modelled (2-D scans): ``min/max_obstacle_height`` are not applied.
* ``obstacle_timeout`` (navexec, seconds, 0 = off, the ROS behaviour): a LETHAL cell
  of the obstacle layer that has not been marked again for that long is set FREE.
  The lidar's blind sectors otherwise keep obstacles that moved away forever.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from nav_stack import footprint as fpt
from nav_stack.costmap.grid import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
)
from nav_stack.errors import InputError
from nav_stack.geometry import Pose2D
from nav_stack.maps import OccupancyGrid
from nav_stack.scan import LaserScan

#: A half-open cell box ``(col0, row0, col1, row1)``.
Box = tuple[int, int, int, int]

#: Distance-transform engines for the inflation (see :func:`lethal_distance_sq`).
ENGINES = ("opencv", "scipy")
#: Largest grid side the float32 OpenCV transform is trusted with; larger grids use SciPy.
_OPENCV_MAX_SIDE = 2048
#: ROS moves an end point clipped at the far edges this far back inside the grid (m).
_EDGE_BACKOFF = 0.001
#: laser_geometry's offset for ``inf_is_valid`` rays: range_max minus 0.1 mm.
_INF_EPSILON = 1e-4


def _get(section: Mapping[str, Any] | None, key: str, default: Any) -> Any:
    if section is None:
        return default
    try:
        return section[key]
    except KeyError:
        return default


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class StaticParams:
    """Static layer parameters (ROS names; static_layer.cpp's defaults)."""

    enabled: bool = True
    track_unknown_space: bool = True
    use_maximum: bool = False
    trinary_costmap: bool = True
    lethal_cost_threshold: int = 100
    unknown_cost_value: int = -1

    @classmethod
    def from_section(cls, section: Mapping[str, Any] | None) -> StaticParams:
        """From a resolved static layer section (missing keys keep the defaults)."""
        d = cls()
        return cls(
            enabled=bool(_get(section, "enabled", d.enabled)),
            track_unknown_space=bool(_get(section, "track_unknown_space", d.track_unknown_space)),
            use_maximum=bool(_get(section, "use_maximum", d.use_maximum)),
            trinary_costmap=bool(_get(section, "trinary_costmap", d.trinary_costmap)),
            lethal_cost_threshold=int(
                _get(section, "lethal_cost_threshold", d.lethal_cost_threshold)
            ),
            unknown_cost_value=int(_get(section, "unknown_cost_value", d.unknown_cost_value)),
        )


@dataclass(frozen=True)
class ObservationSource:
    """One sensor feeding an obstacle layer (ROS observation source parameters).

    The standalone default clears and marks; ROS's own default for ``clearing`` is
    false, which :meth:`from_section` keeps when it reads a parameter file.
    """

    name: str = "scan"
    obstacle_range: float = 2.5
    raytrace_range: float = 3.0
    marking: bool = True
    clearing: bool = True
    inf_is_valid: bool = False
    sensor_frame: str = ""

    def __post_init__(self) -> None:
        for key in ("obstacle_range", "raytrace_range"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"observation source '{self.name}': {key} must be >= 0, got {v}")

    @classmethod
    def from_section(cls, name: str, section: Mapping[str, Any]) -> ObservationSource:
        """From a resolved observation source section."""
        return cls(
            name=name,
            obstacle_range=float(section["obstacle_range"]),
            raytrace_range=float(section["raytrace_range"]),
            marking=bool(section["marking"]),
            clearing=bool(section["clearing"]),
            inf_is_valid=bool(_get(section, "inf_is_valid", False)),
            sensor_frame=str(_get(section, "sensor_frame", "")),
        )


@dataclass(frozen=True)
class ObstacleParams:
    """Obstacle layer parameters (ROS names) and its observation sources."""

    enabled: bool = True
    track_unknown_space: bool = False
    footprint_clearing_enabled: bool = True
    combination_method: int = 1
    obstacle_timeout: float = 0.0
    sources: tuple[ObservationSource, ...] = field(default_factory=lambda: (ObservationSource(),))
    marking_confirmations: int = 1
    confirmation_window: float = 1.0

    def __post_init__(self) -> None:
        if self.combination_method not in (0, 1):
            raise InputError(
                f"obstacle layer: combination_method must be 0 or 1, got {self.combination_method}"
            )
        if not (math.isfinite(self.obstacle_timeout) and self.obstacle_timeout >= 0.0):
            raise InputError(
                f"obstacle layer: obstacle_timeout must be >= 0 s, got {self.obstacle_timeout}"
            )
        if not (isinstance(self.marking_confirmations, int) and 1 <= self.marking_confirmations
                <= 255):
            raise InputError("obstacle layer: marking_confirmations must be an integer 1..255, "
                             f"got {self.marking_confirmations!r}")
        if not (math.isfinite(self.confirmation_window) and self.confirmation_window > 0.0):
            raise InputError("obstacle layer: confirmation_window must be > 0 s, got "
                             f"{self.confirmation_window}")

    @classmethod
    def from_section(cls, section: Mapping[str, Any]) -> ObstacleParams:
        """From a resolved obstacle layer section, its sources in ``observation_sources`` order."""
        names = list(dict.fromkeys(str(_get(section, "observation_sources", "")).split()))
        sources = tuple(
            ObservationSource.from_section(n, section[n]) for n in names if n in section
        )
        d = cls()
        return cls(
            enabled=bool(_get(section, "enabled", d.enabled)),
            track_unknown_space=bool(_get(section, "track_unknown_space", d.track_unknown_space)),
            footprint_clearing_enabled=bool(
                _get(section, "footprint_clearing_enabled", d.footprint_clearing_enabled)
            ),
            combination_method=int(_get(section, "combination_method", d.combination_method)),
            obstacle_timeout=float(_get(section, "obstacle_timeout", d.obstacle_timeout)),
            sources=sources,
            marking_confirmations=int(
                _get(section, "marking_confirmations", d.marking_confirmations)
            ),
            confirmation_window=float(
                _get(section, "confirmation_window", d.confirmation_window)
            ),
        )


@dataclass(frozen=True)
class InflationParams:
    """Inflation layer parameters (ROS names and defaults)."""

    enabled: bool = True
    inflation_radius: float = 0.55
    cost_scaling_factor: float = 10.0
    inflate_unknown: bool = False

    def __post_init__(self) -> None:
        for key in ("inflation_radius", "cost_scaling_factor"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"inflation layer: {key} must be >= 0, got {v}")

    @classmethod
    def from_section(cls, section: Mapping[str, Any]) -> InflationParams:
        """From a resolved inflation layer section."""
        d = cls()
        return cls(
            enabled=bool(_get(section, "enabled", d.enabled)),
            inflation_radius=float(_get(section, "inflation_radius", d.inflation_radius)),
            cost_scaling_factor=float(
                _get(section, "cost_scaling_factor", d.cost_scaling_factor)
            ),
            inflate_unknown=bool(_get(section, "inflate_unknown", d.inflate_unknown)),
        )


# --------------------------------------------------------------------------- helpers


def full_box(shape: tuple[int, ...]) -> Box:
    """The box covering a whole (height, width) grid."""
    return (0, 0, int(shape[1]), int(shape[0]))


def union_box(a: Box | None, b: Box | None) -> Box | None:
    """Smallest box holding both (None = empty)."""
    if a is None:
        return b
    if b is None:
        return a
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def grow_box(box: Box, margin: int, shape: tuple[int, ...]) -> Box:
    """``box`` grown by ``margin`` cells on every side, clipped to a (height, width) grid."""
    return (
        max(0, box[0] - margin),
        max(0, box[1] - margin),
        min(int(shape[1]), box[2] + margin),
        min(int(shape[0]), box[3] + margin),
    )


def _cells_box(cols: NDArray[np.int64], rows: NDArray[np.int64]) -> Box | None:
    if cols.size == 0:
        return None
    return (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1)


def combine_max(master: NDArray[np.uint8], layer: NDArray[np.uint8]) -> None:
    """costmap_2d ``updateWithMax``: skip the layer's 255, anything beats a master 255."""
    take = (layer != NO_INFORMATION) & ((master == NO_INFORMATION) | (master < layer))
    np.copyto(master, layer, where=take)


def combine_overwrite(master: NDArray[np.uint8], layer: NDArray[np.uint8]) -> None:
    """costmap_2d ``updateWithOverwrite``: copy every cell the layer knows (not 255)."""
    np.copyto(master, layer, where=layer != NO_INFORMATION)


def shift_grid(grid: NDArray[Any], dcol: int, drow: int, fill: Any) -> None:
    """Move a grid's content in place for an origin moved by (dcol, drow) cells.

    ``new[r, c] = old[r + drow, c + dcol]`` where that exists, ``fill`` elsewhere;
    the array object (and its buffer) stays the same.
    """
    h, w = grid.shape[:2]
    if abs(dcol) >= w or abs(drow) >= h:
        grid[...] = fill
        return
    src_r = slice(max(drow, 0), h + min(drow, 0))
    dst_r = slice(max(-drow, 0), h + min(-drow, 0))
    src_c = slice(max(dcol, 0), w + min(dcol, 0))
    dst_c = slice(max(-dcol, 0), w + min(-dcol, 0))
    grid[dst_r, dst_c] = grid[src_r, src_c]  # numpy copies overlapping regions correctly
    if drow > 0:
        grid[h - drow :, :] = fill
    elif drow < 0:
        grid[: -drow, :] = fill
    if dcol > 0:
        grid[:, w - dcol :] = fill
    elif dcol < 0:
        grid[:, : -dcol] = fill


# --------------------------------------------------------------------------- static layer


def interpret_map(values: ArrayLike, params: StaticParams = StaticParams()) -> NDArray[np.uint8]:
    """costmap_2d ``StaticLayer::interpretValue`` on a whole occupancy grid (int8 or bytes)."""
    v = np.asarray(values)
    b = v.view(np.uint8) if v.dtype == np.int8 else v.astype(np.uint8)
    unknown = np.uint8(params.unknown_cost_value & 0xFF)  # C++: assigned to an unsigned char
    lethal = np.uint8(min(max(params.lethal_cost_threshold, 0), 100))
    if params.trinary_costmap:
        out = np.zeros(b.shape, dtype=np.uint8)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            scaled = b.astype(np.float64) / float(lethal) * LETHAL_OBSTACLE
        out = np.nan_to_num(scaled, nan=0.0).astype(np.uint8)  # trunc, as the C++ cast
    out[b >= lethal] = LETHAL_OBSTACLE
    out[b == unknown] = NO_INFORMATION if params.track_unknown_space else FREE_SPACE
    return out


class StaticLayer:
    """The map_server map as costs (see the module docstring)."""

    kind = "static"

    def __init__(
        self, grid: OccupancyGrid, params: StaticParams = StaticParams(), name: str = "static_layer"
    ) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"{name}: needs an OccupancyGrid, got {type(grid).__name__}")
        self.name = name
        self.params = params
        self.map = grid
        self.costs = interpret_map(grid.data, params)
        self.costs.flags.writeable = False
        self._rolling = False
        #: Pose of the master's frame in the map frame, for a costmap kept in another
        #: frame (a local costmap in ``odom``: the map is placed through map -> odom,
        #: as costmap_2d's rolling static layer does through tf). None: same frame.
        self.frame_in_map: Pose2D | None = None
        #: True when the master is in another frame, so nothing is written until
        #: :meth:`set_frame_in_map` has placed the map (before localisation).
        self.needs_frame = False

    @property
    def enabled(self) -> bool:
        return self.params.enabled

    def attach(self, master: Any) -> None:
        """Bind to a layered costmap (a rolling one is sampled, a fixed one copied)."""
        self._rolling = bool(master.rolling_window)
        if not self._rolling:
            same = (
                tuple(master.shape) == self.costs.shape
                and math.isclose(master.resolution, self.map.resolution, rel_tol=1e-12)
                and np.allclose(master.origin, self.map.origin[:2])
            )
            if not same:
                raise InputError(
                    f"{self.name}: a non-rolling costmap must have the map's size, resolution "
                    "and origin"
                )

    def set_frame_in_map(self, pose: Pose2D | None) -> None:
        """Place the map in the master's frame (``map_T_frame``; None: not placed)."""
        self.frame_in_map = pose

    def shift(self, dcol: int, drow: int) -> None:
        """The map does not move."""

    def reset(self) -> None:
        """Nothing to forget: the map is re-read on every update."""

    def sample(self, master: Any, box: Box) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
        """Static costs at the centres of the master cells in ``box``, and which are on the map.

        As costmap_2d's rolling static layer: the centre of each master cell is looked
        up in the map (the map's origin yaw is applied, see :mod:`nav_stack.maps`).
        """
        c0, r0, c1, r1 = box
        res = master.resolution
        ox, oy = master.origin
        m = self.map
        xs = ox + (np.arange(c0, c1) + 0.5) * res
        ys = oy + (np.arange(r0, r1) + 0.5) * res
        if self.frame_in_map is None and m.origin[2] == 0.0:  # axis-aligned: separable
            cols = np.floor((xs - m.origin[0]) / m.resolution).astype(np.int64)
            rows = np.floor((ys - m.origin[1]) / m.resolution).astype(np.int64)
            inside = ((rows >= 0) & (rows < m.height))[:, None] & (
                (cols >= 0) & (cols < m.width)
            )[None, :]
            rows = np.clip(rows, 0, m.height - 1)
            vals = self.costs[rows[:, None], np.clip(cols, 0, m.width - 1)]
            return vals, inside
        # Rotated: one rigid map from this frame into the map's grid (in cells),
        # grid_T_frame = (map origin)^-1 · map_T_frame, applied to rows and columns.
        t = Pose2D(*m.origin).inverse()
        if self.frame_in_map is not None:
            t = t @ self.frame_in_map
        c, s = math.cos(t.theta) / m.resolution, math.sin(t.theta) / m.resolution
        gx = (t.x / m.resolution + c * xs)[None, :] - (s * ys)[:, None]
        gy = (t.y / m.resolution + s * xs)[None, :] + (c * ys)[:, None]
        cols = np.floor(gx).astype(np.int32)
        rows = np.floor(gy).astype(np.int32)
        inside = (cols >= 0) & (cols < m.width) & (rows >= 0) & (rows < m.height)
        np.clip(cols, 0, m.width - 1, out=cols)
        np.clip(rows, 0, m.height - 1, out=rows)
        rows *= np.int32(m.width)
        rows += cols
        vals = np.take(self.costs, rows)
        vals[~inside] = NO_INFORMATION
        return vals, inside

    def update_costs(self, master: Any, box: Box) -> None:
        """Write the map into ``box`` of the master grid (overwrite, or maximum)."""
        if not self.enabled:
            return
        if self.needs_frame and self.frame_in_map is None:
            return  # the map is not placed in this frame yet
        c0, r0, c1, r1 = box
        dst = master.data[r0:r1, c0:c1]
        if self._rolling:
            src, inside = self.sample(master, box)
            if self.params.use_maximum:  # ROS: a plain std::max here
                np.maximum(src, dst, out=src)
            np.copyto(dst, src, where=inside)  # off-map cells are not written
            return
        src = self.costs[r0:r1, c0:c1]
        if self.params.use_maximum:
            combine_max(dst, src)
        else:
            dst[...] = src


# --------------------------------------------------------------------------- obstacle layer


@dataclass(frozen=True)
class Observation:
    """One observation in the costmap frame: returns and free rays from one origin."""

    origin: tuple[float, float]
    points: NDArray[np.float64]  # (M, 2) returns
    free_ends: NDArray[np.float64]  # (F, 2) ends of rays without a return (inf_is_valid)


def observation_from(
    data: LaserScan | ArrayLike,
    sensor_pose: Pose2D | Sequence[float],
    inf_is_valid: bool = False,
) -> Observation:
    """An :class:`Observation` in the costmap frame from a scan or from world points.

    ``data`` is a :class:`~nav_stack.scan.LaserScan` with ``sensor_pose`` =
    costmap_T_{scan.frame_id} (any frame: e.g. lidar_frame with the LD06's 180° mount
    folded into the pose), or an ``(M, 2)`` array of returns already in the costmap
    frame with ``sensor_pose`` giving the sensor's position there (its heading is not
    used). Rows that are not finite are dropped.
    """
    pose = sensor_pose if isinstance(sensor_pose, Pose2D) else _pose(sensor_pose)
    if isinstance(data, LaserScan):
        origin = pose.transform_points(np.array(data.origin))
        pts = pose.transform_points(data.points())
        free = np.empty((0, 2))
        if inf_is_valid:
            r = data.ranges
            with np.errstate(invalid="ignore"):
                none = np.isnan(r) | (np.isinf(r) & (r > 0))
            if none.any():
                a = data.angles[none]
                reach = data.range_max - _INF_EPSILON
                local = np.stack(
                    [data.origin[0] + reach * np.cos(a), data.origin[1] + reach * np.sin(a)], 1
                )
                free = pose.transform_points(local)
        return Observation((float(origin[0]), float(origin[1])), pts, free)
    pts = np.asarray(data, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"obstacle layer: points must have shape (M, 2), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    return Observation((pose.x, pose.y), pts, np.empty((0, 2)))


def _counts(flat: NDArray[np.int64], size: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``np.unique(flat, return_counts=True)`` for cell indices ``0 .. size - 1``: a
    histogram when the grid is small next to the data (a rolling local costmap), which
    is many times faster than numpy's sort-based unique."""
    if size <= 8 * len(flat) + 65536:
        c = np.bincount(flat, minlength=size)
        cells = np.flatnonzero(c)
        return cells, c[cells]
    return np.unique(flat, return_counts=True)


def _pose(p: Sequence[float]) -> Pose2D:
    arr = np.asarray(p, dtype=float).reshape(-1)
    if arr.size not in (2, 3) or not np.all(np.isfinite(arr)):
        raise InputError(f"sensor pose must be finite (x, y[, theta]), got {list(arr)}")
    return Pose2D(float(arr[0]), float(arr[1]), float(arr[2]) if arr.size == 3 else 0.0)


#: Units of evidence a return adds to its cell (a ray through a cell takes one away).
RETURN_WEIGHT = 2


class ObstacleLayer:
    """Obstacles from sensor returns, cleared by ray tracing (see the module docstring)."""

    kind = "obstacle"

    def __init__(self, params: ObstacleParams = ObstacleParams(), name: str = "obstacle_layer"):
        self.name = name
        self.params = params
        self.sources = {s.name: s for s in params.sources}
        self.default_value = NO_INFORMATION if params.track_unknown_space else FREE_SPACE
        self.data: NDArray[np.uint8] = np.empty((0, 0), dtype=np.uint8)
        self.last_marked: NDArray[np.float64] | None = None
        # marking_confirmations > 1: returns seen per cell since its last clearing,
        # and when the last one was (navexec; see ObstacleLayer.mark).
        self.hits: NDArray[np.uint8] | None = None
        self.last_hit: NDArray[np.float64] | None = None
        self._returns: NDArray[np.int64] | None = None
        self.master: Any = None
        self.dirty: Box | None = None

    @property
    def enabled(self) -> bool:
        return self.params.enabled

    def attach(self, master: Any) -> None:
        """Allocate the layer's grid to the master's size (once)."""
        self.master = master
        self.data = np.full(master.shape, self.default_value, dtype=np.uint8)
        if self.params.obstacle_timeout > 0.0:
            self.last_marked = np.full(master.shape, -np.inf)
        if self.params.marking_confirmations > 1:
            self.hits = np.zeros(master.shape, dtype=np.uint8)
            self.last_hit = np.full(master.shape, -np.inf)
        self.dirty = full_box(self.data.shape)

    def shift(self, dcol: int, drow: int) -> None:
        shift_grid(self.data, dcol, drow, self.default_value)
        if self.last_marked is not None:
            shift_grid(self.last_marked, dcol, drow, -np.inf)
        if self.hits is not None:
            shift_grid(self.hits, dcol, drow, 0)
            shift_grid(self.last_hit, dcol, drow, -np.inf)

    def reset(self) -> None:
        """Forget every observation (costmap_2d ``resetMaps``)."""
        self.data[...] = self.default_value
        if self.last_marked is not None:
            self.last_marked[...] = -np.inf
        if self.hits is not None:
            self.hits[...] = 0
        self.dirty = full_box(self.data.shape)

    def _touch(self, box: Box | None) -> None:
        self.dirty = union_box(self.dirty, box)

    def source(self, name: str | None) -> ObservationSource:
        """The named source, or the first one."""
        if name is None:
            if not self.sources:
                raise InputError(f"{self.name}: no observation sources are configured")
            return next(iter(self.sources.values()))
        try:
            return self.sources[name]
        except KeyError:
            known = ", ".join(self.sources) or "none"
            raise InputError(
                f"{self.name}: unknown observation source '{name}' (known: {known})"
            ) from None

    # -- per observation --------------------------------------------------------
    def update(
        self,
        data: LaserScan | ArrayLike,
        sensor_pose: Pose2D | Sequence[float],
        stamp: float,
        source: str | None = None,
    ) -> None:
        """Expire old marks (obstacle_timeout), clear along the rays, then mark the returns."""
        src = self.source(source)
        obs = observation_from(data, sensor_pose, src.inf_is_valid)
        self.expire(stamp)
        self._returns = self._return_cells(obs.points) if self.hits is not None else None
        if src.clearing:
            ends = obs.points if len(obs.free_ends) == 0 else np.vstack([obs.points, obs.free_ends])
            self.raytrace(obs.origin, ends, src.raytrace_range)
        if src.marking:
            self.mark(obs.origin, obs.points, src.obstacle_range, stamp)

    def expire(self, stamp: float) -> None:
        """Set FREE the LETHAL cells last marked ``obstacle_timeout`` or more seconds ago."""
        timeout = self.params.obstacle_timeout
        if timeout <= 0.0 or self.last_marked is None:
            return
        old = (self.data == LETHAL_OBSTACLE) & (float(stamp) - self.last_marked >= timeout)
        if old.any():
            self.data[old] = FREE_SPACE
            rows, cols = np.nonzero(old)
            self._touch(_cells_box(cols, rows))

    def raytrace(self, origin: Sequence[float], ends: ArrayLike, raytrace_range: float) -> None:
        """costmap_2d ``raytraceFreespace``: FREE along each ray, the end cell included."""
        m = self.master
        h, w = self.data.shape
        res = m.resolution
        gx, gy = m.origin
        ox, oy = float(origin[0]), float(origin[1])
        if not (gx <= ox and gy <= oy):
            return
        x0, y0 = int((ox - gx) / res), int((oy - gy) / res)
        if x0 >= w or y0 >= h:
            return  # ROS: the sensor is off the map, it cannot ray trace
        p = np.asarray(ends, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            return
        wx, wy = p[:, 0].copy(), p[:, 1].copy()
        a, b = wx - ox, wy - oy
        end_x, end_y = gx + w * res, gy + h * res
        with np.errstate(divide="ignore", invalid="ignore"):
            # end points off the grid move onto its edge along the ray, in ROS's order
            cut = wx < gx
            t = (gx - ox) / a
            wx, wy = np.where(cut, gx, wx), np.where(cut, oy + b * t, wy)
            cut = wy < gy
            t = (gy - oy) / b
            wx, wy = np.where(cut, ox + a * t, wx), np.where(cut, gy, wy)
            cut = wx > end_x
            t = (end_x - ox) / a
            wx, wy = np.where(cut, end_x - _EDGE_BACKOFF, wx), np.where(cut, oy + b * t, wy)
            cut = wy > end_y
            t = (end_y - oy) / b
            wx, wy = np.where(cut, ox + a * t, wx), np.where(cut, end_y - _EDGE_BACKOFF, wy)
        ok = (wx >= gx) & (wy >= gy)
        cx = ((wx[ok] - gx) / res).astype(np.int64)  # trunc, as the C++ int cast
        cy = ((wy[ok] - gy) / res).astype(np.int64)
        ok2 = (cx < w) & (cy < h)
        if not ok2.any():
            return
        ends_c = np.stack([cx[ok2], cy[ok2]], axis=1)
        flat = fpt.bresenham_flat((x0, y0), ends_c, w, max_cells=math.ceil(raytrace_range / res))
        self.data.reshape(-1)[flat] = FREE_SPACE
        if self.hits is not None:
            # Evidence, not a verdict: a scan whose rays pass through a cell takes one
            # unit of evidence away (rays ending in it do not count: ROS frees the end
            # cell, then marks it); a cell with enough evidence left stays marked.
            passed, n_pass = _counts(flat, self.data.size)
            if self._returns is not None and len(self._returns[0]):
                rc, rn = self._returns
                at = np.minimum(np.searchsorted(rc, passed), len(rc) - 1)
                own = np.where(rc[at] == passed, rn[at], 0)
                n_pass = np.maximum(n_pass - own, 0)
            # at most two units a scan: a pillar or a corner that grazing rays run past
            # keeps the evidence its returns gave it
            n_pass = np.minimum(n_pass, 2)
            hits = self.hits.reshape(-1)
            left = np.maximum(hits[passed].astype(np.int32) - n_pass, 0)
            hits[passed] = left.astype(np.uint8)
            still = passed[left >= RETURN_WEIGHT * self.params.marking_confirmations]
            self.data.reshape(-1)[still] = LETHAL_OBSTACLE
        # a (capped) Bresenham line stays inside the box of its two end cells
        self._touch(
            _cells_box(np.append(ends_c[:, 0], x0), np.append(ends_c[:, 1], y0))
        )

    def mark(
        self, origin: Sequence[float], points: ArrayLike, obstacle_range: float, stamp: float
    ) -> None:
        """LETHAL at each return closer than ``obstacle_range`` to the sensor, on the grid."""
        m = self.master
        h, w = self.data.shape
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        d2 = (p[:, 0] - origin[0]) ** 2 + (p[:, 1] - origin[1]) ** 2
        p = p[d2 < obstacle_range * obstacle_range]
        gx, gy = m.origin
        p = p[(p[:, 0] >= gx) & (p[:, 1] >= gy)]
        cx = ((p[:, 0] - gx) / m.resolution).astype(np.int64)
        cy = ((p[:, 1] - gy) / m.resolution).astype(np.int64)
        ok = (cx < w) & (cy < h)
        cx, cy = cx[ok], cy[ok]
        if self.hits is not None:
            cx, cy = self._confirmed(cx, cy, float(stamp))
        self.data[cy, cx] = LETHAL_OBSTACLE
        if self.last_marked is not None:
            self.last_marked[cy, cx] = float(stamp)
        self._touch(_cells_box(cx, cy))

    def _return_cells(self, points: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Flat indices of the cells holding ``points`` (on the grid), and how many each."""
        m = self.master
        h, w = self.data.shape
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        gx, gy = m.origin
        cx = np.floor((p[:, 0] - gx) / m.resolution).astype(np.int64)
        cy = np.floor((p[:, 1] - gy) / m.resolution).astype(np.int64)
        ok = (cx >= 0) & (cy >= 0) & (cx < w) & (cy < h)
        return _counts(cy[ok] * w + cx[ok], self.data.size)

    def _confirmed(self, cx: NDArray, cy: NDArray, stamp: float) -> tuple[NDArray, NDArray]:
        """navexec's ``marking_confirmations`` (k > 1): marking weighs evidence instead
        of trusting every return, like an occupancy grid in integer log-odds. A return
        in a cell adds two units, a ray through it takes one away, and the cell is
        LETHAL while it holds 2k units (capped at 2k + 4); evidence older than
        ``confirmation_window`` s without a new return is forgotten. Every ray counts,
        not every cell: a wall is hit by the rays that end on it and crossed only by
        those whose error carries them behind it; a cell a few centimetres inside a
        tight passage, where the LD06's range error (about ±45 mm) now and then puts a
        return, is crossed by most of the rays aimed at the wall behind it, and no
        longer closes the passage. (Counted per cell and scan instead, the cells just
        in front of a wall near the robot, which several rays reach each scan, catch a
        return in most scans and stay marked.)"""
        w = self.data.shape[1]
        k = self.params.marking_confirmations
        flat, n = _counts(cy * w + cx, self.data.size)
        hits = self.hits.reshape(-1)
        last = self.last_hit.reshape(-1)
        stale = stamp - last[flat] > self.params.confirmation_window
        hits[flat[stale]] = 0
        cap = RETURN_WEIGHT * (k + 2)
        more = hits[flat].astype(np.int32) + RETURN_WEIGHT * n
        hits[flat] = np.minimum(more, cap).astype(np.uint8)
        last[flat] = stamp
        ok = flat[hits[flat] >= RETURN_WEIGHT * k]
        return ok % w, ok // w

    def clear_footprint(self, robot_pose: Pose2D | Sequence[float], footprint: ArrayLike) -> None:
        """FREE under the footprint at ``robot_pose`` (when footprint_clearing_enabled)."""
        if not self.params.footprint_clearing_enabled:
            return
        pose = robot_pose if isinstance(robot_pose, Pose2D) else _pose(robot_pose)
        m = self.master
        cells = fpt.rasterise(
            fpt.transform(footprint, pose),
            resolution=m.resolution,
            origin=m.origin,
            shape=self.data.shape,
        )
        self.data[cells[:, 1], cells[:, 0]] = FREE_SPACE
        self._touch(_cells_box(cells[:, 0], cells[:, 1]))

    def clear_outside(self, reset_distance: float, robot_xy: Sequence[float]) -> None:
        """move_base's clear_costmap_recovery on this layer: NO_INFORMATION outside the
        open square of side ``reset_distance`` centred on the robot (cell indices
        strictly between those of its corners are kept)."""
        m = self.master
        h, w = self.data.shape
        res = m.resolution
        half = reset_distance / 2.0
        sx = math.trunc((robot_xy[0] - half - m.origin[0]) / res)
        sy = math.trunc((robot_xy[1] - half - m.origin[1]) / res)
        ex = math.trunc((robot_xy[0] - half + reset_distance - m.origin[0]) / res)
        ey = math.trunc((robot_xy[1] - half + reset_distance - m.origin[1]) / res)
        keep = np.zeros((h, w), dtype=bool)
        keep[max(sy + 1, 0) : max(ey, 0), max(sx + 1, 0) : max(ex, 0)] = True
        self.data[~keep] = NO_INFORMATION
        if self.last_marked is not None:
            self.last_marked[~keep] = -np.inf
        if self.hits is not None:
            self.hits[~keep] = 0
        self._touch(full_box(self.data.shape))

    def update_costs(self, master: Any, box: Box) -> None:
        """Put the layer into ``box`` of the master grid (max or overwrite)."""
        if not self.enabled:
            return
        c0, r0, c1, r1 = box
        dst = master.data[r0:r1, c0:c1]
        src = self.data[r0:r1, c0:c1]
        if self.params.combination_method == 1:
            combine_max(dst, src)
        else:
            combine_overwrite(dst, src)


# --------------------------------------------------------------------------- inflation


def cell_inflation_radius(inflation_radius: float, resolution: float) -> int:
    """costmap_2d ``cellDistance``: ``max(0, ceil(inflation_radius / resolution))``."""
    return int(max(0.0, math.ceil(inflation_radius / resolution)))


def inflation_cost_table(
    resolution: float, inflation_radius: float, inscribed_radius: float, cost_scaling_factor: float
) -> NDArray[np.uint8]:
    """Inflated cost by squared cell distance ``n = dx² + dy²``, for n = 0..R² (+1 sentinel).

    ``d = sqrt(n)`` cells (ROS: ``hypot(dx, dy)``); 254 at d = 0, 253 while
    ``d·res <= inscribed_radius``, then ``trunc(252 · exp(-k (d·res - inscribed)))``.
    The last entry (n > R²) is 0: out of reach, the cell keeps its value.
    """
    r = cell_inflation_radius(inflation_radius, resolution)
    n = np.arange(r * r + 2, dtype=np.float64)
    d = np.sqrt(n)
    dist_m = d * resolution
    factor = np.exp(-1.0 * cost_scaling_factor * (dist_m - inscribed_radius))
    cost = ((INSCRIBED_INFLATED_OBSTACLE - 1) * factor).astype(np.uint8)
    cost[dist_m <= inscribed_radius] = INSCRIBED_INFLATED_OBSTACLE
    cost[0] = LETHAL_OBSTACLE
    cost[-1] = 0
    return cost


def lethal_distance_sq(
    lethal: NDArray[np.bool_], cap: int | None = None, engine: str = "opencv"
) -> NDArray[np.int32]:
    """Squared Euclidean distance in cells from each cell to the nearest True cell.

    Exact integers (``dx² + dy²``). With ``cap``, values above it are set to ``cap + 1``.
    ``engine``: ``"opencv"`` (Felzenszwalb's transform in float32, rounded; exact for
    grids up to 2048 cells a side, larger ones go to SciPy) or ``"scipy"``
    (``distance_transform_edt``). A grid without True cells gives ``cap + 1``
    (or int32 max) everywhere.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    big = np.iinfo(np.int32).max if cap is None else cap + 1
    if lethal.size == 0 or not lethal.any():
        return np.full(lethal.shape, big, dtype=np.int32)
    if engine == "opencv" and max(lethal.shape) <= _OPENCV_MAX_SIDE:
        src = np.where(lethal, np.uint8(0), np.uint8(1))
        d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d *= d
        if cap is not None:
            np.minimum(d, np.float32(cap + 1), out=d)
        return np.rint(d).astype(np.int32)
    d = ndimage.distance_transform_edt(~lethal)
    d *= d
    if cap is not None:
        np.minimum(d, float(cap + 1), out=d)
    return np.rint(d).astype(np.int32)


def inflate(
    costs: NDArray[np.uint8],
    resolution: float,
    inflation_radius: float,
    inscribed_radius: float,
    cost_scaling_factor: float,
    *,
    inflate_unknown: bool = False,
    box: Box | None = None,
    engine: str = "opencv",
    out: NDArray[np.uint8] | None = None,
) -> NDArray[np.uint8]:
    """The ROS inflation of a cost grid (see the module docstring), vectorised.

    Lethal cells are ``costs == 254``. With ``box``, only the cells of that box are
    written (lethal cells up to R cells outside it still count), which is how a
    bounded update stays exact. ``out`` may be ``costs`` itself (in place); by default
    a new array is returned.
    """
    if out is None:
        out = costs.copy()
    elif out is not costs:
        np.copyto(out, costs)
    r = cell_inflation_radius(inflation_radius, resolution)
    if r == 0:
        return out
    box = full_box(costs.shape) if box is None else box
    c0, r0, c1, r1 = box
    if c1 <= c0 or r1 <= r0:
        return out
    wc0, wr0, wc1, wr1 = grow_box(box, r, costs.shape)
    window = costs[wr0:wr1, wc0:wc1]
    lethal = window == LETHAL_OBSTACLE
    if not lethal.any():
        return out
    table = inflation_cost_table(
        resolution, inflation_radius, inscribed_radius, cost_scaling_factor
    )
    n = lethal_distance_sq(lethal, cap=r * r, engine=engine)
    n = n[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]
    new = table[n]
    dst = out[r0:r1, c0:c1]
    old = dst.copy() if out is costs else costs[r0:r1, c0:c1]
    np.maximum(old, new, out=dst)
    unknown = old == NO_INFORMATION
    if unknown.any():
        threshold = 1 if inflate_unknown else INSCRIBED_INFLATED_OBSTACLE
        dst[unknown] = np.where(new[unknown] >= threshold, new[unknown], NO_INFORMATION)
    return out


class InflationLayer:
    """Inflation of the master grid's LETHAL cells (see the module docstring)."""

    kind = "inflation"

    def __init__(
        self,
        params: InflationParams = InflationParams(),
        name: str = "inflation_layer",
        engine: str = "opencv",
    ) -> None:
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.name = name
        self.params = params
        self.engine = engine
        self.resolution = 0.0
        self.inscribed_radius = 0.0
        self.cell_radius = 0
        self.table: NDArray[np.uint8] = np.zeros(1, dtype=np.uint8)

    @property
    def enabled(self) -> bool:
        return self.params.enabled

    def attach(self, master: Any) -> None:
        """Take the master's resolution and the (padded) footprint's inscribed radius."""
        self.resolution = float(master.resolution)
        self.inscribed_radius = float(master.inscribed_radius)
        p = self.params
        self.cell_radius = cell_inflation_radius(p.inflation_radius, self.resolution)
        self.table = inflation_cost_table(
            self.resolution, p.inflation_radius, self.inscribed_radius, p.cost_scaling_factor
        )

    def shift(self, dcol: int, drow: int) -> None:
        """Nothing is kept between updates."""

    def reset(self) -> None:
        """Nothing is kept between updates."""

    def update_costs(self, master: Any, box: Box) -> None:
        """Inflate the master grid inside ``box`` (in place)."""
        if not self.enabled or self.cell_radius == 0:
            return
        p = self.params
        inflate(
            master.data,
            self.resolution,
            p.inflation_radius,
            self.inscribed_radius,
            p.cost_scaling_factor,
            inflate_unknown=p.inflate_unknown,
            box=box,
            engine=self.engine,
            out=master.data,
        )
