"""``navexec run``, ``navexec validate`` and ``navexec tree``: missions.

``run`` checks every output path (``--summary-json``, ``--rrd``, ``--record``) before
the mission starts, so a typo fails at once with exit 2 rather than after the run.
Ctrl-C (SIGINT) or SIGTERM ends the run cleanly: the robot is stopped, the partial
summary is printed and written, and the exit code is 128 + the signal (130, 143).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import OutputPathError, check_output_path


def _nice(text: str) -> int:
    """A nice value, -20 (first) to 19 (last)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not -20 <= n <= 19:
        raise argparse.ArgumentTypeError(f"a nice value is -20 to 19, got {n}")
    return n


def check_record_path(path: str | Path, record_format: str = "ros2",
                      what: str = "--record") -> Path:
    """The bag path :class:`executive.bag_record.BagRecorder` will create for ``path``,
    checked now: its folder must exist and be writable and the bag itself must not
    exist (a ROS 2 bag is a new directory; a ROS 1 bag a new ``.bag`` file, the suffix
    added when missing). Raises :class:`OutputPathError` naming ``what`` and why."""
    p = Path(path)
    if record_format == "ros1" and p.suffix != ".bag":
        p = p.with_name(p.name + ".bag")
    if record_format != "ros1" and p.suffix == ".bag":
        raise OutputPathError(f"{what} {p}: a .bag file is a ROS 1 bag; use --record-format "
                              "ros1, or a name without .bag for a ROS 2 bag (a directory)")
    if p.exists() or p.is_symlink():
        raise OutputPathError(f"{what} {p}: exists already; give another path (a recording "
                              "never overwrites one)")
    return check_output_path(p, what)


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "run",
        help="run a mission (default: the reference mission in the simulator)",
        description="Run a mission. With no arguments: the reference QR tour in the lab "
        "world, headless and as fast as the machine goes, ending with a summary. "
        "Exit 0 on success, 1 on mission failure, 2 on bad input.",
    )
    r.add_argument("mission", nargs="?",
                   help="mission YAML, or a shipped mission's name (default: reference)")
    add_run_options(r)
    r.set_defaults(func=_run)

    z = sub.add_parser(
        "reset", help="reset the emergency stop of the running navexec run",
        description="After an emergency stop has been released the robot stays stopped "
        "until a deliberate reset. This tells the running 'navexec run' (its process id "
        "is in $XDG_RUNTIME_DIR/navexec/run.pid, or /tmp/navexec-<uid>/run.pid) that the "
        "operator resets it: SIGUSR1 to that process. A reset while the button is still "
        "pressed does nothing.")
    z.add_argument("--pid", type=int, help="the process to reset (default: from run.pid)")
    z.set_defaults(func=_reset)
    v = sub.add_parser("validate", help="check a mission file",
                       description="Check a mission file; every problem is named with its "
                       "field path and line. Exit 0 when valid, 2 when not.")
    v.add_argument("mission", help="mission YAML, or a shipped mission's name")
    v.set_defaults(func=_validate)

    t = sub.add_parser("tree", help="print the behaviour tree a mission builds")
    t.add_argument("mission", nargs="?")
    t.add_argument("--keys", action="store_true", help="also print the blackboard schema")
    t.set_defaults(func=_tree)


