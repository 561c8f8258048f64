"""A second robot: the TurtleBot3 Burger from its own ROS 1 files, loaded as they are.

``missions/robots/turtlebot3_burger.yaml`` is the robot (geometry, kinematics, sensors)
and lists the TurtleBot3's navigation files in ``ros_params``; these tests check that
the values of those files reach the profile, that the simulator's twin drives with the
Burger's kinematics, and that the reference tour's first legs succeed with it.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from navexec import missions
from navexec.executive.runner import RunOptions, run
from navexec.hardware.plc.factory import twin_from_profile
from navexec.nav_stack.config import load_config, load_profile, parse_profile_text
from navexec.nav_stack.controller.lineup import LineUpController
from navexec.nav_stack.dwa.planner import DWAPlanner
from navexec.nav_stack.errors import ConfigError

BURGER = missions.path("robots", "turtlebot3_burger.yaml")
TB3 = missions.path("robots", "turtlebot3_burger")
ROS_FILES = [TB3 / name for name in (
    "costmap_common_params_burger.yaml", "global_costmap_params.yaml",
    "local_costmap_params.yaml", "dwa_local_planner_params_burger.yaml",
    "move_base_params.yaml", "amcl.launch")]
FOOTPRINT = [[-0.105, -0.105], [-0.105, 0.105], [0.041, 0.105], [0.041, -0.105]]


@pytest.fixture(scope="module")
def burger():
    return load_profile(BURGER)


def test_the_turtlebot3_files_reach_the_profile(burger):
    nav = burger.nav
    assert nav.dwa.max_vel_x == 0.22 and nav.dwa.min_vel_x == -0.22
    assert nav.dwa.max_vel_theta == 2.75 and nav.dwa.min_vel_theta == 1.37
    assert nav.dwa.sim_time == 1.5 and nav.dwa.yaw_goal_tolerance == 0.17
    assert nav.dwa.vy_samples == 1  # the file's 0, taken as 1 as dwa_local_planner does
    assert any("vy_samples: 0 is taken as 1" in w for w in burger.warnings)
    for costmap in (nav.global_costmap, nav.local_costmap):
        assert costmap.inflation_radius == 1.0 and costmap.cost_scaling_factor == 3.0
        assert np.allclose(costmap.footprint_array(), FOOTPRINT)
        assert costmap.obstacle_layer.scan.obstacle_range == 3.0
    assert nav.local_costmap.width == 3.0 and not nav.local_costmap.static_map
    assert nav.global_costmap.static_map
    # AMCL from the <param> tags of amcl.launch, $(arg initial_pose_x) resolved
    amcl = nav.amcl
    assert (amcl.min_particles, amcl.max_particles, amcl.laser_max_beams) == (500, 3000, 180)
    assert amcl.kld_err == 0.02 and amcl.laser_max_range == 3.5 and amcl.laser_z_rand == 0.5
    assert amcl.odom_model_type == "diff" and amcl.initial_pose_x == 0.0
    assert nav.move_base.planner_frequency == 5.0 and nav.move_base.oscillation_timeout == 10
    assert nav.dwa.controller_frequency == 10.0
    assert burger.sources == (str(BURGER), *map(str, ROS_FILES))


def test_ros_params_is_the_same_as_listing_the_files(tmp_path, burger):
    text = BURGER.read_text()
    start = text.index("ros_params:")
    end = text.index("\nrobot:")
    bare = tmp_path / "burger.yaml"
    bare.write_text(text[:start] + text[end:])
    listed = load_config([bare, *ROS_FILES])
    assert listed.to_dict() == burger.to_dict()


def test_the_warnings_are_true_and_name_their_file(burger):
    text = "\n".join(burger.warnings)
    for key in ("robot_base_frame", "publish_frequency", "transform_tolerance",
                "publish_traj_pc", "laser_z_short", "base_frame_id", "scan.sensor_frame",
                "scan.topic", "gui_publish_rate"):
        assert f"{key}: not supported" in text, key
    assert "amcl.launch, line 43" in text  # base_frame_id's <param>
    # navexec honours the rest: no warning about the velocities, AMCL's filter, ...
    for key in ("max_vel_x", "min_particles", "inflation_radius", "planner_frequency"):
        assert f".{key}:" not in text, key


def test_the_twin_drives_with_the_burgers_kinematics(burger):
    twin = twin_from_profile(burger)
    assert twin.wheel_base == 0.160
    assert twin.scaling_factor == pytest.approx(math.pi * 0.066 / 4096, rel=1e-4)
    assert twin.wheel_max_vel == 0.22 and twin.wheel_acc == 2.5
    # wheels at their limit turn the robot at DWA's max_vel_theta
    assert 2 * twin.wheel_max_vel / twin.wheel_base == pytest.approx(
        burger.nav.dwa.max_vel_theta)


def test_the_straight_drive_keeps_to_the_robots_top_speed(burger):
    ctl = LineUpController(DWAPlanner.from_profile(burger), None, burger.footprint)
    assert ctl.speed == 0.22  # navexec.line_up.speed 0.25 is more than the Burger can
    # its tight-passage threshold is the Burger's half width plus the margin
    assert ctl.tight == pytest.approx(0.105 + 0.12)


def test_ros_params_are_relative_to_the_profile_and_checked(tmp_path):
    (tmp_path / "ros").mkdir()
    (tmp_path / "ros" / "dwa_local_planner_params.yaml").write_text(
        "DWAPlannerROS:\n  max_vel_x: 0.4\n")
    robot = tmp_path / "robot.yaml"
    robot.write_text("ros_params: [ros/dwa_local_planner_params.yaml]\n"
                     "robot: {name: small}\n")
    assert load_profile(robot).nav.dwa.max_vel_x == 0.4

    robot.write_text("ros_params: [ros/missing.yaml, 3]\n")
    with pytest.raises(ConfigError) as exc:
        load_profile(robot)
    text = "\n".join(exc.value.problems)
    assert "missing.yaml" in text and "file not found" in text
    assert "ros_params[1]: must be a file path, got 3 (int) (line 1)" in text

    robot.write_text("ros_params: [robot.yaml]\n")
    with pytest.raises(ConfigError, match="names itself"):
        load_profile(robot)

    with pytest.raises(ConfigError, match="only a profile file may list ROS parameter"):
        parse_profile_text(textwrap.dedent("ros_params: [a.yaml]\n"))


# -- the reference tour with the Burger ------------------------------------------------


def _first_legs(tmp_path: Path, legs: int) -> Path:
    """The reference mission, ending after its first ``legs`` legs."""
    text = missions.path("reference.yaml").read_text()
    text = text.replace("world: worlds/lab/lab.yaml",
                        f"world: {missions.path('worlds', 'lab', 'lab.yaml')}")
    text = text.replace("until: return_to_start", f"until: legs\n      legs: {legs}")
    path = tmp_path / "reference_first_legs.yaml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_sim_all_copies_the_profile_with_its_ros_files_still_found(tmp_path, burger):
    """``navexec sim all`` writes the profile elsewhere (its devices pointed at the
    twins); the ROS files it lists must still be the Burger's."""
    from navexec.executive.commands.sim_all_cmd import write_profile

    out = tmp_path / "elsewhere" / "robot.yaml"
    out.parent.mkdir()
    write_profile(BURGER, out, "127.0.0.2", "/dev/pts/9", "http://127.0.0.1:9/cam")
    copy = load_profile(out)
    assert copy.nav.dwa.max_vel_x == burger.nav.dwa.max_vel_x == 0.22
    assert copy.plc.ip == "127.0.0.2"


