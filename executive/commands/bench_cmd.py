"""``navexec bench [--quick] [--json PATH] [--only NAME ...] [--list]``."""

from __future__ import annotations

import argparse
import sys

from navexec.executive import bench
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import check_output_path, write_atomic


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time every hot path (median, p99, max)",
        description="Time every hot path of navexec on this machine. A line per entry goes "
        "to stderr as it ends, the table to stdout at the end.",
    )
    p.add_argument("--quick", action="store_true",
                   help="fewer repeats: about a minute on a busy 2-core machine (56 s measured)")
    p.add_argument("--json", metavar="PATH", help="also write the results as JSON ('-': stdout)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these entries")
    p.add_argument("--list", action="store_true", help="list the entries and exit")
    p.set_defaults(func=_run)


def _progress(result: bench.Result, done: int, total: int, wall_s: float) -> None:
    """One line on stderr as each entry ends: the bench is otherwise silent for minutes
    (stderr, so that ``--json -`` keeps stdout pure JSON)."""
    print(f"[{done}/{total}] {bench.format_row(result, 28)}  ({wall_s:.1f} s)",
          file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    reg = bench.registry()
    if args.list:
        for name, e in reg.items():
            print(f"{name:<28} {e.description}")
        return 0
    if args.json and args.json != "-":  # before the timings, not after them
        check_output_path(args.json, "--json")
    try:
        results = bench.run(args.only, quick=args.quick, progress=_progress)
    except KeyError as exc:
        raise InputError(str(exc.args[0])) from exc
    machine = bench.machine_info()
    if args.json == "-":
        print(bench.to_json(results, machine))
        return 0
    print(bench.format_table(results, machine))
    if args.json:  # temporary file + rename: never a half-written results file
        try:
            write_atomic(args.json, bench.to_json(results, machine) + "\n")
        except OSError as exc:
            raise InputError(f"--json {args.json}: cannot write the results: "
                             f"{exc.strerror or exc}") from None
    return 0
