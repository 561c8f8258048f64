"""The collision monitor on the raw scan: stop, escape, approach and slow-down."""

from __future__ import annotations

import logging

import numpy as np
import py_trees
import pytest

from navexec import missions
from navexec.behaviours.command import CollisionMonitor
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.footprint import pad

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


def box_ahead(gap: float, half_width: float = 0.2, n: int = 41) -> np.ndarray:
    """A box face across the path ``gap`` off the bumper, narrower than the robot (so
    it is an obstacle apart from a wall beside it)."""
    return np.stack([np.full(n, FRONT + gap), np.linspace(-half_width, half_width, n)], axis=1)


def wall_behind(gap: float, n: int = 61) -> np.ndarray:
    """A wall across the robot's back ``gap`` off the tail (x = -0.752)."""
    return np.stack([np.full(n, -0.752 - gap), np.linspace(-0.3, 0.3, n)], axis=1)


def no_faster(cmd: tuple[float, float], than: tuple[float, float]) -> bool:
    return abs(cmd[0]) <= abs(than[0]) + 1e-12 and abs(cmd[1]) <= abs(than[1]) + 1e-12


@pytest.mark.parametrize("cmd", [(-0.1, -0.8), (-0.2, -1.0)])
def test_something_ahead_does_not_let_a_reversing_turn_close_faster_on_a_side_wall(
        monitor, cmd) -> None:
    # A box in the stop zone ahead makes backing away an exception ("escape"); the
    # turn swings the tail toward the wall 15 cm off the left side. The exception
    # must not lift the time to collision with the wall: the command is limited as
    # with the wall alone, or more (it went 2.5x and 5x faster).
    alone, why = monitor.clamp(cmd, wall_left(0.15))
    assert why == "approach" and 0.0 < abs(alone[0]) < abs(cmd[0]) * 0.5
    both, action = monitor.clamp(cmd, np.vstack([wall_left(0.15), box_ahead(0.02)]))
    assert no_faster(both, alone), (alone, both, action)


@pytest.mark.parametrize("clearance", [0.04, 0.08, 0.15])
@pytest.mark.parametrize("cmd", [(-0.1, -0.8), (-0.2, -1.0), (-0.2, -0.5), (-0.2, 0.5),
                                 (-0.1, 0.8), (-0.2, 0.0)])
def test_something_ahead_never_lifts_the_limit_of_a_side_wall(monitor, clearance, cmd) -> None:
    # the same at other clearances and turns (toward the wall with the tail or the nose)
    alone, _ = monitor.clamp(cmd, wall_left(clearance))
    both, action = monitor.clamp(cmd, np.vstack([wall_left(clearance), box_ahead(0.02)]))
    assert no_faster(both, alone), (alone, both, action)


def test_an_escape_is_slowed_by_a_collision_later_than_the_first_step(monitor) -> None:
    # Backing away from a box in the stop zone toward a wall 8 cm behind: the wall
    # enters the stop zone at 0.25 s, after the first 0.1 s but within the horizon.
    pts = np.vstack([box_ahead(0.02), wall_behind(0.08)])
    cmd, action = monitor.clamp((-0.2, 0.0), pts)
    assert action == "escape+approach"
    alone, why = monitor.clamp((-0.2, 0.0), wall_behind(0.08))
    assert why == "approach" and cmd == pytest.approx(alone)
    assert -0.2 * 0.5 < cmd[0] < 0.0  # slower than the escape's slow ratio


def test_keeping_distance_is_slowed_by_a_collision_within_the_horizon(monitor) -> None:
    # Creeping on beside a wall 1.5 cm off (in the stop zone) toward a box 3.5 cm
    # ahead: the box never comes nearer than the wall is, so the move keeps its
    # distance, but it enters the stop zone at 0.25 s: no faster than with the box
    # alone (it was let through at the slow ratio, 2.5x faster).
    pts = np.vstack([wall_left(0.015), box_ahead(0.035)])
    cmd, action = monitor.clamp((0.02, 0.0), pts)
    alone, why = monitor.clamp((0.02, 0.0), box_ahead(0.035))
    assert action == "along+approach" and why == "approach"
    assert 0.0 < cmd[0] <= alone[0] + 1e-12 and cmd[0] < 0.02 * 0.5


def test_backing_out_along_a_wall_is_not_slowed_by_the_wall_it_slides_along(monitor) -> None:
    # The wall 1.5 cm off the left side runs on behind the robot: its points enter the
    # stop zone at the tail as the robot backs away from the box, but no nearer than
    # the wall is now. The escape goes at the slow ratio, not stopped by them.
    pts = np.vstack([wall_left(0.015, x0=-1.5, x1=0.5), box_ahead(0.02)])
    cmd, action = monitor.clamp((-0.2, 0.0), pts)
    assert action in ("escape", "along") and cmd == pytest.approx((-0.1, 0.0))


