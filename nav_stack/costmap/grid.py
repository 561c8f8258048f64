"""The costmap grid: costmap_2d's cell values on a world-anchored array.

Values follow costmap_2d: ``FREE_SPACE`` 0, ``INSCRIBED_INFLATED_OBSTACLE`` 253,
``LETHAL_OBSTACLE`` 254, ``NO_INFORMATION`` 255, and 1..252 for inflated cost.
Like :class:`~nav_stack.maps.OccupancyGrid`, row 0 is the bottom (lowest y) and
``origin`` is the world position of the lower-left corner of cell (0, 0); a
costmap is axis-aligned in its frame (``map`` for the global costmap, ``odom``
for the local one), as costmap_2d's are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FREE_SPACE = 0
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255


@dataclass(eq=False)
class Costmap2D:
    """A uint8 cost grid of shape (height, width) anchored in ``frame_id``."""

    data: NDArray[np.uint8]
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    frame_id: str = "map"

    def __post_init__(self) -> None:
        if self.data.dtype != np.uint8 or self.data.ndim != 2:
            raise ValueError(f"costmap data must be a 2-D uint8 array, got {self.data.dtype} "
                             f"with shape {self.data.shape}")
        if not self.resolution > 0:
            raise ValueError(f"costmap resolution must be > 0, got {self.resolution}")

    @classmethod
    def empty(
        cls,
        width_m: float,
        height_m: float,
        resolution: float,
        origin: tuple[float, float] = (0.0, 0.0),
        value: int = FREE_SPACE,
        frame_id: str = "map",
    ) -> Costmap2D:
        """A costmap of the given size in metres, every cell set to ``value``."""
        w = max(1, round(width_m / resolution))
        h = max(1, round(height_m / resolution))
        return cls(np.full((h, w), value, np.uint8), resolution, origin, frame_id)

    @property
    def width(self) -> int:
        return self.data.shape[1]

    @property
    def height(self) -> int:
        return self.data.shape[0]

    @property
    def size_m(self) -> tuple[float, float]:
        """Width and height in metres."""
        return self.width * self.resolution, self.height * self.resolution

    def world_to_cell(self, xy: ArrayLike) -> NDArray[np.int64]:
        """Cells ``[col, row]`` holding world points ``(..., 2)`` (may be out of bounds)."""
        p = np.asarray(xy, dtype=float)
        out = np.empty(p.shape, dtype=np.int64)
        out[..., 0] = np.floor((p[..., 0] - self.origin[0]) / self.resolution)
        out[..., 1] = np.floor((p[..., 1] - self.origin[1]) / self.resolution)
        return out

    def cell_to_world(self, cells: ArrayLike) -> NDArray[np.float64]:
        """World coordinates of the centres of cells ``[col, row]``."""
        c = np.asarray(cells, dtype=float)
        out = np.empty(c.shape)
        out[..., 0] = self.origin[0] + (c[..., 0] + 0.5) * self.resolution
        out[..., 1] = self.origin[1] + (c[..., 1] + 0.5) * self.resolution
        return out

    def in_bounds(self, cells: ArrayLike) -> NDArray[np.bool_]:
        """Whether cells ``[col, row]`` lie on the map."""
        c = np.asarray(cells)
        return (c[..., 0] >= 0) & (c[..., 0] < self.width) & (c[..., 1] >= 0) & (
            c[..., 1] < self.height
        )

    def cost_at(self, xy: ArrayLike) -> NDArray[np.uint8]:
        """Cost at world points ``(..., 2)``; off the map counts as NO_INFORMATION."""
        cells = self.world_to_cell(xy)
        ok = self.in_bounds(cells)
        out = np.full(ok.shape, NO_INFORMATION, np.uint8)
        out[ok] = self.data[cells[..., 1][ok], cells[..., 0][ok]]
        return out

    def copy(self) -> Costmap2D:
        return Costmap2D(self.data.copy(), self.resolution, self.origin, self.frame_id)
