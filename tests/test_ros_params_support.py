"""Every ROS parameter the loader accepts acts as in ROS or is reported "not supported".

The registry (:data:`nav_stack.config.ros.UNSUPPORTED`) says what navexec does instead
of each one it does not honour; ``navexec config check`` says so for a file that asks
for it. Every other parameter acts, and is named in a test that shows it.
"""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest

from navexec.executive import cli
from navexec.nav_stack.config import parse_profile_text, ros
from navexec.nav_stack.config.schema import asks_unsupported
from navexec.nav_stack.errors import ConfigError

TABLES = {
    "costmap_common": ros.COSTMAP, "GlobalPlanner": ros.GLOBAL_PLANNER,
    "DWAPlannerROS": ros.DWA, "amcl": ros.AMCL, "move_base": ros.MOVE_BASE,
}
LAYERS = {"static_layer": ros.STATIC_LAYER, "obstacle_layer": ros.OBSTACLE_LAYER}
TESTS = pathlib.Path(__file__).parent


def _unsupported_cases():
    for section, table in TABLES.items():
        for key, param in table.items():
            if getattr(param, "unsupported", "") and key in ros.UNSUPPORTED:
                yield section, key, param


def _asks(param, value) -> bool:
    try:
        param.convert(value)
    except Exception:
        return False
    return asks_unsupported(param, value)


def _other_value(key: str, param):
    """A valid value of ``param`` that asks for what navexec does not do."""
    d = param.default
    if param.kind == "bool":
        candidates = [True, False]
    elif param.kind in ("int", "float"):
        candidates = [d + 1, d - 1, d * 0.5, d + 0.5, 0.5]
    else:
        candidates = ["voxel", "PointCloud2", "something_else"]
    return next(v for v in candidates if _asks(param, v))