def test_a_fast_turn_cannot_sweep_the_zone_past_a_post_between_samples(monitor) -> None:
    # A post of two returns 0.79 m off base_link, just past the tail's corner: turning
    # on the spot at 1.5 rad/s the corner of the stop zone sweeps over it between
    # 0.014 s and 0.042 s, wholly between the 0.1 s samples a fixed step would take.
    post = 0.79 * np.stack([np.cos([3.02, 3.021]), np.sin([3.02, 3.021])], axis=1)
    step = np.diff(monitor.rules.sample_times(0.0, 1.5), prepend=0.0).max()
    reach = np.hypot(*pad(FOOTPRINT, 0.03).T).max()  # the stop zone's farthest corner
    assert step * 1.5 * reach <= 0.03 + 1e-9  # it moves no more than the stop margin
    cmd, action = monitor.clamp((0.0, 1.5), post)
    assert action == "approach" and cmd == pytest.approx((0.0, 0.0))


@pytest.mark.parametrize("pts", [None, np.empty((0, 2)), np.full((5, 2), np.nan)],
                         ids=["no scan", "no points", "no valid points"])
def test_without_scan_points_the_monitor_stops_and_says_why(monitor, pts) -> None:
    cmd, why = monitor.clamp((0.2, 0.3), pts)
    assert cmd == (0.0, 0.0) and why.startswith("no scan") and why.endswith("stopping")


def test_the_behaviour_sends_zero_without_a_scan_and_logs_it_once(caplog) -> None:
    py_trees.blackboard.Blackboard.clear()
    node = CollisionMonitor(FOOTPRINT)
    py_trees.blackboard.Blackboard.set("/cmd_vel", (0.2, 0.0))
    py_trees.blackboard.Blackboard.set("/scan_base", None)  # before the lidar's first turn
    with caplog.at_level(logging.WARNING, logger="navexec.behaviours.command"):
        node.update()
        node.update()
    assert py_trees.blackboard.Blackboard.get("/cmd_out") == (0.0, 0.0)
    assert node.feedback_message.startswith("no scan")
    assert [r.getMessage() for r in caplog.records] == ["CollisionMonitor: no scan: stopping"]
    py_trees.blackboard.Blackboard.set("/scan_base", wall_x(FRONT + 2.0))
    node.update()
    assert py_trees.blackboard.Blackboard.get("/cmd_out") == (0.2, 0.0)


def test_a_noisy_point_on_one_side_gives_no_licence_to_swing_the_tail_into_a_jamb(
        monitor) -> None:
    # In a doorway: the left jamb 1 cm off the body's left rear, with one noisy
    # return 5.5 cm inside the body there (kept: the self filter keeps points up to
    # 6 cm inside); the right jamb 2 cm off the right rear. Turning left swings the
    # tail into the right jamb: stopped, though no point comes nearer the body than
    # the noisy one is (the rule once compared the nearest of all).
    left = np.stack([np.linspace(-0.75, -0.45, 61), np.full(61, 0.32 + 0.01)], axis=1)
    noisy = np.array([[-0.6, 0.32 - 0.055], [-0.605, 0.32 - 0.055]])
    right = np.stack([np.linspace(-0.75, -0.45, 61), np.full(61, -0.3675 - 0.02)], axis=1)
    turn = (0.02, 0.03)  # the body's right rear comes 2 cm nearer the right jamb
    assert monitor.clamp(turn, np.vstack([left, noisy, right])) == ((0.0, 0.0), "stop")
    assert monitor.clamp(turn, np.vstack([left, right])) == ((0.0, 0.0), "stop")
    # straight on between the jambs closes on neither: let through slowly
    cmd, action = monitor.clamp((0.1, 0.0), np.vstack([left, noisy, right]))
    assert action in ("escape", "along") and cmd == pytest.approx((0.05, 0.0))


# -- people walk toward the robot -----------------------------------------------------


def _person(x: float, y: float = 0.0) -> np.ndarray:
    """A person's front seen by the lidar: an arc of points round (x + 0.25, y)."""
    a = np.linspace(np.pi - 0.9, np.pi + 0.9, 12)
    return np.column_stack([x + 0.25 + 0.25 * np.cos(a), y + 0.25 * np.sin(a)])


