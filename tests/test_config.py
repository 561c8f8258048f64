"""Robot profile and ROS parameter files: loading, defaults, checks and messages."""

from __future__ import annotations

import copy
import json
import logging
import math
import pickle
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import navexec.executive.cli as cli
from navexec.nav_stack.config import (
    ROS_SECTIONS,
    load_config,
    load_profile,
    load_ros_params,
    merge,
    param_table,
    parse_footprint_string,
    parse_profile,
    parse_profile_text,
    ros,
)
from navexec.nav_stack.config import profile as profile_mod
from navexec.nav_stack.config.schema import Group
from navexec.nav_stack.errors import ConfigError, InputError

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
REFERENCE_PARAMS = DATA / "reference_params.yaml"
REFERENCE_PROFILE = ROOT / "missions" / "robots" / "reference.yaml"
SPLIT = DATA / "ros_params"

FOOTPRINT = [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
             [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
             [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
             [-0.662, 0.115], [-0.662, 0.32]]


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def problems_of(excinfo: pytest.ExceptionInfo[ConfigError]) -> list[str]:
    return list(excinfo.value.problems)


def warned(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


# --------------------------------------------------------------------------- reference


#: What the robot's file sets that navexec does not honour (each a "not supported").
REFERENCE_PARAMS_UNSUPPORTED = {
    "global_costmap.publish_frequency", "local_costmap.publish_frequency",
    "amcl.transform_tolerance", "amcl.gui_publish_rate",
    "costmap_common.laser_scan_sensor.topic", "global_costmap.rolling_window",
}


def test_reference_params_loads_warning_only_what_navexec_does_not_do(caplog):
    caplog.set_level(logging.WARNING)
    p = load_profile(REFERENCE_PARAMS)
    assert all(": not supported: " in w for w in p.warnings), p.warnings
    assert {w.split(": ")[0] for w in p.warnings} == REFERENCE_PARAMS_UNSUPPORTED
    assert len(warned(caplog)) == len(REFERENCE_PARAMS_UNSUPPORTED)
    assert p.nav.dwa.sim_time == 4.0
    assert p.nav["DWAPlannerROS"]["vth_samples"] == 40
    assert p.nav.dwa.acc_lim_th == 0.7
    assert p.nav.amcl.max_particles == 5000
    assert p.nav.amcl.odom_model_type == "diff-corrected"
    assert p.nav.global_planner.neutral_cost == 55
    assert isinstance(p.nav.global_planner.neutral_cost, int)
    assert p.footprint.shape == (14, 2)
    np.testing.assert_array_equal(p.footprint, np.array(FOOTPRINT))
    assert p.lidar.mount.rotation_xyzw == (0.0, 0.0, 1.0, 0.0)
    assert p.lidar.mount.translation == (0.0958, 0.0, 0.0742)
    assert p.camera.robot_axis_pixel == (320.0, 258.0)
    assert p.sources == (str(REFERENCE_PARAMS),)


def test_reference_params_costmaps_resolve_common_into_both():
    nav = load_ros_params(REFERENCE_PARAMS)
    g, loc = nav.global_costmap, nav.local_costmap
    assert (g.global_frame, loc.global_frame) == ("map", "odom")
    assert (g.resolution, loc.resolution) == (0.05, 0.025)
    assert g.inflation_radius == loc.inflation_radius == 1.0
    assert g.inflation_layer.cost_scaling_factor == loc.inflation_layer.cost_scaling_factor == 6.0
    np.testing.assert_array_equal(loc.footprint_array(), np.array(FOOTPRINT))
    # static_map gives the global costmap a static layer (pre-Hydro rules), not the local one.
    assert list(g.layers()) == ["static_layer", "obstacle_layer", "inflation_layer"]
    assert list(loc.layers()) == ["obstacle_layer", "inflation_layer"]
    assert g.static_layer.track_unknown_space is True
    src = loc.sources()["laser_scan_sensor"]
    assert src.topic == "/LiDAR/LD06"
    assert src.data_type == "LaserScan"
    assert (src.obstacle_range, src.raytrace_range) == (4.0, 4.0)
    assert src.clearing is True


def test_shipped_profile_equals_reference_params(caplog):
    caplog.set_level(logging.WARNING)
    shipped = load_profile(REFERENCE_PROFILE)
    assert shipped.warnings == ()
    assert warned(caplog) == []
    ref = load_profile(REFERENCE_PARAMS)
    # The shipped profile is the robot's file plus navexec's documented extensions,
    # each of which keeps ROS's behaviour at its default (off, or one return marks).
    extensions = {"plan_relative_obstacle_cost": (True, False),
                  "marking_confirmations": (3, 1), "goal_aim": (0.6, 1.0),
                  "short_horizon_retries": (2, 0), "escape_margin": (0.06, 0.0),
                  "goal_rotation_check": ("heading_error", "sim_time")}

    def without(d, keys):
        if isinstance(d, dict):
            return {k: without(v, keys) for k, v in d.items() if k not in keys}
        return d

    def values_of(d, key):
        if isinstance(d, dict):
            return [v for k, v in d.items() if k == key] + [
                x for v in d.values() for x in values_of(v, key)]
        return []

    got, ref_d = shipped.to_dict(), ref.to_dict()
    # What navexec does not honour the shipped profile leaves out (its comment lists
    # it); the rolling window's size is the global costmap's, which is the map's.
    unused = {k.split(".")[-1] for k in REFERENCE_PARAMS_UNSUPPORTED} | {"width", "height"}
    got["navigation"], ref_d["navigation"] = (without(d["navigation"], unused)
                                              for d in (got, ref_d))
    # One ROS value differs on purpose: the map's walls go into the local costmap too
    # (static_map, see the profile's comment), which adds a static layer there.
    local, ref_local = got["navigation"]["local_costmap"], ref_d["navigation"]["local_costmap"]
    assert (local.pop("static_map"), ref_local.pop("static_map")) == (True, False)
    for section in (local, ref_local):
        section.pop("plugins", None)
        section.pop("static_layer", None)
    # navexec's move_base choices (the robot's file had no move_base section): replan at
    # 1 Hz, recover after 20 s without 0.2 m of progress.
    mb, ref_mb = got["navigation"]["move_base"], ref_d["navigation"]["move_base"]
    for key, pair in {"planner_frequency": (1.0, 0.0), "oscillation_timeout": (20.0, 0.0),
                      "oscillation_distance": (0.2, 0.5)}.items():
        assert (mb.pop(key), ref_mb.pop(key)) == pair, key
    for key, (shipped_value, ros_default) in extensions.items():
        assert set(values_of(got["navigation"], key)) == {shipped_value}, key
        assert set(values_of(ref_d["navigation"], key)) == {ros_default}, key
    # reference_params.yaml has no robot/plc sections: their defaults are the reference
    # robot, which the shipped profile writes out; so the whole profiles are equal.
    assert without(got, set(extensions)) == without(ref_d, set(extensions))
    assert shipped.robot.wheel_base == 0.54538
    assert shipped.robot.encoder_scaling_factor == pytest.approx(1.534e-5, rel=0, abs=1e-18)
    assert shipped.robot.limits.wheel_max_acc == 1.0
    assert shipped.plc.port == 851
    assert shipped.robot.is_set("wheel_base")


# --------------------------------------------------------------------------- defaults


@pytest.mark.parametrize("text", ["", "# nothing here\n", "\n\n"])
def test_an_empty_file_is_refused(tmp_path, text, capsys):
    """An empty file is the wrong file or a truncated one, not 'all defaults'."""
    path = write(tmp_path, "empty.yaml", text)
    with pytest.raises(ConfigError, match=r"holds nothing .*empty or only comments"):
        load_profile(path)
    assert cli.main(["config", "check", str(path)]) == 2
    assert "holds nothing" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["{}\n", "navigation: {}\n", "amcl:\n"])
def test_explicitly_empty_file_is_valid_and_gives_ros_defaults(tmp_path, caplog, text):
    caplog.set_level(logging.WARNING)
    p = load_profile(write(tmp_path, "empty.yaml", text))
    assert p.warnings == ()
    assert warned(caplog) == []
    nav = p.nav
    assert nav.dwa.sim_time == 1.7
    assert nav.dwa.sim_granularity == 0.025
    assert (nav.dwa.path_distance_bias, nav.dwa.goal_distance_bias) == (0.6, 0.8)
    assert nav.dwa.occdist_scale == 0.01
    assert nav.dwa.controller_frequency == 20.0
    assert nav.dwa.vx_samples == 3
    assert nav.global_planner.lethal_cost == 253
    assert nav.global_planner.neutral_cost == 50
    assert nav.global_planner.cost_factor == 3.0
    assert nav.global_planner.orientation_mode == 1
    assert nav.amcl.min_particles == 100
    assert nav.amcl.kld_err == 0.01
    assert nav.amcl.update_min_a == pytest.approx(math.pi / 6)
    assert nav.amcl.initial_cov_aa == pytest.approx((math.pi / 12) ** 2)
    assert nav.amcl.laser_model_type == "likelihood_field"
    assert nav.local_costmap.inflation_radius == 0.55
    assert nav.local_costmap.cost_scaling_factor == 10.0
    assert nav.local_costmap.resolution == 0.05
    assert nav.local_costmap.transform_tolerance == 0.3
    assert nav.local_costmap.robot_radius == 0.46
    assert nav.local_costmap.footprint == ()
    assert nav.local_costmap.footprint_array() is None
    assert nav.global_costmap.global_frame == "map"
    assert list(nav.global_costmap.layers()) == ["obstacle_layer", "inflation_layer"]
    assert nav.move_base.planner_patience == 5.0
    # robot, lidar, camera and plc default to the reference robot.
    np.testing.assert_array_equal(p.footprint, np.array(FOOTPRINT))
    assert p.robot.wheel_base == 0.54538
    assert p.lidar.baudrate == 230400
    assert p.plc.ams_net_id == "127.0.0.1.1.1"
    assert not p.nav.dwa.is_set("sim_time")


def _all_tables():
    yield from ((s, param_table(s)) for s in ROS_SECTIONS)
    yield from ros.LAYER_TABLES.items()
    yield "source", ros.SOURCE
    yield from profile_mod.PROFILE_TABLES.items()
    yield "lidar.mount", profile_mod.LIDAR["mount"].table
    yield "robot.limits", profile_mod.ROBOT["limits"].table


def test_every_default_passes_its_own_check():
    for section, table in _all_tables():
        for name, param in table.items():
            if isinstance(param, Group) or (name == "footprint" and section in ROS_SECTIONS):
                continue  # groups are checked on their own; [] is the costmap default
            assert param.convert(param.default) == param.default, f"{section}.{name}"
            assert param.doc, f"{section}.{name} has no meaning"


def test_exponent_only_numbers_are_numbers():
    p = parse_profile_text("robot:\n  encoder_scaling_factor: 1e-5\n")
    assert p.robot.encoder_scaling_factor == 1e-5


# --------------------------------------------------------------------------- warnings


def test_typo_key_warns_with_suggestion(tmp_path, caplog):
    caplog.set_level(logging.WARNING)
    path = write(tmp_path, "params.yaml", """\
        amcl:
          min_particles: 200
          laser_sigma_hitt: 0.05
        """)
    p = load_profile(path)
    expected = "amcl.laser_sigma_hitt: unknown key (did you mean 'laser_sigma_hit'?) (line 3)"
    assert p.warnings == (expected,)
    assert warned(caplog) == [f"{path}: {expected}"]
    assert p.nav.amcl.min_particles == 200
    assert p.nav.amcl.laser_sigma_hit == 0.2  # the typo did not set it


def test_typo_section_warns_with_suggestion():
    p = parse_profile_text("DWAPlanerROS:\n  sim_time: 2.0\nrobott: {}\n")
    assert p.warnings == (
        "DWAPlanerROS: unknown section (did you mean 'DWAPlannerROS'?) (line 1)",
        "robott: unknown section (did you mean 'robot'?) (line 3)",
    )
    assert p.nav.dwa.sim_time == 1.7


def test_typo_inside_profile_navigation_and_sub_namespaces():
    text = """\
        navigation:
          DWAPlannerROS:
            sim_tme: 2.0
          costmap_common:
            observation_sources: scan
            scan: {data_type: LaserScan, clearingg: true}
            inflation_layer: {inflation_radus: 0.3}
        """
    p = parse_profile_text(textwrap.dedent(text))
    assert p.warnings == (
        "navigation.DWAPlannerROS.sim_tme: unknown key (did you mean 'sim_time'?) (line 3)",
        # sub-namespaces are checked once the layers are known: obstacle layer first
        "navigation.costmap_common.scan.clearingg: unknown key (did you mean 'clearing'?) "
        "(line 6)",
        "navigation.costmap_common.inflation_layer.inflation_radus: unknown key "
        "(did you mean 'inflation_radius'?) (line 7)",
    )


def test_unknown_key_without_close_match_has_no_suggestion():
    p = parse_profile({"amcl": {"zzz": 1}})
    assert p.warnings == ("amcl.zzz: unknown key",)


def test_key_given_twice_warns():
    p = parse_profile_text("amcl:\n  kld_z: 0.9\n  kld_z: 0.95\n")
    assert p.warnings == ("amcl.kld_z: given twice (lines 2 and 3); the second value is used",)
    assert p.nav.amcl.kld_z == 0.95


def test_dwa_aliases_and_renamed_parameters():
    p = parse_profile({"DWAPlannerROS": {"acc_lim_theta": 0.9, "max_trans_vel": 0.4}})
    assert p.nav.dwa.acc_lim_th == 0.9  # dynamic_reconfigure's name: no warning
    assert p.nav.dwa.max_vel_trans == 0.4
    assert p.warnings == ("DWAPlannerROS.max_trans_vel: deprecated name, use 'max_vel_trans'",)
    p = parse_profile({"DWAPlannerROS": {"acc_lim_theta": 0.9, "acc_lim_th": 0.7}})
    assert p.nav.dwa.acc_lim_th == 0.7
    assert p.warnings == ("DWAPlannerROS.acc_lim_theta: ignored: 'acc_lim_th' is also given "
                          "and is used",)


# --------------------------------------------------------------------------- errors


def test_the_executive_section_sets_the_lock_wait_and_refuses_a_long_one(tmp_path):
    ref = load_profile(REFERENCE_PROFILE)
    assert ref.executive["thread_switch_interval"] == 0.001
    assert parse_profile({}).executive["thread_switch_interval"] == 0.001  # the default
    path = write(tmp_path, "params.yaml", """\
        executive:
          thread_switch_interval: 0.5
        """)
    with pytest.raises(ConfigError) as exc:
        load_profile(path)
    assert problems_of(exc) == [
        "executive.thread_switch_interval: must be in (0, 0.1], got 0.5 (line 2)"]


def test_negative_inflation_radius_is_an_error_naming_the_key(tmp_path):
    path = write(tmp_path, "params.yaml", """\
        costmap_common:
          inflation_radius: -1
        """)
    with pytest.raises(ConfigError) as exc:
        load_profile(path)
    assert problems_of(exc) == ["costmap_common.inflation_radius: must be >= 0, got -1 (line 2)"]
    assert exc.value.source == str(path)
    assert str(exc.value) == (
        f"{path}: costmap_common.inflation_radius: must be >= 0, got -1 (line 2)")
    assert isinstance(exc.value, InputError)


def test_negative_inflation_radius_under_inflation_layer_is_an_error():
    text = "costmap_common:\n  inflation_layer:\n    inflation_radius: -0.5\n"
    with pytest.raises(ConfigError) as exc:
        parse_profile_text(text, source="p.yaml")
    assert problems_of(exc) == [
        "costmap_common.inflation_layer.inflation_radius: must be >= 0, got -0.5 (line 3)"
    ]


def test_issue_example_message():
    with pytest.raises(ConfigError) as exc:
        parse_profile({"DWAPlannerROS": {"sim_time": -1}})
    assert problems_of(exc) == ["DWAPlannerROS.sim_time: must be > 0, got -1"]


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("amcl", "max_particles", "many", "must be an integer, got 'many' (str)"),
        ("DWAPlannerROS", "vx_samples", True, "must be an integer, got True (bool)"),
        ("DWAPlannerROS", "vx_samples", 2.5, "must be an integer, got 2.5 (float)"),
        ("DWAPlannerROS", "sim_time", "2.0", "must be a number, got '2.0' (str)"),
        ("DWAPlannerROS", "sim_time", False, "must be a number, got False (bool)"),
        ("DWAPlannerROS", "sim_time", float("nan"), "must be a finite number, got nan"),
        ("DWAPlannerROS", "sim_time", None, "must be a number, got nothing (null)"),
        ("DWAPlannerROS", "use_dwa", 1, "must be true or false, got 1 (int)"),
        ("DWAPlannerROS", "use_dwa", "true", "must be true or false, got 'true' (str)"),
        ("amcl", "odom_frame_id", 5, "must be a string, got 5 (int)"),
        ("amcl", "laser_model_type", "likelihood", "must be one of beam, likelihood_field, "
         "likelihood_field_prob, got 'likelihood' (did you mean 'likelihood_field'?)"),
        ("amcl", "kld_err", 1.0, "must be in (0, 1), got 1.0"),
        ("GlobalPlanner", "lethal_cost", 300, "must be in [1, 255], got 300"),
        ("GlobalPlanner", "orientation_mode", 7, "must be in [0, 6], got 7"),
        ("local_costmap", "combination_method", 2, "must be one of 0, 1, got 2"),
        ("local_costmap", "resolution", 0, "must be > 0, got 0"),
        ("local_costmap", "plugins", "static", "must be a list of {name: ..., type: ...}, "
         "got 'static' (str)"),
    ],
)
def test_wrong_types_and_ranges_name_the_key(section, key, value, message):
    with pytest.raises(ConfigError) as exc:
        parse_profile({section: {key: value}})
    assert problems_of(exc) == [f"{section}.{key}: {message}"]


