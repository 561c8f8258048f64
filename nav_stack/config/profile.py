"""The robot profile: the robot, its lidar, camera and PLC, and the navigation parameters.

A profile file has the sections ``robot``, ``lidar``, ``camera``, ``plc`` and
``navigation`` (the ROS sections under their ROS names). The same loader also takes
ROS parameter files as a ROS user has them: ``reference_params.yaml`` (ROS sections
at the top level, plus ``lidar_frame_transform`` and ``camera``), and split files
such as ``dwa_local_planner_params.yaml`` with or without their top-level
namespace. A file without one gets its section from ``section=``, else from its
name, else from the section whose parameters its keys are. A roslaunch XML file
(``.launch``, ``.launch.xml``, ``.xml``) gives the ``<param>`` and ``<rosparam>``
values of its amcl and move_base nodes (:mod:`nav_stack.config.launch_xml`).

A profile may list its robot's ROS files as they are, ``ros_params: [file, ...]``
(paths relative to the profile's folder): each is laid on the profile in turn, as if
listed after it (``load_profile(profile)`` is ``load_config([profile, *files])``), so
"this robot" is one file whatever the mission.

Defaults: the navigation parameters default to the ROS defaults, so an empty file
is valid; ``robot``, ``lidar``, ``camera`` and ``plc`` default to the reference
robot (``missions/robots/reference.yaml`` writes the same values out). Every
problem in every file is collected and raised as one
:class:`~nav_stack.errors.ConfigError`; warnings (unknown keys, with the key probably
meant) go to the ``nav_stack.config`` logger and to ``profile.warnings``.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import logging
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navexec.nav_stack.config import ros
from navexec.nav_stack.config.launch_xml import is_launch_file, read_launch
from navexec.nav_stack.config.schema import (
    BadValueError,
    Checked,
    Ctx,
    Group,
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
    number_list,
    real,
    ref,
    show,
    string,
    suggest,
    thaw,
)
from navexec.nav_stack.config.tuning import NAVEXEC
from navexec.nav_stack.config.yamlio import parse_yaml, read_yaml
from navexec.nav_stack.errors import ConfigError

log = logging.getLogger("navexec.nav_stack.config")

#: The PLC forces the velocity to zero when ``ros_coms`` has not risen for this long (s).
PLC_WATCHDOG_S = 0.150
#: The PLC's cycle (s, robot.md): an edge is seen up to one cycle after it is written,
#: and the watchdog counts that cycle, so edges must come a cycle inside its time.
PLC_CYCLE_S = 0.010

REFERENCE_FOOTPRINT: tuple[tuple[float, float], ...] = (
    (0.123, 0.32),
    (0.123, 0.1325),
    (0.1835, 0.1325),
    (0.1835, -0.1325),
    (0.123, -0.1325),
    (0.123, -0.32),
    (0.0, -0.32),
    (0.0, -0.3675),
    (-0.662, -0.3675),
    (-0.662, -0.115),
    (-0.752, -0.115),
    (-0.752, 0.115),
    (-0.662, 0.115),
    (-0.662, 0.32),
)

# --------------------------------------------------------------------------- converters


def _vec3(value: Any) -> tuple[float, ...]:
    return number_list(value, 3, "list [x, y, z]")


def _quaternion(value: Any) -> tuple[float, ...]:
    q = number_list(value, 4, "list [x, y, z, w]")
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > 1e-3:
        raise BadValueError(f"must be a unit quaternion [x, y, z, w], its norm is {norm:.6g}")
    return q


def _pixel(value: Any) -> tuple[float, ...]:
    return number_list(value, 2, "pixel [u, v]")


def _sectors(value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list | tuple):
        raise BadValueError(f"must be a list of [start, end] angles (rad), got {describe(value)}")
    out = []
    for i, item in enumerate(value):
        try:
            start, end = number_list(item, 2, "pair [start, end]")
        except BadValueError as exc:
            raise BadValueError(f"sector {i} {exc}") from None
        out.append((start, end))
    return tuple(out)


def _device(value: Any) -> int | str:
    if isinstance(value, str):
        if not value.strip():
            raise BadValueError("must not be empty")
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise BadValueError(f"must be a camera index >= 0 or a device path, got {describe(value)}")
    return value


_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)\Z", re.ASCII)


def check_host(value: Any) -> str:
    """An IPv4/IPv6 address or a DNS host name (RFC 1123), or :class:`BadValueError`:
    what the socket layer would choke on (``'\\x80'``) is refused here, named."""
    if not isinstance(value, str) or not value:
        raise BadValueError(f"must be an IP address or host name, got {describe(value)}")
    try:
        ipaddress.ip_address(value)
        return value
    except ValueError:
        pass
    name = value[:-1] if value.endswith(".") else value
    if len(name) > 253 or not all(_HOST_LABEL.match(p) for p in name.split(".")):
        raise BadValueError(
            f"must be an IP address (192.168.1.20) or host name (plc.local), got {show(value)}")
    return value


def check_ams_net_id(value: Any) -> str:
    """An AMS Net ID ``a.b.c.d.e.f`` (six numbers 0..255), or :class:`BadValueError`."""
    if not isinstance(value, str):
        raise BadValueError(f"must be a string like '5.12.82.1.1.1', got {describe(value)}")
    parts = value.split(".")
    if len(parts) != 6 or not all(p.isdigit() and len(p) <= 3 and int(p) <= 255 for p in parts):
        raise BadValueError(
            f"must be six numbers 0..255 joined by dots (a.b.c.d.1.1), got {show(value)}"
        )
    return value


def _footprint_polygon(value: Any) -> tuple[tuple[float, float], ...]:
    points = ros.to_footprint(value)
    if not points:
        raise BadValueError("needs at least 3 points, got 0")
    return points


# --------------------------------------------------------------------------- tables

ROBOT: Table = {
    "name": string("reference", "name of the robot"),
    "wheel_base": real(0.54538, "distance between the driven wheels, calibrated (m)", gt=0),
    "wheel_base_nominal": real(0.550, "distance between the driven wheels, by design (m)", gt=0),
    "wheel_diameter": real(0.101, "effective wheel diameter, calibrated (m)", gt=0),
    "wheel_diameter_nominal": real(0.100, "wheel diameter, by design (m)", gt=0),
    "encoder_scaling_factor": real(
        1.534e-5, "wheel travel per encoder increment at the nominal diameter (m)", gt=0
    ),
    "footprint": custom(
        _footprint_polygon,
        REFERENCE_FOOTPRINT,
        "footprint",
        "outline of the body, [[x, y], ...] in base_link (m)",
    ),
    "limits": Group(
        {
            "wheel_max_vel": real(0.5, "largest wheel speed (m/s)", gt=0),
            "wheel_acc": real(0.5, "wheel acceleration of the motion controller (m/s^2)", gt=0),
            "wheel_max_acc": real(1.0, "largest wheel acceleration (m/s^2)", gt=0),
        },
        "per-wheel limits set in the motion controller",
    ),
}

_MOUNT: Table = {
    "translation": custom(
        _vec3, (0.0958, 0.0, 0.0742), "vec3", "position of lidar_frame in base_link [x, y, z] (m)"
    ),
    "rotation_xyzw": custom(
        _quaternion,
        (0.0, 0.0, 1.0, 0.0),
        "quaternion",
        "orientation of lidar_frame in base_link [x, y, z, w]",
    ),
}

LIDAR: Table = {
    "model": string("LD06", "lidar model"),
    "port": string("/dev/ttyAMA0", "serial port", nonempty=True),
    "baudrate": integer(230400, "serial speed (baud)", gt=0),
    "frame": string("lidar_frame", "frame of the scans", nonempty=True),
    "mount": Group(_MOUNT, "where the lidar sits on the robot (base_link -> frame)"),
    "range_min": real(0.02, "shortest valid range (m)", ge=0),
    "range_max": real(12.0, "longest valid range (m)", gt=0),
    "scan_hz": real(10.0, "turns per second (Hz)", gt=0),
    "samples_per_s": real(4500.0, "measurements per second", gt=0),
    "range_noise": real(
        0.045, "range error, one standard deviation (m): the simulated lidar's noise, and "
        "the collision monitor's scan median keeps to neighbours within 3·√2 times it of "
        "each ray's range", ge=0),
    "median_scans": integer(
        1, "that median takes each ray's returns from this many newest scans (this one "
        "included), the earlier ones moved by the odometry to where it was taken: a "
        "standing surface is placed √n times better, a walking person is seen half their "
        "span late (the monitor allows for it); 1: this scan only (the default: with 3 "
        "the scenario suites met more runs but collided more, see the README)",
        ge=1, le=10),
    "blind_sectors": custom(
        _sectors,
        (),
        "sectors",
        "sectors the robot's body hides, [[start, end], ...] (rad, lidar_frame)",
    ),
    "self_filter_margin": real(
        0.0, "points inside the footprint or this close outside it are the robot itself (m)",
        ge=0,
    ),
    "self_filter_depth": real(
        0.06, "navexec: points less than this far inside the footprint are kept (m): an "
        "obstacle touching the body, seen through the range error", ge=0,
    ),
}

CAMERA: Table = {
    "device": custom(_device, 0, "device", "camera index or device path"),
    "width": integer(640, "image width (px)", gt=0),
    "height": integer(480, "image height (px)", gt=0),
    "meters_per_pixel": real(0.0008125, "scale on the floor (m/px)", gt=0),
    "robot_axis_pixel": custom(
        _pixel, (320.0, 258.0), "pixel", "pixel [u, v] where the rotation axis appears"
    ),
    "fps": real(30.0, "frames per second", gt=0),
}

PLC: Table = {
    # Placeholders that reach the simulator; set the real PLC's address here.
    "ip": custom(check_host, "127.0.0.1", "host", "IP address or host name of the PLC"),
    "ams_net_id": custom(
        check_ams_net_id, "127.0.0.1.1.1", "ams_net_id", "AMS Net ID of the PLC (a.b.c.d.1.1)"
    ),
    "port": integer(851, "ADS port of the PLC program", ge=1, le=65535),
    "cycle_hz": real(50.0, "rate of the command/odometry exchange (Hz; at most the PLC's "
                     "100 Hz cycle)", gt=0, le=100),
    "heartbeat_max_period": real(0.1, "longest time between two ros_coms toggles (s)", gt=0),
    "command_deadline": real(0.25, "a command older than this is replaced by zero (s; at "
                             "most 1 s, the time the robot may drive on a command nobody "
                             "renews)", gt=0, le=1.0),
    "handshake_timeout": real(5.0, "time allowed for ros_ready after ros_start (s)", gt=0),
    "reconnect_backoff_min": real(0.1, "first wait before reconnecting (s)", gt=0),
    "reconnect_backoff_max": real(1.0, "longest wait before reconnecting (s)", gt=0),
    "symbol_prefix": string("GVL.", "prefix of the PLC's variable names"),
    "reset_button_symbol": string(
        "", "navexec: the PLC's BOOL wired to the reset button, e.g. GVL.estop_reset; a "
        "rising edge resets an emergency stop (empty: the operator resets with navexec "
        "reset)"),
    "estop_auto_reset": boolean(
        False, "navexec: after an emergency stop, power the axes again by themselves once "
        "the button is released (bench tests only: IEC 60204-1 wants a deliberate reset)"),
}

EXECUTIVE: Table = {
    # The control thread shares the interpreter lock with the device readers, the
    # camera decode and the servers; Python's default 5 ms lets each of them keep the
    # control thread waiting that long every time it wants the lock back.
    "thread_switch_interval": real(
        0.001, "longest time another thread keeps the control thread waiting for the "
        "interpreter lock on the robot (s; Python's default is 0.005)", gt=0, le=0.1,
    ),
}

LIDAR_FRAME_TRANSFORM: Table = _MOUNT

PROFILE_TABLES: dict[str, Table] = {
    "robot": ROBOT, "lidar": LIDAR, "camera": CAMERA, "plc": PLC, "executive": EXECUTIVE,
    "navexec": NAVEXEC,
}
DOCUMENT_KEYS: tuple[str, ...] = (
    *PROFILE_TABLES,
    "navigation",
    *ros.ROS_SECTIONS,
    "lidar_frame_transform",
)

#: The profile's key listing the robot's ROS parameter files (not a section).
ROS_PARAMS_KEY = "ros_params"
#: Deepest chain of files naming further files in ``ros_params``.
ROS_PARAMS_DEPTH = 8


#: File-name hints for a file without its namespace: (part of the name, section).
FILE_NAME_SECTIONS: tuple[tuple[str, str], ...] = (
    ("costmap_common", "costmap_common"),
    ("global_costmap", "global_costmap"),
    ("local_costmap", "local_costmap"),
    ("global_planner", "GlobalPlanner"),
    ("dwa", "DWAPlannerROS"),
    ("amcl", "amcl"),
    ("move_base", "move_base"),
)

# --------------------------------------------------------------------------- results


@dataclass
class _Given:
    """Every checked value of a load, by section, kept so files can be laid on top."""

    sections: dict[str, Any] = field(default_factory=dict)
    file_warnings: list[Any] = field(default_factory=list)
    all_warnings: list[Any] = field(default_factory=list)

    def add(self, section: str, checked: Any) -> None:
        old = self.sections.get(section)
        if section in ros.COSTMAP_SECTIONS:
            self.sections[section] = (old or ros.CostmapGiven()).merged(checked)
        else:
            merged = merge_checked(old or {}, checked)
            spaces = [c.get("recovery_namespaces") for c in (old or {}, checked)]
            if section == "move_base" and all(spaces):  # namespaces merge file by file
                merged["recovery_namespaces"] = dataclasses.replace(
                    spaces[1], value={**spaces[0].value, **spaces[1].value})
            self.sections[section] = merged


@dataclass(frozen=True)
class RobotProfile:
    """A loaded, checked, read-only robot profile.

    ``robot``, ``lidar``, ``camera``, ``plc`` and ``executive`` are :class:`Section` s,
    ``nav`` the ROS navigation parameters (:class:`~nav_stack.config.ros.NavParams`),
    ``navexec`` navexec's own (``navigation.navexec``, :mod:`nav_stack.config.tuning`);
    ``warnings`` lists every warning, ``sources`` the files it came from, in order.
    """

    robot: Section
    lidar: Section
    camera: Section
    plc: Section
    nav: ros.NavParams
    executive: Section
    navexec: Section
    warnings: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()
    _given: _Given = field(default_factory=_Given, repr=False, compare=False)

    @property
    def footprint(self) -> np.ndarray:
        """The robot's body outline as a read-only (N, 2) array in base_link (m)."""
        arr = np.array(self.robot["footprint"], dtype=float).reshape(-1, 2)
        arr.flags.writeable = False
        return arr

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the profile sections and ``navigation`` (resolved)."""
        out = {name: thaw(getattr(self, name)) for name in PROFILE_TABLES}
        out["navigation"] = self.nav.to_dict()
        out["navigation"]["navexec"] = out.pop("navexec")
        return out


# --------------------------------------------------------------------------- documents


def _section_from_keys(data: Mapping[Any, Any]) -> tuple[str | None, str]:
    """The ROS section whose parameters the keys are; or None and why not."""
    keys = {k for k in data if isinstance(k, str)}
    scores: dict[str, int] = {}
    for section in ("costmap_common", *ros.PLAIN_SECTIONS):
        scores[section] = len(keys & ros.section_keys(section))
    best = max(scores.values())
    if best == 0:
        return None, "none of its keys is a known ROS parameter"
    top = [s for s, n in scores.items() if n == best]
    if top == ["costmap_common"]:
        return (
            None,
            "its keys are costmap parameters, which may be costmap_common, "
            "global_costmap or local_costmap",
        )
    if len(top) > 1:
        return None, f"its keys fit {' and '.join(top)} equally well"
    return top[0], ""


def _section_from_name(source: str | None) -> str | None:
    if not source:
        return None
    stem = Path(source).stem.lower()
    for part, section in FILE_NAME_SECTIONS:
        if part in stem:
            return section
    return None


def _looks_namespaced(data: Mapping[Any, Any]) -> bool:
    """True when the top-level keys are section names (perhaps misspelt ones)."""
    if any(k in DOCUMENT_KEYS for k in data):
        return True
    if not data or not all(isinstance(v, Mapping) or v is None for v in data.values()):
        return False
    return any(isinstance(k, str) and suggest(k, DOCUMENT_KEYS) for k in data)


Piece = tuple[str, Any, Ctx]


def _split(data: Any, root: Ctx, rep: Report, section: str | None) -> list[Piece]:
    """Cut a parsed file into (section, body, context) pieces.

    A file whose top-level keys are section names is split by them; ``section`` only
    names the section of a file without a namespace (so it can be given for a list
    of files of which some have their namespace).
    """
    if section is not None and section not in ros.ROS_SECTIONS:
        rep.error("", f"unknown ROS section {section!r}{suggest(section, ros.ROS_SECTIONS)}")
        return []
    if data is None:  # an empty file is almost always the wrong (or a truncated) one
        rep.error("", "the file holds nothing (it is empty or only comments); a mapping "
                      "of sections or parameters is expected ('{}' for none)", root.file)
        return []
    if isinstance(data, Mapping) and not data:
        return []
    if not isinstance(data, Mapping):
        rep.error(
            root.path,
            f"the file must hold a mapping of sections or parameters, got {describe(data)}",
            root.file,
            None,
        )
        return []
    if ROS_PARAMS_KEY in data:  # still here: not read from a file (parse_profile)
        rep.error_at(root.child(ROS_PARAMS_KEY),
                     "only a profile file may list ROS parameter files (paths relative "
                     "to its folder): load it with load_profile or load_config")
        data = {k: v for k, v in data.items() if k != ROS_PARAMS_KEY}
        if not data:
            return []
    if not _looks_namespaced(data):
        guess, why = section or _section_from_name(root.file), ""
        if guess is None:
            guess, why = _section_from_keys(data)
        if guess is None:
            rep.error(
                "",
                f"cannot tell which ROS section this file is for: {why}; put its "
                "parameters under a top-level key naming the section (e.g. "
                "'DWAPlannerROS:'), or give the section (section=..., --section)",
                root.file,
            )
            return []
        return _pieces_of(guess, data, Ctx(root.file, root.lines, guess, ()), rep)
    pieces: list[Piece] = []
    for key, body in data.items():
        if not isinstance(key, str):
            rep.error(root.path, f"key {key!r} is not a string", root.file, None)
            continue
        c = root.child(key)
        if key == "navigation":
            if body is not None and not isinstance(body, Mapping):
                rep.error_at(c, f"must be a mapping of ROS sections, got {describe(body)}")
                continue
            for sub, sub_body in (body or {}).items():
                sc = c.child(sub)
                if sub in ros.ROS_SECTIONS or sub == "navexec":
                    pieces.extend(_pieces_of(sub, sub_body, sc, rep))
                else:
                    rep.warn_at(sc, f"unknown section"
                                    f"{suggest(str(sub), (*ros.ROS_SECTIONS, 'navexec'))}")
        elif key in DOCUMENT_KEYS:
            pieces.extend(_pieces_of(key, body, c, rep))
        else:
            rep.warn_at(c, f"unknown section{suggest(key, (*DOCUMENT_KEYS, ROS_PARAMS_KEY))}")
    return pieces


def _pieces_of(section: str, body: Any, ctx: Ctx, rep: Report) -> list[Piece]:
    """A section's piece; ``move_base`` may hold the planner and costmap sections."""
    if section == "move_base" and isinstance(body, Mapping):
        inner = {
            k: v
            for k, v in body.items()
            if k in ros.ROS_SECTIONS and k != "move_base" and isinstance(v, Mapping | None)
        }
        rest = {k: v for k, v in body.items() if k not in inner}
        pieces: list[Piece] = [("move_base", rest, ctx)]
        for k, v in inner.items():
            pieces.append((k, v, ctx.child(k)))
        return pieces
    return [(section, body, ctx)]


