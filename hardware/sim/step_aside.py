"""A simulated person who cannot get past the robot steps aside, waits, and comes back.

People in the simulator walk straight lines and wait for the robot
(:meth:`hardware.sim.sim_robot.SimRobot._people_yield`); one kept waiting turns back.
At the end of their line turning back leads into the robot again, so person and
robot could wait for each other for good, which real people do not. Such a person
walks ``STEP`` m to a free spot away from the robot, stands there ``STAND`` s, walks
back and goes on with their walk (their schedule slipped by the time it took). They
step out of the robot's way: square to its heading, to the side they stand on. One
kept waiting on the way there or back (the robot has come up to them) steps aside
again from where they stand, and comes home by the way they went.

Each leg is an ordinary :class:`~hardware.sim.world.Person` (two points; the way home
after a second step aside, a polyline), so the lidar, the collision check and the
waiting rule see the person as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from navexec.hardware.sim.world import Person, World, signed_distance_to_polygon
from navexec.nav_stack.geometry import Pose2D

STEP = 1.0  # m: how far a person steps aside
STAND = 10.0  # s: how long they stand there
TURNS = (0.0, 0.4, -0.4, 0.8, -0.8, 1.2, -1.2)  # rad off square to the robot's heading
MARGIN = 0.05  # m: kept from walls and obstacles on the way


@dataclass(frozen=True)
class Aside:
    """One person's step aside: who they were, when it began, where from and to."""

    walk: Person  # the walk they leave, as it was at ``since``
    since: float
    home: tuple[float, float]
    spot: tuple[float, float]
    back: bool = False  # on the way home
    way: tuple[tuple[float, float], ...] = ()  # from the spot to home, in between


def find_spot(
    world: World, t: float, here: tuple[float, float], radius: float,
    robot: Pose2D, body: NDArray[np.float64], min_gap: float,
) -> tuple[float, float] | None:
    """A spot ``STEP`` m from ``here`` that the person's disc reaches over free floor,
    never nearer the robot's ``body`` (map polygon) than now and at least ``min_gap``
    from it at the end. First square to the heading of ``robot`` (its pose), to the
    side of its axis the person is on, then turning off that by :data:`TURNS`. None
    when there is no such spot."""
    grid = world.grid
    room = world.room(t)
    h = np.asarray(here, dtype=float)
    d0 = float(signed_distance_to_polygon(h[None, :], body)[0])
    left = robot.inverse().transform_points(h[None, :])[0, 1] >= 0.0
    away = robot.theta + (0.5 * math.pi if left else -0.5 * math.pi)
    s = np.linspace(0.0, 1.0, 21)[1:]
    for turn in TURNS:
        a = away + turn
        pts = h[None, :] + STEP * s[:, None] * np.array([math.cos(a), math.sin(a)])
        cells = grid.world_to_cell(pts)
        if not grid.in_bounds(cells).all():
            continue
        if (room[cells[:, 1], cells[:, 0]] < radius + MARGIN).any():
            continue
        gaps = signed_distance_to_polygon(pts, body)
        if (gaps < d0 - 1e-3).any() or gaps[-1] - radius < min_gap:
            continue
        return float(pts[-1, 0]), float(pts[-1, 1])
    return None


def leave(person: Person, t: float, spot: tuple[float, float]) -> tuple[Person, Aside]:
    """The person, from where they are at ``t``, walking to ``spot``; and the record."""
    home = person.position_at(t)
    leg = replace(person, path=np.array([home, spot]), mode="pingpong", start_delay=t,
                  direction=1)
    return leg, Aside(person, t, home, spot)


def again(person: Person, aside: Aside, t: float,
          spot: tuple[float, float]) -> tuple[Person, Aside]:
    """The person stepping aside once more, from where they stand at ``t`` on their way
    to ``aside.spot`` or home, to ``spot``; their way home then runs back through here
    along the floor they have walked."""
    here = person.position_at(t)
    if aside.back:  # the rest of the walk home: the corners not passed yet, and home
        path = person.path
        corner_at = np.cumsum(np.hypot(*np.diff(path, axis=0).T))  # arc length to path[1:]
        rest = path[1:][corner_at > float(person.distance_walked(t))]
        way = [tuple(map(float, xy)) for xy in rest[:-1]]
    else:  # out: back to where this leg began, then the way home from there
        way = list(aside.way)
    leg = replace(person, path=np.array([here, spot]), mode="pingpong", start_delay=t,
                  direction=1)
    return leg, replace(aside, spot=spot, back=False, way=(here, *way))


def advance(person: Person, aside: Aside, t: float) -> tuple[Person, Aside | None] | None:
    """The next leg once the current one has been walked (None: not yet): stand at the
    spot then walk home; at home, the walk they left, ``t − since`` s later (the
    record then is None)."""
    if person.distance_walked(t) < person.length:
        return None
    if not aside.back:
        leg = replace(person, path=np.array([aside.spot, *aside.way, aside.home]),
                      start_delay=t + STAND)
        return leg, replace(aside, back=True)
    walk = aside.walk
    return replace(walk, start_delay=walk.start_delay + (t - aside.since)), None