def test_integral_float_is_accepted_for_an_integer():
    p = parse_profile({"GlobalPlanner": {"neutral_cost": 60.0}})
    assert p.nav.global_planner.neutral_cost == 60
    assert isinstance(p.nav.global_planner.neutral_cost, int)


def test_all_errors_are_listed_at_once(tmp_path):
    path = write(tmp_path, "bad.yaml", """\
        DWAPlannerROS:
          sim_time: -1
          vx_samples: many
        amcl:
          kld_z: 2
          laser_sigma_hitt: 1
        lidar:
          baudrate: 0
        plc:
          ams_net_id: 10.0.0.1
        """)
    with pytest.raises(ConfigError) as exc:
        load_profile(path)
    assert problems_of(exc) == [
        "DWAPlannerROS.sim_time: must be > 0, got -1 (line 2)",
        "DWAPlannerROS.vx_samples: must be an integer, got 'many' (str) (line 3)",
        "amcl.kld_z: must be in (0, 1), got 2 (line 5)",
        "lidar.baudrate: must be > 0, got 0 (line 8)",
        "plc.ams_net_id: must be six numbers 0..255 joined by dots (a.b.c.d.1.1), "
        "got '10.0.0.1' (line 10)",
    ]
    assert str(exc.value).startswith(f"{path}: 5 problems:\n  DWAPlannerROS.sim_time")
    assert exc.value.warnings == (
        "amcl.laser_sigma_hitt: unknown key (did you mean 'laser_sigma_hit'?) (line 6)",
    )