#: DWA's sample counts: dwa_planner.cpp takes one below 1 as 1, with a warning.
_DWA_SAMPLES = ("vx_samples", "vy_samples", "vth_samples")


def _dwa_samples_as_ros(body: Any, ctx: Ctx, rep: Report) -> Any:
    """``body`` with DWA sample counts below 1 set to 1, as dwa_local_planner does
    (TurtleBot3's files have ``vy_samples: 0`` for a robot that cannot move sideways)."""
    if not isinstance(body, Mapping):
        return body
    low = [k for k in _DWA_SAMPLES if isinstance(body.get(k), int | float)
           and not isinstance(body.get(k), bool) and body[k] < 1
           and float(body[k]).is_integer()]
    if not low:
        return body
    for k in low:
        rep.warn_at(ctx.child(k), f"{body[k]} is taken as 1, as dwa_local_planner does (it "
                                  "samples at least one value)")
    return {**body, **dict.fromkeys(low, 1)}


def _check_piece(section: str, body: Any, ctx: Ctx, rep: Report, given: _Given) -> None:
    if section == "DWAPlannerROS":
        body = _dwa_samples_as_ros(body, ctx, rep)
    if section in ros.COSTMAP_SECTIONS:
        given.add(section, ros.check_costmap(body, ctx, rep))
    elif section in ros.PLAIN_SECTIONS:
        given.add(section, ros.check_plain(section, body, ctx, rep))
    elif section == "lidar_frame_transform":
        given.add("lidar", {"mount": check_table(LIDAR_FRAME_TRANSFORM, body, ctx, rep)})
    else:
        given.add(section, check_table(PROFILE_TABLES[section], body, ctx, rep))


