"""Cleaning a built map: isolated specks out of free space, and areas erased by hand.

What a user otherwise does in an image editor after gmapping and map_saver:

* :func:`remove_specks` — a lidar with blind sectors, a person walking by, or a stray
  reflection leaves small groups of occupied cells in the middle of free space. Every
  8-connected group of occupied cells with fewer than ``min_size`` cells whose
  neighbours (the 8 cells round each of its cells) are all free or part of the group
  is set free. A group touching unknown space (or the map's edge) is kept: it may be
  the end of a wall seen from afar.
* :func:`erase_polygons` — cells whose centre lies inside a polygon (map frame,
  metres; even–odd rule) are set to the polygon's value (free by default, or unknown
  or occupied). :func:`read_polygons` reads them from YAML::

      # areas to overwrite, in map coordinates (m)
      erase:
        - [[1.0, 2.0], [3.5, 2.0], [3.5, 4.0]]      # set free
        - polygon: [[0, 0], [1, 0], [1, 1], [0, 1]]
          value: unknown                            # free | unknown | occupied

  (the top level may also be the list itself).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from navexec.nav_stack.config.yamlio import read_yaml
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

VALUES: dict[str, int] = {"free": FREE, "unknown": UNKNOWN, "occupied": OCCUPIED}


@dataclass(frozen=True)
class Polygon:
    """A polygon ``(K, 2)`` in the map frame and the value its cells get."""

    points: NDArray[np.float64]
    value: int = FREE
    where: str = ""


def remove_specks(grid: OccupancyGrid, min_size: int) -> tuple[OccupancyGrid, int, int]:
    """The grid with isolated occupied groups of fewer than ``min_size`` cells set free;
    also returns how many groups and cells were removed."""
    if min_size < 1:
        raise ValueError(f"remove_specks: min_size must be >= 1, got {min_size}")
    data = grid.data
    occ = data == OCCUPIED
    labels, n = ndimage.label(occ, structure=np.ones((3, 3), dtype=int))
    if n == 0:
        return _copy(grid, data.copy()), 0, 0
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    # Anything neither free nor occupied, and the outside of the map, counts as unknown.
    other = ~((data == FREE) | occ)
    other = np.pad(other, 1, constant_values=True)
    near_other = ndimage.binary_dilation(other, structure=np.ones((3, 3), bool))[1:-1, 1:-1]
    touches = np.bincount(labels[near_other & occ], minlength=n + 1) > 0
    remove = (sizes < min_size) & ~touches
    remove[0] = False
    out = data.copy()
    gone = remove[labels]
    out[gone] = FREE
    return _copy(grid, out), int(remove.sum()), int(gone.sum())


def points_in_polygon(xy: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Even–odd test of points ``(M, 2)`` against one polygon ``(K, 2)``, vectorised."""
    x, y = xy[:, 0][:, None], xy[:, 1][:, None]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (np.count_nonzero(crosses & (x < xi), axis=1) % 2) == 1


def erase_polygons(grid: OccupancyGrid, polygons: list[Polygon]) -> tuple[OccupancyGrid, int]:
    """The grid with the cells inside each polygon set to its value (later polygons
    win); also returns how many cells changed."""
    out = grid.data.copy()
    for poly in polygons:
        # Bounding box in cells (through the rotated origin, corners of the polygon).
        cells = grid.world_to_cell(poly.points)
        lo = np.maximum(cells.min(axis=0) - 1, 0)
        hi = np.minimum(cells.max(axis=0) + 1, [grid.width - 1, grid.height - 1])
        if np.any(hi < lo):
            continue
        cols, rows = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        cr = np.stack([cols.ravel(), rows.ravel()], axis=1)
        for k in range(0, len(cr), 1 << 18):  # bounded memory for big polygons
            part = cr[k : k + (1 << 18)]
            inside = points_in_polygon(grid.cell_to_world(part), poly.points)
            out[part[inside, 1], part[inside, 0]] = poly.value
    changed = int(np.count_nonzero(out != grid.data))
    return _copy(grid, out), changed


def read_polygons(path: str | os.PathLike[str]) -> list[Polygon]:
    """Polygons from a YAML file (format in the module docstring); every problem is an
    :class:`~nav_stack.errors.InputError` naming the file, entry and line."""
    data, lines, _ = read_yaml(path)
    src = str(path)
    items = data.get("erase") if isinstance(data, dict) else data
    base: tuple = ("erase",) if isinstance(data, dict) else ()
    if isinstance(data, dict) and set(data) - {"erase"}:
        extra = sorted(set(data) - {"erase"})
        raise InputError(f"{src}: unknown key(s) {extra} (expected 'erase')")
    if not isinstance(items, list) or not items:
        raise InputError(f"{src}: expected a list of polygons under 'erase'")
    out = []
    for i, item in enumerate(items):
        line = lines.get((*base, i))
        where = f"{src}: polygon {i}" + (f" (line {line})" if line else "")
        value = FREE
        pts = item
        if isinstance(item, dict):
            unknown = set(item) - {"polygon", "value"}
            if unknown:
                raise InputError(f"{where}: unknown key(s) {sorted(unknown)}")
            pts = item.get("polygon")
            v = item.get("value", "free")
            if v not in VALUES:
                raise InputError(f"{where}: value must be one of {sorted(VALUES)}, got {v!r}")
            value = VALUES[v]
        out.append(Polygon(_points(pts, where), value, where))
    return out


def _points(pts: ArrayLike, where: str) -> NDArray[np.float64]:
    try:
        arr = np.array(pts, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: points must be [[x, y], ...] numbers") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 3:
        raise InputError(f"{where}: need at least 3 points [x, y], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: points must be finite")
    area = 0.5 * abs(float(np.sum(arr[:, 0] * np.roll(arr[:, 1], -1)
                                  - np.roll(arr[:, 0], -1) * arr[:, 1])))
    if not area > 0 or not math.isfinite(area):
        raise InputError(f"{where}: the polygon has no area")
    return arr


def _copy(grid: OccupancyGrid, data: NDArray[np.int8]) -> OccupancyGrid:
    return OccupancyGrid(data, grid.resolution, grid.origin, grid.mode, grid.source)
