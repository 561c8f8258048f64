"""ROS navigation parameters change navexec's behaviour as they do in ROS.

One test (or a few) per parameter: the same situation under two values of the
parameter, read from a profile under its ROS name, gives the outcome ROS gives (each
test fails if the parameter were ignored). Covers costmap_2d ``origin_x`` /
``origin_y`` and the static layer's ``use_maximum``; global_planner ``use_dijkstra``
and ``orientation_window_size``; dwa_local_planner ``theta_stopped_vel``,
``oscillation_reset_angle``, ``forward_point_distance``, ``cheat_factor`` and
navexec's ``footprint_bulge``; amcl's navexec ``likelihood_field_from``; move_base
``controller_patience`` and the loader's ``recovery_namespaces``.
"""

from __future__ import annotations

import functools
import itertools
import math
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest
from py_trees.common import Status

from navexec import missions
from navexec.behaviours.follow_path import FollowPath
from navexec.behaviours.recovery import ClearCostmapRecovery
from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.executive.mission import load_mission
from navexec.executive.tree import describe_mission
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.amcl.filter import AmclFilter, AmclParams
from navexec.nav_stack.config import load_config, load_profile, merge, parse_profile_text
from navexec.nav_stack.controller.lineup import ControlStep
from navexec.nav_stack.costmap.grid import FREE_SPACE, LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.costmap.layered import GlobalCostmap, LocalCostmap
from navexec.nav_stack.dwa.planner import COLLISION, OSCILLATION, SCORED, DWAPlanner
from navexec.nav_stack.dwa.scenes import World
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import FREE, OCCUPIED, OccupancyGrid
from navexec.nav_stack.planner.global_planner import GlobalPlanner
from navexec.nav_stack.scan import LaserScan

REFERENCE = missions.path("robots", "reference.yaml")
REF_PROFILE = load_profile(REFERENCE)
RES = 0.025  # the reference robot's local costmap resolution


@pytest.fixture
def with_params(tmp_path):
    """``make(text)``: the reference profile with a ROS parameter file laid on top."""
    counter = itertools.count()

    def make(text: str):
        f = tmp_path / f"params_{next(counter)}.yaml"
        f.write_text(textwrap.dedent(text))
        return merge(REF_PROFILE, [f])

    return make


def line_plan(a, b, n: int = 121) -> np.ndarray:
    return np.column_stack([np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n), np.zeros(n)])


def dwa_costmap(*boxes) -> Costmap2D:
    """A 4 m local costmap round (0, 0), origin (-2, -2), with lethal boxes, inflated
    as the reference robot's (inscribed radius of its padded footprint, 1.0 m, 6.0)."""
    world = World(np.zeros((400, 400), dtype=bool), RES, (-5.0, -5.0))
    for box in boxes:
        world.add_box(*box)
    return world.local_costmap((0.0, 0.0), 4.0, inscribed_radius=_inscribed_radius())


@functools.cache
def _inscribed_radius() -> float:
    return DWAPlanner.from_profile(REF_PROFILE).checker.inscribed_radius


def cell(v, origin: float = -2.0) -> np.ndarray:
    """The local costmap cell index of a coordinate (as DWA's critics find it)."""
    return np.floor((np.asarray(v) - origin) / RES)


def scored_ends(result) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the scored samples and their trajectories' last poses."""
    idx = np.flatnonzero(result.rejections == SCORED)
    return idx, result.trajectories[idx, result.lengths[idx] - 1]


# --------------------------------------------------------------------------- costmap_2d


def _fixed_local_costmap(extra: str) -> LocalCostmap:
    text = textwrap.dedent("""\
        local_costmap:
          rolling_window: false
          width: 3.0
          height: 2.0
          resolution: 0.1
          inflation_radius: 0.0
          observation_sources: scan
          scan: {data_type: LaserScan, marking: true, clearing: false}
        """) + extra
    return LocalCostmap.from_params(parse_profile_text(text).nav.local_costmap)


