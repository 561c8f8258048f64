"""``navexec log info`` and ``navexec record``: recordings of drives.

* ``log info PATH [--json]``: what a recording holds. For a ROS bag (ROS 1 ``.bag``,
  ROS 2 bag folder or its ``.mcap``/``.db3``): format, time span, every topic with
  its type, count, rate and frame, the tf tree, and the topics ``read_bag`` would
  use; for a CARMEN log, what :func:`hardware.logs.log_info` reports. A bag whose
  recorder was killed reads as it is, with a warning that it was not closed.
* ``log repair PATH [--no-backup] [--json]``: make a complete bag of one that was not
  closed (the recorder killed: no MCAP summary, ROS 1 index or metadata.yaml) or was
  cut short: every whole chunk (sqlite3: every commit) is kept, a torn tail dropped,
  and the old file kept beside it as ``<name>.orig`` (see
  :func:`hardware.logs.bag.repair_bag`).
* ``record PATH [--duration S] [--hardware] [--robot PROFILE] [--world W]
  [--format ros1|ros2]``: record the robot standing idle (zero velocity commanded)
  for ``S`` seconds: the simulated robot in a world by default, as fast as the
  machine goes (``--realtime`` to pace it), or the real robot with ``--hardware``.
  Ctrl-C ends a recording early; the bag is finished either way.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``log`` (with ``info`` and ``repair``) and ``record`` to the command line."""
    log_p = sub.add_parser(
        "log",
        help="inspect recordings (ROS bags, CARMEN logs)",
        description="Inspect recorded drives (ROS 1 and ROS 2 bags, CARMEN logs), and "
        "repair bags that a killed recorder left.",
    )
    log_sub = log_p.add_subparsers(dest="log_command", metavar="LOG_COMMAND")
    info = log_sub.add_parser(
        "info",
        help="topics, types, counts, time span and frames of a recording",
        description="List what a recording holds. Bags: format, time span, topics (type, "
        "count, rate, frame), the tf tree and which topics would be read as scans, "
        "odometry and true pose.",
    )
    info.add_argument("path", metavar="PATH", help="ROS bag (.bag file, ROS 2 bag folder, "
                      "or its .mcap/.db3) or CARMEN log")
    info.add_argument("--json", action="store_true", help="print one JSON object instead")
    info.set_defaults(func=_info)
    repair = log_sub.add_parser(
        "repair",
        help="make a complete bag of one whose recorder was killed (or that was cut short)",
        description="Repair a ROS bag that was not closed (its recorder killed: no MCAP "
        "summary, no ROS 1 index, no metadata.yaml) or was cut short: what its whole "
        "chunks hold (sqlite3: what was committed) is written as a complete bag of the "
        "same format, a torn tail dropped, and put in place of the old file; the old "
        "file is kept beside it as <name>.orig. A complete bag is left alone.",
    )
    repair.add_argument("path", metavar="PATH", help="ROS bag (.bag file, ROS 2 bag folder, "
                        "or its .mcap/.db3)")
    repair.add_argument("--no-backup", action="store_true",
                        help="do not keep the old file as <name>.orig")
    repair.add_argument("--json", action="store_true", help="print one JSON object instead")
    repair.set_defaults(func=_repair)

    def no_subcommand(args: argparse.Namespace) -> int:
        log_p.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    log_p.set_defaults(func=no_subcommand)

    rec = sub.add_parser(
        "record",
        help="record the robot's data (simulated or --hardware) into a ROS bag",
        description="Record the robot standing idle into a ROS bag: scans, odometry, tf, "
        "cmd_vel, QR codes and (simulated) the true pose. By default the simulated robot "
        "in the lab world, as fast as the machine goes; --hardware records the real "
        "robot in real time. Ctrl-C stops early. To drive while recording use "
        "`navexec teleop --record`; a mission: `navexec run --record`.",
    )
    rec.add_argument("path", metavar="PATH", help="bag to create (ROS 2: a folder; ROS 1: a "
                     ".bag file, the suffix added when missing)")
    rec.add_argument("--duration", type=float, default=10.0, metavar="S",
                     help="seconds to record (default 10)")
    rec.add_argument("--hardware", action="store_true",
                     help="the real PLC, lidar and camera from the profile")
    rec.add_argument("--robot", metavar="PROFILE", help="robot profile (default: the reference)")
    rec.add_argument("--params", nargs="+", default=[], metavar="FILE",
                     help="ROS parameter files laid over the profile")
    rec.add_argument("--world", help="simulator world YAML (default: the lab)")
    rec.add_argument("--seed", type=int, default=0, help="seed of the simulation (default 0)")
    rec.add_argument("--format", choices=("ros2", "ros1"), default="ros2",
                     help="ROS 2 bag (default) or ROS 1 .bag")
    rec.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                     help="ROS 2 storage (default mcap)")
    rec.add_argument("--rate", type=float, default=20.0, metavar="HZ",
                     help="sampling rate of the robot (default 20 Hz, above the lidar's)")
    rec.add_argument("--realtime", action="store_true",
                     help="pace the simulation to the wall clock")
    rec.set_defaults(func=_record)