def test_cross_checks_name_both_keys():
    with pytest.raises(ConfigError) as exc:
        parse_profile({"DWAPlannerROS": {"min_vel_x": 0.5, "max_vel_x": 0.3},
                       "amcl": {"min_particles": 6000}})
    assert problems_of(exc) == [
        "DWAPlannerROS.min_vel_x: must be <= DWAPlannerROS.max_vel_x (0.3), got 0.5",
        "amcl.min_particles: must be <= amcl.max_particles (5000), got 6000",
    ]


@pytest.mark.parametrize(
    ("data", "problem"),
    [
        ({"plc": {"port": 70000}}, "plc.port: must be in [1, 65535], got 70000"),
        ({"lidar": {"mount": {"rotation_xyzw": [0, 0, 0.5, 0]}}},
         "lidar.mount.rotation_xyzw: must be a unit quaternion [x, y, z, w], its norm is 0.5"),
        ({"lidar": {"mount": {"translation": [0, 0]}}},
         "lidar.mount.translation: must be a list [x, y, z], got 2 values"),
        ({"lidar": {"range_min": 13.0}},
         "lidar.range_min: must be < lidar.range_max (12.0), got 13.0"),
        ({"lidar": {"blind_sectors": [[0.1, "x"]]}},
         "lidar.blind_sectors: sector 0 item 1 must be a number, got 'x' (str)"),
        ({"robot": {"footprint": [[0, 0], [1, 0]]}},
         "robot.footprint: needs at least 3 points, got 2"),
        ({"robot": {"footprint": []}}, "robot.footprint: needs at least 3 points, got 0"),
        ({"robot": {"limits": {"wheel_acc": 2.0}}},
         "robot.limits.wheel_acc: must be <= robot.limits.wheel_max_acc (1.0), got 2.0"),
        ({"camera": {"robot_axis_pixel": [700, 10]}},
         "camera.robot_axis_pixel: must lie inside the 640 x 480 image, got [700.0, 10.0]"),
        ({"camera": {"device": -1}},
         "camera.device: must be a camera index >= 0 or a device path, got -1 (int)"),
        ({"plc": {"reconnect_backoff_min": 3.0}},
         "plc.reconnect_backoff_min: must be <= plc.reconnect_backoff_max (1.0), got 3.0"),
        ({"navigation": [1, 2]},
         "navigation: must be a mapping of ROS sections, got [1, 2] (list)"),
        ({"amcl": [1]}, "amcl: must be a mapping of parameters, got [1] (list)"),
    ],
)
def test_profile_section_checks(data, problem):
    with pytest.raises(ConfigError) as exc:
        parse_profile(data)
    assert problems_of(exc) == [problem]


