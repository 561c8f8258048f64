"""``navexec plan``: a global plan on a map, as global_planner would make it.

``navexec plan --map MAP.yaml --start X Y TH --goal X Y TH [--robot PROFILE]
[--params FILE ...] [--planner dijkstra|astar] [--footprint off|check|replan] [--json]``

The map becomes a full-map global costmap (static layer and inflation, with the
``global_costmap`` parameters of the robot profile and the ``--params`` files; the
robot's own rolling 8 m window is not used, so the whole map can be planned on).
``GlobalPlanner`` parameters come from the same files; ``--planner`` overrides
``use_dijkstra``. The robot's footprint (``global_costmap.footprint``, padded) is
checked along the path and, with ``--footprint replan`` (the default), the planner
searches again where it does not fit.

Output: a summary, or with ``--json`` one object with exactly the keys ``found``,
``length_m``, ``cost``, ``expansions``, ``time_ms`` and ``path`` (``[[x, y, th], ...]``
in the map frame). Why there is no plan, and where the footprint does not fit, go to
stderr. Exit codes: 0 a path was found, 1 no path exists, 2 bad input (files,
numbers, a start or goal off the map).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from navexec.executive.profile_args import add_robot_argument, load_robot
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.bounds import pose_problem
from navexec.nav_stack.costmap.grid import Costmap2D
from navexec.nav_stack.costmap.layered import GlobalCostmap
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import load_map
from navexec.nav_stack.planner.global_planner import (
    FOOTPRINT_MODES,
    PLANNERS,
    GlobalPlanner,
    PlannerParams,
    PlanResult,
)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _pose(values: list[str], what: str) -> Pose2D:
    nums = []
    for name, v in zip(("X", "Y", "TH"), values, strict=True):
        try:
            f = float(v)
        except ValueError:
            raise InputError(f"--{what} {name}: not a number: {v!r}") from None
        if not math.isfinite(f):
            raise InputError(f"--{what} {name}: must be finite, got {v!r}")
        nums.append(f)
    far = pose_problem(*nums, name=f"--{what}")
    if far:
        raise InputError(far)
    return Pose2D(*nums)


def _check_on_map(costmap: Costmap2D, pose: Pose2D, what: str, map_path: str) -> None:
    cell = costmap.world_to_cell([pose.x, pose.y])
    if not costmap.in_bounds(cell):
        x0, y0 = costmap.origin
        w, h = costmap.size_m
        raise InputError(
            f"--{what} ({pose.x:g}, {pose.y:g}) is off the map {map_path} "
            f"(x {x0:g}..{x0 + w:g}, y {y0:g}..{y0 + h:g})"
        )


def run_plan(args: argparse.Namespace) -> tuple[PlanResult, Costmap2D]:
    """Load everything named by ``args`` and plan; raises InputError on bad input."""
    start = _pose(args.start, "start")
    goal = _pose(args.goal, "goal")
    profile = load_robot(args)
    grid = load_map(args.map)
    params = profile.nav.global_costmap
    costmap = GlobalCostmap.from_params(params, grid, rolling_window=False).costmap
    _check_on_map(costmap, start, "start", args.map)
    _check_on_map(costmap, goal, "goal", args.map)
    mode = args.footprint
    planner = GlobalPlanner(
        PlannerParams.from_section(profile.nav.global_planner),
        footprint=None if mode == "off" else fpt.from_params(params),
        footprint_mode=mode,
    )
    return planner.make_plan(costmap, start, goal, args.planner), costmap


def _summary(result: PlanResult, costmap: Costmap2D) -> str:
    if not result.found:
        return f"no path: {result.reason}"
    first, last = result.path[0], result.path[-1]
    lines = [
        f"path: {len(result.path)} poses, {result.length_m:.3f} m, cost {result.cost:.3f} "
        f"({result.planner}, {result.expansions} expansions, {result.time_ms:.1f} ms)",
        f"from ({first[0]:.3f}, {first[1]:.3f}, {first[2]:.3f}) "
        f"to ({last[0]:.3f}, {last[1]:.3f}, {last[2]:.3f}) in {costmap.frame_id}",
    ]
    if result.goal is not None:
        lines.append(
            f"goal moved to ({result.goal.x:.3f}, {result.goal.y:.3f}) by default_tolerance"
        )
    if result.footprint_replanned and not result.footprint_conflicts:
        lines.append("replanned so that the footprint fits")
    return "\n".join(lines)


def _warn_footprint(result: PlanResult) -> None:
    conflicts = result.footprint_conflicts
    if not conflicts:
        return
    shown = ", ".join(
        f"#{c.index} ({c.pose.x:.2f}, {c.pose.y:.2f}, {c.pose.theta:.2f}) cost {c.max_cost}"
        for c in conflicts[:5]
    )
    more = f" and {len(conflicts) - 5} more" if len(conflicts) > 5 else ""
    note = f" ({result.reason})" if result.reason else ""
    print(
        f"navexec plan: warning: the footprint does not fit at {len(conflicts)} poses: "
        f"{shown}{more}{note}",
        file=sys.stderr,
    )


def _run(args: argparse.Namespace) -> int:
    result, costmap = run_plan(args)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(_summary(result, costmap))
    if not result.found:
        if args.json:
            print(f"navexec plan: no path: {result.reason}", file=sys.stderr)
        return EXIT_FAILED
    _warn_footprint(result)
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``plan`` to the ``navexec`` command line."""
    p = subparsers.add_parser(
        "plan",
        help="plan a global path on a map",
        description="Plan a path on a map_server map with the global planner (ROS "
        "global_planner costs, exact Dijkstra or A*), checking the robot's footprint.",
    )
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="map_server YAML file")
    p.add_argument("--start", required=True, nargs=3, metavar=("X", "Y", "TH"),
                   help="start pose in the map frame (m, m, rad)")
    p.add_argument("--goal", required=True, nargs=3, metavar=("X", "Y", "TH"),
                   help="goal pose in the map frame (m, m, rad)")
    add_robot_argument(p)
    p.add_argument("--planner", choices=PLANNERS, default=None,
                   help="search (default: GlobalPlanner.use_dijkstra)")
    p.add_argument("--footprint", choices=FOOTPRINT_MODES, default="replan",
                   help="footprint test: off, check (report), replan (search again where "
                   "it does not fit; default)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: found, length_m, cost, expansions, "
                   "time_ms, path")
    p.set_defaults(func=_run)
