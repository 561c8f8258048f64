"""ROS 1 (Noetic) navigation parameters under their ROS names, with the ROS defaults.

One table per section: costmap_2d (``costmap_common``, ``global_costmap``,
``local_costmap``), global_planner (``GlobalPlanner``), dwa_local_planner
(``DWAPlannerROS``), amcl (``amcl``) and move_base (``move_base``). Defaults are
the values the ROS nodes use when a parameter is absent, read from the Noetic
sources (``private_nh.param(...)`` calls and the dynamic_reconfigure ``.cfg``
files); where the wiki says otherwise the code wins and a comment says so.

Costmaps resolve like ROS, where ``costmap_common`` is loaded into both costmap
namespaces: ``global_costmap`` = defaults <- costmap_common <- global_costmap, and
the same for the local one. Layers are the ``plugins`` list, or without it the
pre-Hydro set costmap_2d builds (static layer when ``static_map``, obstacle layer,
inflation layer). A layer parameter may be written at the costmap's top level or in
the layer's own namespace; as costmap_2d's ``copyParentParameters`` does, a
top-level value wins (navexec warns when the two differ).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from navexec.nav_stack.config.schema import (
    ANY,
    BadValueError,
    Checked,
    Ctx,
    Given,
    Param,
    Report,
    Section,
    Table,
    boolean,
    build_section,
    check_table,
    custom,
    describe,
    integer,
    merge_checked,
    not_supported,
    number_list,
    real,
    ref,
    show,
    string,
    suggest,
    thaw,
)

# --------------------------------------------------------------------------- footprint

_TOKEN = re.compile(r"\s*(?:(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<sym>[\[\],]))")


def parse_footprint_string(text: str) -> tuple[tuple[float, float], ...]:
    """Parse costmap_2d's string form ``"[[x, y], [x, y], ...]"`` into points.

    An empty string or ``"[]"`` gives no points (the costmap then uses
    ``robot_radius``). Raises :class:`BadValueError` saying where the text stops making sense.
    """
    tokens: list[tuple[str, Any, int]] = []
    pos = 0
    stripped = text.rstrip()
    while pos < len(stripped):
        m = _TOKEN.match(stripped, pos)
        if m is None:
            col = pos + len(stripped[pos:]) - len(stripped[pos:].lstrip()) + 1
            raise BadValueError(
                f"cannot read the footprint string {show(text)}: unexpected "
                f"{stripped[col - 1]!r} at character {col}"
            )
        if m.group("num") is not None:
            tokens.append(("num", float(m.group("num")), m.start("num") + 1))
        else:
            tokens.append((m.group("sym"), None, m.start("sym") + 1))
        pos = m.end()
    if not tokens:
        return ()
    i = 0

    def expect(kind: str) -> Any:
        nonlocal i
        if i >= len(tokens):
            raise BadValueError(f"cannot read the footprint string {show(text)}: it ends early")
        tk, val, col = tokens[i]
        if tk != kind:
            want = "a number" if kind == "num" else repr(kind)
            raise BadValueError(
                f"cannot read the footprint string {show(text)}: expected {want} at character {col}"
            )
        i += 1
        return val

    def peek() -> str | None:
        return tokens[i][0] if i < len(tokens) else None

    expect("[")
    points: list[tuple[float, float]] = []
    if peek() == "]":
        expect("]")
    else:
        while True:
            expect("[")
            nums = [expect("num")]
            while peek() == ",":
                expect(",")
                nums.append(expect("num"))
            expect("]")
            if len(nums) != 2:
                raise BadValueError(
                    f"footprint point {len(points)} must be a pair [x, y], got {len(nums)} numbers"
                )
            points.append((nums[0], nums[1]))
            if peek() == ",":
                expect(",")
                continue
            expect("]")
            break
    if i != len(tokens):
        raise BadValueError(
            f"cannot read the footprint string {show(text)}: unexpected text after "
            f"character {tokens[i - 1][2]}"
        )
    if not all(math.isfinite(v) for p in points for v in p):
        raise BadValueError("footprint points must be finite numbers")
    return tuple(points)


def to_footprint(value: Any) -> tuple[tuple[float, float], ...]:
    """A footprint as a list of ``[x, y]`` points (>= 3) or its ROS string form."""
    if isinstance(value, str):
        points = parse_footprint_string(value)
    elif isinstance(value, list | tuple):
        points = []
        for i, item in enumerate(value):
            try:
                x, y = number_list(item, 2, "pair [x, y]")
            except BadValueError as exc:
                raise BadValueError(f"point {i} {exc}") from None
            points.append((x, y))
        points = tuple(points)
    else:
        raise BadValueError(
            'must be a list of [x, y] points or a string like "[[x, y], ...]", '
            f"got {describe(value)}"
        )
    if 0 < len(points) < 3:
        raise BadValueError(f"needs at least 3 points, got {len(points)}")
    return tuple(points)


def _plugins(value: Any) -> tuple[tuple[str, str], ...]:
    """costmap_2d's ``plugins``: a list of ``{name: ..., type: ...}``, unique names."""
    if not isinstance(value, list | tuple):
        raise BadValueError(f"must be a list of {{name: ..., type: ...}}, got {describe(value)}")
    out: list[tuple[str, str]] = []
    for i, item in enumerate(value):
        if not isinstance(item, Mapping):
            raise BadValueError(
                f"item {i} must be a mapping {{name: ..., type: ...}}, got {describe(item)}"
            )
        name, kind = item.get("name"), item.get("type")
        for key, val in (("name", name), ("type", kind)):
            if not isinstance(val, str) or not val.strip():
                raise BadValueError(
                    f"item {i} needs a non-empty string '{key}', got {describe(val)}"
                )
        extra = sorted(str(k) for k in item if k not in ("name", "type"))
        if extra:
            raise BadValueError(
                f"item {i} has unknown keys {', '.join(extra)} (only name and type)"
            )
        if any(name == n for n, _ in out):
            raise BadValueError(f"layer name '{name}' appears twice")
        out.append((name, kind))
    return tuple(out)


# --------------------------------------------------------------------------- costmap_2d

#: Layer parameters that may also be written at the costmap's top level.
_STATIC_KEYS: Table = {
    "map_topic": string("map", "topic of the map_server map the static layer reads"),
    "unknown_cost_value": integer(
        -1, "map value that means unknown (-1: the map's -1 cells)", ge=-1, le=255
    ),
    "lethal_cost_threshold": integer(
        100, "map values at or above this are LETHAL (254)", ge=0, le=255
    ),
}
_OBSTACLE_KEYS: Table = {
    "obstacle_range": real(2.5, "returns closer than this (m) are marked LETHAL", ge=0),
    "raytrace_range": real(3.0, "free space is cleared along rays up to this range (m)", ge=0),
    "max_obstacle_height": real(2.0, "points higher than this (m) are ignored"),
    "footprint_clearing_enabled": boolean(True, "clear the cells under the footprint"),
    "combination_method": integer(
        1, "how the layer writes into the master grid: 0 overwrite, 1 maximum", choices=(0, 1)
    ),
    "observation_sources": string("", "space-separated names of the sensor sources"),
    "obstacle_timeout": real(
        0.0, "navexec: clear a marked cell not seen again for this long (s); 0 = never", ge=0
    ),
    "marking_confirmations": integer(
        1, "navexec: evidence (returns less crossing rays) before a cell is marked (1 = ROS)",
        ge=1, le=100
    ),
    "confirmation_window": real(
        1.0, "navexec: evidence older than this (s) without a new return is forgotten", gt=0
    ),
}
_VOXEL_KEYS: Table = {
    "origin_z": real(0.0, "voxel layer: z of the grid's origin (m)"),
    "z_resolution": real(0.2, "voxel layer: height of one voxel (m)", gt=0),
    "z_voxels": integer(10, "voxel layer: number of voxels in a column", ge=1, le=16),
    "unknown_threshold": integer(15, "voxel layer: unknown voxels for an unknown column", ge=0),
    "mark_threshold": integer(0, "voxel layer: marked voxels for a free column", ge=0),
    "publish_voxel_map": boolean(False, "voxel layer: publish the voxel grid"),
}
_INFLATION_KEYS: Table = {
    "inflation_radius": real(0.55, "cost is spread out to this distance from obstacles (m)", ge=0),
    "cost_scaling_factor": real(10.0, "decay rate of the inflated cost with distance (1/m)", ge=0),
}
_TRACK_UNKNOWN = boolean(False, "keep unknown cells as NO_INFORMATION (255) instead of free")