def test_origin_x_and_origin_y_place_a_non_rolling_costmap_lower_left_corner():
    """costmap_2d ``origin_x`` / ``origin_y``: with ``rolling_window: false`` the grid's
    lower-left corner is at the origin and stays there while the robot moves."""
    robot = Pose2D(-1.0, 2.5, 0.0)
    marks = np.array([[-1.45, 2.05], [0.95, 3.95]])  # within obstacle_range 2.5 of it

    default = _fixed_local_costmap("")
    assert default.origin == (0.0, 0.0)
    default.update(marks, (robot.x, robot.y), robot, stamp=0.0)
    assert not default.lethal_mask().any()  # x -1.45 / 0.95, y 2.05 / 3.95: off x 0..3, y 0..2

    placed = _fixed_local_costmap("  origin_x: -1.5\n  origin_y: 2.0\n")
    assert placed.origin == (-1.5, 2.0) and placed.shape == (20, 30)
    placed.update(marks, (robot.x, robot.y), robot, stamp=0.0)
    assert placed.lethal_cells().tolist() == [[0, 0], [24, 19]]  # [col, row] from the corner
    np.testing.assert_allclose(placed.lethal_points(), [[-1.45, 2.05], [0.95, 3.95]])
    placed.update(None, None, Pose2D(5.0, 5.0, 0.0), stamp=0.1)  # the robot drives away
    assert placed.origin == (-1.5, 2.0)  # not rolling: the grid does not follow


def _obstacle_then_static(use_maximum: str) -> GlobalCostmap:
    """A global costmap whose obstacle layer comes before the static layer."""
    profile = parse_profile_text(textwrap.dedent(f"""\
        global_costmap:
          plugins:
            - {{name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}}
            - {{name: static_layer, type: "costmap_2d::StaticLayer"}}
          obstacle_layer:
            observation_sources: scan
            scan: {{data_type: LaserScan, marking: true, clearing: false}}
          static_layer: {{use_maximum: {use_maximum}}}
        """))
    data = np.zeros((40, 40), np.int8)  # 4 m x 4 m of free map at 0.1 m
    data[30, 5:35] = 100  # a wall at y 3.0 .. 3.1
    data[35:, :] = -1  # unknown beyond y 3.5
    grid = OccupancyGrid(data, 0.1, (0.0, 0.0, 0.0))
    gc = GlobalCostmap.from_params(profile.nav.global_costmap, grid)
    assert [layer.name for layer in gc.layers] == ["obstacle_layer", "static_layer"]
    gc.update(np.array([[2.05, 1.05]]), (1.0, 1.0), stamp=0.0)  # a return on free map
    assert gc.layer("obstacle_layer").data[10, 20] == LETHAL_OBSTACLE
    return gc


def test_static_layer_use_maximum_keeps_an_earlier_layers_lethal_mark():
    """Static layer ``use_maximum``: true combines the map into the master grid by
    maximum (``updateWithMax``: the LETHAL mark of the earlier obstacle layer survives
    under a free map cell; the map's unknown cells are skipped); false overwrites
    (``updateWithTrueOverwrite``: the free map cell and the unknown ones are copied)."""
    mark, wall, unknown = [2.05, 1.05], [1.05, 3.05], [1.05, 3.75]
    by_max = _obstacle_then_static("true")
    assert by_max.cost_at([mark, wall, unknown]).tolist() == [
        LETHAL_OBSTACLE, LETHAL_OBSTACLE, FREE_SPACE]
    overwrite = _obstacle_then_static("false")
    assert overwrite.cost_at([mark, wall, unknown]).tolist() == [
        FREE_SPACE, LETHAL_OBSTACLE, NO_INFORMATION]


# --------------------------------------------------------------------------- global_planner


