"""``navexec teleop``: drive the robot from the terminal through the PLC link."""

from __future__ import annotations

import argparse
import sys

from navexec.executive.profile_args import add_robot_argument, ams_net_id_arg, host_arg, load_robot


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "teleop",
        help="drive the robot from the keyboard (real PLC or --sim)",
        description="Drive with arrow keys or WASD (space stops, q quits), through the PLC "
        "link, against the PLC in the robot profile or the simulated PLC (--sim). "
        "Velocities are limited by the profile.",
    )
    add_robot_argument(p)
    p.add_argument("--sim", action="store_true", help="drive the PLC twin, served over ADS")
    p.add_argument("--ip", type=host_arg,
                   help="PLC IP (overrides the profile; with --sim, where to serve)")
    p.add_argument("--ams-net-id", type=ams_net_id_arg,
                   help="PLC AMS Net ID (overrides the profile)")
    p.add_argument("--record", metavar="PATH",
                   help="record the drive as a ROS bag (scans, odometry, tf, cmd_vel; with "
                   "--sim the robot drives in the simulated --world, its lidar seeing it)")
    p.add_argument("--record-format", choices=("ros2", "ros1"), default="ros2",
                   help="ROS 2 bag (MCAP, default) or ROS 1 .bag")
    p.add_argument("--world", help="with --sim --record: the simulated world (default: lab)")
    p.set_defaults(func=_teleop)


def _teleop(args: argparse.Namespace) -> int:
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        print(
            "navexec teleop needs an interactive terminal (standard input and output are not "
            "a terminal); run it in a shell, or use `navexec sim plc` and your own client",
            file=sys.stderr,
        )
        return 2
    from navexec.executive.teleop import TeleopKeys, run_teleop
    from navexec.hardware.plc.factory import ads_transport, link_from_profile, twin_from_profile
    from navexec.nav_stack.clock import WallClock

    profile = load_robot(args)
    if args.record:
        return _teleop_record(args, profile)
    if args.world:
        print("navexec teleop: --world is for --sim --record (driving in a simulated world)",
              file=sys.stderr)
        return 2
    server = None
    ip, net_id = args.ip, args.ams_net_id
    if args.sim:
        from navexec.hardware.plc.ads_server import TwinAdsServer

        ip = ip or "127.0.0.1"
        net_id = net_id or f"{ip}.1.1"
        server = TwinAdsServer(twin_from_profile(profile), ip=ip).start()
    link = link_from_profile(profile, WallClock(), ads_transport(profile, ip, net_id))
    dwa = profile.nav.dwa
    keys = TeleopKeys(v_max=link.max_linear or dwa.max_vel_trans, w_max=dwa.max_vel_theta)
    try:
        return run_teleop(link, keys)
    finally:
        if server is not None:
            pose = server.twin.true_pose
            server.stop()
            print(f"simulated robot ended at ({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})")


def _teleop_record(args: argparse.Namespace, profile) -> int:
    """Teleop on a whole robot (the simulator in real time, or the real PLC, lidar and
    camera) with every cycle recorded into a bag."""
    from navexec.executive.bag_record import BagRecorder
    from navexec.executive.teleop import TeleopKeys, run_teleop_robot

    if args.sim:
        from navexec import missions
        from navexec.hardware.sim.sim_robot import SimRobot
        from navexec.hardware.sim.world import load_world

        world = load_world(args.world or missions.path("worlds", "lab", "lab.yaml"))
        robot = SimRobot(world, profile, seed=0)
    else:
        if args.world:
            print("navexec teleop: --world needs --sim", file=sys.stderr)
            return 2
        from navexec.hardware.plc.factory import ads_transport, link_from_profile
        from navexec.hardware.robot import HardwareRobot
        from navexec.nav_stack.clock import WallClock

        robot = HardwareRobot(profile, WallClock())
        if args.ip or args.ams_net_id:
            robot.link = link_from_profile(profile, robot.clock,
                                           ads_transport(profile, args.ip, args.ams_net_id))
    recorder = BagRecorder(args.record, ros1=args.record_format == "ros1", profile=profile)
    dwa = profile.nav.dwa
    keys = TeleopKeys(v_max=robot.link.max_linear or dwa.max_vel_trans, w_max=dwa.max_vel_theta)
    try:
        return run_teleop_robot(robot, keys, recorder)
    finally:
        recorder.close()
        print(recorder.describe())
        if args.sim:
            pose = robot.true_pose
            print(f"simulated robot ended at ({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})")