def test_the_reference_tour_with_the_burger(tmp_path, burger):
    """Localise from the floor code, take the goal a person shows, drive to it and on to
    the goal its floor code gives: about 45 s simulated, 18 s of wall time on this
    project's 2-core machine (the whole tour, 4 legs: 155 s simulated, 75 s wall, by
    `navexec run --robot missions/robots/turtlebot3_burger.yaml`)."""
    res = run(RunOptions(mission=_first_legs(tmp_path, 2), robot=BURGER, progress=False))
    s = res.summary
    assert s["success"], s["reason"]
    assert s["collisions"] == 0 and s["min_clearance_m"] > 0.0
    assert len(s["legs"]) == 2
    xy_tol, yaw_tol = burger.nav.dwa.xy_goal_tolerance, burger.nav.dwa.yaw_goal_tolerance
    for leg in s["legs"]:
        assert leg["reached"]
        assert leg["error_xy_m"] <= xy_tol + 1e-9 and leg["error_yaw_rad"] <= yaw_tol + 1e-9
        ex, eyaw = leg["true_error"]
        assert ex <= xy_tol and eyaw <= yaw_tol, leg
    # the simulator drove the Burger's body: the twin's wheel base and footprint
    assert res.robot.twin.wheel_base == 0.160
    assert np.allclose(res.robot.footprint, FOOTPRINT)
