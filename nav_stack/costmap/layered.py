"""Layered costmaps: costmap_2d's master grid with its layers, global and local.

A :class:`LayeredCostmap` holds one master :class:`~nav_stack.costmap.grid.Costmap2D`
and its layers in plugin order (static, obstacle, inflation by default; see
:mod:`nav_stack.costmap.layers` for each layer's rules). Each update, as
costmap_2d's ``LayeredCostmap::updateMap``: the master cells to redo are reset to
the default (NO_INFORMATION with ``track_unknown_space``, else FREE), then every
layer writes into them in turn: the static layer overwrites, the obstacle layer
takes the maximum, the inflation layer inflates the combined LETHAL cells.

* A **rolling** costmap (``rolling_window``) is a window that follows the robot. Its
  origin moves as costmap_2d's does: to ``robot - (cells - 0.5)·res / 2``, snapped to
  whole cells from the current origin (truncated toward zero), so the grid stays on
  one lattice. The data is moved inside the same buffers (the overlap is copied,
  the newly exposed strips get the default): nothing is re-allocated. The whole
  window is recomputed on each update.
* A **fixed** costmap (the global one without ``rolling_window``) has the static
  map's size, resolution and origin. An update redoes only the box the layers
  changed, grown by the inflation radius: the result is the same as redoing all.

:class:`LocalCostmap` (rolling, in ``odom``: the robot's ``local_costmap``; a static
layer there is placed through map -> odom) and
:class:`GlobalCostmap` (the static map plus observations) build one from plain values
or from a resolved costmap parameter section (``XCostmap.from_params``).
``.costmap`` is the master grid as a read-only view for the planners; it follows the
rolling window (its ``origin`` is updated in place).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.config.ros import LAYER_TYPES
from navexec.nav_stack.costmap.grid import FREE_SPACE, LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.costmap.layers import (
    Box,
    InflationLayer,
    InflationParams,
    ObservationSource,
    ObstacleLayer,
    ObstacleParams,
    StaticLayer,
    StaticParams,
    full_box,
    grow_box,
    inflate,
    inflation_cost_table,
    lethal_distance_sq,
    shift_grid,
    union_box,
)
from navexec.nav_stack.errors import ConfigError, InputError, MapError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OccupancyGrid
from navexec.nav_stack.scan import LaserScan

__all__ = [
    "GlobalCostmap",
    "InflationLayer",
    "InflationParams",
    "LayeredCostmap",
    "LocalCostmap",
    "ObservationSource",
    "ObstacleLayer",
    "ObstacleParams",
    "StaticLayer",
    "StaticParams",
    "inflate",
    "inflation_cost_table",
    "lethal_distance_sq",
]

Layer = StaticLayer | ObstacleLayer | InflationLayer

#: Default layer parameters of the plain constructors (ROS defaults; see the dataclasses).
DEFAULT_STATIC = StaticParams()
DEFAULT_OBSTACLE = ObstacleParams()
DEFAULT_INFLATION = InflationParams()


def _xy(p: Pose2D | Sequence[float]) -> tuple[float, float]:
    if isinstance(p, Pose2D):
        return p.x, p.y
    arr = np.asarray(p, dtype=float).reshape(-1)
    if arr.size < 2 or not np.all(np.isfinite(arr[:3])):
        raise InputError(f"robot pose must be finite (x, y[, theta]), got {list(arr)}")
    return float(arr[0]), float(arr[1])


def _cells(size_m: float, resolution: float, what: str) -> int:
    """Cells along one side, as Costmap2DROS: ``(unsigned int)(size / resolution)``."""
    if not (math.isfinite(size_m) and size_m > 0 and math.isfinite(resolution) and resolution > 0):
        raise InputError(f"costmap {what}: need size > 0 and resolution > 0, got {size_m} and "
                         f"{resolution}")
    n = int(size_m / resolution)
    if n < 1:
        raise InputError(f"costmap {what} {size_m} m is less than one cell of {resolution} m")
    return n


class LayeredCostmap:
    """A master grid and its layers (costmap_2d's LayeredCostmap); see the module docstring.

    ``footprint`` is the padded footprint in ``base_link`` ((N, 2), as the layers use
    it: inscribed radius for the inflation, footprint clearing); None gives a point
    robot (inscribed radius 0).
    """

    def __init__(
        self,
        width: int,
        height: int,
        resolution: float,
        origin: tuple[float, float] = (0.0, 0.0),
        *,
        rolling_window: bool = False,
        track_unknown_space: bool = False,
        footprint: ArrayLike | None = None,
        frame_id: str = "map",
        layers: Iterable[Layer] = (),
    ) -> None:
        if int(width) < 1 or int(height) < 1:
            raise InputError(f"costmap size must be at least 1 x 1 cells, got {width} x {height}")
        self.rolling_window = bool(rolling_window)
        self.track_unknown_space = bool(track_unknown_space)
        self.default_value = NO_INFORMATION if track_unknown_space else FREE_SPACE
        data = np.full((int(height), int(width)), self.default_value, dtype=np.uint8)
        ox, oy = (float(v) for v in origin)
        self._master = Costmap2D(data, float(resolution), (ox, oy), frame_id)
        view = data.view()
        view.flags.writeable = False
        self._view = Costmap2D(view, float(resolution), (ox, oy), frame_id)
        if footprint is None:
            self.footprint = np.zeros((0, 2))
            self.inscribed_radius = 0.0
            self.circumscribed_radius = 0.0
        else:
            self.footprint = fpt.as_polygon(footprint)
            self.inscribed_radius = fpt.inscribed_radius(self.footprint)
            self.circumscribed_radius = fpt.circumscribed_radius(self.footprint)
        self.footprint.flags.writeable = False
        self.layers: list[Layer] = []
        self._dirty: Box | None = full_box(data.shape)
        for layer in layers:
            self.add(layer)

    # -- geometry -----------------------------------------------------------------
    @property
    def costmap(self) -> Costmap2D:
        """The master grid, read-only (same buffer; follows the rolling window)."""
        return self._view

    @property
    def resolution(self) -> float:
        return self._master.resolution

    @property
    def origin(self) -> tuple[float, float]:
        """World position of cell (0, 0)'s lower-left corner."""
        return self._master.origin

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in cells."""
        return self._master.data.shape  # type: ignore[return-value]

    @property
    def frame_id(self) -> str:
        return self._master.frame_id

    def add(self, layer: Layer) -> None:
        """Append a layer (plugin order matters: each writes over the previous ones)."""
        if any(existing.name == layer.name for existing in self.layers):
            raise InputError(f"costmap already has a layer named '{layer.name}'")
        layer.attach(self)
        self.layers.append(layer)
        self._dirty = full_box(self.shape)

    def layer(self, name: str) -> Layer:
        """The layer called ``name``."""
        for layer in self.layers:
            if layer.name == name:
                return layer
        raise KeyError(f"no layer {name!r} (layers: {', '.join(x.name for x in self.layers)})")

    def obstacle_layers(self) -> list[ObstacleLayer]:
        return [x for x in self.layers if isinstance(x, ObstacleLayer)]

    def static_costmap(self) -> Costmap2D | None:
        """The static layer's map as a costmap in ``map`` (its own cells: lethal where
        the map is occupied, unknown where it is), or None without a static layer or
        for a map whose origin is rotated. What the building allows, without what the
        sensors saw: the controller's verdict on a goal pose that cannot be taken."""
        layer = next((x for x in self.layers if isinstance(x, StaticLayer)), None)
        if layer is None or layer.map.origin[2] != 0.0:
            return None
        m = layer.map
        return Costmap2D(np.ascontiguousarray(layer.costs, dtype=np.uint8), m.resolution,
                         (float(m.origin[0]), float(m.origin[1])), "map")

    @property
    def inflation_cells(self) -> int:
        """Largest inflation radius of the layers, in cells."""
        return max(
            (x.cell_radius for x in self.layers if isinstance(x, InflationLayer) and x.enabled),
            default=0,
        )

    # -- rolling window -----------------------------------------------------------
    def update_origin(self, robot_xy: Pose2D | Sequence[float]) -> tuple[int, int]:
        """Re-centre a rolling window on the robot; returns the shift in cells.

        As costmap_2d's ``updateOrigin(robot - size_in_meters / 2)`` with
        ``size_in_meters = (cells - 0.5)·res``: the shift is truncated to whole cells.
        Data moves inside the same buffers. A fixed costmap does not move.
        """
        if not self.rolling_window:
            return (0, 0)
        rx, ry = _xy(robot_xy)
        h, w = self.shape
        res = self.resolution
        ox, oy = self.origin
        new_x = rx - (w - 1 + 0.5) * res / 2.0
        new_y = ry - (h - 1 + 0.5) * res / 2.0
        dcol = int((new_x - ox) / res)  # C++ int(): toward zero
        drow = int((new_y - oy) / res)
        if dcol == 0 and drow == 0:
            return (0, 0)
        origin = (ox + dcol * res, oy + drow * res)
        shift_grid(self._master.data, dcol, drow, self.default_value)
        self._master.origin = origin
        self._view.origin = origin
        for layer in self.layers:
            layer.shift(dcol, drow)
        self._dirty = full_box(self.shape)
        return (dcol, drow)

    # -- updates ------------------------------------------------------------------
    def update(
        self,
        scan: LaserScan | ArrayLike | None = None,
        sensor_pose: Pose2D | Sequence[float] | None = None,
        robot_pose: Pose2D | Sequence[float] | None = None,
        stamp: float = 0.0,
        *,
        source: str | None = None,
    ) -> None:
        """One costmap cycle: move the window, clear and mark, footprint clearing, combine.

        ``scan`` is a :class:`~nav_stack.scan.LaserScan` with ``sensor_pose`` =
        costmap_T_{scan.frame_id}, or (M, 2) returns in the costmap frame with
        ``sensor_pose`` the sensor's position; ``source`` names the observation source
        (default: each obstacle layer's first one). ``robot_pose`` (costmap frame) is
        needed by a rolling window and for footprint clearing.
        """
        if self.rolling_window:
            if robot_pose is None:
                raise InputError("a rolling costmap needs the robot pose to update")
            self.update_origin(robot_pose)
        obstacle = self.obstacle_layers()
        for layer in obstacle:
            layer.expire(stamp)
        if scan is not None:
            if sensor_pose is None:
                raise InputError("costmap update: a scan needs its sensor pose")
            targets = [x for x in obstacle if source is None or source in x.sources]
            if source is not None and not targets:
                raise InputError(f"no obstacle layer has an observation source '{source}'")
            for layer in targets:
                if layer.enabled:
                    layer.update(scan, sensor_pose, stamp, source)
        if robot_pose is not None and len(self.footprint):
            for layer in obstacle:
                if layer.enabled:
                    layer.clear_footprint(robot_pose, self.footprint)
        self.update_map()

    def set_map_pose(self, frame_in_map: Pose2D | None) -> None:
        """Place the static layers' map in this costmap's frame (``map_T_frame``).

        A costmap kept in ``odom`` with a static layer (a local costmap with
        ``static_map``) samples the map through the current map -> odom; None (not
        localised) leaves the map out. The next update redoes the whole grid.
        """
        for layer in self.layers:
            if isinstance(layer, StaticLayer):
                layer.set_frame_in_map(frame_in_map)
                self._dirty = full_box(self.shape)

    def update_map(self) -> Box | None:
        """Recombine the layers where something changed; returns the box redone."""
        dirty = self._dirty
        for layer in self.obstacle_layers():
            dirty = union_box(dirty, layer.dirty)
            layer.dirty = None
        self._dirty = None
        if dirty is None:
            return None
        box = full_box(self.shape) if self.rolling_window else grow_box(
            dirty, self.inflation_cells, self.shape
        )
        c0, r0, c1, r1 = box
        self._master.data[r0:r1, c0:c1] = self.default_value
        for layer in self.layers:
            layer.update_costs(self._master, box)
        return box

    def reset(self) -> None:
        """Forget all observations and rebuild the grid (costmap_2d ``resetLayers``)."""
        for layer in self.layers:
            layer.reset()
        self._master.data[...] = self.default_value
        self._dirty = full_box(self.shape)
        self.update_map()

    def clear_outside(self, reset_distance: float, robot_xy: Pose2D | Sequence[float]) -> None:
        """move_base's clear_costmap_recovery: forget obstacles away from the robot.

        Every obstacle layer is set to NO_INFORMATION outside the square of side
        ``reset_distance`` centred on the robot (so "clear obstacles farther than 3 m"
        keeps a 3 m square, 1.5 m each way), then the grid is recombined; where the
        obstacle layer knows nothing, the static map (or the default) shows again.
        ROS clears the layers named in its ``layer_names`` (default "obstacles", which
        misses the pre-Hydro "obstacle_layer"); here every obstacle layer is cleared.
        """
        if not (math.isfinite(reset_distance) and reset_distance >= 0.0):
            raise InputError(f"clear_outside: reset_distance must be >= 0, got {reset_distance}")
        xy = _xy(robot_xy)
        for layer in self.obstacle_layers():
            layer.clear_outside(reset_distance, xy)
        self.update_map()

    # -- reading ------------------------------------------------------------------
    def lethal_mask(self) -> NDArray[np.bool_]:
        """(H, W) True where the master grid is LETHAL."""
        return self._master.data == LETHAL_OBSTACLE

    def lethal_cells(self) -> NDArray[np.int64]:
        """(K, 2) ``[col, row]`` of the LETHAL cells."""
        rows, cols = np.nonzero(self.lethal_mask())
        return np.stack([cols, rows], axis=1).astype(np.int64)

    def lethal_points(self) -> NDArray[np.float64]:
        """(K, 2) world centres of the LETHAL cells."""
        return self._master.cell_to_world(self.lethal_cells())

    def cost_at(self, xy: ArrayLike) -> NDArray[np.uint8]:
        """Costs at world points ``(..., 2)``; off the grid is NO_INFORMATION."""
        return self._master.cost_at(xy)

    def footprint_cells(self, pose: Pose2D | Sequence[float]) -> NDArray[np.int64]:
        """(K, 2) cells under the footprint at ``pose`` (on the grid only)."""
        if not len(self.footprint):
            raise InputError("this costmap has no footprint")
        p = pose if isinstance(pose, Pose2D) else Pose2D(*np.asarray(pose, float).reshape(3))
        return fpt.rasterise(fpt.transform(self.footprint, p), self._master)