def test_profile_sections_take_their_values():
    p = parse_profile({"camera": {"device": "/dev/video2", "fps": 15},
                       "plc": {"ip": "192.168.1.20", "ams_net_id": "5.12.82.1.1.1"},
                       "lidar": {"blind_sectors": [[1.0, 1.4], [-1.4, -1.0]]}})
    assert p.camera.device == "/dev/video2"
    assert p.camera.fps == 15.0
    assert p.plc.ams_net_id == "5.12.82.1.1.1"
    assert p.lidar.blind_sectors == ((1.0, 1.4), (-1.4, -1.0))
    assert p.warnings == ()


@pytest.mark.parametrize("period", [0.2, 0.145])
def test_heartbeat_slower_than_the_watchdog_warns(period):
    """The watchdog counts the cycle an edge arrives in: 145 ms apart can trip it."""
    p = parse_profile({"plc": {"heartbeat_max_period": period, "cycle_hz": 50}})
    assert p.warnings == (f"plc.heartbeat_max_period: {period} s is not a PLC cycle (10 ms) "
                          "inside the PLC's 150 ms watchdog: the robot will stop",)
    assert parse_profile({"plc": {"heartbeat_max_period": 0.14}}).warnings == ()


def test_planner_faster_than_the_wheels_warns_for_a_robot_profile():
    p = parse_profile({"robot": {"name": "r"}, "DWAPlannerROS": {"max_vel_theta": 2.0}})
    assert p.warnings == (
        "DWAPlannerROS.max_vel_trans: 0.55 m/s is more than robot.limits.wheel_max_vel "
        "(0.5 m/s) (ROS default)",
        "DWAPlannerROS.max_vel_x: 0.55 m/s is more than robot.limits.wheel_max_vel "
        "(0.5 m/s) (ROS default)",
        "DWAPlannerROS.max_vel_theta: 2.0 rad/s is more than the wheels allow "
        "(2 * wheel_max_vel / wheel_base = 1.834 rad/s)",
    )


