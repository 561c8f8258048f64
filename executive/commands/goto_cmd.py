"""``navexec goto X Y TH``: one goal, without writing a mission file.

The goal becomes a two-step mission: localise from the QR code under the robot (as
every shipped world and the reference mission start), then drive to the pose in
``--frame``. It runs exactly as ``navexec run`` does (simulator or ``--hardware``, the
same options and the same summary and exit codes). ``--no-localise`` leaves the first
step out: the robot then starts from the profile's AMCL initial pose
(``initial_pose_x``, ``initial_pose_y``, ``initial_pose_a``), as a ROS user sets it.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from navexec.executive.commands.run_cmd import add_run_options, run_mission
from navexec.executive.mission import goto_mission
from navexec.nav_stack.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser(
        "goto",
        help="drive to one pose (localise from the code underneath first)",
        description="Drive to the pose X Y TH (metres, metres, radians) in --frame: first "
        "localise from the QR code under the robot, then plan and drive there, with the "
        "summary of 'navexec run'. In the simulator (default: the reference mission's lab "
        "world; --world to choose) or on the robot (--hardware). Exit 0 when the goal is "
        "reached, 1 when not, 2 on bad input.",
    )
    # the command line's own number checks (executive.cli.FLAG_RANGES) bound them
    g.add_argument("x", type=float, help="goal x (m)")
    g.add_argument("y", type=float, help="goal y (m)")
    g.add_argument("th", type=float, help="goal heading (rad)")
    g.add_argument("--frame", choices=("map", "odom", "base_link"), default="map",
                   help="the frame of the pose (default: map)")
    g.add_argument("--timeout", type=float, default=300.0, metavar="S",
                   help="give up on the goal after S s of mission time (default 300)")
    g.add_argument("--no-localise", action="store_true",
                   help="no QR localisation first: start from the profile's AMCL initial pose")
    add_run_options(g)
    g.set_defaults(func=_goto)


def _goto(args: argparse.Namespace) -> int:
    from navexec import missions

    # the simulator's default world; on the robot the map must be named (--world)
    world = None if args.world or args.hardware else missions.path("worlds", "lab", "lab.yaml")
    text = goto_mission(args.x, args.y, args.th, args.frame, args.timeout,
                        not args.no_localise, world)
    with tempfile.TemporaryDirectory(prefix="navexec-goto-") as tmp:
        path = Path(tmp) / "goto.yaml"
        try:
            path.write_text(text)
        except OSError as exc:
            raise InputError(f"goto: cannot write the mission to {path}: {exc}") from None
        return run_mission(args, path)
