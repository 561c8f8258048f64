"""``navexec sim``: serve simulated devices, one on its own or all for ``run --hardware``.

Sub-commands (``navexec sim <twin>``):

* ``lidar --world W [--pose X Y TH] [--seed N] [--noise M] [--dropout P]
  [--duration S] [--link PATH]``: an LD06 twin ray-casting the world from a fixed
  robot pose, streaming real packets into a pseudo-terminal in real time. The pty
  path is printed; point the driver at it (``navexec lidar scan --port PATH``).
  Runs until Ctrl-C, or for ``--duration`` seconds.
* ``camera --world W [--pose X Y TH] --out DIR [--count N] [--seed N]
  [--velocity V W]``: N frames of the floor camera twin saved as PNG files.
* ``plc`` (:mod:`executive.commands.plc_cmd`) and ``all``
  (:mod:`executive.commands.sim_all_cmd`) come from :data:`SIM_MODULES`.

Adding a sub-command: ``navexec sim`` is built from :data:`SIM_SUBCOMMANDS` (functions
that take the ``sim`` sub-parsers and add one parser each) and then from every module
named in :data:`SIM_MODULES`, whose ``register_sim(sim_subparsers)`` is called. So a
``sim plc`` in ``executive/commands/sim_plc_cmd.py`` only needs its
``register_sim`` and its name appended to ``SIM_MODULES``. A handler takes the parsed
arguments and returns the exit code (0 ok, 1 failed, 2 bad input).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from navexec.executive.profile_args import add_robot_argument, load_robot
from navexec.hardware.sim.world import World, load_world
from navexec.nav_stack.clock import WallClock
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


# --------------------------------------------------------------------------- helpers


def _add_world_and_pose(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", required=True, metavar="W", help="world YAML file")
    p.add_argument(
        "--pose",
        nargs=3,
        type=float,
        metavar=("X", "Y", "TH"),
        help="true robot pose in map (m, m, rad); default: the world's robot_start",
    )
    p.add_argument("--seed", type=int, help="random seed (default: the world's seed)")
    add_robot_argument(p)


def _world_and_pose(args: argparse.Namespace) -> tuple[World, Pose2D]:
    world = load_world(args.world)
    if args.pose is None:
        return world, world.robot_start
    x, y, th = args.pose
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise InputError(f"--pose: must be three finite numbers, got {args.pose}")
    grid = world.grid
    if not bool(grid.in_bounds(grid.world_to_cell([x, y]))):
        raise InputError(f"--pose: ({x:g}, {y:g}) is off the map of world {args.world}")
    return world, Pose2D(x, y, th)


# --------------------------------------------------------------------------- sim lidar


def _add_lidar(sub: Any) -> None:
    p = sub.add_parser(
        "lidar",
        help="serve the LD06 twin on a pseudo-terminal",
        description="Ray-cast the world from a fixed robot pose and stream real LD06 packets "
        "(10 Hz, 4500 points/s, the profile's noise) into a pseudo-terminal, in real time. "
        "The pty path is printed; run the driver against it. Stops on Ctrl-C.",
    )
    _add_world_and_pose(p)
    p.add_argument("--noise", type=float, metavar="M", help="range noise std (m; default: profile)")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P", help="point loss probability")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--link", metavar="PATH", help="also make PATH a symlink to the pty")
    p.set_defaults(func=_run_lidar)


def _run_lidar(args: argparse.Namespace) -> int:
    from navexec.hardware.sim.lidar_twin import LidarTwin, PtyLidar

    world, pose = _world_and_pose(args)
    profile = load_robot(args)
    overrides: dict[str, Any] = {"dropout_prob": args.dropout}
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.noise is not None:
        overrides["noise_std"] = args.noise
    try:
        twin = LidarTwin.from_profile(world, profile, **overrides)
    except ValueError as exc:
        raise InputError(f"sim lidar: {exc}") from None
    link = Path(args.link) if args.link else None
    if link is not None and (link.exists() and not link.is_symlink()):
        raise InputError(f"--link: {link} exists and is not a symlink; not replacing it")
    if link is not None and not link.parent.is_dir():
        raise InputError(f"--link {link}: the directory {link.parent} does not exist")
    clock = WallClock()
    server = PtyLidar(twin, clock, pose).start()
    try:
        if link is not None:
            if link.is_symlink():
                link.unlink()
            try:
                os.symlink(server.port, link)
            except OSError as exc:
                raise InputError(f"--link {link}: cannot make the symlink: "
                                 f"{exc.strerror or exc}") from None
        print(f"lidar twin on {server.port}" + (f" (also {link})" if link else ""))
        print(
            f"world {world.name}, pose {pose.x:g} {pose.y:g} {pose.theta:g}, "
            f"noise {twin.noise_std:g} m, {twin.scan_hz:g} Hz, {twin.samples_per_s:g} points/s"
        )
        print(f"try: navexec lidar scan --port {server.port}", flush=True)
        end = None if args.duration is None else clock.now() + args.duration
        try:
            while end is None or clock.now() < end:
                clock.sleep(0.1 if end is None else min(0.1, max(0.0, end - clock.now())))
        except KeyboardInterrupt:
            pass
    finally:
        server.stop()
        if link is not None and link.is_symlink():
            link.unlink()
    stats = server.stats
    print(
        f"sent {stats.packets} packets ({stats.bytes_written} bytes, "
        f"{stats.bytes_dropped} dropped)" + (f"; {stats.last_error}" if stats.last_error else "")
    )
    return EXIT_OK


# --------------------------------------------------------------------------- sim camera


def _add_camera(sub: Any) -> None:
    p = sub.add_parser(
        "camera",
        help="save frames of the floor camera twin",
        description="Render what the floor camera sees of the world's QR codes from a robot "
        "pose and save the frames as PNG files.",
    )
    _add_world_and_pose(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the frames")
    p.add_argument("--count", type=int, default=1, metavar="N", help="frames to save (1)")
    p.add_argument(
        "--velocity",
        nargs=2,
        type=float,
        default=(0.0, 0.0),
        metavar=("V", "W"),
        help="robot speed (m/s, rad/s) for motion blur",
    )
    p.set_defaults(func=_run_camera)


def _run_camera(args: argparse.Namespace) -> int:
    import cv2

    from navexec.nav_stack.outputs import write_atomic

    world, pose = _world_and_pose(args)
    if args.count < 1:
        raise InputError(f"--count: must be >= 1, got {args.count}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
    profile = load_robot(args)
    try:
        from navexec.hardware.sim.camera_twin import CameraTwin
        from navexec.nav_stack.qr import CameraModel
    except ImportError as exc:  # the camera twin is its own module
        print(f"navexec: sim camera: the camera twin is not available ({exc})", file=sys.stderr)
        return EXIT_FAILED
    seed = world.seed if args.seed is None else args.seed
    twin = CameraTwin(world.codes, CameraModel.from_profile(profile), seed)
    in_view = [c.text for c in twin.codes_in_view(pose)] if hasattr(twin, "codes_in_view") else []
    for i in range(args.count):
        frame = twin.render(pose, velocity=tuple(args.velocity))
        path = out / f"frame_{i:03d}.png"
        ok, png = cv2.imencode(".png", frame)
        try:
            if not ok:
                raise OSError("cannot encode the frame as PNG")
            write_atomic(path, png.tobytes())  # temp + rename: never half a frame
        except OSError as exc:
            print(f"navexec: sim camera: cannot write {path}: {exc.strerror or exc}",
                  file=sys.stderr)
            return EXIT_FAILED
        print(path)
    print(f"codes in view: {in_view if in_view else 'none'}")
    return EXIT_OK


# --------------------------------------------------------------------------- register

#: Functions that each add one ``navexec sim`` sub-command to the sim sub-parsers.
SIM_SUBCOMMANDS: list[Callable[[Any], None]] = [_add_lidar, _add_camera]

#: Modules whose ``register_sim(sim_subparsers)`` adds more sub-commands (e.g. sim plc).
SIM_MODULES: tuple[str, ...] = ("navexec.executive.commands.plc_cmd",
                               "navexec.executive.commands.sim_all_cmd")


def register_sim(sim_subparsers: Any) -> None:
    """Add every ``navexec sim`` sub-command to ``sim_subparsers``."""
    for add in SIM_SUBCOMMANDS:
        add(sim_subparsers)
    for name in SIM_MODULES:
        importlib.import_module(name).register_sim(sim_subparsers)


def register(subparsers: Any) -> None:
    """Add ``sim`` and its sub-commands to the ``navexec`` command line."""
    parser = subparsers.add_parser(
        "sim",
        help="serve simulated devices: plc, lidar, camera, or all of them",
    )
    sub = parser.add_subparsers(dest="sim_command", metavar="TWIN", parser_class=type(parser))
    register_sim(sub)
    # the usage and the description name what was registered, so neither can omit one
    names = list(sub.choices)
    sub.metavar = "{" + ",".join(names) + "}"
    parser.description = (
        f"Sub-commands: {', '.join(names)}. Run a twin of the robot's hardware on its own "
        "against a world file, for testing a driver, or the whole simulated robot as device "
        "processes for run --hardware (all). 'navexec sim TWIN --help' for each."
    )

    def no_subcommand(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    parser.set_defaults(func=no_subcommand)