COSTMAP: Table = {
    "global_frame": string("map", "frame the costmap is kept in"),
    "robot_base_frame": string("base_link", "frame of the robot's base"),
    "transform_tolerance": real(0.3, "how old a transform may be (s)", ge=0),
    "update_frequency": real(5.0, "how often the costmap is updated (Hz)", ge=0),
    "publish_frequency": real(0.0, "how often the costmap is published (Hz); 0 = never", ge=0),
    "rolling_window": boolean(False, "keep the costmap centred on the robot"),
    "always_send_full_costmap": boolean(False, "publish the whole grid on every update"),
    # Pre-Hydro flag: costmap_2d adds a static layer only when it is present and true.
    "static_map": boolean(False, "pre-Hydro: build a static layer from the map"),
    "map_type": string(
        "costmap",
        "pre-Hydro: 'voxel' makes the obstacle layer a voxel layer",
        choices=("costmap", "voxel"),
    ),
    "width": real(10.0, "width of the grid (m)", gt=0),
    "height": real(10.0, "height of the grid (m)", gt=0),
    "resolution": real(0.05, "size of one cell (m)", gt=0),
    "origin_x": real(0.0, "x of the grid's lower-left corner (m), when not rolling"),
    "origin_y": real(0.0, "y of the grid's lower-left corner (m), when not rolling"),
    "footprint": custom(
        to_footprint,
        (),
        "footprint",
        "robot outline, [[x, y], ...] in base_link (m); empty: robot_radius",
    ),
    "robot_radius": real(0.46, "radius of a round robot (m), used without a footprint", ge=0),
    "footprint_padding": real(0.01, "the footprint is grown by this much (m)", ge=0),
    "footprint_topic": string("footprint", "topic a new footprint may be published on"),
    "track_unknown_space": _TRACK_UNKNOWN,
    "plugins": custom(_plugins, (), "plugins", "layers, in order: [{name, type}, ...]"),
    # Accepted for old files; each observation source has its own min_obstacle_height.
    "min_obstacle_height": real(0.0, "pre-Hydro, unused: sources set their own"),
    **_STATIC_KEYS,
    **_OBSTACLE_KEYS,
    **_VOXEL_KEYS,
    **_INFLATION_KEYS,
}

_ENABLED = boolean(True, "the layer is used")
STATIC_LAYER: Table = {
    "enabled": _ENABLED,
    **_STATIC_KEYS,
    "first_map_only": boolean(False, "ignore maps after the first one"),
    "subscribe_to_updates": boolean(False, "also read the map's update topic"),
    # The static layer's own default is true (static_layer.cpp).
    "track_unknown_space": boolean(True, "keep the map's unknown cells as NO_INFORMATION"),
    "use_maximum": boolean(False, "combine with the master grid by maximum, not overwrite"),
    "trinary_costmap": boolean(True, "map values are free, lethal or unknown only"),
}
OBSTACLE_LAYER: Table = {
    "enabled": _ENABLED,
    **_OBSTACLE_KEYS,
    "track_unknown_space": _TRACK_UNKNOWN,
    # The obstacle layer reads its own transform_tolerance (obstacle_layer.cpp).
    "transform_tolerance": real(0.2, "how old a sensor transform may be (s)", ge=0),
}
VOXEL_LAYER: Table = {**OBSTACLE_LAYER, **_VOXEL_KEYS}
INFLATION_LAYER: Table = {
    "enabled": _ENABLED,
    **_INFLATION_KEYS,
    "inflate_unknown": boolean(False, "also inflate around unknown cells"),
}

#: Parameters of one observation source (a sub-namespace named in observation_sources).
#: ``topic`` defaults to the source's name; obstacle_range / raytrace_range default to
#: the layer's, as obstacle_layer.cpp looks them up the namespace tree.
SOURCE: Table = {
    "topic": string("", "topic of the sensor data (default: the source's name)"),
    "sensor_frame": string("", "frame of the sensor ('' = the data's own frame)"),
    "observation_persistence": real(0.0, "how long a reading is kept (s); 0 = latest only", ge=0),
    "expected_update_rate": real(
        0.0, "the data must arrive at least this often (s); 0 = any", ge=0
    ),
    "data_type": string(
        "PointCloud", "message type of the data", choices=("LaserScan", "PointCloud", "PointCloud2")
    ),
    "min_obstacle_height": real(0.0, "points lower than this (m) are ignored"),
    "max_obstacle_height": real(2.0, "points higher than this (m) are ignored"),
    "inf_is_valid": boolean(False, "an infinite range is a free ray to range_max"),
    "clearing": boolean(False, "the source clears free space"),
    "marking": boolean(True, "the source marks obstacles"),
    "obstacle_range": real(2.5, "marking range of this source (m)", ge=0),
    "raytrace_range": real(3.0, "clearing range of this source (m)", ge=0),
}

LAYER_TYPES: dict[str, str] = {
    "costmap_2d::StaticLayer": "static",
    "costmap_2d::ObstacleLayer": "obstacle",
    "costmap_2d::VoxelLayer": "voxel",
    "costmap_2d::InflationLayer": "inflation",
}
LAYER_TABLES: dict[str, Table] = {
    "static": STATIC_LAYER,
    "obstacle": OBSTACLE_LAYER,
    "voxel": VOXEL_LAYER,
    "inflation": INFLATION_LAYER,
}
#: Top-level keys copied into each layer of a kind (costmap_2d copyParentParameters,
#: plus the obstacle-layer keys navexec also copies).
INHERITED: dict[str, tuple[str, ...]] = {
    "static": (*_STATIC_KEYS, "track_unknown_space"),
    "obstacle": (*_OBSTACLE_KEYS, "track_unknown_space"),
    "voxel": (*_OBSTACLE_KEYS, *_VOXEL_KEYS, "track_unknown_space"),
    "inflation": tuple(_INFLATION_KEYS),
}
DEFAULT_LAYER_NAMES = ("static_layer", "obstacle_layer", "inflation_layer")

# --------------------------------------------------------------------------- planners

GLOBAL_PLANNER: Table = {
    "lethal_cost": integer(253, "cells at or above lethal_cost - 1 are impassable", ge=1, le=255),
    "neutral_cost": integer(50, "cost of a free cell", ge=0, le=255),
    "cost_factor": real(3.0, "weight of the costmap value in a cell's cost", ge=0),
    "use_dijkstra": boolean(True, "Dijkstra; false: A*"),
    "use_quadratic": boolean(True, "quadratic approximation of the potential"),
    "use_grid_path": boolean(False, "follow grid edges instead of the gradient"),
    "old_navfn_behavior": boolean(False, "mirror navfn exactly"),
    "allow_unknown": boolean(True, "plans may cross unknown cells"),
    "default_tolerance": real(0.0, "a blocked goal may move to a free cell this near (m)", ge=0),
    "visualize_potential": boolean(False, "publish the potential as a point cloud"),
    "publish_potential": boolean(True, "publish the potential as a grid"),
    "publish_scale": integer(100, "scale of the published potential", ge=1),
    "orientation_mode": integer(
        1,
        "headings along the path: 0 none, 1 forward, 2 interpolate, "
        "3 forward-then-interpolate, 4 backward, 5 leftward, 6 rightward",
        ge=0,
        le=6,
    ),
    "orientation_window_size": integer(1, "window for the heading derivative", ge=1),
    "outline_map": boolean(True, "mark the map's border as lethal"),
    "planner_window_x": real(0.0, "size of the planning window in x (m); 0 = whole map"),
    "planner_window_y": real(0.0, "size of the planning window in y (m); 0 = whole map"),
}