# --------------------------------------------------------------------------- from params


def _layers_from_params(
    params: Any, static_map: OccupancyGrid | None, engine: str, where: str
) -> list[Layer]:
    layers: list[Layer] = []
    for name, section in params.layers().items():
        kind = LAYER_TYPES.get(params.layer_type(name))
        if kind == "static":
            if static_map is None:
                raise ConfigError(
                    [f"layer '{name}' is a static layer but no map was given"], where
                )
            layers.append(StaticLayer(static_map, StaticParams.from_section(section), name))
        elif kind in ("obstacle", "voxel"):  # a voxel layer is used as its 2-D projection
            layers.append(ObstacleLayer(ObstacleParams.from_section(section), name))
        elif kind == "inflation":
            layers.append(InflationLayer(InflationParams.from_section(section), name, engine))
    return layers


class LocalCostmap(LayeredCostmap):
    """The robot's rolling local costmap: obstacle and inflation layers (and the map).

    Plain constructor: size in metres (``int(size / resolution)`` cells, as ROS);
    ``footprint`` is the *padded* footprint (see :func:`nav_stack.footprint.from_params`).
    """

    def __init__(
        self,
        width: float = 4.0,
        height: float = 4.0,
        resolution: float = 0.025,
        *,
        footprint: ArrayLike | None = None,
        obstacle: ObstacleParams | None = DEFAULT_OBSTACLE,
        inflation: InflationParams | None = DEFAULT_INFLATION,
        track_unknown_space: bool = False,
        rolling_window: bool = True,
        origin: tuple[float, float] = (0.0, 0.0),
        frame_id: str = "odom",
        layers: Iterable[Layer] | None = None,
        engine: str = "numba",
    ) -> None:
        if layers is None:
            layers = []
            if obstacle is not None:
                layers.append(ObstacleLayer(obstacle))
            if inflation is not None:
                layers.append(InflationLayer(inflation, engine=engine))
        super().__init__(
            _cells(width, resolution, "width"),
            _cells(height, resolution, "height"),
            resolution,
            origin,
            rolling_window=rolling_window,
            track_unknown_space=track_unknown_space,
            footprint=footprint,
            frame_id=frame_id,
            layers=layers,
        )

    @classmethod
    def from_params(
        cls, params: Any, static_map: OccupancyGrid | None = None, *, engine: str = "numba"
    ) -> LocalCostmap:
        """From a resolved costmap section, e.g. ``profile.nav.local_costmap``.

        Layers follow its ``plugins``. A static layer there (``static_map: true``)
        needs ``static_map``; in a costmap kept in another frame than ``map`` it is
        placed with :meth:`set_map_pose` before each update (until then it writes
        nothing), as costmap_2d's rolling static layer follows tf.
        """
        where = getattr(params, "key_path", "local_costmap")
        layers = _layers_from_params(params, static_map, engine, where)
        if str(params["global_frame"]).lstrip("/") != "map":
            for layer in layers:
                if isinstance(layer, StaticLayer):
                    layer.needs_frame = True
        return cls(
            float(params["width"]),
            float(params["height"]),
            float(params["resolution"]),
            footprint=fpt.from_params(params),
            track_unknown_space=bool(params["track_unknown_space"]),
            rolling_window=bool(params["rolling_window"]),
            origin=(float(params["origin_x"]), float(params["origin_y"])),
            frame_id=str(params["global_frame"]),
            layers=layers,
        )