def test_approaching_a_person_the_robot_keeps_to_a_speed_it_can_stop_from():
    """0.6 m ahead of the nose a person may walk toward the robot: the command is held
    to the speed the body stops from before they meet; a box there (the map's, or
    standing) leaves it alone, and so does driving away from the person."""
    from navexec.nav_stack.collision_monitor import CollisionRules

    rules = CollisionRules(FOOTPRINT, people_speed=0.5, braking=0.3, latency=0.2)
    pts = _person(0.1835 + 0.6)
    person, box = np.ones(len(pts), bool), np.zeros(len(pts), bool)
    (v, w), action = rules.clamp((0.3, 0.0), pts, person)
    assert action == "people" and 0.0 < v < 0.3 and w == 0.0
    d = 0.6 - rules.stop_margin
    u, vp, b, lat = v, 0.5, 0.3, 0.2
    assert u * u / (2 * b) + vp * (u / b + lat) == pytest.approx(d, abs=2e-3)
    assert rules.clamp((0.3, 0.0), pts, box) == ((0.3, 0.0), "none")
    assert rules.clamp((0.3, 0.0), pts, None) == ((0.3, 0.0), "none")
    assert rules.clamp((-0.3, 0.0), pts, person) == ((-0.3, 0.0), "none")
    # nearer, slower; near enough, a creep from which the body stops within the
    # stop margin (the stop rule keeps it off them)
    (v_near, _), _ = rules.clamp((0.3, 0.0), _person(0.1835 + 0.3), person)
    assert 0.0 < v_near < v
    close = _person(0.1835 + 0.15)
    (v_creep, _), action = rules.clamp((0.3, 0.0), close, person)
    assert action == "approach+people" or action == "people"
    assert v_creep == pytest.approx(min(rules.creep_speed(), rules.clamp((0.3, 0.0), close,
                                                                         box)[0][0]))
    c = rules.creep_speed()
    assert c ** 2 / (2 * b) + c * lat == pytest.approx(rules.stop_margin)
    # a turn swinging the tail toward them (clockwise: the left side behind base_link
    # moves left) is held too, though base_link stands
    (v_t, w_t), _ = rules.clamp((0.0, -0.5), _person(-0.3, 0.32 + 0.35), person)
    assert -0.5 < w_t < 0.0 and v_t == 0.0


def test_a_person_seen_late_holds_the_robot_to_a_lower_speed_but_not_the_creep():
    """``sighting_lag``: the points show a walking person that late, so they may be
    ``people_speed · lag`` nearer: the speed limit is the one for that much less room;
    the creep near someone standing (no walk to allow for) stays."""
    from navexec.nav_stack.collision_monitor import CollisionRules

    pts = _person(0.1835 + 0.6)
    person = np.ones(len(pts), bool)
    on_time = CollisionRules(FOOTPRINT, people_speed=0.5, braking=0.3, latency=0.2)
    late = CollisionRules(FOOTPRINT, people_speed=0.5, braking=0.3, latency=0.2,
                          sighting_lag=0.1)
    (v0, _), _ = on_time.clamp((0.3, 0.0), pts, person)
    (v1, _), _ = late.clamp((0.3, 0.0), pts, person)
    d = 0.6 - late.stop_margin
    assert v1 < v0
    assert v1 * v1 / (2 * 0.3) + 0.5 * (v1 / 0.3 + 0.2 + 0.1) == pytest.approx(d, abs=2e-3)
    assert late.creep_speed() == on_time.creep_speed()
    with pytest.raises(ValueError, match="sighting_lag"):
        CollisionRules(FOOTPRINT, sighting_lag=-0.1)


def test_a_person_beside_the_body_while_it_drives_past_does_not_slow_it():
    from navexec.nav_stack.collision_monitor import CollisionRules

    rules = CollisionRules(FOOTPRINT, people_speed=0.5, braking=0.3, latency=0.2)
    side = np.column_stack([np.linspace(-0.5, 0.0, 8), np.full(8, 0.32 + 0.2)])
    assert rules.clamp((0.2, 0.0), side, np.ones(8, bool)) == ((0.2, 0.0), "none")


def test_a_stop_holds_against_the_same_motion_while_noise_empties_the_zone():
    """Turning the tail toward a jamb 2 cm off: stopped. The next scans put the jamb's
    points just outside the zone (noise): the same turn stays stopped for stop_hold,
    turning the other way or backing off is judged as ever, and after stop_hold the
    rules alone decide again."""
    from navexec.nav_stack.collision_monitor import CollisionRules

    rules = CollisionRules(FOOTPRINT, stop_hold=1.0)
    jamb = np.stack([np.linspace(-0.75, -0.45, 31), np.full(31, 0.32 + 0.02)], axis=1)
    seen_off = jamb + np.array([0.0, 0.02])  # the same jamb read 2 cm farther: outside the zone
    turn = (0.02, -0.12)  # clockwise: the left rear swings toward the jamb
    assert rules.clamp(turn, jamb, now=0.0) == ((0.0, 0.0), "stop")
    free = CollisionRules(FOOTPRINT, stop_hold=0.0).clamp(turn, seen_off, now=0.2)
    assert free[0] != (0.0, 0.0)  # without the hold the noise lets it creep on
    assert rules.clamp(turn, seen_off, now=0.2) == ((0.0, 0.0), "held")
    assert rules.clamp((0.0, -0.05), seen_off, now=0.4) == ((0.0, 0.0), "held")
    assert rules.clamp((0.0, 0.12), seen_off, now=0.6)[0] != (0.0, 0.0)  # the other way
    assert rules.clamp(turn, seen_off, now=1.2) == free