DWA: Table = {
    # base_local_planner LocalPlannerLimits (velocities, accelerations, goal)
    "max_vel_trans": real(0.55, "largest translational speed (m/s)", ge=0),
    "min_vel_trans": real(0.1, "smallest translational speed of a moving sample (m/s)", ge=0),
    "max_vel_x": real(0.55, "largest forward velocity (m/s)"),
    "min_vel_x": real(0.0, "smallest x velocity (m/s); negative allows reversing"),
    "max_vel_y": real(0.1, "largest sideways velocity (m/s)"),
    "min_vel_y": real(-0.1, "smallest sideways velocity (m/s)"),
    "max_vel_theta": real(1.0, "largest rotational speed (rad/s)", ge=0),
    "min_vel_theta": real(0.4, "smallest rotational speed of a turning sample (rad/s)", ge=0),
    "acc_lim_x": real(2.5, "x acceleration limit (m/s^2)", ge=0),
    "acc_lim_y": real(2.5, "y acceleration limit (m/s^2)", ge=0),
    # The wiki's name; the dynamic_reconfigure name acc_lim_theta is accepted too.
    "acc_lim_th": real(3.2, "rotational acceleration limit (rad/s^2)", ge=0),
    "acc_lim_trans": real(0.1, "translational acceleration limit (m/s^2)", ge=0),
    "theta_stopped_vel": real(0.1, "below this rotation speed the robot counts as stopped", ge=0),
    "trans_stopped_vel": real(0.1, "below this speed the robot counts as stopped", ge=0),
    # Noetic's .cfg defaults; the wiki says 0.05 and true.
    "yaw_goal_tolerance": real(0.1, "heading tolerance at the goal (rad)", ge=0),
    "xy_goal_tolerance": real(0.1, "position tolerance at the goal (m)", ge=0),
    "prune_plan": boolean(False, "drop the part of the plan behind the robot"),
    "latch_xy_goal_tolerance": boolean(False, "once in position, only rotate"),
    # DWAPlanner.cfg
    "sim_time": real(1.7, "how far ahead trajectories are simulated (s)", gt=0),
    "sim_granularity": real(0.025, "step between collision checks along a trajectory (m)", gt=0),
    "angular_sim_granularity": real(0.1, "step between collision checks in rotation (rad)", gt=0),
    "vx_samples": integer(3, "number of x velocity samples", ge=1),
    "vy_samples": integer(10, "number of y velocity samples", ge=1),
    "vth_samples": integer(20, "number of rotational velocity samples", ge=1),
    # move_base's parameter, looked up from the planner's namespace upward.
    "controller_frequency": real(20.0, "control loop rate (Hz)", gt=0),
    # Noetic's DWAPlanner.cfg defaults (dwa_planner.cpp multiplies the two biases by the
    # costmap resolution); older releases used 32 and 24.
    "path_distance_bias": real(0.6, "weight of staying near the global path", ge=0),
    "goal_distance_bias": real(0.8, "weight of getting near the local goal", ge=0),
    "occdist_scale": real(0.01, "weight of the largest footprint cost along a trajectory", ge=0),
    "twirling_scale": real(0.0, "weight of penalising rotation", ge=0),
    "stop_time_buffer": real(0.2, "time to stop before a collision (s)", ge=0),
    "oscillation_reset_dist": real(0.05, "travel that clears the oscillation flags (m)", ge=0),
    "oscillation_reset_angle": real(0.2, "rotation that clears the oscillation flags (rad)", ge=0),
    "forward_point_distance": real(0.325, "distance of the extra scoring point ahead (m)"),
    "scaling_speed": real(0.25, "speed above which the footprint is scaled (m/s)", ge=0),
    "max_scaling_factor": real(0.2, "largest footprint scaling", ge=0),
    "use_dwa": boolean(True, "sample inside the dynamic window only"),
    "sum_scores": boolean(False, "sum footprint costs instead of taking the maximum"),
    "cheat_factor": real(1.0, "scale of the alignment-cost switch-off distance", ge=0),
    "holonomic_robot": boolean(False, "base_local_planner's flag; DWA reads the y limits"),
    "publish_traj_pc": boolean(False, "publish the sampled trajectories"),
    "publish_cost_grid_pc": boolean(False, "publish the cost grid"),
    "global_frame_id": string("odom", "frame of the published trajectories"),
    "odom_topic": string("odom", "odometry topic for the robot's velocity"),
    "restore_defaults": boolean(False, "dynamic_reconfigure: restore the defaults"),
    # navexec extensions (defaults keep ROS's behaviour).
    "plan_relative_obstacle_cost": boolean(
        False,
        "navexec: score only the footprint cost a trajectory pays beyond what the global "
        "plan pays over the same stretch (gets the long robot through tight passages)",
    ),
    "integration": string(
        "euler", "navexec: rollout integration, ROS's euler steps or the exact arc",
        choices=("euler", "arc"),
    ),
    "footprint_bulge": real(
        0.04, "navexec: overhang of the circle cover of the footprint check (m)", gt=0
    ),
    "short_horizon_retries": integer(
        0, "navexec: when every sample collides within sim_time, score them again over "
        "sim_time/2, sim_time/4, ... this many times", ge=0, le=4,
    ),
    "escape_margin": real(
        0.0, "navexec: when the robot's own pose collides in the footprint check, lethal "
        "cells within this margin (m) of the footprint count as inscribed for that cycle",
        ge=0, le=0.2,
    ),
    "tail_point_distance": real(
        0.0, "navexec: a point this far (m) behind base_link, at each rollout's end, is "
        "scored against the plan as the forward point is (path_distance_bias): the long "
        "body lines up with the plan, 0 = off", ge=0, le=2.0,
    ),
    "goal_rotation_check": string(
        "sim_time", "navexec: check the turn in place at the goal over the whole sim_time "
        "(sim_time, ROS) or only through the heading error and stopping's overshoot "
        "(heading_error)", choices=("sim_time", "heading_error"),
    ),
    "goal_aim": real(
        1.0, "navexec: the controller stops within this fraction of xy_goal_tolerance and "
        "yaw_goal_tolerance; the leg is still judged at the whole tolerances (on the estimate "
        "refined at rest), so the true error has room for the estimate's", gt=0, le=1,
    ),
}
#: Other names DWAPlannerROS accepts: (canonical name, deprecated?).
DWA_ALIASES: dict[str, tuple[str, bool]] = {
    "acc_lim_theta": ("acc_lim_th", False),
    "max_trans_vel": ("max_vel_trans", True),
    "min_trans_vel": ("min_vel_trans", True),
    "max_rot_vel": ("max_vel_theta", True),
    "min_rot_vel": ("min_vel_theta", True),
    "acc_limit_trans": ("acc_lim_trans", True),
    "rot_stopped_vel": ("theta_stopped_vel", True),
}

_FRACTION = {"ge": 0.0, "le": 1.0}


def _implemented(param: Param, values: tuple[str, ...], why: str) -> Param:
    """``param`` (a string choice) refusing the ROS choices navexec lacks, saying so."""

    def convert(value: Any) -> Any:
        v = param.convert(value)
        if v not in values:
            raise BadValueError(f"{show(v)} is not supported: {why}")
        return v

    return dataclasses.replace(param, convert=convert)
