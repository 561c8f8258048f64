"""``navexec config``: check robot profiles and ROS parameter files.

* ``check FILE [FILE ...] [--section NAME] [--json]``: load the files (a robot profile
  and/or ROS parameter files; each later file is laid on the ones before, as
  ``--params`` does on other commands) and report every warning and error. Exit 0
  when the configuration is valid (even with warnings), 2 when it is not.
  ``--section`` names the ROS section of files written without their namespace.
  ``--json`` prints one object: ``{"valid", "sources", "errors", "warnings",
  "config"}``, where ``config`` is the whole resolved configuration (the profile
  sections and ``navigation`` with every ROS parameter, defaults filled in and the
  costmaps resolved), or null when invalid.
* ``params [SECTION] [--unsupported]``: every parameter navexec reads, section by
  section (the ROS ones and navexec's own ``navexec.*``), with its default, meaning
  and whether navexec honours it (``not supported: ...`` says what it does instead).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from navexec.nav_stack.config import ROS_SECTIONS, load_config
from navexec.nav_stack.errors import ConfigError

EXIT_OK = 0
EXIT_BAD_INPUT = 2


@contextmanager
def _own_warnings() -> Iterator[None]:
    """Keep the loader's log quiet: this command prints the warnings itself."""
    logger = logging.getLogger("navexec.nav_stack.config")
    old = logger.disabled
    logger.disabled = True
    try:
        yield
    finally:
        logger.disabled = old


def check_files(files: list[str], section: str | None = None) -> dict[str, Any]:
    """Load ``files`` as one configuration; the result of ``config check --json``.

    Each message names its file: as a prefix when there is one file, else in the
    location at its end.
    """
    with _own_warnings():
        try:
            profile = load_config(files, section=section)
        except ConfigError as exc:
            valid, config = False, None
            errors, warnings = list(exc.problems), list(getattr(exc, "warnings", ()))
        else:
            valid, config = True, profile.to_dict()
            errors, warnings = [], list(profile.warnings)
    if len(files) == 1:
        errors = [f"{files[0]}: {e}" for e in errors]
        warnings = [f"{files[0]}: {w}" for w in warnings]
    return {
        "valid": valid,
        "sources": list(files),
        "errors": errors,
        "warnings": warnings,
        "config": config,
    }


def _run_check(args: argparse.Namespace) -> int:
    result = check_files(args.files, args.section)
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=False))
        return EXIT_OK if result["valid"] else EXIT_BAD_INPUT
    out = sys.stdout if result["valid"] else sys.stderr
    for text in result["warnings"]:
        print(f"warning: {text}", file=out)
    for text in result["errors"]:
        print(f"error: {text}", file=out)
    names = ", ".join(result["sources"])
    nw, ne = len(result["warnings"]), len(result["errors"])
    warned = f"{nw} warning{'' if nw == 1 else 's'}"
    if result["valid"]:
        print(f"valid: {names} ({warned})", file=out)
        return EXIT_OK
    print(f"invalid: {names} ({ne} error{'' if ne == 1 else 's'}, {warned})", file=out)
    return EXIT_BAD_INPUT


def parameter_rows(section: str | None = None) -> list[tuple[str, str, str, str]]:
    """``(name, default, meaning, support)`` of every parameter, or of one section's
    (a ROS section, ``navexec`` or ``navexec.<group>``); support is empty when it acts."""
    from navexec.nav_stack.config import ros
    from navexec.nav_stack.config.schema import ANY, Group
    from navexec.nav_stack.config.tuning import NAVEXEC

    tables: dict[str, Any] = {
        "costmap": ros.COSTMAP, "static_layer": ros.STATIC_LAYER,
        "obstacle_layer": ros.OBSTACLE_LAYER, "voxel_layer": ros.VOXEL_LAYER,
        "inflation_layer": ros.INFLATION_LAYER, "observation_source": ros.SOURCE,
        "GlobalPlanner": ros.GLOBAL_PLANNER, "DWAPlannerROS": ros.DWA, "amcl": ros.AMCL,
        "move_base": ros.MOVE_BASE,
        **{f"navexec.{g}": spec.table for g, spec in NAVEXEC.items() if isinstance(spec, Group)},
    }
    rows = []
    for name, table in tables.items():
        if section is not None and name != section and not name.startswith(f"{section}."):
            continue
        for key, p in table.items():
            if isinstance(p, Group):
                continue
            support = ""
            if p.unsupported:
                acts = p.acts_as
                shown = ("any value" if acts is ANY else
                         " or ".join(repr(v) for v in sorted(acts)) if isinstance(acts, frozenset)
                         else repr(acts))
                support = f"not supported (acts as {shown}): {p.unsupported}"
            elif key in ros.ROS_IGNORES and not name.startswith("navexec"):
                support = "ROS's own node ignores it too"
            rows.append((f"{name}.{key}", repr(p.default), p.doc, support))
    return rows


def _run_params(args: argparse.Namespace) -> int:
    rows = parameter_rows(args.section)
    if not rows:
        print(f"navexec config params: no section {args.section!r}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.unsupported:
        rows = [r for r in rows if r[3].startswith("not supported")]
    for name, default, doc, support in rows:
        print(f"{name} = {default}\n    {doc}" + (f"\n    {support}" if support else ""))
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``navexec config`` and its sub-commands."""
    parser = subparsers.add_parser(
        "config",
        help="check robot profiles and ROS parameter files",
        description="Check robot profiles and ROS parameter files.",
    )
    sub = parser.add_subparsers(
        dest="config_command", metavar="SUBCOMMAND", parser_class=type(parser)
    )
    check = sub.add_parser(
        "check",
        help="load the files and report every problem",
        description="Load a robot profile and/or ROS parameter files (later files are "
        "laid on earlier ones) and report every warning and error. Exit 0 when valid, "
        "2 when not.",
    )
    check.add_argument("files", nargs="+", metavar="FILE", help="YAML file(s)")
    check.add_argument(
        "--section",
        choices=ROS_SECTIONS,
        help="ROS section of files written without their namespace",
    )
    check.add_argument(
        "--json",
        action="store_true",
        help="print the result and the resolved configuration as JSON",
    )
    check.set_defaults(func=_run_check)
    params = sub.add_parser(
        "params",
        help="list every parameter: default, meaning, whether navexec honours it",
        description="List the parameters navexec reads (the ROS ones under their ROS "
        "names, and navexec's own under navexec.*) with their defaults and meanings; "
        "those navexec accepts but does not honour say what it does instead.",
    )
    params.add_argument("section", nargs="?", default=None,
                        help="only this section (e.g. move_base, navexec, navexec.line_up)")
    params.add_argument("--unsupported", action="store_true",
                        help="only the parameters navexec does not honour")
    params.set_defaults(func=_run_params)

    def _usage(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    parser.set_defaults(func=_usage)