def test_use_dijkstra_false_searches_with_astar_fewer_cells_same_cost():
    """GlobalPlanner ``use_dijkstra``: false plans with A*, which on an open map settles
    far fewer cells than Dijkstra; navexec's A* is exact, so the path costs the same."""
    cm = Costmap2D(np.zeros((100, 100), np.uint8), 0.05, (0.0, 0.0), "map")
    start, goal = (0.525, 0.525, 0.0), (4.025, 2.025, 0.0)
    plans = {}
    for value in ("true", "false"):
        section = parse_profile_text(f"GlobalPlanner: {{use_dijkstra: {value}}}\n")
        planner = GlobalPlanner.from_section(section.nav.global_planner)
        plans[value] = planner.make_plan(cm, start, goal)
    dijkstra, astar = plans["true"], plans["false"]
    assert dijkstra.found and astar.found
    assert (dijkstra.planner, astar.planner) == ("dijkstra", "astar")
    assert astar.cost == pytest.approx(dijkstra.cost, rel=1e-12)
    # 70 cells east and 30 north: 30 diagonal + 40 straight steps of 50 each
    assert dijkstra.cost == pytest.approx(50.0 * (40 + 30 * math.sqrt(2.0)))
    assert astar.expansions < dijkstra.expansions / 3


def _forward_headings(xy: np.ndarray, window: int) -> np.ndarray:
    """global_planner's OrientationFilter, FORWARD: ``setAngleBasedOnPositionDerivative``
    (from point i - window to i + window, clipped) on every point but the goal."""
    n = len(xy)
    out = np.empty(n)
    for i in range(n):
        a, b = xy[max(0, i - window)], xy[min(n - 1, i + window)]
        out[i] = math.atan2(b[1] - a[1], b[0] - a[0])
    return out


def test_orientation_window_size_widens_the_heading_change_at_a_bend():
    """GlobalPlanner ``orientation_window_size`` (orientation_mode 1, forward): each
    heading is the direction from the point ``window`` before to the one ``window``
    after, so at a bend from diagonal to straight a larger window spreads the turn over
    more points (2·window − 1 of them, between the two headings). Mode 2 (interpolate)
    does not use the window, as in ROS."""
    cm = Costmap2D(np.zeros((100, 100), np.uint8), 0.05, (0.0, 0.0), "map")
    start, goal = (0.525, 0.525, 0.0), (4.025, 2.025, 0.0)

    def plan(mode: int, window: int) -> np.ndarray:
        profile = parse_profile_text(
            f"GlobalPlanner: {{orientation_mode: {mode}, orientation_window_size: {window}}}\n"
        )
        assert profile.nav.global_planner["orientation_window_size"] == window
        result = GlobalPlanner.from_section(profile.nav.global_planner).make_plan(cm, start, goal)
        assert result.found
        return result.path

    narrow, wide = plan(1, 1), plan(1, 4)
    np.testing.assert_array_equal(narrow[:, :2], wide[:, :2])  # the same cells
    for path, window in ((narrow, 1), (wide, 4)):
        want = _forward_headings(path[:, :2], window)
        np.testing.assert_allclose(path[:-1, 2], want[:-1], atol=1e-12)
        assert path[-1, 2] == 0.0  # the goal's heading
        between = (path[:-1, 2] > 1e-9) & (path[:-1, 2] < math.pi / 4 - 1e-9)
        assert between.sum() == 2 * window - 1
    np.testing.assert_array_equal(plan(2, 1)[:, 2], plan(2, 4)[:, 2])


# --------------------------------------------------------------------------- DWAPlannerROS