AMCL: Table = {
    "min_particles": integer(100, "fewest particles", ge=1),
    "max_particles": integer(5000, "most particles", ge=1),
    "kld_err": real(0.01, "KLD sampling: largest error of the estimated distribution", gt=0, lt=1),
    "kld_z": real(0.99, "KLD sampling: upper standard normal quantile", gt=0, lt=1),
    "update_min_d": real(0.2, "translation before a filter update (m)", ge=0),
    "update_min_a": real(math.pi / 6, "rotation before a filter update (rad)", ge=0),
    "resample_interval": integer(2, "filter updates between resamplings", ge=1),
    "transform_tolerance": real(0.1, "how long the published map->odom is valid (s)", ge=0),
    # amcl_node.cpp's values when the parameters are absent (AMCL.cfg and the wiki say 0).
    "recovery_alpha_slow": real(0.001, "decay of the slow average weight; 0 = off", **_FRACTION),
    "recovery_alpha_fast": real(0.1, "decay of the fast average weight; 0 = off", **_FRACTION),
    "initial_pose_x": real(0.0, "initial pose x (m)"),
    "initial_pose_y": real(0.0, "initial pose y (m)"),
    "initial_pose_a": real(0.0, "initial heading (rad)"),
    "initial_cov_xx": real(0.5 * 0.5, "initial variance in x (m^2)", ge=0),
    "initial_cov_yy": real(0.5 * 0.5, "initial variance in y (m^2)", ge=0),
    "initial_cov_aa": real((math.pi / 12) ** 2, "initial variance of the heading (rad^2)", ge=0),
    "gui_publish_rate": real(-1.0, "rate of the visualisation output (Hz); -1 = off"),
    "save_pose_rate": real(0.5, "rate of saving the pose to parameters (Hz); -1 = off"),
    "use_map_topic": boolean(False, "read the map from the topic, not the service"),
    "first_map_only": boolean(False, "ignore maps after the first one"),
    "selective_resampling": boolean(False, "resample only when the weights spread out"),
    "laser_min_range": real(-1.0, "shortest range used (m); -1 = the sensor's"),
    "laser_max_range": real(-1.0, "longest range used (m); -1 = the sensor's"),
    "laser_max_beams": integer(30, "beams used per scan, spread evenly", ge=2),
    "laser_z_hit": real(0.95, "weight of the hit part of the sensor model", **_FRACTION),
    "laser_z_short": real(0.1, "weight of the short part (beam model)", **_FRACTION),
    "laser_z_max": real(0.05, "weight of the max-range part (beam model)", **_FRACTION),
    "laser_z_rand": real(0.05, "weight of the random part of the sensor model", **_FRACTION),
    "laser_sigma_hit": real(0.2, "standard deviation of the hit part (m)", gt=0),
    "laser_lambda_short": real(0.1, "decay of the short part (beam model)", gt=0),
    "laser_likelihood_max_dist": real(2.0, "largest distance of the likelihood field (m)", gt=0),
    "laser_model_type": _implemented(
        string("likelihood_field", "sensor model",
               choices=("beam", "likelihood_field", "likelihood_field_prob")),
        ("likelihood_field",), "navexec's AMCL has the likelihood_field model only"),
    "odom_model_type": _implemented(
        string("diff", "motion model",
               choices=("diff", "omni", "diff-corrected", "omni-corrected")),
        ("diff", "diff-corrected"), "navexec drives a differential-drive robot: diff and "
        "diff-corrected only"),
    "odom_alpha1": real(0.2, "rotation noise from rotation", ge=0),
    "odom_alpha2": real(0.2, "rotation noise from translation", ge=0),
    "odom_alpha3": real(0.2, "translation noise from translation", ge=0),
    "odom_alpha4": real(0.2, "translation noise from rotation", ge=0),
    "odom_alpha5": real(0.2, "translation noise (omni models only)", ge=0),
    "odom_frame_id": string("odom", "odometry frame"),
    "base_frame_id": string("base_link", "robot base frame"),
    "global_frame_id": string("map", "map frame"),
    "tf_broadcast": boolean(True, "publish map->odom"),
    "do_beamskip": boolean(False, "skip beams most particles disagree with"),
    "beam_skip_distance": real(0.5, "beam skipping: distance from the map (m)", ge=0),
    "beam_skip_threshold": real(0.3, "beam skipping: share of agreeing particles", **_FRACTION),
    "beam_skip_error_threshold": real(0.9, "beam skipping: share of skipped beams", **_FRACTION),
    "restore_defaults": boolean(False, "dynamic_reconfigure: restore the defaults"),
    # navexec extensions (see nav_stack/amcl/filter.py).
    "likelihood_field_from": string(
        "surface", "navexec: distances from wall surfaces (surface) or every occupied cell "
        "(occupied, ROS)", choices=("surface", "occupied"),
    ),
    "likelihood_field_subdivision": integer(
        1, "navexec: likelihood field cells per map cell side (1 = ROS)", ge=1, le=8
    ),
    "recovery_reset": boolean(
        True, "navexec: restart w_slow/w_fast after injecting random poses (True = ROS)"
    ),
}
AMCL_ALIASES: dict[str, tuple[str, bool]] = {
    # amcl_node.cpp reads this misspelled name first.
    "beam_skip_error_threshold_": ("beam_skip_error_threshold", False),
}

#: The recoveries navexec has (the kinds a mission's ``recovery.behaviours`` may name).
RECOVERY_KINDS: tuple[str, ...] = (
    "clear_costmap", "spin_90", "spin_360", "back_up", "wait", "closest_reachable",
    "code_search", "manoeuvre",
)
#: The recoveries that turn the robot in place (left out with clearing_rotation_allowed
#: false).
ROTATING_RECOVERIES: tuple[str, ...] = ("spin_90", "spin_360")
#: move_base's recovery plugin types and the navexec recovery that does their work;
#: ``navexec/<kind>`` names any of navexec's own.
RECOVERY_TYPES: dict[str, str] = {
    "clear_costmap_recovery/ClearCostmapRecovery": "clear_costmap",
    "rotate_recovery/RotateRecovery": "spin_360",
    # clears the costmaps like ClearCostmapRecovery; its speed limit while the robot
    # drives on is not modelled (see the warning in recovery_entries)
    "move_slow_and_clear/MoveSlowAndClear": "clear_costmap",
    **{f"navexec/{k}": k for k in RECOVERY_KINDS if k != "code_search"},
}
#: The parameters of one recovery behaviour's own namespace (``move_base/<name>/...``).
RECOVERY_NAMESPACE: Table = {
    "reset_distance": real(
        3.0, "ClearCostmapRecovery: obstacles farther than this from the robot are "
        "cleared (m)", ge=0),
    "layer_names": custom(lambda v: _string_list(v, "layer_names"), ("obstacle_layer",),
                          "list", "ClearCostmapRecovery: the layers cleared"),
    "force_updating": boolean(False, "ClearCostmapRecovery: update the costmaps at once"),
    "affected_maps": string("both", "ClearCostmapRecovery: which costmaps are cleared",
                            choices=("local", "global", "both")),
}


def _string_list(value: Any, what: str) -> tuple[str, ...]:
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        raise BadValueError(f"{what} must be a list of strings, got {describe(value)}")
    return tuple(value)


def _recovery_behaviors(value: Any) -> tuple[tuple[str, str], ...]:
    """move_base's ``recovery_behaviors``: a list of ``{name, type}``, names unique,
    types that navexec implements (:data:`RECOVERY_TYPES`)."""
    if not isinstance(value, list | tuple):
        raise BadValueError(f"must be a list of {{name: ..., type: ...}}, got {describe(value)}")
    out: list[tuple[str, str]] = []
    for i, item in enumerate(value):
        if not isinstance(item, Mapping) or set(item) != {"name", "type"}:
            raise BadValueError(f"item {i} must be a mapping of name and type, got "
                                f"{describe(item)}")
        name, kind = item["name"], item["type"]
        if not isinstance(name, str) or not name.strip():
            raise BadValueError(f"item {i}: name must be a non-empty string, got {describe(name)}")
        if name in {n for n, _ in out}:
            raise BadValueError(f"item {i}: the name '{name}' is used twice")
        if kind not in RECOVERY_TYPES:
            raise BadValueError(
                f"item {i} ('{name}'): type {show(kind)} is not supported"
                f"{suggest(str(kind), RECOVERY_TYPES)}; navexec has "
                f"{', '.join(t for t in RECOVERY_TYPES if not t.startswith('navexec/'))} "
                "and navexec/<kind> for its own recoveries "
                f"({', '.join(k for k in RECOVERY_KINDS if k != 'code_search')})")
        out.append((name, kind))
    return tuple(out)


