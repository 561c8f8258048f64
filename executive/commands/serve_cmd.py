"""``navexec serve``: the operator's web console, served from the robot.

``--sim [WORLD]`` (the default, in the lab) runs the simulator at ``--speed`` times
the wall clock; ``--robot PROFILE`` drives the real robot of that profile on the
map of ``--world``. Bound to loopback by default; ``--host 0.0.0.0`` serves the
network, and then the page and every command need the token (``--token``, or one
made up and printed at start).
"""

from __future__ import annotations

import argparse
import secrets
import sys

DEFAULT_PORT = 8765


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "serve",
        help="the web console: map, goals by click, missions, e-stop reset",
        description="Serve the operator's web console: the map with the robot, its scan, "
        "path, goal and people live; click a goal (drag for its heading) or set the pose; "
        "start, pause, resume and abort missions; the tree, the log, the emergency stop "
        "and its reset. --sim (default) runs the simulator; --robot PROFILE the real "
        "robot. Stop with Ctrl-C (the robot is stopped first).",
    )
    s.add_argument("--sim", nargs="?", const="lab", metavar="WORLD",
                   help="the simulator, in WORLD (a world YAML or a shipped world's name; "
                   "default: the lab)")
    s.add_argument("--robot", metavar="PROFILE",
                   help="the real robot of this profile (with --sim: the simulated robot "
                   "of this profile)")
    s.add_argument("--world", metavar="WORLD",
                   help="with --robot: the world whose map the robot navigates on")
    s.add_argument("--params", nargs="+", default=[], metavar="FILE",
                   help="ROS parameter files laid over the profile")
    s.add_argument("--seed", type=int, help="seed of the simulation (default: 0)")
    s.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulator: X simulated seconds per wall second (default 1)")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1, this computer only)")
    s.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port of the page (default {DEFAULT_PORT})")
    s.add_argument("--token", help="beyond loopback: the token the page and commands need "
                   "(default: a new one, printed)")
    s.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from navexec.executive.console.app import create_app, is_loopback
    from navexec.executive.console.session import Console
    from navexec.nav_stack.errors import InputError

    hardware = args.robot is not None and args.sim is None
    if args.world and args.sim:
        raise InputError("serve: give the world once: --sim WORLD, or --robot PROFILE "
                         "--world WORLD")
    token = None
    if not is_loopback(args.host):
        token = args.token or secrets.token_urlsafe(16)
    console = Console(world=args.world if hardware else (args.sim or args.world),
                      robot=args.robot, params=tuple(args.params), seed=args.seed,
                      hardware=hardware, speed=args.speed)
    app = create_app(console, token)
    config = uvicorn.Config(app, host=args.host, port=args.port, log_level="warning",
                            lifespan="off")
    server = uvicorn.Server(config)
    shown = "localhost" if is_loopback(args.host) else args.host
    url = f"http://{shown}:{args.port}/" + (f"?token={token}" if token else "")
    print(f"navexec console ({'robot' if hardware else 'simulator'}): {url}", flush=True)
    console.start()
    try:
        server.run()
    finally:
        console.close()
    if not server.started:
        print(f"navexec serve: could not serve on {args.host}:{args.port} (in use, or "
              "not an address of this computer)", file=sys.stderr)
        return 1
    return 0