# --------------------------------------------------------------------------- checks


def _profile_checks(prof: Mapping[str, Section], given: Mapping[str, Any], rep: Report) -> None:
    """Checks across the profile's own parameters (errors name both keys)."""

    def pair(section: str, path: tuple[str, ...], lo: str, hi: str, strict: bool) -> None:
        sec: Any = prof[section]
        checked: Checked = given.get(section, {})
        name = section
        for p in path:
            sec, checked, name = sec[p], checked.get(p, {}), f"{name}.{p}"
        bad = sec[lo] >= sec[hi] if strict else sec[lo] > sec[hi]
        if bad:
            blame = checked.get(lo) or checked.get(hi)
            rep.error_for(
                ref(name, lo, checked),
                f"must be {'<' if strict else '<='} "
                f"{ref(name, hi, checked)} ({show(sec[hi])}), got {show(sec[lo])}",
                blame,
            )

    pair("robot", ("limits",), "wheel_acc", "wheel_max_acc", False)
    pair("lidar", (), "range_min", "range_max", True)
    pair("plc", (), "reconnect_backoff_min", "reconnect_backoff_max", False)
    cam, cam_given = prof["camera"], given.get("camera", {})
    u, v = cam["robot_axis_pixel"]
    if not (0 <= u < cam["width"] and 0 <= v < cam["height"]):
        g = cam_given.get("robot_axis_pixel")
        rep.error_for(
            ref("camera", "robot_axis_pixel", cam_given),
            f"must lie inside the {cam['width']} x {cam['height']} image, got "
            f"[{show(u)}, {show(v)}]",
            g,
        )
    plc, plc_given = prof["plc"], given.get("plc", {})
    if plc["heartbeat_max_period"] > PLC_WATCHDOG_S - PLC_CYCLE_S + 1e-9:
        g = plc_given.get("heartbeat_max_period")
        rep.warn_for(
            ref("plc", "heartbeat_max_period", plc_given),
            f"{show(plc['heartbeat_max_period'])} s is not a PLC cycle "
            f"({PLC_CYCLE_S * 1000:.0f} ms) inside the PLC's {PLC_WATCHDOG_S * 1000:.0f} ms "
            "watchdog: the robot will stop",
            g,
        )
    # ros_coms flips once per exchange cycle, so a rising edge comes every two cycles
    if 2.0 / plc["cycle_hz"] > plc["heartbeat_max_period"]:
        g = plc_given.get("cycle_hz") or plc_given.get("heartbeat_max_period")
        rep.error_for(
            ref("plc", "cycle_hz", plc_given),
            f"{show(plc['cycle_hz'])} Hz is too slow: the heartbeat rises every two cycles "
            f"({2000.0 / plc['cycle_hz']:.0f} ms), more than plc.heartbeat_max_period "
            f"({show(plc['heartbeat_max_period'])} s); at least "
            f"{2.0 / plc['heartbeat_max_period']:g} Hz",
            g,
        )