def _namespaces(value: Any) -> Mapping[str, Any]:
    if isinstance(value, Mapping) and not value:
        return {}
    raise BadValueError("is filled in by the loader: give each recovery behaviour's "
                        "parameters under its own name (move_base.<name>: {...})")


_NO_SERVICES = ("navexec offers no ROS services; `navexec plan` plans on a map from the "
                "command line")
MOVE_BASE: Table = {
    "planner_frequency": real(0.0, "replanning rate (Hz); 0 = plan on new goals only", ge=0),
    "controller_frequency": real(20.0, "control loop rate (Hz)", gt=0),
    "planner_patience": real(5.0, "time to find a plan before recovery (s)", ge=0),
    "controller_patience": real(15.0, "time without a valid command before recovery (s)", ge=0),
    "conservative_reset_dist": real(
        3.0, "the default clear_costmap recovery clears obstacles farther than this (m); a "
        "mission's recovery.clear_radius wins", ge=0),
    "recovery_behavior_enabled": boolean(True, "run recovery behaviours (false: a leg "
                                               "fails at the first navigation failure)"),
    "clearing_rotation_allowed": boolean(True, "recoveries may rotate in place (false: "
                                               "spin_90 and spin_360 are left out)"),
    "recovery_behaviors": custom(
        _recovery_behaviors, (), "list",
        "recoveries in order, [{name, type}] (empty: the mission's, or navexec's list); "
        "each name's namespace under move_base holds its parameters"),
    "recovery_namespaces": custom(
        _namespaces, {}, "mapping",
        "navexec: the recovery behaviours' own namespaces (move_base/<name>/...), "
        "gathered by the loader"),
    "shutdown_costmaps": not_supported(
        boolean(False, "stop the costmaps while idle"),
        "the costmaps run for the whole mission; navexec is never idle between goals"),
    "oscillation_timeout": real(
        0.0, "time without moving oscillation_distance before recovery (s); 0 = never",
        ge=0),
    "oscillation_distance": real(
        0.5, "moving this far resets the oscillation timer (m)", ge=0),
    "max_planning_retries": integer(-1, "planning attempts before recovery; -1 = unlimited", ge=-1),
    "make_plan_clear_costmap": not_supported(
        boolean(True, "make_plan service clears the costmap first"), _NO_SERVICES),
    "make_plan_add_unreachable_goal": not_supported(
        boolean(True, "make_plan keeps an unreachable goal"), _NO_SERVICES),
    "base_global_planner": string(
        "navfn/NavfnROS", "global planner plugin (navexec plans as global_planner/"
        "GlobalPlanner whatever this says: see the warning)"),
    "base_local_planner": string(
        "base_local_planner/TrajectoryPlannerROS", "local planner plugin (navexec "
        "controls as dwa_local_planner/DWAPlannerROS: see the warning)"),
    "restore_defaults": boolean(False, "dynamic_reconfigure: restore the defaults"),
}
#: The plugins navexec implements, and the section that configures each.
PLANNER_PLUGINS: dict[str, tuple[str, ...]] = {
    "base_global_planner": ("global_planner/GlobalPlanner",),
    "base_local_planner": ("dwa_local_planner/DWAPlannerROS",),
}

# --------------------------------------------------------------------------- not supported

_NO_TOPICS = "navexec publishes no ROS topics; the Rerun log (navexec run --rrd) shows it"
_FIXED_FRAMES = ("frames are fixed: map, odom, base_link, lidar_frame (REP-105); the "
                 "lidar's pose is the profile's lidar.mount")
_IN_PROCESS = ("navexec hands poses between its parts in-process, never stale; late "
               "scans or odometry stop the robot (navexec.guards)")
_FLAT = "navexec's costmaps are 2-D (the LD06 scans one plane): heights are not modelled"
_NO_RECONFIGURE = "navexec has no dynamic_reconfigure: the profile is read at the start"
_BEAM = "navexec's AMCL has the likelihood_field model only (no beam model)"
_BEAMSKIP = "beam skipping is not implemented (ROS has it for likelihood_field_prob only)"
_ONE_MAP = "the map is read once at the start, from the mission's world or --map"

#: ROS parameters the loader accepts but navexec does not honour: name -> (what navexec
#: does instead, the value it behaves as; None: the parameter's default, ANY: none).
UNSUPPORTED: dict[str, tuple[str, Any]] = {
    # costmap_2d
    "robot_base_frame": (_FIXED_FRAMES, None),
    "transform_tolerance": (_IN_PROCESS, None),
    "publish_frequency": (_NO_TOPICS, None),
    "always_send_full_costmap": (_NO_TOPICS, None),
    "footprint_topic": ("the footprint is the profile's (footprint), fixed for the run", None),
    "min_obstacle_height": (_FLAT, None),
    "max_obstacle_height": (_FLAT, None),
    "origin_z": (_FLAT, None),
    "z_resolution": (_FLAT, None),
    "z_voxels": (_FLAT, None),
    "unknown_threshold": (_FLAT, None),
    "mark_threshold": (_FLAT, None),
    "publish_voxel_map": (_NO_TOPICS, None),
    "map_topic": (_ONE_MAP, None),
    "first_map_only": (_ONE_MAP, True),
    "subscribe_to_updates": (_ONE_MAP, None),
    "topic": ("scans come from the profile's lidar (its driver or twin), whatever the "
              "topic", ANY),
    "sensor_frame": (_FIXED_FRAMES, frozenset({"", "lidar_frame"})),
    "observation_persistence": ("the obstacle layer uses the newest scan; "
                                "marking_confirmations and obstacle_timeout keep evidence",
                                None),
    "expected_update_rate": ("a silent lidar stops the robot after "
                             "navexec.guards.scan_max_age", None),
    "data_type": ("navexec's obstacle layer takes the LD06's LaserScan", "LaserScan"),
    "map_type": (f"{_FLAT}; a voxel layer acts as an obstacle layer", None),
    # global_planner
    "use_quadratic": ("navexec's search is an exact 8-connected Dijkstra or A* on the "
                      "cells' costs; no potential is interpolated", ANY),
    "use_grid_path": ("the path always follows the cells of that search", True),
    "old_navfn_behavior": ("navexec's search is its own, neither navfn's nor "
                           "global_planner's potential", None),
    "visualize_potential": (_NO_TOPICS, None),
    "publish_potential": (_NO_TOPICS, False),
    "publish_scale": (_NO_TOPICS, None),
    "planner_window_x": ("the planner always searches the whole map", None),
    "planner_window_y": ("the planner always searches the whole map", None),
    # dwa_local_planner
    "publish_traj_pc": (_NO_TOPICS, None),
    "publish_cost_grid_pc": (_NO_TOPICS, None),
    "global_frame_id": (_FIXED_FRAMES, None),
    "odom_topic": ("odometry comes from the PLC link (or its twin)", None),
    "restore_defaults": (_NO_RECONFIGURE, None),
    # amcl
    "gui_publish_rate": (_NO_TOPICS, None),
    "save_pose_rate": ("the pose is not saved between runs: a floor code localises the "
                       "robot (localise_qr)", -1.0),
    "use_map_topic": (_ONE_MAP, None),
    "laser_z_short": (_BEAM, None),
    "laser_z_max": (_BEAM, None),
    "laser_lambda_short": (_BEAM, None),
    "odom_alpha5": ("only omni motion models use it; navexec's are diff and diff-corrected",
                    None),
    "odom_frame_id": (_FIXED_FRAMES, None),
    "base_frame_id": (_FIXED_FRAMES, None),
    "tf_broadcast": ("map -> odom always goes to the controller (and to a recording)", None),
    "do_beamskip": (_BEAMSKIP, None),
    "beam_skip_distance": (_BEAMSKIP, None),
    "beam_skip_threshold": (_BEAMSKIP, None),
    "beam_skip_error_threshold": (_BEAMSKIP, None),
}
#: Parameters ROS's own nodes accept and never use: they act as in ROS by doing nothing.
ROS_IGNORES = ("acc_lim_trans", "stop_time_buffer", "scaling_speed", "max_scaling_factor",
               "holonomic_robot")