def test_costmap_footprint_differing_from_the_robot_warns():
    p = parse_profile({"robot": {}, "costmap_common": {"footprint": [[0, 0], [1, 0], [0, 1]]},
                       "DWAPlannerROS": {"max_vel_trans": 0.3, "max_vel_x": 0.3}})
    assert p.warnings == ("global_costmap.footprint: differs from robot.footprint",
                          "local_costmap.footprint: differs from robot.footprint")


# --------------------------------------------------------------------------- files


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, "broken.yaml", "amcl:\n  kld_z: 0.9\n  bad: [1, 2\n")
    with pytest.raises(ConfigError) as exc:
        load_profile(path)
    (problem,) = problems_of(exc)
    assert problem.startswith("YAML syntax error at line 4")
    assert str(exc.value).startswith(f"{path}: YAML syntax error at line 4")


def test_missing_file_and_non_mapping_file(tmp_path):
    with pytest.raises(ConfigError) as exc:
        load_profile(tmp_path / "nope.yaml")
    assert str(exc.value) == f"{tmp_path / 'nope.yaml'}: file not found"
    with pytest.raises(ConfigError) as exc:
        load_profile(write(tmp_path, "list.yaml", "- 1\n- 2\n"))
    assert problems_of(exc) == [
        "the file must hold a mapping of sections or parameters, got [1, 2] (list)"]


def test_split_ros_files_match_reference_params(caplog):
    caplog.set_level(logging.WARNING)
    files = sorted(SPLIT.glob("*.yaml"))
    assert len(files) == 6
    nav = load_ros_params(files)
    assert len(nav.warnings) == len(REFERENCE_PARAMS_UNSUPPORTED)
    assert all(": not supported: " in w for w in nav.warnings)
    assert nav.to_dict() == load_ros_params(REFERENCE_PARAMS).to_dict()
    # The common file's string footprint and inflation_layer block came through.
    assert nav.local_costmap.footprint == tuple(tuple(p) for p in FOOTPRINT)
    assert nav.global_costmap.inflation_radius == 1.0
    assert nav.global_costmap.inflation_layer.inflation_radius == 1.0


def test_namespace_from_explicit_section_then_name_then_keys(tmp_path):
    body = "sim_time: 2.5\nvx_samples: 7\n"
    # From the keys: the file name says nothing.
    assert load_ros_params(write(tmp_path, "mine.yaml", body)).dwa.sim_time == 2.5
    # From the file name, even where the keys alone would not decide.
    p = write(tmp_path, "amcl_tuned.yaml", "transform_tolerance: 0.5\n")
    assert load_ros_params(p).amcl.transform_tolerance == 0.5
    # The explicit section wins over the file name.
    p = write(tmp_path, "local_costmap_params.yaml", "resolution: 0.1\n")
    nav = load_ros_params(p, section="global_costmap")
    assert (nav.global_costmap.resolution, nav.local_costmap.resolution) == (0.1, 0.05)
    # A file with its namespace keeps it: the section only names files without one.
    p = write(tmp_path, "x.yaml", "amcl:\n  kld_z: 0.9\n")
    q = write(tmp_path, "y.yaml", "sim_time: 3.0\n")
    nav = load_config([REFERENCE_PROFILE, p, q], section="DWAPlannerROS").nav
    assert (nav.amcl.kld_z, nav.dwa.sim_time, nav.dwa.vx_samples) == (0.9, 3.0, 20)
    with pytest.raises(ConfigError, match="unknown ROS section 'DWAPlanerROS' "
                       r"\(did you mean 'DWAPlannerROS'\?\)"):
        load_ros_params(q, section="DWAPlanerROS")


def test_ambiguous_file_without_namespace_asks_for_the_section(tmp_path):
    path = write(tmp_path, "params.yaml", "inflation_radius: 0.3\nresolution: 0.1\n")
    with pytest.raises(ConfigError) as exc:
        load_ros_params(path)
    (problem,) = problems_of(exc)
    assert problem.startswith("cannot tell which ROS section this file is for: its keys "
                              "are costmap parameters")
    assert "--section" in problem
    nav = load_ros_params(path, section="local_costmap")
    assert nav.local_costmap.inflation_radius == 0.3
    assert nav.global_costmap.inflation_radius == 0.55
    path = write(tmp_path, "other.yaml", "foo: 1\n")
    with pytest.raises(ConfigError, match="none of its keys is a known ROS parameter"):
        load_ros_params(path)


def test_move_base_namespace_may_hold_the_planners(tmp_path):
    path = write(tmp_path, "move_base.yaml", """\
        move_base:
          controller_frequency: 10.0
          planner_patience: 3.0
          DWAPlannerROS:
            sim_time: 2.0
          local_costmap:
            width: 5.0
        """)
    nav = load_ros_params(path)
    assert nav.move_base.planner_patience == 3.0
    assert nav.dwa.sim_time == 2.0
    assert nav.local_costmap.width == 5.0
    # DWA looks controller_frequency up the namespace tree, as dwa_planner.cpp does.
    assert nav.dwa.controller_frequency == 10.0


