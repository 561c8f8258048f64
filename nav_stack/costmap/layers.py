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

* Inflation uses an exact Euclidean distance transform (by default the compiled
  integer one of :mod:`nav_stack.costmap.kernels`; OpenCV's Felzenszwalb transform
  and SciPy's give the same costs), which gives each cell its truly nearest LETHAL
  cell. costmap_2d's wavefront inherits the obstacle from the neighbour it was reached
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

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.costmap import kernels
from navexec.nav_stack.costmap.grid import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
)
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OccupancyGrid
from navexec.nav_stack.scan import LaserScan

#: A half-open cell box ``(col0, row0, col1, row1)``.
Box = tuple[int, int, int, int]

#: Distance-transform engines for the inflation (see :func:`lethal_distance_sq`):
#: ``"numba"`` is the compiled exact transform of :mod:`nav_stack.costmap.kernels`
#: (the default of the layers; the same costs as the other two, several times faster).
ENGINES = ("numba", "opencv", "scipy")
#: Empty arrays for the kernels' unused inputs: no distance output (the costs are
#: written), no hits grid, no return cells, no marking times.
_NO_DIST = np.zeros((0, 0), dtype=np.int32)
_NO_GRID = np.zeros((0, 0), dtype=np.uint8)
_NO_CELLS = np.zeros(0, dtype=np.int64)
_NO_TABLE = np.zeros(1, dtype=np.uint8)
_NO_TIMES = np.zeros((0, 0), dtype=np.float64)
#: Largest radius in cells of the compiled transform (its column distances are int16).
_NUMBA_MAX_REACH = 32765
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
    if grid.ndim == 2 and grid.flags.c_contiguous and grid.dtype in (np.uint8, np.float64):
        kernels.shift(grid, int(dcol), int(drow), grid.dtype.type(fill))
        return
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
        if c1 <= c0 or r1 <= r0:
            return
        if self._rolling:
            self._write_sampled(master, box)
            return
        if self.params.use_maximum:
            kernels.combine(master.data, self.costs, c0, r0, c1, r1, True)
        else:
            master.data[r0:r1, c0:c1] = self.costs[r0:r1, c0:c1]

    def _write_sampled(self, master: Any, box: Box) -> None:
        """:meth:`sample` and its write into the master in one compiled pass: the
        same grid coordinates (the per-row and per-column terms are made here, in
        the same float operations), off-map cells not written (ROS: a plain
        ``std::max`` with ``use_maximum``)."""
        c0, r0, c1, r1 = box
        res = master.resolution
        ox, oy = master.origin
        m = self.map
        use_max = bool(self.params.use_maximum)
        if self.frame_in_map is None and m.origin[2] == 0.0:  # axis-aligned: separable
            xs = ox + (np.arange(c0, c1) + 0.5) * res
            ys = oy + (np.arange(r0, r1) + 0.5) * res
            cols = np.floor((xs - m.origin[0]) / m.resolution).astype(np.int64)
            rows = np.floor((ys - m.origin[1]) / m.resolution).astype(np.int64)
            kernels.write_sampled_aligned(master.data, self.costs, cols, rows, c0, r0, use_max)
            return
        t = Pose2D(*m.origin).inverse()
        if self.frame_in_map is not None:
            t = t @ self.frame_in_map
        c, s = math.cos(t.theta) / m.resolution, math.sin(t.theta) / m.resolution
        kernels.write_sampled(master.data, self.costs, float(ox), float(oy), float(res), c0, r0,
                              c1, r1, t.x / m.resolution, t.y / m.resolution, c, s, use_max)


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
        # pose.transform_points of the scan's origin, in the same float operations
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        sx, sy = data.origin
        origin = (pose.x + c * sx - s * sy, pose.y + s * sx + c * sy)
        pts = data.points_in(pose)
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
        # flat cells of the last scan's returns, one entry per return (hits only)
        self._returns: NDArray[np.int64] | None = None
        # the ray tracer's pass counts per cell (hits only), zero between calls
        self._passes: NDArray[np.int32] = np.zeros(0, dtype=np.int32)
        self._box = np.zeros(4, dtype=np.int64)  # a box the kernels hand back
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
            self._passes = np.zeros(self.data.size, dtype=np.int32)
        self.dirty = full_box(self.data.shape)
        kernels.warm_up()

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
        """Expire old marks (obstacle_timeout), clear along the rays, then mark the returns.
        A layer without sources only expires its marks (ROS runs such a layer empty)."""
        if source is None and not self.sources:
            self.expire(stamp)
            return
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
        p = np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            return
        # One compiled pass (kernels.raytrace): the ends are moved onto the grid's
        # edges along their rays in ROS's order, then traced; with hits, evidence,
        # not a verdict: a scan whose rays pass through a cell takes one unit of
        # evidence away (rays ending in it do not count: ROS frees the end cell, then
        # marks it), at most two units a scan (a pillar or a corner that grazing rays
        # run past keeps the evidence its returns gave it); a cell with enough
        # evidence left stays marked.
        use_hits = self.hits is not None
        returns = self._returns if use_hits and self._returns is not None else _NO_CELLS
        box = self._box
        n = kernels.raytrace(
            self.data,
            self.hits if use_hits else _NO_GRID,
            self._passes,
            p,
            ox,
            oy,
            gx,
            gy,
            res,
            x0,
            y0,
            math.ceil(raytrace_range / res),
            _EDGE_BACKOFF,
            returns,
            RETURN_WEIGHT * self.params.marking_confirmations,
            box,
        )
        if n:
            # a (capped) Bresenham line stays inside the box of its two end cells
            self._touch((int(box[0]), int(box[1]), int(box[2]), int(box[3])))

    def mark(
        self, origin: Sequence[float], points: ArrayLike, obstacle_range: float, stamp: float
    ) -> None:
        """LETHAL at each return closer than ``obstacle_range`` to the sensor, on the grid."""
        m = self.master
        h, w = self.data.shape
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        gx, gy = m.origin
        flat = kernels.grid_cells(p, float(origin[0]), float(origin[1]),
                                  float(obstacle_range * obstacle_range), float(gx), float(gy),
                                  float(m.resolution), h, w, False)
        if self.hits is not None:
            self._confirmed(flat, float(stamp))
            return
        cy, cx = np.divmod(flat, w)
        self.data[cy, cx] = LETHAL_OBSTACLE
        if self.last_marked is not None:
            self.last_marked[cy, cx] = float(stamp)
        self._touch(_cells_box(cx, cy))

    def _return_cells(self, points: ArrayLike) -> NDArray[np.int64]:
        """Flat indices of the cells holding ``points`` (on the grid), one per point."""
        m = self.master
        h, w = self.data.shape
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        gx, gy = m.origin
        return kernels.grid_cells(p, 0.0, 0.0, 0.0, float(gx), float(gy), float(m.resolution),
                                  h, w, True)

    def _confirmed(self, flat: NDArray[np.int64], stamp: float) -> None:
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
        return in most scans and stay marked.) The confirmed cells are set LETHAL
        (and stamped in ``last_marked``), in one compiled pass."""
        k = self.params.marking_confirmations
        box = self._box
        n = kernels.confirm_marks(
            self.data,
            self.hits,
            self.last_hit,
            _NO_TIMES if self.last_marked is None else self.last_marked,
            flat,
            stamp,
            float(self.params.confirmation_window),
            RETURN_WEIGHT,
            RETURN_WEIGHT * (k + 2),
            RETURN_WEIGHT * k,
            box,
        )
        if n:
            self._touch((int(box[0]), int(box[1]), int(box[2]), int(box[3])))

    def clear_footprint(self, robot_pose: Pose2D | Sequence[float], footprint: ArrayLike) -> None:
        """FREE under the footprint at ``robot_pose`` (when footprint_clearing_enabled)."""
        if not self.params.footprint_clearing_enabled:
            return
        pose = robot_pose if isinstance(robot_pose, Pose2D) else _pose(robot_pose)
        m = self.master
        # the cells of fpt.rasterise (inside by even-odd, plus the outline), set in
        # one compiled pass
        if (isinstance(footprint, np.ndarray) and not footprint.flags.writeable
                and footprint.dtype == np.float64 and footprint.ndim == 2
                and footprint.shape[1] == 2 and len(footprint) >= 3):
            # a costmap's own footprint (checked when it was set, then frozen):
            # fpt.transform without its copy and checks
            poly = pose.transform_points(footprint)
        else:
            poly = np.ascontiguousarray(fpt.transform(footprint, pose), dtype=np.float64)
        box = self._box
        gx, gy = m.origin
        if kernels.fill_polygon(self.data, poly, float(gx), float(gy), float(m.resolution),
                                FREE_SPACE, box):
            self._touch((int(box[0]), int(box[1]), int(box[2]), int(box[3])))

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
        kernels.combine(master.data, self.data, c0, r0, c1, r1,
                        self.params.combination_method == 1)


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


@functools.lru_cache(maxsize=64)
def _cost_table(
    resolution: float, inflation_radius: float, inscribed_radius: float, cost_scaling_factor: float
) -> NDArray[np.uint8]:
    """:func:`inflation_cost_table`, made once per parameter set (read-only)."""
    table = inflation_cost_table(resolution, inflation_radius, inscribed_radius,
                                 cost_scaling_factor)
    table.flags.writeable = False
    return table


def lethal_distance_sq(
    lethal: NDArray[np.bool_], cap: int | None = None, engine: str = "opencv"
) -> NDArray[np.int32]:
    """Squared Euclidean distance in cells from each cell to the nearest True cell.

    Exact integers (``dx² + dy²``). With ``cap``, values above it are set to ``cap + 1``.
    ``engine``: ``"opencv"`` (Felzenszwalb's transform in float32, rounded; exact for
    grids up to 2048 cells a side, larger ones go to SciPy), ``"scipy"``
    (``distance_transform_edt``) or ``"numba"`` (the same transform in integers,
    :func:`kernels.edt_inflate`). A grid without True cells gives ``cap + 1``
    (or int32 max) everywhere.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    big = np.iinfo(np.int32).max if cap is None else cap + 1
    if lethal.size == 0 or not lethal.any():
        return np.full(lethal.shape, big, dtype=np.int32)
    h, w = lethal.shape
    # numba: every distance up to cap is below (isqrt(cap) + 1)², exact in the kernel;
    # without a cap, a reach of h + w takes every column in
    reach = h + w if cap is None else math.isqrt(max(cap, 0))
    if engine == "numba" and reach <= _NUMBA_MAX_REACH:
        grid = np.where(lethal, np.uint8(LETHAL_OBSTACLE), np.uint8(FREE_SPACE))
        d = np.empty((h, w), dtype=np.int32)
        kernels.edt_inflate(grid, _NO_GRID, 0, 0, w, h, 0, 0, w, h, reach, big, _NO_TABLE, 0, d)
        return d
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
    engine: str = "numba",
    out: NDArray[np.uint8] | None = None,
) -> NDArray[np.uint8]:
    """The ROS inflation of a cost grid (see the module docstring), vectorised.

    Lethal cells are ``costs == 254``. With ``box``, only the cells of that box are
    written (lethal cells up to R cells outside it still count), which is how a
    bounded update stays exact. ``out`` may be ``costs`` itself (in place); by default
    a new array is returned. ``engine`` ``"numba"`` does the distance transform, the
    cost lookup and the combination in one compiled pass (:func:`kernels.edt_inflate`);
    the others give the same costs through :func:`lethal_distance_sq`.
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
    table = _cost_table(
        float(resolution), float(inflation_radius), float(inscribed_radius),
        float(cost_scaling_factor),
    )
    if engine == "numba" and r <= _NUMBA_MAX_REACH and out.dtype == np.uint8 and out.ndim == 2:
        # out holds the costs now: inflate it in place (a copy when not C-ordered)
        grid = out if out.flags.c_contiguous else np.ascontiguousarray(out)
        threshold = 1 if inflate_unknown else INSCRIBED_INFLATED_OBSTACLE
        if kernels.edt_inflate(grid, _NO_GRID, wc0, wr0, wc1, wr1, c0, r0, c1, r1, r, r * r + 1,
                               table, threshold, _NO_DIST) and grid is not out:
            out[...] = grid
        return out
    window = costs[wr0:wr1, wc0:wc1]
    lethal = window == LETHAL_OBSTACLE
    if not lethal.any():
        return out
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
        engine: str = "numba",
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
        self._layered: Any = None
        # the costs of a fixed costmap's static LETHAL cells, made once (see update_costs)
        self._base: NDArray[np.uint8] | None = None
        self._base_of: NDArray[np.uint8] | None = None
        self._falls = False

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
        self._layered = master
        self._base = self._base_of = None
        # max(table[a], table[b]) == table[min(a, b)] needs a table falling with distance
        self._falls = bool(np.all(np.diff(self.table.astype(np.int16)) <= 0))
        if self.engine == "numba":
            kernels.warm_up()

    def shift(self, dcol: int, drow: int) -> None:
        """Nothing is kept between updates."""

    def reset(self) -> None:
        """Nothing is kept between updates."""

    def _static_base(self, master: Any) -> NDArray[np.uint8] | None:
        """The inflated costs of the static map's LETHAL cells alone, for a fixed
        costmap (made on first use, kept while the map is the same), or None."""
        layered = self._layered
        if layered is None or getattr(layered, "rolling_window", True):
            return None
        static = next((x for x in getattr(layered, "layers", ()) if isinstance(x, StaticLayer)
                       and x.enabled and not x._rolling), None)
        if static is None or static.costs.shape != master.data.shape:
            return None
        if self._base_of is not static.costs:
            p = self.params
            base = np.where(static.costs == LETHAL_OBSTACLE, np.uint8(LETHAL_OBSTACLE),
                            np.uint8(FREE_SPACE))
            inflate(base, self.resolution, p.inflation_radius, self.inscribed_radius,
                    p.cost_scaling_factor, out=base)
            self._base, self._base_of = base, static.costs
        return self._base

    def update_costs(self, master: Any, box: Box) -> None:
        """Inflate the master grid inside ``box`` (in place).

        In a fixed costmap most LETHAL cells are the static map's walls, the same in
        every update: their costs are made once (:meth:`_static_base`), and each
        update transforms only the LETHAL cells off them (see
        :func:`kernels.edt_inflate`; the same costs as inflating them all). Where a
        wall cell of the map is not LETHAL in the master (an overwriting layer cleared
        it) the box is inflated in full.
        """
        if not self.enabled or self.cell_radius == 0:
            return
        p = self.params
        base = None
        if (self.engine == "numba" and self._falls and self.cell_radius <= _NUMBA_MAX_REACH
                and master.data.flags.c_contiguous):
            base = self._static_base(master)
        c0, r0, c1, r1 = box
        if base is not None and c1 > c0 and r1 > r0:
            r = self.cell_radius
            wc0, wr0, wc1, wr1 = grow_box(box, r, master.data.shape)
            threshold = 1 if p.inflate_unknown else INSCRIBED_INFLATED_OBSTACLE
            table = _cost_table(self.resolution, float(p.inflation_radius),
                                self.inscribed_radius, float(p.cost_scaling_factor))
            if kernels.edt_inflate(master.data, base, wc0, wr0, wc1, wr1, c0, r0, c1, r1, r,
                                   r * r + 1, table, threshold, _NO_DIST) >= 0:
                return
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