def _mark_unsupported(table: dict[str, Any]) -> None:
    for key, (instead, acts_as) in UNSUPPORTED.items():
        if key in table and isinstance(table[key], Param) and not table[key].unsupported:
            table[key] = not_supported(table[key], instead, acts_as)


for _table in (COSTMAP, STATIC_LAYER, OBSTACLE_LAYER, VOXEL_LAYER, SOURCE, GLOBAL_PLANNER,
               DWA, AMCL, MOVE_BASE):
    _mark_unsupported(_table)

COSTMAP_SECTIONS = ("costmap_common", "global_costmap", "local_costmap")
PLAIN_SECTIONS: dict[str, tuple[Table, dict[str, tuple[str, bool]]]] = {
    "GlobalPlanner": (GLOBAL_PLANNER, {}),
    "DWAPlannerROS": (DWA, DWA_ALIASES),
    "amcl": (AMCL, AMCL_ALIASES),
    "move_base": (MOVE_BASE, {}),
}
ROS_SECTIONS: tuple[str, ...] = (*COSTMAP_SECTIONS, *PLAIN_SECTIONS)


def section_keys(section: str) -> set[str]:
    """Every name a section's schema knows (aliases and default layer names included)."""
    if section in COSTMAP_SECTIONS:
        return {*COSTMAP, *DEFAULT_LAYER_NAMES}
    table, aliases = PLAIN_SECTIONS[section]
    return {*table, *aliases}


# --------------------------------------------------------------------------- checking


@dataclass
class Raw:
    """A costmap sub-namespace (a layer or an observation source), checked later.

    What it is depends on ``plugins`` and ``observation_sources``, which another file
    may set, so it is checked once the whole chain of files is known.
    """

    name: str
    body: Mapping[str, Any]
    ctx: Ctx


@dataclass
class CostmapGiven:
    """The checked top-level values of one costmap section and its sub-namespaces."""

    top: Checked = field(default_factory=dict)
    subs: dict[str, list[Raw]] = field(default_factory=dict)

    def merged(self, other: CostmapGiven) -> CostmapGiven:
        subs = {k: list(v) for k, v in self.subs.items()}
        for k, v in other.subs.items():
            subs.setdefault(k, []).extend(v)
        return CostmapGiven(merge_checked(self.top, other.top), subs)


def check_costmap(body: Any, ctx: Ctx, rep: Report) -> CostmapGiven:
    """Check a costmap section's own keys; keep its sub-namespaces for later."""
    subs: dict[str, list[Raw]] = {}

    def take_mapping(key: str, value: Any, c: Ctx) -> bool:
        if isinstance(value, Mapping):
            subs.setdefault(key, []).append(Raw(key, value, c))
            return True
        return False

    top = check_table(COSTMAP, body, ctx, rep, on_unknown=take_mapping)
    return CostmapGiven(top, subs)


def check_plain(section: str, body: Any, ctx: Ctx, rep: Report) -> Checked:
    """Check a GlobalPlanner / DWAPlannerROS / amcl / move_base section.

    In move_base a mapping under a name the table does not know is a recovery
    behaviour's namespace (``move_base/conservative_reset/reset_distance``): checked
    against :data:`RECOVERY_NAMESPACE` and kept as ``recovery_namespaces``, matched
    with ``recovery_behaviors`` once every file is read."""
    table, aliases = PLAIN_SECTIONS[section]
    if section != "move_base":
        return check_table(table, body, ctx, rep, aliases=aliases)
    spaces: dict[str, Checked] = {}

    def take_namespace(key: str, value: Any, c: Ctx) -> bool:
        if not isinstance(value, Mapping):
            return False
        spaces[key] = build_section(f"move_base.{key}", RECOVERY_NAMESPACE,
                                    check_table(RECOVERY_NAMESPACE, value, c, rep))
        return True

    out = check_table(table, body, ctx, rep, aliases=aliases, on_unknown=take_namespace)
    if spaces:
        old = out.get("recovery_namespaces")
        merged = dict(old.value) if isinstance(old, Given) else {}
        merged.update(spaces)
        out["recovery_namespaces"] = Given(merged, f"{ctx.path}.<recovery>", ctx.file, None)
    return out


# --------------------------------------------------------------------------- results


class CostmapParams(Section):
    """A resolved costmap: its parameters, and each layer as a nested Section.

    ``plugins`` holds the layers in use (from the file, or the pre-Hydro set); each
    layer navexec implements is ``costmap[layer_name]``, and an obstacle layer holds
    its observation sources the same way (``costmap.obstacle_layer.laser_scan_sensor``).
    """

    __slots__ = ()

    def layers(self) -> dict[str, Section]:
        """The layers navexec implements, in plugin order, by name."""
        return {p["name"]: self[p["name"]] for p in self["plugins"] if p["name"] in self}

    def layer_type(self, name: str) -> str:
        """The plugin type of a layer, e.g. ``costmap_2d::InflationLayer``."""
        for p in self["plugins"]:
            if p["name"] == name:
                return p["type"]
        raise KeyError(f"{self.key_path} has no layer {name!r}")

    def sources(self) -> dict[str, Section]:
        """Every observation source of every obstacle layer, by name."""
        out: dict[str, Section] = {}
        for name, layer in self.layers().items():
            if LAYER_TYPES.get(self.layer_type(name)) in ("obstacle", "voxel"):
                for src in layer["observation_sources"].split():
                    if src in layer:
                        out[src] = layer[src]
        return out

    def footprint_array(self) -> np.ndarray | None:
        """The footprint as an (N, 2) array, or None for a round robot (robot_radius)."""
        pts = self["footprint"]
        if not pts:
            return None
        arr = np.array(pts, dtype=float).reshape(-1, 2)
        arr.flags.writeable = False
        return arr