def test_merge_overlays_user_files_on_a_profile(tmp_path):
    base = load_profile(REFERENCE_PROFILE)
    user = write(tmp_path, "dwa_local_planner_params.yaml", "sim_time: 2.0\nvth_samples: 25\n")
    merged = merge(base, [user])
    assert merged.nav.dwa.sim_time == 2.0
    assert merged.nav.dwa.vth_samples == 25
    assert merged.nav.dwa.vx_samples == 20  # from the profile
    assert merged.robot.wheel_base == base.robot.wheel_base
    assert merged.sources == (str(REFERENCE_PROFILE), str(user))
    assert base.nav.dwa.sim_time == 4.0  # the base profile is unchanged
    assert load_config([REFERENCE_PROFILE, user]).to_dict() == merged.to_dict()


def test_merge_reports_conflicts_across_files_with_the_file_name(tmp_path):
    base = load_profile(REFERENCE_PROFILE)
    user = write(tmp_path, "dwa.yaml", "DWAPlannerROS:\n  max_vel_x: -0.5\n  sim_tim: 1\n")
    with pytest.raises(ConfigError) as exc:
        merge(base, [user])
    line = 1 + next(i for i, text in enumerate(REFERENCE_PROFILE.read_text().splitlines())
                    if text.strip().startswith("min_vel_x:"))
    assert problems_of(exc) == [
        "navigation.DWAPlannerROS.min_vel_x: must be <= DWAPlannerROS.max_vel_x (-0.5), "
        f"got -0.3 ({REFERENCE_PROFILE}, line {line})"
    ]
    assert exc.value.warnings == (
        f"DWAPlannerROS.sim_tim: unknown key (did you mean 'sim_time'?) ({user}, line 3)",)


def test_read_only_results():
    p = load_profile(REFERENCE_PARAMS)
    with pytest.raises(AttributeError):
        p.nav.dwa.sim_time = 1.0
    with pytest.raises(TypeError):
        p.nav.dwa["sim_time"] = 1.0  # type: ignore[index]
    with pytest.raises(ValueError):
        p.footprint[0, 0] = 5.0
    with pytest.raises(AttributeError, match="has no parameter 'sim_tme'"):
        _ = p.nav.dwa.sim_tme
    assert json.loads(json.dumps(p.to_dict()))["navigation"]["amcl"]["kld_err"] == 0.05
    twin = pickle.loads(pickle.dumps(p))
    assert twin.to_dict() == copy.deepcopy(p).to_dict() == p.to_dict()
    assert twin.nav.local_costmap.sources().keys() == {"laser_scan_sensor"}


# --------------------------------------------------------------------------- costmaps


def test_resolved_costmaps_apply_common_then_specific():
    nav = parse_profile({
        "costmap_common": {"resolution": 0.1, "inflation_radius": 0.7, "robot_radius": 0.3},
        "local_costmap": {"resolution": 0.025, "rolling_window": True},
        "global_costmap": {"inflation_radius": 0.9},
    }).nav
    assert (nav.local_costmap.resolution, nav.global_costmap.resolution) == (0.025, 0.1)
    assert (nav.local_costmap.inflation_radius, nav.global_costmap.inflation_radius) == (0.7, 0.9)
    assert nav.local_costmap.inflation_layer.inflation_radius == 0.7
    assert nav.global_costmap.inflation_layer.inflation_radius == 0.9
    assert nav.local_costmap.robot_radius == nav.global_costmap.robot_radius == 0.3
    assert nav.local_costmap.rolling_window and not nav.global_costmap.rolling_window
    assert nav.costmap_common.resolution == 0.1
    assert nav.local_costmap.is_set("resolution") and not nav.local_costmap.is_set("width")


def test_layer_namespace_value_reaches_the_top_level_view():
    nav = parse_profile({"costmap_common": {"inflation_layer": {"inflation_radius": 0.3}}}).nav
    assert nav.local_costmap.inflation_layer.inflation_radius == 0.3
    assert nav.local_costmap.inflation_radius == 0.3


def test_top_level_value_wins_over_the_layer_one_with_a_warning():
    p = parse_profile_text(textwrap.dedent("""\
        costmap_common:
          inflation_radius: 1.0
          inflation_layer:
            inflation_radius: 0.3
        """))
    assert p.nav.local_costmap.inflation_layer.inflation_radius == 1.0
    assert p.warnings == (
        "costmap_common.inflation_layer.inflation_radius: 0.3 is overridden by "
        "costmap_common.inflation_radius = 1.0 (costmap_2d copies top-level values into "
        "the layer) (line 4)",
    )


def test_plugins_define_the_layers_and_their_sources():
    p = parse_profile({"local_costmap": {
        "plugins": [{"name": "obstacles", "type": "costmap_2d::ObstacleLayer"},
                    {"name": "inflation", "type": "costmap_2d::InflationLayer"},
                    {"name": "sonar", "type": "range_sensor_layer::RangeSensorLayer"}],
        "obstacle_range": 3.5,
        "obstacles": {"observation_sources": "scan", "scan": {"data_type": "LaserScan"}},
        "inflation": {"inflation_radius": 0.4},
        "sonar": {"ns": "/sonars"},
    }})
    loc = p.nav.local_costmap
    assert list(loc.layers()) == ["obstacles", "inflation"]
    assert loc.layer_type("inflation") == "costmap_2d::InflationLayer"
    assert loc.inflation.inflation_radius == 0.4
    scan = loc.sources()["scan"]
    assert scan.topic == "scan"  # ROS: the topic defaults to the source's name
    assert scan.obstacle_range == 3.5  # looked up from the layer
    assert scan.raytrace_range == 3.0
    assert p.warnings == (
        "local_costmap.plugins: layer 'sonar' has type 'range_sensor_layer::RangeSensorLayer', "
        "which navexec does not implement; it is ignored",
    )


def test_static_layer_block_without_a_static_layer_warns():
    p = parse_profile({"local_costmap": {"static_layer": {"map_topic": "map2"}}})
    assert p.warnings == ("local_costmap.static_layer: not used: no costmap has a layer "
                          "'static_layer' (see plugins and static_map)",)


