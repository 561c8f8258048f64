"""Reproducible simulator worlds with a QR tour: offices, warehouses, corridor networks.

:func:`generate` draws a building of one of :data:`KINDS` from ``numpy.random.
default_rng(seed)`` and writes, into a folder, everything a mission needs::

    <name>_map.pgm, <name>_map.yaml   the map (map_server trinary, 0.05 m cells)
    <name>.yaml                       the world (hardware.sim.world format)
    <name>_mission.yaml               a QR tour of it, like missions/reference.yaml

with ``<name> = <kind>_<seed>``. The same kind and seed give the same bytes (nothing
else goes in: no clock, no file system order). :func:`from_map` puts the same kind of
tour, people and obstacles on an existing map_server map (a real building, a map
built from lidar logs), copying the map beside the world.

**The buildings.** Everything is an axis-aligned rectangle on the 0.05 m grid, drawn
exactly: floor rectangles are free, the cells within 0.2 m of the floor (a dilation)
are walls, the rest of the map (0.5 m round the building) is unknown; furniture and
racks are occupied cells inside the floor.

* ``office``: one or two corridors, rooms on both sides (3.0-5.5 m wide, 3.2-5.0 m
  deep, one door each, often a desk against the far wall, sometimes a cupboard), a
  lobby of 4.5-7 m at the east end where the corridors open, and with two corridors
  often a west corridor joining them into a ring.
* ``warehouse``: an open hall: a staging area of 3.5-5.5 m along the south wall
  (pallets against it), then 3-5 rows of racks (0.9-1.3 m deep, or 1.8-2.4 m
  back-to-back) running along x with aisles between them, cross aisles at both ends
  and along the north wall, often one more across the middle. Half of the layouts
  are turned by 90 degrees (aisles along y).
* ``corridors``: a 3-4 x 2-3 grid of landings (square halls, 2.4-3.6 m, never
  narrower than a corridor that meets them) 6-10 m apart, joined by straight
  corridors along a random spanning tree plus extra edges (each with probability
  0.35, at least one), so the network always holds a ring.

**Distributions.** Lengths are drawn uniformly from the 0.05 m grid values of their
range (``rng.integers`` over cells): every corridor, aisle and cross aisle width
uniformly from 1.10, 1.15, ..., 3.00 m (:data:`CORRIDOR_WIDTH`), every door width
uniformly from 0.80, 0.85, ..., 1.60 m (:data:`DOOR_WIDTH`); the other sizes above
likewise from their ranges. A layout that cannot hold a feasible tour would be drawn
again from the same generator (:data:`MAX_ATTEMPTS` times at most), which would bias
the widths towards feasible ones; in seeds 0-59 of every kind no layout was drawn
twice (each has a lobby, staging area or landings to tour), and the corridor widths
written were spread evenly over the range. Tours avoid what the robot cannot drive
(narrow corridors it would have to turn in, doors under 1.0 m: see below). The
widths drawn are recorded in :attr:`GeneratedWorld.corridors` and
:attr:`GeneratedWorld.doors` (as measured on the map: the free run across them
between walls).

**The tour.** The reference robot is long (base_link at its front axle, body to
0.752 m behind it), so it needs a disc of about 0.76 m radius to turn in place, and
it cannot turn in a 1.1 m corridor. Poses are chosen on a configuration space
(:class:`ConfigSpace`) with the global planner's motion model: the robot drives
straight along one of 8 headings (every 45 degrees) where its footprint grown by
:data:`ROUTE_MARGIN` fits (a dilation of the blocked cells by the rotated
footprint), and turns on the spot between neighbouring headings where the swept
footprint grown by :data:`TURN_SWEEP_MARGIN` fits; poses joined by such moves form
its components. The start and the goals are cells where the robot can turn right
round with room to spare (free disc >= circumscribed radius + :data:`TURN_MARGIN`),
all in the component with most such cells, in different places (rooms, landings,
halls) where possible, consecutive poses at least :data:`MIN_LEG` apart in a straight
line and at most :data:`MAX_LEG` apart along the shortest drivable path, headed along
the longest free axis through them (the corridor or aisle). Each pose is checked
with the exact footprint every 5 degrees (:meth:`hardware.sim.world.World.collides`).
Codes on the floor: at the start ``initial_pos``, at each goal the next goal's
``goal X Y TH map``, the last one back to the start; the first goal is shown to the
camera (``shown_codes``). The margins were set by driving generated tours with the
executive: allowing partial turns, the robot was sent through 1.15 m corridors
turning at facing doorways (it got through only with many recoveries and a
collision), and with 0.08 m of drive margin through 0.90 m doors after a turn in the
corridor (it gave up).

**Obstacles and people.** 2-4 boxes and carts the map does not know stand near walls
in wide places (local width >= 2.4 m) within 1 m of where the robot can drive, at
least 1.6 m from every code and 1 m from every door; with them in, the tour's poses
must still be one component of the configuration space, else the last one placed is
dropped. 1-3 people walk pingpong paths of 3-8 m along corridors, aisles and halls
(radius 0.25 m, speed 0.40-0.90 m/s, start delay 0-8 s) where the robot can drive,
preferring lanes 1.8 m wide or more (room to pass them), and keeping 1.5 m from the
codes and 0.5 m from the doors. On an existing map (:func:`from_map`: a real building,
many times the size of its tour) "where the robot can drive" is narrowed to within
:data:`ROUTE_NEAR` of the tour's shortest drivable paths, so that people walk and
obstacles stand on the corridors the tour drives, and half the people's lanes are drawn
through the narrower parts of the route (a tour's wide places are mostly its codes'
turning places, which people keep away from). And a tour is drawn again while a pose
or a point of its route is where the lidar would see too little of the map
(:data:`MIN_EXPLAINED`): beside glass walls and windows a real map is unknown, solid
for the simulator but no wall for the localiser, which then stops the robot. The map
can be copied as it is or re-encoded as an 8-bit grayscale PNG (``image_suffix``), the
same cells in a file some 30 times smaller than a building's PGM.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from navexec.hardware.sim.world import (
    BLOCKING_VALUE,
    World,
    blocked_cells,
    load_world,
    signed_distance_to_polygon,
)
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import (
    FREE,
    IMAGE_RECORD_PREFIX,
    OCCUPIED,
    UNKNOWN,
    MapMetadata,
    OccupancyGrid,
    load_map,
    read_image,
    read_map_yaml,
    save_map,
)
from navexec.nav_stack.outputs import write_atomic
from navexec.nav_stack.qr import QrGoal, QrInitialPose, parse_qr_text

#: The kinds of building :func:`generate` draws.
KINDS: tuple[str, ...] = ("office", "warehouse", "corridors")

RESOLUTION = 0.05  # m per cell of the generated maps
WALL_CELLS = 4  # walls 0.2 m thick
MARGIN_CELLS = 10  # 0.5 m of unknown round the building
#: Range of corridor, aisle and cross-aisle widths (m), drawn uniformly on the grid.
CORRIDOR_WIDTH = (1.1, 3.0)
#: Range of door widths (m), drawn uniformly on the grid.
DOOR_WIDTH = (0.8, 1.6)

N_DRIVE = 8  # drive headings of the configuration space (every 45 degrees)
SWEEP_STEP_DEG = 3.0  # a turn between them is checked every 3 degrees
#: Clearance (m) the body keeps from walls on the way (configuration space): driving
#: straight (the body is 0.6875 m wide: doors of 1.0 m and more), and turning right
#: round at a turning spot (free disc of about 0.9 m radius).
ROUTE_MARGIN = 0.12
TURN_SWEEP_MARGIN = 0.12
#: Room beyond the footprint's circumscribed radius at the start and the goals (m).
TURN_MARGIN = 0.25
#: Least straight-line distance (m) between consecutive poses of the tour.
MIN_LEG = 4.0
#: Longest drivable path (m) of a leg: keeps a tour to minutes of driving.
MAX_LEG = 20.0
MIN_SEPARATION = 2.0  # m between any two poses of the tour
N_GOALS = (3, 5)  # goals of a generated tour (plus the start)
N_PEOPLE = (1, 3)
N_OBSTACLES = (2, 4)
MAX_ATTEMPTS = 25  # layouts drawn before giving up
CODE_SIZE = 0.06
#: Sideways offset (m) of the start code from the camera's axis at the start.
START_CODE_OFFSET = (0.07, 0.09)
PERSON_RADIUS = 0.25
PERSON_SPEED = (0.4, 0.9)
PERSON_DELAY = (0.0, 8.0)
PERSON_WALK = (3.0, 8.0)  # length of a pingpong path (m)
PEOPLE_CODE_CLEARANCE = 1.5  # m between a person's path and any code
PEOPLE_DOOR_CLEARANCE = 0.5  # m between a person's path and any door (not in doorways)
OBSTACLE_CODE_CLEARANCE = 1.6  # m between an obstacle and any code
WIDE_LANE_ROOM = 0.9  # room (m) along a lane 1.8 m wide: the robot can pass a person
NARROW_LANE_ROOM = 0.5
#: The analysis grid is no finer than this (finer maps are pooled, conservatively).
ANALYSIS_RESOLUTION = 0.05
PEOPLE_NAMES = ("alice", "bob", "carol", "dave", "erin", "frank", "grace", "heidi")

RECOVERY_BLOCK = (
    "recovery:\n"
    "  behaviours: [clear_costmap, manoeuvre, spin_90, wait, back_up, manoeuvre, spin_360,\n"
    "               closest_reachable]\n"
    "  budget: 8\n"
    "  clear_radius: 3.0\n"
    "  wait_time: 5.0\n"
)

CellRect = tuple[int, int, int, int]  # c0, r0, c1, r1 (half-open), building cells
Rect = tuple[float, float, float, float]  # x_min, y_min, x_max, y_max (m, map)


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Passage:
    """A corridor, aisle or door of a generated building, as drawn.

    ``rect`` (map frame, m) is the passage's free rectangle; ``axis`` ("x" or "y") the
    direction one travels along it (through a door: across its wall); ``width`` the
    free width across ``axis``, between walls (a corridor's side doors and junctions
    make it wider only where they open).
    """

    name: str
    kind: str  # corridor, aisle, cross_aisle, door
    rect: Rect
    axis: str
    width: float


@dataclass(frozen=True)
class GeneratedWorld:
    """What :func:`generate` / :func:`from_map` wrote, and the tour in it."""

    name: str
    kind: str  # office, warehouse, corridors, or "map" for from_map
    seed: int
    map_yaml: Path
    map_image: Path
    world: Path
    mission: Path
    start: Pose2D
    goals: tuple[Pose2D, ...]
    robot_start: Pose2D
    leg_lengths: tuple[float, ...]  # shortest drivable path of each leg (m)
    corridors: tuple[Passage, ...] = ()
    doors: tuple[Passage, ...] = ()
    obstacles: tuple[str, ...] = ()
    people: tuple[str, ...] = ()
    attempts: int = 1
    description: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def paths(self) -> tuple[Path, ...]:
        """Every file written: map image, map YAML, world, mission."""
        return (self.map_image, self.map_yaml, self.world, self.mission)

    @property
    def tour(self) -> tuple[Pose2D, ...]:
        """The poses in visiting order: start, the goals, and the start again."""
        return (self.start, *self.goals, self.start)

    def describe(self) -> str:
        """One line: what the world is and how long its tour is."""
        legs = "+".join(f"{v:.0f}" for v in self.leg_lengths)
        return (
            f"{self.name}: {self.kind} world (seed {self.seed}), {len(self.goals)} goals, "
            f"tour {sum(self.leg_lengths):.0f} m ({legs}), {len(self.people)} people, "
            f"{len(self.obstacles)} unmapped obstacles -> {self.mission}"
        )


# --------------------------------------------------------------------------- helpers


def reference_footprint() -> NDArray[np.float64]:
    """The reference robot's footprint (base_link frame), from its shipped profile."""
    from navexec import missions
    from navexec.nav_stack.config import load_profile

    return np.asarray(load_profile(missions.path("robots", "reference.yaml")).footprint, float)


