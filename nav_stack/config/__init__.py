"""Configuration: the robot profile and ROS navigation parameter files.

``load_profile("missions/robots/reference.yaml")`` gives a checked, read-only
:class:`RobotProfile`: ``profile.robot``, ``profile.lidar``, ``profile.camera``,
``profile.plc`` and ``profile.nav`` (the ROS sections under their ROS names, e.g.
``profile.nav.dwa["sim_time"]`` or ``profile.nav.local_costmap.inflation_radius``).
ROS parameter files load as they are (:func:`load_ros_params`) and can be laid on a
profile (:func:`merge`). Every bad value is named by its key path in one
:class:`~nav_stack.errors.ConfigError`; unknown keys are warnings that suggest the
key probably meant.
"""

from __future__ import annotations

from navexec.nav_stack.config.profile import (
    PLC_WATCHDOG_S,
    RobotProfile,
    load_config,
    load_profile,
    load_ros_params,
    merge,
    parse_profile,
    parse_profile_text,
)
from navexec.nav_stack.config.ros import (
    ROS_SECTIONS,
    CostmapParams,
    NavParams,
    param_table,
    parse_footprint_string,
)
from navexec.nav_stack.config.schema import Param, Section

__all__ = [
    "PLC_WATCHDOG_S",
    "ROS_SECTIONS",
    "CostmapParams",
    "NavParams",
    "Param",
    "RobotProfile",
    "Section",
    "load_config",
    "load_profile",
    "load_ros_params",
    "merge",
    "param_table",
    "parse_footprint_string",
    "parse_profile",
    "parse_profile_text",
]