def _command_deadline_check(plc: Section, nav: ros.NavParams, given: Mapping[str, Any],
                            rep: Report) -> None:
    """A command must outlive the wait for the next one: one control period (the tree
    ticks at DWAPlannerROS.controller_frequency) plus one exchange cycle."""
    plc_given: Checked = given.get("plc", {})
    f = nav.dwa["controller_frequency"]
    need = 1.0 / f + 1.0 / plc["cycle_hz"]
    if plc["command_deadline"] < need - 1e-9:
        g = plc_given.get("command_deadline")
        # where the rate came from: DWAPlannerROS's own, else move_base's (dwa_planner
        # searches the parameter upward)
        source = ("move_base" if "controller_frequency" not in given.get("DWAPlannerROS", {})
                  and "controller_frequency" in given.get("move_base", {})
                  else "DWAPlannerROS")
        rep.error_for(
            ref("plc", "command_deadline", plc_given),
            f"{show(plc['command_deadline'])} s is shorter than a control period "
            f"({source}.controller_frequency {show(f)} Hz) plus an exchange cycle (cycle_hz "
            f"{show(plc['cycle_hz'])}): every command would be zeroed before the next; "
            f"at least {need:.3f} s",
            g,
        )


def _robot_nav_checks(
    prof: Mapping[str, Section], nav: ros.NavParams, given: Mapping[str, Any], rep: Report
) -> None:
    """Warnings where the navigation asks more than the robot can do."""
    robot, dwa = prof["robot"], nav.dwa
    dwa_given: Checked = given.get("DWAPlannerROS", {})
    v_wheel = robot["limits"]["wheel_max_vel"]
    for key in ("max_vel_trans", "max_vel_x"):
        if dwa[key] > v_wheel:
            g = dwa_given.get(key)
            rep.warn_for(
                ref("DWAPlannerROS", key, dwa_given),
                f"{show(dwa[key])} m/s is more than robot.limits.wheel_max_vel "
                f"({show(v_wheel)} m/s){'' if g else ' (ROS default)'}",
                g,
            )
    w_max = 2.0 * v_wheel / robot["wheel_base"]
    if dwa["max_vel_theta"] > w_max:
        g = dwa_given.get("max_vel_theta")
        rep.warn_for(
            ref("DWAPlannerROS", "max_vel_theta", dwa_given),
            f"{show(dwa['max_vel_theta'])} rad/s is more than the wheels allow "
            f"(2 * wheel_max_vel / wheel_base = {w_max:.3f} rad/s)"
            f"{'' if g else ' (ROS default)'}",
            g,
        )
    body = np.array(robot["footprint"], dtype=float)
    for cm in (nav.global_costmap, nav.local_costmap):
        pts = cm.footprint_array()
        if pts is not None and (pts.shape != body.shape or not np.allclose(pts, body)):
            rep.warn(f"{cm.key_path}.footprint", "differs from robot.footprint")


