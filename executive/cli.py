"""The ``navexec`` command line.

Each sub-command lives in its own module under :mod:`executive.commands` and adds
itself with ``register(subparsers)``; its handler takes the parsed arguments and
returns the exit code. Exit codes: 0 success, 1 the job failed (no path, mission
failed, ...), 2 bad input. An :class:`~nav_stack.errors.InputError` raised by any
handler is printed as one clear message and gives exit code 2 (an output path that
cannot be written, too: :class:`~nav_stack.outputs.OutputPathError`); Ctrl-C gives 130
(``navexec run`` ends its run cleanly first and exits 128 + the signal).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import os
import sys
from collections.abc import Sequence

from navexec.nav_stack.bounds import COORDINATE_LIMIT, DURATION_LIMIT
from navexec.nav_stack.errors import InputError

#: The sub-commands each module registers, so that a command line naming one imports
#: that module alone (importing all of them, with the SLAM, the simulator and numba,
#: takes seconds on a small computer). ``tests/test_cli_commands.py`` checks the table.
COMMANDS: dict[str, str] = {
    "run": "navexec.executive.commands.run_cmd",
    "reset": "navexec.executive.commands.run_cmd",
    "validate": "navexec.executive.commands.run_cmd",
    "tree": "navexec.executive.commands.run_cmd",
    "goto": "navexec.executive.commands.goto_cmd",
    "serve": "navexec.executive.commands.serve_cmd",
    "map": "navexec.executive.commands.map_cmd",
    "calibrate": "navexec.executive.commands.calibrate_cmd",
    "config": "navexec.executive.commands.config_cmd",
    "plc": "navexec.executive.commands.plc_cmd",
    "teleop": "navexec.executive.commands.teleop_cmd",
    "lidar": "navexec.executive.commands.lidar_cmd",
    "qr": "navexec.executive.commands.qr_cmd",
    "sim": "navexec.executive.commands.sim_cmd",
    "plan": "navexec.executive.commands.plan_cmd",
    "bench": "navexec.executive.commands.bench_cmd",
    "log": "navexec.executive.commands.log_cmd",
    "record": "navexec.executive.commands.log_cmd",
    "localise": "navexec.executive.commands.localise_cmd",
    "scenarios": "navexec.executive.commands.scenarios_cmd",
    "tune": "navexec.executive.commands.tune_cmd",
    "world": "navexec.executive.commands.world_cmd",
    "worlds": "navexec.executive.commands.worlds_cmd",
}

#: Modules that contribute sub-commands, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = tuple(dict.fromkeys(COMMANDS.values()))

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


#: The largest magnitude of an integer flag: what a C ``int64`` holds.
INT_LIMIT = 2**63 - 1
#: Ranges of the number flags, by their destination, checked as they are parsed (the
#: one place every number from the command line passes): (lo, hi, lo is exclusive).
FLAG_RANGES: dict[str, tuple[float, float, bool]] = {
    "seed": (0, 2**32 - 1, False),  # numpy seeds are unsigned 32-bit words
    "first_seed": (0, 2**32 - 1, False),
    "noisy_odometry": (0, 2**32 - 1, False),  # a seed
    "worse_odometry": (0, 2**32 - 1, False),  # a seed
    "seeds": (1, 100_000, False),
    "jobs": (1, 1024, False),
    "count": (0, 10_000_000, False),
    "limit": (1, INT_LIMIT, False),
    "min_speck": (0, 1_000_000, False),
    "port": (1, 65535, False),
    "pid": (1, 2**31 - 1, False),
    "max_sim_time": (0.0, DURATION_LIMIT, True),
    "duration": (0.0, DURATION_LIMIT, True),
    "timeout": (0.0, 3600.0, True),
    "resolution": (1e-3, 10.0, False),  # m per cell: 1 mm .. 10 m
    "max_range": (0.0, 1000.0, True),
    "rate": (0.0, 10_000.0, True),
    "dpi": (1.0, 100_000.0, False),
    "size_mm": (0.0, 10_000.0, True),
    "code_size_mm": (0.0, 10_000.0, True),
    "noise": (0.0, 10.0, False),
    "dropout": (0.0, 1.0, False),
    "converged_std": (0.0, 1000.0, True),
    "max_dt": (0.0, 3600.0, True),
    "separations": (0.0, 1e6, True),
    "pose": (-COORDINATE_LIMIT, COORDINATE_LIMIT, False),
    "initial": (-COORDINATE_LIMIT, COORDINATE_LIMIT, False),
    "velocity": (-100.0, 100.0, False),
    "x": (-COORDINATE_LIMIT, COORDINATE_LIMIT, False),  # navexec goto X Y TH
    "y": (-COORDINATE_LIMIT, COORDINATE_LIMIT, False),
    "th": (-4 * math.pi, 4 * math.pi, False),  # radians, a turn or two either way
}


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


def _number_type(kind: type, dest: str):
    """argparse ``type`` for ``int`` / ``float`` flags: finite, an integer within
    :data:`INT_LIMIT`, and within :data:`FLAG_RANGES` for ``dest``."""
    bounds = FLAG_RANGES.get(dest)

    def convert(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if kind is int else 'a number'}, got {text!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if kind is int and abs(value) > INT_LIMIT:
            raise argparse.ArgumentTypeError(f"is too large, got {text!r}")
        if bounds is not None:
            lo, hi, open_lo = bounds
            if (value <= lo if open_lo else value < lo) or value > hi:
                lo_s = f"({_num(lo)}" if open_lo else f"[{_num(lo)}"
                raise argparse.ArgumentTypeError(
                    f"must be in {lo_s}, {_num(hi)}], got {text!r}")
        return value

    convert.__name__ = kind.__name__  # argparse names the type in its messages
    return convert


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and one-line messages for bad arguments, and every
    ``int`` / ``float`` flag checked (:func:`_number_type`)."""

    def add_argument(self, *args, **kwargs):  # type: ignore[override]
        action = super().add_argument(*args, **kwargs)
        if action.type in (int, float):
            action.type = _number_type(action.type, action.dest)
        return action

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def command_word(argv: Sequence[str]) -> str | None:
    """The sub-command a command line names (its first word that is not an option:
    the only top-level options, ``-v`` and ``-h``, take no value), or None."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser: with ``argv`` naming a known sub-command, that command's
    module alone; otherwise every registered sub-command (for ``--help`` and the
    "invalid choice" message)."""
    parser = _Parser(
        prog="navexec",
        description=(
            "Mission executive for differential-drive robots: QR localisation, "
            "planning, DWA, AMCL, a built-in simulator and Rerun views."
        ),
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    word = None if argv is None else command_word(argv)
    modules = (COMMANDS[word],) if word in COMMANDS else COMMAND_MODULES
    for name in modules:
        module = importlib.import_module(name)
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``navexec`` console script; returns the exit code."""
    try:
        words = sys.argv[1:] if argv is None else list(argv)
        parser = build_parser(words)  # the named command's module (all: a second or so)
    except KeyboardInterrupt:
        print("navexec: interrupted", file=sys.stderr)
        return 130
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a bad argument (2, message printed) or --help (0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    handler = getattr(args, "func", None)
    if handler is None:
        parser.print_help()
        return EXIT_OK if args.command is None else EXIT_BAD_INPUT
    try:
        return int(handler(args))
    except InputError as exc:
        print(f"navexec: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # Ctrl-C outside a run's clean stop: one line, no traceback
        print("navexec: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the output piped into a reader that stopped (| head)
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - so the exit flush is quiet
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