def add_run_options(r: argparse.ArgumentParser) -> None:
    """The options of a run (``run``, ``goto``): where, with what, what to record."""
    r.add_argument("--world", help="simulator world YAML, or a shipped world's name "
                   "(default: the mission's)")
    r.add_argument("--robot", metavar="PROFILE",
                   help="robot profile, or a shipped one's name (default: the mission's, "
                   "else the reference)")
    r.add_argument("--params", nargs="+", default=[], metavar="FILE",
                   help="ROS parameter files laid over the profile")
    r.add_argument("--seed", type=int, help="seed of the simulation (default: the mission's)")
    r.add_argument("--rrd", metavar="PATH", help="write a Rerun recording")
    r.add_argument("--viewer", action="store_true", help="open or serve a Rerun viewer")
    r.add_argument("--map", metavar="MAP.yaml",
                   help="the map the robot navigates on, when not the world's (e.g. one built "
                   "with navexec map build); the simulator keeps the world")
    r.add_argument("--record", metavar="PATH",
                   help="record the run as a ROS bag (scans, odometry, tf, cmd_vel, QR codes, "
                   "the pose estimate and, simulated, the true pose)")
    r.add_argument("--record-format", choices=("ros2", "ros1"), default="ros2",
                   help="ROS 2 bag (MCAP, default) or ROS 1 .bag")
    r.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    r.add_argument("--max-sim-time", type=float, metavar="S", help="stop after S s of mission time")
    r.add_argument("--summary-json", metavar="PATH", help="write the summary as JSON")
    r.add_argument("--hardware", action="store_true",
                   help="use the real PLC, lidar and camera from the profile")
    r.add_argument("--quiet", action="store_true", help="no live progress line")
    r.add_argument("--nice", type=_nice, metavar="N",
                   help="with --hardware: the scheduling priority to run at (default -10, "
                   "ahead of ordinary work on the computer; needs root or CAP_SYS_NICE)")


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path of ``run``, before the work (exit 2 naming the option)."""
    if args.summary_json:
        check_output_path(args.summary_json, "--summary-json")
    if args.rrd:
        check_output_path(args.rrd, "--rrd")
    if args.record:
        check_record_path(args.record, args.record_format)


def _run(args: argparse.Namespace) -> int:
    return run_mission(args, Path(args.mission) if args.mission else None)


def run_mission(args: argparse.Namespace, mission: Path | None) -> int:
    """Run ``mission`` (None: the reference) with ``args``' run options (see
    :func:`add_run_options`), print the summary; the exit code."""
    from navexec.executive.runner import (
        DEFAULT_MISSION,
        RunOptions,
        format_summary,
        operator_reset,
        operator_stop,
        run,
        write_summary,
    )

    _check_outputs(args)
    opts = RunOptions(
        mission=mission or DEFAULT_MISSION,
        world=Path(args.world) if args.world else None,
        robot=Path(args.robot) if args.robot else None,
        params=tuple(Path(p) for p in args.params),
        seed=args.seed,
        rrd=Path(args.rrd) if args.rrd else None,
        record=Path(args.record) if args.record else None,
        robot_map=Path(args.map) if args.map else None,
        record_format=args.record_format,
        viewer=args.viewer,
        realtime=args.realtime,
        max_sim_time=args.max_sim_time,
        hardware=args.hardware,
        nice=args.nice,
        progress=not args.quiet and sys.stderr.isatty(),
    )
    from navexec.hardware.robot import DeviceError

    # SIGINT / SIGTERM end the run at its next tick; the summary below still comes
    with operator_stop() as stop, operator_reset() as reset:
        opts.stop, opts.reset = stop, reset
        try:
            result = run(opts)
        except DeviceError as exc:
            print(f"navexec: run --hardware: {exc}", file=sys.stderr)
            return 1
        print(format_summary(result.summary), flush=True)
        if result.summary.get("recording"):
            print("  " + result.summary["recording"], flush=True)
        if args.summary_json:
            try:
                write_summary(Path(args.summary_json), result.summary)
            except OSError as exc:
                raise InputError(f"--summary-json {args.summary_json}: cannot write: "
                                 f"{exc.strerror or exc}") from None
    if result.summary.get("interrupted"):
        return stop.exit_code
    return 0 if result.summary["success"] else 1


def _reset(args: argparse.Namespace) -> int:
    import os
    import signal

    from navexec.executive.runner import runtime_dir

    pid = args.pid
    if pid is None:
        pid_file = runtime_dir() / "run.pid"
        try:
            pid = int(pid_file.read_text().strip())
        except FileNotFoundError:
            print(f"navexec reset: no navexec run is running ({pid_file} does not exist)",
                  file=sys.stderr)
            return 1
        except (OSError, ValueError) as exc:
            raise InputError(f"{pid_file}: not a process id ({exc})") from None
    if pid <= 0:
        raise InputError(f"--pid: must be a process id > 0, got {pid}")
    try:  # SIGUSR1 ends a process that does not handle it: only ever signal navexec
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:
        cmdline = None
    if cmdline is None:
        print(f"navexec reset: no process {pid} (the run has ended)", file=sys.stderr)
        return 1
    if not (b"navexec" in cmdline or b"navexec.executive.cli" in cmdline) or b" run" not in cmdline:
        print(f"navexec reset: process {pid} is not a navexec run "
              f"({cmdline.decode(errors='replace').strip()[:80]!r})", file=sys.stderr)
        return 1
    try:
        os.kill(pid, signal.SIGUSR1)
    except ProcessLookupError:
        print(f"navexec reset: no process {pid} (the run has ended)", file=sys.stderr)
        return 1
    except PermissionError:
        print(f"navexec reset: not allowed to signal process {pid}", file=sys.stderr)
        return 1
    print(f"reset sent to navexec run (process {pid})")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from navexec import missions
    from navexec.executive.mission import load_mission, mission_warnings

    m = load_mission(missions.resolve(args.mission, "mission") or args.mission)
    profile = _check_use(m)
    kinds = ", ".join(s.kind for s in m.steps)
    print(f"{args.mission}: valid mission {m.name!r} ({len(m.steps)} steps: {kinds})")
    for warning in mission_warnings(m):
        print(f"  warning: {warning}")
    from navexec.executive.recoveries import effective_policy

    for note in effective_policy(m.recovery, profile.nav.move_base)[1]:
        print(f"  recovery: {note}")
    return 0


def _check_use(m):
    """The checks ``run`` applies when it builds the tree: goals on the world's map,
    recovery speeds within the robot profile's limits. Returns the profile."""
    from navexec import missions
    from navexec.executive.mission import check_use
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.config import load_config

    profile = load_config([m.robot or missions.path("robots", "reference.yaml"), *m.params])
    grid = load_world(m.world).grid if m.world else None
    check_use(m, grid, profile)
    return profile


def _tree(args: argparse.Namespace) -> int:
    from navexec import missions
    from navexec.behaviours.blackboard import schema_table
    from navexec.executive.mission import load_mission
    from navexec.executive.runner import DEFAULT_MISSION
    from navexec.executive.tree import describe, describe_mission

    name = args.mission or DEFAULT_MISSION
    m = load_mission(missions.resolve(name, "mission") or name)
    print(describe(describe_mission(m)))
    if args.keys:
        print(schema_table())
    return 0