class GlobalCostmap(LayeredCostmap):
    """The static map plus observations (and inflation).

    Fixed (default): the grid is the map's, cell for cell (its size, resolution and
    origin; the costmap's own width/height/resolution are not used, as in ROS). The
    map's origin must not be rotated: a costmap is axis-aligned. Rolling: a
    ``width`` x ``height`` window at ``resolution`` that follows the robot and samples
    the map at its cell centres (the robot used an 8 m window at 0.05 m).
    """

    def __init__(
        self,
        static_map: OccupancyGrid,
        *,
        footprint: ArrayLike | None = None,
        static: StaticParams = DEFAULT_STATIC,
        obstacle: ObstacleParams | None = DEFAULT_OBSTACLE,
        inflation: InflationParams | None = DEFAULT_INFLATION,
        track_unknown_space: bool = False,
        rolling_window: bool = False,
        width: float = 8.0,
        height: float = 8.0,
        resolution: float | None = None,
        origin: tuple[float, float] = (0.0, 0.0),
        frame_id: str = "map",
        layers: Iterable[Layer] | None = None,
        engine: str = "numba",
    ) -> None:
        if not isinstance(static_map, OccupancyGrid):
            raise InputError(
                f"GlobalCostmap needs an OccupancyGrid (nav_stack.maps.load_map), got "
                f"{type(static_map).__name__}"
            )
        if layers is None:
            layers = [StaticLayer(static_map, static)]
            if obstacle is not None:
                layers.append(ObstacleLayer(obstacle))
            if inflation is not None:
                layers.append(InflationLayer(inflation, engine=engine))
        if rolling_window:
            res = static_map.resolution if resolution is None else float(resolution)
            w, h = _cells(width, res, "width"), _cells(height, res, "height")
            grid_origin = origin
        else:
            if abs(static_map.origin[2]) > 1e-12:
                src = f" {static_map.source}" if static_map.source else ""
                raise MapError(
                    f"map{src}: origin yaw {static_map.origin[2]} rad: a fixed global costmap "
                    "is axis-aligned with the map's cells, so the map origin must have yaw 0 "
                    "(costmap_2d silently ignores it; use a rolling window, which samples "
                    "the rotated map correctly)"
                )
            res = static_map.resolution
            h, w = static_map.data.shape
            grid_origin = (static_map.origin[0], static_map.origin[1])
        super().__init__(
            w,
            h,
            res,
            grid_origin,
            rolling_window=rolling_window,
            track_unknown_space=track_unknown_space,
            footprint=footprint,
            frame_id=frame_id,
            layers=layers,
        )
        self.static_map = static_map
        if not self.rolling_window:
            self.update_map()

    @classmethod
    def from_params(
        cls,
        params: Any,
        static_map: OccupancyGrid,
        *,
        rolling_window: bool | None = None,
        engine: str = "numba",
    ) -> GlobalCostmap:
        """From a resolved costmap section, e.g. ``profile.nav.global_costmap``.

        Layers follow its ``plugins``; when they hold no static layer, one with the
        default parameters is put first (this costmap is made from ``static_map``).
        ``rolling_window`` overrides the file's (e.g. a full-map costmap for planning
        although the robot used an 8 m window).
        """
        where = getattr(params, "key_path", "global_costmap")
        layers = _layers_from_params(params, static_map, engine, where)
        if not any(isinstance(x, StaticLayer) for x in layers):
            layers.insert(0, StaticLayer(static_map))
        rolling = bool(params["rolling_window"]) if rolling_window is None else rolling_window
        return cls(
            static_map,
            footprint=fpt.from_params(params),
            track_unknown_space=bool(params["track_unknown_space"]),
            rolling_window=rolling,
            width=float(params["width"]),
            height=float(params["height"]),
            resolution=float(params["resolution"]),
            origin=(float(params["origin_x"]), float(params["origin_y"])),
            frame_id=str(params["global_frame"]),
            layers=layers,
        )