def test_theta_stopped_vel_decides_when_the_robot_counts_as_stopped_at_the_goal(with_params):
    """DWAPlannerROS ``theta_stopped_vel``: the stop-and-rotate at the goal decelerates
    while ``|ω| > theta_stopped_vel`` and turns in place once below; and the goal is
    reached only when stopped. The robot turns at 0.15 rad/s on the goal position."""
    cm = dwa_costmap()
    plan = line_plan((-1.0, 0.0), (0.0, 0.0))
    goal = Pose2D(0.0, 0.0, 0.6)
    dt = 1.0 / REF_PROFILE.nav.dwa["controller_frequency"]
    acc = REF_PROFILE.nav.dwa["acc_lim_th"]

    strict = DWAPlanner.from_profile(with_params("DWAPlannerROS: {theta_stopped_vel: 0.1}\n"))
    loose = DWAPlanner.from_profile(with_params("DWAPlannerROS: {theta_stopped_vel: 0.2}\n"))
    # 0.6 rad to turn: with 0.1 the robot is still moving, so it first brakes ω
    first = strict.compute((0.01, 0.0, 0.0), (0.0, 0.15), plan, cm, goal)
    assert first.state == "stopping"
    assert first.cmd == pytest.approx((0.0, 0.15 - acc * dt))
    # with 0.2 it counts as stopped and turns toward the goal heading at once
    turn = loose.compute((0.01, 0.0, 0.0), (0.0, 0.15), plan, cm, goal)
    assert turn.state == "rotating_to_goal"
    assert turn.cmd == pytest.approx((0.0, 0.15 + acc * dt))  # the acceleration window
    # on the goal heading, still turning at 0.15 rad/s: reached only with 0.2
    strict.reset()
    loose.reset()
    assert strict.compute((0.01, 0.0, 0.6), (0.0, 0.15), plan, cm, goal).state == "stopping"
    done = loose.compute((0.01, 0.0, 0.6), (0.0, 0.15), plan, cm, goal)
    assert done.state == "goal_reached" and done.goal_reached
    assert not strict.is_goal_reached((0.01, 0.0, 0.6), goal, (0.0, 0.15))
    assert loose.is_goal_reached((0.01, 0.0, 0.6), goal, (0.0, 0.15))


def test_oscillation_reset_angle_clears_the_flags_once_the_robot_has_turned_that_far(
    with_params,
):
    """DWAPlannerROS ``oscillation_reset_angle``: after reversing (the forward direction
    is locked), the flags are cleared by the first cycle whose pose has turned more
    than the angle from where the lock was set (``resetOscillationFlagsIfPossible``)."""
    open_cm = dwa_costmap()
    blocked = dwa_costmap((0.2, -1.0, 0.3, 1.0))  # a wall right in front
    plan = line_plan((0.0, 0.0), (1.9, 0.0))
    goal = Pose2D(1.9, 0.0, 0.0)
    locked_after: dict[float, list[bool]] = {}
    for angle in (0.2, 0.5):
        pl = DWAPlanner.from_profile(
            with_params(f"DWAPlannerROS: {{oscillation_reset_angle: {angle}}}\n"))
        assert pl.compute((0.0, 0.0, 0.0), (0.05, 0.0), plan, open_cm, goal).cmd[0] > 0
        back = pl.compute((0.0, 0.0, 0.0), (0.0, 0.0), plan, blocked, goal)
        assert back.cmd[0] < 0 and pl.oscillation_locked  # forward, then backward
        seen = []
        for heading in (0.1, 0.3, 0.6):  # turned in place, same plan
            res = pl.compute((0.0, 0.0, heading), (-0.01, 0.0), plan, open_cm, goal)
            seen.append(pl.oscillation_locked)
            if seen[-1]:
                assert (res.rejections == OSCILLATION).any()
        locked_after[angle] = seen
    assert locked_after[0.2] == [True, False, False]  # cleared by the 0.3 rad turn
    assert locked_after[0.5] == [True, True, False]  # only by the 0.6 rad one