# --------------------------------------------------------------------------- loading

PathLike = str | Path


def _ingest(
    data: Any, root: Ctx, dups: Sequence[str], rep: Report, given: _Given, section: str | None
) -> None:
    """Check one parsed file and add its values to ``given``."""
    for text in dups:
        rep.warn("", text, root.file)
    for sec, body, ctx in _split(data, root, rep, section):
        _check_piece(sec, body, ctx, rep, given)


def _build(given: _Given, rep: Report, sources: Sequence[str], robot_checks: bool) -> RobotProfile:
    """Resolve everything checked so far into a profile (more problems may show)."""
    given.file_warnings = list(rep.warning_entries)
    prof = {
        name: build_section(name, table, given.sections.get(name, {}))
        for name, table in PROFILE_TABLES.items()
    }
    _profile_checks(prof, given.sections, rep)
    nav = ros.resolve_nav(given.sections, rep)
    _command_deadline_check(prof["plc"], nav, given.sections, rep)
    if robot_checks and "robot" in given.sections:  # only for a profile that has a robot
        _robot_nav_checks(prof, nav, given.sections, rep)
    given.all_warnings = list(rep.warning_entries)
    nav = dataclasses.replace(nav, warnings=tuple(rep.warnings))
    return RobotProfile(
        prof["robot"],
        prof["lidar"],
        prof["camera"],
        prof["plc"],
        nav,
        prof["executive"],
        prof["navexec"],
        tuple(rep.warnings),
        tuple(sources),
        given,
    )


