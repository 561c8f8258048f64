"""roslaunch XML files as parameter files: the amcl and move_base nodes' parameters."""

from __future__ import annotations

import logging
import textwrap
from pathlib import Path

import pytest

from navexec.nav_stack.config import load_config, load_ros_params
from navexec.nav_stack.config.launch_xml import is_launch_file, read_launch, roslaunch_value
from navexec.nav_stack.errors import ConfigError

AMCL_LAUNCH = """\
<launch>
  <!-- Arguments -->
  <arg name="scan_topic"     default="scan"/>
  <arg name="initial_pose_x" default="1.5"/>
  <arg name="beams"          value="60"/>
  <node pkg="amcl" type="amcl" name="amcl">
    <param name="min_particles"   value="500"/>
    <param name="kld_err"         value="0.02"/>
    <param name="initial_pose_x"  value="$(arg initial_pose_x)"/>
    <param name="laser_max_beams" value="$(arg beams)"/>
    <param name="odom_model_type" value="diff"/>
    <param name="tf_broadcast"    value="false"/>
    <param name="laser_z_hit"     type="double" value="1"/>
    <remap from="scan" to="$(arg scan_topic)"/>
  </node>
</launch>
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_amcl_params_load_typed_as_rosparam_with_their_lines(tmp_path):
    path = write(tmp_path, "amcl.launch", AMCL_LAUNCH)
    got = read_launch(path)
    (doc,) = got.docs
    amcl = doc.data["amcl"]
    assert amcl["min_particles"] == 500 and isinstance(amcl["min_particles"], int)
    assert amcl["kld_err"] == 0.02
    assert amcl["initial_pose_x"] == 1.5  # $(arg) from the default
    assert amcl["laser_max_beams"] == 60  # $(arg) from a value
    assert amcl["odom_model_type"] == "diff"
    assert amcl["tf_broadcast"] is False
    assert amcl["laser_z_hit"] == 1.0 and isinstance(amcl["laser_z_hit"], float)
    assert doc.lines[("amcl", "kld_err")] == 8
    assert got.warnings == []  # the remap is scan -> scan
    nav = load_ros_params(path)
    assert nav.amcl.min_particles == 500 and nav.amcl.laser_max_beams == 60
    assert nav.amcl.initial_pose_x == 1.5 and nav.amcl.tf_broadcast is False


def test_args_given_by_the_caller_win_over_defaults(tmp_path):
    path = write(tmp_path, "amcl.launch", AMCL_LAUNCH)
    (doc,) = read_launch(path, args={"initial_pose_x": "-2"}).docs
    assert doc.data["amcl"]["initial_pose_x"] == -2


def test_rosparam_values_are_typed_like_roslaunch():
    assert roslaunch_value("3") == 3
    assert roslaunch_value("3.0") == 3.0
    assert roslaunch_value("1e-5") == 1e-5
    assert roslaunch_value("True") is True
    assert roslaunch_value("base_link") == "base_link"
    assert roslaunch_value("3", "str") == "3"
    assert roslaunch_value("0", "bool") is False
    assert roslaunch_value("[1, 2]", "yaml") == [1, 2]
    with pytest.raises(ValueError, match="not an int"):
        roslaunch_value("2.5", "int")


def test_a_bad_value_names_its_line_through_the_loader(tmp_path):
    path = write(tmp_path, "amcl.launch", """\
        <launch>
          <node pkg="amcl" type="amcl" name="amcl">
            <param name="kld_err" value="1.5"/>
          </node>
        </launch>
        """)
    with pytest.raises(ConfigError) as exc:
        load_ros_params(path)
    assert exc.value.problems == ["amcl.kld_err: must be in (0, 1), got 1.5 (line 3)"]


def test_move_base_slash_names_and_rosparam_files_reach_their_sections(tmp_path):
    write(tmp_path, "common.yaml", "inflation_radius: 0.4\nfootprint: [[0.1, 0.1], "
                                   "[0.1, -0.1], [-0.1, -0.1], [-0.1, 0.1]]\n")
    write(tmp_path, "dwa.yaml", "DWAPlannerROS:\n  max_vel_x: 0.3\n  sim_time: 2.0\n")
    path = write(tmp_path, "move_base.launch", """\
        <launch>
          <arg name="forward_only" default="true"/>
          <node pkg="move_base" type="move_base" name="move_base">
            <param name="base_local_planner" value="dwa_local_planner/DWAPlannerROS"/>
            <rosparam file="common.yaml" command="load" ns="global_costmap"/>
            <rosparam file="common.yaml" command="load" ns="local_costmap"/>
            <rosparam file="dwa.yaml" command="load"/>
            <rosparam>
              planner_frequency: 2.0
            </rosparam>
            <param name="DWAPlannerROS/min_vel_x" value="0.0" if="$(arg forward_only)"/>
            <param name="DWAPlannerROS/sim_time" value="9.0" unless="$(arg forward_only)"/>
            <param name="local_costmap/width" value="5"/>
          </node>
        </launch>
        """)
    nav = load_ros_params(path)
    assert nav.move_base.base_local_planner == "dwa_local_planner/DWAPlannerROS"
    assert nav.move_base.planner_frequency == 2.0
    assert nav.global_costmap.inflation_radius == 0.4
    assert nav.local_costmap.inflation_radius == 0.4 and nav.local_costmap.width == 5
    assert nav.dwa.max_vel_x == 0.3 and nav.dwa.min_vel_x == 0.0 and nav.dwa.sim_time == 2.0


def test_malformed_xml_names_the_file_and_line(tmp_path):
    path = write(tmp_path, "amcl.launch", """\
        <launch>
          <node pkg="amcl" type="amcl" name="amcl">
            <param name="kld_err" value="0.02">
          </node>
        </launch>
        """)
    with pytest.raises(ConfigError) as exc:
        load_config([path])
    (problem,) = exc.value.problems
    assert problem.startswith("XML syntax error at line 4")
    assert str(path) in str(exc.value)


def test_an_undeclared_arg_is_an_error_at_its_line(tmp_path):
    path = write(tmp_path, "amcl.launch", """\
        <launch>
          <node pkg="amcl" type="amcl" name="amcl">
            <param name="initial_pose_x" value="$(arg x)"/>
          </node>
        </launch>
        """)
    with pytest.raises(ConfigError) as exc:
        read_launch(path)
    (problem,) = exc.value.problems
    assert problem.startswith("line 3: <param>:") and "$(arg x) is not declared" in problem


def test_find_is_refused_where_its_value_is_needed(tmp_path):
    path = write(tmp_path, "move_base.launch", """\
        <launch>
          <node pkg="move_base" type="move_base" name="move_base">
            <rosparam file="$(find my_robot)/param/dwa.yaml" command="load"/>
          </node>
        </launch>
        """)
    with pytest.raises(ConfigError, match=r"line 3: .*\$\(find \.\.\.\) is not supported"):
        read_launch(path)


def test_the_root_must_be_launch(tmp_path):
    path = write(tmp_path, "x.xml", "<robot name='r'/>\n")
    with pytest.raises(ConfigError, match="root element must be <launch>"):
        read_launch(path)


def test_a_node_navexec_does_not_run_is_reported_not_loaded(tmp_path, caplog):
    path = write(tmp_path, "nav.launch", """\
        <launch>
          <node pkg="map_server" type="map_server" name="map_server" args="map.yaml">
            <param name="frame_id" value="map"/>
          </node>
          <param name="use_sim_time" value="true"/>
          <include file="$(find turtlebot3_bringup)/launch/remote.launch"/>
          <node pkg="amcl" type="amcl" name="amcl">
            <param name="min_particles" value="200"/>
            <param name="laser_min_rnage" value="0.1"/>
          </node>
        </launch>
        """)
    with caplog.at_level(logging.WARNING, logger="navexec.nav_stack.config"):
        nav = load_ros_params(path)
    assert nav.amcl.min_particles == 200
    text = "\n".join(nav.warnings)
    assert "map_server: not loaded: node 'map_server' (pkg map_server)" in text
    assert "frame_id" in text and "(line 2)" in text
    assert "use_sim_time: not loaded: not a parameter of an amcl or move_base node" in text
    assert "<include" in text and "not followed" in text
    # an unknown parameter of amcl: the same warning as in a YAML file
    assert ("amcl.laser_min_rnage: unknown key (did you mean 'laser_min_range'?) (line 9)"
            in nav.warnings)
    assert caplog.records  # logged as YAML files' warnings are


def test_launch_file_names():
    assert is_launch_file("amcl.launch") and is_launch_file("a/amcl.launch.xml")
    assert is_launch_file("nav.XML") and not is_launch_file("amcl.yaml")
