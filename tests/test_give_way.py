"""Stepping aside for someone walking at the robot (nav_stack.give_way).

The walker tracker tells a person walking from a box the robot sees more of, the
head-on test tells someone coming at the robot from someone crossing or following,
and the spot aside leaves room beside their line on the robot's own side.
"""

from __future__ import annotations

import math

import numpy as np

from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.give_way import WayTrack, aside_spots, room_beside

BOX = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])  # a 0.4 m body


def _person(centre, radius=0.25, toward=(0.0, 0.0), n=15) -> np.ndarray:
    """The scan points of the half of a person's round body facing ``toward``."""
    c = np.asarray(centre, float)
    face = math.atan2(toward[1] - c[1], toward[0] - c[0])
    a = face + np.linspace(-math.pi / 2, math.pi / 2, n)
    return c + radius * np.column_stack([np.cos(a), np.sin(a)])


def _corridor_costs(half_width: float):
    """Footprint costs in a corridor along x, |y| < half_width (negative: in a wall)."""
    reach = float(np.hypot(*BOX.T).max())

    def costs(poses):
        p = np.atleast_2d(poses)
        return np.where(np.abs(p[:, 1]) + reach < half_width, 0.0, -1.0)
    return costs


def _walk(track: WayTrack, start, velocity, seconds: float, dt: float = 0.1,
          robot=(0.0, 0.0)) -> None:
    for k in range(int(seconds / dt) + 1):
        c = np.asarray(start, float) + np.asarray(velocity, float) * k * dt
        pts = _person(c, toward=robot)
        track.add(k * dt, pts, np.hypot(*(pts - robot).T) - 0.2)


def test_a_walker_is_tracked_with_their_speed_and_way():
    track = WayTrack()
    _walk(track, (3.0, 0.0), (-0.5, 0.0), 2.0)
    (walker,) = track.walking()
    assert np.allclose(walker.velocity, (-0.5, 0.0), atol=0.05)
    origin, u = track.line((0.0, 0.0), walker.points)
    assert np.hypot(*(origin - walker.where)) < 1e-9
    assert np.allclose(u, (-1.0, 0.0), atol=0.05)


def test_a_box_seen_more_and_more_is_not_walking():
    """The robot drives along a box's face: the points seen grow along it and their
    centroid moves, but no point moves."""
    track = WayTrack()
    face = np.column_stack([np.linspace(1.0, 2.0, 41), np.full(41, 0.8)])
    for k in range(21):
        seen = face[: 5 + 2 * k]  # more of the face each scan
        track.add(k * 0.1, seen, np.hypot(*seen.T) - 0.2)
    assert track.tracks and not track.walking()
    assert track.line((0.0, 0.0), face) is None  # nobody walked: no step aside


def test_someone_coming_head_on_is_oncoming_one_crossing_or_following_is_not():
    robot = Pose2D(0.0, 0.0, 0.0)
    head_on = WayTrack()
    _walk(head_on, (3.0, 0.05), (-0.5, 0.0), 2.0)
    assert head_on.oncoming(robot, BOX, 6.0, 0.1, math.radians(45)) is not None
    assert head_on.oncoming(robot, BOX, 1.0, 0.1, math.radians(45)) is None  # not yet
    crossing = WayTrack()
    _walk(crossing, (1.5, -2.0), (0.0, 0.5), 2.0)
    assert crossing.oncoming(robot, BOX, 6.0, 0.1, math.radians(45)) is None
    behind = WayTrack()
    _walk(behind, (-3.0, 0.0), (0.5, 0.0), 2.0)
    assert behind.oncoming(robot, BOX, 6.0, 0.1, math.radians(45)) is None


def test_the_spot_aside_leaves_room_beside_their_line_on_the_robots_side():
    """A person 1.2 m ahead on the robot's line in a 2.4 m corridor, the robot 5 cm
    left of it: the spots keep the robot left, with room, and off the walls."""
    here = np.array([0.0, 0.05, 0.0])
    pts = _person((1.2, 0.0), toward=here[:2])
    line = (np.array([1.2, 0.0]), np.array([-1.0, 0.0]))
    spots = aside_spots(here, pts, BOX, _corridor_costs(1.2), reach=1.0, room=0.5,
                        gap=0.1, line=line)
    assert len(spots)
    rooms = room_beside(spots, BOX, *line)
    now = abs(room_beside(here[None], BOX, *line)[0])
    assert (rooms < 0).all()  # their right, looking along their way: the robot's left
    assert (np.abs(rooms) >= now + 0.1).all() and abs(rooms[0]) >= 0.45
    assert (spots[:, 1] > 0).all() and (np.abs(spots[:, 1]) + 0.29 < 1.2).all()


def test_no_spot_in_a_corridor_too_narrow_to_step_aside_in():
    here = np.array([0.0, 0.0, 0.0])
    pts = _person((1.0, 0.0), toward=here[:2])
    spots = aside_spots(here, pts, BOX, _corridor_costs(0.35), reach=1.0, room=0.5, gap=0.1)
    assert len(spots) == 0
