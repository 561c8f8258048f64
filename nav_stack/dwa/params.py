"""Parameters of the DWA local planner, under dwa_local_planner's names and defaults.

:class:`DWAParams` holds the ``DWAPlannerROS`` parameters the planner uses, with the
Noetic defaults (``DWAPlanner.cfg`` and base_local_planner's ``LocalPlannerLimits``).
Build it from a resolved profile section with :meth:`DWAParams.from_section`
(``DWAParams.from_section(profile.nav.dwa)``) or from keywords. These fields are
navexec's own and keep ROS's behaviour by default: ``integration``,
``plan_relative_obstacle_cost``, ``footprint_bulge``, ``short_horizon_retries``,
``escape_margin``, ``tail_point_distance``, ``goal_rotation_check`` and
``judged_xy_goal_tolerance`` (0: off;
:meth:`~nav_stack.dwa.planner.DWAPlanner.from_profile` sets it to the profile's
``xy_goal_tolerance`` when ``goal_aim`` shrinks the one the planner aims at).

Parameters ROS reads but does not use in its DWA are accepted and ignored:
``scaling_speed`` and ``max_scaling_factor`` (the obstacle critic computes its
footprint scale and never applies it: ``ObstacleCostFunction::footprintCost`` drops
the ``scale`` argument), ``stop_time_buffer``, ``acc_lim_trans`` and
``holonomic_robot`` (the y limits decide).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from navexec.nav_stack.errors import InputError

INTEGRATIONS = ("euler", "arc")
GOAL_ROTATION_CHECKS = ("sim_time", "heading_error")


@dataclass(frozen=True)
class DWAParams:
    """The DWA planner's parameters (metres, radians, seconds; ROS names).

    ``acc_lim_th`` is the rotational acceleration limit, read by ROS's DWA as
    ``acc_lim_theta`` (the configuration accepts both names).

    navexec additions: ``integration`` — ``"euler"`` rolls trajectories out as ROS
    does (forward Euler, the heading of the step's start), ``"arc"`` integrates the
    constant-velocity arc exactly (only with ``use_dwa``);
    ``plan_relative_obstacle_cost`` — score only the footprint cost a trajectory
    pays *beyond* what the plan itself pays over the same stretch (see
    :mod:`nav_stack.dwa.planner`; False: ROS's absolute cost); ``footprint_bulge`` — how far the
    footprint checker's circle cover may exceed the footprint (m);
    ``goal_rotation_check`` — ``"sim_time"`` checks the turn in place at the goal as
    ROS does, the command held for the whole ``sim_time`` (4 s at 0.5 rad/s is more
    than 110°), ``"heading_error"`` only as far as the turn goes: the heading error
    plus the overshoot of stopping from that speed (a long body that can turn the
    9° it needs is then not refused for a 110° sweep it would never make).
    """

    max_vel_trans: float = 0.55
    min_vel_trans: float = 0.1
    max_vel_x: float = 0.55
    min_vel_x: float = 0.0
    max_vel_y: float = 0.1
    min_vel_y: float = -0.1
    max_vel_theta: float = 1.0
    min_vel_theta: float = 0.4
    acc_lim_x: float = 2.5
    acc_lim_y: float = 2.5
    acc_lim_th: float = 3.2
    acc_lim_trans: float = 0.1
    theta_stopped_vel: float = 0.1
    trans_stopped_vel: float = 0.1
    yaw_goal_tolerance: float = 0.1
    xy_goal_tolerance: float = 0.1
    prune_plan: bool = False
    latch_xy_goal_tolerance: bool = False
    sim_time: float = 1.7
    sim_granularity: float = 0.025
    angular_sim_granularity: float = 0.1
    vx_samples: int = 3
    vy_samples: int = 10
    vth_samples: int = 20
    controller_frequency: float = 20.0
    path_distance_bias: float = 0.6
    goal_distance_bias: float = 0.8
    occdist_scale: float = 0.01
    twirling_scale: float = 0.0
    stop_time_buffer: float = 0.2
    oscillation_reset_dist: float = 0.05
    oscillation_reset_angle: float = 0.2
    forward_point_distance: float = 0.325
    scaling_speed: float = 0.25
    max_scaling_factor: float = 0.2
    use_dwa: bool = True
    sum_scores: bool = False
    cheat_factor: float = 1.0
    holonomic_robot: bool = False
    integration: str = "euler"
    plan_relative_obstacle_cost: bool = False
    footprint_bulge: float = 0.04
    short_horizon_retries: int = 0
    escape_margin: float = 0.0
    tail_point_distance: float = 0.0
    goal_rotation_check: str = "sim_time"
    judged_xy_goal_tolerance: float = 0.0

    def __post_init__(self) -> None:
        problems: list[str] = []
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("float", float) and not (isinstance(v, int | float) and math.isfinite(v)):
                problems.append(f"{f.name} must be a finite number, got {v!r}")
        positive = ("sim_time", "sim_granularity", "angular_sim_granularity",
                    "controller_frequency", "footprint_bulge")
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, int | float) and not v > 0:
                problems.append(f"{name} must be > 0, got {v}")
        non_negative = ("max_vel_trans", "max_vel_theta", "acc_lim_x", "acc_lim_y", "acc_lim_th",
                        "theta_stopped_vel", "trans_stopped_vel", "yaw_goal_tolerance",
                        "xy_goal_tolerance", "path_distance_bias", "goal_distance_bias",
                        "occdist_scale", "twirling_scale", "oscillation_reset_dist",
                        "oscillation_reset_angle", "cheat_factor", "tail_point_distance",
                        "judged_xy_goal_tolerance")
        for name in non_negative:
            v = getattr(self, name)
            if isinstance(v, int | float) and v < 0:
                problems.append(f"{name} must be >= 0, got {v}")
        for name in ("vx_samples", "vy_samples", "vth_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                problems.append(f"{name} must be an integer >= 1, got {v!r}")
        for lo, hi in (("min_vel_x", "max_vel_x"), ("min_vel_y", "max_vel_y")):
            a, b = getattr(self, lo), getattr(self, hi)
            if isinstance(a, int | float) and isinstance(b, int | float) and a > b:
                problems.append(f"{lo} ({a}) must be <= {hi} ({b})")
        if self.integration not in INTEGRATIONS:
            problems.append(f"integration must be one of {INTEGRATIONS}, got {self.integration!r}")
        if self.goal_rotation_check not in GOAL_ROTATION_CHECKS:
            problems.append(f"goal_rotation_check must be one of {GOAL_ROTATION_CHECKS}, got "
                            f"{self.goal_rotation_check!r}")
        if problems:
            raise InputError("DWAPlannerROS: " + "; ".join(problems))

    @property
    def sim_period(self) -> float:
        """One control period, 1 / controller_frequency (ROS ``sim_period_``)."""
        return 1.0 / self.controller_frequency

    @classmethod
    def from_section(cls, section: Mapping[str, Any], **overrides: Any) -> DWAParams:
        """From a resolved ``DWAPlannerROS`` section (``profile.nav.dwa``) or any mapping
        with ROS names; missing keys keep the ROS defaults, ``overrides`` win."""
        names = {f.name for f in fields(cls)}
        values: dict[str, Any] = {}
        aliases = {"acc_lim_theta": "acc_lim_th"}
        for key, value in section.items():
            name = aliases.get(key, key)
            if name in names:
                values[name] = value
        for key, value in overrides.items():
            if key not in names:
                raise InputError(f"DWAPlannerROS: unknown parameter {key!r}")
            values[key] = value
        for f in fields(cls):
            v = values.get(f.name)
            if f.type in ("float", float) and isinstance(v, int) and not isinstance(v, bool):
                values[f.name] = float(v)
        return cls(**values)