def test_the_monitor_tells_people_from_the_building_by_the_map():
    """The behaviour asks the map which points are the building's: the same points
    ahead slow the robot as a person where the map is free and not where the map has
    a wall (or with no pose yet)."""
    from types import SimpleNamespace

    from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.unmapped import UnmappedWatch

    data = np.zeros((80, 160), np.uint8)
    wall = data.copy()
    wall[:, 55:62] = LETHAL_OBSTACLE  # a wall across x = 2.75-3.1 m, where the points are
    here = SimpleNamespace(pose=Pose2D(2.0, 2.0, 0.0))
    pts = _person(0.1835 + 0.6)  # 0.6 m off the nose: at x = 2.78-2.9 in map
    seen = {}
    for name, grid, pose in (("free", data, here), ("wall", wall, here), ("no pose", data, None)):
        py_trees.blackboard.Blackboard.clear()
        watch = UnmappedWatch(Costmap2D(grid, 0.05), FOOTPRINT, near=0.5, map_tolerance=0.15)
        node = CollisionMonitor(FOOTPRINT, {"people_speed": 0.5}, watch, braking=0.3,
                                latency=0.2)
        for key, value in (("/cmd_vel", (0.3, 0.0)), ("/scan_base", pts), ("/pose", pose),
                           ("/now", 0.0)):
            py_trees.blackboard.Blackboard.set(key, value)
        node.update()
        seen[name] = (py_trees.blackboard.Blackboard.get("/cmd_out")[0], node.last_action)
    assert seen["free"][1] == "people" and seen["free"][0] < 0.3
    assert seen["wall"] == (0.3, "none") and seen["no pose"] == (0.3, "none")


def test_the_refresh_at_a_ticks_start_never_resends_what_the_last_tick_stopped() -> None:
    """Tick 1 stops a command at a wall; in tick 2 the wall's near points are lost (the
    lidar drops returns). The refresh resends the stop (what tick 1 sent), not the
    wanted command: the monitor holding that stop is the tick's own, and from cmd_vel
    the refresh would have sent the motion until the tick's command replaced it."""
    from navexec.behaviours.command import RefreshMonitor, SendCommand

    class Link:
        def __init__(self) -> None:
            self.sent: list[tuple[float, float]] = []

        def command(self, v: float, w: float) -> None:
            self.sent.append((v, w))

    class Robot:
        link = Link()

    bb = py_trees.blackboard.Blackboard
    bb.clear()
    robot = Robot()
    refresh = [RefreshMonitor(FOOTPRINT), SendCommand(robot, name="RefreshCommand")]
    output = [CollisionMonitor(FOOTPRINT), SendCommand(robot)]
    bb.set("/cmd_vel", (0.0, 0.0))  # standing, as the tick begins
    bb.set("/now", 0.0)
    bb.set("/cmd_out", (0.0, 0.0))
    bb.set("/scan_base", wall_x(FRONT + 0.02))  # 2 cm ahead: in the stop zone
    for node in refresh:
        node.update()
    bb.set("/cmd_vel", (0.1, 0.0))  # the tick's controller wants to drive on
    for node in output:
        node.update()
    assert robot.link.sent[-1] == (0.0, 0.0) and output[0].last_action == "stop"
    robot.link.sent.clear()
    bb.set("/now", 0.2)
    bb.set("/scan_base", wall_x(FRONT + 0.5))  # only the far points seen
    refresh[0].update()
    refresh[1].update()
    assert robot.link.sent == [(0.0, 0.0)]  # at the tick's start: still the stop
    output[0].update()
    output[1].update()
    assert output[0].last_action == "held" and robot.link.sent[-1] == (0.0, 0.0)
    # a command the last tick let through is resent, lowered by the new scan at most
    bb.set("/cmd_out", (0.1, 0.0))
    bb.set("/scan_base", wall_x(FRONT + 2.0))
    refresh[0].update()
    assert bb.get("/cmd_out") == (0.1, 0.0)