# -- log info --------------------------------------------------------------------------
def _info(args: argparse.Namespace) -> int:
    from navexec.hardware.logs import log_info

    info = log_info(args.path)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        print(format_info(info))
    return EXIT_OK


# -- log repair ------------------------------------------------------------------------
def _repair(args: argparse.Namespace) -> int:
    from navexec.hardware.logs import check_recording
    from navexec.hardware.logs.bag import repair_bag

    check_recording(args.path)

    report = repair_bag(args.path, backup=not args.no_backup)
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        print(format_repair(report))
    return EXIT_OK


def format_repair(report: dict[str, Any]) -> str:
    """What ``log repair`` did, for the terminal."""
    path = report["path"]
    if report["status"] == "complete":
        return (f"{path}: a complete {report['format']} bag ({report['storage']}, "
                f"{report['messages']} messages): nothing to repair")
    lines = [f"repaired {path}: {report['format']} ({report['storage']}), "
             f"{report['messages']} messages ({report['scans']} scans) over "
             f"{report['duration_s']:.1f} s (from {report['start_s']:.3f} s)"]
    if report["problem"]:
        lines.append(f"  dropped the last {report['dropped_bytes']} bytes (from byte "
                     f"{report['kept_bytes']} on): {report['problem']}")
    for b in report["backup"]:
        lines.append(f"  the old file is kept as {b} (delete it once the repaired bag reads "
                     f"as it should)")
    return "\n".join(lines)