def _finish(rep: Report, source: str | None, logged: Sequence[Any] = ()) -> None:
    """Log the new warnings; raise one ConfigError listing every error."""
    for entry in rep.warning_entries:
        if entry not in logged:
            log.warning("%s%s", f"{source}: " if source else "", rep.render(entry))
    if rep.error_entries:
        err = ConfigError(rep.errors, source=source)
        err.warnings = tuple(rep.warnings)  # so a caller can show them next to the errors
        raise err


@dataclass
class _Doc:
    """One parsed document to check: a YAML file, or a part of a launch file."""

    file: str
    data: Any
    lines: Mapping[tuple[Any, ...], int]
    dups: Sequence[str] = ()
    warnings: Sequence[tuple[str, str, str, int | None]] = ()


def _ros_params(data: Any, lines: Mapping[tuple[Any, ...], int], file: str,
                errors: list[tuple[str, str]]) -> list[str]:
    """The files a profile's ``ros_params`` lists, relative to the profile's folder,
    taken out of ``data``. Bad entries are added to ``errors`` as (file, problem)."""
    if not isinstance(data, dict) or ROS_PARAMS_KEY not in data:
        return []
    value = data.pop(ROS_PARAMS_KEY)
    where = lines.get((ROS_PARAMS_KEY,))
    at = f" (line {where})" if where else ""
    if not isinstance(value, list):
        errors.append((file, f"{ROS_PARAMS_KEY}: must be a list of ROS parameter files "
                             f"(paths relative to this file), got {describe(value)}{at}"))
        return []
    out: list[str] = []
    folder = Path(file).parent
    for i, item in enumerate(value):
        line = lines.get((ROS_PARAMS_KEY, i))
        if not isinstance(item, str) or not item.strip():
            errors.append((file, f"{ROS_PARAMS_KEY}[{i}]: must be a file path, got "
                                 f"{describe(item)}" + (f" (line {line})" if line else "")))
            continue
        target = Path(item)
        out.append(str(target if target.is_absolute() else folder / target))
    return out


