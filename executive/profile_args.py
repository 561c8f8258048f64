"""The ``--robot PROFILE`` and ``--params FILE`` arguments shared by commands."""

from __future__ import annotations

import argparse
import sys

from navexec import missions
from navexec.nav_stack.config import RobotProfile, load_config

DEFAULT_PROFILE = missions.path("robots", "reference.yaml")


def add_robot_argument(p: argparse.ArgumentParser) -> None:
    """``--robot PROFILE`` (default: the reference robot) and ``--params FILE ...``."""
    p.add_argument(
        "--robot",
        metavar="PROFILE",
        default=str(DEFAULT_PROFILE),
        help="robot profile YAML (default: the shipped reference robot)",
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        nargs="+",
        default=[],
        help="ROS parameter files laid over the profile",
    )


def deprecated_alias(p: argparse.ArgumentParser, old: str, new: str, dest: str,
                     **kwargs: object) -> None:
    """Accept the old option ``old`` as a hidden alias of ``new`` (same ``dest`` and
    type), warning on stderr when it is used, so that old scripts keep working."""

    class _Alias(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[override]
            print(f"navexec: warning: {old} is deprecated; use {new}", file=sys.stderr)
            setattr(namespace, self.dest, values)

    p.add_argument(old, dest=dest, action=_Alias, default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS, **kwargs)  # type: ignore[arg-type]


def port_arg(text: str) -> int:
    """argparse type of a TCP or ADS port: an integer in [1, 65535]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in [1, 65535], got {text!r}")
    return value


def host_arg(text: str) -> str:
    """argparse type of ``--ip``: the profile's own check of a PLC address."""
    from navexec.nav_stack.config.profile import check_host
    from navexec.nav_stack.config.schema import BadValueError

    try:
        return check_host(text)
    except BadValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def ams_net_id_arg(text: str) -> str:
    """argparse type of ``--ams-net-id``: the profile's own check of an AMS Net ID."""
    from navexec.nav_stack.config.profile import check_ams_net_id
    from navexec.nav_stack.config.schema import BadValueError

    try:
        return check_ams_net_id(text)
    except BadValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def load_robot(args: argparse.Namespace) -> RobotProfile:
    """The profile named by ``--robot`` with ``--params`` files laid over it."""
    return load_config([args.robot, *getattr(args, "params", [])])