def _table(rows: list[dict[str, Any]], columns: list[str]) -> list[str]:
    def cell(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return f"{v:g}"
        return str(v)

    cells = [[cell(r.get(c)) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    lines = ["  " + "  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip()]
    for row in cells:
        lines.append("  " + "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True))
                     .rstrip())
    return lines


def format_carmen_info(info: dict[str, Any]) -> str:
    """A CARMEN log's info (:func:`hardware.logs.carmen.carmen_info`) for the terminal:
    one row a quantity, each with its unit."""
    counts = ", ".join(f"{k} {v}" for k, v in info["messages"].items())
    params = ("" if info["messages"].get("PARAM") == info["params"]
              else f"; {info['params']} PARAMs")
    lines = [f"{info['path']}: CARMEN log, {info['lines']} lines ({counts or 'no messages'}"
             f"{params}; {info['comments']} comment lines)"]
    if not info.get("scans"):
        lines.append("no laser scans")
        return "\n".join(lines)
    span = info["timestamp_last_s"] - info["timestamp_first_s"]
    rate = f", {(info['scans'] - 1) / span:.2f} Hz" if span > 0 and info["scans"] > 1 else ""
    fov = info["fov_deg"]
    beams = {int(k): v for k, v in info["beams"].items()}
    if len(beams) == 1:
        (n,) = beams
        step = f", {fov / (n - 1):.2f}° apart" if n > 1 else ""
        per_scan = f"{n} per scan over {fov:g}°{step}"
    else:
        per_scan = (", ".join(f"{n} in {v} scans" for n, v in sorted(beams.items()))
                    + f", over {fov:g}°")
    x, y, th = info["mount_m_rad"]
    order = "increasing" if info["stamps_monotonic"] else "they go backwards"
    drive = f"{info['odometry_path_m']:.1f} m driven"
    if "truth_path_m" in info:
        drive += f" ({info['truth_path_m']:.1f} m of true poses)"
    rows = [
        ("duration", f"{span:.1f} s (timestamps {info['timestamp_first_s']:.6f} .. "
                     f"{info['timestamp_last_s']:.6f} s, {order}; logger "
                     f"{info['logger_timestamp_first_s']:.6f} .. "
                     f"{info['logger_timestamp_last_s']:.6f} s)"),
        ("scans", f"{info['scans']}{rate} ({', '.join(info['laser_message'])}; stamps: "
                  f"{info['scan_stamps']})"),
        ("beams", per_scan),
        ("range", f"returns to {info['range_max_m']:g} m (largest reading "
                  f"{info['largest_range_m']:g} m)"),
        ("laser mount", f"x {x:g} m, y {y:g} m, yaw {th:g} rad"),
        ("odometry", f"{drive}, over {info['extent_m'][0]:.1f} x {info['extent_m'][1]:.1f} m; "
                     f"{info['odometry']}"),
        ("true poses", info["truth"]),
        ("kind", f"{info['kind']} ({info['kind_evidence']})"),
    ]
    lines += [f"{name:<12} {value}" for name, value in rows]
    return "\n".join(lines)


def format_info(info: dict[str, Any]) -> str:
    """A recording's info dict for the terminal: scalars as ``key: value``, lists of
    records as tables, mappings on one line."""
    if info.get("format") == "carmen":
        return format_carmen_info(info)
    lines: list[str] = []
    if "start_s" in info and "duration_s" in info:
        lines.append(f"{info.get('path', '')}: {info.get('format', '')} "
                     f"({info.get('storage', '')}), {info.get('messages', 0)} messages over "
                     f"{info['duration_s']:.3f} s (from {info['start_s']:.3f} s)")
        skip = {"path", "format", "storage", "messages", "start_s", "end_s", "duration_s"}
    else:
        skip = set()
    for key, value in info.items():
        if key in skip:
            continue
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            columns: list[str] = []
            for v in value:
                columns += [c for c in v if c not in columns]
            lines.append(f"{key}:")
            lines += _table(value, columns)
        elif isinstance(value, dict):
            inner = ", ".join(f"{k} {'-' if v is None else v}" for k, v in value.items())
            lines.append(f"{key}: {inner}")
        elif isinstance(value, list):
            lines.append(f"{key}: {', '.join(str(v) for v in value) or '-'}")
        else:
            lines.append(f"{key}: {value}")
    return "\n".join(lines)


# -- record ----------------------------------------------------------------------------
def _record(args: argparse.Namespace) -> int:
    from navexec import missions
    from navexec.executive.bag_record import BagRecorder
    from navexec.executive.teleop import TeleopKeys, drive_robot
    from navexec.nav_stack.config import load_config
    from navexec.nav_stack.errors import InputError

    # --duration and --rate are range-checked as parsed (cli.FLAG_RANGES)
    profile = load_config([args.robot or missions.path("robots", "reference.yaml"),
                           *args.params])
    if args.hardware:
        if args.world:
            raise InputError("--world is for the simulator; leave it out with --hardware")
        from navexec.hardware.robot import HardwareRobot
        from navexec.nav_stack.clock import WallClock

        robot = HardwareRobot(profile, WallClock())
    else:
        from navexec.hardware.sim.sim_robot import SimRobot
        from navexec.hardware.sim.world import load_world

        world = load_world(args.world or missions.path("worlds", "lab", "lab.yaml"))
        robot = SimRobot(world, profile, seed=args.seed)
    recorder = BagRecorder(args.path, ros1=args.format == "ros1", storage=args.storage,
                           profile=profile)
    interrupted = False

    def idle(timeout: float) -> str:
        if timeout > 0:
            import time

            time.sleep(timeout)
        return ""

    try:
        drive_robot(robot, TeleopKeys(0.0, 0.0), idle, recorder=recorder, rate_hz=args.rate,
                    duration=args.duration, realtime=args.realtime or args.hardware,
                    detect=True)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        recorder.close()
    print(recorder.describe() + (" (stopped by Ctrl-C)" if interrupted else ""))
    return EXIT_FAILED if recorder.error else EXIT_OK