def _footprint(footprint: ArrayLike | None) -> NDArray[np.float64]:
    if footprint is None:
        return reference_footprint()
    from navexec.nav_stack.footprint import as_polygon

    return np.array(as_polygon(footprint), dtype=float)


def _cells(m: float) -> int:
    return round(m / RESOLUTION)


def _draw(rng: np.random.Generator, lo: float, hi: float) -> int:
    """A length drawn uniformly from the grid values of [lo, hi] (in cells)."""
    return int(rng.integers(_cells(lo), _cells(hi) + 1))


def _corridor_width(rng: np.random.Generator) -> int:
    return _draw(rng, *CORRIDOR_WIDTH)


def _door_width(rng: np.random.Generator) -> int:
    return _draw(rng, *DOOR_WIDTH)


def _num(v: float, digits: int = 3) -> str:
    """Short, exact-enough text of a number for the YAML files (no -0.0)."""
    return repr(round(float(v), digits) + 0.0)


def _pose_text(p: Pose2D) -> str:
    return f"[{_num(p.x)}, {_num(p.y)}, {_num(p.theta, 4)}]"


def _goal_text(p: Pose2D) -> str:
    return QrGoal(round(p.x, 3) + 0.0, round(p.y, 3) + 0.0, round(p.theta, 4) + 0.0,
                  "map").to_text()


def _initial_text(p: Pose2D) -> str:
    return QrInitialPose(round(p.x, 3) + 0.0, round(p.y, 3) + 0.0,
                         round(p.theta, 4) + 0.0).to_text()


# --------------------------------------------------------------------------- layouts