def test_forward_point_distance_is_where_the_alignment_and_goal_front_critics_look(
    with_params,
):
    """DWAPlannerROS ``forward_point_distance``: the alignment critic scores the path
    distance, and goal_front the distance to the plan's end pushed out by that much
    (along robot -> end), at the point that far ahead of each trajectory's last pose.
    On open ground the grid distances are taxicab cell counts; 0 makes the alignment
    critic the path critic."""
    cm = dwa_costmap()
    pose = np.array([0.0, 0.1, 0.5])
    end = np.array([1.2, 0.0])
    plan = line_plan((-1.9, 0.0), end, 125)  # along y = 0
    bias_path = REF_PROFILE.nav.dwa["path_distance_bias"] * RES
    bias_goal = REF_PROFILE.nav.dwa["goal_distance_bias"] * RES
    spread = {}
    for fpd in (0.0, 0.325, 0.6):
        pl = DWAPlanner.from_profile(
            with_params(f"DWAPlannerROS: {{forward_point_distance: {fpd}}}\n"))
        res = pl.compute(pose, (0.1, 0.0), plan, cm, Pose2D(*end, 0.0))
        assert res.state == "driving"
        idx, last = scored_ends(res)
        assert idx.size > 100
        fx = last[:, 0] + fpd * np.cos(last[:, 2])
        fy = last[:, 1] + fpd * np.sin(last[:, 2])
        alignment = bias_path * np.abs(cell(fy) - cell(0.0))
        np.testing.assert_allclose(res.costs["alignment"][idx], alignment, atol=1e-12)
        ang = math.atan2(end[1] - pose[1], end[0] - pose[0])
        tx, ty = end[0] + fpd * math.cos(ang), end[1] + fpd * math.sin(ang)
        front = bias_goal * (np.abs(cell(fx) - cell(tx)) + np.abs(cell(fy) - cell(ty)))
        np.testing.assert_allclose(res.costs["goal_front"][idx], front, atol=1e-12)
        gap = np.abs(res.costs["alignment"][idx] - res.costs["path"][idx]).max()
        spread[fpd] = gap
    assert spread[0.0] == 0.0 and spread[0.325] > 0.0 and spread[0.6] > spread[0.325]


def test_cheat_factor_switches_the_alignment_costs_off_nearer_the_goal(with_params):
    """DWAPlannerROS ``cheat_factor``: the alignment critic is switched off within
    ``forward_point_distance · sqrt(cheat_factor)`` of the plan's end (dwa_planner.cpp:
    ``sq_dist > fpd² · cheat_factor``). fpd 0.325: 0.325 m with 1, 0.65 m with 4."""
    cm = dwa_costmap()
    plan = line_plan((-1.5, 0.0), (0.5, 0.0))
    goal = Pose2D(0.5, 0.0, 0.0)
    on: dict[tuple[float, float], bool] = {}
    for factor in (1.0, 4.0):
        profile = with_params(f"DWAPlannerROS: {{cheat_factor: {factor}}}\n")
        for distance in (0.5, 0.7):
            pl = DWAPlanner.from_profile(profile)
            res = pl.compute((0.5 - distance, 0.0, 0.0), (0.1, 0.0), plan, cm, goal)
            assert res.state == "driving"
            on[factor, distance] = "alignment" in res.costs
            if on[factor, distance]:
                assert res.costs["alignment"].max() > 0.0
            assert "goal_front" in res.costs  # only the alignment critic is switched
    assert on == {(1.0, 0.5): True, (1.0, 0.7): True, (4.0, 0.5): False, (4.0, 0.7): True}