def _read_docs(files: Sequence[str], errors: list[tuple[str, str]],
               chain: tuple[str, ...] = ()) -> list[_Doc]:
    """Parse ``files`` in order into documents: YAML files as they are, launch files
    (:mod:`nav_stack.config.launch_xml`) as their nodes' parameters, and after a
    profile the files its ``ros_params`` names (laid on it, as if listed after it).
    Files that cannot be read add (file, problem) to ``errors``."""
    docs: list[_Doc] = []
    for f in files:
        try:
            key = str(Path(f).resolve())
        except (ValueError, OSError) as exc:  # a NUL byte, a loop of links
            errors.append((repr(f), f"not a usable file name ({exc})"))
            continue
        if key in chain:
            errors.append((f, f"{ROS_PARAMS_KEY}: the file names itself (through "
                              f"{' -> '.join(Path(c).name for c in chain)})"))
            continue
        try:
            if is_launch_file(f):
                got = read_launch(f)
                docs.extend(_Doc(d.file, d.data, d.lines, d.dups) for d in got.docs)
                if got.warnings:
                    docs.append(_Doc(f, {}, {}, (), got.warnings))
                continue
            data, lines, dups = read_yaml(f)
        except ConfigError as exc:
            for problem in exc.problems:
                errors.append((exc.source or f, problem))
            continue
        more = _ros_params(data, lines, f, errors)
        docs.append(_Doc(f, data, lines, dups))
        if more:
            if len(chain) >= ROS_PARAMS_DEPTH:
                errors.append((f, f"{ROS_PARAMS_KEY}: files name further files more than "
                                  f"{ROS_PARAMS_DEPTH} deep"))
                continue
            docs.extend(_read_docs(more, errors, (*chain, key)))
    return docs