@dataclass(frozen=True)
class NavParams:
    """All navigation parameters, resolved, under their ROS names.

    ``global_costmap`` and ``local_costmap`` already include ``costmap_common``.
    ``nav["DWAPlannerROS"]`` works as well as ``nav.dwa``. ``warnings`` lists the
    warnings of the load that made it.
    """

    costmap_common: CostmapParams
    global_costmap: CostmapParams
    local_costmap: CostmapParams
    global_planner: Section
    dwa: Section
    amcl: Section
    move_base: Section
    warnings: tuple[str, ...] = ()

    def __getitem__(self, ros_name: str) -> Section:
        attr = {"GlobalPlanner": "global_planner", "DWAPlannerROS": "dwa"}.get(ros_name, ros_name)
        if ros_name not in ROS_SECTIONS:
            raise KeyError(f"no ROS section {ros_name!r}{suggest(ros_name, ROS_SECTIONS)}")
        return getattr(self, attr)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict keyed by ROS section name."""
        return {name: thaw(self[name]) for name in ROS_SECTIONS}


# --------------------------------------------------------------------------- resolving


class CostmapResolver:
    """Resolves costmap chains, checking each sub-namespace once, and finds unused ones."""

    def __init__(self, rep: Report) -> None:
        self.rep = rep
        self._cache: dict[tuple[int, str], tuple[Checked, dict[str, list[Raw]]]] = {}
        self._seen: dict[int, Raw] = {}
        self._used: set[int] = set()
        self._layer_names: set[str] = set(DEFAULT_LAYER_NAMES)

    def _check(self, raw: Raw, kind: str, rep: Report) -> tuple[Checked, dict[str, list[Raw]]]:
        """Check a sub-namespace as a layer of ``kind`` or as a source, once."""
        key = (id(raw), kind)
        if key not in self._cache:
            nested: dict[str, list[Raw]] = {}

            def take_mapping(name: str, value: Any, c: Ctx) -> bool:
                if isinstance(value, Mapping):
                    sub = Raw(name, value, c)
                    nested.setdefault(name, []).append(sub)
                    self._seen.setdefault(id(sub), sub)
                    return True
                return False

            if kind == "source":
                checked = check_table(SOURCE, raw.body, raw.ctx, rep)
            else:
                handler = take_mapping if kind in ("obstacle", "voxel") else None
                checked = check_table(
                    LAYER_TABLES[kind], raw.body, raw.ctx, rep, on_unknown=handler
                )
            self._cache[key] = (checked, nested)
        return self._cache[key]

    def resolve(
        self, name: str, chain: list[CostmapGiven], rep: Report | None = None
    ) -> CostmapParams:
        """Defaults <- each section of ``chain`` in turn, as one resolved costmap."""
        rep = rep or self.rep
        cg = CostmapGiven()
        for part in chain:
            cg = cg.merged(part)
        for raws in cg.subs.values():
            for raw in raws:
                self._seen.setdefault(id(raw), raw)
        top = cg.top
        plugins = self._plugins(top)
        self._layer_names.update(n for n, _ in plugins)
        values: dict[str, Any] = {}
        layer_checked: list[tuple[str, str, Checked]] = []
        for lname, ltype in plugins:
            kind = LAYER_TYPES.get(ltype)
            raws = cg.subs.get(lname, [])
            self._used.update(id(r) for r in raws)
            if kind is None:
                g = top.get("plugins")
                rep.warn_for(
                    g.path if g else f"{name}.plugins",
                    f"layer '{lname}' has type '{ltype}', which navexec does not "
                    "implement; it is ignored",
                    g,
                )
                continue
            if lname in COSTMAP:
                g = top["plugins"]
                rep.error(
                    g.path,
                    f"layer name '{lname}' is also a costmap parameter; rename the layer",
                    g.file,
                    g.line,
                )
                continue
            checked: Checked = {}
            nested: dict[str, list[Raw]] = {}
            for raw in raws:
                c, n = self._check(raw, kind, rep)
                checked = merge_checked(checked, c)
                for k, v in n.items():
                    nested.setdefault(k, []).extend(v)
            layer_checked.append((lname, kind, checked))
            values[lname] = self._layer(name, lname, kind, top, checked, nested, cg.subs, rep)
        out: dict[str, Any] = {}
        given: list[str] = []
        for key, p in COSTMAP.items():
            g = top.get(key)
            if g is None:  # show the value the first layer that uses the key has
                for _lname, kind, checked in layer_checked:
                    if key in INHERITED[kind] and key in checked:
                        g = checked[key]
                        break
            out[key] = g.value if g is not None else p.default
            if key in top:
                given.append(key)
        out["plugins"] = tuple(
            Section(f"{name}.plugins[{i}]", {"name": n, "type": t})
            for i, (n, t) in enumerate(plugins)
        )
        out.update(values)
        return CostmapParams(name, out, given)

    @staticmethod
    def _plugins(top: Checked) -> tuple[tuple[str, str], ...]:
        g = top.get("plugins")
        if g is not None and g.value:
            return g.value
        static_map = top["static_map"].value if "static_map" in top else False
        voxel = "map_type" in top and top["map_type"].value == "voxel"
        plugins = [("static_layer", "costmap_2d::StaticLayer")] if static_map else []
        plugins.append(
            ("obstacle_layer", "costmap_2d::VoxelLayer" if voxel else "costmap_2d::ObstacleLayer")
        )
        plugins.append(("inflation_layer", "costmap_2d::InflationLayer"))
        return tuple(plugins)

    def _layer(
        self,
        name: str,
        lname: str,
        kind: str,
        top: Checked,
        checked: Checked,
        nested: dict[str, list[Raw]],
        top_subs: dict[str, list[Raw]],
        rep: Report,
    ) -> Section:
        path = f"{name}.{lname}"
        values: dict[str, Any] = {}
        given: list[str] = []
        origin: dict[str, Given] = {}
        for key, p in LAYER_TABLES[kind].items():
            t = top.get(key) if key in INHERITED[kind] else None
            own = checked.get(key)
            if t is not None and own is not None and t.value != own.value:
                rep.warn(
                    own.path,
                    f"{show(own.value)} is overridden by {t.path} = "
                    f"{show(t.value)} (costmap_2d copies top-level values into the "
                    "layer)",
                    own.file,
                    own.line,
                )
            g = t if t is not None else own
            values[key] = g.value if g is not None else p.default
            if g is not None:
                given.append(key)
                origin[key] = g
        if kind in ("obstacle", "voxel"):
            where = origin.get("observation_sources")
            names = list(dict.fromkeys(values["observation_sources"].split()))
            at = where.path if where else f"{path}.observation_sources"
            if not names and values["enabled"] and where is not None:
                rep.warn_for(at, "is empty: the layer marks nothing (the lidar is not used "
                                 "for obstacles)", where)
            elif len(names) > 1:
                rep.warn_for(at, f"not supported: more than one source; navexec has one lidar "
                                 f"and feeds its scans through '{names[0]}' ("
                                 f"{', '.join(repr(n) for n in names[1:])} not used)", where)
            for src in names:
                raws = nested.get(src, []) + top_subs.get(src, [])
                if not raws:
                    rep.error_for(
                        where.path if where else f"{path}.observation_sources",
                        f"lists '{src}' but there is no '{src}:' block with its parameters",
                        where,
                    )
                    continue
                if src in values:
                    rep.error_for(
                        where.path if where else f"{path}.observation_sources",
                        f"source name '{src}' is also a layer parameter; rename it",
                        where,
                    )
                    continue
                self._used.update(id(r) for r in raws)
                s_checked: Checked = {}
                for raw in raws:
                    s_checked = merge_checked(s_checked, self._check(raw, "source", rep)[0])
                defaults = {
                    "topic": src,
                    "obstacle_range": values["obstacle_range"],
                    "raytrace_range": values["raytrace_range"],
                }
                sec = build_section(f"{path}.{src}", SOURCE, s_checked)
                svalues = {
                    k: (sec[k] if sec.is_set(k) else defaults.get(k, sec[k])) for k in SOURCE
                }
                values[src] = Section(sec.key_path, svalues, [k for k in SOURCE if sec.is_set(k)])
        return Section(path, values, given)

    def report_unused(self) -> None:
        """Warn about every sub-namespace no costmap used as a layer or a source."""
        for key, raw in self._seen.items():
            if key in self._used:
                continue
            if raw.name in self._layer_names:
                self.rep.warn_at(
                    raw.ctx,
                    f"not used: no costmap has a layer '{raw.name}' (see plugins and static_map)",
                )
            else:
                hint = suggest(raw.name, [*self._layer_names, *COSTMAP])
                self.rep.warn_at(raw.ctx, f"not listed in observation_sources{hint}")


def resolve_nav(given: Mapping[str, Any], rep: Report) -> NavParams:
    """Defaults <- the checked values of every ROS section, plus the cross-checks."""
    plain: dict[str, Section] = {}
    for section, (table, _aliases) in PLAIN_SECTIONS.items():
        plain[section] = build_section(section, table, given.get(section, {}))
    dwa_given: Checked = given.get("DWAPlannerROS", {})
    mb_given: Checked = given.get("move_base", {})
    if "controller_frequency" not in dwa_given and "controller_frequency" in mb_given:
        # dwa_planner.cpp searches controller_frequency upward: move_base's counts.
        values = dict(plain["DWAPlannerROS"])
        values["controller_frequency"] = mb_given["controller_frequency"].value
        given_keys = [k for k in values if plain["DWAPlannerROS"].is_set(k)]
        plain["DWAPlannerROS"] = Section("DWAPlannerROS", values, given_keys)
    _cross_checks(plain, given, rep)
    _move_base_checks(plain["move_base"], mb_given, rep)

    resolver = CostmapResolver(rep)
    parts = {s: given.get(s) or CostmapGiven() for s in COSTMAP_SECTIONS}
    glob = resolver.resolve("global_costmap", [parts["costmap_common"], parts["global_costmap"]])
    loc = resolver.resolve("local_costmap", [parts["costmap_common"], parts["local_costmap"]])
    resolver.report_unused()
    _frame_checks(glob, loc, parts, rep)
    # costmap_common on its own, for reference; its problems were reported above.
    common = resolver.resolve("costmap_common", [parts["costmap_common"]], Report(quiet=True))
    return NavParams(
        common,
        glob,
        loc,
        plain["GlobalPlanner"],
        plain["DWAPlannerROS"],
        plain["amcl"],
        plain["move_base"],
    )


def _given_in(key: str, parts: Mapping[str, CostmapGiven], *sections: str) -> Given | None:
    """Where ``key`` was last written among ``sections`` (later ones win)."""
    found = None
    for sec in sections:
        g = parts[sec].top.get(key)
        found = g if g is not None else found
    return found


def _frame_checks(glob: CostmapParams, loc: CostmapParams, parts: Mapping[str, CostmapGiven],
                  rep: Report) -> None:
    """What navexec fixes about the costmaps: the global one covers the whole map in
    ``map``; the local one rolls with the robot in ``odom``."""
    chain = ("costmap_common", "global_costmap")
    if glob["rolling_window"]:
        g = _given_in("rolling_window", parts, *chain)
        rep.warn_for(g.path if g else "global_costmap.rolling_window",
                     "not supported: navexec's global costmap always covers the whole map "
                     "at the map's resolution (its width, height, resolution and origin are "
                     "the map's); a rolling window is the local costmap's", g)
    for costmap, frame, sections in ((glob, "map", chain),
                                     (loc, "odom", ("costmap_common", "local_costmap"))):
        g = _given_in("global_frame", parts, *sections)
        if g is not None and g.value != frame:  # (ROS's default 'map' for both is unset)
            rep.warn_for(g.path,
                         f"not supported: {show(costmap['global_frame'])}; the "
                         f"{sections[-1].split('_')[0]} costmap is kept in '{frame}' "
                         "(REP-105)", g)


def _move_base_checks(mb: Section, given: Checked, rep: Report) -> None:
    """The plugins navexec replaces, and the recovery namespaces no entry names."""
    for key, implemented in PLANNER_PLUGINS.items():
        g = given.get(key)
        if g is not None and g.value not in implemented:
            doing = implemented[0]
            rep.warn_for(g.path, f"not supported: {show(g.value)}; navexec always runs "
                                 f"{doing}, configured by its section "
                                 f"({'GlobalPlanner' if 'global' in key else 'DWAPlannerROS'})",
                         g)
    names = {n for n, _ in mb.recovery_behaviors}
    for name, t in mb.recovery_behaviors:
        if t == "move_slow_and_clear/MoveSlowAndClear":
            g = given["recovery_behaviors"]
            rep.warn_for(g.path, f"'{name}' (MoveSlowAndClear) clears the costmaps; its "
                                 "speed limit afterwards is not supported (set the DWA "
                                 "limits instead)", g)
    spaces = given.get("recovery_namespaces")
    for name in (spaces.value if spaces is not None else {}):
        if name not in names:
            rep.warn_for(f"move_base.{name}", "unknown key: not a parameter, and no entry "
                         f"of recovery_behaviors is named '{name}'"
                         f"{suggest(name, [*MOVE_BASE, *names])}", spaces)


def _cross_checks(plain: Mapping[str, Section], given: Mapping[str, Any], rep: Report) -> None:
    """Checks that involve two parameters: each names both keys."""
    pairs = [
        ("DWAPlannerROS", "min_vel_x", "max_vel_x"),
        ("DWAPlannerROS", "min_vel_y", "max_vel_y"),
        ("DWAPlannerROS", "min_vel_trans", "max_vel_trans"),
        ("DWAPlannerROS", "min_vel_theta", "max_vel_theta"),
        ("amcl", "min_particles", "max_particles"),
    ]
    for section, lo, hi in pairs:
        sec, checked = plain[section], given.get(section, {})
        if sec[lo] > sec[hi]:
            blame = checked.get(lo) or checked.get(hi)
            rep.error_for(
                ref(section, lo, checked),
                f"must be <= {ref(section, hi, checked)} ({show(sec[hi])}), got {show(sec[lo])}",
                blame,
            )
    _dwa_work(plain["DWAPlannerROS"], given.get("DWAPlannerROS", {}), rep)
    amcl, checked = plain["amcl"], given.get("amcl", {})
    if 0 <= amcl["laser_max_range"] < amcl["laser_min_range"]:
        blame = checked.get("laser_min_range") or checked.get("laser_max_range")
        rep.error_for(
            ref("amcl", "laser_min_range", checked),
            f"must be <= {ref('amcl', 'laser_max_range', checked)} "
            f"({show(amcl['laser_max_range'])}), got {show(amcl['laser_min_range'])}",
            blame,
        )


#: Most trajectory poses DWA may roll out in one control cycle (samples × steps). The
#: reference robot's tuning needs 16,000 (20 × 40 samples of 20 steps) and scores them
#: in about 5 ms here; 250,000 is some 80 ms, the most a 5 Hz loop on a Pi-class board
#: can give it. More is a typo (``vx_samples: 1e6``) that would exhaust memory.
DWA_MAX_ROLLOUT_POSES = 250_000


def dwa_rollout_poses(dwa: Mapping[str, Any]) -> int:
    """An upper bound of the poses DWA rolls out per cycle with these parameters: the
    samples of each velocity axis (one where its range is empty) times the steps of
    the fastest sample (:func:`nav_stack.dwa.trajectories.step_counts`)."""
    def axis(lo: str, hi: str, n: str) -> int:
        return 1 if dwa[lo] == dwa[hi] else max(2, int(dwa[n])) + 1  # + the 0 between
    samples = (axis("min_vel_x", "max_vel_x", "vx_samples")
               * axis("min_vel_y", "max_vel_y", "vy_samples")
               * (max(2, int(dwa["vth_samples"])) + 1))
    t = float(dwa["sim_time"])
    steps = math.ceil(max(float(dwa["max_vel_trans"]) * t / float(dwa["sim_granularity"]),
                          float(dwa["max_vel_theta"]) * t / float(dwa["angular_sim_granularity"]),
                          1.0))
    return samples * steps


def _dwa_work(dwa: Section, checked: Checked, rep: Report) -> None:
    """Refuse a DWA configuration whose rollout would not fit a control cycle."""
    keys = ("vx_samples", "vy_samples", "vth_samples", "sim_time", "sim_granularity",
            "angular_sim_granularity")
    try:
        n = dwa_rollout_poses(dwa)
    except (OverflowError, ValueError):
        n = math.inf
    if n > DWA_MAX_ROLLOUT_POSES:
        shown = f"about {n:.3g}" if n < 10**300 else "more than 1e300"  # past any float
        blame = next((checked[k] for k in keys if k in checked), None)
        rep.error_for(
            ref("DWAPlannerROS", next((k for k in keys if k in checked), "vx_samples"), checked),
            f"DWA would roll out {shown} trajectory poses per control cycle "
            f"(samples of vx x vy x vth times the steps of sim_time / sim_granularity), "
            f"more than {DWA_MAX_ROLLOUT_POSES}: fewer samples, a shorter sim_time or a "
            "coarser granularity", blame)


def param_table(section: str) -> Mapping[str, Param]:
    """The parameter table of a ROS section (the costmap one for the three costmaps)."""
    if section in COSTMAP_SECTIONS:
        return COSTMAP
    return PLAIN_SECTIONS[section][0]
