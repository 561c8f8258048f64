"""The geometry of the shipped lab world, and the function that draws its map.

A lab of 12 m x 9 m inside its walls, laid out like the reference mission's:

* points 1..4 with a QR code on the floor at each (1: ``initial_pos``; 2, 3 and 4:
  the goal at the next point; a person shows the goal at 2);
* a shelving block splits the south half in two; the only short way through it is a
  passage 0.95 m wide and 1.5 m long (the robot is 0.6875 m wide, so about 0.13 m
  on each side) on the leg 2 -> 3; the long way round goes north, through the big
  room and back south through a door in the east;
* the leg 4 -> 1 is the longest and winds round two desk rows (five turns).

Everything is an axis-aligned rectangle on the 0.05 m grid, so the map draws it
exactly. ``missions/worlds/lab/lab_map.pgm`` is :func:`lab_grid` saved with
:func:`nav_stack.maps.save_map`; a test checks the two still agree. Redraw with
``python -m hardware.sim.lab_world missions/worlds/lab``.
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from navexec.hardware.sim.world import rasterise_polygons, rect_polygon
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, save_map

RESOLUTION = 0.05
INTERIOR = (12.0, 9.0)  # x, y extent inside the walls (m)
WALL = 0.2  # wall thickness (m)
MARGIN = 0.5  # the map reaches this far beyond the interior (unknown outside the walls)

Rect = tuple[float, float, float, float]  # x_min, y_min, x_max, y_max

#: The tight passage through the shelving (x_min, y_min, x_max, y_max).
PASSAGE: Rect = (6.0, 2.05, 7.5, 3.0)

FURNITURE: dict[str, Rect] = {
    # The shelving block that splits the south half, with the passage through it.
    "shelves_south": (6.0, 0.0, 7.5, PASSAGE[1]),
    "shelves_north": (6.0, PASSAGE[3], 7.5, 4.5),
    # The bench that closes the east room to the north, leaving a door at x > 10.2.
    "bench_east": (7.5, 4.0, 10.2, 4.5),
    # Desk rows in the west half, which the leg 4 -> 1 winds round.
    "desk_row_a": (0.0, 3.3, 4.2, 4.1),
    "desk_row_b": (1.6, 6.0, 4.4, 6.8),
    # An island desk in the big room.
    "desk_island": (7.6, 5.6, 9.6, 6.4),
    # Against the walls.
    "shelf_north_west": (0.0, 8.4, 3.5, 9.0),
    "desks_north_east": (8.6, 8.0, 11.4, 9.0),
    "desk_south_west": (2.8, 0.0, 4.0, 0.8),
    "desk_south_east": (8.2, 0.0, 10.4, 0.9),
}

#: The four mission points: where the robot stops and where the codes lie.
POINTS: dict[str, Pose2D] = {
    "1": Pose2D(1.5, 1.5, 0.0),
    "2": Pose2D(4.6, 2.55, 0.0),
    "3": Pose2D(9.3, 2.55, 0.0),
    "4": Pose2D(10.6, 7.0, 3.1416),
}

#: A drivable route for every leg: straight segments, turning on the spot at each
#: waypoint (the robot turns about base_link, so every turn point is at least
#: 0.8 m from anything).
ROUTES: dict[str, list[tuple[float, float]]] = {
    "1-2": [(1.5, 1.5), (4.6, 2.55)],
    "2-3": [(4.6, 2.55), (9.3, 2.55)],
    "3-4": [(9.3, 2.55), (11.1, 2.55), (11.1, 7.0), (10.6, 7.0)],
    "4-1": [(10.6, 7.0), (6.7, 7.0), (6.7, 5.4), (5.1, 5.4), (5.1, 2.55), (1.5, 1.5)],
}


@dataclass(frozen=True)
class LabGeometry:
    """The lab as polygons (map frame) plus its map extent."""

    walls: list[NDArray[np.float64]]
    furniture: dict[str, NDArray[np.float64]]
    interior: NDArray[np.float64]
    origin: tuple[float, float, float]
    size_cells: tuple[int, int]  # width, height
    resolution: float = RESOLUTION
    points: dict[str, Pose2D] = field(default_factory=lambda: dict(POINTS))


def build_lab() -> LabGeometry:
    """The lab's walls and furniture as rectangles, and the extent of its map."""
    w, h = INTERIOR
    t = WALL
    walls = [
        rect_polygon(-t, -t, w + t, 0.0),  # south
        rect_polygon(-t, h, w + t, h + t),  # north
        rect_polygon(-t, 0.0, 0.0, h),  # west
        rect_polygon(w, 0.0, w + t, h),  # east
    ]
    furniture = {name: rect_polygon(*r) for name, r in FURNITURE.items()}
    width = round((w + 2 * MARGIN) / RESOLUTION)
    height = round((h + 2 * MARGIN) / RESOLUTION)
    return LabGeometry(
        walls=walls,
        furniture=furniture,
        interior=rect_polygon(0.0, 0.0, w, h),
        origin=(-MARGIN, -MARGIN, 0.0),
        size_cells=(width, height),
    )


def lab_grid(geometry: LabGeometry | None = None) -> OccupancyGrid:
    """The lab's map: free inside, walls and furniture occupied, unknown outside."""
    geo = build_lab() if geometry is None else geometry
    width, height = geo.size_cells
    grid = OccupancyGrid(
        data=np.full((height, width), UNKNOWN, dtype=np.int8),
        resolution=geo.resolution,
        origin=geo.origin,
    )
    data = grid.data
    data[rasterise_polygons(grid, [geo.interior])] = FREE
    data[rasterise_polygons(grid, [*geo.walls, *geo.furniture.values()])] = OCCUPIED
    return grid


def write_lab_map(folder: str | Path) -> Path:
    """Write ``lab_map.yaml`` + ``lab_map.pgm`` into ``folder``; returns the YAML path."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    return save_map(lab_grid(), out / "lab_map.yaml")


def route_poses(
    waypoints: list[tuple[float, float]],
    start_heading: float,
    end_heading: float,
    step: float = 0.05,
    turn_step: float = math.radians(5.0),
) -> NDArray[np.float64]:
    """(M, 3) poses along a route driven forwards in straight segments, turning on the
    spot at the start, at each waypoint and at the end (the shorter way round)."""
    poses: list[tuple[float, float, float]] = []
    heading = start_heading

    def turn_to(x: float, y: float, target: float) -> float:
        d = math.remainder(target - heading, 2 * math.pi)
        n = max(1, math.ceil(abs(d) / turn_step))
        poses.extend((x, y, heading + d * k / n) for k in range(n + 1))
        return heading + d

    for (x0, y0), (x1, y1) in itertools.pairwise(waypoints):
        heading = turn_to(x0, y0, math.atan2(y1 - y0, x1 - x0))
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
        poses.extend(
            (x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n, heading) for k in range(n + 1)
        )
    x, y = waypoints[-1]
    turn_to(x, y, end_heading)
    return np.array(poses)


def main(argv: list[str] | None = None) -> int:
    """``python -m hardware.sim.lab_world FOLDER``: (re)write the lab's map there."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m hardware.sim.lab_world FOLDER", file=sys.stderr)
        return 2
    print(write_lab_map(args[0]))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