def _load(
    paths: Sequence[PathLike],
    section: str | None,
    base: RobotProfile | None,
    robot_checks: bool = True,
) -> RobotProfile:
    files = [str(p) for p in paths]
    errors: list[tuple[str, str]] = []
    docs = _read_docs(files, errors)
    read = list(dict.fromkeys([*files, *(d.file for d in docs)]))
    sources = [*(base.sources if base else ()), *read]
    multi = len({*sources, *(f for f, _ in errors)}) > 1  # messages then name their file
    rep = Report(multi=multi)
    given = _Given()
    if base is not None:
        given.sections = dict(base._given.sections)
        rep.warning_entries.extend(base._given.file_warnings)
    for file, problem in errors:
        rep.error(file if multi else "", problem)
    for doc in docs:
        for path, message, file, line in doc.warnings:
            rep.warn(path, message, file, line)
        if doc.warnings and not doc.data:
            continue
        _ingest(doc.data, Ctx(file=doc.file, lines=doc.lines), doc.dups, rep, given, section)
    profile = _build(given, rep, sources, robot_checks)
    _finish(
        rep,
        None if multi else (sources[0] if sources else None),
        base._given.all_warnings if base else (),
    )
    return profile


def load_profile(path: PathLike, section: str | None = None) -> RobotProfile:
    """Load a robot profile, or a ROS parameter file, as a :class:`RobotProfile`.

    ``section`` names the ROS section of a file written without its namespace.
    Raises :class:`ConfigError` listing every problem.
    """
    return _load([path], section, None)


def load_config(paths: Sequence[PathLike], section: str | None = None) -> RobotProfile:
    """Load several files, each laid on the ones before (a profile, then ROS files)."""
    return _load(paths, section, None)


def merge(
    profile: RobotProfile, ros_files: Sequence[PathLike], section: str | None = None
) -> RobotProfile:
    """``profile`` with ROS parameter files laid on top (e.g. a user's ``--params``)."""
    return _load(ros_files, section, profile)


def load_ros_params(
    paths: Sequence[PathLike] | PathLike, section: str | None = None
) -> ros.NavParams:
    """Navigation parameters from ROS parameter files, later files winning.

    Warnings are logged and listed in ``nav.warnings``.
    """
    if isinstance(paths, str | Path):
        paths = [paths]
    return _load(list(paths), section, None, robot_checks=False).nav


def parse_profile(data: Any, source: str = "<data>", section: str | None = None) -> RobotProfile:
    """A profile from already parsed data (a dict as YAML would give it)."""
    rep = Report()
    given = _Given()
    _ingest(data, Ctx(), (), rep, given, section)
    profile = _build(given, rep, [source], True)
    _finish(rep, source)
    return profile


def parse_profile_text(
    text: str, source: str = "<text>", section: str | None = None
) -> RobotProfile:
    """A profile from YAML text; messages name the lines."""
    data, lines, dups = parse_yaml(text, source)
    rep = Report()
    given = _Given()
    _ingest(data, Ctx(file=source, lines=lines), dups, rep, given, section)
    profile = _build(given, rep, [source], True)
    _finish(rep, source)
    return profile