def test_bad_plugins_list_is_an_error():
    with pytest.raises(ConfigError) as exc:
        parse_profile({"global_costmap": {"plugins": [
            {"name": "a", "type": "costmap_2d::StaticLayer"},
            {"name": "a", "type": "costmap_2d::InflationLayer"}]}})
    assert problems_of(exc) == ["global_costmap.plugins: layer name 'a' appears twice"]


def test_footprint_string_form_parses_like_the_list():
    text = "[[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-.3, 2e-1]]"
    assert parse_footprint_string(text) == ((0.3, 0.2), (0.3, -0.2), (-0.3, -0.2), (-0.3, 0.2))
    p = parse_profile({"costmap_common": {"footprint": text}})
    assert p.nav.global_costmap.footprint == ((0.3, 0.2), (0.3, -0.2), (-0.3, -0.2), (-0.3, 0.2))
    assert parse_profile({"costmap_common": {"footprint": "[]"}}).nav.local_costmap.footprint == ()


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("[[1, 2], [3, 4], [5, 6]", "cannot read the footprint string '[[1, 2], [3, 4], [5, 6]': "
         "it ends early"),
        ("[[1, 2, 3], [3, 4], [5, 6]]", "footprint point 0 must be a pair [x, y], got 3 numbers"),
        ("[[1, a], [3, 4], [5, 6]]", "cannot read the footprint string '[[1, a], [3, 4], [5, 6]]': "
         "unexpected 'a' at character 6"),
        ("[[1, 2], [3, 4]]", "needs at least 3 points, got 2"),
        ("[[1, 2], [3, 4], [5, 6]] x", "cannot read the footprint string "
         "'[[1, 2], [3, 4], [5, 6]] x': unexpected 'x' at character 26"),
        ("[[1, 2] [3, 4], [5, 6]]", "cannot read the footprint string '[[1, 2] [3, 4], [5, 6]]': "
         "expected ']' at character 9"),
    ],
)
def test_malformed_footprint_strings_are_errors(text, why):
    with pytest.raises(ConfigError) as exc:
        parse_profile({"costmap_common": {"footprint": text}})
    assert problems_of(exc) == [f"costmap_common.footprint: {why}"]


def test_footprint_list_with_bad_points_is_an_error():
    with pytest.raises(ConfigError) as exc:
        parse_profile({"costmap_common": {"footprint": [[0, 0], [1, 0], [1]]}})
    assert problems_of(exc) == ["costmap_common.footprint: point 2 must be a pair [x, y], "
                                "got 1 values"]


def test_observation_source_listed_but_missing_is_an_error():
    text = "costmap_common:\n  observation_sources: laser sonar\n  laser: {data_type: LaserScan}\n"
    with pytest.raises(ConfigError) as exc:
        parse_profile_text(text)
    assert problems_of(exc) == [
        "costmap_common.observation_sources: lists 'sonar' but there is no 'sonar:' block "
        "with its parameters (line 2)"
    ]


def test_sub_namespace_not_listed_in_observation_sources_warns():
    text = "costmap_common:\n  observation_sources: laser\n  laser: {}\n  sonar: {topic: /s}\n"
    p = parse_profile_text(text)
    assert p.warnings == ("costmap_common.sonar: not listed in observation_sources (line 4)",)
    assert "sonar" not in p.nav.local_costmap.obstacle_layer


def test_observation_source_values_are_checked():
    text = "local_costmap:\n  observation_sources: scan\n  scan:\n    data_type: Laserscan\n"
    with pytest.raises(ConfigError) as exc:
        parse_profile_text(text)
    assert problems_of(exc) == [
        "local_costmap.scan.data_type: must be one of LaserScan, PointCloud, PointCloud2, "
        "got 'Laserscan' (did you mean 'LaserScan'?) (line 4)"
    ]


