"""The collision monitor on the raw scan: stop, escape, approach and slow-down."""

from __future__ import annotations

import numpy as np
import pytest

import missions
from behaviours.command import CollisionMonitor
from nav_stack.config import load_profile

FOOTPRINT = np.asarray(load_profile(missions.path("robots", "reference.yaml")).footprint, float)
FRONT = 0.1835  # the bumper's x


def wall_x(x: float, n: int = 20) -> np.ndarray:
    """Points of a wall across the robot's path at x (base_link)."""
    return np.stack([np.full(n, x), np.linspace(-0.3, 0.3, n)], axis=1)


@pytest.fixture
def monitor() -> CollisionMonitor:
    return CollisionMonitor(FOOTPRINT)


def test_free_space_passes_the_command(monitor) -> None:
    assert monitor.clamp((0.3, 0.2), wall_x(FRONT + 2.0)) == ((0.3, 0.2), "none")


def test_a_wall_in_the_stop_zone_stops_forward_motion_and_turning_into_it(monitor) -> None:
    pts = wall_x(FRONT + 0.02)
    assert monitor.clamp((0.1, 0.0), pts) == ((0.0, 0.0), "stop")
    assert monitor.clamp((0.0, 0.3), pts)[1] == "stop"  # the front corners swing into it


def test_backing_away_from_a_wall_in_the_stop_zone_is_let_through_slowly(monitor) -> None:
    cmd, action = monitor.clamp((-0.1, 0.0), wall_x(FRONT + 0.02))
    assert action == "escape" and cmd == pytest.approx((-0.05, 0.0))


def test_noise_inside_the_body_edge_still_counts(monitor) -> None:
    # an obstacle touching the bumper reads partly inside it (range error)
    pts = wall_x(FRONT - 0.02)
    assert monitor.clamp((0.1, 0.0), pts) == ((0.0, 0.0), "stop")


def test_one_noisy_return_does_not_stop_but_two_do(monitor) -> None:
    # a block's corner seen at the rear corner is only two or three LD06 returns
    one = np.array([[FRONT + 0.02, 0.0]])
    assert monitor.clamp((0.1, 0.0), one)[1] != "stop"
    two = np.array([[FRONT + 0.02, 0.0], [FRONT + 0.02, 0.01]])
    assert monitor.clamp((0.1, 0.0), two) == ((0.0, 0.0), "stop")


def test_approach_and_slow_down(monitor) -> None:
    cmd, action = monitor.clamp((0.3, 0.0), wall_x(FRONT + 0.2))
    assert action == "approach" and 0.0 < cmd[0] < 0.3
    beside = np.stack([np.linspace(-0.6, 0.1, 20), np.full(20, 0.32 + 0.045)], axis=1)
    cmd, action = monitor.clamp((0.1, 0.0), beside)  # driving along a wall 4.5 cm away
    assert action == "slow" and cmd[0] == pytest.approx(0.05)


def wall_left(clearance: float, x0: float = -0.7, x1: float = 1.5, n: int = 441,
              slope: float = 0.0) -> np.ndarray:
    """A wall along the left side, ``clearance`` off the body; points 5 mm apart, as LD06
    sees it."""
    x = np.linspace(x0, x1, n)
    return np.stack([x, 0.32 + clearance + slope * x], axis=1)


def test_driving_on_beside_a_wall_in_the_stop_zone_keeps_its_distance(monitor) -> None:
    # the wall 1.5 cm off the left side: straight on is let through slowly...
    cmd, action = monitor.clamp((0.2, 0.0), wall_left(0.015))
    assert action == "along" and cmd == pytest.approx((0.1, 0.0))
    # ...but neither turn: turning left brings the front in, turning right the tail
    assert monitor.clamp((0.2, 0.3), wall_left(0.015)) == ((0.0, 0.0), "stop")
    assert monitor.clamp((0.2, -0.3), wall_left(0.015)) == ((0.0, 0.0), "stop")


def test_keeping_distance_does_not_pass_a_closing_wall_or_something_ahead(monitor) -> None:
    # a wall converging by 2 degrees: straight on closes on it
    closing = wall_left(0.015, slope=-np.tan(np.radians(2.0)))
    assert monitor.clamp((0.2, 0.0), closing) == ((0.0, 0.0), "stop")
    # parallel wall, and a box 10 cm ahead: within the 1 s horizon at 0.2 m/s
    ahead = np.vstack([wall_left(0.015), wall_x(FRONT + 0.10)])
    assert monitor.clamp((0.2, 0.0), ahead) == ((0.0, 0.0), "stop")
    # the same box 40 cm ahead is out of reach of the horizon: on, slowly
    far = np.vstack([wall_left(0.015), wall_x(FRONT + 0.40)])
    assert monitor.clamp((0.2, 0.0), far)[1] == "along"