@dataclass
class _Layout:
    """A building in cells (origin at the building's lower-left corner)."""

    kind: str
    width: int
    height: int
    floors: list[CellRect] = field(default_factory=list)
    solids: list[CellRect] = field(default_factory=list)
    passages: list[tuple[str, str, CellRect, str, int]] = field(default_factory=list)
    lanes: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)
    summary: str = ""

    def passage(self, name: str, kind: str, rect: CellRect, axis: str, width: int) -> None:
        """Record a corridor, aisle or door (its free rectangle, travel axis, width)."""
        self.passages.append((name, kind, rect, axis, width))

    def lane(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """A lane for people between two points given in cells (centre lines)."""
        self.lanes.append(((x0 * RESOLUTION, y0 * RESOLUTION), (x1 * RESOLUTION, y1 * RESOLUTION)))

    def transposed(self) -> _Layout:
        """The same building mirrored about the diagonal (x <-> y)."""

        def t(r: CellRect) -> CellRect:
            return (r[1], r[0], r[3], r[2])

        flip = {"x": "y", "y": "x"}
        return _Layout(
            kind=self.kind, width=self.height, height=self.width,
            floors=[t(r) for r in self.floors], solids=[t(r) for r in self.solids],
            passages=[(n, k, t(r), flip[a], w) for n, k, r, a, w in self.passages],
            lanes=[((a[1], a[0]), (b[1], b[0])) for a, b in self.lanes],
            summary=self.summary,
        )


def _split(rng: np.random.Generator, a0: int, a1: int, lo: float, hi: float,
           min_last: float) -> list[tuple[int, int]]:
    """Cut [a0, a1) into pieces lo..hi m long separated by walls; the last one takes
    what is left (at least ``min_last``)."""
    out: list[tuple[int, int]] = []
    a = a0
    while True:
        w = _draw(rng, lo, hi)
        if a1 - (a + w + WALL_CELLS) < _cells(min_last):
            out.append((a, a1))
            return out
        out.append((a, a + w))
        a += w + WALL_CELLS


def _office(rng: np.random.Generator) -> _Layout:
    """Rooms off one or two corridors that open into a lobby (see the module docstring)."""
    T = WALL_CELLS
    n_corr = int(rng.integers(1, 3))
    length = _draw(rng, 14.0, 22.0)
    lobby_w = _draw(rng, 4.5, 7.0)
    west = n_corr == 2 and bool(rng.random() < 0.7)
    west_w = _corridor_width(rng) if west else 0
    x_rooms0 = west_w + T if west else 0
    x_rooms1 = x_rooms0 + length
    lobby_x0 = x_rooms1 + T
    lay = _Layout("office", lobby_x0 + lobby_w, 0)
    y = 0
    corridors: list[CellRect] = []
    room_rows: list[tuple[int, int, int, int]] = []  # y0, y1, door side (+1 up), corridor
    for ci in range(n_corr):
        if ci:
            y += T
        depth = _draw(rng, 3.2, 5.0)
        room_rows.append((y, y + depth, +1, ci))
        y += depth + T
        w = _corridor_width(rng)
        corridors.append(((0 if west else x_rooms0), y, lobby_x0, y + w))
        y += w + T
        depth = _draw(rng, 3.2, 5.0)
        room_rows.append((y, y + depth, -1, ci))
        y += depth
    lay.height = y
    lay.floors.append((lobby_x0, 0, lobby_x0 + lobby_w, y))
    for ci, c in enumerate(corridors):
        lay.floors.append(c)
        w = c[3] - c[1]
        lay.passage(f"corridor{ci + 1}", "corridor", (x_rooms0, c[1], x_rooms1, c[3]), "x", w)
        mid = (c[1] + c[3]) // 2
        lay.lane(x_rooms0 + 10, mid, lobby_x0 - 10, mid)
    if west:
        c1, c2 = corridors
        lay.floors.append((0, c1[1], west_w, c2[3]))
        lay.passage("corridor_west", "corridor", (0, c1[3] + T, west_w, c2[1] - T), "y", west_w)
        lay.lane(west_w // 2, c1[3], west_w // 2, c2[1])
    lay.lane(lobby_x0 + lobby_w // 2, 10, lobby_x0 + lobby_w // 2, y - 10)
    n_rooms, doors = 0, []
    inset = _cells(0.3)
    for y0, y1, side, _corridor in room_rows:
        for a, b in _split(rng, x_rooms0, x_rooms1, 3.0, 5.5, 2.5):
            n_rooms += 1
            lay.floors.append((a, y0, b, y1))
            dw = min(_door_width(rng), b - a - 2 * inset)
            d0 = int(rng.integers(a + inset, b - inset - dw + 1))
            door = (d0, y1, d0 + dw, y1 + T) if side > 0 else (d0, y0 - T, d0 + dw, y0)
            lay.floors.append(door)
            lay.passage(f"door{n_rooms}", "door", door, "y", dw)
            doors.append(dw)
            room_w = (b - a) * RESOLUTION
            if rng.random() < 0.6 and room_w >= 2.6:  # a desk against the far wall
                dd = _draw(rng, 0.6, 0.8)
                dl = _draw(rng, 1.2, min(2.4, room_w - 1.2))
                x0 = int(rng.integers(a, b - dl + 1))
                lay.solids.append((x0, y0, x0 + dl, y0 + dd) if side > 0
                                  else (x0, y1 - dd, x0 + dl, y1))
            if rng.random() < 0.3:  # a cupboard against a side wall, in the far half
                cd, cl = _cells(0.5), _draw(rng, 1.0, 1.4)
                cx = a if rng.random() < 0.5 else b - cd
                cy = y0 + _cells(0.9) if side > 0 else y1 - _cells(0.9) - cl
                if (y1 - y0) >= 2 * cl:
                    lay.solids.append((cx, cy, cx + cd, cy + cl))
    if rng.random() < 0.6:  # a reception desk against the lobby's east wall
        dl = _draw(rng, 1.6, 2.4)
        y0 = int(rng.integers(0, max(1, lay.height - dl)))
        lay.solids.append((lay.width - _cells(0.8), y0, lay.width, y0 + dl))
    widths = ", ".join(f"{(c[3] - c[1]) * RESOLUTION:.2f}" for c in corridors)
    lay.summary = (
        f"office: {n_corr} corridor(s) {widths} m wide"
        f"{' joined by a west corridor' if west else ''}"
        f", {n_rooms} rooms with doors {min(doors) * RESOLUTION:.2f}-"
        f"{max(doors) * RESOLUTION:.2f} m, a {lobby_w * RESOLUTION:.2f} m lobby"
    )
    return lay


def _warehouse(rng: np.random.Generator) -> _Layout:
    """An open hall with rows of racks and aisles (see the module docstring)."""
    staging = _draw(rng, 3.5, 5.5)
    west_w, east_w, north_w = (_corridor_width(rng) for _ in range(3))
    rack_len = _draw(rng, 14.0, 24.0)
    middle = bool(rng.random() < 0.6)
    middle_w = _corridor_width(rng) if middle else 0
    n_rows = int(rng.integers(3, 6))
    depths = [(_draw(rng, 1.8, 2.4) if rng.random() < 0.5 else _draw(rng, 0.9, 1.3))
              for _ in range(n_rows)]
    aisles = [_corridor_width(rng) for _ in range(n_rows - 1)]
    rx0 = west_w
    rx1 = rx0 + rack_len + middle_w
    width = rx1 + east_w
    blocks = [(rx0, rx1)]
    if middle:
        cut = rx0 + int(rng.integers(rack_len // 3, 2 * rack_len // 3 + 1))
        blocks = [(rx0, cut), (cut + middle_w, rx1)]
    lay = _Layout("warehouse", width, 0)
    y = staging
    rows: list[tuple[int, int]] = []
    for i, d in enumerate(depths):
        rows.append((y, y + d))
        y += d
        if i < len(aisles):
            y += aisles[i]
    top = y
    lay.height = top + north_w
    lay.floors.append((0, 0, width, lay.height))
    for r0, r1 in rows:
        for b0, b1 in blocks:
            lay.solids.append((b0, r0, b1, r1))
    for i, w in enumerate(aisles):
        for j, (b0, b1) in enumerate(blocks):
            lay.passage(f"aisle{i + 1}{'ab'[j] if middle else ''}", "aisle",
                         (b0, rows[i][1], b1, rows[i + 1][0]), "x", w)
        mid = rows[i][1] + w // 2
        lay.lane(rx0 + 10, mid, rx1 - 10, mid)
    y_lo, y_hi = rows[0][0], rows[-1][1]
    lay.passage("cross_west", "cross_aisle", (0, y_lo, rx0, y_hi), "y", west_w)
    lay.passage("cross_east", "cross_aisle", (rx1, y_lo, width, y_hi), "y", east_w)
    lay.passage("cross_north", "cross_aisle", (rx0, top, rx1, lay.height), "x", north_w)
    lay.lane(west_w // 2, y_lo, west_w // 2, lay.height - 10)
    lay.lane(width - east_w // 2, y_lo, width - east_w // 2, lay.height - 10)
    lay.lane(rx0, top + north_w // 2, rx1, top + north_w // 2)
    if middle:
        (_, c0), (c1, _) = blocks
        lay.passage("cross_middle", "cross_aisle", (c0, y_lo, c1, y_hi), "y", middle_w)
        lay.lane((c0 + c1) // 2, y_lo, (c0 + c1) // 2, y_hi)
    # pallets against the south wall of the staging area, the lane along its middle
    pal_d = _cells(1.0)
    x = _cells(1.0) + int(rng.integers(0, _cells(3.0)))
    while x + _cells(1.2) < width - _cells(1.0):
        if rng.random() < 0.5:
            lay.solids.append((x, 0, x + _cells(1.2), pal_d))
        x += _cells(1.2) + _draw(rng, 1.5, 4.0)
    lay.lane(10, (pal_d + staging) // 2, width - 10, (pal_d + staging) // 2)
    lay.summary = (
        f"warehouse: {n_rows} rack rows, aisles "
        + ", ".join(f"{w * RESOLUTION:.2f}" for w in aisles)
        + f" m, cross aisles {west_w * RESOLUTION:.2f} / {east_w * RESOLUTION:.2f} / "
        f"{north_w * RESOLUTION:.2f}"
        + (f" / {middle_w * RESOLUTION:.2f}" if middle else "")
        + f" m, a {staging * RESOLUTION:.2f} m staging area"
    )
    return lay.transposed() if rng.random() < 0.5 else lay


def _corridors(rng: np.random.Generator) -> _Layout:
    """Landings on a grid joined by corridors that always form a ring (module docstring)."""
    nx, ny = int(rng.integers(3, 5)), int(rng.integers(2, 4))
    gx = [_draw(rng, 6.0, 10.0) for _ in range(nx - 1)]
    gy = [_draw(rng, 6.0, 9.0) for _ in range(ny - 1)]
    nodes = [(i, j) for j in range(ny) for i in range(nx)]
    edges = [((i, j), (i + 1, j)) for j in range(ny) for i in range(nx - 1)]
    edges += [((i, j), (i, j + 1)) for j in range(ny - 1) for i in range(nx)]
    order = rng.permutation(len(edges))
    parent = {n: n for n in nodes}

    def root(n):
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    chosen, rest = [], []
    for k in order.tolist():
        a, b = edges[k]
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[ra] = rb
            chosen.append(edges[k])
        else:
            rest.append(edges[k])
    extra = [e for e in rest if rng.random() < 0.35]
    if not extra:
        extra = [rest[int(rng.integers(len(rest)))]]
    chosen += extra
    widths = {e: _corridor_width(rng) for e in chosen}
    side = {n: _draw(rng, 2.4, 3.6) for n in nodes}
    for e, w in widths.items():
        for n in e:
            side[n] = max(side[n], w)
    half = max(side.values()) // 2 + 1
    xs = np.concatenate([[half], half + np.cumsum(gx)]).astype(int).tolist()
    ys = np.concatenate([[half], half + np.cumsum(gy)]).astype(int).tolist()
    lay = _Layout("corridors", xs[-1] + half, ys[-1] + half)
    hubs = {}
    for i, j in nodes:
        s = side[(i, j)]
        hubs[(i, j)] = (xs[i] - s // 2, ys[j] - s // 2, xs[i] - s // 2 + s, ys[j] - s // 2 + s)
        lay.floors.append(hubs[(i, j)])
    for k, e in enumerate(sorted(chosen)):
        (i0, j0), (i1, j1) = e
        w = widths[e]
        ha, hb = hubs[e[0]], hubs[e[1]]
        if j0 == j1:  # along x
            y0 = ys[j0] - w // 2
            lay.floors.append((xs[i0], y0, xs[i1], y0 + w))
            lay.passage(f"corridor{k + 1}", "corridor", (ha[2], y0, hb[0], y0 + w), "x", w)
            lay.lane(ha[2], ys[j0], hb[0], ys[j0])
        else:
            x0 = xs[i0] - w // 2
            lay.floors.append((x0, ys[j0], x0 + w, ys[j1]))
            lay.passage(f"corridor{k + 1}", "corridor", (x0, ha[3], x0 + w, hb[1]), "y", w)
            lay.lane(xs[i0], ha[3], xs[i0], hb[1])
    ws = sorted(widths.values())
    lay.summary = (
        f"corridors: {nx} x {ny} landings, {len(chosen)} corridors "
        f"({len(chosen) - len(nodes) + 1} rings) {ws[0] * RESOLUTION:.2f}-"
        f"{ws[-1] * RESOLUTION:.2f} m wide"
    )
    return lay


_LAYOUTS = {"office": _office, "warehouse": _warehouse, "corridors": _corridors}


def _layout_grid(lay: _Layout) -> OccupancyGrid:
    """The layout's map: floors free, a wall band round them, furniture occupied."""
    M, T = MARGIN_CELLS, WALL_CELLS
    free = np.zeros((lay.height + 2 * M, lay.width + 2 * M), dtype=np.uint8)
    for c0, r0, c1, r1 in lay.floors:
        free[r0 + M : r1 + M, c0 + M : c1 + M] = 1
    near = cv2.dilate(free, np.ones((2 * T + 1, 2 * T + 1), np.uint8)).astype(bool)
    data = np.full(free.shape, UNKNOWN, dtype=np.int8)
    data[near] = OCCUPIED
    data[free.astype(bool)] = FREE
    for c0, r0, c1, r1 in lay.solids:
        data[r0 + M : r1 + M, c0 + M : c1 + M] = OCCUPIED
    return OccupancyGrid(data=data, resolution=RESOLUTION,
                         origin=(-M * RESOLUTION, -M * RESOLUTION, 0.0))


def _passages(lay: _Layout) -> tuple[list[Passage], list[Passage]]:
    corridors, doors = [], []
    for name, kind, (c0, r0, c1, r1), axis, w in lay.passages:
        rect = tuple(round(v * RESOLUTION, 3) for v in (c0, r0, c1, r1))
        p = Passage(name, kind, rect, axis, round(w * RESOLUTION, 3))  # type: ignore[arg-type]
        (doors if kind == "door" else corridors).append(p)
    return corridors, doors


# --------------------------------------------------------------------------- analysis


@dataclass
class _Frame:
    """The analysis grid: a (pooled) copy of the map's geometry and its blocked cells."""

    grid: OccupancyGrid  # data: 100 where blocked (geometry for cell <-> world)
    blocked: NDArray[np.bool_]
    factor: int

    @property
    def res(self) -> float:
        return self.grid.resolution

    def centres(self, rows: NDArray, cols: NDArray) -> NDArray[np.float64]:
        return self.grid.cell_to_world(np.stack([cols, rows], axis=-1))

    def cell(self, xy: ArrayLike) -> tuple[NDArray, NDArray]:
        c = self.grid.world_to_cell(np.asarray(xy, dtype=float))
        return c[..., 1], c[..., 0]

    def sample(self, field_: NDArray, xy: ArrayLike, outside: Any) -> NDArray:
        """Values of a per-cell array at map points (``outside`` off the grid)."""
        rows, cols = self.cell(xy)
        h, w = field_.shape
        ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.full(rows.shape, outside, dtype=field_.dtype)
        out[ok] = field_[rows[ok], cols[ok]]
        return out


def _frame(grid: OccupancyGrid, blocked: NDArray[np.bool_]) -> _Frame:
    """Pool a fine map to about :data:`ANALYSIS_RESOLUTION` (a cell blocks when any of
    its cells does: conservative)."""
    f = max(1, round(ANALYSIS_RESOLUTION / grid.resolution))
    if f > 1:
        h, w = blocked.shape
        H, W = -(-h // f), -(-w // f)
        pad = np.ones((H * f, W * f), dtype=bool)
        pad[:h, :w] = blocked
        blocked = pad.reshape(H, f, W, f).any(axis=(1, 3))
    geo = OccupancyGrid(data=np.where(blocked, OCCUPIED, FREE).astype(np.int8),
                        resolution=grid.resolution * f, origin=grid.origin)
    return _Frame(geo, blocked, f)


def _room(blocked: NDArray[np.bool_], res: float) -> NDArray[np.float64]:
    """Distance (m) from each cell's centre to the nearest blocked cell's edge."""
    return ndimage.distance_transform_edt(~blocked) * res - 0.5 * res


def footprint_kernel(footprint: ArrayLike, res: float, margin: float,
                     angles: Sequence[float]) -> NDArray[np.uint8]:
    """(2r+1, 2r+1) the cells (row = y, column = x, base_link at the centre cell) that
    the footprint grown by ``margin`` can touch at any of ``angles``: a cell whose
    centre lies inside the polygon or within ``margin + res / 2`` of it. Dilating the
    blocked cells with it gives the cells where that pose (or that sweep) collides."""
    fp = np.asarray(footprint, dtype=float)
    reach = float(np.hypot(fp[:, 0], fp[:, 1]).max()) + margin + res
    r = math.ceil(reach / res)
    g = np.arange(-r, r + 1) * res
    gx, gy = np.meshgrid(g, g)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    out = np.zeros(gx.shape, dtype=bool)
    for t in angles:
        c, s = math.cos(t), math.sin(t)
        d = signed_distance_to_polygon(pts, fp @ np.array([[c, s], [-s, c]]))
        out |= (d <= margin + 0.5 * res).reshape(gx.shape)
    return out.astype(np.uint8)


#: Cell steps of the drive headings k * 45 degrees: (d_row, d_col).
DRIVE_STEPS = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))


class ConfigSpace:
    """Where the robot fits and how it can move: the global planner's motion model,
    with turns only where the robot can turn right round.

    The robot drives straight along one of :data:`N_DRIVE` headings (k · 45°, one
    cell at a time, forwards or backwards) where its footprint grown by ``margin``
    fits, and turns on the spot only at *turning spots*: cells where the footprint
    grown by ``turn_margin`` can sweep the whole circle (checked every
    :data:`SWEEP_STEP_DEG` degrees). Turns squeezed between door jambs and the far wall
    of a narrow corridor are possible for the body but not for the navigation (a
    tour through them was driven with many recoveries and a collision).

    ``free[k, row, col]``: the footprint at heading k with base_link at the cell's
    centre touches nothing (off the grid counts as blocked). ``spin[row, col]``: a
    turning spot. ``labels``: the shape of ``free``, 0 where not free, else the
    component of that pose (poses joined by drive steps and turns at turning spots).
    """

    def __init__(self, blocked: NDArray[np.bool_], res: float, footprint: ArrayLike,
                 margin: float = ROUTE_MARGIN, turn_margin: float = TURN_SWEEP_MARGIN) -> None:
        self.res = float(res)
        n = N_DRIVE
        step = 2.0 * math.pi / n
        src = blocked.astype(np.uint8)
        h, w = blocked.shape

        def fits(angles: Sequence[float], grow: float) -> NDArray[np.bool_]:
            k = footprint_kernel(footprint, res, grow, angles)
            return cv2.dilate(src, k, borderType=cv2.BORDER_CONSTANT, borderValue=1) == 0

        self.free = np.stack([fits([k * step], margin) for k in range(n)])
        sweep = np.linspace(0.0, step, math.ceil(math.degrees(step) / SWEEP_STEP_DEG) + 1)
        grow = max(margin, turn_margin)
        self.spin = np.logical_and.reduce([fits((k * step + sweep).tolist(), grow)
                                           for k in range(n)])
        idx = np.full(self.free.shape, -1, dtype=np.int64)
        count = int(self.free.sum())
        idx[self.free] = np.arange(count)
        src_e, dst_e = [], []
        for k, (dr, dc) in enumerate(DRIVE_STEPS[:n]):
            r_lo, r_hi = max(0, -dr), h - max(0, dr)
            c_lo, c_hi = max(0, -dc), w - max(0, dc)
            a = idx[k, r_lo:r_hi, c_lo:c_hi]
            b = idx[k, r_lo + dr : r_hi + dr, c_lo + dc : c_hi + dc]
            ok = (a >= 0) & (b >= 0)
            src_e.append(a[ok])
            dst_e.append(b[ok])
        for k in range(n):
            a, b = idx[k], idx[(k + 1) % n]
            ok = self.spin & (a >= 0) & (b >= 0)
            src_e.append(a[ok])
            dst_e.append(b[ok])
        i, j = np.concatenate(src_e), np.concatenate(dst_e)
        graph = coo_matrix((np.ones(len(i), dtype=np.int8), (i, j)), shape=(count, count))
        _, comp = connected_components(graph, directed=False)
        self.labels = np.zeros(self.free.shape, dtype=np.int32)
        self.labels[self.free] = comp.astype(np.int32) + 1

    @property
    def n_headings(self) -> int:
        return int(self.free.shape[0])

    def turn_free(self) -> NDArray[np.bool_]:
        """(H, W) the turning spots: cells where the robot can turn right round."""
        return self.spin

    def heading_bin(self, theta: float) -> int:
        """The nearest drive heading of ``theta`` (grid axes)."""
        return round(theta / (2.0 * math.pi / self.n_headings)) % self.n_headings

    def component(self, row: int, col: int, theta: float | None = None) -> int:
        """The component at a cell (at ``theta``; None: of the first free heading)."""
        if theta is not None:
            return int(self.labels[self.heading_bin(theta), row, col])
        ids = self.labels[:, row, col]
        return int(ids[ids > 0][0]) if (ids > 0).any() else 0


def configuration_space(world: World, footprint: ArrayLike | None = None,
                        margin: float = ROUTE_MARGIN) -> tuple[ConfigSpace, _Frame]:
    """The :class:`ConfigSpace` of a world's static cells (map + static obstacles) and
    the analysis frame it lives on (for tests and tools)."""
    frame = _frame(world.grid, world.blocked(0.0))
    return ConfigSpace(frame.blocked, frame.res, _footprint(footprint), margin), frame


def poses_connected(world: World, poses: Sequence[Pose2D],
                    footprint: ArrayLike | None = None, margin: float = ROUTE_MARGIN) -> bool:
    """True when every pose lies in one component of the world's configuration space."""
    cs, frame = configuration_space(world, footprint, margin)
    return _connected(cs, frame, poses)


def _connected(cs: ConfigSpace, frame: _Frame, poses: Sequence[Pose2D]) -> bool:
    ids = set()
    for p in poses:
        rows, cols = frame.cell([p.x, p.y])
        h, w = frame.blocked.shape
        if not (0 <= rows < h and 0 <= cols < w):
            return False
        ids.add(cs.component(int(rows), int(cols), p.theta - frame.grid.origin[2]))
    return len(ids) == 1 and 0 not in ids


def _rays(mask: NDArray[np.bool_], frame: _Frame, xy: NDArray, angles: NDArray,
          max_len: float = 25.0) -> NDArray[np.float64]:
    """(P, D) free length (m) from each point along each direction (grid axes) on ``mask``."""
    step = frame.res
    s = np.arange(1, int(max_len / step) + 1) * step
    yaw = frame.grid.origin[2]
    a = angles[None, :, None] + yaw
    px = xy[:, None, None, 0] + np.cos(a) * s[None, None, :]
    py = xy[:, None, None, 1] + np.sin(a) * s[None, None, :]
    ok = frame.sample(mask, np.stack([px, py], axis=-1), False)
    first = np.where(ok.all(axis=-1), len(s), np.argmin(ok, axis=-1))
    return first * step


def _heading(rng: np.random.Generator, mask: NDArray[np.bool_], frame: _Frame,
             xy: NDArray, n_dirs: int) -> float:
    """Along the longest free axis through ``xy``, facing its longer half."""
    ang = np.arange(n_dirs) * (2.0 * math.pi / n_dirs)
    ray = _rays(mask, frame, xy[None, :], ang)[0]
    half = n_dirs // 2
    axis = ray[:half] + ray[half:]
    best = np.flatnonzero(axis >= axis.max() - 1e-9)
    k = int(best[0]) if len(best) == 1 else int(rng.choice(best))
    if ray[k + half] > ray[k] or (ray[k + half] == ray[k] and rng.random() < 0.5):
        k += half
    return math.remainder(float(ang[k]) + frame.grid.origin[2], 2.0 * math.pi)


# --------------------------------------------------------------------------- tour


@dataclass
class _Tour:
    start: Pose2D
    goals: list[Pose2D]
    legs: list[float]
    component: int
    reach: NDArray[np.bool_]  # (H, W) analysis cells base_link can reach on the tour
    geo: _Geodesic | None = None  # the drivable distances the tour was chosen on
    #: (H, W) cells near the tour's shortest drivable paths (:func:`_route_near`), where
    #: people and obstacles go on a map without a layout; None: anywhere in ``reach``
    route: NDArray[np.bool_] | None = None


def _turn_clear(world: World, fp: NDArray, p: Pose2D, margin: float) -> bool:
    """The exact footprint fits at ``p``'s position at every 5 degrees, with margin."""
    return not any(world.collides(fp, Pose2D(p.x, p.y, p.theta + math.radians(a)), 0.0, margin)
                   for a in range(0, 360, 5))


def _choose_tour(rng: np.random.Generator, world: World, frame: _Frame, cs: ConfigSpace,
                 fp: NDArray, n_goals: int, min_leg: float, n_dirs: int,
                 tries: int = 12, seen: Callable[[NDArray], NDArray] | None = None,
                 ) -> tuple[_Tour | None, str]:
    """Start and goals in one component, where the robot can turn, consecutive ones
    ``min_leg`` .. :data:`MAX_LEG` apart (straight line / drivable path); None and why
    not. With ``seen`` (points -> share of the lidar's beams the map explains there,
    :func:`_explained`) a tour is drawn again while a pose is below
    :data:`MIN_EXPLAINED` or a point of its route (every :data:`ROUTE_SAMPLE` m) below
    :data:`MIN_EXPLAINED_ROUTE`."""
    room = _room(frame.blocked, frame.res)
    circ = float(np.hypot(fp[:, 0], fp[:, 1]).max())
    turn = cs.turn_free() & (room >= circ + TURN_MARGIN)
    if not turn.any():
        return None, (f"no place where the robot can turn on the spot (a free disc of "
                      f"{circ + TURN_MARGIN:.2f} m radius)")
    ids = cs.labels[0][turn]
    counts = np.bincount(ids)
    counts[0] = 0
    comp = int(np.argmax(counts))
    cand = turn & (cs.labels[0] == comp)
    places, _ = ndimage.label(cand, structure=np.ones((3, 3)))
    rows, cols = np.nonzero(cand)
    xy = frame.centres(rows, cols)
    place = places[rows, cols]
    rr = room[rows, cols]
    half_w = float(np.abs(fp[:, 1]).max())
    lane = room >= half_w + ROUTE_MARGIN
    geo = _Geodesic(cs, frame, comp)

    def pick(ok: NDArray[np.bool_], used: set[int]) -> int:
        pool = sorted(set(place[ok].tolist()) - used) or sorted(set(place[ok].tolist()))
        p = int(rng.choice(pool))
        sel = np.flatnonzero(ok & (place == p))
        q = np.quantile(rr[sel], 0.6)
        sel = sel[rr[sel] >= q]
        return int(rng.choice(sel))

    reason = (f"fewer than {n_goals + 1} turning places {min_leg:g} m apart and at most "
              f"{MAX_LEG:g} m of driving from one to the next")
    for _ in range(tries):
        used: set[int] = set()
        i0 = pick(np.ones(len(xy), bool), used)
        chosen, legs = [i0], []
        used.add(int(place[i0]))
        from_start = geo.from_cell(rows[i0], cols[i0], MAX_LEG)[rows, cols]
        for g in range(n_goals):
            prev = chosen[-1]
            drive = (from_start if prev == i0
                     else geo.from_cell(rows[prev], cols[prev], MAX_LEG)[rows, cols])
            ok = (np.hypot(*(xy - xy[prev]).T) >= min_leg) & np.isfinite(drive)
            for c in chosen:
                ok &= np.hypot(*(xy - xy[c]).T) >= MIN_SEPARATION
            if g == n_goals - 1:
                ok &= (np.hypot(*(xy - xy[i0]).T) >= min_leg) & np.isfinite(from_start)
            if not ok.any():
                break
            i = pick(ok, used)
            chosen.append(i)
            legs.append(float(drive[i]))
            used.add(int(place[i]))
        if len(chosen) < n_goals + 1:
            continue
        legs.append(float(from_start[chosen[-1]]))
        poses = []
        for i in chosen:
            th = _heading(rng, lane, frame, xy[i], n_dirs)
            poses.append(Pose2D(round(float(xy[i, 0]), 3) + 0.0,
                                round(float(xy[i, 1]), 3) + 0.0, round(th, 4) + 0.0))
        if not all(_turn_clear(world, fp, p, ROUTE_MARGIN) for p in poses):
            reason = "a chosen pose failed the exact footprint check"
            continue
        if seen is not None:
            pts = _route_samples(geo, frame, [rows[i] for i in chosen], [cols[i] for i in chosen])
            need = np.full(len(pts), MIN_EXPLAINED_ROUTE)
            need[: len(chosen)] = MIN_EXPLAINED  # the poses come first
            short = seen(pts) - need
            if short.min() < 0.0:
                k = int(np.argmin(short))
                reason = (f"the lidar would see too little of the map at ({pts[k, 0]:.2f}, "
                          f"{pts[k, 1]:.2f}) on the tour: {short[k] + need[k]:.0%} of its "
                          f"beams end on mapped walls < {need[k]:.0%} (glass, windows or "
                          "unknown cells around)")
                continue
        return _Tour(poses[0], poses[1:], legs, comp, geo.reach, geo), ""
    return None, reason


class _Geodesic:
    """Shortest drivable distances (m) on the cells of one component: 8-connected moves
    between cells where the robot fits at some heading of that component."""

    def __init__(self, cs: ConfigSpace, frame: _Frame, comp: int) -> None:
        mask = (cs.labels == comp).any(axis=0)
        self.reach = mask
        h, w = mask.shape
        idx = np.arange(h * w).reshape(h, w)
        src, dst, wt = [], [], []
        for dr, dc, length in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2)),
                               (1, -1, math.sqrt(2))):
            c_lo, c_hi = max(0, -dc), w - max(0, dc)
            a = mask[0 : h - dr, c_lo:c_hi] & mask[dr:h, c_lo + dc : c_hi + dc]
            src.append(idx[0 : h - dr, c_lo:c_hi][a])
            dst.append(idx[dr:h, c_lo + dc : c_hi + dc][a])
            wt.append(np.full(int(a.sum()), length * frame.res))
        self.shape = (h, w)
        self.graph = coo_matrix(
            (np.concatenate(wt), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w)
        ).tocsr()

    def from_cell(self, row: int, col: int, limit: float = np.inf) -> NDArray[np.float64]:
        """(H, W) distance from the cell to every cell (inf beyond ``limit``/unreachable)."""
        d = dijkstra(self.graph, directed=False, indices=int(row) * self.shape[1] + int(col),
                     limit=limit)
        return d.reshape(self.shape)

    def path(self, a: tuple[int, int], b: tuple[int, int],
             limit: float = np.inf) -> NDArray[np.int64]:
        """(K, 2) the cells ``[row, col]`` of a shortest drivable path from cell ``a`` to
        cell ``b`` (both ends included; empty when ``b`` is not within ``limit``)."""
        w = self.shape[1]
        src, dst = int(a[0]) * w + int(a[1]), int(b[0]) * w + int(b[1])
        d, pred = dijkstra(self.graph, directed=False, indices=src, limit=limit,
                           return_predecessors=True)
        if not np.isfinite(d[dst]):
            return np.zeros((0, 2), dtype=np.int64)
        out = [dst]
        while out[-1] != src:
            out.append(int(pred[out[-1]]))
        idx = np.array(out[::-1], dtype=np.int64)
        return np.stack([idx // w, idx % w], axis=-1)


#: How far (m) from the tour's shortest drivable paths people and obstacles go on a map
#: without a layout (:func:`from_map`): in the corridors and halls the robot drives.
ROUTE_NEAR = 1.0
#: The reference lidar's range (m, ``lidar.range_max``) and how near a mapped wall (m)
#: a beam's end must be to count as explained by the map: AMCL's test of confidence,
#: ``explained_sigmas`` (3) x ``laser_sigma_hit`` (0.045 m), in nav_stack.localisation.
LIDAR_RANGE = 12.0
EXPLAINED_WITHIN = 0.135
#: The least share of beams the map must explain at a tour's poses (where the robot
#: stands, localises and waits for codes) and along its route (:func:`from_map`). The
#: localiser stops the robot below 0.5; people and unmapped obstacles take beams too.
#: On a real map the spaces behind glass walls and windows, and between the rays seen
#: through them, are unknown: solid for the simulator, no wall in AMCL's map. A
#: freiburg-101 tour that started beside its windows (22 % explained) never left the start.
MIN_EXPLAINED = 0.7
MIN_EXPLAINED_ROUTE = 0.6
ROUTE_SAMPLE = 1.0  # m between the route's points checked for MIN_EXPLAINED
N_SEEN_RAYS = 72


def _route_samples(geo: _Geodesic, frame: _Frame, rows: Sequence[int],
                   cols: Sequence[int]) -> NDArray[np.float64]:
    """(P, 2) map points of a tour (cells ``rows``/``cols``, the start first) and of its
    shortest drivable paths round back to the start, every :data:`ROUTE_SAMPLE` m."""
    cells = list(zip(rows, cols, strict=True))
    step = max(1, round(ROUTE_SAMPLE / frame.res))
    pts = [np.asarray(cells, dtype=np.int64)]
    for a, b in itertools.pairwise([*cells, cells[0]]):
        path = geo.path(a, b, 1.5 * MAX_LEG)
        pts.append(path[::step])
    rc = np.concatenate(pts)
    return frame.centres(rc[:, 0], rc[:, 1])


def _explained(frame: _Frame, near: NDArray[np.float64], xy: NDArray[np.float64],
               max_range: float = LIDAR_RANGE) -> NDArray[np.float64]:
    """(P,) share of a lidar's beams at each point that end within
    :data:`EXPLAINED_WITHIN` of an occupied cell (``near``: distance to the nearest
    one, m), cast as the simulator casts them (every blocked cell stops a beam, unknown
    ones too); beams that reach ``max_range`` are not counted, as the localiser drops
    them."""
    ang = np.arange(N_SEEN_RAYS) * (2.0 * math.pi / N_SEEN_RAYS)
    length = _rays(~frame.blocked, frame, xy, ang, max_range)
    used = length < max_range - 1e-9
    yaw = frame.grid.origin[2]
    d = (length + 0.5 * frame.res)[..., None] * np.stack(
        [np.cos(ang + yaw), np.sin(ang + yaw)], axis=-1)[None]
    ends = xy[:, None, :] + d
    hit = frame.sample(near, ends, np.inf) <= EXPLAINED_WITHIN
    n = used.sum(axis=1)
    return np.where(n > 0, (hit & used).sum(axis=1) / np.maximum(n, 1), 0.0)


def _route_near(tour: _Tour, frame: _Frame, near: float = ROUTE_NEAR) -> NDArray[np.bool_]:
    """(H, W) the reachable cells within ``near`` of the tour's shortest drivable paths.

    On a building the size of a real one (a map built from a lidar log: 50-100 m
    across, many corridors) the tour drives a small part of it; people and obstacles
    anywhere the robot *could* drive were mostly in corridors it never entered.
    """
    assert tour.geo is not None
    poses = [tour.start, *tour.goals, tour.start]
    on = np.zeros(frame.blocked.shape, dtype=bool)
    for a, b in itertools.pairwise(poses):
        ra, ca = frame.cell([a.x, a.y])
        rb, cb = frame.cell([b.x, b.y])
        cells = tour.geo.path((int(ra), int(ca)), (int(rb), int(cb)), 1.5 * MAX_LEG)
        on[cells[:, 0], cells[:, 1]] = True
    if not on.any():
        return tour.reach
    return (ndimage.distance_transform_edt(~on) * frame.res <= near) & tour.reach


# --------------------------------------------------------------------------- extras


def _place_obstacles(rng: np.random.Generator, world: World, frame: _Frame, fp: NDArray,
                     tour: _Tour, door_mask: NDArray[np.bool_] | None,
                     count: int) -> list[tuple[str, NDArray[np.float64], Rect | None]]:
    """Boxes and carts near walls in wide places, clear of the codes and the doors, that
    keep the tour connected (the last one placed goes until it is)."""
    res = frame.res
    room = _room(frame.blocked, res)
    wide = ndimage.maximum_filter(room, size=2 * round(1.5 / res) + 1) >= 1.2
    h, w = room.shape
    rows, cols = np.mgrid[0:h, 0:w]
    xy = frame.centres(rows, cols)
    # where the robot goes (it would never meet one anywhere else), but not on its codes
    drive = tour.reach if tour.route is None else tour.route
    far = ndimage.distance_transform_edt(~drive) * res <= 1.0
    for p in (tour.start, *tour.goals):
        far &= np.hypot(xy[..., 0] - p.x, xy[..., 1] - p.y) >= OBSTACLE_CODE_CLEARANCE
    if door_mask is not None and door_mask.any():
        far &= ndimage.distance_transform_edt(~door_mask) * res >= 1.0
    yaw = frame.grid.origin[2]
    placed: list[tuple[str, NDArray[np.float64], Rect | None]] = []
    n_box = n_cart = 0
    for _ in range(count):
        cart = bool(rng.random() < 0.4)
        if cart:
            a, b = round(rng.uniform(0.55, 0.7), 2), round(rng.uniform(0.9, 1.2), 2)
            rot = yaw + (0.0 if rng.random() < 0.5 else math.pi / 2)
        else:
            a = b = round(rng.uniform(0.35, 0.7), 2)
            rot = float(rng.uniform(0.0, math.pi / 2))
        half = 0.5 * math.hypot(a, b)
        ok = wide & far & (room >= half + 0.05) & (room <= half + 0.45)
        for _name, poly, _r in placed:
            c = poly.mean(axis=0)
            ok &= np.hypot(xy[..., 0] - c[0], xy[..., 1] - c[1]) >= 1.5 + half
        cand = np.flatnonzero(ok.ravel())
        if not len(cand):
            continue
        k = int(rng.choice(cand))
        cx, cy = (round(float(v), 2) for v in xy.reshape(-1, 2)[k])
        local = np.array([[-a, -b], [a, -b], [a, b], [-a, b]]) * 0.5
        c, s = math.cos(rot), math.sin(rot)
        poly = np.round(local @ np.array([[c, s], [-s, c]]) + [cx, cy], 3) + 0.0
        rect = None
        if cart and abs(math.remainder(rot, math.pi / 2)) < 1e-9:
            rect = (float(poly[:, 0].min()), float(poly[:, 1].min()),
                    float(poly[:, 0].max()), float(poly[:, 1].max()))
        if cart:
            n_cart += 1
            placed.append((f"cart{n_cart}", poly, rect))
        else:
            n_box += 1
            placed.append((f"box{n_box}", poly, rect))
    poses = [tour.start, *tour.goals]
    while placed:
        trial = world.with_changes(obstacles=[p for _, p, _ in placed])
        if not any(trial.collides(fp, p, 0.0, ROUTE_MARGIN) for p in poses):
            tf = _frame(trial.grid, trial.blocked(0.0))
            if _connected(ConfigSpace(tf.blocked, tf.res, fp), tf, poses):
                break
        placed.pop()
    return placed


def _map_lanes(rng: np.random.Generator, frame: _Frame, room: NDArray, n: int = 60,
               seeds: NDArray[np.bool_] | None = None,
               ) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Lanes on a map without a layout: through random wide cells, along the longest
    free axis there (8 directions).

    With ``seeds`` (the cells near the tour's route) half the lanes go through wide
    cells of it and half through narrower ones: the wide places on a route are mostly
    the turning places where its codes lie, which people keep away from, so with wide
    cells only a tour through corridors got no people at all.
    """
    wide = room >= WIDE_LANE_ROOM
    narrow = room >= NARROW_LANE_ROOM
    if seeds is not None:
        half = (n + 1) // 2
        return [*_lanes_through(rng, frame, seeds & wide, wide, half),
                *_lanes_through(rng, frame, seeds & narrow & ~wide, narrow, n - half)]
    ok = wide if wide.any() else narrow
    return _lanes_through(rng, frame, ok, ok, n)


def _lanes_through(rng: np.random.Generator, frame: _Frame, where: NDArray[np.bool_],
                   free: NDArray[np.bool_], n: int,
                   ) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Up to ``n`` lanes through random cells of ``where``, each the longest run of
    ``free`` cells through its cell along one of 8 directions."""
    rows, cols = np.nonzero(where)
    if not len(rows) or n <= 0:
        return []
    pick = rng.choice(len(rows), size=min(n, len(rows)), replace=False)
    xy = frame.centres(rows[pick], cols[pick])
    ang = np.arange(8) * (math.pi / 4)
    ray = _rays(free, frame, xy, ang)
    axis = ray[:, :4] + ray[:, 4:]
    k = np.argmax(axis, axis=1)
    yaw = frame.grid.origin[2]
    lanes = []
    for i in range(len(xy)):
        a = ang[k[i]] + yaw
        d = np.array([math.cos(a), math.sin(a)])
        p0 = xy[i] - d * ray[i, k[i] + 4]
        p1 = xy[i] + d * ray[i, k[i]]
        lanes.append(((float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))))
    return lanes


def _place_people(rng: np.random.Generator, frame: _Frame, room: NDArray, lanes: list,
                  poses: Sequence[Pose2D], door_mask: NDArray[np.bool_] | None,
                  count: int, reach: NDArray[np.bool_]) -> list[dict[str, Any]]:
    """Pingpong walks along lanes where the robot drives, clear of the codes and the
    doors (module docstring)."""
    res = frame.res
    near_reach = ndimage.distance_transform_edt(~reach) * res <= 0.5
    near_door = None
    if door_mask is not None and door_mask.any():
        near_door = ndimage.distance_transform_edt(~door_mask) * res < PEOPLE_DOOR_CLEARANCE
    code_xy = np.array([[p.x, p.y] for p in poses])
    runs: dict[float, list[tuple[int, NDArray, NDArray]]] = {}
    for need in (WIDE_LANE_ROOM, NARROW_LANE_ROOM):
        found = []
        for li, (a, b) in enumerate(lanes):
            a, b = np.asarray(a, float), np.asarray(b, float)
            length = float(np.hypot(*(b - a)))
            if length < PERSON_WALK[0]:
                continue
            t = np.linspace(0.0, 1.0, int(length / 0.1) + 1)
            pts = a + t[:, None] * (b - a)
            ok = frame.sample(room, pts, -1.0) >= max(need, PERSON_RADIUS + 0.15)
            ok &= frame.sample(near_reach, pts, False)
            d = np.hypot(pts[:, None, 0] - code_xy[None, :, 0],
                         pts[:, None, 1] - code_xy[None, :, 1])
            ok &= d.min(axis=1) >= PEOPLE_CODE_CLEARANCE
            if near_door is not None:
                ok &= ~frame.sample(near_door, pts, True)
            # maximal runs of ok samples
            edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
            for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
                if float(np.hypot(*(pts[e - 1] - pts[s]))) >= PERSON_WALK[0]:
                    found.append((li, pts[s], pts[e - 1]))
        runs[need] = found
    people: list[dict[str, Any]] = []
    used: set[int] = set()
    walked: list[NDArray] = []
    for need in (WIDE_LANE_ROOM, NARROW_LANE_ROOM):
        pool = list(runs[need])
        while len(people) < count and pool:
            fresh = [r for r in pool if r[0] not in used] or pool
            run = fresh[int(rng.integers(len(fresh)))]
            li, p0, p1 = run
            length = float(np.hypot(*(p1 - p0)))
            walk = float(rng.uniform(PERSON_WALK[0], min(PERSON_WALK[1], length)))
            s0 = float(rng.uniform(0.0, length - walk))
            u = (p1 - p0) / length
            a, b = p0 + u * s0, p0 + u * (s0 + walk)
            if rng.random() < 0.5:
                a, b = b, a
            pool = [r for r in pool if r is not run]
            mid = 0.5 * (a + b)
            if any(np.hypot(*(mid - m)) < 2.0 for m in walked):
                continue
            used.add(li)
            walked.append(mid)
            people.append({
                "name": PEOPLE_NAMES[len(people) % len(PEOPLE_NAMES)],
                "radius": PERSON_RADIUS,
                "speed": round(float(rng.uniform(*PERSON_SPEED)), 2),
                "start_delay": round(float(rng.uniform(*PERSON_DELAY)), 1),
                "path": [[round(float(a[0]), 2), round(float(a[1]), 2)],
                         [round(float(b[0]), 2), round(float(b[1]), 2)]],
            })
    return people


# --------------------------------------------------------------------------- writing


def _world_text(name: str, header: list[str], description: str, seed: int, map_name: str,
                robot_start: Pose2D, tour: _Tour, obstacles: list, people: list) -> str:
    poses = [tour.start, *tour.goals]
    out = [f"# {line}".rstrip() for line in header]
    out += [
        f"name: {name}",
        f"description: {json.dumps(description)}",
        f"seed: {seed}",
        f"map: {map_name}",
        "",
        "# True pose of base_link at the start: the start code 7-9 cm beside the camera's",
        "# axis (whole in view), clear of the code a person holds under the camera.",
        f"robot_start: {_pose_text(robot_start)}",
        "",
        "points:",
        f"  start: {_pose_text(tour.start)}",
    ]
    out += [f'  "{i + 1}": {_pose_text(p)}' for i, p in enumerate(tour.goals)]
    out += ["", "# Codes lie where the robot stops, facing the way it arrives; each holds the",
            "# next goal, the last one the start.", "codes:"]
    texts = [_initial_text(tour.start)] + [_goal_text(p) for p in [*tour.goals[1:], tour.start]]
    for text, p in zip(texts, poses, strict=True):
        out += [f"  - text: {json.dumps(text)}", f"    pose: {_pose_text(p)}",
                f"    size: {CODE_SIZE}"]
    out += ["", "# Shown to the camera by a person while the robot stands on the start.",
            "shown_codes:", f"  - {json.dumps(_goal_text(tour.goals[0]))}", ""]
    out += ["# Things the map does not know about (near walls, off the codes)."]
    if obstacles:
        out.append("obstacles:")
        for oname, poly, rect in obstacles:
            out.append(f"  - name: {oname}")
            if rect is not None:
                out.append("    rect: [" + ", ".join(_num(v) for v in rect) + "]")
            else:
                pts = ", ".join(f"[{_num(x)}, {_num(y)}]" for x, y in poly)
                out.append(f"    polygon: [{pts}]")
    else:
        out.append("obstacles: []")
    out += ["", "# People pacing along corridors, aisles and halls."]
    if people:
        out.append("people:")
        for p in people:
            (x0, y0), (x1, y1) = p["path"]
            out += [
                f"  - name: {p['name']}",
                f"    radius: {p['radius']}",
                f"    speed: {p['speed']}",
                "    mode: pingpong",
                f"    start_delay: {p['start_delay']}",
                f"    path: [[{_num(x0)}, {_num(y0)}], [{_num(x1)}, {_num(y1)}]]",
            ]
    else:
        out.append("people: []")
    return "\n".join(out) + "\n"


def _mission_text(name: str, world_file: str, header: list[str], tour: _Tour) -> str:
    """A QR tour like missions/reference.yaml, with timeouts for this tour's legs."""
    budgets = [120.0 + leg / 0.08 for leg in tour.legs]  # 8 cm/s on the shortest path
    leg_timeout = max(300, math.ceil(max(budgets) / 10.0) * 10)
    max_time = math.ceil((120.0 + sum(budgets)) / 100.0) * 100
    stops = "-".join(["start", *(str(i + 1) for i in range(len(tour.goals))), "start"])
    lines = [f"# {line}".rstrip() for line in header] + [
        f"mission: {name}-qr-tour",
        "description: " + json.dumps("localise from the floor code at the start, then follow "
                                     f"goal codes {stops}"),
        f"world: {world_file}",
        "seed: 0",
        f"max_time: {max_time}",
        "",
        "steps:",
        "  - localise_qr: {timeout: 60, search: turn}",
        "  - qr_tour:",
        "      first_goal: shown        # a person shows the camera the first goal",
        "      until: return_to_start   # the tour ends back at the code it started from",
        "      fetch_timeout: 40",
        f"      leg_timeout: {leg_timeout}",
        "",
    ]
    return "\n".join(lines) + "\n" + RECOVERY_BLOCK


def _write(path: Path, data: str | bytes) -> None:
    """:func:`~nav_stack.outputs.write_atomic`, an OSError as an InputError (exit 2)."""
    try:
        write_atomic(path, data)
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None


def _prepare_dir(out_dir: Path) -> Path:
    out = Path(out_dir)
    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"output folder {out}: is a file, not a folder")
        out.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:  # no permission, a NUL byte, a name too long
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"output folder {str(out)!r}: cannot create it: {why}") from None
    return out


def output_paths(out_dir: Path, name: str, image_suffix: str = ".pgm") -> tuple[Path, ...]:
    """The files a world called ``name`` is written to: map image, map YAML, world,
    mission (:attr:`GeneratedWorld.paths` order)."""
    out = Path(out_dir)
    return (out / f"{name}_map{image_suffix}", out / f"{name}_map.yaml", out / f"{name}.yaml",
            out / f"{name}_mission.yaml")


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


def check_name(name: str) -> str:
    """``name`` if it can name the files (letters, digits, ``_ . -``), else InputError."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"world name {name!r}: use 1-100 letters, digits, '_', '.' or '-' "
                         "(starting with a letter or digit)")
    return name


def _seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**32:
        raise InputError(f"seed: must be an integer in [0, 2**32 - 1], got {seed!r}")
    return int(seed)


def _robot_start(rng: np.random.Generator, world: World, fp: NDArray, p: Pose2D) -> Pose2D:
    """The robot's true start: the start code 7-9 cm beside the camera's axis.

    A person shows the first goal by holding a code centred under the camera; a floor
    code under it that overlaps it spoils both (neither is read: a few cm off, as in
    the lab world, the held code was read in no frame of eight), so the floor code
    lies to one side of the axis, still whole in the camera's free window.
    """
    side = 1.0 if rng.random() < 0.5 else -1.0
    lateral = float(rng.uniform(*START_CODE_OFFSET))
    along = float(rng.uniform(-0.01, 0.01))
    turn = float(rng.uniform(-0.05, 0.05))
    for s in (side, -side):
        th = p.theta + turn
        c, si = math.cos(th), math.sin(th)
        dx, dy = along, s * lateral  # the code in base_link
        q = Pose2D(round(p.x - (c * dx - si * dy), 3) + 0.0,
                   round(p.y - (si * dx + c * dy), 3) + 0.0, round(th, 4) + 0.0)
        if not world.collides(fp, q, 0.0, ROUTE_MARGIN):
            return q
    return p


def _finish(rng: np.random.Generator, *, name: str, kind: str, seed: int, out: Path,
            grid: OccupancyGrid, map_name: str, map_image: Path, map_yaml: Path,
            tour: _Tour, world: World, frame: _Frame, fp: NDArray, lanes: list,
            door_mask: NDArray | None, n_obstacles: int, n_people: int, header: list[str],
            description: str, corridors=(), doors=(), attempts: int = 1) -> GeneratedWorld:
    """Obstacles, people and the robot's start; write the world and the mission."""
    obstacles = _place_obstacles(rng, world, frame, fp, tour, door_mask, n_obstacles)
    full = world.with_changes(obstacles=[p for _, p, _ in obstacles])
    ff = _frame(full.grid, full.blocked(0.0)) if obstacles else frame
    room = _room(ff.blocked, ff.res)
    poses = [tour.start, *tour.goals]
    people = _place_people(rng, ff, room, lanes, poses, door_mask, n_people,
                           tour.reach if tour.route is None else tour.route)
    robot_start = _robot_start(rng, full, fp, tour.start)
    notes = []
    if len(people) < n_people:
        notes.append(f"room for {len(people)} of {n_people} people")
    if len(obstacles) < n_obstacles:
        notes.append(f"room for {len(obstacles)} of {n_obstacles} obstacles")
    legs = " + ".join(f"{v:.1f}" for v in tour.legs)
    header = [*header, f"Tour: start -> {' -> '.join(str(i + 1) for i in range(len(tour.goals)))}"
              f" -> start, shortest drivable legs {legs} m."]
    world_path = out / f"{name}.yaml"
    mission_path = out / f"{name}_mission.yaml"
    _write(world_path, _world_text(name, header, description, seed, map_name, robot_start,
                                   tour, obstacles, people))
    _write(mission_path, _mission_text(name, world_path.name, header, tour))
    loaded = load_world(world_path)  # every generated world must load
    for p in poses:
        if loaded.collides(fp, p, 0.0, 0.0):
            raise RuntimeError(f"{world_path}: the pose {p} collides (generator bug)")
    for text in [*(c.text for c in loaded.codes), *loaded.shown_codes]:
        parse_qr_text(text)
    return GeneratedWorld(
        name=name, kind=kind, seed=seed, map_yaml=map_yaml, map_image=map_image,
        world=world_path, mission=mission_path, start=tour.start, goals=tuple(tour.goals),
        robot_start=robot_start, leg_lengths=tuple(round(v, 2) for v in tour.legs),
        corridors=tuple(corridors), doors=tuple(doors),
        obstacles=tuple(n for n, _, _ in obstacles), people=tuple(p["name"] for p in people),
        attempts=attempts, description=description, notes=tuple(notes),
    )


# --------------------------------------------------------------------------- public


def generate(kind: str, seed: int, out_dir: Path, *,
             footprint: ArrayLike | None = None) -> GeneratedWorld:
    """Draw a ``kind`` building from ``default_rng(seed)`` with a feasible QR tour and
    write its map, world and mission into ``out_dir`` as ``<kind>_<seed>*``.

    The same (kind, seed) always gives the same bytes. ``footprint`` (base_link
    frame, default the reference robot's) decides where the tour can go.
    """
    if kind not in KINDS:
        raise InputError(f"world kind {kind!r}: must be one of {', '.join(KINDS)}")
    seed = _seed(seed)
    fp = _footprint(footprint)
    out = _prepare_dir(out_dir)
    rng = np.random.default_rng(seed)
    name = f"{kind}_{seed}"
    reason = ""
    for attempt in range(1, MAX_ATTEMPTS + 1):
        lay = _LAYOUTS[kind](rng)
        grid = _layout_grid(lay)
        world = World(grid=grid, name=name)
        frame = _frame(grid, blocked_cells(grid))
        cs = ConfigSpace(frame.blocked, frame.res, fp)
        n_goals = int(rng.integers(N_GOALS[0], N_GOALS[1] + 1))
        tour, reason = _choose_tour(rng, world, frame, cs, fp, n_goals, MIN_LEG, 4)
        if tour is None:
            continue
        corridors, doors = _passages(lay)
        door_mask = np.zeros(frame.blocked.shape, dtype=bool)
        M = MARGIN_CELLS
        for _n, k, (c0, r0, c1, r1), _a, _w in lay.passages:
            if k == "door":
                door_mask[r0 + M : r1 + M, c0 + M : c1 + M] = True
        map_yaml = out / f"{name}_map.yaml"
        save_map(grid, map_yaml)
        header = [
            f"Generated by hardware.sim.worldgen: kind {kind}, seed {seed} "
            f"(navexec world generate --kind {kind} --seed {seed}).",
            "The same kind and seed give the same files. Frames: map, metres, radians.",
            lay.summary + ".",
        ]
        return _finish(
            rng, name=name, kind=kind, seed=seed, out=out, grid=grid,
            map_name=map_yaml.name, map_image=out / f"{name}_map.pgm", map_yaml=map_yaml,
            tour=tour, world=world, frame=frame, fp=fp,
            lanes=[*lay.lanes, *_map_lanes(rng, frame, _room(frame.blocked, frame.res), 30)],
            door_mask=door_mask,
            n_obstacles=int(rng.integers(N_OBSTACLES[0], N_OBSTACLES[1] + 1)),
            n_people=int(rng.integers(N_PEOPLE[0], N_PEOPLE[1] + 1)), header=header,
            description=f"{lay.summary}; QR tour of {len(tour.goals)} goals",
            corridors=corridors, doors=doors, attempts=attempt,
        )
    raise RuntimeError(f"{kind} seed {seed}: no feasible layout in {MAX_ATTEMPTS} draws "
                       f"(last: {reason})")


#: Image formats :func:`from_map` can write the copied map in.
IMAGE_SUFFIXES = (".pgm", ".png")


def map_image_suffix(meta: MapMetadata, image_suffix: str | None = None) -> str:
    """The suffix of the image :func:`from_map` writes: ``image_suffix`` (one of
    :data:`IMAGE_SUFFIXES`), or by default the input image's own."""
    if image_suffix is None:
        return meta.image.suffix.lower() or ".pgm"
    suffix = str(image_suffix).lower()
    if not suffix.startswith("."):
        suffix = "." + suffix
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(f"image format {image_suffix!r}: must be one of "
                         f"{', '.join(s[1:] for s in IMAGE_SUFFIXES)}")
    return suffix


def _image_bytes(meta: MapMetadata, suffix: str) -> bytes:
    """The map's image as ``suffix``: its bytes as they are when it is one already,
    else the same pixels re-encoded (8-bit grayscale only: that keeps every cell)."""
    blob = meta.image.read_bytes()
    if (meta.image.suffix.lower() or ".pgm") == suffix:
        return blob
    pixels, maxval = read_image(meta.image)
    if pixels.ndim != 2 or pixels.dtype != np.uint8 or maxval != 255:
        raise InputError(f"{meta.image}: cannot convert to {suffix[1:].upper()}: only 8-bit "
                         f"grayscale images are converted (this one is {pixels.dtype}, "
                         f"{1 if pixels.ndim == 2 else pixels.shape[-1]} channel(s), maxval "
                         f"{maxval})")
    if suffix == ".png":
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(pixels))
        if not ok:  # pragma: no cover - OpenCV always encodes 8-bit grey
            raise InputError(f"{meta.image}: PNG encoding failed")
        return buf.tobytes()
    head = f"P5\n# CREATOR: navexec worldgen from {meta.image.name}\n"
    return head.encode("ascii", "replace") + f"{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode(
        "ascii") + pixels.tobytes()


def _copy_map(map_yaml: Path, out: Path, name: str,
              image_suffix: str | None = None) -> tuple[Path, Path]:
    """Copy a map_server map as ``<name>_map.yaml`` + ``<name>_map<image suffix>``: the
    image's bytes as they are (or its pixels as ``image_suffix``), a YAML with the same
    values and the image's record."""
    meta = read_map_yaml(map_yaml)
    suffix = map_image_suffix(meta, image_suffix)
    image = out / f"{name}_map{suffix}"
    yaml_path = out / f"{name}_map.yaml"
    for p in (image, yaml_path):
        if p.resolve() in (Path(map_yaml).resolve(), meta.image.resolve()):
            raise InputError(f"{p}: would overwrite the input map; choose another --name or --out")
    blob = _image_bytes(meta, suffix)
    _write(image, blob)
    x, y, yaw = meta.origin
    text = (
        f"image: {image.name}\n"
        f"resolution: {meta.resolution!r}\n"
        f"origin: [{x!r}, {y!r}, {yaw!r}]\n"
        f"negate: {int(meta.negate)}\n"
        f"occupied_thresh: {meta.occupied_thresh!r}\n"
        f"free_thresh: {meta.free_thresh!r}\n"
        f"mode: {meta.mode}\n"
        f"{IMAGE_RECORD_PREFIX} bytes={len(blob)} sha256={hashlib.sha256(blob).hexdigest()}\n"
    )
    _write(yaml_path, text)
    return yaml_path, image


def from_map(map_yaml: Path, seed: int, out_dir: Path, name: str, *,
             footprint: ArrayLike | None = None, n_goals: int = 4, n_people: int = 2,
             n_obstacles: int | None = None, min_leg: float = MIN_LEG,
             image_suffix: str | None = None) -> GeneratedWorld:
    """A QR tour with ``n_goals`` goals, people and unmapped obstacles on an existing
    map_server map (copied into ``out_dir``); the same choices as :func:`generate`,
    except that people and obstacles go near the tour's route (:func:`_route_near`),
    not anywhere the robot could drive.

    ``min_leg`` (m) is the least straight-line distance between consecutive poses (a
    large building wants more than :data:`MIN_LEG` to spread the tour);
    ``image_suffix`` (``.pgm`` or ``.png``, default: the input's) the copied map's
    image format. :class:`~nav_stack.errors.MapError` when the map does not load,
    :class:`~nav_stack.errors.InputError` when it has no room for such a tour.
    """
    seed = _seed(seed)
    name = check_name(name)
    if not 1 <= int(n_goals) <= 20:
        raise InputError(f"goals: must be 1..20, got {n_goals}")
    if not 0 <= int(n_people) <= 10:
        raise InputError(f"people: must be 0..10, got {n_people}")
    if not (math.isfinite(float(min_leg)) and 0.0 <= float(min_leg) <= MAX_LEG):
        raise InputError(f"min_leg: must be 0..{MAX_LEG:g} m, got {min_leg}")
    fp = _footprint(footprint)
    meta = read_map_yaml(map_yaml)
    suffix = map_image_suffix(meta, image_suffix)
    grid = load_map(meta)
    rng = np.random.default_rng(seed)
    world = World(grid=grid, name=name)
    frame = _frame(grid, blocked_cells(grid))
    cs = ConfigSpace(frame.blocked, frame.res, fp)
    occupied = _frame(grid, grid.data >= BLOCKING_VALUE).blocked
    near = ndimage.distance_transform_edt(~occupied) * frame.res
    tour, reason = _choose_tour(rng, world, frame, cs, fp, int(n_goals), float(min_leg), 8,
                                tries=30, seen=lambda xy: _explained(frame, near, xy))
    if tour is None:
        raise InputError(f"{map_yaml}: no QR tour of {n_goals} goals for this robot: {reason}")
    out = _prepare_dir(out_dir)
    yaml_path, image = _copy_map(Path(map_yaml), out, name, suffix)
    extra = "" if float(min_leg) == MIN_LEG else f" --min-leg {float(min_leg):g}"
    if image_suffix is not None:
        extra += f" --image {suffix[1:]}"
    header = [
        f"Generated by hardware.sim.worldgen from the map {Path(map_yaml).name}, seed {seed}",
        f"(navexec world from-map {Path(map_yaml).name} --seed {seed} --name {name} "
        f"--goals {n_goals} --people {n_people}{extra}). Frames: map, metres, radians.",
    ]
    if n_obstacles is None:
        n_obstacles = int(rng.integers(N_OBSTACLES[0], N_OBSTACLES[1] + 1))
    tour.route = _route_near(tour, frame)
    lanes = _map_lanes(rng, frame, _room(frame.blocked, frame.res), seeds=tour.route)
    return _finish(
        rng, name=name, kind="map", seed=seed, out=out, grid=grid, map_name=yaml_path.name,
        map_image=image, map_yaml=yaml_path, tour=tour, world=world, frame=frame, fp=fp,
        lanes=lanes, door_mask=None, n_obstacles=n_obstacles, n_people=int(n_people),
        header=header, description=f"QR tour of {len(tour.goals)} goals on {Path(map_yaml).name}",
    )


__all__ = [
    "CORRIDOR_WIDTH",
    "DOOR_WIDTH",
    "IMAGE_SUFFIXES",
    "KINDS",
    "ConfigSpace",
    "GeneratedWorld",
    "Passage",
    "check_name",
    "configuration_space",
    "footprint_kernel",
    "from_map",
    "generate",
    "map_image_suffix",
    "output_paths",
    "poses_connected",
    "reference_footprint",
]