def _yaml(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return '""' if value == "" else repr(value).replace("'", '"')


@pytest.mark.parametrize("section, key, param", list(_unsupported_cases()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_an_unsupported_parameter_set_otherwise_is_reported_with_what_to_do(section, key,
                                                                           param):
    value = _other_value(key, param)
    profile = parse_profile_text(f"{section}:\n  {key}: {_yaml(value)}\n")
    warned = [w for w in profile.warnings if f"{section}.{key}:" in w]
    assert warned and "not supported: " + ros.UNSUPPORTED[key][0] in warned[0]


@pytest.mark.parametrize("section, key, param", list(_unsupported_cases()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_the_value_navexec_behaves_as_is_not_reported(section, key, param):
    acts = param.acts_as
    if acts is ros.ANY:
        pytest.skip("every value asks for what navexec does not do")
    value = sorted(acts)[0] if isinstance(acts, frozenset) else acts
    profile = parse_profile_text(f"{section}:\n  {key}: {_yaml(value)}\n")
    assert not [w for w in profile.warnings if f"{section}.{key}:" in w]


def test_layer_and_source_parameters_are_reported_too():
    text = """
costmap_common:
  plugins: [{name: static_layer, type: "costmap_2d::StaticLayer"},
            {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}]
  static_layer: {first_map_only: false, subscribe_to_updates: true}
  obstacle_layer:
    observation_sources: scan
    max_obstacle_height: 0.6
    scan: {data_type: LaserScan, observation_persistence: 1.0, sensor_frame: laser_link}
"""
    w = "\n".join(parse_profile_text(text).warnings)
    for key in ("static_layer.first_map_only", "static_layer.subscribe_to_updates",
                "obstacle_layer.max_obstacle_height", "scan.observation_persistence",
                "scan.sensor_frame"):
        assert f"{key}: not supported" in w, key
    assert "data_type" not in w  # LaserScan is what the obstacle layer takes


@pytest.mark.parametrize("key, value, why", [
    ("laser_model_type", "beam", "likelihood_field model only"),
    ("laser_model_type", "likelihood_field_prob", "likelihood_field model only"),
    ("odom_model_type", "omni", "diff and diff-corrected only"),
    ("odom_model_type", "omni-corrected", "diff and diff-corrected only"),
])
def test_model_choices_navexec_lacks_are_refused_at_load(key, value, why):
    with pytest.raises(ConfigError, match=f"amcl.{key}: '{value}' is not supported: .*{why}"):
        parse_profile_text(f"amcl: {{{key}: {value}}}\n")


def test_a_rolling_global_costmap_is_reported_and_the_map_is_used():
    p = parse_profile_text("global_costmap: {rolling_window: true, width: 8.0, height: 8.0}\n")
    assert any(w.startswith("global_costmap.rolling_window: not supported") for w in p.warnings)
    p = parse_profile_text("local_costmap: {rolling_window: true, width: 4.0}\n")
    assert not p.warnings


def test_costmap_frames_other_than_rep105_are_reported():
    p = parse_profile_text("local_costmap: {global_frame: map}\n"
                           "global_costmap: {global_frame: world}\n")
    assert sum("not supported" in w and "global_frame" in w for w in p.warnings) == 2
    p = parse_profile_text("local_costmap: {global_frame: odom}\n"
                           "global_costmap: {global_frame: map}\n")
    assert not p.warnings


def test_a_second_observation_source_is_reported_unused():
    p = parse_profile_text("""
local_costmap:
  observation_sources: front back
  front: {data_type: LaserScan, marking: true}
  back: {data_type: LaserScan, marking: true}
""")
    assert any("not supported: more than one source" in w and "'back' not used" in w
               for w in p.warnings)


def test_an_empty_source_list_is_warned_about_and_the_layer_stays_empty():
    from navexec.nav_stack.costmap.layered import LocalCostmap
    from navexec.nav_stack.scan import LaserScan

    p = parse_profile_text("local_costmap: {observation_sources: '', static_map: false}\n")
    assert any("observation_sources: is empty" in w for w in p.warnings)
    local = LocalCostmap.from_params(p.nav.local_costmap)
    angles = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    scan = LaserScan(angles=angles, ranges=np.full(90, 1.0), stamp=0.0)
    local.update(scan, (0.0, 0.0, 0.0), stamp=0.0)  # ROS runs the layer empty: no error
    assert int(local.costmap.data.max()) == 0


def test_config_check_names_each_unsupported_parameter(tmp_path, capsys):
    f = tmp_path / "ros.yaml"
    f.write_text("amcl: {gui_publish_rate: 10.0, do_beamskip: true}\n"
                 "GlobalPlanner: {use_quadratic: true}\n")
    assert cli.main(["config", "check", str(f)]) == 0
    out = capsys.readouterr()
    err = out.out + out.err
    for key in ("amcl.gui_publish_rate", "amcl.do_beamskip", "GlobalPlanner.use_quadratic"):
        assert f"{key}: not supported" in err, key


def test_every_other_parameter_acts_and_a_test_shows_it():
    """A parameter not marked unsupported (nor one ROS's own nodes ignore) must be named
    in a test under tests/ (those tests show it act)."""
    text = "\n".join(p.read_text() for p in TESTS.rglob("test_*.py")
                     if p.name != pathlib.Path(__file__).name)
    missing = []
    for section, table in {**TABLES, **LAYERS, "source": ros.SOURCE,
                           "inflation_layer": ros.INFLATION_LAYER}.items():
        for key, param in table.items():
            if getattr(param, "unsupported", "") or key in ros.ROS_IGNORES:
                continue
            if not re.search(rf"\b{re.escape(key)}\b", text):
                missing.append(f"{section}.{key}")
    assert missing == []


def test_config_params_lists_every_parameter_with_its_support(capsys):
    assert cli.main(["config", "params"]) == 0
    out = capsys.readouterr().out
    for name in ("navexec.line_up.tight_margin = 0.12", "move_base.oscillation_timeout",
                 "DWAPlannerROS.sim_time = 1.7", "amcl.laser_sigma_hit"):
        assert name in out, name
    assert cli.main(["config", "params", "GlobalPlanner", "--unsupported"]) == 0
    out = capsys.readouterr().out
    assert "GlobalPlanner.use_quadratic" in out and "not supported" in out
    assert "GlobalPlanner.lethal_cost" not in out
    assert cli.main(["config", "params", "nowhere"]) == 2