def test_source_in_common_listed_by_the_local_costmap_only():
    p = parse_profile({"costmap_common": {"scan": {"data_type": "LaserScan"}},
                       "local_costmap": {"observation_sources": "scan"}})
    assert p.warnings == ()
    assert "scan" in p.nav.local_costmap.sources()
    assert p.nav.global_costmap.sources() == {}


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def only_config_command(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.config_cmd",))


def test_cli_check_valid_file(only_config_command, capsys):
    assert cli.main(["config", "check", str(REFERENCE_PROFILE)]) == 0
    out = capsys.readouterr().out
    assert out == f"valid: {REFERENCE_PROFILE} (0 warnings)\n"
    assert cli.main(["config", "check", str(REFERENCE_PARAMS)]) == 0
    out = capsys.readouterr().out
    assert out.endswith(f"valid: {REFERENCE_PARAMS} ({len(REFERENCE_PARAMS_UNSUPPORTED)} "
                        "warnings)\n")
    assert out.count("not supported") == len(REFERENCE_PARAMS_UNSUPPORTED)


def test_cli_check_with_warnings_is_still_valid(only_config_command, capsys, tmp_path):
    path = write(tmp_path, "amcl.yaml", "amcl:\n  laser_sigma_hitt: 0.1\n")
    assert cli.main(["config", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines() == [
        f"warning: {path}: amcl.laser_sigma_hitt: unknown key (did you mean "
        "'laser_sigma_hit'?) (line 2)",
        f"valid: {path} (1 warning)",
    ]


def test_cli_check_invalid_file_exits_2(only_config_command, capsys, tmp_path):
    path = write(tmp_path, "bad.yaml", "costmap_common:\n  inflation_radius: -1\n")
    assert cli.main(["config", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"error: {path}: costmap_common.inflation_radius: must be >= 0, got -1 (line 2)" in err
    assert err.rstrip().endswith(f"invalid: {path} (1 error, 0 warnings)")
    assert cli.main(["config", "check", str(tmp_path / "missing.yaml")]) == 2


def test_cli_check_json(only_config_command, capsys):
    files = [str(REFERENCE_PROFILE), str(SPLIT / "dwa_local_planner_params.yaml")]
    assert cli.main(["config", "check", *files, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is True
    assert result["errors"] == [] and result["warnings"] == []
    assert result["sources"] == files
    assert result["config"]["navigation"]["DWAPlannerROS"]["sim_time"] == 4.0
    assert result["config"]["navigation"]["local_costmap"]["resolution"] == 0.025
    assert result["config"]["robot"]["footprint"] == FOOTPRINT


def test_cli_check_json_invalid(only_config_command, capsys, tmp_path):
    path = write(tmp_path, "bad.yaml", "amcl:\n  max_particles: many\n")
    assert cli.main(["config", "check", str(path), "--json"]) == 2
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is False and result["config"] is None
    assert result["errors"] == [
        f"{path}: amcl.max_particles: must be an integer, got 'many' (str) (line 2)"]


def test_cli_check_section_option(only_config_command, capsys, tmp_path):
    path = write(tmp_path, "params.yaml", "inflation_radius: 0.3\n")
    assert cli.main(["config", "check", str(path)]) == 2
    assert cli.main(["config", "check", str(path), "--section", "costmap_common"]) == 0
    capsys.readouterr()


def test_cli_bad_arguments_exit_2(only_config_command, capsys):
    assert cli.main(["config", "check"]) == 2
    assert cli.main(["config", "check", "x.yaml", "--section", "DWAPlanerROS"]) == 2
    assert cli.main(["config"]) == 2
    capsys.readouterr()


# --------------------------------------------------------------------------- robustness

_KEYS = sorted({*ROS_SECTIONS, "robot", "lidar", "camera", "plc", "navigation", "mount",
                "limits", "footprint", "plugins", "observation_sources", "laser",
                "inflation_layer", "obstacle_layer", "lidar_frame_transform",
                *param_table("DWAPlannerROS"), *param_table("local_costmap")})
_scalars = (st.none() | st.booleans() | st.integers(-10**30, 10**30)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
_keys = st.sampled_from(_KEYS) | st.text(max_size=8) | st.integers(-3, 3) | st.booleans()
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(_keys, inner, max_size=6),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_keys, _values, max_size=6))
def test_random_data_gives_a_profile_or_a_config_error(data):
    try:
        profile = parse_profile(data)
    except ConfigError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
    else:
        json.dumps(profile.to_dict(), allow_nan=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(ROS_SECTIONS), st.data())
def test_random_values_for_known_keys(section, data):
    table = param_table(section)
    key = data.draw(st.sampled_from(sorted(table)))
    value = data.draw(_values)
    try:
        nav = parse_profile({section: {key: value}}).nav
    except ConfigError as exc:
        assert any(f"{section}.{key}" in p for p in exc.problems)
    else:
        got = nav[section][key]
        if isinstance(value, bool) or value is None:
            assert got == value or key in ("footprint", "plugins")
        elif isinstance(value, int | float):
            assert math.isclose(got, value, rel_tol=1e-15)


@settings(max_examples=150, deadline=None)
@given(st.text(alphabet="amcl:_ \n-[]{},.0123456789#'\"&*!", max_size=80))
def test_random_yaml_text_gives_a_profile_or_a_config_error(text):
    try:
        profile = parse_profile_text(text)
    except ConfigError as exc:
        assert exc.problems and str(exc).startswith("<text>: ")
    else:
        assert all(isinstance(w, str) for w in profile.warnings)


def test_a_value_changed_in_a_copy_of_the_reference_is_caught(tmp_path):
    shutil.copy(REFERENCE_PARAMS, tmp_path / "ref.yaml")
    data = yaml.safe_load((tmp_path / "ref.yaml").read_text())
    data["amcl"]["kld_err"] = "high"
    (tmp_path / "ref.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"amcl\.kld_err: must be a number, got 'high' \(str\)"):
        load_profile(tmp_path / "ref.yaml")


@pytest.mark.parametrize(("text", "pattern"), [
    ("plc: {cycle_hz: 1}", r"plc\.cycle_hz: 1\.0 Hz is too slow.*at least 20 Hz"),
    ("plc: {cycle_hz: 1000}", r"plc\.cycle_hz: must be in \(0, 100\]"),
    ("plc: {command_deadline: 1e9}", r"plc\.command_deadline: must be in \(0, 1\]"),
    ("plc: {command_deadline: 0.1}",
     r"plc\.command_deadline: 0\.1 s is shorter than a control period.*at least 0\.220 s"),
    ("DWAPlannerROS: {vx_samples: 1e6}",
     r"DWAPlannerROS\.vx_samples: DWA would roll out about .* more than 250000"),
    ("DWAPlannerROS: {sim_granularity: 1e-9}", r"DWA would roll out about"),
    ("DWAPlannerROS: {vth_samples: 1e305}", r"more than 1e300 trajectory poses"),
])
def test_values_that_would_wreck_a_run_are_refused(tmp_path, text, pattern, capsys):
    """The values that passed ``config check`` and then crashed or wrecked ``run``
    (a PLC exchange too slow for the watchdog, a deadline that zeroes every command or
    none, a rollout that exhausts memory): refused, naming the key and the bound."""
    path = write(tmp_path, "p.yaml", text + "\n")
    with pytest.raises(ConfigError, match=pattern):
        load_config([REFERENCE_PROFILE, path])
    assert cli.main(["config", "check", str(REFERENCE_PROFILE), str(path)]) == 2
    capsys.readouterr()


def test_the_reference_robots_rollout_is_within_the_budget():
    from navexec.nav_stack.config.ros import DWA_MAX_ROLLOUT_POSES, dwa_rollout_poses

    p = load_profile(REFERENCE_PROFILE)
    assert 10_000 < dwa_rollout_poses(p.nav.dwa) < DWA_MAX_ROLLOUT_POSES / 10