def test_footprint_bulge_loosens_the_obstacle_cost_bound_not_the_collision_test(with_params):
    """DWAPlannerROS ``footprint_bulge`` (navexec): how far the footprint checker's
    circle cover may overhang the footprint. The collision test is exact whatever the
    bulge; the obstacle cost is an upper bound of ROS's (the largest costmap value
    under the footprint) that a larger bulge makes looser, so a trajectory passing a
    wall pays more with it."""
    cm = dwa_costmap((-1.0, 0.8, 2.0, 0.9))  # a wall along x, 0.8 m to the left
    plan = line_plan((0.0, 0.0), (1.9, 0.0))
    goal = Pose2D(1.9, 0.0, 0.0)
    base = "DWAPlannerROS: {{footprint_bulge: {}, plan_relative_obstacle_cost: false}}\n"
    tight = DWAPlanner.from_profile(with_params(base.format(0.04)))
    loose = DWAPlanner.from_profile(with_params(base.format(0.15)))
    assert (tight.checker.cover.bulge, loose.checker.cover.bulge) == (0.04, 0.15)

    # single poses sliding toward the wall (the last ones touch it)
    ys = np.linspace(0.0, 0.5, 21)
    poses = np.column_stack([np.zeros_like(ys), ys, np.zeros_like(ys)])
    tight.checker.prepare(cm)
    loose.checker.prepare(cm)
    c_tight, c_loose = tight.checker.costs(poses), loose.checker.costs(poses)
    np.testing.assert_array_equal(c_tight < 0, c_loose < 0)  # the same collisions
    assert (c_tight < 0).any() and (c_tight >= 0).sum() >= 10
    for pose, a, b in zip(poses, c_tight, c_loose, strict=True):
        if a < 0:
            continue
        cells = fpt.rasterise(fpt.transform(tight.footprint, pose), cm)
        ros = float(cm.data[cells[:, 1], cells[:, 0]].max())
        assert ros <= a <= b  # both bound ROS's cost; the larger bulge is looser
        if a < 253:
            assert b > a

    # the same control cycle: the same samples rejected, dearer obstacle costs
    r_tight = tight.compute((0.0, 0.0, 0.0), (0.1, 0.0), plan, cm, goal)
    r_loose = loose.compute((0.0, 0.0, 0.0), (0.1, 0.0), plan, cm, goal)
    np.testing.assert_array_equal(r_tight.rejections, r_loose.rejections)
    ok = r_tight.rejections == SCORED
    assert ok.sum() > 100
    assert r_loose.costs["obstacle"][ok].sum() > 1.2 * r_tight.costs["obstacle"][ok].sum()
    # turning toward the wall, some samples hit it: the same ones with either bulge
    r_tight = tight.compute((0.0, 0.2, 0.4), (0.2, 0.3), plan, cm, goal)
    r_loose = loose.compute((0.0, 0.2, 0.4), (0.2, 0.3), plan, cm, goal)
    assert (r_tight.rejections == COLLISION).sum() > 10
    np.testing.assert_array_equal(r_tight.rejections, r_loose.rejections)


# --------------------------------------------------------------------------- amcl


