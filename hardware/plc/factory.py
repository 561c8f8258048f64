"""Build the PLC link and the PLC twin from a robot profile."""

from __future__ import annotations

from navexec.hardware.plc.link import PlcLink
from navexec.hardware.plc.transport import AdsTransport, Transport
from navexec.hardware.plc.twin import PlcTwin, WheelErrors
from navexec.nav_stack.clock import Clock
from navexec.nav_stack.config import RobotProfile
from navexec.nav_stack.geometry import Pose2D


def ads_transport(profile: RobotProfile, ip: str | None = None, ams_net_id: str | None = None):
    """A factory of fresh ADS transports to the profile's PLC (or the given address)."""
    plc = profile.plc
    ip = ip or plc.ip
    net_id = ams_net_id or plc.ams_net_id

    def make() -> Transport:
        return AdsTransport(net_id, ip, port=plc.port)

    return make


def link_kwargs(profile: RobotProfile) -> dict:
    """The :class:`PlcLink` settings of a profile: rates, deadline, back-off, limits."""
    plc = profile.plc
    dwa = profile.nav.dwa
    return {
        "cycle_hz": plc.cycle_hz,
        "command_deadline": plc.command_deadline,
        "handshake_timeout": plc.handshake_timeout,
        "backoff_min": plc.reconnect_backoff_min,
        "backoff_max": plc.reconnect_backoff_max,
        "max_linear": max(abs(dwa.max_vel_x), abs(dwa.min_vel_x), dwa.max_vel_trans),
        "max_angular": dwa.max_vel_theta,
        "auto_reset": plc.estop_auto_reset,
        "reset_symbol": plc.reset_button_symbol or None,
    }


def link_from_profile(profile: RobotProfile, clock: Clock, transport_factory=None) -> PlcLink:
    """A :class:`PlcLink` with the profile's settings, over ADS unless told otherwise."""
    return PlcLink(transport_factory or ads_transport(profile), clock, **link_kwargs(profile))


def twin_from_profile(
    profile: RobotProfile,
    errors: WheelErrors | None = None,
    seed: int = 0,
    start_pose: Pose2D | None = None,
) -> PlcTwin:
    """A PLC twin configured like the profile's robot (wheel base, encoders, ramps)."""
    r = profile.robot
    lim = r.limits
    return PlcTwin(
        wheel_base=r.wheel_base,
        scaling_factor=r.encoder_scaling_factor,
        wheel_acc=lim.wheel_acc,
        wheel_max_acc=lim.wheel_max_acc,
        wheel_max_vel=lim.wheel_max_vel,
        errors=errors,
        seed=seed,
        start_pose=start_pose or Pose2D(),
    )
