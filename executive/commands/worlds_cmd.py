"""``navexec worlds``: the shipped worlds, missions and robot profiles, and where they are.

Each is found by its name as well as its path: ``navexec run recoveries``,
``--world lab_blocked``, ``--robot turtlebot3_burger``, or ``world: depot`` in a
mission (see :mod:`missions` for the order names and paths are looked up in).
"""

from __future__ import annotations

import argparse
import json

_HEADINGS = {
    "world": "worlds (--world NAME, or world: NAME in a mission)",
    "mission": "missions (navexec run NAME)",
    "profile": "robot profiles (--robot NAME)",
}


def register(sub: argparse._SubParsersAction) -> None:
    w = sub.add_parser(
        "worlds",
        help="list the shipped worlds, missions and robot profiles with their paths",
        description="List the worlds, missions and robot profiles installed with navexec, "
        "each with the name it is found by and its path.",
    )
    w.add_argument("--json", action="store_true", help="print them as JSON")
    w.set_defaults(func=_worlds)


def _worlds(args: argparse.Namespace) -> int:
    from navexec import missions

    shipped = missions.catalogue()
    if args.json:
        print(json.dumps([{"kind": s.kind, "name": s.name, "path": str(s.path),
                           "description": s.description} for s in shipped], indent=2))
        return 0
    print(f"shipped data: {missions.ROOT}")
    width = max((len(s.name) for s in shipped), default=0)
    for kind in missions.KINDS:
        print(f"\n{_HEADINGS[kind]}:")
        for s in (s for s in shipped if s.kind == kind):
            print(f"  {s.name:<{width}}  {s.description}".rstrip())
            print(f"  {'':<{width}}  {s.path}")
    return 0