def test_likelihood_field_from_occupied_scores_end_points_inside_a_block_as_hits():
    """amcl ``likelihood_field_from`` (navexec): 'occupied' (ROS) measures the field
    from every occupied cell, so a particle whose beams end inside a solid block weighs
    as much as the true pose whose beams end on its face; 'surface' (navexec's default)
    measures from the cells touching free space, so that particle weighs less."""
    data = np.full((40, 40), FREE, dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    data[25:30, 10:15] = OCCUPIED  # a solid 0.5 m block at x 0.0 .. 0.5, y 0.5 .. 1.0
    grid = OccupancyGrid(data, 0.1, (-1.0, -2.0, 0.0))
    # beams from base_link to (0.55, -0.1 .. 0.1): from (-0.5, 0.75) they end on the
    # block's face (x 0.05); from 0.2 m further on, two cells inside it
    ends = np.column_stack([np.full(5, 0.55), np.linspace(-0.1, 0.1, 5)])
    scan = LaserScan(0.0, np.arctan2(ends[:, 1], ends[:, 0]), np.hypot(*ends.T),
                     frame_id="base_link", range_max=12.0)
    particles = np.array([[-0.5, 0.75, 0.0], [-0.3, 0.75, 0.0]])
    weights = {}
    for source in ("surface", "occupied"):
        profile = parse_profile_text(f"amcl: {{likelihood_field_from: {source}}}\n")
        params = AmclParams.from_section(profile.nav.amcl)
        assert params.likelihood_field_from == source
        amcl = AmclFilter(grid, params)
        beams = amcl.beams_of(scan)
        assert len(beams) == 5
        weights[source] = amcl.field.weights(particles, beams)
    p = AmclParams()
    hit = 1.0 + 5 * (p.laser_z_hit + p.laser_z_rand / 12.0) ** 3  # every z = 0
    assert weights["occupied"] == pytest.approx([hit, hit], rel=1e-5)
    assert weights["surface"][0] == pytest.approx(hit, rel=1e-5)
    assert weights["surface"][1] < 0.9 * weights["surface"][0]


# --------------------------------------------------------------------------- move_base


class _NoCommand:
    """A controller that never finds a valid command (FollowPath's stub)."""

    def __init__(self) -> None:
        self.dwa = SimpleNamespace(reset=lambda: None)
        self.events: list = []
        self.display_path = None

    def reset(self) -> None:
        pass

    def resume(self, pause: float) -> None:
        pass

    def set_path(self, path, pose, costmap, now) -> None:
        pass

    def no_command_for(self, seconds: float, now: float, why: str) -> bool:
        return False

    def step(self, now, pose, odo, m2o, goal, local) -> ControlStep:
        return ControlStep((0.0, 0.0), "dwa", "no valid command: x", reason="x")


def _follow(patience: float):
    from tests.test_follow_path import _setup

    node, _, bb, m = _setup(_NoCommand(), controller_patience=patience, progress_time=0.0)
    return node, bb, m


def _fails_at(patience: float) -> tuple[float, str]:
    node, bb, m = _follow(patience)
    for now in np.arange(0.0, 30.0, 0.5):
        bb.now = float(now)
        node.tick_once()
        if node.status == Status.FAILURE:
            return float(now), m.reason
        assert node.status == Status.RUNNING
    raise AssertionError("FollowPath never gave up")


def test_controller_patience_is_how_long_follow_path_waits_for_a_valid_command():
    """move_base ``controller_patience``: FollowPath fails (recovery takes over) once no
    valid command has come for more than that many seconds, not before (ticks every
    0.5 s from 0 s)."""
    assert _fails_at(5.0) == (5.5, "no valid command for 5 s: x")
    assert _fails_at(8.0) == (8.5, "no valid command for 8 s: x")


def test_the_tree_gives_follow_path_move_base_controller_patience(tmp_path):
    """move_base ``controller_patience`` reaches the mission tree's FollowPath."""
    mission = tmp_path / "mission.yaml"
    mission.write_text("mission: m\nsteps:\n  - goto: {pose: [2.0, 1.5, 0.0]}\n")
    params = tmp_path / "move_base.yaml"
    params.write_text("move_base: {controller_patience: 7.5}\n")
    profile = load_config([REFERENCE, params])
    assert profile.nav.move_base.controller_patience == 7.5
    tree = describe_mission(load_mission(mission), profile)
    node = next(n for n in tree.iterate() if isinstance(n, FollowPath))
    assert node.controller_patience == 7.5


def test_recovery_namespaces_hold_each_recoverys_own_parameters(tmp_path):
    """move_base ``recovery_namespaces`` (navexec, internal): the loader gathers each
    recovery behaviour's namespace (``move_base/<name>/...``) there, and the tree's
    ClearCostmapRecovery of that name clears with its ``reset_distance``."""
    params = tmp_path / "move_base.yaml"
    params.write_text(textwrap.dedent("""\
        move_base:
          recovery_behaviors:
            - {name: conservative_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
          conservative_reset: {reset_distance: 2.0}
        """))
    profile = load_config([REFERENCE, params])
    assert profile.nav.move_base.recovery_namespaces["conservative_reset"].reset_distance == 2.0
    mission = tmp_path / "mission.yaml"
    mission.write_text("mission: m\nsteps:\n  - goto: {pose: [2.0, 1.5, 0.0]}\n")
    tree = describe_mission(load_mission(mission), profile)
    rr = next(n for n in tree.iterate() if isinstance(n, RecoveryRoundRobin))
    clears = [c for c in rr.children if isinstance(c, ClearCostmapRecovery)]
    assert [(c.name, c.action.radius) for c in clears] == [("conservative_reset", 2.0)]
